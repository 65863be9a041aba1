"""The node's wall-clock tick: a thread that runs the step on fixed, absolute deadlines.

Why not the rclpy timer: at 1 kHz the EventsExecutor's timer path (its C++ timer thread, the
event queue, a pybind dispatch into Python per tick) cost ~12 % of a core before the node did
any work; a Python thread that sleeps to the next deadline costs ~1-2 % (measured here). Under
``use_sim_time`` the node keeps the rclpy timer, which follows ``/clock``.

Deadlines: ``t_k = anchor + k * period`` on ``time.monotonic_ns`` (absolute, so a late wake-up
does not shift the later ones: no drift). Each tick's stamp is the same grid on the node clock,
``stamp_k = anchor_stamp + k * period`` (integer nanoseconds), so every step integrates exactly
one period and the stamps are exactly ``1 / publish_rate`` apart.

Catch-up policy: a tick that wakes late by at most ``max_catch_up`` runs the missed deadlines
back to back, each with its own stamp (a short stall -- the scheduler of a loaded machine, the
GIL, a parameter callback -- loses no sample; the burst is published as fast as it is
computed). A tick later than that skips the missed deadlines (counted in :attr:`skipped`): the
next tick is the latest grid point, and its step integrates the whole interval since the last
one (what the rclpy timer does on every late tick).

Clock steps: when the node clock (system time) and the grid differ by more than
:data:`REANCHOR_NS` (a step of the system clock, never the monotonic clock), the grid is
re-anchored at the node clock (the step clock then sees the jump: a forward one is integrated,
a backward one re-anchors). A period change (``publish_rate``) takes effect after the current
tick, the grid continuing from it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

#: the grid and the node clock may differ by this much before the grid is re-anchored [ns]
REANCHOR_NS = 1_000_000_000
#: longest single sleep [ns]: stop() takes effect within this at slow publish rates
MAX_SLEEP_NS = 50_000_000


class DeadlineTicker:
    """Calls ``step(stamp_ns)`` from its own thread on the deadline grid (module docstring).

    ``now_stamp`` reads the node clock [ns]. Counters (read from any thread): :attr:`ticks`,
    :attr:`late` (ticks run after their deadline had passed by more than one period, i.e.
    caught up), :attr:`skipped` (deadlines dropped), :attr:`max_late_ns`, :attr:`reanchored`.
    """

    def __init__(self, period_ns: int, step: Callable[[int], None],
                 now_stamp: Callable[[], int], max_catch_up_ns: int,
                 name: str = "mrig_gyro tick") -> None:
        if period_ns <= 0:
            msg = f"period_ns must be > 0, got {period_ns}"
            raise ValueError(msg)
        self._period = int(period_ns)
        self._new_period: int | None = None
        self._step = step
        self._now_stamp = now_stamp
        self.max_catch_up_ns = int(max_catch_up_ns)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.ticks = 0
        self.late = 0
        self.skipped = 0
        self.reanchored = 0
        self.max_late_ns = 0

    @property
    def period_ns(self) -> int:
        return self._new_period if self._new_period is not None else self._period

    def start(self) -> None:
        self._thread.start()

    def set_period(self, period_ns: int) -> None:
        """New period [ns] from the next tick on (the grid continues from the current one)."""
        if period_ns <= 0:
            msg = f"period_ns must be > 0, got {period_ns}"
            raise ValueError(msg)
        self._new_period = int(period_ns)

    def stop(self, join: bool = True, timeout: float = 5.0) -> None:
        """End the thread after the current tick (``join``: wait for it; never from inside
        ``step`` or while holding a lock that ``step`` takes)."""
        self._stop.set()
        if join and self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def is_current_thread(self) -> bool:
        """True when called from this ticker's thread (i.e. from ``step``)."""
        return threading.current_thread() is self._thread

    @property
    def running(self) -> bool:
        return self._thread.is_alive() and not self._stop.is_set()

    def _run(self) -> None:
        mono, sleep = time.monotonic_ns, time.sleep
        stop = self._stop
        anchor, anchor_stamp, k = mono(), int(self._now_stamp()), 0
        period = self._period
        while True:
            new = self._new_period
            if new is not None:                 # continue the grid from tick k
                anchor += k * period
                anchor_stamp += k * period
                k, period = 0, new
                self._period, self._new_period = new, None
            deadline = anchor + (k + 1) * period
            wait = deadline - mono()
            while wait > 0:      # time.sleep: half the CPU of Event.wait per wake-up (measured)
                sleep(min(wait, MAX_SLEEP_NS) * 1e-9)
                if stop.is_set():
                    return
                wait = deadline - mono()
            if stop.is_set():
                return
            late = mono() - deadline
            if late > self.max_late_ns:
                self.max_late_ns = late
            if late > self.max_catch_up_ns:     # too far behind: skip to the latest grid point
                behind = late // period
                k += behind
                self.skipped += behind
            elif late > period:
                self.late += 1
            k += 1
            stamp = anchor_stamp + k * period
            now = int(self._now_stamp())
            if abs(now - stamp) > REANCHOR_NS:  # the system clock was stepped
                anchor, anchor_stamp, k = mono(), now, 0
                stamp = now
                self.reanchored += 1
            self.ticks += 1
            self._step(stamp)
