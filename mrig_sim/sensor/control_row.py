"""The row of the ``resonator/control`` topic: loop states, group voltages, trims and the
residual split of a :class:`~mrig_sim.sensor.core.GyroCore` now (pure; no rclpy).

The node publishes it as ``std_msgs/msg/Float64MultiArray`` (:mod:`mrig_sim.node.messages`)
and both bags record it (:mod:`mrig_sim.recording.payloads`): ``data`` holds
:data:`CONTROL_FIELDS` in this order, ``layout.dim`` is one dimension labelled
:data:`CONTROL_LABEL` (the comma-separated field names) of size and stride
``len(CONTROL_FIELDS)``, ``layout.data_offset`` 0. Every value is finite (a non-finite one is
written as 0). README, "The resonator/control topic", has the table.

In ``open_loop`` the loop states (set-point, filtered amplitude and quadrature, commands,
saturated flags, the damping compensation's identification and command) are 0; the group voltages are then the static ones, DC W + t_g and meander
amplitude dW (what the electrodes carry without loops).
"""

from __future__ import annotations

import math

#: (name, unit) of every element of ``data``, in order
CONTROL_FIELDS: tuple[tuple[str, str], ...] = (
    ("mode", "0 open_loop, 1 whole_angle"),
    ("amplitude_setpoint", "gap fraction"),
    ("amplitude_filtered", "gap fraction"),
    ("amplitude_error", "gap fraction"),
    ("quadrature_filtered", "gap fraction"),
    ("pump_command_u_a", "1"),
    ("quadrature_command_u_q", "V^2"),
    *((f"dc_voltage_g{g}", "V") for g in range(4)),
    *((f"meander_amplitude_g{g}", "V") for g in range(4)),
    ("saturated_amplitude", "0/1"),
    ("saturated_quadrature", "0/1"),
    *((f"trim_voltage_g{g}", "V") for g in range(4)),
    ("split_hz", "Hz"),
    ("split_axis", "rad"),
    # damping compensation (control.damping_compensation; docs/model.md 17.8), 0 without it
    ("damping_mismatch_identified", "1"),
    ("damping_axis_identified", "rad"),
    ("damping_compensation_u_d", "1"),
    ("saturated_damping_compensation", "0/1"),
)
CONTROL_NAMES: tuple[str, ...] = tuple(name for name, _ in CONTROL_FIELDS)
#: ``layout.dim[0].label`` of the message: the field names, comma separated
CONTROL_LABEL = ",".join(CONTROL_NAMES)
#: index of each field in ``data``
CONTROL_INDEX: dict[str, int] = {name: i for i, name in enumerate(CONTROL_NAMES)}
MODE_CODES = {"open_loop": 0.0, "whole_angle": 1.0}

_split_cache: dict[int, tuple[object, tuple[float, float]]] = {}


def residual_split(model) -> tuple[float, float]:
    """(small-amplitude frequency split [Hz], principal axis [rad, physical]) of ``model`` at
    its operating point, trims and electrostatics in (``mrig-sim balance``'s
    ``split_after_hz`` for the running trims); cached per model object."""
    hit = _split_cache.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    from mrig_sim.dynamics.balance import split_hz, static_principal_axis  # noqa: PLC0415

    try:
        value = (float(split_hz(model.coefficients)),
                 float(static_principal_axis(model.coefficients)))
    except (ValueError, ArithmeticError):          # pull-in: no linear frequencies
        value = (0.0, 0.0)
    _split_cache.clear()                           # one running model at a time
    _split_cache[id(model)] = (model, value)
    return value


def _finite(v: float) -> float:
    v = float(v)
    return v if math.isfinite(v) else 0.0


def control_row(core) -> tuple[float, ...]:
    """The ``data`` of ``resonator/control`` for ``core`` now (:data:`CONTROL_FIELDS`)."""
    st = core.control_state()
    params = core.params
    trims = [float(t) for t in params["excitation.trim_voltages"]]
    if len(st) > 1:                                  # whole_angle: the loops run
        sat = st["saturated"]
        loops = (st["amplitude_setpoint"], st["amplitude_setpoint"] + st["amplitude_error"],
                 st["amplitude_error"], st["quadrature_filtered"], st["pump_command"],
                 st["quadrature_command_v2"])
        dc, ac = st["group_dc_voltages_v"], st["group_meander_amplitudes_v"]
        flags = (float("amplitude" in sat), float("quadrature" in sat))
        damping = (st.get("damping_mismatch_identified", 0.0),
                   st.get("damping_axis_identified_rad", 0.0),
                   st.get("damping_compensation_command", 0.0),
                   float("damping compensation" in sat))
    else:
        from mrig_sim.dynamics.control import group_levels  # noqa: PLC0415

        levels, meander, _ = group_levels(float(params["excitation.dc_voltage"]),
                                          float(params["excitation.ac_voltage"]), trims,
                                          bool(params["excitation.isotropic_pump"]))
        loops = (0.0,) * 6
        dc = list(levels)
        # the meander swings V_g^2 by c_g: amplitude sqrt(W_g^2 + c_g) - W_g (= dW exactly
        # without isotropic_pump)
        ac = [math.sqrt(max(v * v + c, 0.0)) - v for v, c in zip(levels, meander)]
        flags = (0.0, 0.0)
        damping = (0.0, 0.0, 0.0, 0.0)
    split, axis = residual_split(core.model)
    row = (MODE_CODES.get(str(st["mode"]), -1.0), *loops, *dc, *ac, *flags, *trims, split, axis,
           *damping)
    if math.isfinite(sum(row)):       # fast path: a finite sum means every value is finite
        return tuple(map(float, row))
    return tuple(_finite(v) for v in row)
