"""The node's wall-clock tick (mrig_sim/node/ticker.py) without ROS: the deadline grid, the
catch-up policy, skipped deadlines, a period change, a clock step and stop.

The assertions are on the grid (exact integers) and on counts that the policy fixes, not on
how late a tick ran, so that they hold on a loaded machine.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from mrig_sim.node.ticker import REANCHOR_NS, DeadlineTicker

MS = 1_000_000


class Recorder:
    def __init__(self, stall_at: int | None = None, stall_s: float = 0.0) -> None:
        self.stamps: list[int] = []
        self.stall_at, self.stall_s = stall_at, stall_s
        self.lock = threading.Lock()

    def __call__(self, stamp_ns: int) -> None:
        with self.lock:
            self.stamps.append(stamp_ns)
            n = len(self.stamps)
        if n == self.stall_at:
            time.sleep(self.stall_s)       # a stalled step (GIL, scheduler, a callback)


def run(ticker: DeadlineTicker, seconds: float) -> None:
    ticker.start()
    time.sleep(seconds)
    ticker.stop()


def test_grid_stamps_and_catch_up_lose_nothing():
    rec = Recorder(stall_at=50, stall_s=0.05)
    origin = time.time_ns()
    ticker = DeadlineTicker(MS, rec, time.time_ns, max_catch_up_ns=10_000 * MS)
    run(ticker, 0.4)
    stamps = np.array(rec.stamps)
    # every deadline ran, each with its own stamp exactly one period after the last one
    assert np.all(np.diff(stamps) == MS)
    assert ticker.skipped == 0 and ticker.ticks == len(stamps)
    # the 50 ms stall was caught up: ~50 ticks ran more than a period late
    assert ticker.late >= 30 and ticker.max_late_ns >= 40 * MS
    # the grid is on the node clock: the first stamp one period after the start
    assert 0 < stamps[0] - origin < 50 * MS
    # no drift: ticks ~ elapsed time / period (the stall did not cost deadlines)
    assert len(stamps) >= 200


def test_late_beyond_the_limit_skips_and_counts():
    rec = Recorder(stall_at=20, stall_s=0.2)
    ticker = DeadlineTicker(MS, rec, time.time_ns, max_catch_up_ns=20 * MS)
    run(ticker, 0.5)
    stamps = np.array(rec.stamps)
    steps = np.diff(stamps)
    assert np.all(steps % MS == 0) and np.all(steps >= MS)     # still on the grid
    # the deadlines not run are the skipped ones: grid index of the last stamp == ticks + skips
    assert (stamps[-1] - stamps[0]) // MS + 1 == ticker.ticks + ticker.skipped
    assert ticker.skipped >= 150                               # the 200 ms stall
    assert steps.max() >= 150 * MS                             # one long step over it


def test_period_change_continues_the_grid():
    rec = Recorder()
    ticker = DeadlineTicker(MS, rec, time.time_ns, max_catch_up_ns=10_000 * MS)
    ticker.start()
    time.sleep(0.1)
    ticker.set_period(4 * MS)
    time.sleep(0.2)
    ticker.stop()
    steps = np.diff(np.array(rec.stamps))
    assert set(np.unique(steps)) == {MS, 4 * MS}
    first_slow = int(np.argmax(steps == 4 * MS))
    assert np.all(steps[:first_slow] == MS) and np.all(steps[first_slow:] == 4 * MS)
    assert ticker.period_ns == 4 * MS


def test_clock_step_reanchors_and_stop_is_final():
    offset = [0]
    rec = Recorder()
    ticker = DeadlineTicker(MS, rec, lambda: time.time_ns() + offset[0],
                            max_catch_up_ns=10_000 * MS)
    ticker.start()
    time.sleep(0.05)
    offset[0] = 5 * REANCHOR_NS                   # the system clock is stepped by +5 s
    end = time.monotonic() + 5.0
    while ticker.reanchored == 0 and time.monotonic() < end:
        time.sleep(0.005)
    time.sleep(0.02)
    ticker.stop()
    n = len(rec.stamps)
    time.sleep(0.02)
    assert len(rec.stamps) == n and not ticker.running       # nothing after stop()
    steps = np.diff(np.array(rec.stamps))
    assert ticker.reanchored == 1
    assert int(np.sum(steps > REANCHOR_NS)) == 1              # one forward step of ~5 s
    assert np.all(steps[steps < REANCHOR_NS] == MS)            # the grid goes on from there
