# SPDX-License-Identifier: BSD-3-Clause
"""Tests of launch/detector.launch.py, read with ``ast`` (``launch`` is not installable here)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from repo_files import REPO

LAUNCH = REPO / 'launch' / 'detector.launch.py'


def parse(path: Path) -> ast.Module:
    """Return the syntax tree of a Python file."""
    return ast.parse(path.read_text(encoding='utf-8'), filename=str(path))


def constants(tree: ast.Module) -> dict[str, str]:
    """Return the module-level ``NAME = 'string'`` assignments."""
    out = {}
    for node in tree.body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name)
                and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)):
            out[node.targets[0].id] = node.value.value
    return out


def string(node: ast.expr, names: dict[str, str]) -> str | None:
    """Return the string a constant or a module-level name stands for, else None."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.Name):
        return names.get(node.id)
    return None


def calls(tree: ast.Module, name: str) -> list[ast.Call]:
    """Return every call of ``name(...)`` in the tree."""
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and isinstance(n.func, ast.Name) and n.func.id == name]


def keyword(call: ast.Call, name: str) -> ast.expr | None:
    """Return the value of keyword argument ``name`` of ``call``."""
    return next((k.value for k in call.keywords if k.arg == name), None)


def console_scripts() -> set[str]:
    """Return the console script names declared in setup.py."""
    out = set()
    for node in ast.walk(parse(REPO / 'setup.py')):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and '=' in node.value:
            name, _, target = node.value.partition('=')
            if ':' in target:
                out.add(name.strip())
    return out


@pytest.fixture(scope='module')
def tree() -> ast.Module:
    """Return the launch file's syntax tree."""
    return parse(LAUNCH)


def test_defines_generate_launch_description(tree: ast.Module) -> None:
    """The file defines generate_launch_description() with no required arguments."""
    funcs = [n for n in tree.body if isinstance(n, ast.FunctionDef)
             and n.name == 'generate_launch_description']
    assert len(funcs) == 1
    assert not funcs[0].args.args


def test_names_only_installed_executables(tree: ast.Module) -> None:
    """Every Node names this package and one of setup.py's console scripts."""
    names = constants(tree)
    nodes = calls(tree, 'Node')
    assert nodes
    scripts = console_scripts()
    assert {'detector', 'mock_xarm'} <= scripts
    executables = set()
    for node in nodes:
        package = keyword(node, 'package')
        executable = keyword(node, 'executable')
        assert package is not None and string(package, names) == 'nullspace_collision'
        assert executable is not None
        exe = string(executable, names)
        assert exe in scripts, exe
        executables.add(exe)
    assert 'detector' in executables


def test_files_it_names_exist(tree: ast.Module) -> None:
    """Every path built with PathJoinSubstitution below the package share exists in the repo."""
    names = constants(tree)
    joins = calls(tree, 'PathJoinSubstitution')
    assert joins
    for join in joins:
        [parts] = join.args
        assert isinstance(parts, ast.List)
        first, *rest = parts.elts
        assert isinstance(first, ast.Call) and isinstance(first.func, ast.Name)
        assert first.func.id == 'FindPackageShare'
        assert string(first.args[0], names) == 'nullspace_collision'
        relative = [string(p, names) for p in rest]
        assert all(relative), 'only constant path parts'
        assert (REPO.joinpath(*relative)).is_file(), relative  # type: ignore[arg-type]


def test_remaps_joint_states_and_offers_the_mock(tree: ast.Module) -> None:
    """The detector is remapped to /xarm/joint_states by default; use_mock starts the mock."""
    names = constants(tree)
    arguments = {string(c.args[0], names): c for c in calls(tree, 'DeclareLaunchArgument')}
    assert {'use_mock', 'params_file', 'joint_states'} <= set(arguments)
    default = keyword(arguments['joint_states'], 'default_value')
    assert default is not None and string(default, names) == '/xarm/joint_states'
    for node in calls(tree, 'Node'):
        remaps = keyword(node, 'remappings')
        assert isinstance(remaps, ast.List)
        sources = [string(t.elts[0], names) for t in remaps.elts if isinstance(t, ast.Tuple)]
        assert 'joint_states' in sources
        exe = string(keyword(node, 'executable'), names)  # type: ignore[arg-type]
        condition = keyword(node, 'condition')
        if exe == 'mock_xarm':
            assert isinstance(condition, ast.Call)
            assert ast.unparse(condition) == "IfCondition(use_mock)"
        else:
            assert condition is None
