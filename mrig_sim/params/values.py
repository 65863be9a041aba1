"""Validation and loading of parameter values (YAML, ``--set NAME=VALUE``, ROS parameters).

A :class:`ParameterSet` is an immutable, fully validated mapping ``dotted name -> value``.
Updates are atomic: :meth:`ParameterSet.updated` validates the merged set and either returns a
new set or raises :class:`ParameterError` without changing anything.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

import yaml

from .errors import ParameterError
from .schema import SPECS, SPECS_BY_NAME, ParameterSpec

NODE_NAME = "mrig_gyro"
#: largest inner/outer radius ratio accepted (beyond it the Chebyshev seed of the eigen-solver
#: loses the flexural branch to round-off; see docs/model.md section 2)
MAX_RADIUS_RATIO = 0.99


def validate_value(spec: ParameterSpec, value: object) -> object:
    """Return ``value`` converted to the spec's type, or raise :class:`ParameterError`.

    Rules: bools are never numbers; ints are accepted for floats; NaN and infinities are
    rejected; numbers must lie in the spec's range; strings must be one of ``choices``.
    """
    name = spec.name
    if spec.kind == "float_array":
        return _validate_array(spec, value)
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{name}: expected a bool, got {type(value).__name__} {value!r}")
        return value
    if spec.kind == "str":
        if not isinstance(value, str):
            raise ParameterError(
                f"{name}: expected a string ({spec.range_text()}), got "
                f"{type(value).__name__} {value!r}")
        if spec.choices is not None and value not in spec.choices:
            raise ParameterError(f"{name}: {value!r} is not allowed; expected {spec.range_text()}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(
            f"{name}: expected {'an integer' if spec.kind == 'int' else 'a float'} in "
            f"{spec.range_text()}, got "
            f"{type(value).__name__} {value!r}")
    if spec.kind == "int":
        if isinstance(value, float):    # ROS rejects a double for an INTEGER parameter too
            raise ParameterError(f"{name}: expected an integer in {spec.range_text()}, "
                                 f"got the float {value!r}")
    else:
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{name}: {value!r} is not finite; expected {spec.range_text()}")
    lo, hi = spec.minimum, spec.maximum
    if lo is not None and (value < lo or (spec.min_exclusive and value == lo)):
        raise ParameterError(f"{name}: {value!r} is out of range; expected {spec.range_text()}")
    if hi is not None and (value > hi or (spec.max_exclusive and value == hi)):
        raise ParameterError(f"{name}: {value!r} is out of range; expected {spec.range_text()}")
    return value


def _validate_array(spec: ParameterSpec, value: object) -> tuple[float, ...]:
    """A ``float_array`` value (list, tuple, ROS array.array, numpy) as a tuple of floats."""
    name = spec.name
    if isinstance(value, (str, bytes, bool)) or not hasattr(value, "__len__"):
        raise ParameterError(f"{name}: expected a list of {spec.length} floats "
                             f"({spec.range_text()}), got {type(value).__name__} {value!r}")
    items = list(value)
    if len(items) != spec.length:
        raise ParameterError(f"{name}: expected {spec.length} values, got {len(items)} "
                             f"({items!r}); allowed: {spec.range_text()}")
    out = []
    for item in items:
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            try:
                item = float(item)          # numpy scalars
            except (TypeError, ValueError):
                raise ParameterError(f"{name}: {item!r} is not a number; expected "
                                     f"{spec.range_text()}") from None
        x = float(item)
        if not math.isfinite(x):
            raise ParameterError(f"{name}: {x!r} is not finite; expected {spec.range_text()}")
        if (spec.minimum is not None and x < spec.minimum) or (
                spec.maximum is not None and x > spec.maximum):
            raise ParameterError(f"{name}: {x!r} is out of range; expected "
                                 f"{spec.range_text()}")
        out.append(x)
    return tuple(out)


def check_group_voltages(dc_voltage: float, trims: tuple[float, ...],
                         lo: float = 0.0, hi: float = 200.0) -> None:
    """Every electrode group's DC voltage W + trim_g must lie in the voltage range [V]."""
    for g, trim in enumerate(trims):
        v = dc_voltage + trim
        if not lo <= v <= hi:
            raise ParameterError(
                f"excitation.trim_voltages: group {g} at W + trim = {dc_voltage!r} + {trim!r} "
                f"= {v:g} V is outside [{lo:g}, {hi:g}] V (excitation.dc_voltage + each trim "
                f"must stay in the voltage range)")


def check_geometry(outer_radius: float, inner_radius: float, gap: float) -> None:
    """Cross-parameter rules of the geometry that no single range can express."""
    a, b, d = outer_radius, inner_radius, gap
    if not b < a:
        raise ParameterError(
            f"geometry.inner_radius: {b!r} m must be smaller than geometry.outer_radius "
            f"({a!r} m)")
    if b / a > MAX_RADIUS_RATIO:
        raise ParameterError(
            f"geometry.inner_radius: b/a = {b / a:.6g} is above {MAX_RADIUS_RATIO} (a thin "
            f"ring); the disk eigen-solver's lowest-branch selection is validated up to "
            f"b/a = {MAX_RADIUS_RATIO}: allowed (0, {MAX_RADIUS_RATIO * a:g}) m")
    if not d < 0.1 * a:
        raise ParameterError(
            f"geometry.gap: {d!r} m must be much smaller than the outer radius ({a!r} m); "
            f"allowed (0, {0.1 * a:g}) m")


#: allowed E(T)/E0 and Q(T)/Q0: a linear temperature coefficient is a first-order model, used
#: within a factor 2 (with the default Q coefficient -1/300 1/K: T_ref - 300 K .. T_ref + 150 K)
TEMPERATURE_SCALE_RANGE = (0.5, 2.0)


def check_temperature(values: Mapping[str, object]) -> None:
    """E(T) and Q(T) = X0 (1 + tc (T - T_ref)) must stay within TEMPERATURE_SCALE_RANGE."""
    dt = float(values["environment.temperature"]) - float(
        values["environment.reference_temperature"])
    for tc_name, what in (("material.youngs_modulus_tc", "Young's modulus"),
                          ("resonator.quality_factor_tc", "quality factor")):
        scale = 1.0 + float(values[tc_name]) * dt
        if not TEMPERATURE_SCALE_RANGE[0] <= scale <= TEMPERATURE_SCALE_RANGE[1]:
            raise ParameterError(
                f"environment.temperature: {values['environment.temperature']!r} K (reference "
                f"{values['environment.reference_temperature']!r} K) scales the {what} by "
                f"{scale:.3g} with {tc_name} = {values[tc_name]!r} 1/K; the linear temperature "
                f"model is used for 1 + tc (T - T_ref) in [{TEMPERATURE_SCALE_RANGE[0]}, "
                f"{TEMPERATURE_SCALE_RANGE[1]}]")


def _check_consistency(values: Mapping[str, object]) -> None:
    names = ("geometry.outer_radius", "geometry.inner_radius", "geometry.gap")
    if all(n in values for n in names):
        check_geometry(*(float(values[n]) for n in names))
    temps = ("environment.temperature", "environment.reference_temperature",
             "material.youngs_modulus_tc", "resonator.quality_factor_tc")
    if all(n in values for n in temps):
        check_temperature(values)
    if "excitation.trim_voltages" in values and "excitation.dc_voltage" in values:
        check_group_voltages(float(values["excitation.dc_voltage"]),
                             tuple(values["excitation.trim_voltages"]))


class ParameterSet(Mapping[str, object]):
    """Immutable validated parameter values; iterate for names, index for values."""

    def __init__(self, values: Mapping[str, object] | None = None,
                 specs: Mapping[str, ParameterSpec] = SPECS_BY_NAME) -> None:
        self._specs = dict(specs)
        merged = {name: spec.default for name, spec in self._specs.items()}
        merged.update(self._validated(values or {}))
        _check_consistency(merged)
        self._values = merged

    def _validated(self, updates: Mapping[str, object]) -> dict[str, object]:
        out = {}
        for name, value in updates.items():
            spec = self._specs.get(name)
            if spec is None:
                raise ParameterError(f"{name}: unknown parameter (see 'mrig-sim params' for the "
                                     f"list of names)")
            out[name] = validate_value(spec, value)
        return out

    def updated(self, updates: Mapping[str, object]) -> ParameterSet:
        """Return a new set with ``updates`` applied, validated as a whole (atomic)."""
        merged = dict(self._values)
        merged.update(self._validated(updates))
        return ParameterSet(merged, self._specs)

    def changed_names(self, other: ParameterSet) -> set[str]:
        """Names whose value differs between ``self`` and ``other``."""
        return {n for n in self._values if self._values[n] != other.get(n)}

    @property
    def specs(self) -> Mapping[str, ParameterSpec]:
        return self._specs

    def __getitem__(self, name: str) -> object:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def as_dict(self) -> dict[str, object]:
        return dict(self._values)

    def __repr__(self) -> str:
        return f"ParameterSet({self._values!r})"


def flatten(tree: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    """Flatten nested YAML mappings into dotted names (``{'a': {'b': 1}} -> {'a.b': 1}``)."""
    out: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def load_yaml(path: str | Path, node_name: str = NODE_NAME) -> dict[str, object]:
    """Read a ROS 2 params file (``<node>: ros__parameters: ...`` or ``/**``) as dotted names.

    Raises :class:`ParameterError` for a missing file, invalid YAML or a file with no
    ``ros__parameters`` section for ``node_name`` (or ``/**``).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"--config {path}: cannot read ({exc.strerror})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"--config {path}: invalid YAML: {exc}") from None
    if not isinstance(doc, Mapping):
        raise ParameterError(f"--config {path}: expected a mapping '{node_name}: "
                             f"ros__parameters: ...'")
    values: dict[str, object] = {}
    found = False
    for key in ("/**", node_name, "/" + node_name):
        section = doc.get(key)
        if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
            values.update(flatten(section["ros__parameters"]))
            found = True
    for name, value in values.items():
        if isinstance(value, list):     # a YAML list: an array parameter's value (tuple)
            values[name] = tuple(value)
    if not found:
        raise ParameterError(f"--config {path}: no '{node_name}: ros__parameters:' (or '/**') "
                             f"section")
    return values


def parse_assignment(text: str) -> tuple[str, object]:
    """Parse ``NAME=VALUE`` (VALUE in YAML syntax: ``1e-6``, ``true``, ``fixed``)."""
    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ParameterError(f"--set {text!r}: expected NAME=VALUE")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    if isinstance(value, str):
        value = _number_or_text(value)
    return name, value


def _number_or_text(text: str) -> object:
    """``'1e-6'`` -> 1e-06 (YAML 1.1 reads it as a string), ``'.nan'`` -> nan, else text."""
    low = text.strip().lower().replace(".nan", "nan").replace(".inf", "inf")
    for convert in (int, float):
        try:
            return convert(low)
        except ValueError:
            pass
    return text


def build_parameters(config: str | Path | None = None, assignments: Iterable[str] = (),
                     specs: Mapping[str, ParameterSpec] = SPECS_BY_NAME,
                     node_name: str = NODE_NAME) -> ParameterSet:
    """Defaults, then the YAML file, then each ``NAME=VALUE`` (later wins), validated.

    ``use_sim_time`` (a parameter every ROS node has) and ``qos_overrides.*`` (declared by
    rclpy for the node's QoS) are accepted in the file and ignored.
    """
    values: dict[str, object] = {}
    if config is not None:
        values.update(load_yaml(config, node_name))
        values.pop("use_sim_time", None)
        for name in [n for n in values if n.startswith("qos_overrides.")]:
            del values[name]
        for name, value in values.items():
            # PyYAML (YAML 1.1) reads 3e-7 as a string; ROS's rcl parser reads a double
            spec = specs.get(name)
            if isinstance(value, str) and spec is not None and spec.kind in ("float", "int"):
                values[name] = _number_or_text(value)
    for text in assignments:
        name, value = parse_assignment(text)
        values[name] = value
    return ParameterSet(values, specs)


__all__ = ["NODE_NAME", "ParameterSet", "build_parameters", "flatten", "load_yaml",
           "parse_assignment", "validate_value", "SPECS"]
