"""`mrig-sim params --yaml`: a complete, stable params file; config/default.yaml is its output.

The node reading the generated file unchanged is tested in test_node_ros_integration.py.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mrig_sim.cli.main import main
from mrig_sim.params import ALL_SPECS, ParameterSet, defaults, flatten, load_yaml
from mrig_sim.params.params_file import params_yaml, range_comment, yaml_scalar

ROOT = Path(__file__).resolve().parents[1]


def _cli_yaml(capsys, *extra) -> str:
    assert main(["params", "--yaml", *extra]) == 0
    return capsys.readouterr().out


def test_default_yaml_is_the_generated_file(capsys):
    """Regenerate and compare: after a schema change run `make params-yaml`."""
    generated = _cli_yaml(capsys)
    assert (ROOT / "config" / "default.yaml").read_text() == generated, (
        "config/default.yaml is out of date: run `make params-yaml` "
        "(= mrig-sim params --yaml > config/default.yaml)")


def test_output_is_stable_across_processes():
    runs = [subprocess.run([sys.executable, "-m", "mrig_sim.cli", "params", "--yaml"],
                           capture_output=True, text=True, check=True).stdout for _ in range(2)]
    assert runs[0] == runs[1] == params_yaml()


def test_every_parameter_with_its_default_and_type(capsys):
    doc = yaml.safe_load(_cli_yaml(capsys))       # PyYAML, YAML 1.1: the strictest reader here
    assert list(doc) == ["mrig_gyro"] and list(doc["mrig_gyro"]) == ["ros__parameters"]
    values = flatten(doc["mrig_gyro"]["ros__parameters"])
    assert list(values) != [] and set(values) == {s.name for s in ALL_SPECS}
    for name, value in defaults().items():
        got = values[name]
        if isinstance(value, tuple):        # float_array: a YAML list of floats
            assert all(type(v) is float for v in got), name
            got = tuple(got)
        assert got == value and type(got) is type(value), name
    ParameterSet(values)


def test_each_value_carries_its_description_unit_and_range(capsys):
    lines = _cli_yaml(capsys).splitlines()
    for spec in ALL_SPECS:
        key = spec.name.rsplit(".", 1)[-1]
        hits = [i for i, ln in enumerate(lines)
                if ln.strip().startswith(f"{key}: ") and ln.endswith("# " + range_comment(spec))]
        assert hits, spec.name
        assert any(lines[i - 1].strip() == f"# {spec.description}" for i in hits), spec.name
    assert range_comment(ALL_SPECS[0]) == "[m] (0, 0.1]"


@pytest.mark.parametrize("value", [0.0, 1.0, -6.5e-4, 1e-7, 4.2e-4, 1.7e11, 1e6, 999999.5,
                                   0.1, 1e-300, 2.5e-4, 5e-324, 1.2345678901234567e-05])
def test_float_text_reads_back_exactly_as_a_float(value):
    spec = next(s for s in ALL_SPECS if s.kind == "float")
    text = yaml_scalar(spec, value)
    back = yaml.safe_load(f"x: {text}")["x"]
    assert type(back) is float and back == value, text


def test_node_key_option(capsys, tmp_path):
    text = _cli_yaml(capsys, "--node-key", "/robot1/mrig_gyro")
    assert list(yaml.safe_load(text)) == ["/robot1/mrig_gyro"]
    path = tmp_path / "r1.yaml"
    path.write_text(text)
    assert load_yaml(path, node_name="/robot1/mrig_gyro") == defaults()
    assert list(yaml.safe_load(_cli_yaml(capsys, "--node-key", "/**"))) == ["/**"]


def test_cli_config_accepts_the_generated_file(capsys, tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(_cli_yaml(capsys))
    assert main(["modes", "--config", str(path), "--json"]) == 0


def test_cli_config_ignores_qos_overrides_like_use_sim_time(tmp_path):
    """The node's params file may carry qos_overrides.* (rclpy's names); the CLI reads the
    same file and ignores them, but still refuses an unknown schema-like name."""
    from mrig_sim.params import ParameterError, build_parameters

    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n    qos_overrides:\n"
                    "      /imu:\n        publisher:\n          reliability: best_effort\n"
                    "    excitation:\n      dc_voltage: 12.0\n")
    assert build_parameters(path)["excitation.dc_voltage"] == 12.0
    path.write_text("/**:\n  ros__parameters:\n    qos_override:\n      depth: 3\n")
    with pytest.raises(ParameterError, match="qos_override.depth: unknown parameter"):
        build_parameters(path)
