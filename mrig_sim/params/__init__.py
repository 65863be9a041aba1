"""Parameter schema, validation and loading shared by the CLI and the ROS node."""

from .errors import ParameterError
from .schema import ALL_SPECS, CORE_NAMES, NODE_SPECS, SPECS, SPECS_BY_NAME, ParameterSpec, defaults
from .values import (
    NODE_NAME,
    ParameterSet,
    build_parameters,
    flatten,
    load_yaml,
    parse_assignment,
    validate_value,
)

__all__ = ["ALL_SPECS", "CORE_NAMES", "NODE_NAME", "NODE_SPECS", "SPECS", "SPECS_BY_NAME", "ParameterError", "ParameterSet",
           "ParameterSpec", "build_parameters", "defaults", "flatten", "load_yaml",
           "parse_assignment", "validate_value"]
