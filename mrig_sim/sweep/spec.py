"""The SPEC.yaml of ``mrig-sim sweep``: parsing and validation (one-line errors).

Schema (see the README section "Monte Carlo tolerance and yield studies")::

    runs: 1000                      # number of Monte Carlo runs (> 0)
    seed: 7                         # root of numpy SeedSequence spawning (>= 0)
    parameters: {excitation.dc_voltage: 10.0}     # base values, names of the schema
    vary:                           # sampled per run (names of the schema)
      defects.density_amplitude: {dist: lognormal, mean: -21.0, sigma: 1.0}
      defects.density_angle: {dist: uniform, low: 0.0, high: 6.283185307}
      resonator.quality_factor: {dist: normal, mean: 68230, std: 3000}
      excitation.detuning_mode: {dist: choice, values: [tongue_center, fixed]}
    protocol: {rate_profile: "constant:1", duration: 2.0, balance: false,
               control_mode: open_loop, static_duration: 2.0, output_rate: 200}
    # balance: true trims each disk first (sweep/balancing.py); trim_error_v: X [V] (needs
    # balance) adds U[-X, X] per group; control_mode sets the schema's control.mode, and
    # whole_angle is refused while the schema has no such parameter
    metrics: [split_hz, lock_in_rate_rad_s, drift_deg_h, scale_factor_error_ppm,
              arw_deg_rt_h, status]
    limits: {lock_in_rate_rad_s: [0.0, 0.01]}     # inclusive [low, high]; null = open side

Parameter names are looked up in :mod:`mrig_sim.params.schema` when a SPEC is parsed (never
a list fixed here), so parameters added to the schema later work in a SPEC at once.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import yaml

from mrig_sim.params import ParameterError, ParameterSet, validate_value
from mrig_sim.params import schema as param_schema
from mrig_sim.sensor.errors import ProfileError
from mrig_sim.sensor.profiles import parse_profile

from .errors import SweepSpecError
from .sampling import Distribution, parse_distribution

#: metrics a run can report; every one but ``status`` is a float (NaN when not measurable)
METRICS: tuple[str, ...] = ("split_hz", "lock_in_rate_rad_s", "drift_deg_h",
                            "scale_factor_error_ppm", "arw_deg_rt_h", "status")
NUMERIC_METRICS: tuple[str, ...] = tuple(m for m in METRICS if m != "status")
#: parameters a SPEC may not set: the per-run noise seed comes from SeedSequence spawning
RESERVED_PARAMETERS: frozenset[str] = frozenset({"seed"})
#: runs per chunk (one Dask task) when --chunk-size is not given (README: overhead here)
DEFAULT_CHUNK_SIZE = 8
#: the largest number of runs one SPEC may ask for (a 64-bit spawn key never overflows)
MAX_RUNS = 100_000_000
TOP_KEYS = ("runs", "seed", "parameters", "vary", "protocol", "metrics", "limits")
PROTOCOL_KEYS = ("rate_profile", "duration", "balance", "trim_error_v", "control_mode",
                 "static_duration", "output_rate")
CONTROL_MODES = ("open_loop", "whole_angle")
#: the schema parameter protocol.control_mode maps onto (added by the control branch; looked
#: up in the schema when a SPEC is parsed and when a run starts)
CONTROL_PARAMETER = "control.mode"
#: largest protocol.trim_error_v [V]: the trims themselves are a few V at 1e-4 defects
MAX_TRIM_ERROR_V = 10.0
#: parameter kinds a distribution can sample (array parameters are set under 'parameters')
SAMPLED_KINDS = ("float", "int", "str", "bool")


@dataclass(frozen=True)
class Protocol:
    """What one run does: the rate profile run [s], the static ARW segment [s], output [Hz]."""

    rate_profile: str = "constant:1"
    duration: float = 2.0
    balance: bool = False
    trim_error_v: float = 0.0           # half-width [V] of the uniform per-group trim error
    control_mode: str = "open_loop"
    static_duration: float = 2.0
    output_rate: float = 200.0

    def parameter_overrides(self) -> dict[str, object]:
        """Parameters the protocol sets on every run: ``control.mode`` = control_mode when the
        schema has that parameter (looked up at run time), else nothing (open loop)."""
        if CONTROL_PARAMETER in param_schema.SPECS_BY_NAME:
            return {CONTROL_PARAMETER: self.control_mode}
        return {}


@dataclass(frozen=True)
class SweepSpec:
    """A validated SPEC (immutable, picklable: it travels to the Dask workers)."""

    runs: int
    seed: int
    parameters: tuple[tuple[str, object], ...]
    vary: tuple[tuple[str, Distribution], ...]
    protocol: Protocol
    metrics: tuple[str, ...]
    limits: tuple[tuple[str, float, float], ...]

    @property
    def base(self) -> dict[str, object]:
        return dict(self.parameters)

    @property
    def varied_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.vary)

    def canonical(self) -> dict:
        """A JSON-able form (the resume manifest compares it)."""
        return {"runs": self.runs, "seed": self.seed, "parameters": dict(self.parameters),
                "vary": {n: d.as_dict() for n, d in self.vary},
                "protocol": self.protocol.__dict__, "metrics": list(self.metrics),
                "limits": {n: [lo, hi] for n, lo, hi in self.limits}}

    def digest(self) -> str:
        """SHA-256 of the canonical form (the same SPEC gives the same digest)."""
        text = json.dumps(self.canonical(), sort_keys=True, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a SPEC file; raise :class:`SweepSpecError` (one line) if invalid."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SweepSpecError(f"SPEC file {path}: not found") from None
    except OSError as exc:
        raise SweepSpecError(f"SPEC file {path}: cannot read ({exc.strerror})") from None
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise SweepSpecError(f"SPEC file {path}:{where} not valid YAML") from None
    return parse_spec(tree)


def _integer(value: object, what: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SweepSpecError(f"{what}: expected an integer in [{lo}, {hi}], got {value!r}")
    if not lo <= value <= hi:
        raise SweepSpecError(f"{what}: {value} is out of range; expected an integer in "
                             f"[{lo}, {hi}]")
    return value


def _positive(value: object, what: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise SweepSpecError(f"{what}: expected a positive number of {unit}, got {value!r}")
    return float(value)


def _known_parameter(name: object, where: str) -> param_schema.ParameterSpec:
    specs = param_schema.SPECS_BY_NAME          # read now: names added later are known too
    core = {s.name for s in param_schema.SPECS}
    if not isinstance(name, str) or name not in specs:
        raise SweepSpecError(f"{where}.{name}: unknown parameter (see 'mrig-sim params' for "
                             f"the list of names)")
    if name in RESERVED_PARAMETERS:
        raise SweepSpecError(f"{where}.{name}: set per run from the SPEC's seed by SeedSequence "
                             f"spawning; use the top-level 'seed'")
    if name not in core:
        raise SweepSpecError(f"{where}.{name}: a ROS-node-only parameter; it does not change a "
                             f"batch run")
    if name == CONTROL_PARAMETER:
        raise SweepSpecError(f"{where}.{name}: set by protocol.control_mode in a sweep; use "
                             f"protocol.control_mode")
    return specs[name]


def parse_spec(tree: object) -> SweepSpec:
    """Validate a SPEC mapping (as read from YAML); see the module docstring."""
    if not isinstance(tree, Mapping):
        raise SweepSpecError("SPEC: expected a mapping with keys " + ", ".join(TOP_KEYS))
    unknown = [k for k in tree if k not in TOP_KEYS]
    if unknown:
        raise SweepSpecError(f"SPEC: unknown key {unknown[0]!r}; expected one of "
                             + ", ".join(TOP_KEYS))
    if "runs" not in tree:
        raise SweepSpecError("runs: missing (the number of Monte Carlo runs, > 0)")
    runs = _integer(tree["runs"], "runs", 1, MAX_RUNS)
    seed = _integer(tree.get("seed", 0), "seed", 0, 2**63 - 1)

    base = tree.get("parameters") or {}
    if not isinstance(base, Mapping):
        raise SweepSpecError("parameters: expected a mapping NAME: VALUE")
    for name in base:
        _known_parameter(name, "parameters")
    try:
        ParameterSet(dict(base))
    except ParameterError as exc:
        raise SweepSpecError(f"parameters.{exc}") from None

    vary_tree = tree.get("vary") or {}
    if not isinstance(vary_tree, Mapping):
        raise SweepSpecError("vary: expected a mapping NAME: {dist: ..., ...}")
    vary = []
    for name, dist_tree in vary_tree.items():
        spec = _known_parameter(name, "vary")
        if spec.kind not in SAMPLED_KINDS:
            raise SweepSpecError(f"vary.{name}: a {spec.kind} parameter cannot be sampled in "
                                 f"this version; set it under 'parameters'")
        vary.append((name, parse_distribution(f"vary.{name}", spec, dist_tree)))

    protocol = _parse_protocol(tree.get("protocol") or {})
    metrics = _parse_metrics(tree.get("metrics"))
    limits = _parse_limits(tree.get("limits") or {}, metrics)
    return SweepSpec(runs=runs, seed=seed, parameters=tuple(base.items()), vary=tuple(vary),
                     protocol=protocol, metrics=metrics, limits=limits)


def _parse_protocol(tree: object) -> Protocol:
    if not isinstance(tree, Mapping):
        raise SweepSpecError("protocol: expected a mapping with keys " + ", ".join(PROTOCOL_KEYS))
    unknown = [k for k in tree if k not in PROTOCOL_KEYS]
    if unknown:
        raise SweepSpecError(f"protocol.{unknown[0]}: unknown key; expected one of "
                             + ", ".join(PROTOCOL_KEYS))
    d = Protocol()
    profile = tree.get("rate_profile", d.rate_profile)
    if not isinstance(profile, str):
        raise SweepSpecError(f"protocol.rate_profile: expected a profile string such as "
                             f"'constant:1', got {profile!r}")
    duration = _positive(tree.get("duration", d.duration), "protocol.duration", "seconds")
    try:
        parse_profile(profile, duration)
    except ProfileError as exc:
        raise SweepSpecError(f"protocol.rate_profile: {exc}") from None
    balance = tree.get("balance", d.balance)
    if not isinstance(balance, bool):
        raise SweepSpecError(f"protocol.balance: expected true or false, got {balance!r}")
    trim_error = tree.get("trim_error_v", d.trim_error_v)
    if isinstance(trim_error, bool) or not isinstance(trim_error, (int, float)) or not (
            math.isfinite(trim_error) and 0.0 <= trim_error <= MAX_TRIM_ERROR_V):
        raise SweepSpecError(f"protocol.trim_error_v: expected a number of volts in [0, "
                             f"{MAX_TRIM_ERROR_V:g}] (half-width of the uniform per-group trim "
                             f"error), got {trim_error!r}")
    if "trim_error_v" in tree and not balance:
        raise SweepSpecError("protocol.trim_error_v: only meaningful with balance: true (it is "
                             "the error of the balanced trims)")
    mode = tree.get("control_mode", d.control_mode)
    if mode not in CONTROL_MODES:
        raise SweepSpecError(f"protocol.control_mode: {mode!r} is not allowed; expected one of "
                             + ", ".join(CONTROL_MODES))
    check_control_mode(str(mode))
    static = tree.get("static_duration", d.static_duration)
    static = _positive(static, "protocol.static_duration", "seconds")
    rate = _positive(tree.get("output_rate", d.output_rate), "protocol.output_rate", "Hz")
    if static * rate < 40:
        raise SweepSpecError(f"protocol.static_duration: {static:g} s at output_rate {rate:g} Hz "
                             f"gives {static * rate:.0f} samples; the ARW estimate needs >= 40")
    return Protocol(rate_profile=profile, duration=duration, balance=balance,
                    trim_error_v=float(trim_error), control_mode=str(mode),
                    static_duration=static, output_rate=rate)


def check_control_mode(mode: str) -> None:
    """Refuse a control mode the schema cannot express (looked up now, not at import)."""
    spec = param_schema.SPECS_BY_NAME.get(CONTROL_PARAMETER)
    if spec is None:
        if mode != "open_loop":
            raise SweepSpecError(f"protocol.control_mode: {mode} needs the {CONTROL_PARAMETER} "
                                 f"parameter, which this version's schema does not have; use "
                                 f"control_mode: open_loop")
        return
    try:
        validate_value(spec, mode)
    except ParameterError as exc:
        raise SweepSpecError(f"protocol.control_mode: {exc}") from None


def _parse_metrics(value: object) -> tuple[str, ...]:
    if value is None:
        return METRICS
    if not isinstance(value, list) or not value:
        raise SweepSpecError("metrics: expected a non-empty list, a subset of "
                             + ", ".join(METRICS))
    for m in value:
        if m not in METRICS:
            raise SweepSpecError(f"metrics: unknown metric {m!r}; expected a subset of "
                                 + ", ".join(METRICS))
    if len(set(value)) != len(value):
        raise SweepSpecError("metrics: a metric is listed twice")
    return tuple(m for m in METRICS if m in value)      # one canonical column order


def _bound(value: object, what: str) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SweepSpecError(f"{what}: expected a finite number or null, got {value!r}")
    return float(value)


def _parse_limits(tree: object, metrics: tuple[str, ...]) -> tuple[tuple[str, float, float], ...]:
    if not isinstance(tree, Mapping):
        raise SweepSpecError("limits: expected a mapping METRIC: [LOW, HIGH]")
    out = []
    for name, pair in tree.items():
        if name not in NUMERIC_METRICS:
            raise SweepSpecError(f"limits.{name}: not a numeric metric; expected one of "
                                 + ", ".join(NUMERIC_METRICS))
        if name not in metrics:
            raise SweepSpecError(f"limits.{name}: the metric is not in 'metrics'")
        if not isinstance(pair, list) or len(pair) != 2:
            raise SweepSpecError(f"limits.{name}: expected [LOW, HIGH] (null for an open side), "
                                 f"got {pair!r}")
        lo, hi = _bound(pair[0], f"limits.{name}[0]"), _bound(pair[1], f"limits.{name}[1]")
        if math.isnan(lo) and math.isnan(hi):
            raise SweepSpecError(f"limits.{name}: both bounds are null")
        if not (math.isnan(lo) or math.isnan(hi)) and lo > hi:
            raise SweepSpecError(f"limits.{name}: LOW {lo:g} is above HIGH {hi:g}")
        out.append((str(name), lo, hi))
    return tuple(out)
