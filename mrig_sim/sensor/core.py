"""The virtual gyro without ROS: parameters -> model -> stepper -> readout -> health.

:class:`GyroCore` is the whole sensor behind the ROS node (and usable from any Python code):

* :meth:`GyroCore.validate` checks a parameter update as a whole (atomic; nothing changes on
  error) and :meth:`GyroCore.prepare` builds the model for it -- pure, thread-safe, and the
  only slow part (a geometry change re-solves the eigenproblem; run it off the timer thread);
* :meth:`GyroCore.apply` swaps the prepared model in between two steps;
* :meth:`GyroCore.advance` integrates ``dt`` seconds under a true rate held or ramped over the
  step, :meth:`GyroCore.sample` reads the sensor output, :meth:`GyroCore.health` classifies it;
* :meth:`GyroCore.reset` re-initialises the standing wave and zeroes the angle estimate.

Noise, every source from its own ``numpy`` generator seeded from ``seed``:

* thermomechanical force noise (``noise.thermomechanical``, ``environment.temperature``) in the
  slow flow as an SDE (:mod:`mrig_sim.dynamics.noise`), generator ``default_rng([seed, 1])``;
* the pick-off chain's current and ADC noise on the demodulated amplitudes (``noise.readout``,
  :mod:`mrig_sim.sensor.pickoff`), generator ``default_rng([seed, 2])``;
* the datasheet white rate noise ``noise.angle_random_walk`` [rad/s^0.5] added to the angle
  estimate as a random walk, generator ``default_rng(seed)`` (as before);
* DC-bias voltage noise (``excitation.voltage_noise_density``): a white W(t) below the slow
  flow's band, Stratonovich multiplicative noise ``dF/dW o dW`` in the slow flow
  (:func:`~mrig_sim.dynamics.noise.voltage_sensitivity`), generator ``default_rng([seed, 4])``;
* the datasheet bias instability and rate random walk (``noise.bias_instability``,
  ``noise.rate_random_walk``, :mod:`mrig_sim.sensor.datasheet_noise`), integrated into the
  angle estimate, generator ``default_rng([seed, 3])``; not white, so not in the covariances.

Data validity (:attr:`Sample.valid`, :attr:`Sample.validity`): ``start-up`` (the demodulator's
low-pass settling after power-on / reset), ``decayed`` (major semi-axis of the estimated orbit
below the readout's floor: the rate output is then white noise of the readout's variance at the
floor, never a rate computed from the pattern; the angle estimate integrates that output and is
re-referenced when the amplitude comes back), ``clipped`` (pick-off current above the ADC full
scale), ``contact``.  Not valid: the reported variances get ``readout.output_range^2`` added.
Reported variances are the white part of the noise model only (deterministic drift is a bias,
not white noise: docs/model.md section 12).

Compute budget (:mod:`mrig_sim.dynamics.budget`, :mod:`.budget`): :meth:`GyroCore.check_budget`
raises ParameterError when the predicted step cost cannot keep real time;
``advance(..., max_substeps=N)`` caps the RK4 sub-steps of a step: a step cut short is
``overrun`` (the sample's status until the next sample, Health ERROR, rate variance
``imu.unmeasured_axis_variance``, and the yaw variance grows by the square of the rotation the
skipped time carried, until :meth:`reset`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.noise import (
    angle_diffusion_factor,
    slow_flow_diffusion,
    voltage_sensitivity,
)
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet
from mrig_sim.params.schema import SPECS_BY_NAME

from .budget import check_node_budget
from . import readout_kernel as rk
from .datasheet_noise import BiasNoise
from .pickoff import PickoffChain
from .readout import DECAYED_AMPLITUDE, Health, Reading, assess_health

STRUCTURE_NAMES = frozenset(n for n, s in SPECS_BY_NAME.items() if s.group == "structure")
#: floor of the reported rate variance [(rad/s)^2]
VARIANCE_FLOOR = rk.VARIANCE_FLOOR
#: period [s] of the refresh of the open-loop thermal-noise factor (a 4x4 eigenproblem)
FACTOR_PERIOD = rk.FACTOR_PERIOD
#: cap of the reported variances (finite in the message for any amplitude)
MAX_VARIANCE = rk.MAX_VARIANCE
#: the physical noise sources off: the deterministic model (regression references, exact tests)
PHYSICS_NOISE_OFF = {"noise.thermomechanical": False, "noise.readout": False}
#: seed-stream index of each random source (``default_rng([seed, index])``)
THERMAL_STREAM, READOUT_STREAM, BIAS_STREAM, VOLTAGE_STREAM = 1, 2, 3, 4


def thermal_diffusion(model: GyroModel, params: ParameterSet) -> np.ndarray:
    """B (4x4) of the slow-flow SDE for these parameters (zero when the noise is off)."""
    if not params["noise.thermomechanical"]:
        return np.zeros((4, 4))
    return slow_flow_diffusion(model.system, model.config.geometry.gap,
                               float(params["environment.temperature"]),
                               model.coefficients.modal_mass)


@dataclass(frozen=True)
class Sample:
    """One output of the sensor: the reading (noise included) and the truth beside it."""

    time: float
    reading: Reading
    true_rate: float
    true_angle: float
    ideal_rate: float          # noise-free rate output (instantaneous precession / eta)
    drift: float               # ideal_rate - true_rate [rad/s]
    rate_variance: float       # model variance of the z rate output [(rad/s)^2]
    angle_variance: float      # model variance of the yaw estimate [rad^2]
    status: str                # stepper status: ok | contact | overrun (budget cut a step)
    valid: bool = True         # data-valid flag
    validity: str = "ok"       # ok | start-up | decayed | clipped | contact | overrun


def sample_from_output(o: list[float], time: float, rate: float, true_angle: float) -> Sample:
    """The :class:`Sample` of one output row of :func:`~.readout_kernel.sample_step`."""
    reading = Reading(o[rk.O_MAJOR], o[rk.O_QUAD], o[rk.O_ENERGY], o[rk.O_MOMENTUM],
                      o[rk.O_THETA], o[rk.O_PHYS], o[rk.O_ANGLE], o[rk.O_RATE],
                      o[rk.O_CONTACT])
    ideal = o[rk.O_IDEAL]
    validity = rk.VALIDITY[int(o[rk.O_VALIDITY])]
    return Sample(time=time, reading=reading, true_rate=rate, true_angle=true_angle,
                  ideal_rate=ideal, drift=ideal - rate, rate_variance=o[rk.O_RATE_VAR],
                  angle_variance=o[rk.O_ANGLE_VAR], status=rk.STATUS[int(o[rk.O_STATUS])],
                  valid=validity == "ok", validity=validity)


class GyroCore:
    """See the module docstring.  Not thread-safe: call from one thread (the node's timer)."""

    def __init__(self, params: Mapping[str, object] | None = None,
                 model: GyroModel | None = None) -> None:
        """``model`` (optional): the model already built for ``params`` (not re-built)."""
        self._params = params if isinstance(params, ParameterSet) else ParameterSet(params)
        self._model = model if model is not None else GyroModel.from_parameters(self._params)
        self._stepper = SlowFlowStepper(self._model.flow, self._model.initial_state(),
                                        self._model.max_step)
        self._stepper.set_control(self._model.control)     # whole-angle loops (or None)
        if self._model.readout_eta == 0.0:
            raise ValueError("eta = 0: the pattern does not precess, no rotation readout")
        # the readout's state, inputs and outputs (compiled: mrig_sim.sensor.readout_kernel)
        self._rs = rk.new_state()
        self._inp = np.zeros(len(rk.INPUT_FIELDS))
        self._out = np.zeros(len(rk.OUTPUT_FIELDS))
        self._x4 = np.zeros(4)
        self.time = 0.0
        self.true_angle = 0.0
        self._noise_angle = 0.0
        self._since_reset = 0.0
        self._last_rate = 0.0
        self._overrun = False          # a step since the last sample was cut by the budget
        self._skipped_angle2 = 0.0     # sum of (rotation during skipped time)^2 since reset [rad^2]
        self._seed_generators()
        self._configure_noise()
        self._reacquire(draw=False)

    def _seed_generators(self) -> None:
        seed = int(self._params["seed"])
        self._rng = np.random.default_rng(seed)
        self._thermal_rng = np.random.default_rng([seed, THERMAL_STREAM])
        self._readout_rng = np.random.default_rng([seed, READOUT_STREAM])
        self._normals = rk.NormalStream(self._readout_rng)
        self._voltage_rng = np.random.default_rng([seed, VOLTAGE_STREAM])
        self._bias = BiasNoise(float(self._params["noise.bias_instability"]),
                               float(self._params["noise.rate_random_walk"]),
                               np.random.default_rng([seed, BIAS_STREAM]))

    def _configure_noise(self, voltage_flow=None) -> None:
        """Diffusion of the SDE and the pick-off chain for the current parameters/model
        (``voltage_flow``: the model's voltage sensitivity if already built)."""
        self._bias.configure(float(self._params["noise.bias_instability"]),
                             float(self._params["noise.rate_random_walk"]))
        self._arw = float(self._params["noise.angle_random_walk"])    # [rad/s^0.5]
        self._diffusion = thermal_diffusion(self._model, self._params)
        self._stepper.set_diffusion(self._diffusion, self._thermal_rng)
        v_n = float(self._params["excitation.voltage_noise_density"])
        # white one-sided density v_n: <dW(t) dW(t')> = (v_n^2 / 2) delta(t - t')
        if v_n > 0.0 and voltage_flow is None:
            voltage_flow = voltage_sensitivity(self._model)
        self._stepper.set_multiplicative(voltage_flow if v_n > 0.0 else None,
                                         v_n / math.sqrt(2.0), self._voltage_rng)
        coeffs = self._model.coefficients
        self._pickoff = PickoffChain.from_parameters(self._params, coeffs.omega,
                                                     self._model.system.nu,
                                                     coeffs.mode_number)
        eta2 = self._model.readout_eta ** 2
        bb = self._diffusion @ self._diffusion.T
        self._thermal_coef = float(bb[2, 2]) / eta2        # closed form: sigma^2 / eta^2
        self._angle_coef = self._pickoff.channel_variance / eta2
        self._floor = self._pickoff.amplitude_floor(DECAYED_AMPLITUDE)
        gain = self._pickoff.gain     # amplitude at the ADC full scale, squared (inf: never)
        clip = self._pickoff.full_scale / gain if gain > 0.0 else math.inf
        self._clip2 = clip * clip if clip < 1e150 else math.inf
        cfg = np.zeros(len(rk.CFG_FIELDS))
        cfg[rk.C_ETA] = self._model.readout_eta
        cfg[rk.C_MODE] = coeffs.mode_number
        cfg[rk.C_VAR] = self._pickoff.channel_variance
        cfg[rk.C_BW] = self._pickoff.bandwidth
        cfg[rk.C_FLOOR] = self._floor
        cfg[rk.C_CLIP2] = self._clip2
        cfg[rk.C_SETTLE] = self._pickoff.settling_time
        cfg[rk.C_THERMAL] = self._thermal_coef
        cfg[rk.C_ANGLE] = self._angle_coef
        cfg[rk.C_ARW] = float(self._params["noise.angle_random_walk"])
        cfg[rk.C_PUBLISH] = float(self._params["publish_rate"])
        cfg[rk.C_RANGE] = float(self._params["readout.output_range"])
        cfg[rk.C_UNMEASURED] = float(self._params["imu.unmeasured_axis_variance"])
        cfg[rk.C_OPEN_LOOP] = 1.0 if self._model.control is None else 0.0
        self._cfg = cfg
        self._rs[rk.S_FACTOR] = 1.0
        self._rs[rk.S_HAS_FACTOR_TIME] = 0.0

    def _reacquire(self, draw: bool = True) -> None:
        """State of the output after power-on / reset: start-up, estimate at zero; the angle
        is referenced on one estimate (``draw``; power-on: on the true state, no draw)."""
        self._x4[:] = self._stepper.state_tuple
        normals = self._normals
        normals.reserve(rk.DRAWS_PER_SAMPLE)
        rk.reacquire(self._cfg, self._rs, normals.buf, normals.cursor, self._x4, self.time,
                     1.0 if draw else 0.0, draw)

    # -- parameters ------------------------------------------------------------------------
    @property
    def params(self) -> ParameterSet:
        return self._params

    @property
    def model(self) -> GyroModel:
        return self._model

    @property
    def state(self) -> np.ndarray:
        return self._stepper.state

    @property
    def status(self) -> str:
        return self._stepper.status

    def validate(self, updates: Mapping[str, object]) -> ParameterSet:
        """The parameter set after ``updates`` (raises ParameterError, changes nothing)."""
        new = self._params.updated(updates)
        if "rate_input.profile" in updates:
            from .profiles import parse_profile  # noqa: PLC0415

            parse_profile(str(new["rate_input.profile"]), duration=None)
        return new

    @property
    def substeps(self) -> int:
        """RK4 sub-steps integrated so far (the compute budget's unit)."""
        return self._stepper.substeps

    @property
    def overruns(self) -> int:
        """Steps cut short by the compute budget so far."""
        return self._stepper.overruns

    @property
    def skipped_time(self) -> float:
        """Seconds of steps cut short that were not integrated [s]."""
        return self._stepper.skipped_time

    def check_budget(self, model: GyroModel | None = None,
                     params: ParameterSet | None = None) -> None:
        """Raise ParameterError (naming the parameters) when ``model`` under ``params``
        (default: the running ones) cannot keep real time in the node."""
        check_node_budget(self._model if model is None else model,
                          self._params if params is None else params)

    @staticmethod
    def needs_rebuild(old: ParameterSet, new: ParameterSet) -> bool:
        """True when the change touches the eigenproblem (slow: do it off the timer thread)."""
        return bool(old.changed_names(new) & STRUCTURE_NAMES)

    def prepare(self, new: ParameterSet) -> GyroModel:
        """Build the model for ``new`` (pure; safe to call from a worker thread)."""
        return self._model.retuned(new)

    def apply(self, new: ParameterSet, model: GyroModel | None = None) -> None:
        """Swap in ``new`` (and its prepared ``model``) between two steps."""
        model = model if model is not None else self.prepare(new)
        # what can still fail is built before anything changes (a failed apply leaves the
        # core as it was)
        voltage_flow = (voltage_sensitivity(model)
                        if float(new["excitation.voltage_noise_density"]) > 0.0 else None)
        old = self._params
        self._params, self._model = new, model
        self._stepper.set_flow(model.flow)
        self._stepper.set_control(model.control)      # loop states kept while it runs
        self._stepper.max_step = model.max_step
        eta = float(self._cfg[rk.C_ETA])
        if model.readout_eta != eta:     # new scale factor without a jump of the estimate
            if model.readout_eta == 0.0:
                raise ValueError("eta = 0: no rotation readout")
            rs = self._rs
            current = (rs[rk.S_UNWRAP] - rs[rk.S_THETA0]) / eta
            rs[rk.S_THETA0] = rs[rk.S_UNWRAP] - current * model.readout_eta
        if new["seed"] != old["seed"]:
            self._seed_generators()
            self._rs[rk.S_STARTED] = 0.0            # a new channel-noise realisation
            self._rs[rk.S_N0:rk.S_N3 + 1] = 0.0
        self._configure_noise(voltage_flow)

    # -- running -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Re-initialise the standing wave (initial.* parameters) and zero the angle estimate."""
        self._stepper.reset(self._model.initial_state())
        self._noise_angle = 0.0
        self._since_reset = 0.0
        self.true_angle = 0.0
        self._skipped_angle2 = 0.0
        self._reacquire()

    def place_pattern(self, modal_angle: float) -> None:
        """Turn the standing wave to the modal pattern angle ``modal_angle`` [rad] (amplitude,
        quadrature and phase against the pump kept) and re-reference the readout as after
        :meth:`reset`: the pattern placement of a calibration (a device moves the pattern
        with its forcer electrodes; modelled as an instantaneous rotation of the slow state).
        """
        from mrig_sim.dynamics.analytic import rotate_state  # noqa: PLC0415
        from mrig_sim.dynamics.orbital import orbital_elements  # noqa: PLC0415

        x = self._stepper.state
        turn = float(modal_angle) - orbital_elements(x).wrapped_angle
        self._stepper.reset(rotate_state(x, turn))
        self._reacquire()

    def advance(self, dt: float, rate: float, rate_end: float | None = None,
                max_substeps: int | None = None) -> str:
        """Integrate ``dt`` [s] with the true rate ``rate`` [rad/s] (ramped to ``rate_end``),
        with at most ``max_substeps`` RK4 sub-steps (None: unlimited; see the docstring)."""
        r1 = rate if rate_end is None else rate_end
        skipped0 = self._stepper.skipped_time
        status = self._stepper.step(dt, rate, r1, max_substeps)
        if status == "overrun":
            self._overrun = True
            skipped = self._stepper.skipped_time - skipped0
            self._skipped_angle2 += (max(abs(rate), abs(r1)) * skipped) ** 2
        self.time += dt
        self._since_reset += dt
        self.true_angle += 0.5 * (rate + r1) * dt
        self._last_rate = r1
        arw = self._arw
        if arw > 0.0 and dt > 0.0:
            self._noise_angle += arw * math.sqrt(dt) * float(self._rng.standard_normal())
        if self._bias.enabled:
            self._noise_angle += self._bias.advance(dt)       # datasheet bias terms
        return status

    def sample(self) -> Sample:
        """The sensor output now (call after :meth:`advance`); the arithmetic is
        :func:`mrig_sim.sensor.readout_kernel.sample_step` (the batch run's too)."""
        rate = self._last_rate
        contact = self._stepper.status == "contact"
        inp = self._inp
        inp[rk.I_TIME] = self.time
        inp[rk.I_SINCE] = self._since_reset
        inp[rk.I_NOISE] = self._noise_angle
        inp[rk.I_RATE] = rate
        inp[rk.I_SKIPPED2] = self._skipped_angle2
        inp[rk.I_CONTACT] = 1.0 if contact else 0.0
        inp[rk.I_OVERRUN] = 1.0 if self._overrun else 0.0
        if self._model.control is not None:
            inp[rk.I_IDEAL] = self._stepper.precession_rate(rate)
        x4, out, rs = self._x4, self._out, self._rs
        x4[:] = self._stepper.state_tuple
        coef = self._model.flow.packed()
        normals = self._normals
        normals.reserve(rk.DRAWS_PER_SAMPLE)
        zb, zc = normals.buf, normals.cursor
        if rk.sample_step(x4, inp, self._cfg, coef, rs, zb, zc, out, False):
            rs[rk.S_FACTOR] = angle_diffusion_factor(self._model.flow,
                                                     out[rk.O_AH:rk.O_AH + 4].copy(),
                                                     self._diffusion)
            rs[rk.S_HAS_FACTOR_TIME], rs[rk.S_FACTOR_TIME] = 1.0, self.time
            rk.sample_step(x4, inp, self._cfg, coef, rs, zb, zc, out, True)
        self._overrun = False
        return sample_from_output(out.tolist(), self.time, rate, self.true_angle)

    def control_saturated(self) -> list[str]:
        """Loops at a saturation limit now (empty in open loop or when none is)."""
        law = self._stepper.control
        return law.saturated(self._stepper.loop_state) if law is not None else []

    def control_state(self) -> dict:
        """The loops now (``simulate --json`` key ``control``): mode, set-point and filtered
        error [gap fraction], filtered quadrature [gap fraction], commands (u_A [1], u_Q
        [V^2]), the group voltages realising them [V] and the saturated loops."""
        law = self._stepper.control
        out: dict = {"mode": str(self._params["control.mode"])}
        if law is None:
            return out
        loop = self._stepper.loop_state
        u_a, u_q = law.commands(loop, self._stepper.state)
        dc, ac = law.group_voltages(self._stepper.state, loop)
        if law.compensation is not None:     # damping compensation (docs/model.md 17.8)
            ident, axis = law.identified_damping(loop)
            out |= {"damping_mismatch_identified": ident,
                    "damping_axis_identified_rad": axis,
                    "damping_compensation_command": law.compensation_command(
                        self._stepper.state, loop)}
        return out | {"amplitude_setpoint": law.setpoint,
                      "amplitude_error": float(loop[0]) - law.setpoint,
                      "quadrature_filtered": float(loop[1]), "pump_command": u_a,
                      "quadrature_command_v2": u_q, "group_dc_voltages_v": dc,
                      "group_meander_amplitudes_v": ac, "saturated": self.control_saturated()}

    def control_values(self) -> list[tuple[str, object]]:
        """Key-values of the control loops for /diagnostics."""
        from .control_row import residual_split  # noqa: PLC0415

        st = self.control_state()
        split, axis = residual_split(self._model)
        values: list[tuple[str, object]] = [
            ("control mode", st["mode"]),
            ("trim voltages [V]", " ".join(f"{float(v):.6g}" for v in
                                           self._params["excitation.trim_voltages"])),
            ("residual split [Hz]", split), ("residual split axis [rad]", axis)]
        if len(st) == 1:
            return values
        if "damping_mismatch_identified" in st:
            values += [("damping mismatch identified", st["damping_mismatch_identified"]),
                       ("damping axis identified [rad]", st["damping_axis_identified_rad"]),
                       ("damping compensation u_D", st["damping_compensation_command"])]
        return values + [
            ("amplitude setpoint", st["amplitude_setpoint"]),
            ("amplitude error (filtered)", st["amplitude_error"]),
            ("quadrature (filtered)", st["quadrature_filtered"]),
            ("pump command u_A", st["pump_command"]),
            ("quadrature command u_Q [V^2]", st["quadrature_command_v2"]),
            ("group DC voltages [V]", " ".join(f"{v:.6g}" for v in st["group_dc_voltages_v"])),
            ("group meander amplitudes [V]",
             " ".join(f"{v:.6g}" for v in st["group_meander_amplitudes_v"])),
            ("control saturated", " ".join(st["saturated"]) or "none")]

    def health(self, sample: Sample) -> Health:
        """OK / WARN / ERROR for a sample (see :func:`~mrig_sim.sensor.readout.assess_health`);
        ERROR ``overrun`` when the compute budget cut a step short."""
        health = assess_health(sample.reading, sample.status, self._model.rest_growth_rate,
                               sample.validity)
        saturated = self.control_saturated()
        if saturated and health.level == "OK":
            health = Health("WARN", health.messages)
        if saturated:
            health = Health(health.level, tuple(health.messages) + (
                f"control: {' and '.join(saturated)} loop saturated (actuator voltages at "
                f"the limit of the voltage range; the loop holds its command there)",))
        if sample.status != "overrun":
            return health
        return Health("ERROR", (f"overrun: the compute budget cut integration steps short "
                                f"({self.overruns} so far, {self.skipped_time:.3g} s not "
                                f"integrated); the output is not valid (see README, Compute "
                                f"budget)",) + tuple(health.messages))

