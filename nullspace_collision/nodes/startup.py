# SPDX-License-Identifier: BSD-3-Clause
"""Start-up of a node process: rclpy's initialisation, with one readable line when it fails.

rcl refuses a bad ``--params-file`` or a malformed ``--ros-args`` with log lines of its own
and an exception whose text carries C source locations. :func:`init_ros` checks the
parameter files first (:func:`params_file_problem`), holds rcl's log lines back while it
initialises, and returns the reason in one line; every node's ``main`` prints it as
``<node>: error: <reason>`` and exits with code 2.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Sequence
import re
import sys
from typing import Any

import rclpy
from rclpy.node import Node

from ..exceptions import NullspaceCollisionError, YamlFileError
from ..held_stderr import HeldStderr
from ..values import load_yaml
from .spinning import run_node

__all__ = ['init_ros', 'node_main', 'params_file_problem']


def _params_files(argv: Sequence[str]) -> list[str]:
    """Return the files given with ``--params-file`` in ``argv``."""
    return [argv[k + 1] for k, arg in enumerate(argv[:-1]) if arg == '--params-file']


def _has_section(node: Any) -> bool:
    if not isinstance(node, dict):
        return False
    return 'ros__parameters' in node or any(_has_section(v) for v in node.values())


def params_file_problem(path: str, node_name: str = 'detector') -> str | None:
    """Return why ``path`` is not a usable ROS parameters file, or None if it looks fine.

    Checks what rcl would refuse with an unreadable message: a missing or unreadable file,
    invalid YAML, and a file without ``<node>: ros__parameters:`` sections.

    Args:
        path: the file given with ``--params-file``.
        node_name: the node's name, for the message.
    """
    try:
        data = load_yaml(path)
    except YamlFileError as err:
        if not err.readable:
            return f'--params-file: {path!r} cannot be read ({err.detail})'
        return f'--params-file: {path!r} is {err.problem}'
    if not isinstance(data, dict) or not _has_section(data):
        return (f'--params-file: {path!r} is not a ROS parameters file, expected '
                f'"/**:" or "{node_name}:" sections with "ros__parameters:" mappings')
    return None


def _unknown_ros_args(err: BaseException) -> str:
    """Return the arguments an ``UnknownROSArgsError`` names, separated by spaces.

    rclpy has no public way to get them: the Jazzy wheel's ``UnknownROSArgsError`` carries
    only the Python ``repr`` of the list as its text (measured: ``rclpy.init(args=['x',
    '--ros-args', '--bogus', '-x'])`` raises it with ``str(err) == "['--bogus', '-x']"`` and
    ``err.args == ("['--bogus', '-x']",)``), so the list is read back from that literal.
    """
    try:
        return ' '.join(map(str, ast.literal_eval(str(err))))
    except (ValueError, SyntaxError, TypeError):
        return str(err)


#: The C source locations rcl appends to its error text. rclpy has no public API for the
#: reason without them: the Jazzy wheel's ``RCLError`` text is, measured for ``-p threshold``,
#: "failed to initialize rcl: Couldn't parse parameter override rule: '-p threshold'. Error:
#: Expected lexeme type (22) not found, search ended at index 9, at
#: /project/src/rcl/lexer_lookahead.c:239, at /project/src/rcl/arguments.c:352".
_RCL_LOCATION = re.compile(r',? at /\S+:\d+')


def _rcl_error(err: BaseException, captured: str) -> str:
    """Return rcl's reason for a failed init in one line, without its source locations."""
    if type(err).__name__ == 'UnknownROSArgsError':
        return (f'unknown ROS arguments: {_unknown_ros_args(err)} (after --ros-args only ROS '
                f'arguments go)')
    text = str(err).strip() or captured.strip() or type(err).__name__
    return _RCL_LOCATION.sub('', text.splitlines()[0])


def init_ros(args: list[str] | None = None, node_name: str = 'detector') -> str | None:
    """Initialise rclpy with ``args``; return one line saying why it failed, or None.

    Parameter files are checked first (:func:`params_file_problem`); rcl's own log lines of
    a failed init are held back so that the reason is printed once, on one line.

    Args:
        args: the process arguments (None: ``sys.argv``).
        node_name: the node's name, for messages.
    """
    argv = sys.argv if args is None else args
    for path in _params_files(argv):
        problem = params_file_problem(path, node_name)
        if problem is not None:
            return problem
    held = HeldStderr()
    try:
        with held:
            rclpy.init(args=args)
    except (RuntimeError, ValueError) as err:  # rclpy's RCLError: malformed --ros-args
        return _rcl_error(err, held.text)
    return None


def node_main(node_name: str, args: list[str] | None,
              build: Callable[[], tuple[Node, Sequence[str]]],
              done: Callable[[Node], bool] | None = None) -> int:
    """Initialise rclpy, build a node and spin it; return the process exit code.

    A bad ``--ros-args`` or parameter file (:func:`init_ros`), or a configuration ``build``
    refuses (a :class:`~nullspace_collision.exceptions.NullspaceCollisionError`), is printed
    as ``<node>: error: <reason>`` and gives 2; parameters ``build`` did not know are logged.

    Args:
        node_name: the node's name, for messages.
        args: the process arguments (None: ``sys.argv``).
        build: reads the parameters and returns the node and the unknown parameter names.
        done: stop spinning once this returns true for the node (None: until interrupted).
    """
    problem = init_ros(args, node_name)
    if problem is not None:
        print(f'{node_name}: error: {problem}', file=sys.stderr)
        return 2
    try:
        node, unknown = build()
    except NullspaceCollisionError as err:
        print(f'{node_name}: error: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    if unknown:
        node.get_logger().warning(f'ignoring unknown parameters: {", ".join(unknown)}')
    return run_node(node, None if done is None else lambda: done(node))
