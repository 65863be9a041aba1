"""Offline (batch) runs written as rosbag2 bags: the node's bag without a ROS graph.

:func:`write_batch_bag` drives :class:`~mrig_sim.sensor.core.GyroCore` at the output rate
under a rate profile and writes what the node records (``mrig_sim/node/recorder.py``): the
same topics, types, QoS and message builders (:mod:`mrig_sim.node.messages`), so that an
offline bag and a node bag differ only in timing.

* Topics (root namespace): ``/imu`` every output sample, ``/resonator/orbit``,
  ``/resonator/pattern``, ``/resonator/rate``, ``/resonator/amplitudes``,
  ``/resonator/control`` (:mod:`mrig_sim.sensor.control_row`) at
  ``resonator_topics_rate`` (the node's rule, :class:`~mrig_sim.node.messages.RateDecimator`;
  every sample when it is at least the output rate); ``/diagnostics`` once per
  simulated second; ``/parameter_events`` one event with every parameter as
  ``new_parameters`` at t = 0 (the node writes the same when its bag opens); and the true
  input rate on ``/angular_rate`` (``geometry_msgs/msg/Vector3Stamped``, vector.z [rad/s],
  the QoS of the node's input subscription) -- the rate in effect from each sample on, as a
  perfect rate publisher would send it.
* Timing: sample k is stamped ``round(k * 1e9 / output_rate)`` ns (simulated time from 0).
  Sample 0 is the state at t = 0 before any step (as the node's first timer tick); each later
  sample follows one :meth:`GyroCore.advance` over the output interval, split at the
  profile's breakpoints exactly as the node's profile input does
  (:class:`mrig_sim.node.inputs.ProfileRateInput`).
* ``custom_data``: ``parameters`` (JSON of the full parameter set, ``publish_rate`` = the
  output rate), ``seed``, ``package_version``, ``node_name`` (``/mrig_gyro``),
  ``mrig_sim_source`` = ``simulate``, ``rate_profile``, ``duration``, ``output_rate``
  (and ``initial_state`` when a start state was given).
* Determinism: no wall-clock value is written anywhere; the same parameters (seed included),
  profile, duration and output rate give byte-identical message payloads, and a byte-identical
  ``.mcap`` when the bag directory has the same name (the name is in the MCAP metadata).

Output path: the float rows of every message are collected per simulated second
(:class:`~mrig_sim.node.recorder.StepBlock`, the same row functions as the node) and turned into
CDR payloads with numpy (:mod:`mrig_sim.recording.payloads`); no rclpy message object is built
per sample. As the node's recorder, the bag is flushed (an MCAP chunk ends) once per simulated
second, so an interrupted run leaves a recoverable bag (``python -m mrig_sim.recording BAG``).

A contact (the rim reaching the electrodes) does not stop the run: as on the node the state
stays frozen, messages keep coming and ``/diagnostics`` reports ERROR.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import mrig_sim
from mrig_sim.params import ParameterSet
from mrig_sim.params.values import NODE_NAME
from mrig_sim.sensor.control_row import control_row
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.profiles import RateProfile

from .writer import BagWriter

NS = 1_000_000_000
#: the node's fully qualified name in a batch bag (root namespace)
BATCH_NODE_NAME = "/" + NODE_NAME
#: source tag in ``custom_data`` (the node writes ``node``)
SOURCE = "simulate"


def qualified(name: str, namespace: str = "/") -> str:
    """Fully qualified topic name of a node topic (relative names join the namespace)."""
    if name.startswith("/"):
        return name
    return namespace.rstrip("/") + "/" + name


@dataclass(frozen=True)
class BatchRun:
    """What :func:`write_batch_bag` wrote."""

    path: Path
    samples: int
    messages: int
    duration: float
    output_rate: float
    status: str                       # ok | contact (stepper status at the end)
    final_estimated_angle: float      # [rad]
    final_true_angle: float           # [rad]
    bytes: int                        # size of the bag directory

    def summary(self) -> dict:
        return {"bag": str(self.path), "samples": self.samples, "messages": self.messages,
                "duration_s": self.duration, "output_rate_hz": self.output_rate,
                "status": self.status, "estimated_angle_rad": self.final_estimated_angle,
                "true_angle_rad": self.final_true_angle, "bag_bytes": self.bytes}


def _with_initial_state(model, state: np.ndarray):
    """A copy of ``model`` whose :meth:`initial_state` is ``state`` (public API only)."""
    x0 = np.array(state, dtype=float)

    class StartState(type(model)):
        def initial_state(self) -> np.ndarray:
            return x0.copy()

    return StartState(**{f.name: getattr(model, f.name) for f in dataclasses.fields(model)})


def batch_custom_data(params: ParameterSet, profile: RateProfile, duration: float,
                      output_rate: float) -> dict[str, str]:
    """The ``custom_data`` of a batch bag (see the module docstring)."""
    from mrig_sim.node.parameters import parameters_json  # noqa: PLC0415

    return {
        "parameters": parameters_json(params),
        "seed": str(params["seed"]),
        "package_version": mrig_sim.__version__,
        "mrig_sim_source": SOURCE,
        "node_name": BATCH_NODE_NAME,
        "rate_profile": profile.spec,
        "duration": repr(float(duration)),
        "output_rate": repr(float(output_rate)),
    }


def _diagnostic_values(core: GyroCore, sample, published: int) -> list[tuple[str, object]]:
    from mrig_sim.node.messages import resonator_values  # noqa: PLC0415

    params = core.params
    return resonator_values(sample, params, core.model) + core.control_values() + [
        ("rate input source", "profile"),
        ("rate input", str(params["rate_input.profile"])),
        ("imu published", published),
        ("publish rate [Hz]", float(params["publish_rate"])),
        ("recording", "batch (mrig-sim simulate)"),
    ]


def _open_topics(writer: BagWriter, names: Mapping[str, str], in_spec, node_name: str,
                 pset: ParameterSet) -> int:
    """Add a batch bag's topics (the node's, /parameter_events, the rate input) and write the
    parameter event of t = 0; returns the number of messages written (1)."""
    from mrig_sim.node.messages import (  # noqa: PLC0415
        PARAMETER_EVENTS,
        TOPICS,
        parameter_event_message,
    )
    for key, spec in TOPICS.items():
        writer.add_topic(names[key], spec.type_name, spec.bag_qos())
    writer.add_topic(PARAMETER_EVENTS.name, PARAMETER_EVENTS.type_name,
                     PARAMETER_EVENTS.bag_qos())
    writer.add_topic(names["angular_rate"], in_spec.type_name, in_spec.bag_qos())
    writer.write(PARAMETER_EVENTS.name, parameter_event_message(node_name, 0, new=dict(pset)), 0)
    return 1


def write_batch_bag(path: str | Path, params: Mapping[str, object], profile: RateProfile,
                    duration: float, output_rate: float | None = None, *,
                    progress: Callable[[float], None] | None = None,
                    initial_state: Sequence[float] | None = None,
                    changes: Sequence[tuple[float, Mapping[str, object]]] = (),
                    namespace: str = "/", compression: str = "zstd") -> BatchRun:
    """Run the gyro for ``duration`` s under ``profile`` and record a bag at ``path``.

    ``output_rate`` [Hz] defaults to the ``publish_rate`` parameter; when given, it replaces
    ``publish_rate`` in the recorded parameters (the model's variances use it, as on the node).
    ``initial_state`` (a, m, b, n) starts from that slow state instead of the ``initial.*``
    standing wave (e.g. an elliptic orbit with a large quadrature; recorded in custom_data).
    ``changes`` = ``[(t, {name: value}), ...]``: parameter changes as a user would make them
    on the running node; ``t`` is rounded to the nearest output sample; each change is
    validated up front, recorded as a ParameterEvent (``changed_parameters``) stamped ``t``
    and applied from ``t`` on (the interval ending at ``t`` still runs with the old values).
    ``namespace`` puts the node's relative topics (and its name) in a namespace, as
    ``--ros-args -r __ns:=/NS`` does on the node.
    ``progress`` is called with the simulated time after every sample. ``path`` must not
    exist (:class:`~mrig_sim.recording.BagExistsError`). Raises ``ValueError`` for a bad
    duration or rate, :class:`~mrig_sim.params.ParameterError` for a bad parameter.
    """
    from mrig_sim.node.inputs import ProfileRateInput  # noqa: PLC0415
    from mrig_sim.node.messages import (  # noqa: PLC0415
        PARAMETER_EVENTS,
        RATE_INPUT_TYPES,
        TOPICS,
        RateDecimator,
        diagnostics_message,
        imu_row,
        parameter_event_message,
        state_rows,
    )
    from mrig_sim.node.recorder import StepBlock  # noqa: PLC0415

    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {duration!r}")
    pset = params if isinstance(params, ParameterSet) else ParameterSet(params)
    if output_rate is None:
        output_rate = float(pset["publish_rate"])
    if not (math.isfinite(output_rate) and output_rate > 0):
        raise ValueError(f"--output-rate must be a positive frequency in Hz, got {output_rate!r}")
    updates = {"publish_rate": float(output_rate), "rate_input.source": "profile",
               "rate_input.profile": profile.spec}
    pset = pset.updated(updates)    # ParameterError if outside the publish_rate range
    n_out = int(math.floor(duration * output_rate + 1e-9))
    if n_out < 1:
        raise ValueError(f"--duration {duration:g} s is shorter than one output interval "
                         f"(1/{output_rate:g} Hz)")

    core = GyroCore(pset)
    if not namespace.startswith("/"):
        raise ValueError(f"namespace must start with '/', got {namespace!r}")
    node_name = qualified(NODE_NAME, namespace)
    custom = batch_custom_data(pset, profile, duration, output_rate)
    custom["node_name"] = node_name
    if initial_state is not None:
        x0 = np.asarray(initial_state, dtype=float)
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"initial_state must be 4 finite numbers (a, m, b, n), got "
                             f"{initial_state!r}")
        core.apply(pset, _with_initial_state(core.model, x0))
        core.reset()
        custom["initial_state"] = json.dumps([float(v) for v in x0])

    period_ns = NS / output_rate
    schedule = []
    check = pset
    for when, upd in sorted(changes, key=lambda c: c[0]):
        if not (math.isfinite(when) and 0.0 <= when <= duration):
            raise ValueError(f"parameter change at t = {when!r} s is outside the run "
                             f"[0, {duration:g}] s")
        if any(k in upd for k in ("publish_rate", "rate_input.source", "rate_input.profile")):
            raise ValueError("a batch run cannot change publish_rate or the rate input")
        check = check.updated(dict(upd))           # ParameterError: refused up front
        k_when = int(round(when * output_rate))               # onto the output grid
        typed = {k: check[k] for k in upd}                     # 12 -> 12.0 for a float
        schedule.append((int(round(k_when * period_ns)), typed))
    pending, unrecorded = list(schedule), list(schedule)

    from mrig_sim.sensor.batch_readout import supported  # noqa: PLC0415
    from mrig_sim.sensor.run import per_sample_forced  # noqa: PLC0415

    if (not schedule and initial_state is None and not per_sample_forced()
            and supported(core.model, pset) is None):
        return _write_blocks(path, pset, profile, duration, output_rate, core, custom,
                             namespace, compression, progress)
    source = ProfileRateInput(profile, origin=0.0)
    in_spec = RATE_INPUT_TYPES["vector3_stamped"].spec
    names = {key: qualified(spec.name, namespace) for key, spec in TOPICS.items()}
    names["angular_rate"] = qualified(in_spec.name, namespace)
    types = {key: spec.type_name for key, spec in TOPICS.items()}
    types["angular_rate"] = in_spec.type_name
    frame_id = str(pset["frame_id"])
    resonator_due = RateDecimator(float(pset["resonator_topics_rate"]), float(output_rate))
    layouts: dict = {}

    writer = BagWriter(path, custom_data=custom, compression=compression)
    count = 0
    block = StepBlock(frame_id)

    def write_block(frame: str) -> int:
        nonlocal block
        written = 0
        for key, payloads, stamps in block.payloads(types, layouts):
            writer.write_block(names[key], payloads, stamps)
            written += len(payloads)
        block = StepBlock(frame)
        return written

    try:
        count += _open_topics(writer, names, in_spec, node_name, pset)
        t_prev = 0.0
        for k in range(n_out + 1):
            t_ns = int(round(k * period_ns))
            t = t_ns / NS
            while k > 0 and pending and pending[0][0] <= int(round((k - 1) * period_ns)):
                core.apply(core.validate(pending.pop(0)[1]))     # at the step boundary
            while unrecorded and unrecorded[0][0] <= t_ns:
                when_ns, upd = unrecorded.pop(0)
                writer.write(PARAMETER_EVENTS.name,
                             parameter_event_message(node_name, when_ns, changed=upd),
                             when_ns)
                count += 1
            if k > 0:
                for t0, t1, r0, r1 in source.segments(t_prev, t):
                    core.advance(t1 - t0, r0, r1)
            t_prev = t
            sample = core.sample()
            params = core.params
            if str(params["frame_id"]) != block.frame_id:        # a --change of frame_id
                count += write_block(str(params["frame_id"]))
            if float(params["resonator_topics_rate"]) != resonator_due.rate:
                resonator_due.set_rates(float(params["resonator_topics_rate"]), output_rate)
            block.add("imu", t_ns, imu_row(sample, float(params["imu.unmeasured_axis_variance"]),
                                           float(params["imu.angular_velocity_variance"])))
            if resonator_due.due(t_ns):
                for key, row in state_rows(sample, core.state).items():
                    block.add(key, t_ns, row)
                block.add("control", t_ns, control_row(core))
            block.add("angular_rate", t_ns, (0.0, 0.0, float(profile.rate(t))))
            if k > 0 and t_ns // NS > int(round((k - 1) * period_ns)) // NS:
                count += write_block(block.frame_id)
                health = core.health(sample)
                msg = diagnostics_message(t_ns, health.level, health.message,
                                          _diagnostic_values(core, sample, k + 1))
                writer.write(names["diagnostics"], msg, t_ns)
                count += 1
                writer.flush()        # one chunk per simulated second, as the node's recorder
            if progress is not None:
                progress(t)
        count += write_block(block.frame_id)
    finally:
        writer.close()
    size = sum(p.stat().st_size for p in Path(writer.path).iterdir() if p.is_file())
    return BatchRun(path=Path(writer.path), samples=n_out + 1, messages=count,
                    duration=n_out / output_rate, output_rate=float(output_rate),
                    status=core.status, final_estimated_angle=float(sample.reading.estimated_angle),
                    final_true_angle=float(sample.true_angle), bytes=size)


def _write_blocks(path: str | Path, pset: ParameterSet, profile: RateProfile,
                  duration: float, output_rate: float, core: GyroCore, custom: dict,
                  namespace: str, compression: str,
                  progress: Callable[[float], None] | None) -> BatchRun:
    """:func:`write_batch_bag` from the compiled whole run
    (:class:`~mrig_sim.sensor.batch_readout.BatchSamples`): every message's float rows built
    as arrays, per simulated second, then CDR payloads with numpy -- the same messages in the
    same order as the per-sample loop (byte-identical bags, ``test/test_batch_readout.py``)."""
    from mrig_sim.node.messages import (  # noqa: PLC0415
        RATE_INPUT_TYPES,
        TOPICS,
        diagnostics_message,
    )
    from mrig_sim.recording.payloads import StampedLayout  # noqa: PLC0415
    from mrig_sim.sensor import readout_kernel as rk  # noqa: PLC0415
    from mrig_sim.sensor.batch_readout import (  # noqa: PLC0415
        BLOCK_SAMPLES,
        BatchSamples,
        imu_rows,
        profile_rates,
        resonator_rows,
    )
    from mrig_sim.sensor.core import sample_from_output  # noqa: PLC0415

    run = BatchSamples(pset, profile, duration, output_rate, model=core.model)
    core = run.core
    node_name = custom["node_name"]
    in_spec = RATE_INPUT_TYPES["vector3_stamped"].spec
    names = {key: qualified(spec.name, namespace) for key, spec in TOPICS.items()}
    names["angular_rate"] = qualified(in_spec.name, namespace)
    types = {key: spec.type_name for key, spec in TOPICS.items()}
    types["angular_rate"] = in_spec.type_name
    frame_id = str(pset["frame_id"])
    layouts = {key: StampedLayout.of(types[key], frame_id)
               for key in ("imu", "orbit", "pattern", "rate", "amplitudes", "control",
                           "angular_rate")}
    stamps = run.stamps_ns
    n_all = len(stamps)
    # the node's RateDecimator over the whole run: the first sample of each period
    res_rate = float(pset["resonator_topics_rate"])
    if res_rate >= output_rate:
        due = np.ones(n_all, dtype=bool)
    else:
        index = np.floor(stamps * 1e-9 * res_rate + 1e-6)
        due = np.concatenate(([True], index[1:] != index[:-1]))
    # a block of messages ends (chunk, diagnostics) at each sample of a new second
    sec = stamps // NS
    boundary = np.nonzero(sec[1:] > sec[:-1])[0] + 1
    second_ends = [int(b) + 1 for b in boundary]
    if not second_ends or second_ends[-1] != n_all:
        second_ends.append(n_all)
    ends, last_end = [], 0
    for e in second_ends:               # sample blocks of whole seconds, ~BLOCK_SAMPLES each
        if e - last_end >= BLOCK_SAMPLES or e == n_all:
            ends.append(e)
            last_end = e
    unmeasured = float(pset["imu.unmeasured_axis_variance"])
    override = float(pset["imu.angular_velocity_variance"])
    control = np.array([control_row(core)])
    is_boundary = np.zeros(n_all, dtype=bool)
    is_boundary[boundary] = True
    count = 0
    last_out = None
    status = "ok"
    writer = BagWriter(path, custom_data=custom, compression=compression)
    try:
        count += _open_topics(writer, names, in_spec, node_name, pset)
        for block in run.blocks(ends=ends):
            k0, n = block.k0, len(block.stamps_ns)
            imu = imu_rows(block.outputs, unmeasured, override)
            orbit, pattern, rate, amps = resonator_rows(block.state, block.inputs,
                                                        block.outputs)
            ang = np.zeros((n, 3))
            ang[:, 2] = profile_rates(profile, block.stamps_ns / NS)
            if block.contact.any():
                status = "contact"
            local_ends = [e - k0 for e in second_ends if k0 < e <= k0 + n]
            i0 = 0
            for i1 in local_ends:
                st = block.stamps_ns[i0:i1]
                sel = np.nonzero(due[k0 + i0:k0 + i1])[0] + i0
                res = [("orbit", orbit[sel]), ("pattern", pattern[sel]), ("rate", rate[sel]),
                       ("amplitudes", amps[sel]),
                       ("control", np.repeat(control, len(sel), axis=0))]
                order = [("imu", st, imu[i0:i1])]
                angular = [("angular_rate", st, ang[i0:i1])]
                res_items = [(k, block.stamps_ns[sel], v) for k, v in res] if len(sel) else []
                order += (res_items + angular) if due[k0 + i0] else (angular + res_items)
                for key, t_ns, rows in order:
                    writer.write_block(names[key], layouts[key].build_block(t_ns, rows), t_ns)
                    count += len(t_ns)
                k = k0 + i1 - 1
                o = block.outputs[i1 - 1]
                if is_boundary[k]:
                    t_ns = int(stamps[k])
                    sample = sample_from_output(o.tolist(), float(block.inputs[i1 - 1, rk.I_TIME]),
                                                float(block.inputs[i1 - 1, rk.I_RATE]),
                                                float(block.true_angle[i1 - 1]))
                    health = core.health(sample)
                    msg = diagnostics_message(t_ns, health.level, health.message,
                                              _diagnostic_values(core, sample, k + 1))
                    writer.write(names["diagnostics"], msg, t_ns)
                    count += 1
                    writer.flush()     # one chunk per simulated second, as the node's recorder
                if progress is not None:
                    progress(float(stamps[k]) / NS)
                i0 = i1
            last_out = (float(block.outputs[-1, rk.O_ANGLE]), float(block.true_angle[-1]))
    finally:
        writer.close()
    size = sum(p.stat().st_size for p in Path(writer.path).iterdir() if p.is_file())
    return BatchRun(path=Path(writer.path), samples=n_all, messages=count,
                    duration=(n_all - 1) / output_rate, output_rate=float(output_rate),
                    status=status, final_estimated_angle=last_out[0],
                    final_true_angle=last_out[1], bytes=size)
