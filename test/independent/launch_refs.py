"""Read the package's launch files without the `launch` package (it is not installable here).

What the XML frontend accepts is taken from the ros2/launch and ros2/launch_ros sources of the
Jazzy branches (ros2/launch 09403fcebedb68dd259e9ab6b35bd8712b6596ec, ros2/launch_ros
62c56e53e86812023697fe330c83d327f54e7b18): the tag names registered with ``expose_action``,
the substitution names registered with ``expose_substitution``, and the attributes each
``parse`` method reads with ``entity.get_attr``. Only what our files use is listed, each with
the source file it comes from; :data:`PYTHON_API` does the same for the Python launch files.
"""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

#: tag -> attributes its parser reads (launch.action.Action.parse reads 'if' / 'unless')
XML_TAGS: dict[str, set[str]] = {
    # launch/launch/launch_description.py: the root element
    "launch": {"version"},
    # launch/launch/actions/declare_launch_argument.py  (expose_action('arg'))
    "arg": {"name", "default", "description", "choice", "if", "unless"},
    # launch/launch/actions/group_action.py  (expose_action('group'))
    "group": {"scoped", "forwarding", "if", "unless"},
    # launch/launch/actions/include_launch_description.py  (expose_action('include'))
    "include": {"file", "if", "unless"},
    # launch_ros/launch_ros/actions/node.py  (expose_action('node')) + ExecuteProcess.parse
    "node": {"pkg", "exec", "name", "namespace", "exec_name", "args", "ros_args", "output",
             "respawn", "respawn_delay", "cwd", "launch-prefix", "emulate_tty",
             "sigterm_timeout", "sigkill_timeout", "if", "unless"},
}
#: child element -> attributes (Node.parse_nested_parameters; IncludeLaunchDescription.parse)
XML_CHILDREN: dict[tuple[str, str], set[str]] = {
    ("node", "param"): {"name", "value", "type", "from", "allow_substs"},
    ("include", "arg"): {"name", "value"},
}
#: launch/launch/frontend/type_utils.py get_data_type_from_identifier
PARAM_TYPES = {"str", "bool", "float", "int", "list_of_str", "list_of_bool", "list_of_float",
               "list_of_int", "yaml"}
#: substitutions: 'var' (launch/substitutions/launch_configuration.py), 'find-pkg-share'
#: (launch_ros/substitutions/find_package.py)
XML_SUBSTITUTIONS = {"var", "find-pkg-share"}

#: module -> name -> keyword arguments of the callable (None: not called with keywords here)
PYTHON_API: dict[str, dict[str, set[str] | None]] = {
    # launch/launch/__init__.py, launch/launch/launch_description.py
    "launch": {"LaunchDescription": set()},
    # launch/launch/actions/{declare_launch_argument,group_action,include_launch_description}.py
    "launch.actions": {
        "DeclareLaunchArgument": {"default_value", "description", "choices"},
        "GroupAction": {"scoped", "forwarding", "launch_configurations"},
        "IncludeLaunchDescription": {"launch_arguments"},
    },
    # launch/launch/launch_description_sources/python_launch_description_source.py
    "launch.launch_description_sources": {"PythonLaunchDescriptionSource": set()},
    # launch/launch/substitutions/{launch_configuration,path_join_substitution}.py
    "launch.substitutions": {"LaunchConfiguration": {"default"},
                             "PathJoinSubstitution": set()},
    # launch_ros/launch_ros/actions/node.py (Node.__init__; **kwargs go to ExecuteProcess /
    # ExecuteLocal: output, name of the process, ...)
    "launch_ros.actions": {"Node": {"executable", "package", "name", "namespace", "exec_name",
                                    "parameters", "remappings", "ros_arguments", "arguments",
                                    "output", "respawn", "emulate_tty"}},
    # launch_ros/launch_ros/parameter_descriptions.py ParameterValue(value, *, value_type)
    "launch_ros.parameter_descriptions": {"ParameterValue": {"value_type"}},
    # launch_ros/launch_ros/substitutions/find_package.py
    "launch_ros.substitutions": {"FindPackageShare": set()},
}

_SUBST = re.compile(r"\$\(([a-z_-]+)(?:\s+([^)]*))?\)")


@dataclass
class XmlLaunch:
    """What one XML launch file declares and references."""

    path: Path
    root: ET.Element
    args: dict[str, dict[str, str]] = field(default_factory=dict)   # name -> attributes
    substitutions: list[tuple[str, str]] = field(default_factory=list)   # (kind, argument)
    nodes: list[ET.Element] = field(default_factory=list)
    includes: list[ET.Element] = field(default_factory=list)


def read_xml_launch(path: Path) -> XmlLaunch:
    """Parse ``path`` and collect its arguments, substitutions, nodes and includes."""
    tree = ET.parse(path)
    info = XmlLaunch(path, tree.getroot())
    for elem in info.root.iter():
        for value in elem.attrib.values():
            info.substitutions += [(m.group(1), (m.group(2) or "").strip())
                                   for m in _SUBST.finditer(value)]
        if elem.tag == "arg" and elem in list(info.root):
            info.args[elem.get("name")] = dict(elem.attrib)
        elif elem.tag == "node":
            info.nodes.append(elem)
        elif elem.tag == "include":
            info.includes.append(elem)
    return info


def resolve(value: str, args: dict[str, str], share: Path) -> str:
    """Expand ``$(var NAME)`` from ``args`` and ``$(find-pkg-share mrig_sim)`` to ``share``."""
    def sub(m: re.Match) -> str:
        kind, arg = m.group(1), (m.group(2) or "").strip()
        if kind == "var":
            return args[arg]
        if kind == "find-pkg-share" and arg == "mrig_sim":
            return str(share)
        raise KeyError(f"cannot resolve $({kind} {arg})")
    return _SUBST.sub(sub, value)


@dataclass
class PythonLaunch:
    """Imports and keyword calls of one Python launch file."""

    path: Path
    tree: ast.Module
    imports: dict[str, str] = field(default_factory=dict)   # name -> module
    calls: list[tuple[str, set[str]]] = field(default_factory=list)   # (name, keywords)


def read_python_launch(path: Path) -> PythonLaunch:
    """Compile ``path`` (SyntaxError if it does not) and collect its imports and calls."""
    source = path.read_text()
    compile(source, str(path), "exec")
    tree = ast.parse(source, str(path))
    info = PythonLaunch(path, tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            for alias in node.names:
                info.imports[alias.asname or alias.name] = node.module
        elif isinstance(node, ast.Import):
            for alias in node.names:
                info.imports[alias.asname or alias.name] = alias.name
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            info.calls.append((node.func.id, {k.arg for k in node.keywords if k.arg}))
    return info


def params_file_keys(path: Path) -> set[str]:
    """Top-level keys (node names) of a ROS 2 params file."""
    import yaml  # noqa: PLC0415
    return set(yaml.safe_load(path.read_text()))


# --------------------------------------------------------------- cross-check against the source

LAUNCH_COMMIT = "09403fcebedb68dd259e9ab6b35bd8712b6596ec"        # ros2/launch jazzy
LAUNCH_ROS_COMMIT = "62c56e53e86812023697fe330c83d327f54e7b18"    # ros2/launch_ros jazzy

#: tag -> (repository, files whose parse methods read its attributes)
XML_TAG_SOURCES = {
    "arg": ("launch", ["launch/launch/actions/declare_launch_argument.py",
                       "launch/launch/action.py"]),
    "group": ("launch", ["launch/launch/actions/group_action.py", "launch/launch/action.py"]),
    "include": ("launch", ["launch/launch/actions/include_launch_description.py",
                           "launch/launch/action.py"]),
    "node": ("launch_ros", ["launch_ros/launch_ros/actions/node.py"]),
}
#: where Node's **kwargs and its XML attributes continue (ExecuteProcess -> ExecuteLocal)
NODE_BASES = ["launch/launch/actions/execute_process.py", "launch/launch/actions/execute_local.py",
              "launch/launch/action.py"]


def _module_file(module: str) -> tuple[str, str]:
    """'launch.actions' -> ('launch', 'launch/launch/actions/__init__.py')."""
    repo = "launch_ros" if module.startswith("launch_ros") else "launch"
    return repo, f"{repo}/{module.replace('.', '/')}/__init__.py"


def init_parameters(source: str, class_name: str) -> set[str] | None:
    """Parameter names of ``class_name.__init__`` in ``source`` (None: class not there);
    ``'**'`` is in the set when it takes ``**kwargs``."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ClassDef) and node.name == class_name:
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and item.name == "__init__":
                    a = item.args
                    names = {x.arg for x in a.args + a.kwonlyargs + a.posonlyargs}
                    return names | ({"**"} if a.kwarg else set())
            return set()
    return None


# ------------------------------------------- what launch_ros would start (for the node tests)

_TYPES = {"bool": bool, "float": float, "int": int, "str": str}


def _typed(text: str, type_name: str | None) -> object:
    """A <param value=... type=...> as launch_ros evaluates it (ParameterValue(value_type=T);
    without a type: yaml.safe_load, evaluate_parameters.py)."""
    import yaml  # noqa: PLC0415
    if type_name == "str":
        return text
    value = yaml.safe_load(text) if text else ""
    if type_name == "float" and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type_name is not None and not isinstance(value, _TYPES[type_name]):
        raise TypeError(f"{text!r} is not a {type_name}")
    return value


def node_invocation(launch_file: Path, arguments: dict[str, str], share: Path,
                    tmp_dir: Path) -> tuple[str, list[str]]:
    """(fully qualified node name, the arguments after ``--ros-args``) that launch_ros builds
    for the one <node> of ``launch_file`` with launch ``arguments`` (Node._perform_substitutions
    and execute in launch_ros/actions/node.py): ``-r __node:=NAME``, ``-r __ns:=/NS`` when a
    namespace is set, then one ``--params-file`` per <param from>, and the named <param>s in a
    params file keyed with the node's fully qualified name (launch_ros writes them to a
    temporary file with ``yaml.dump``), in the order of the file."""
    import yaml  # noqa: PLC0415
    info = read_xml_launch(launch_file)
    values = {n: a.get("default", "") for n, a in info.args.items()}
    unknown = set(arguments) - set(values)
    if unknown:
        raise KeyError(f"{launch_file.name} declares no argument(s) {sorted(unknown)}")
    values.update(arguments)
    values = {n: resolve(v, values, share) for n, v in values.items()}
    node = info.nodes[0]
    name = resolve(node.get("name"), values, share)
    ns = resolve(node.get("namespace", ""), values, share).strip("/")
    fqn = f"/{ns}/{name}" if ns else f"/{name}"
    ros_args = ["-r", f"__node:={name}"] + (["-r", f"__ns:=/{ns}"] if ns else [])
    inline: dict[str, object] = {}

    def flush() -> None:
        if inline:
            path = tmp_dir / f"launch_params_{len(list(tmp_dir.glob('launch_params_*')))}.yaml"
            path.write_text(yaml.dump({fqn: {"ros__parameters": dict(inline)}},
                                      default_flow_style=False))
            ros_args.extend(["--params-file", str(path)])
            inline.clear()

    for param in node.findall("param"):
        if param.get("from") is not None:
            flush()
            ros_args.extend(["--params-file", resolve(param.get("from"), values, share)])
        else:
            inline[param.get("name")] = _typed(resolve(param.get("value"), values, share),
                                               param.get("type"))
    flush()
    return fqn, ros_args


def include_invocations(launch_file: Path, arguments: dict[str, str], share: Path,
                        tmp_dir: Path) -> list[tuple[str, list[str]]]:
    """:func:`node_invocation` of every <include> of ``launch_file`` (its arguments resolved
    with ``arguments`` over the file's defaults)."""
    info = read_xml_launch(launch_file)
    values = {n: a.get("default", "") for n, a in info.args.items()}
    values.update(arguments)
    out = []
    for inc in info.includes:
        passed = {a.get("name"): resolve(a.get("value"), values, share)
                  for a in inc.findall("arg")}
        out.append(node_invocation(Path(resolve(inc.get("file"), values, share)), passed, share,
                                   tmp_dir))
    return out
