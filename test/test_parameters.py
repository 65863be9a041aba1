"""Parameter validation (mrig_sim.params and mrig_sim.resonator.parameters): bad input is
rejected with a ParameterError (a ValueError) whose message names the parameter and its allowed
range; updates are atomic; YAML files and ``--set`` assignments load as a ROS node would."""

from __future__ import annotations

import math
import textwrap

import pytest

from mrig_sim.params import (
    SPECS_BY_NAME,
    ParameterError,
    ParameterSet,
    build_parameters,
    load_yaml,
    parse_assignment,
    validate_value,
)
from mrig_sim.resonator.parameters import (
    Defects,
    Excitation,
    Geometry,
    Material,
    ResonatorConfig,
)

NAN, INF = float("nan"), float("inf")


def rejected(factory, *fragments):
    """Assert ``factory()`` raises ParameterError whose message contains every fragment."""
    with pytest.raises(ParameterError) as info:
        factory()
    assert isinstance(info.value, ValueError)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message


def range_of(name):
    return SPECS_BY_NAME[name].range_text()


def test_parameter_error_is_a_value_error():
    assert issubclass(ParameterError, ValueError)


# ----------------------------------------------------------------------------- geometry

@pytest.mark.parametrize("inner", [420e-6, 500e-6])
def test_inner_radius_not_smaller_than_outer(inner):
    msg = rejected(lambda: Geometry(inner_radius=inner), "geometry.inner_radius",
                   "geometry.outer_radius")
    assert "smaller than" in msg
    rejected(lambda: ParameterSet({"geometry.inner_radius": inner}), "geometry.inner_radius",
             "smaller than", "geometry.outer_radius")


@pytest.mark.parametrize("field", ["outer_radius", "inner_radius", "gap", "height"])
@pytest.mark.parametrize("value", [0.0, -1e-6])
def test_non_positive_sizes(field, value):
    name = f"geometry.{field}"
    rejected(lambda: Geometry(**{field: value}), name, range_of(name))
    rejected(lambda: ParameterSet({name: value}), name, range_of(name))
    assert range_of(name).startswith("(0, ")        # exclusive lower bound at zero


def test_gap_must_be_small_against_radius():
    rejected(lambda: Geometry(gap=0.1 * 420e-6), "geometry.gap", "outer radius")


@pytest.mark.parametrize("nu", [0.5, -1.0, 0.7, -1.5, 1.0])
def test_poisson_ratio_outside_open_interval(nu):
    rejected(lambda: Material(poisson_ratio=nu), "material.poisson_ratio", "(-1, 0.5)")


@pytest.mark.parametrize("nu", [0.4999, -0.9999, 0.0])
def test_poisson_ratio_inside_is_accepted(nu):
    assert Material(poisson_ratio=nu).poisson_ratio == nu


@pytest.mark.parametrize("field", ["youngs_modulus", "density"])
def test_non_positive_material(field):
    name = f"material.{field}"
    rejected(lambda: Material(**{field: 0.0}), name, range_of(name))
    rejected(lambda: Material(**{field: -1.0}), name, range_of(name))


# ------------------------------------------------------------------ resonator and friends

@pytest.mark.parametrize("q", [0.0, -1.0, -68230.0])
def test_quality_factor_must_be_positive(q):
    rejected(lambda: ResonatorConfig(quality_factor=q), "resonator.quality_factor",
             range_of("resonator.quality_factor"))
    rejected(lambda: ParameterSet({"resonator.quality_factor": q}), "resonator.quality_factor")


@pytest.mark.parametrize("n", [1, 0, -3, 21])
def test_mode_number_range(n):
    rejected(lambda: ResonatorConfig(mode_number=n), "resonator.mode_number", "[2, 20]")


def test_excitation_and_defect_ranges():
    rejected(lambda: Excitation(detuning_mode="bogus"), "excitation.detuning_mode",
             "'tongue_center'", "'fixed'")
    rejected(lambda: Excitation(dc_voltage=-1.0), "excitation.dc_voltage",
             range_of("excitation.dc_voltage"))
    rejected(lambda: Defects(density_amplitude=0.6), "defects.density_amplitude",
             range_of("defects.density_amplitude"))
    rejected(lambda: Defects(stiffness_angle=7.0), "defects.stiffness_angle",
             range_of("defects.stiffness_angle"))


# ------------------------------------------------------------------- NaN, inf and types

FLOAT_NAMES = ["geometry.outer_radius", "geometry.gap", "material.youngs_modulus",
               "material.poisson_ratio", "material.density", "resonator.quality_factor",
               "excitation.dc_voltage", "defects.density_angle"]


@pytest.mark.parametrize("name", FLOAT_NAMES)
@pytest.mark.parametrize("value", [NAN, INF, -INF])
def test_non_finite_rejected(name, value):
    spec = SPECS_BY_NAME[name]
    rejected(lambda: validate_value(spec, value), name, spec.range_text())
    rejected(lambda: ParameterSet({name: value}), name, spec.range_text())


@pytest.mark.parametrize("value", [NAN, INF])
def test_non_finite_rejected_for_int(value):
    rejected(lambda: ResonatorConfig(mode_number=value), "resonator.mode_number", "[2, 20]")


@pytest.mark.parametrize("name", FLOAT_NAMES)
@pytest.mark.parametrize("value", ["1e-4", "abc", True, False, None, [1.0], {"a": 1}])
def test_wrong_type_for_float(name, value):
    spec = SPECS_BY_NAME[name]
    msg = rejected(lambda: validate_value(spec, value), name, spec.range_text())
    assert "float" in msg


def test_wrong_type_via_objects():
    rejected(lambda: Geometry(gap="2.7e-7"), "geometry.gap", "float")
    rejected(lambda: Material(density=True), "material.density", "bool")
    rejected(lambda: ResonatorConfig(mode_number="3"), "resonator.mode_number")
    rejected(lambda: ResonatorConfig(mode_number=True), "resonator.mode_number")
    rejected(lambda: Excitation(detuning_mode=3), "excitation.detuning_mode")


@pytest.mark.parametrize("value", [3.5, 2.000001])
def test_fractional_float_for_int_rejected(value):
    rejected(lambda: ResonatorConfig(mode_number=value), "resonator.mode_number", "[2, 20]")


def test_integral_float_for_int_rejected():
    rejected(lambda: ResonatorConfig(mode_number=3.0), "resonator.mode_number")


def test_int_is_accepted_for_float():
    assert Material(density=2329).density == 2329.0
    assert isinstance(Material(density=2329).density, float)


def test_unknown_parameter_names():
    rejected(lambda: ParameterSet({"geometry.radius": 1e-4}), "geometry.radius", "unknown")
    rejected(lambda: ParameterSet().updated({"nope": 1}), "nope", "unknown")
    rejected(lambda: build_parameters(assignments=["material.rho=2000"]), "material.rho",
             "unknown")


# ------------------------------------------------------------------------------ atomicity

def test_updated_is_atomic():
    base = ParameterSet()
    before = base.as_dict()
    # one good and one bad value: nothing applies
    rejected(lambda: base.updated({"material.density": 3000.0, "geometry.gap": -1.0}),
             "geometry.gap")
    # individually valid values that together break b < a
    rejected(lambda: base.updated({"geometry.outer_radius": 1e-4}), "geometry.inner_radius")
    rejected(lambda: base.updated({"excitation.dc_voltage": 5.0,
                                   "resonator.mode_number": 1}), "resonator.mode_number")
    assert base.as_dict() == before
    # validated as a whole: a change of both radii that is only consistent together
    new = base.updated({"geometry.outer_radius": 1e-4, "geometry.inner_radius": 5e-5})
    assert new["geometry.outer_radius"] == 1e-4 and new["geometry.inner_radius"] == 5e-5
    assert base.as_dict() == before
    assert new.changed_names(base) == {"geometry.outer_radius", "geometry.inner_radius"}


def test_parameter_set_is_read_only():
    p = ParameterSet()
    with pytest.raises(TypeError):
        p["geometry.gap"] = 1e-7                    # Mapping, not MutableMapping


# ------------------------------------------------------------------------ YAML and --set

def write(tmp_path, text, name="params.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_load_yaml_nested_node_section(tmp_path):
    path = write(tmp_path, """
        mrig_gyro:
          ros__parameters:
            use_sim_time: true
            geometry:
              outer_radius: 5.0e-4
              inner_radius: 2.5e-4
            excitation:
              dc_voltage: 12
              detuning_mode: fixed
            resonator:
              mode_number: 4
        other_node:
          ros__parameters:
            geometry:
              outer_radius: 9.0e-4
        """)
    values = load_yaml(path)
    assert values["geometry.outer_radius"] == 5e-4
    assert values["resonator.mode_number"] == 4
    p = build_parameters(path)
    assert p["geometry.outer_radius"] == 5e-4 and p["geometry.inner_radius"] == 2.5e-4
    assert p["excitation.dc_voltage"] == 12.0 and isinstance(p["excitation.dc_voltage"], float)
    assert p["excitation.detuning_mode"] == "fixed"
    assert p["resonator.mode_number"] == 4
    assert "use_sim_time" not in p
    config = ResonatorConfig.from_parameters(p)
    assert config.geometry.outer_radius == 5e-4 and config.mode_number == 4


def test_load_yaml_wildcard_and_override_order(tmp_path):
    path = write(tmp_path, """
        /**:
          ros__parameters:
            material:
              density: 2000.0
            defects:
              density_amplitude: 1.0e-3
        """)
    p = build_parameters(path, ["defects.density_amplitude=2e-3", "material.density=2100"])
    assert p["material.density"] == 2100.0            # later wins
    assert p["defects.density_amplitude"] == 2e-3
    # a bad file value is rejected with the parameter's name
    bad = write(tmp_path, """
        /**:
          ros__parameters:
            material:
              poisson_ratio: 0.6
        """, "bad.yaml")
    rejected(lambda: build_parameters(bad), "material.poisson_ratio", "(-1, 0.5)")


def test_load_yaml_errors(tmp_path):
    rejected(lambda: load_yaml(tmp_path / "missing.yaml"), "cannot read")
    rejected(lambda: load_yaml(write(tmp_path, "a: [1, 2", "broken.yaml")), "invalid YAML")
    rejected(lambda: load_yaml(write(tmp_path, "- 1\n- 2\n", "list.yaml")), "mapping")
    rejected(lambda: load_yaml(write(tmp_path, """
        some_other_node:
          ros__parameters:
            geometry:
              gap: 2.0e-7
        """, "other.yaml")), "mrig_gyro", "ros__parameters")


def test_load_yaml_exponent_without_dot(tmp_path):
    path = write(tmp_path, """
        mrig_gyro:
          ros__parameters:
            geometry:
              gap: 3e-7
        """)
    assert build_parameters(path)["geometry.gap"] == 3e-7


def test_parse_assignment():
    # YAML 1.1 reads 1e-6 as a string; --set must still give a float
    assert parse_assignment("geometry.gap=1e-6") == ("geometry.gap", 1e-6)
    assert isinstance(parse_assignment("geometry.gap=1e-6")[1], float)
    assert parse_assignment("geometry.gap=2.7e-7") == ("geometry.gap", 2.7e-7)
    assert parse_assignment("excitation.detuning_mode=fixed") == (
        "excitation.detuning_mode", "fixed")
    name, value = parse_assignment("excitation.dc_voltage=.nan")
    assert name == "excitation.dc_voltage" and math.isnan(value)
    assert parse_assignment("resonator.mode_number=4") == ("resonator.mode_number", 4)
    assert parse_assignment(" defects.density_angle = -0.5") == ("defects.density_angle", -0.5)
    for text in ("geometry.gap", "=1e-6", ""):
        rejected(lambda: parse_assignment(text), "NAME=VALUE")


def test_set_values_are_validated():
    p = build_parameters(assignments=["geometry.gap=1e-6", "excitation.detuning_mode=fixed",
                                      "excitation.detuning=-1e-3"])
    assert p["geometry.gap"] == 1e-6
    assert p["excitation.detuning_mode"] == "fixed" and p["excitation.detuning"] == -1e-3
    rejected(lambda: build_parameters(assignments=["excitation.dc_voltage=.nan"]),
             "excitation.dc_voltage", "not finite")
    rejected(lambda: build_parameters(assignments=["geometry.gap=.inf"]), "geometry.gap")
    rejected(lambda: build_parameters(assignments=["material.density=heavy"]),
             "material.density", "float")
    rejected(lambda: build_parameters(assignments=["excitation.detuning_mode=free"]),
             "excitation.detuning_mode", "'fixed'")
    rejected(lambda: build_parameters(assignments=["material.density=true"]),
             "material.density", "bool")
