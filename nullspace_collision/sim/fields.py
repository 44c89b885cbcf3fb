# SPDX-License-Identifier: BSD-3-Clause
"""Reading typed, checked values out of a YAML mapping, with errors that name the key path."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from ..arrays import FloatArray
from ..exceptions import ConfigError
from ..values import is_number, load_yaml

__all__ = ['Fields', 'read_yaml']


_MISSING = object()


def read_yaml(path: Path) -> dict[str, Any]:
    """Return the top-level mapping of a YAML file.

    Raises:
        ConfigError: the file is missing, is not YAML, or its top level is not a mapping.
    """
    if not path.is_file():
        raise ConfigError(f'{path}: no such file')
    data = load_yaml(path)
    if not isinstance(data, dict):
        kind = type(data).__name__
        raise ConfigError(f'{path}: expected a mapping at the top level, got {kind}')
    return data


class Fields:
    """A view of one YAML mapping that hands out checked values and rejects unknown keys.

    Args:
        data: the mapping.
        source: the file it came from (starts every message).
        prefix: the key path of this mapping inside the file (``motion``, ``contacts[1]``).
        allowed: every key this mapping may have.

    Raises:
        ConfigError: ``data`` is not a mapping or has a key that is not in ``allowed``.
    """

    def __init__(self, data: Any, source: str, prefix: str, allowed: Sequence[str]) -> None:
        self.source = source
        self.prefix = prefix
        if not isinstance(data, Mapping):
            self.fail(None, data, 'a mapping')
        self.data: Mapping[str, Any] = data
        for key in data:
            if key not in allowed:
                where = f'{prefix}.{key}' if prefix else str(key)
                msg = (f'{source}: {where}: unknown key (value {data[key]!r}); valid keys here: '
                       f'{", ".join(allowed)}')
                raise ConfigError(msg)

    def key(self, name: str | None) -> str:
        """Return the full key path of ``name`` in the file."""
        if name is None:
            return self.prefix or '<top level>'
        return f'{self.prefix}.{name}' if self.prefix else name

    def fail(self, name: str | None, value: Any, expected: str) -> NoReturn:
        """Raise a :class:`ConfigError` naming the key, the value and what was expected."""
        msg = f'{self.source}: {self.key(name)}: {value!r} is invalid, expected {expected}'
        raise ConfigError(msg)

    def has(self, name: str) -> bool:
        """Return whether ``name`` is present."""
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """Return the value as written, or ``default``; a missing required key is an error."""
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise ConfigError(f'{self.source}: {self.key(name)}: missing (required)')
        return default

    def sub(self, name: str, allowed: Sequence[str], default: Any = _MISSING) -> Fields:
        """Return the nested mapping ``name`` as :class:`Fields`."""
        return Fields(self.raw(name, default), self.source, self.key(name), allowed)

    def items(self, name: str, default: Any = _MISSING) -> list[Any]:
        """Return the list ``name`` (empty list for ``null``)."""
        value = self.raw(name, default)
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(name, value, 'a list')
        return value

    def string(self, name: str, default: Any = _MISSING,
               choices: Sequence[str] | None = None) -> str:
        """Return a string, one of ``choices`` when they are given."""
        value = self.raw(name, default)
        if choices is not None:
            if not isinstance(value, str) or value not in choices:
                self.fail(name, value, f'one of: {", ".join(choices) or "(none defined)"}')
        elif not isinstance(value, str):
            self.fail(name, value, 'a string')
        return str(value)

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        """Return ``true`` or ``false``."""
        value = self.raw(name, default)
        if not isinstance(value, bool):
            self.fail(name, value, 'true or false')
        return bool(value)

    def number(self, name: str, default: Any = _MISSING, *, low: float = -np.inf,
               high: float = np.inf, unit: str = '', low_open: bool = False) -> float:
        """Return a finite number in ``[low, high]`` (``(low, high]`` with ``low_open``)."""
        value = self.raw(name, default)
        return self.check_number(name, value, low=low, high=high, unit=unit, low_open=low_open)

    def check_number(self, name: str, value: Any, *, low: float = -np.inf,
                     high: float = np.inf, unit: str = '', low_open: bool = False) -> float:
        """Check that ``value`` (found at ``name``) is a number in range; return it as float."""
        bracket = '(' if low_open else '['
        expected = f'a number in {bracket}{low:g}, {high:g}]' + (f' [{unit}]' if unit else '')
        if not is_number(value):
            self.fail(name, value, expected)
        number = float(value)
        below = number <= low if low_open else number < low
        if not np.isfinite(number) or below or number > high:
            self.fail(name, value, expected)
        return number

    def integer(self, name: str, default: Any = _MISSING, *, low: int = 0,
                high: int = 2**31) -> int:
        """Return an integer in ``[low, high]``."""
        value = self.raw(name, default)
        if not is_number(value, integer=True) or not low <= value <= high:
            self.fail(name, value, f'an integer in [{low}, {high}]')
        return int(value)

    def vector(self, name: str, length: int, default: Any = _MISSING, *, low: float = -np.inf,
               high: float = np.inf, unit: str = '') -> FloatArray:
        """Return a read-only float vector of exactly ``length`` numbers in ``[low, high]``."""
        value = self.raw(name, default)
        return self.check_vector(name, value, length, low=low, high=high, unit=unit)

    def check_vector(self, name: str, value: Any, length: int, *, low: float = -np.inf,
                     high: float = np.inf, unit: str = '') -> FloatArray:
        """Check that ``value`` (found at ``name``) is a vector of numbers; return it."""
        suffix = f' [{unit}]' if unit else ''
        expected = f'a list of {length} numbers'
        if np.isfinite(low) or np.isfinite(high):
            expected += f' in [{low:g}, {high:g}]'
        expected += suffix
        if not isinstance(value, (list, tuple)) or len(value) != length or any(
                not is_number(v) for v in value):
            got = f'{len(value)} values {value!r}' if isinstance(value, (list, tuple)) else value
            self.fail(name, got, expected)
        arr = np.array(value, dtype=float)
        if not np.all(np.isfinite(arr)) or np.any(arr < low) or np.any(arr > high):
            self.fail(name, value, expected)
        arr.setflags(write=False)
        return arr
