"""Packaging checks: package.xml, setup.py/setup.cfg, requirements, and a real `colcon build`.

The colcon test copies the work tree into a temporary workspace (src/mrig_sim), builds it with
the venv's colcon (colcon-ros, so it must show up as ros.ament_python) and inspects install/.
"""

import configparser
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from independent.launch_refs import read_xml_launch, resolve

ROOT = Path(__file__).resolve().parents[1]
PKG = 'mrig_sim'
VENV = Path(os.environ.get('VIRTUAL_ENV') or sys.prefix)

REQUIRED_EXEC_DEPENDS = {
    'rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'std_srvs', 'diagnostic_msgs',
    'rosgraph_msgs', 'nav_msgs', 'rcl_interfaces',
    'python3-numpy', 'python3-scipy', 'python3-yaml', 'python3-matplotlib',
}
CONSOLE_SCRIPTS = {
    'mrig-sim': 'mrig_sim.cli.main:main',
    'mrig_gyro_node': 'mrig_sim.node.main:main',
}
# Not copied into the temporary colcon workspace.
COPY_EXCLUDE = {'.venv', '.git', 'build', 'install', 'log', 'out', '__pycache__',
                '.pytest_cache', '.ruff_cache'}


# ---------------------------------------------------------------------------------- helpers

def _check_installed_launch_files(share, exec_dir):
    """Every launch file is in share/launch; every file a launch file references through
    $(find-pkg-share mrig_sim) (with the argument defaults and include values) and every
    executable it starts exist in the installed tree. Returns the problems found."""
    problems = []
    installed = sorted((share / 'launch').glob('*.launch.*'))
    if sorted(p.name for p in installed) != sorted(p.name for p in (ROOT / 'launch').glob(
            '*.launch.*')):
        problems.append(f'launch files in {share / "launch"}: {[p.name for p in installed]}')
    for path in (p for p in installed if p.suffix == '.xml'):
        info = read_xml_launch(path)
        defaults = {n: a.get('default', '') for n, a in info.args.items()}
        for elem in info.root.iter():
            values = {a.get('name'): a.get('value') for a in elem.findall('arg')}
            for value in elem.attrib.values():
                if '$(find-pkg-share mrig_sim)' in value:
                    target = Path(resolve(value, {**defaults, **values}, share))
                    if not target.is_file():
                        problems.append(f'{path.name}: {value} -> {target} not installed')
        for node in info.nodes:
            if not (exec_dir / node.get('exec')).is_file():
                problems.append(f'{path.name}: executable {node.get("exec")} not in {exec_dir}')
    return problems


def _setup_distribution():
    """Run setup.py up to option parsing (nothing is built) and return the Distribution."""
    import setuptools  # noqa: F401  (installs its distutils shim before the import below)
    from distutils.core import run_setup

    cwd = os.getcwd()
    os.chdir(ROOT)  # setup.py globs config/*.yaml relative to the package root
    try:
        return run_setup(str(ROOT / 'setup.py'), script_args=[], stop_after='config')
    finally:
        os.chdir(cwd)


def _parse_package_xml():
    from catkin_pkg.package import parse_package

    warnings = []
    package = parse_package(str(ROOT / 'package.xml'), warnings=warnings)
    return package, warnings


def _module_exists(target):
    """'mrig_sim.cli.main:main' -> does mrig_sim/cli/main.py (or a package) exist in the tree?"""
    module = target.split(':')[0]
    path = ROOT.joinpath(*module.split('.'))
    return path.with_suffix('.py').is_file() or (path / '__init__.py').is_file()


def _source_files():
    """Files to copy into the workspace: git's view (tracked + untracked, not ignored)."""
    if (ROOT / '.git').exists() and shutil.which('git'):
        out = subprocess.run(
            ['git', 'ls-files', '-z', '--cached', '--others', '--exclude-standard'],
            cwd=ROOT, check=True, capture_output=True).stdout
        rels = [Path(p) for p in out.decode().split('\0') if p]
        return [r for r in rels
                if (ROOT / r).is_file() and not COPY_EXCLUDE.intersection(r.parts)]
    rels = []
    for dirpath, dirnames, filenames in os.walk(ROOT):
        dirnames[:] = [d for d in dirnames
                       if d not in COPY_EXCLUDE and not d.endswith('.egg-info')]
        rels += [Path(dirpath, f).relative_to(ROOT) for f in filenames]
    return rels


def _copy_tree(dest):
    for rel in _source_files():
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)


def _run(cmd, cwd, env, timeout=180):
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)
    output = f'$ {" ".join(map(str, cmd))}\n[exit {proc.returncode}]\n{proc.stdout}\n{proc.stderr}'
    return proc, output


# ------------------------------------------------------------------------------ package.xml

def test_package_xml_parses_without_warnings():
    package, warnings = _parse_package_xml()
    assert warnings == []
    package.validate()  # raises InvalidPackage (e.g. on a maintainer email catkin_pkg rejects)
    assert package.package_format == 3
    assert package.name == PKG
    assert package.version == '0.1.0'
    assert package.description.strip()
    assert package.licenses == ['Apache-2.0']
    assert package.maintainers and all(m.email for m in package.maintainers)
    assert package.get_build_type() == 'ament_python'
    assert 'ament_python' in {d.name for d in package.buildtool_depends}


def test_package_xml_dependencies():
    package, _ = _parse_package_xml()
    exec_depends = {d.name for d in package.exec_depends}
    missing = REQUIRED_EXEC_DEPENDS - exec_depends
    assert not missing, f'exec_depend missing in package.xml: {sorted(missing)}'
    assert 'python3-pytest' in {d.name for d in package.test_depends}


# ------------------------------------------------------------------------ setup.py / setup.cfg

def test_console_scripts_declared():
    dist = _setup_distribution()
    scripts = {}
    for line in dist.entry_points.get('console_scripts', []):
        name, target = (part.strip() for part in line.split('=', 1))
        scripts[name] = target
    assert scripts == CONSOLE_SCRIPTS


def test_setup_metadata():
    dist = _setup_distribution()
    package, _ = _parse_package_xml()
    assert dist.get_name() == PKG
    assert dist.get_version() == package.version
    assert PKG in dist.packages
    assert not any(p == 'test' or p.startswith('test.') for p in dist.packages)

    data_files = {dest: list(files) for dest, files in dist.data_files}
    assert data_files['share/ament_index/resource_index/packages'] == ['resource/' + PKG]
    assert data_files['share/' + PKG] == ['package.xml']
    configs = sorted(str(p.relative_to(ROOT)) for p in (ROOT / 'config').glob('*.yaml'))
    assert sorted(data_files['share/' + PKG + '/config']) == configs
    launches = sorted(str(p.relative_to(ROOT)) for p in (ROOT / 'launch').glob('*.launch.*'))
    assert launches and sorted(data_files['share/' + PKG + '/launch']) == launches

    requires = {re.split(r'[<>=!\[ ;]', r)[0].lower() for r in dist.install_requires}
    assert not any(r == 'rclpy' or r.startswith('ros-') for r in requires), (
        'rclpy comes from ROS / the ros-jazzy-* wheels, not install_requires')
    assert 'pytest' in dist.extras_require.get('test', [])  # `colcon test` needs this


def test_version_matches_module():
    package, _ = _parse_package_xml()
    init = (ROOT / PKG / '__init__.py').read_text()
    match = re.search(r'^__version__\s*=\s*[\'"]([^\'"]+)[\'"]', init, re.M)
    if match:
        assert match.group(1) == package.version


def test_setup_cfg_installs_scripts_in_lib_pkg():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / 'setup.cfg')
    assert cfg.get('develop', 'script_dir') == '$base/lib/' + PKG
    assert cfg.get('install', 'install_scripts') == '$base/lib/' + PKG
    assert (ROOT / 'resource' / PKG).is_file()


def test_python_subpackages_have_init():
    """find_packages() skips directories without __init__.py: their modules would not ship."""
    missing = sorted(
        str(d.relative_to(ROOT)) for d in (ROOT / PKG).rglob('*')
        if d.is_dir() and d.name != '__pycache__' and any(d.glob('*.py'))
        and not (d / '__init__.py').is_file())
    assert not missing, f'python directories without __init__.py (not packaged): {missing}'


def test_requirements_pin_jazzy():
    lines = [ln.split('#')[0].strip() for ln in (ROOT / 'requirements.txt').read_text().splitlines()]
    names = {re.split(r'[<>=!\[ ;]', ln)[0].lower() for ln in lines if ln}
    assert 'ros-jazzy-rclpy' in names
    assert 'ros-jazzy-common-interfaces' in names
    # The bare distributions resolve to the newest ROS release (Kilted), not Jazzy.
    assert not any(n.startswith('ros-') and not n.startswith('ros-jazzy-') for n in names)


# ------------------------------------------------------------------------------ colcon build

@pytest.mark.slow
def test_colcon_build(tmp_path):
    colcon = VENV / 'bin' / 'colcon'
    if not colcon.exists():
        colcon = shutil.which('colcon')
    assert colcon, 'colcon not found: pip install -r requirements-dev.txt'

    ws = tmp_path / 'ws'
    src = ws / 'src' / PKG
    _copy_tree(src)

    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = str(VENV)  # else the venv's message packages leave the index
    env['COLCON_HOME'] = str(tmp_path / 'colcon_home')  # ignore any user colcon defaults
    env['PATH'] = f'{VENV / "bin"}{os.pathsep}{env.get("PATH", "")}'
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    for var in ('COLCON_PREFIX_PATH', 'COLCON_DEFAULTS_FILE', 'CMAKE_PREFIX_PATH'):
        env.pop(var, None)

    proc, out = _run([colcon, 'list', '--base-paths', 'src'], ws, env)
    assert proc.returncode == 0, out
    rows = [ln.split('\t') for ln in proc.stdout.splitlines() if ln.strip()]
    assert [r[0] for r in rows] == [PKG], out
    assert rows[0][-1] == '(ros.ament_python)', (
        'colcon did not take package.xml (catkin_pkg rejected it?): ' + out)

    t0 = time.monotonic()
    proc, out = _run([colcon, 'build', '--base-paths', 'src', '--executor', 'sequential',
                      '--event-handlers', 'console_direct+'], ws, env)
    build_s = time.monotonic() - t0
    print(f'colcon build: {build_s:.1f} s')
    assert proc.returncode == 0, out

    inst = ws / 'install' / PKG
    expected = [
        inst / 'share' / PKG / 'package.xml',
        inst / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG,
        inst / 'share' / PKG / 'hook' / 'ament_prefix_path.dsv',  # colcon-ros' ament hook
    ] + [inst / 'lib' / PKG / name for name in CONSOLE_SCRIPTS]
    expected += [inst / 'share' / PKG / 'config' / p.name for p in (ROOT / 'config').glob('*.yaml')]
    expected += [inst / 'share' / PKG / 'launch' / p.name for p in (ROOT / 'launch').iterdir()
                 if '.launch.' in p.name]
    missing = [str(p.relative_to(ws)) for p in expected if not p.exists()]
    assert not missing, f'missing in install/: {missing}\n{out}'
    problems = _check_installed_launch_files(inst / 'share' / PKG, inst / 'lib' / PKG)
    assert not problems, problems

    # In the sourced overlay, python and ament_index must resolve mrig_sim to install/.
    probe = ('import mrig_sim; '
             'from ament_index_python.packages import get_package_share_directory as share; '
             'print(mrig_sim.__file__); print(share("mrig_sim")); print(share("sensor_msgs"))')
    proc, out = _run(['bash', '-c', 'source install/setup.bash && exec "$@"', 'bash',
                      str(VENV / 'bin' / 'python'), '-c', probe], ws, env, timeout=60)
    assert proc.returncode == 0, out
    module_file, pkg_share, msgs_share = proc.stdout.strip().splitlines()[-3:]
    assert Path(module_file).resolve().is_relative_to((ws / 'install').resolve()), out
    assert Path(pkg_share).resolve() == (inst / 'share' / PKG).resolve(), out
    assert Path(msgs_share).resolve() == (VENV / 'share' / 'sensor_msgs').resolve(), out

    # The installed executables run, once their modules exist (written by others).
    for name, target in CONSOLE_SCRIPTS.items():
        if not _module_exists(target):
            continue
        if name == 'mrig_gyro_node' and os.environ.get('MRIG_SIM_NETNS') != '1':
            continue  # may start rclpy: only inside tools/run_tests.sh's namespace
        proc, out = _run(['bash', '-c', 'source install/setup.bash && exec "$@"', 'bash',
                          str(inst / 'lib' / PKG / name), '--help'], ws, env, timeout=60)
        assert proc.returncode == 0 and proc.stdout.strip(), out


# ------------------------------------------------------------------------------- pip install

@pytest.mark.slow
def test_pip_install_puts_launch_and_config_files_in_share(tmp_path):
    """`pip install .` (a copy of the tree, into a temporary prefix, offline: no build
    isolation, no dependencies, --ignore-installed so that the venv's editable install is left
    alone) installs share/mrig_sim/{launch,config} with every file the
    launch files reference, and the console scripts."""
    src = tmp_path / 'src'
    _copy_tree(src)
    prefix = tmp_path / 'prefix'
    env = dict(os.environ, PIP_NO_INDEX='1', PYTHONDONTWRITEBYTECODE='1')
    proc, out = _run([str(VENV / 'bin' / 'python'), '-m', 'pip', 'install', '-q', '--no-deps',
                      '--no-build-isolation', '--no-index', '--ignore-installed',
                      '--prefix', str(prefix), str(src)],
                     tmp_path, env, timeout=300)
    assert proc.returncode == 0, out
    share = prefix / 'share' / PKG
    for rel in ['package.xml'] + [str(p.relative_to(ROOT)) for p in (ROOT / 'config').glob(
            '*.yaml')]:
        assert (share / rel).is_file(), rel
    # pip puts console scripts in <prefix>/bin (colcon, via setup.cfg, in lib/mrig_sim)
    problems = _check_installed_launch_files(share, prefix / 'bin')
    assert not problems, problems
    # the venv's own (editable) mrig_sim is untouched
    probe = 'import mrig_sim; print(mrig_sim.__file__)'
    proc, out = _run([str(VENV / 'bin' / 'python'), '-c', probe],
                     tmp_path, dict(os.environ), timeout=60)
    assert proc.returncode == 0 and Path(proc.stdout.strip()).parent == ROOT / PKG, out
