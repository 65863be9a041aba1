"""Built-in true-rate profiles: the input of a batch run or of the node without a rate topic.

SPEC strings (rates in rad/s, times in s)::

    constant:R                   R for all t
    steps:R0@T0,R1@T1,...        Ri for Ti <= t < Ti+1 (0 before T0; T ascending)
    sine:AMP,FREQ_HZ[,OFFSET]    OFFSET + AMP sin(2 pi FREQ_HZ t)
    ramp:R0,R1[,T]               R0 + (R1 - R0) t / T for t < T, R1 after (T defaults to the
                                 run duration)
    file:PATH.csv                columns t, rate (header optional), linear interpolation,
                                 R(t0) before the first row and the last rate after the last

:meth:`RateProfile.breakpoints` lists the instants where the rate jumps (or its slope
changes), so that integrators can place step boundaries there.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ProfileError

MAX_RATE = 1000.0  # rad/s; a larger |rate| is refused (far beyond any gyro's range)

SPEC_HELP = ("constant:R | steps:R0@T0,R1@T1,... | sine:AMP,FREQ_HZ[,OFFSET] | "
             "ramp:R0,R1[,T] | file:PATH.csv (t, rate); rates in rad/s, times in s")


def _number(text: str, what: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ProfileError(f"rate profile {spec!r}: {what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ProfileError(f"rate profile {spec!r}: {what} {text!r} is not finite")
    return value


def _rate(text: str, spec: str) -> float:
    value = _number(text, "rate", spec)
    if abs(value) > MAX_RATE:
        raise ProfileError(f"rate profile {spec!r}: rate {value:g} rad/s is outside "
                           f"[-{MAX_RATE:g}, {MAX_RATE:g}] rad/s")
    return value


@dataclass(frozen=True)
class RateProfile:
    """A true base-rate history Omega(t) about +z [rad/s]; see the module docstring."""

    spec: str
    kind: str
    times: np.ndarray       # knots [s]
    values: np.ndarray      # rates at the knots [rad/s]
    amplitude: float = 0.0  # sine only
    frequency: float = 0.0  # sine only [Hz]
    offset: float = 0.0     # sine only

    def rate(self, t: float) -> float:
        """Omega(t) [rad/s]."""
        if self.kind == "sine":
            return self.offset + self.amplitude * math.sin(2.0 * math.pi * self.frequency * t)
        if self.kind == "steps":
            idx = int(np.searchsorted(self.times, t, side="right")) - 1
            return 0.0 if idx < 0 else float(self.values[idx])
        return float(np.interp(t, self.times, self.values))

    def breakpoints(self, t_start: float, t_end: float) -> list[float]:
        """Instants in (t_start, t_end) where the rate or its slope is discontinuous."""
        if self.kind in ("sine", "constant"):
            return []
        return [float(t) for t in self.times if t_start < t < t_end]

    def angle(self, t: float) -> float:
        """True rotation angle int_0^t Omega dt' [rad] (exact for every kind)."""
        if self.kind == "sine":
            w = 2.0 * math.pi * self.frequency
            osc = self.amplitude * (1.0 - math.cos(w * t)) / w if w > 0 else 0.0
            return self.offset * t + osc
        if self.kind == "constant":
            return float(self.values[0]) * t
        # piecewise constant (steps) or piecewise linear (ramp, file), held outside the knots
        knots = [0.0] + [float(k) for k in self.times if 0.0 < k < t] + [t]
        total = 0.0
        for lo, hi in zip(knots[:-1], knots[1:], strict=True):
            if self.kind == "steps":
                total += self.rate(lo) * (hi - lo)
            else:
                total += 0.5 * (self.rate(lo) + self.rate(hi)) * (hi - lo)
        return total

    def constant_segments(self, duration: float) -> list[tuple[float, float, float]]:
        """(t_start, t_end, rate) of the intervals of constant rate within [0, duration]."""
        if self.kind == "constant":
            return [(0.0, duration, float(self.values[0]))]
        if self.kind == "steps":
            edges = [0.0] + [t for t in self.times if 0.0 < t < duration] + [duration]
            return [(lo, hi, self.rate(lo)) for lo, hi in zip(edges[:-1], edges[1:], strict=True)
                    if hi > lo]
        if self.kind == "ramp" and self.times[-1] < duration:
            return [(float(self.times[-1]), duration, float(self.values[-1]))]
        return []


def parse_profile(spec: str, duration: float | None = None) -> RateProfile:
    """Parse a SPEC string (see module docstring); raise :class:`ProfileError` if invalid."""
    kind, sep, body = spec.partition(":")
    kind = kind.strip().lower()
    if not sep:
        raise ProfileError(f"rate profile {spec!r}: expected KIND:ARGS, one of {SPEC_HELP}")
    if kind == "constant":
        r = _rate(body, spec)
        return RateProfile(spec, "constant", np.array([0.0]), np.array([r]))
    if kind == "steps":
        times, values = [], []
        for item in body.split(","):
            rate_text, at, time_text = item.partition("@")
            if not at:
                raise ProfileError(f"rate profile {spec!r}: step {item!r} must be RATE@TIME")
            values.append(_rate(rate_text, spec))
            times.append(_number(time_text, "time", spec))
        if any(t < 0 for t in times) or any(b <= a for a, b in zip(times, times[1:])):
            raise ProfileError(f"rate profile {spec!r}: step times must be >= 0 and strictly "
                               f"increasing")
        return RateProfile(spec, "steps", np.array(times), np.array(values))
    if kind == "sine":
        parts = body.split(",")
        if len(parts) not in (2, 3):
            raise ProfileError(f"rate profile {spec!r}: expected sine:AMP,FREQ_HZ[,OFFSET]")
        amp = _rate(parts[0], spec)
        freq = _number(parts[1], "frequency", spec)
        off = _rate(parts[2], spec) if len(parts) == 3 else 0.0
        if freq < 0:
            raise ProfileError(f"rate profile {spec!r}: frequency must be >= 0 Hz")
        if abs(amp) + abs(off) > MAX_RATE:
            raise ProfileError(f"rate profile {spec!r}: |AMP| + |OFFSET| exceeds {MAX_RATE:g}")
        return RateProfile(spec, "sine", np.array([0.0]), np.array([off]), amp, freq, off)
    if kind == "ramp":
        parts = body.split(",")
        if len(parts) not in (2, 3):
            raise ProfileError(f"rate profile {spec!r}: expected ramp:R0,R1[,T]")
        r0, r1 = _rate(parts[0], spec), _rate(parts[1], spec)
        if len(parts) == 3:
            t_end = _number(parts[2], "ramp time", spec)
        elif duration is not None:
            t_end = float(duration)
        else:
            raise ProfileError(f"rate profile {spec!r}: give the ramp time (ramp:R0,R1,T) when "
                               f"the run has no fixed duration")
        if not t_end > 0:
            raise ProfileError(f"rate profile {spec!r}: ramp time must be > 0 s")
        return RateProfile(spec, "ramp", np.array([0.0, t_end]), np.array([r0, r1]))
    if kind == "file":
        return _read_csv(spec, Path(body))
    raise ProfileError(f"rate profile {spec!r}: unknown kind {kind!r}; expected {SPEC_HELP}")


def _read_csv(spec: str, path: Path) -> RateProfile:
    try:
        text = path.read_text()
    except OSError as exc:
        raise ProfileError(f"rate profile {spec!r}: cannot read {path} ({exc.strerror})") from None
    times, values = [], []
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or row[0].strip().startswith("#"):
            continue
        if len(row) < 2:
            raise ProfileError(f"rate profile {spec!r}: {path}:{lineno}: expected 't, rate'")
        try:
            t, r = float(row[0]), float(row[1])
        except ValueError:
            if lineno == 1 and not times:
                continue        # header
            raise ProfileError(f"rate profile {spec!r}: {path}:{lineno}: not numbers: "
                               f"{row[:2]}") from None
        if not (math.isfinite(t) and math.isfinite(r)):
            raise ProfileError(f"rate profile {spec!r}: {path}:{lineno}: non-finite value")
        if abs(r) > MAX_RATE:
            raise ProfileError(f"rate profile {spec!r}: {path}:{lineno}: rate {r:g} rad/s "
                               f"outside [-{MAX_RATE:g}, {MAX_RATE:g}]")
        times.append(t)
        values.append(r)
    if not times:
        raise ProfileError(f"rate profile {spec!r}: {path} has no (t, rate) rows")
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ProfileError(f"rate profile {spec!r}: {path}: times must be strictly increasing")
    return RateProfile(spec, "file", np.array(times), np.array(values))
