"""Rate input and step timing of the node, without ROS (pure bookkeeping, no physics).

:class:`TopicRateInput` turns rate messages that arrive at node-clock times into piecewise
constant segments of the true rate over a step: the last rate is held between messages, a
message takes effect at its arrival time (not at the next timer tick), and after
``timeout`` seconds without a message the rate drops to zero at exactly ``last + timeout``.
Non-finite values and ``|z| > max_rate`` are dropped and counted.

:class:`InputLossMonitor` estimates what can be known about rate messages that never arrived:
gaps in the header stamps of a regularly published input (the period: the largest fraction
1/k of the 5th-percentile interval that the recent intervals are multiples of, refined by
least squares -- robust to a loss up to ~95 % and to an interval jitter up to
~+-20 %; an interval above 1.5 periods counts ``round(interval / period) - 1`` lost messages),
stamps that go back or repeat, and the middleware's own count (the subscription's ``message_lost`` QoS event, which
Fast DDS raises for gaps in a best-effort writer's sequence numbers). What cannot be known: a
loss at an irregular or bursty publisher (or one with more interval jitter), beyond ~95 %
(then the count is a lower bound), messages lost before the first one or after the last
one, and messages overwritten in a full queue that DDS does not report.

:class:`ProfileRateInput` gives the segments of a built-in profile (time since the first step),
split at the profile's breakpoints and ramped linearly within each piece.

:class:`StepClock` turns successive node-clock readings into integration intervals: nothing
is integrated while the clock stands still (paused /clock), a backward jump re-anchors, and a
forward jump larger than ``max_jump`` is clamped to the last ``max_jump`` seconds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

NS = 1_000_000_000

#: (t0, t1, rate at t0, rate at t1) in seconds / rad/s
Segment = tuple[float, float, float, float]


class TopicRateInput:
    """Held rate from messages, with timeout and range check (see module docstring)."""

    def __init__(self, timeout: float, max_rate: float, origin: float | None = None) -> None:
        self.timeout = float(timeout)
        self.max_rate = float(max_rate)
        self.origin = origin           # node start [s]: the timeout runs from here
        self.received = 0
        self.dropped = 0
        self.last_dropped_value: float | None = None
        self._pending: deque[tuple[float, float]] = deque()
        self._rate = 0.0               # rate in effect at the end of the last segment
        self._last_time: float | None = None   # arrival of the newest accepted message

    def offer(self, t: float, z: float) -> str | None:
        """A message with rate ``z`` arrived at ``t``; returns why it was dropped, or None."""
        self.received += 1
        try:
            z = float(z)
        except (TypeError, ValueError):
            z = math.nan
        if not math.isfinite(z) or abs(z) > self.max_rate:
            self.dropped += 1
            self.last_dropped_value = z
            # repr: the shortest text that round-trips (':g' printed 100.0001 as '100')
            why = "not finite" if not math.isfinite(z) else (
                f"|z| = {abs(z)!r} rad/s exceeds rate_input.max_rate = {self.max_rate!r} rad/s")
            return why
        self._pending.append((float(t), z))
        return None

    @property
    def last_input_time(self) -> float | None:
        """Arrival time of the newest accepted message (None: none yet)."""
        if self._pending:
            return self._pending[-1][0]
        return self._last_time

    def _reference(self) -> float | None:
        return self._last_time if self._last_time is not None else self.origin

    def timed_out(self, t: float) -> bool:
        """True when no accepted message arrived within ``timeout`` before ``t``."""
        ref = self.last_input_time
        if ref is None:
            ref = self.origin
        return ref is not None and t - ref > self.timeout

    def segments(self, t0: float, t1: float) -> list[Segment]:
        """Constant-rate pieces covering [t0, t1]; consumes the messages that arrived by t1."""
        out: list[Segment] = []
        t, rate = t0, self._rate

        def expire_before(limit: float) -> None:
            nonlocal t, rate
            ref = self._reference()
            if rate != 0.0 and ref is not None and t < ref + self.timeout < limit:
                end = ref + self.timeout
                out.append((t, end, rate, rate))
                t, rate = end, 0.0

        if rate != 0.0 and self._reference() is not None \
                and t0 >= self._reference() + self.timeout:
            rate = 0.0
        while self._pending and self._pending[0][0] <= t1:
            arrival, z = self._pending.popleft()
            at = max(arrival, t)
            expire_before(at)
            if at > t:
                out.append((t, at, rate, rate))
                t = at
            rate = z
            self._last_time = arrival
        expire_before(t1)
        if t1 > t or not out:
            out.append((t, t1, rate, rate))
        self._rate = rate
        return [s for s in out if s[1] > s[0]] or [(t0, t1, rate, rate)]

    def current_rate(self, t: float) -> float:
        """The rate that is held at ``t`` (after the last consumed segment)."""
        return 0.0 if self.timed_out(t) else self._rate


class InputLossMonitor:
    """Counters of lost / disordered rate input (see the module docstring)."""

    #: an interval above this many periods is a gap
    GAP_FACTOR = 1.5
    #: recent intervals kept for the period estimate
    WINDOW = 256
    #: intervals needed before losses are counted
    MIN_INTERVALS = 8
    #: the period estimate is refreshed every this many messages (it costs O(WINDOW))
    REFRESH = 32

    def __init__(self) -> None:
        self.gaps = 0                # stamp intervals above GAP_FACTOR periods
        self.estimated_lost = 0      # messages missing in them
        self.out_of_order = 0        # stamps that went back or repeated
        self.unstamped = 0           # messages with a zero stamp (not counted)
        self.middleware_lost = 0     # message_lost QoS event totals, over every subscription
        self._base = 0
        self.restart()

    def restart(self) -> None:
        """A new subscription: forget the stamps (counters keep their totals)."""
        self._intervals: deque[int] = deque(maxlen=self.WINDOW)
        self._last_ns: int | None = None
        self._period: float | None = None
        self._since_refresh = 0
        self._base = self.middleware_lost

    #: candidate periods: the 5th-percentile interval divided by 1 .. this
    MAX_DIVISOR = 12
    #: the largest candidate whose misfit is within this of the best one wins
    FIT_MARGIN = 0.05

    def _estimate_period(self) -> float:
        """The publisher's period [ns] (numpy, ~50 us per refresh at WINDOW = 256).

        Candidates are the 5th-percentile interval / k, k = 1 .. MAX_DIVISOR: k > 1 matters
        when the loss leaves no two consecutive messages (a 5 kHz flood read at ~700 Hz left
        intervals of 4..9 periods; taking the shortest as the period counted 3 % too few).
        Each candidate is refined by least squares, interval ~ period * multiple, first over
        the intervals of at most 3 multiples (where rounding is safe under a +-20 % jitter),
        then over all. Its misfit is the median distance of interval / period to an integer;
        the largest period whose misfit is within FIT_MARGIN of the best wins (a period / 2
        fits as well as the period itself). Robust to a loss up to ~95 % and an interval
        jitter up to ~+-20 %; when every interval is a multiple of m periods the stamps cannot
        tell the period from m periods, and the count is a lower bound."""
        intervals = np.asarray(self._intervals, dtype=float)
        shortest = np.sort(intervals)[len(intervals) // 20]
        trial = shortest / np.arange(1, self.MAX_DIVISOR + 1)[:, None]        # (K, 1)
        for limit in (3.0, np.inf):
            multiple = np.maximum(1.0, np.round(intervals / trial))          # (K, N)
            use = multiple <= limit
            counted = (multiple * use).sum(axis=1, keepdims=True)
            trial = np.where(counted > 0, (intervals * use).sum(axis=1, keepdims=True)
                             / np.maximum(counted, 1.0), trial)
        ratio = intervals / trial
        misfit = np.median(np.abs(ratio - np.round(ratio)), axis=1)
        k = int(np.flatnonzero(misfit <= misfit.min() + self.FIT_MARGIN)[0])
        return float(trial[k, 0])

    def _count(self, interval: int) -> None:
        if interval > self.GAP_FACTOR * self._period:
            self.gaps += 1
            self.estimated_lost += max(1, round(interval / self._period) - 1)

    def observe(self, stamp_ns: int) -> None:
        """A message with header stamp ``stamp_ns`` [ns] arrived."""
        stamp_ns = int(stamp_ns)
        if stamp_ns <= 0:
            self.unstamped += 1
            return
        last = self._last_ns
        if last is None:
            self._last_ns = stamp_ns
            return
        step = stamp_ns - last
        if step <= 0:
            self.out_of_order += 1
            return
        self._last_ns = stamp_ns
        self._intervals.append(step)
        if len(self._intervals) < self.MIN_INTERVALS:
            return
        self._since_refresh += 1
        if self._period is None:             # first estimate: also count the backlog
            self._period = self._estimate_period()
            for interval in self._intervals:
                self._count(interval)
            return
        if self._since_refresh >= self.REFRESH:
            self._period = self._estimate_period()
            self._since_refresh = 0
        self._count(step)

    @property
    def last_stamp_ns(self) -> int | None:
        """The newest in-order header stamp seen on the current subscription [ns], or None."""
        return self._last_ns

    def on_message_lost(self, total_count: int) -> None:
        """The subscription's ``message_lost`` event (``total_count`` since it was created)."""
        self.middleware_lost = max(self.middleware_lost, self._base + int(total_count))


class ProfileRateInput:
    """Segments of a :class:`~mrig_sim.sensor.profiles.RateProfile`; t measured from origin."""

    def __init__(self, profile, origin: float | None = None) -> None:
        self.profile = profile
        self.origin = origin

    def segments(self, t0: float, t1: float) -> list[Segment]:
        origin = self.origin if self.origin is not None else t0
        p = self.profile
        lo_rel, hi_rel = t0 - origin, t1 - origin
        edges = [lo_rel] + p.breakpoints(lo_rel, hi_rel) + [hi_rel]
        out = []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            if hi <= lo:
                continue
            eps_lo, eps_hi = 1e-12 * max(1.0, abs(lo)), 1e-12 * max(1.0, abs(hi))
            out.append((lo + origin, hi + origin, p.rate(lo + eps_lo), p.rate(hi - eps_hi)))
        return out or [(t0, t1, p.rate(lo_rel), p.rate(lo_rel))]


@dataclass(frozen=True)
class Tick:
    """One timer tick: integrate [t0, t1] (t0 == t1: publish without a step)."""

    t0: float
    t1: float
    now_ns: int
    clamped: float = 0.0      # seconds of a forward jump that were not integrated
    backwards: float = 0.0    # size of a backward jump that re-anchored the clock [s]

    @property
    def dt(self) -> float:
        return self.t1 - self.t0


class StepClock:
    """Node-clock readings -> integration intervals (see module docstring)."""

    def __init__(self, max_jump: float, origin_ns: int = 0) -> None:
        self.max_jump = float(max_jump)
        self.origin_ns = int(origin_ns)   # times are seconds since this (float precision)
        self.last_ns: int | None = None
        self.clamped_count = 0
        self.clamped_total = 0.0
        self.backward_count = 0

    def tick(self, now_ns: int) -> Tick | None:
        """The interval to integrate up to ``now_ns``, or None when the clock did not move."""
        now_ns = int(now_ns)
        t1 = self.seconds(now_ns)
        last = self.last_ns
        if last is None:
            self.last_ns = now_ns
            return Tick(t1, t1, now_ns)
        if now_ns == last:
            return None
        self.last_ns = now_ns
        if now_ns < last:
            self.backward_count += 1
            return Tick(t1, t1, now_ns, backwards=(last - now_ns) / NS)
        dt = (now_ns - last) / NS
        if dt > self.max_jump:
            self.clamped_count += 1
            self.clamped_total += dt - self.max_jump
            return Tick(t1 - self.max_jump, t1, now_ns, clamped=dt - self.max_jump)
        return Tick(self.seconds(last), t1, now_ns)

    def seconds(self, t_ns: int) -> float:
        """Clock reading [ns] -> seconds since ``origin_ns``."""
        return (int(t_ns) - self.origin_ns) / NS
