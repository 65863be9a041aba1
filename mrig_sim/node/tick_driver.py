"""How the ``mrig_gyro`` node's step is driven (a mixin of GyroNode; no physics here).

* On the wall clock: :class:`~mrig_sim.node.ticker.DeadlineTicker`, a thread with absolute
  deadlines and grid stamps (its docstring: the catch-up policy). At 1 kHz the rclpy timer on
  the EventsExecutor cost ~12 % of a core by itself, the thread ~1-2 %.
* Under ``use_sim_time``: the rclpy timer, which follows ``/clock`` (switched within 1 s when
  ``use_sim_time`` is set at run time: the 1 Hz diagnostics call :meth:`_select_driver`).

With the step on its own thread, every callback the executor runs for this node -- services
(the parameter services too), subscriptions, timers: the ``create_*`` methods below wrap them
-- and the parameter callbacks hold the node's re-entrant lock (``self._lock``), so a callback
never runs during a step and a step never during a callback.
"""

from __future__ import annotations

import os
import time

from .ticker import DeadlineTicker

#: environment variable choosing the wall-clock driver: ``thread`` (default: the deadline
#: thread) or ``timer`` (the rclpy timer, as before; for comparisons, bench/node_1khz.py --tick)
TICK_ENV = "MRIG_GYRO_TICK"


def thread_tick_wanted() -> bool:
    """False only when ``MRIG_GYRO_TICK=timer``."""
    return os.environ.get(TICK_ENV, "thread") != "timer"

#: on the wall clock a tick late by up to max(this, 3 periods) catches up on every missed
#: deadline (back to back, each its own stamp, like the FIFO of a real MEMS IMU that a driver
#: reads in a burst); later than that the missed ones are skipped. 0.5 s: stalls of the node
#: process up to 0.25 s were seen on the shared, loaded 2-core machine (bench/node_1khz.py)
CATCH_UP_S = 0.5


#: period [s] of the executor-side timer that creates / destroys the rate-input subscription
#: for the deadline thread (rclpy entities change on the executor thread only: from the step's
#: thread, holding the node lock, a change could wait on the executor while the executor
#: waits on the lock in a callback -- a parameter fuzz test hung that way)
INPUT_KEEPER_PERIOD = 0.05


def period_ns(params) -> int:
    """The publish period [ns] of ``params``."""
    return int(round(1e9 / float(params["publish_rate"])))


def catch_up_ns(params) -> int:
    """The ticker's catch-up limit [ns] for ``params``: max(CATCH_UP_S, 3 periods)."""
    return int(max(CATCH_UP_S * 1e9, 3.0 * period_ns(params)))


class TickDriver:
    """Methods of GyroNode that drive the step and lock the callbacks (module docstring)."""

    def _locked(self, callback):
        lock = self._lock

        def run(*args, **kwargs):
            # counted while waiting: the deadline thread lets a waiting callback in first (a
            # thread that releases and re-takes a lock in a loop would otherwise starve it)
            self._callbacks_waiting += 1
            try:
                lock.acquire()
            finally:
                self._callbacks_waiting -= 1
            try:
                return callback(*args, **kwargs)
            finally:
                lock.release()
        run.__name__ = getattr(callback, "__name__", "callback")
        return run

    def create_service(self, srv_type, srv_name, callback, *args, **kwargs):
        return super().create_service(srv_type, srv_name, self._locked(callback), *args,
                                      **kwargs)

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        return super().create_subscription(msg_type, topic, self._locked(callback), *args,
                                           **kwargs)

    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        return super().create_timer(timer_period_sec, self._locked(callback), *args, **kwargs)

    # -- tick driver -------------------------------------------------------------------------
    def _select_driver(self) -> None:
        """The rclpy timer under use_sim_time (it follows /clock), else the deadline thread
        (:mod:`.ticker`). Called at start and by the 1 Hz diagnostics (use_sim_time may be
        set at run time); runs under the lock, so a stopped thread is not joined here (its
        last step, if it was waiting for the lock, is ignored: :meth:`_thread_step`)."""
        if self._closed:
            return
        params = self._applied
        if self._sim_time() or not thread_tick_wanted():
            if self._ticker is not None:
                self._ticker.stop(join=False)
                self._ticker = None
            if self._step_timer is None:
                self._step_timer = self.create_timer(1e-9 * period_ns(params),
                                                     self._guarded(self._on_step))
            return
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
            self._step_timer = None
        if self._ticker is None:
            self._guarded_step = self._guarded(self._on_step)
            # the node clock without use_sim_time is the system clock (rcl: CLOCK_REALTIME),
            # which time.time_ns reads for ~1/50 of rclpy's Clock.now()
            ticker = DeadlineTicker(
                period_ns(params), lambda stamp_ns: self._thread_step(ticker, stamp_ns),
                time.time_ns,
                max_catch_up_ns=catch_up_ns(params))
            self._ticker = ticker
            ticker.start()

    def _on_tick_thread(self) -> bool:
        ticker = self._ticker
        return ticker is not None and ticker.is_current_thread()

    def _on_input_keeper(self) -> None:
        """Executor side: apply a rate_input change accepted in a step, or (re)create the
        wanted subscription (see INPUT_KEEPER_PERIOD)."""
        due, self._input_setup_due = self._input_setup_due, None
        if due is not None:
            self._setup_input(due)
        elif self._sub is None and self._want_input is not None:
            self._ensure_input()

    def _thread_step(self, ticker: DeadlineTicker, stamp_ns: int) -> None:
        give_way = time.monotonic() + 0.05
        while self._callbacks_waiting > 0 and time.monotonic() < give_way:
            time.sleep(0.0001)
        with self._lock:
            if ticker is self._ticker:      # a stopped ticker's last step is ignored
                self._guarded_step(stamp_ns)

    def _tick_values(self) -> list[tuple[str, object]]:
        ticker = self._ticker
        if ticker is None:
            return [("tick driver", "rclpy timer")]
        return [("tick driver", "thread, wall-clock deadlines"),
                ("ticks caught up (late > 1 period)", ticker.late),
                ("ticks skipped (late > catch-up limit)", ticker.skipped),
                ("max tick lateness [ms]", ticker.max_late_ns * 1e-6),
                ("tick grid re-anchored (clock steps)", ticker.reanchored)]

    def destroy_node(self) -> None:
        """:meth:`close` first (idempotent: the thread stopped, the bag closed), so that no
        step publishes on a destroyed node, then destroy."""
        self.close()
        super().destroy_node()

    def _set_tick_period(self, params) -> None:
        """Apply a new ``publish_rate`` to the running driver."""
        if self._step_timer is not None:
            self._step_timer.timer_period_ns = period_ns(params)
        if self._ticker is not None:
            self._ticker.set_period(period_ns(params))
            self._ticker.max_catch_up_ns = catch_up_ns(params)
