# SPDX-License-Identifier: BSD-3-Clause
"""The package's exceptions: one base class, subclasses that carry their data."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


class NullspaceCollisionError(Exception):
    """Base class of every error this package raises on purpose."""


class DimensionMismatch(NullspaceCollisionError, ValueError):
    """An array has the wrong shape.

    Attributes:
        field: name of the argument or message field.
        expected: a description of the expected shape.
        got: the shape that was passed.
    """

    def __init__(self, field: str, expected: str, got: Any) -> None:
        self.field = field
        self.expected = expected
        self.got = got
        msg = f'{field}: expected shape {expected}, got {got}'
        super().__init__(msg)


class InvalidValue(NullspaceCollisionError, ValueError):
    """A value is out of its domain (NaN, infinite, negative, zero, unknown choice...).

    Attributes:
        field: name of the argument, parameter or message field.
        value: the offending value (or a short description of it).
        expected: what would have been accepted.
    """

    def __init__(self, field: str, value: Any, expected: str) -> None:
        self.field = field
        self.value = value
        self.expected = expected
        msg = f'{field}: {value!s} is invalid, expected {expected}'
        super().__init__(msg)


class NoStaticRedundancy(NullspaceCollisionError, ValueError):
    """The task space has as many dimensions as the arm has joints: the method does not apply.

    Attributes:
        task_dim: number of task directions m.
        joints: number of joints n.
    """

    def __init__(self, task_dim: int, joints: int) -> None:
        self.task_dim = task_dim
        self.joints = joints
        msg = (
            f'directions: {task_dim} task directions for {joints} joints leaves no static '
            f'redundancy (need m < n): every joint torque can be explained by a tool force, so '
            f'the null-space method cannot detect anything; limit the task space to fewer '
            f'directions'
        )
        super().__init__(msg)


class UnknownName(NullspaceCollisionError, KeyError):
    """A frame, joint or scenario name is not known; the message lists the valid ones.

    Attributes:
        kind: what was looked up (``frame``, ``joint`` ...).
        name: the name asked for.
        valid: the names that exist.
    """

    def __init__(self, kind: str, name: str, valid: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        msg = f'unknown {kind} {name!r}; valid: {", ".join(self.valid)}'
        super().__init__(msg)

    def __str__(self) -> str:
        return str(self.args[0])


class ConfigError(NullspaceCollisionError, ValueError):
    """A configuration file or parameter set is malformed (names the key and the value)."""


class YamlFileError(ConfigError):
    """A YAML file cannot be read, or is not valid YAML.

    Attributes:
        path: the file.
        problem: what is wrong, as the message says it (``not valid YAML at line 2 (...)``).
        detail: the reason alone (the system's or the parser's words).
        readable: whether the file could be read (False: missing or unreadable).
        missing: whether the file does not exist.
    """

    def __init__(self, path: Any, problem: str, detail: str, *, readable: bool = True,
                 missing: bool = False) -> None:
        self.path = path
        self.problem = problem
        self.detail = detail
        self.readable = readable
        self.missing = missing
        msg = f'{path}: {problem}'
        super().__init__(msg)


class BagFormatError(NullspaceCollisionError):
    """A bag cannot be read: missing, not a bag, truncated or corrupt (says where)."""
