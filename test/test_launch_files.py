"""The launch files in launch/, checked without `launch` (not installable here).

`ros2 launch` itself is not run. Checked: every XML file parses and uses only tags, attributes,
parameter types and substitutions that the Jazzy launch / launch_ros XML parsers accept
(independent/launch_refs.py names the source of each); every ``$(var X)`` is a declared
argument; the node's executable is a console script of setup.py; every parameter it sets is a
schema parameter; every ``$(find-pkg-share mrig_sim)/...`` file exists in the source tree (the
installed share/ is checked in test_packaging.py); includes pass only arguments the included
file declares; each params file given to a namespaced node is keyed for that namespace; the
Python files compile and import / call only names of the real launch / launch_ros API; the XML
and Python twins declare the same arguments and defaults; the README documents them.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from independent.launch_refs import (
    PARAM_TYPES,
    PYTHON_API,
    XML_CHILDREN,
    XML_SUBSTITUTIONS,
    XML_TAGS,
    params_file_keys,
    read_python_launch,
    read_xml_launch,
    resolve,
)

from mrig_sim.params import SPECS_BY_NAME

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch"
XML_FILES = sorted(LAUNCH.glob("*.launch.xml"))
PY_FILES = sorted(LAUNCH.glob("*.launch.py"))
#: the arguments the issue asks of the single-gyro launch files
GYRO_ARGS = {"params_file", "namespace", "use_sim_time", "publish_rate", "recording",
             "recording_path"}


def _console_scripts() -> set[str]:
    text = (ROOT / "setup.py").read_text()
    return set(re.findall(r"'([\w-]+) = [\w.]+:\w+'", text))


def test_launch_files_exist():
    names = {p.name for p in LAUNCH.iterdir()}
    assert {"mrig_gyro.launch.xml", "mrig_gyro.launch.py", "mrig_two_gyros.launch.xml",
            "mrig_two_gyros.launch.py"} <= names


@pytest.mark.parametrize("path", XML_FILES, ids=lambda p: p.name)
def test_xml_uses_only_known_tags_attributes_and_substitutions(path):
    info = read_xml_launch(path)
    assert info.root.tag == "launch"
    parents = {c: p for p in info.root.iter() for c in p}
    for elem in info.root.iter():
        parent = parents.get(elem)
        if parent is not None and (parent.tag, elem.tag) in XML_CHILDREN:
            allowed = XML_CHILDREN[(parent.tag, elem.tag)]
        else:
            assert elem.tag in XML_TAGS, f"{path.name}: unknown tag <{elem.tag}>"
            allowed = XML_TAGS[elem.tag]
        extra = set(elem.attrib) - allowed
        assert not extra, f"{path.name}: <{elem.tag}> attributes {extra} are not parsed"
        if elem.tag == "param" and "type" in elem.attrib:
            assert elem.get("type") in PARAM_TYPES
    for kind, arg in info.substitutions:
        assert kind in XML_SUBSTITUTIONS, f"{path.name}: $({kind} ...) not used in our files"
        if kind == "var":
            assert arg in info.args, f"{path.name}: $(var {arg}) is not a declared argument"
        else:
            assert arg == "mrig_sim"
    for name, attrs in info.args.items():
        assert attrs.get("description", "").strip(), f"{path.name}: argument {name} undocumented"


@pytest.mark.parametrize("path", XML_FILES, ids=lambda p: p.name)
def test_xml_references_exist_in_the_source_tree(path):
    """Executables are console scripts; parameters are schema parameters; files exist."""
    info = read_xml_launch(path)
    for node in info.nodes:
        assert node.get("pkg") == "mrig_sim"
        assert node.get("exec") in _console_scripts()
        assert node.get("name") == "mrig_gyro"
        for param in node.findall("param"):
            name = param.get("name")
            if name is not None:
                assert name in SPECS_BY_NAME or name == "use_sim_time", name
    defaults = {n: a.get("default", "") for n, a in info.args.items()}
    for elem in info.root.iter():
        for value in elem.attrib.values():
            if "$(find-pkg-share mrig_sim)" in value:
                rel = resolve(value, {**defaults, **_include_values(elem)}, Path("."))
                assert (ROOT / rel).is_file(), f"{path.name}: {value} -> {rel} missing"


def _include_values(elem):
    return {a.get("name"): a.get("value") for a in elem.findall("arg")}


def test_gyro_launch_arguments():
    xml = read_xml_launch(LAUNCH / "mrig_gyro.launch.xml")
    assert set(xml.args) == GYRO_ARGS
    defaults = {n: a.get("default") for n, a in xml.args.items()}
    assert defaults["params_file"] == "$(find-pkg-share mrig_sim)/config/default.yaml"
    assert defaults["publish_rate"] == repr(SPECS_BY_NAME["publish_rate"].default)
    assert defaults["recording"] == str(SPECS_BY_NAME["recording.enabled"].default).lower()
    assert defaults["recording_path"] == SPECS_BY_NAME["recording.path"].default
    node = xml.nodes[0]
    assert node.get("namespace") == "$(var namespace)"
    params = node.findall("param")
    # the params file first, then the arguments (later wins in rcl: the arguments override)
    assert params[0].get("from") == "$(var params_file)"
    set_by_args = {p.get("name"): p.get("value") for p in params[1:]}
    assert set_by_args == {"use_sim_time": "$(var use_sim_time)",
                           "publish_rate": "$(var publish_rate)",
                           "recording.enabled": "$(var recording)",
                           "recording.path": "$(var recording_path)"}
    # an empty recording path must stay a string (YAML would read '' as null)
    assert {p.get("name"): p.get("type") for p in params[1:]}["recording.path"] == "str"


def test_two_gyro_includes_match_the_included_arguments_and_params_files():
    gyro = read_xml_launch(LAUNCH / "mrig_gyro.launch.xml")
    two = read_xml_launch(LAUNCH / "mrig_two_gyros.launch.xml")
    assert len(two.includes) == 2
    namespaces, seeds, defects = [], [], []
    for inc in two.includes:
        assert inc.get("file") == "$(find-pkg-share mrig_sim)/launch/mrig_gyro.launch.xml"
        values = _include_values(inc)
        assert set(values) <= set(gyro.args), set(values) - set(gyro.args)
        ns = values["namespace"]
        params_file = ROOT / resolve(values["params_file"], {}, Path("."))
        # a namespaced node reads only '/**' or its fully qualified name from a params file
        assert params_file_keys(params_file) <= {f"/{ns}/mrig_gyro", "/**"}, params_file
        from mrig_sim.params import load_yaml

        values_file = load_yaml(params_file, node_name=f"/{ns}/mrig_gyro")
        namespaces.append(ns)
        seeds.append(values_file["seed"])
        defects.append({k: v for k, v in values_file.items() if k.startswith("defects.")})
    assert namespaces == ["robot1", "robot2"]
    assert seeds[0] != seeds[1] and defects[0] != defects[1]
    # each include sits in its own (scoped by default) group
    groups = two.root.findall("group")
    assert len(groups) == 2 and all(g.get("scoped", "true") == "true" for g in groups)


@pytest.mark.parametrize("path", PY_FILES, ids=lambda p: p.name)
def test_python_launch_compiles_and_uses_the_real_api(path):
    info = read_python_launch(path)
    launch_imports = {n: m for n, m in info.imports.items()
                      if m.split(".")[0] in ("launch", "launch_ros")}
    assert launch_imports, "no launch imports?"
    for name, module in launch_imports.items():
        assert module in PYTHON_API and name in PYTHON_API[module], f"{module}.{name}"
    api = {name: PYTHON_API[module][name] for name, module in launch_imports.items()}
    for name, keywords in info.calls:
        if name in api:
            extra = keywords - api[name]
            assert not extra, f"{path.name}: {name}() has no keyword(s) {extra}"
    funcs = [n.name for n in info.tree.body if isinstance(n, ast.FunctionDef)]
    assert "generate_launch_description" in funcs


def _py_arguments(path):
    """(name, default text) of the ARGUMENTS table / DeclareLaunchArgument calls."""
    info = read_python_launch(path)
    for node in info.tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "ARGUMENTS":
            out = {}
            for elt in node.value.elts:
                name, default = elt.elts[0].value, elt.elts[1]
                out[name] = default.value if isinstance(default, ast.Constant) else None
            return out
    raise AssertionError("no ARGUMENTS table")


def test_python_and_xml_twins_declare_the_same_arguments():
    xml = read_xml_launch(LAUNCH / "mrig_gyro.launch.xml")
    py = _py_arguments(LAUNCH / "mrig_gyro.launch.py")
    assert set(py) == set(xml.args) == GYRO_ARGS
    for name, default in py.items():
        if default is not None:         # params_file is a substitution in Python
            assert default == xml.args[name]["default"], name
    source = (LAUNCH / "mrig_gyro.launch.py").read_text()
    for key in ("use_sim_time", "publish_rate", "recording.enabled", "recording.path"):
        assert f'"{key}"' in source
    two_py = (LAUNCH / "mrig_two_gyros.launch.py").read_text()
    assert 'ROBOTS = ("robot1", "robot2")' in two_py and "mrig_gyro.launch.py" in two_py


def test_readme_documents_the_launch_arguments():
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Launch files", 1)
    assert len(section) == 2, "README has no '## Launch files' section"
    text = section[1].split("\n## ", 1)[0]
    for name in GYRO_ARGS:
        assert f"`{name}`" in text, name
    assert "ros2 launch" in text and "not run" in text
    for f in XML_FILES + PY_FILES:
        assert f.name in text


# ------------------------------------- the tables of launch_refs against the real Jazzy sources

def _git_sources():
    """show(repo, path) -> text from stored clones of ros2/launch and ros2/launch_ros at the
    commits named in launch_refs (MRIG_LAUNCH_SOURCES=dir with launch/ and launch_ros/ git
    directories; default: the stored mirrors of this machine). Skips when they are absent."""
    import os
    import subprocess

    from independent.launch_refs import LAUNCH_COMMIT, LAUNCH_ROS_COMMIT

    base = os.environ.get("MRIG_LAUNCH_SOURCES")
    dirs = ({"launch": Path(base) / "launch", "launch_ros": Path(base) / "launch_ros"} if base
            else {"launch": Path("/work/.mirror/ros2+launch/repo"),
                  "launch_ros": Path("/work/.mirror/ros2+launch_ros/repo")})
    commits = {"launch": LAUNCH_COMMIT, "launch_ros": LAUNCH_ROS_COMMIT}
    if not all(d.is_dir() for d in dirs.values()):
        pytest.skip("no stored ros2/launch + ros2/launch_ros clones (MRIG_LAUNCH_SOURCES)")

    def show(repo, path):
        proc = subprocess.run(["git", "-C", str(dirs[repo]), "show",
                               f"{commits[repo]}:{path}"], capture_output=True, text=True)
        return proc.stdout if proc.returncode == 0 else None
    return show


def test_python_api_table_matches_the_jazzy_sources():
    from independent.launch_refs import NODE_BASES, _module_file, init_parameters

    show = _git_sources()
    for module, names in PYTHON_API.items():
        repo, init = _module_file(module)
        init_text = show(repo, init)
        for name, keywords in names.items():
            if init_text is None:                   # a module file, not a package
                path = init.removesuffix("/__init__.py") + ".py"
            else:
                m = re.search(rf"^from \.(\w+) import {name}$", init_text, re.M)
                assert m, f"{module} does not export {name}"
                path = init.rsplit("/", 1)[0] + f"/{m.group(1)}.py"
            assert show(repo, path) is not None, f"{repo}:{path} missing"
            params = init_parameters(show(repo, path), name)
            assert params is not None, f"class {name} not in {path}"
            missing = set(keywords or ()) - params
            if missing and "**" in params and name == "Node":
                for base in NODE_BASES:
                    missing -= {k for k in missing if re.search(rf"\b{k}\s*:", show("launch",
                                                                                   base))}
            assert not missing, f"{module}.{name}() has no keyword(s) {missing}"


def test_xml_tables_match_the_jazzy_sources():
    from independent.launch_refs import NODE_BASES, XML_TAG_SOURCES

    show = _git_sources()
    for tag, (repo, files) in XML_TAG_SOURCES.items():
        texts = [show(repo, f) for f in files]
        assert None not in texts, files
        if tag == "node":
            texts += [show("launch", f) for f in NODE_BASES]
        assert f"@expose_action('{tag}')" in texts[0], tag
        read = set(re.findall(r"get_attr\(\s*'([\w-]+)'", "\n".join(texts)))
        assert XML_TAGS[tag] <= read, f"<{tag}>: {XML_TAGS[tag] - read} not parsed"
    node_py = show("launch_ros", "launch_ros/launch_ros/actions/node.py")
    include_py = show("launch", "launch/launch/actions/include_launch_description.py")
    for (parent, child), attrs in XML_CHILDREN.items():
        text = node_py if parent == "node" else include_py
        read = set(re.findall(r"get_attr\(\s*'([\w-]+)'", text))
        assert attrs <= read, f"<{parent}><{child}>: {attrs - read}"
    types_py = show("launch", "launch/launch/frontend/type_utils.py")
    assert PARAM_TYPES == set(re.findall(r"^\s+'(\w+)': ", types_py, re.M))
    subs = show("launch", "launch/launch/substitutions/launch_configuration.py") + show(
        "launch_ros", "launch_ros/launch_ros/substitutions/find_package.py")
    for name in XML_SUBSTITUTIONS:
        assert f"@expose_substitution('{name}')" in subs, name
