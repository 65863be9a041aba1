"""``GyroNode``: the ROS 2 shell around :class:`mrig_sim.sensor.core.GyroCore` (no physics here).

The step (``publish_rate`` Hz; on the wall clock a thread with absolute deadlines and grid
stamps, under ``use_sim_time`` an rclpy timer: :mod:`.tick_driver`) does: apply accepted parameter
changes (a structure change is prepared in a worker process, :mod:`.rebuild`, and swapped in
at the first tick after it is ready; other changes are applied inline, ~1-4 ms), turn
the clock advance into an integration interval (:class:`~mrig_sim.node.inputs.StepClock`:
nothing while /clock is paused, a sim-time jump clamped to ``time.max_jump`` -- but never to
less than three publish periods, so that a slow ``publish_rate`` is not clamped on every tick;
on the wall clock only stalls longer than 10 s are clamped), integrate the true rate over it
piecewise (messages take effect at their arrival time), sample the sensor and publish
(and record) the messages built by :mod:`mrig_sim.node.messages`. A 1 Hz timer on the steady
clock publishes ``/diagnostics`` (also while sim time is paused) and flushes the bag.

Parameters are declared from the schema (:mod:`mrig_sim.node.parameters`); the on-set callback
validates a whole request against the latest accepted set (atomic: one bad value rejects the
request, nothing changes) and returns the :class:`~mrig_sim.params.ParameterError` message
(which names the parameter and its range) as the reason. Out-of-range, NaN and wrong-typed values
are caught before rclpy's own descriptor checks by a pre-set callback with the same validation
(so every reason names the parameter and its range); integers given for float parameters are
converted; unknown and empty names are refused with a reason naming them. A change is checked
against the compute budget before the answer, a structure change is pre-checked by scaling and
then built in the worker (:mod:`.parameter_rules`). The ``angular_rate`` subscription lives in
:mod:`.rate_subscription`.

Compute budget (:mod:`mrig_sim.dynamics.budget`): a tick integrates at most
``MAX_SUBSTEPS_PER_TICK`` RK4 sub-steps; a tick that needs more is cut short (``overrun``:
ERROR in /diagnostics, the 'not measured' rate variance, time still advances), so that the
parameter services and SIGINT are never blocked for more than ~0.3 s.

Service ``~/reset`` (std_srvs/Trigger): re-initialise the standing wave and zero the angle.
Service ``~/balance`` (std_srvs/Trigger): identify the drift from the readout and apply the
trims while the Imu keeps publishing (:mod:`.balance_service`).
"""

from __future__ import annotations

import threading
import time
import traceback
from pathlib import Path

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from mrig_sim.params import (
    ALL_SPECS,
    SPECS_BY_NAME,
    ParameterError,
    ParameterSet,
    validate_value,
)
from mrig_sim.dynamics.budget import MAX_SUBSTEPS_PER_TICK
from mrig_sim.params.values import NODE_NAME
from mrig_sim.recording import RecordingError
from mrig_sim.sensor.budget import model_cost
from mrig_sim.sensor.control_row import control_row
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.errors import ProfileError
from mrig_sim.sensor.profiles import parse_profile

from .balance_service import BalanceService
from .parameter_rules import ParameterRules
from .rate_subscription import RateSubscription
from .inputs import InputLossMonitor, StepClock, TopicRateInput
from .messages import (
    RESONATOR_KEYS,
    TOPICS,
    RateDecimator,
    SampleMessages,
    diagnostics_message,
    imu_row,
    resonator_values,
    state_rows,
    worst_level,
)
from .parameters import coerce_overrides, declarations, schema_updates
from .qos import check_node_overrides, imu_qos, overriding_options
from .raw_imu import ImuPayload
from .rebuild import Rebuilder, RebuildWorkerError
from .recorder import NodeRecorder
from .tick_driver import INPUT_KEEPER_PERIOD, TickDriver
from .ticker import DeadlineTicker

_THROTTLE = 2.0  # s between repeated warnings of one kind


def _period(params) -> float:
    return 1.0 / float(params["publish_rate"])


#: a clock step is clamped to max(time.max_jump, this many publish periods)
MIN_JUMP_PERIODS = 3.0


#: on the wall clock only a stall longer than this is clamped (a suspended machine); shorter
#: stalls of an overloaded process are integrated in full, since the body really turned
WALL_CLOCK_MAX_JUMP = 10.0


def _max_jump(params, sim_time: bool = True) -> float:
    limit = max(float(params["time.max_jump"]), MIN_JUMP_PERIODS * _period(params))
    return limit if sim_time else max(limit, WALL_CLOCK_MAX_JUMP)


class GyroNode(TickDriver, RateSubscription, ParameterRules, Node):
    """The ``mrig_gyro`` node (see the module docstring). Raises ParameterError / ProfileError
    from the constructor when the start parameters are invalid."""

    def __init__(self, **kwargs) -> None:
        # the step runs on its own thread (wall clock, :mod:`.ticker`): every executor callback
        # of this node (services -- the parameter services too --, subscriptions, timers;
        # create_* below) and the parameter callbacks hold this lock, so they never run
        # during a step (re-entrant: a step may set parameters, _rebuild_failed)
        self._lock = threading.RLock()
        self._callbacks_waiting = 0
        self._ticker: DeadlineTicker | None = None
        self._step_timer = None
        super().__init__(NODE_NAME, **kwargs)
        overrides = getattr(self, "_parameter_overrides", None)
        if isinstance(overrides, dict):
            coerce_overrides(overrides)
            unknown = sorted(n for n in overrides if n not in SPECS_BY_NAME
                             and n != "use_sim_time" and not n.startswith("qos_overrides."))
            for name in unknown:
                self.get_logger().warning(f"ignoring unknown parameter {name!r} (not in the "
                                          f"schema; 'mrig-sim params' lists the names)")
            for name, param in overrides.items():      # our messages, before rclpy's checks
                if name in SPECS_BY_NAME:
                    validate_value(SPECS_BY_NAME[name], param.value)
            for warning in check_node_overrides(self, overrides):   # qos_overrides.*
                self.get_logger().warning(warning)
        self.declare_parameters("", declarations())
        params = ParameterSet({s.name: self.get_parameter(s.name).value for s in ALL_SPECS})
        if params["rate_input.source"] == "profile":
            parse_profile(str(params["rate_input.profile"]), duration=None)

        self._core = GyroCore(params)
        self._core.check_budget()      # ParameterError (exit 2) when it cannot keep real time
        self._target = params          # latest accepted parameter set
        self._prepared = None          # (params, model) built by the on-set callback
        self._pending_note = ""        # the accepted structure change being rebuilt
        self._reverting = False
        self._applied = params         # what the core runs with
        self._rebuild = None           # (params, future, t_start) of a structure change
        self._rebuilder = Rebuilder()
        self._rebuilder.warm_up(self._core.model, params)   # one-off worker costs at start-up
        self._tick_ns = 0              # header stamp of the tick being run
        self._rebuild_submit_ns = 0    # stamp of the tick that submitted the running rebuild
        self._last_rebuild_ticks = (0, 0)   # (submit, commit) tick stamps of the last rebuild
        self._last_rebuild_s = 0.0
        self._rebuilds = 0
        self._rebuild_error = ""
        self._changes_applied = 0
        self._step_error = ""
        self._callback_error = ""
        self._published = 0
        self._last_sample = None
        self._origin: float | None = None
        self._dropped_reported = 0
        self._closed = False
        self._overruns_reported = 0
        self._lost_reported = 0
        self._overrun_logged = 0
        self._stale_inputs = 0

        clock = self.get_clock()
        self._steps = StepClock(_max_jump(params, self._sim_time()), clock.now().nanoseconds)
        self._messages = SampleMessages()
        self._imu_payload = ImuPayload()
        self._resonator_due = RateDecimator(float(params["resonator_topics_rate"]),
                                            float(params["publish_rate"]))
        self._pubs = {key: self.create_publisher(spec.msg_class, spec.name, spec.rclpy_qos())
                      for key, spec in TOPICS.items() if key != "imu"}
        # REP 2003 sensor-driver QoS, overridable via qos_overrides./<ns>/imu.publisher.*
        self._pubs["imu"] = self.create_publisher(TOPICS["imu"].msg_class, TOPICS["imu"].name,
                                                  imu_qos(),
                                                  qos_overriding_options=overriding_options())
        self._fqn = self.get_fully_qualified_name()
        self._sub = None
        self._input_type = None
        self._topic_input = TopicRateInput(float(params["rate_input.timeout"]),
                                           float(params["rate_input.max_rate"]))
        self._profile_input = None
        self._loss = InputLossMonitor()
        self._want_input = None
        self._input_retry_at = 0.0
        self._setup_input(params)
        self.create_service(Trigger, "~/reset", self._on_reset)

        self._recorder: NodeRecorder | None = None
        if params["recording.enabled"]:
            self._recorder = self._open_recording(params)   # RecordingError/OSError: fatal

        self._pre_reject: str | None = None
        self.add_pre_set_parameters_callback(self._locked(self._pre_set_parameters))
        self.add_on_set_parameters_callback(self._locked(self._on_set_parameters))
        self._input_setup_due = None   # a rate_input change accepted on the deadline thread
        self._select_driver()          # the deadline thread, or the rclpy timer (use_sim_time)
        self.create_timer(INPUT_KEEPER_PERIOD, self._guarded(self._on_input_keeper),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._diag_timer = self.create_timer(1.0, self._guarded(self._on_diagnostics),
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._balance = BalanceService(self)     # last: it starts a thread
        self.get_logger().info(
            f"mrig_gyro up: {params['publish_rate']:g} Hz on {self._pubs['imu'].topic_name}, "
            f"rate input {params['rate_input.source']}"
            + (f" ({self._sub.topic_name}, {params['rate_input.type']})" if self._sub else
               f" ({params['rate_input.profile']})")
            + (f", recording to {self._recorder.path}" if self._recorder else ""))

    def _guarded(self, callback):
        """Run ``callback``; an unexpected exception is logged and reported in /diagnostics
        (ERROR) instead of ending the node."""
        def run(*args):
            try:
                callback(*args)
            except Exception as exc:  # noqa: BLE001
                where = traceback.extract_tb(exc.__traceback__)[-1]
                self._callback_error = (f"{callback.__name__} failed: {type(exc).__name__}: "
                                        f"{exc} (at {Path(where.filename).name}:{where.lineno})")
                self.get_logger().error(self._callback_error, throttle_duration_sec=_THROTTLE)
        return run

    # -- accessors (tests, tools) ------------------------------------------------------------
    @property
    def core(self) -> GyroCore:
        return self._core

    @property
    def published_count(self) -> int:
        return self._published

    # -- input -------------------------------------------------------------------------------
    # -- the step ----------------------------------------------------------------------------
    def _on_step(self, now_ns: int | None = None) -> None:
        """One step stamped ``now_ns`` (the deadline thread's grid), or now (rclpy timer)."""
        if now_ns is None:
            now_ns = self.get_clock().now().nanoseconds
        tick = self._steps.tick(now_ns)
        if tick is None:
            return                      # clock did not move (paused sim time)
        self._tick_ns = now_ns
        self._apply_pending()
        if self._sub is None and self._want_input is not None and not self._on_tick_thread():
            self._ensure_input()        # on the deadline thread: _on_input_keeper does it
        if self._origin is None:
            self._origin = tick.t1
            self._topic_input.origin = tick.t1
            if self._profile_input is not None:
                self._profile_input.origin = tick.t1
        if tick.clamped > 0.0:
            self.get_logger().warning(
                f"clock jumped {tick.clamped + tick.dt:.3f} s; integrating only the last "
                f"{tick.dt:g} s (time.max_jump)", throttle_duration_sec=_THROTTLE)
        elif tick.backwards > 0.0:
            self.get_logger().warning(f"clock went back {tick.backwards:.3f} s; re-anchored",
                                      throttle_duration_sec=_THROTTLE)
        source = self._profile_input if self._profile_input is not None else self._topic_input
        core = self._core
        if tick.dt > 0.0:
            try:
                budget = MAX_SUBSTEPS_PER_TICK      # the hard cap per tick (compute budget)
                for t0, t1, r0, r1 in source.segments(tick.t0, tick.t1):
                    used = core.substeps
                    core.advance(t1 - t0, r0, r1, max_substeps=budget)
                    budget = max(0, budget - (core.substeps - used))
            except Exception as exc:  # noqa: BLE001  (keep publishing; reported in diagnostics)
                self._step_error = f"integration failed: {exc}"
                self.get_logger().error(self._step_error, throttle_duration_sec=_THROTTLE)
            if core.overruns > self._overrun_logged:
                self._overrun_logged = core.overruns
                self.get_logger().error(
                    f"overrun: a tick needed more than {MAX_SUBSTEPS_PER_TICK} RK4 sub-steps; "
                    f"{core.skipped_time:.3g} s not integrated so far (output not valid)",
                    throttle_duration_sec=_THROTTLE)
        sample = core.sample()
        self._last_sample = sample
        params = core.params
        due = self._resonator_due.due(now_ns)
        frame_id = str(params["frame_id"])
        # the Imu as CDR bytes from its float row (raw_imu: the recorder's layout, no message
        # object); the same row goes to the bag
        row = imu_row(sample, float(params["imu.unmeasured_axis_variance"]),
                      float(params["imu.angular_velocity_variance"]))
        self._pubs["imu"].publish(self._imu_payload.build(now_ns, frame_id, row))
        control = None
        if due:
            if self._recorder is not None or self._pubs["control"].get_subscription_count():
                control = control_row(core)     # resonator/control: built only when used
            msgs = self._messages.fill(sample, core.state, params, now_ns, resonator=True,
                                       control=control)
            for key in RESONATOR_KEYS:
                pub = self._pubs[key]
                # nobody listening: skip the DDS send (recording is unaffected)
                if key in msgs and pub.get_subscription_count() > 0:
                    pub.publish(msgs[key])
        rec = self._recorder
        if rec is not None:       # float rows only; the bag writer thread builds the CDR
            rec.record_step(now_ns, frame_id, row,
                            state_rows(sample, core.state) | {"control": control}
                            if due and control is not None else None)
        self._published += 1

    # -- parameters --------------------------------------------------------------------------
    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate the whole request (atomic); side effects only when it is accepted."""
        if self._reverting:            # _rebuild_failed puts the running values back
            return SetParametersResult(successful=True)
        if self._pre_reject is not None:
            reason, self._pre_reject = self._pre_reject, None
            return SetParametersResult(successful=False, reason=reason)
        updates = schema_updates(parameters)
        if not updates:
            return SetParametersResult(successful=True)
        old = self._target
        try:
            new = old.updated(updates)
            if new["rate_input.source"] == "profile" and (
                    "rate_input.profile" in updates or "rate_input.source" in updates):
                parse_profile(str(new["rate_input.profile"]), duration=None)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except ProfileError as exc:
            return SetParametersResult(successful=False, reason=f"rate_input.profile: {exc}")
        reason = self._recording_rule(old, new)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        pending, reason = self._model_rule(new)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        now_ns = self.get_clock().now().nanoseconds
        if new["recording.enabled"] and not old["recording.enabled"]:
            try:
                self._recorder = self._open_recording(new)
            except (RecordingError, OSError) as exc:
                return SetParametersResult(successful=False,
                                           reason=f"recording.enabled: cannot open the bag: {exc}")
        self._target = new
        if self._recorder is not None:
            self._recorder.write_parameter_event(now_ns, changed={
                p.name: list(p.value) if hasattr(p.value, "__len__")
                and not isinstance(p.value, str) else p.value for p in parameters})
        if old["recording.enabled"] and not new["recording.enabled"]:
            self._close_recording()
        if pending:
            self.get_logger().info(pending)
            self._pending_note = pending
        return SetParametersResult(successful=True, reason=pending)

    def _recording_rule(self, old, new) -> str:
        if not (old["recording.enabled"] and new["recording.enabled"]):
            return ""
        if new["recording.path"] != old["recording.path"]:
            return ("recording.path: cannot change while recording (set recording.enabled "
                    "to false first)")
        if self._sub is not None and new["rate_input.source"] == "topic" and (
                new["rate_input.type"] != old["rate_input.type"]):
            return ("rate_input.type: cannot change while recording (a bag topic has one "
                    "type); set recording.enabled to false first")
        return ""

    def _apply_pending(self) -> None:
        """Bring the core to the latest accepted set (called at a step boundary)."""
        core = self._core
        if self._rebuild is not None:
            params, future, started = self._rebuild
            if not future.done():
                return
            self._rebuild = None
            try:
                model = future.result()
            except RebuildWorkerError:
                self.get_logger().warning("model rebuild worker process died; using a thread")
                self._rebuilder.fall_back()
                self._rebuild = (params, self._rebuilder.submit(self._core.model, params),
                                 started)
                return
            except Exception as exc:  # noqa: BLE001
                self._rebuild_failed(params, exc)
                return
            try:
                self._core.check_budget(model, params)
            except ParameterError as exc:
                self._rebuild_failed(params, exc)
                return
            self._last_rebuild_s = time.monotonic() - started
            self._last_rebuild_ticks = (self._rebuild_submit_ns, self._tick_ns)
            self._rebuilds += 1
            self._rebuild_error = ""
            self._safe_commit(params, model)
        target = self._target
        if target is self._applied:
            return
        if core.needs_rebuild(self._applied, target):
            self._rebuild = (target, self._rebuilder.submit(core.model, target), time.monotonic())
            self._rebuild_submit_ns = self._tick_ns
            return
        names = self._applied.changed_names(target)
        only_node = all(SPECS_BY_NAME[n].group == "node" for n in names)
        prepared = self._prepared
        model = core.model if only_node else (
            prepared[1] if prepared is not None and prepared[0] is target else None)
        self._prepared = None
        if model is None:       # accepted while a rebuild was pending: checked only now
            try:
                model = core.prepare(target)
                core.check_budget(model, target)
            except Exception as exc:  # noqa: BLE001  (ParameterError, pull-in ValueError, ...)
                self._rebuild_failed(target, exc)
                return
        self._safe_commit(target, model)

    def _safe_commit(self, new: ParameterSet, model) -> None:
        """:meth:`_commit`; a failure in it (``GyroCore.apply`` builds what can fail before
        it changes anything) reverts the change like a failed rebuild, instead of raising in
        the tick and retrying it every tick."""
        try:
            self._commit(new, model)
        except Exception as exc:  # noqa: BLE001  (ParameterError, ValueError, ...)
            self._rebuild_failed(new, exc)

    def _commit(self, new: ParameterSet, model) -> None:
        old = self._applied
        self._core.apply(new, model)
        self._applied = new
        self._changes_applied += 1
        changed = old.changed_names(new)
        if "publish_rate" in changed:
            self._set_tick_period(new)
        if changed & {"resonator_topics_rate", "publish_rate"}:
            self._resonator_due.set_rates(float(new["resonator_topics_rate"]),
                                          float(new["publish_rate"]))
        if changed & {"time.max_jump", "publish_rate"}:
            self._steps.max_jump = _max_jump(new, self._sim_time())
        if changed & {"rate_input.source", "rate_input.type", "rate_input.profile",
                      "rate_input.timeout", "rate_input.max_rate"}:
            if self._on_tick_thread():
                self._input_setup_due = new     # subscriptions change on the executor thread
            else:
                self._setup_input(new)

    # -- service -----------------------------------------------------------------------------
    def _on_reset(self, request, response):
        self._core.reset()
        self._step_error = ""
        self._callback_error = ""
        self._rebuild_error = ""
        response.success = True
        response.message = ("standing wave re-initialised (initial.amplitude, "
                            "initial.pattern_angle), angle estimate zeroed")
        self.get_logger().info("~/reset: " + response.message)
        return response

    # -- diagnostics -------------------------------------------------------------------------
    def diagnostic_status(self) -> tuple[str, str, list[tuple[str, object]]]:
        """(level, message, key-values) of the node now."""
        core, sample = self._core, self._last_sample
        params = core.params
        if sample is None:
            return ("WARN", "no step yet (is the clock running? with use_sim_time, /clock)",
                    [("imu published", 0)])
        health = core.health(sample)
        levels, messages = [health.level], list(health.messages)
        t = self._steps.seconds(self.get_clock().now().nanoseconds)
        topic_mode = self._profile_input is None
        timed_out = topic_mode and self._topic_input.timed_out(t)
        if timed_out:
            levels.append("WARN")
            messages.append(f"input timeout: no angular_rate message for more than "
                            f"{self._topic_input.timeout:g} s, holding 0 rad/s")
        dropped = self._topic_input.dropped
        if dropped > self._dropped_reported:
            levels.append("WARN")
            messages.append(f"{dropped - self._dropped_reported} angular_rate messages dropped "
                            f"(non-finite or |z| > {self._topic_input.max_rate!r} rad/s)")
            self._dropped_reported = dropped
        overruns = core.overruns
        if overruns > self._overruns_reported:
            levels.append("ERROR")
            messages.append(f"overrun: {overruns - self._overruns_reported} ticks cut short by "
                            f"the compute budget ({MAX_SUBSTEPS_PER_TICK} RK4 sub-steps per "
                            f"tick); {core.skipped_time:.3g} s not integrated so far, the output "
                            f"is not valid")
            self._overruns_reported = overruns
        loss = self._loss
        lost = max(loss.estimated_lost, loss.middleware_lost)   # DDS losses are gaps too
        if lost > self._lost_reported:
            levels.append("WARN")
            messages.append(f"angular_rate input lost: {lost - self._lost_reported} messages "
                            f"missing (stamp gaps / DDS message_lost)")
            self._lost_reported = lost
        for err in (self._rebuild_error, self._step_error, self._callback_error):
            if err:
                levels.append("ERROR")
                messages.append(err)
        if self._recorder is not None:
            rec_level, rec_message = self._recorder.health()
            if rec_message:
                levels.append(rec_level)
                messages.append(rec_message)
        level = worst_level(*levels)
        message = "; ".join(messages) if messages else health.message
        last_in = self._topic_input.last_input_time
        values = resonator_values(sample, params, core.model) + core.control_values() + [
            ("rate input source", params["rate_input.source"]),
            ("rate input", self._sub.topic_name if self._sub is not None
             else params["rate_input.profile"]),
            ("rate input type", params["rate_input.type"]),
            ("input messages received", self._topic_input.received),
            ("dropped input count", dropped),
            ("input stamp gaps", loss.gaps),
            ("input lost (stamp gaps)", loss.estimated_lost),
            ("input lost (DDS message_lost)", loss.middleware_lost),
            ("input stamps out of order", loss.out_of_order),
            ("input unstamped", loss.unstamped),
            ("last input stamp [ns]", loss.last_stamp_ns if loss.last_stamp_ns is not None
             else "never"),
            ("input ignored after a type change", self._stale_inputs),
            ("input timeout", bool(timed_out)),
            ("last input age [s]", float(t - last_in) if last_in is not None else "never"),
            ("imu published", self._published),
            ("publish rate [Hz]", float(params["publish_rate"])),
            *self._tick_values(),
            ("clamped time jumps", self._steps.clamped_count),
            ("effective max jump [s]", float(self._steps.max_jump)),
            ("clamped time [s]", float(self._steps.clamped_total)),
            ("parameter changes applied", self._changes_applied),
            ("overrun ticks", overruns),
            ("time not integrated (overrun) [s]", float(core.skipped_time)),
            ("predicted sub-steps per second", float(self._predicted_substeps())),
            ("model rebuilds", self._rebuilds),
            ("last rebuild time [s]", float(self._last_rebuild_s)),
            # header stamps of the ticks that submitted and applied it (published messages)
            ("last rebuild submitted at [ns]", int(self._last_rebuild_ticks[0])),
            ("last rebuild applied at [ns]", int(self._last_rebuild_ticks[1])),
            ("rebuild in progress", self._rebuild is not None),
            ("pending parameter change", self._pending_note if self._rebuild is not None
             or self._target is not self._applied else "none"),
            ("rebuild worker", self._rebuilder.kind),
            ("recording", str(self._recorder.path) if self._recorder is not None else "off"),
            ("recording dropped", self._recorder.dropped if self._recorder is not None else 0),
        ] + self._balance.diagnostic_values()
        return level, message, values

    def _predicted_substeps(self) -> float:
        return model_cost(self._core.model, self._core.params).substeps_per_second

    def _sim_time(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    def _on_diagnostics(self) -> None:
        self._steps.max_jump = _max_jump(self._applied, self._sim_time())   # use_sim_time toggles
        self._select_driver()
        level, message, values = self.diagnostic_status()
        now_ns = self.get_clock().now().nanoseconds
        msg = diagnostics_message(now_ns, level, message, values)
        self._pubs["diagnostics"].publish(msg)
        rec = self._recorder
        if rec is not None:
            rec.write("diagnostics", msg, now_ns)
            rec.flush()

    # -- recording ---------------------------------------------------------------------------
    def _open_recording(self, params) -> NodeRecorder:
        names = {key: pub.topic_name for key, pub in self._pubs.items()}
        rec = NodeRecorder.open(str(params["recording.path"]), params, names, self._fqn,
                                self.get_clock().now().nanoseconds,
                                {"use_sim_time": str(self.get_parameter("use_sim_time").value)})
        if self._sub is not None:
            rec.set_input(self._sub.topic_name, self._input_type.spec)
        self.get_logger().info(f"recording to {rec.path}")
        return rec

    def _close_recording(self) -> None:
        rec, self._recorder = self._recorder, None
        if rec is not None:
            rec.close()
            self.get_logger().info(f"bag {rec.path} closed: {rec.counts.get('imu', 0)} imu "
                                   f"messages")

    def close(self) -> None:
        """Stop the worker, close the bag (every published message is in it). Idempotent."""
        if self._closed:
            return
        self._closed = True             # _select_driver starts nothing from now on
        ticker, self._ticker = self._ticker, None
        if ticker is not None:      # no step after this: the bag gets every published message
            ticker.stop(join=True)
        self._balance.close()
        with self._lock:
            self._rebuilder.shutdown()
            rec = self._recorder
            self._close_recording()
        self.get_logger().info(
            f"mrig_gyro: published {self._published} imu messages"
            + (f"; bag {rec.path} holds {rec.counts.get('imu', 0)}" if rec is not None else ""))
