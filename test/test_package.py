# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the ROS 2 packaging: a colcon build installs what ``ros2 run`` needs.

The repository is copied into a workspace under ``tmp_path`` (nothing is written into the work
tree) and built with the venv's colcon, isolated install layout, as on a robot PC.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
from typing import Any

import pytest
from repo_files import REPO, XARM6_URDF

PACKAGE = 'nullspace_collision'
EXECUTABLES = ('detector', 'mock_xarm', 'replay', 'record', 'nullspace-collision')
#: What the nodes import at run time (DESIGN.md topics, services and parameters).
EXEC_DEPENDS = (
    'rclpy', 'sensor_msgs', 'std_msgs', 'std_srvs', 'geometry_msgs', 'diagnostic_msgs',
    'python3-numpy', 'python3-yaml', 'pinocchio',
)
#: Interface packages among the exec_depends and the sub-module that must import.
INTERFACES = {
    'sensor_msgs': 'msg', 'std_msgs': 'msg', 'std_srvs': 'srv', 'geometry_msgs': 'msg',
    'diagnostic_msgs': 'msg', 'rosgraph_msgs': 'msg',
}
#: Folders of the repository that setup.py installs below share/<package>/.
SHARED_TREES = ('config', 'launch', 'bags')
_IGNORE = shutil.ignore_patterns(
    '.venv', '.git', '.mypy_cache', '.ruff_cache', '.pytest_cache', '.hypothesis',
    '__pycache__', '*.egg-info', 'build', 'install', 'log',
)


def console_scripts() -> list[tuple[str, str, str]]:
    """Return (name, module, function) of every console script declared in setup.py."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            for keyword in node.keywords:
                if keyword.arg == 'entry_points':
                    entries = ast.literal_eval(keyword.value)['console_scripts']
                    out = []
                    for entry in entries:
                        name, target = (part.strip() for part in entry.split('=', 1))
                        module, function = target.split(':', 1)
                        out.append((name, module, function))
                    return out
    raise AssertionError('setup.py has no setup(entry_points=...) literal')


def setup_version() -> str:
    """Return the version= literal of setup.py."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'version':
            return str(ast.literal_eval(node.value))
    raise AssertionError('setup.py has no version= literal')


@pytest.fixture(scope='module')
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a colcon workspace in which a copy of this repository has been built."""
    root = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPO, root / 'src' / PACKAGE, ignore=_IGNORE)
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.is_file(), f'colcon is not installed beside {sys.executable}'
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'PYTHONDONTWRITEBYTECODE': '1', 'COLCON_HOME': str(root / 'colcon_home')}
    proc = subprocess.run(
        [str(colcon), '--log-base', 'log', 'build', '--base-paths', 'src',
         '--build-base', 'build', '--install-base', 'install', '--event-handlers',
         'console_direct-'],
        cwd=root, env=env, capture_output=True, text=True, timeout=240, check=False,
    )
    log = f'{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}'
    assert proc.returncode == 0, f'colcon build failed:\n{log}'
    return root


@pytest.fixture(scope='module')
def prefix(workspace: Path) -> Path:
    """Return the package's install prefix (colcon's isolated layout)."""
    return workspace / 'install' / PACKAGE


def installed_python(prefix: Path) -> Path:
    """Return the site-packages directory of the installed package."""
    found = sorted(prefix.glob('lib/python3*/site-packages'))
    assert found, f'no lib/python3*/site-packages under {prefix}'
    return found[0]


def run_env(prefix: Path) -> dict[str, str]:
    """Return the environment ``ros2 run`` would give: the install prefix first."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(installed_python(prefix)), *filter(None, [env.get('PYTHONPATH')])])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(prefix), *filter(None, [env.get('AMENT_PREFIX_PATH')])])
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


# -- the installed tree -----------------------------------------------------------------------

@pytest.mark.parametrize('name', EXECUTABLES)
def test_executable_is_installed_where_ros2_run_looks(prefix: Path, name: str) -> None:
    """lib/nullspace_collision/<name> exists and is executable (what `ros2 run` starts)."""
    path = prefix / 'lib' / PACKAGE / name
    assert path.is_file(), f'{path.relative_to(prefix)} missing'
    assert os.access(path, os.X_OK)


def test_ament_index_marker_and_share_files(prefix: Path) -> None:
    """The ament index marker, package.xml and config/xarm6.urdf are installed under share/."""
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    share = prefix / 'share' / PACKAGE
    assert (share / 'package.xml').read_bytes() == (REPO / 'package.xml').read_bytes()
    assert (share / 'config' / 'xarm6.urdf').read_bytes() == (
        XARM6_URDF).read_bytes()


def test_every_shared_file_is_installed(prefix: Path) -> None:
    """Every file of config/, launch/ and bags/ is installed at the same path under share/."""
    share = prefix / 'share' / PACKAGE
    missing = []
    for folder in SHARED_TREES:
        for path in sorted((REPO / folder).rglob('*')):
            if path.is_file() and '__pycache__' not in path.parts:
                rel = path.relative_to(REPO)
                if not (share / rel).is_file():
                    missing.append(str(rel))
    assert not missing, f'not installed: {missing}'


def test_installed_package_finds_its_share_directory(prefix: Path, tmp_path: Path) -> None:
    """With the install prefix on the path, ament_index finds share/ and the package imports."""
    code = (
        'import json, nullspace_collision\n'
        'from ament_index_python.packages import get_package_share_directory\n'
        "print(json.dumps({'module': nullspace_collision.__file__, "
        "'share': get_package_share_directory('nullspace_collision')}))\n"
    )
    proc = subprocess.run([sys.executable, '-c', code], cwd=tmp_path, env=run_env(prefix),
                          capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    assert Path(found['module']).resolve().is_relative_to(prefix.resolve())
    assert Path(found['share']).resolve() == (prefix / 'share' / PACKAGE).resolve()


def test_installed_cli_runs(prefix: Path, tmp_path: Path) -> None:
    """`ros2 run nullspace_collision nullspace-collision paper-table --json` works installed."""
    script = prefix / 'lib' / PACKAGE / 'nullspace-collision'
    proc = subprocess.run([str(script), 'paper-table', '--json'], cwd=tmp_path,
                          env=run_env(prefix), capture_output=True, text=True, timeout=60,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['c3_branch'] in ('up', 'down')


# -- package.xml and setup.py -----------------------------------------------------------------

def parsed_package() -> Any:
    """Return package.xml parsed and validated by catkin_pkg (what colcon uses)."""
    from catkin_pkg.package import parse_package

    package = parse_package(str(REPO / 'package.xml'))
    package.validate()
    return package


def test_package_xml_is_format_3_ament_python() -> None:
    """package.xml: format 3, the package's name and setup.py's version, ament_python."""
    package = parsed_package()
    assert package.package_format == 3
    assert package.name == PACKAGE
    assert package.version == setup_version()
    assert package.get_build_type() == 'ament_python'
    assert (REPO / 'resource' / PACKAGE).is_file()


def test_package_xml_exec_depends() -> None:
    """package.xml lists the run-time dependencies the nodes use, each once."""
    names = [dep.name for dep in parsed_package().exec_depends]
    assert len(names) == len(set(names)), names
    missing = sorted(set(EXEC_DEPENDS) - set(names))
    assert not missing, f'missing exec_depend: {missing}'


def test_interface_exec_depends_import() -> None:
    """Every ROS interface package in exec_depend imports in this environment."""
    names = {dep.name for dep in parsed_package().exec_depends}
    for name, sub in INTERFACES.items():
        if name in names:
            importlib.import_module(f'{name}.{sub}')


def test_console_scripts_are_the_executables() -> None:
    """setup.py declares exactly the executables of the design, nothing more or less."""
    assert sorted(name for name, _, _ in console_scripts()) == sorted(EXECUTABLES)


@pytest.mark.parametrize('name,module,function', console_scripts(),
                         ids=[entry[0] for entry in console_scripts()])
def test_console_script_target_exists(name: str, module: str, function: str) -> None:
    """The module a console script points at imports and has the callable it names."""
    try:
        spec = importlib.util.find_spec(module)
    except ModuleNotFoundError:
        spec = None
    if spec is None:
        pytest.fail(f'console script {name!r}: module {module} does not exist', pytrace=False)
    loaded = importlib.import_module(module)
    assert callable(getattr(loaded, function, None)), f'{module} has no callable {function}()'
