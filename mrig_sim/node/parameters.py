"""ROS parameter descriptors from the one schema, and rclpy <-> Python value conversion.

Every name of :data:`mrig_sim.params.ALL_SPECS` is declared on the node with a
``ParameterDescriptor``: the description carries the unit and the allowed range (exclusive
bounds and cross-parameter rules included), ``FloatingPointRange`` / ``IntegerRange`` are set
where both bounds are finite (ROS ranges are inclusive: exclusive bounds, NaN and the
``inner_radius < outer_radius`` rule are enforced by :mod:`mrig_sim.params` validation in the
node's on-set callback), string choices go to ``additional_constraints``, and nothing is
read-only. Nested YAML keys of a params file are the dotted names.

Nothing here needs ``rclpy.init``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.parameter import Parameter

from mrig_sim.params import ALL_SPECS, SPECS_BY_NAME, ParameterSpec

_TYPES = {"float": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER,
          "str": ParameterType.PARAMETER_STRING, "bool": ParameterType.PARAMETER_BOOL,
          "float_array": ParameterType.PARAMETER_DOUBLE_ARRAY}

#: cross-parameter rules stated in the descriptors (checked by ParameterSet validation)
_EXTRA_RULES = {
    "geometry.inner_radius": "must be smaller than geometry.outer_radius",
    "geometry.outer_radius": "must be larger than geometry.inner_radius and 10 x geometry.gap",
    "geometry.gap": "must be smaller than 0.1 x geometry.outer_radius",
}

#: changing these re-solves the eigenproblem (off the timer thread)
STRUCTURE_NOTE = "structure parameter: a change re-solves the eigenproblem (~0.1 s, off the " \
                 "publishing thread)"


def unit_text(spec: ParameterSpec) -> str:
    if spec.unit in ("", None):
        return "no unit"
    if spec.unit == "1":
        return "dimensionless"
    return f"unit {spec.unit}"


def descriptor_for(spec: ParameterSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of one schema entry (see the module docstring)."""
    constraints = [f"allowed: {spec.range_text()}"]
    if spec.name in _EXTRA_RULES:
        constraints.append(_EXTRA_RULES[spec.name])
    if spec.group == "structure":
        constraints.append(STRUCTURE_NOTE)
    desc = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[spec.kind],
        description=f"{spec.description} [{unit_text(spec)}; range {spec.range_text()}]",
        additional_constraints="; ".join(constraints),
        read_only=False,
        dynamic_typing=False,
    )
    lo, hi = spec.minimum, spec.maximum
    finite = lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi)
    if finite and spec.kind == "float":
        desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                        step=0.0)]
    elif finite and spec.kind == "int":
        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return desc


def ros_value(spec: ParameterSpec, value: object) -> object:
    """A Python value of the ROS type of ``spec`` (ints become floats for float parameters)."""
    if spec.kind == "float" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if spec.kind == "float_array":
        return [float(v) for v in value]
    return value


def declarations() -> list[tuple[str, object, ParameterDescriptor]]:
    """(name, default, descriptor) for ``Node.declare_parameters('', ...)``."""
    return [(s.name, ros_value(s, s.default), descriptor_for(s)) for s in ALL_SPECS]


def coerce_overrides(overrides: dict[str, Parameter]) -> list[str]:
    """Make integer overrides of float parameters doubles, in place (``dc_voltage: 10`` in a
    params file would otherwise abort the declaration with a type error). Returns the names
    changed."""
    fixed = []
    for name, param in list(overrides.items()):
        spec = SPECS_BY_NAME.get(name)
        if (spec is not None and spec.kind == "float"
                and param.type_ == Parameter.Type.INTEGER):
            overrides[name] = Parameter(name, value=float(param.value))
            fixed.append(name)
        elif (spec is not None and spec.kind == "float_array"
                and param.type_ == Parameter.Type.INTEGER_ARRAY):
            overrides[name] = Parameter(name, value=[float(v) for v in param.value])
            fixed.append(name)
    return fixed


def schema_updates(parameters) -> dict[str, object]:
    """{name: value} of the schema parameters in a list of rclpy Parameters (others skipped)."""
    out = {}
    for p in parameters:
        if p.name in SPECS_BY_NAME:
            value = p.value
            if SPECS_BY_NAME[p.name].kind == "float_array" and hasattr(value, "__len__") \
                    and not isinstance(value, str):
                value = tuple(value)        # rclpy gives array.array('d') for DOUBLE_ARRAY
            out[p.name] = value
    return out


def parameters_json(params: Mapping[str, object]) -> str:
    """JSON of a full parameter set (sorted keys), as stored in a bag's custom_data."""
    return json.dumps({k: list(params[k]) if isinstance(params[k], tuple) else params[k]
                       for k in sorted(params)}, sort_keys=True)
