# SPDX-License-Identifier: BSD-3-Clause
"""Plain values as YAML files and parameters give them: the number check and the YAML reader.

Two things every loader of this package needs and none should write again:

- :func:`is_number` answers "is this a number?" the way a configuration means it: an ``int``
  or a ``float`` (numpy's too), never a ``bool`` (which Python counts as an ``int``);
  :func:`check_number` adds the finiteness and the range, with an error that names the field;
- :func:`load_yaml` reads and parses a YAML file, turning every way that fails into one
  :class:`~nullspace_collision.exceptions.YamlFileError` that says where.

It imports nothing of ROS and no file format at import time, so ``core/`` may use it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from .exceptions import InvalidValue, YamlFileError

__all__ = ['NumberRange', 'check_number', 'expected_number', 'is_number', 'load_yaml']


def is_number(value: Any, *, integer: bool = False,
              ) -> TypeGuard[int | float | np.integer | np.floating]:
    """Return whether ``value`` is a number (an integer if ``integer``), never a bool.

    Args:
        value: anything.
        integer: accept only integers (``int``, numpy integers).

    Returns:
        True for ``int``, ``float`` and numpy numbers (integers only with ``integer``);
        False for ``bool`` and ``numpy.bool_``, strings and everything else. NaN and the
        infinities are numbers here: finiteness is :func:`check_number`'s business.
    """
    if isinstance(value, (bool, np.bool_)):
        return False
    if integer:
        return isinstance(value, (int, np.integer))
    return isinstance(value, (int, float, np.integer, np.floating))


def expected_number(*, low: float | None = None, high: float | None = None,
                    low_open: bool = False, integer: bool = False, unit: str = '') -> str:
    """Return what a valid number looks like, for messages (``a number > 0 [N·m]``)."""
    text = 'an integer' if integer else 'a number'
    if low is not None:
        text += f' {">" if low_open else ">="} {low:g}'
    if high is not None:
        text += f' and <= {high:g}'
    if unit:
        text += f' [{unit}]'
    return text


def check_number(field: str, value: Any, *, low: float | None = None,
                 high: float | None = None, low_open: bool = False, integer: bool = False,
                 unit: str = '', expected: str | None = None) -> float:
    """Return ``value`` as a float if it is a finite number in range; else raise.

    A float that is a whole number passes where an integer is asked for (``3.0``, as YAML and
    ROS may give it); the caller converts with ``int()``.

    Args:
        field: the name of the value, for the message.
        value: the value to check.
        low: the smallest accepted value (``low_open``: values must be greater).
        high: the largest accepted value.
        low_open: ``> low`` instead of ``>= low``.
        integer: accept only whole numbers.
        unit: the unit, for the message.
        expected: what a valid value looks like, for the message (default: built from the
            range with :func:`expected_number`).

    Returns:
        The value as a float.

    Raises:
        InvalidValue: not a number (names the field and the value's ``repr``), not finite,
            not whole when ``integer``, or out of range.
    """
    want = expected if expected is not None else expected_number(
        low=low, high=high, low_open=low_open, integer=integer, unit=unit)
    if not is_number(value, integer=integer) and not (
            integer and is_number(value) and float(value).is_integer()):
        raise InvalidValue(field, repr(value), want)
    out = float(value)
    if not math.isfinite(out):
        raise InvalidValue(field, out, f'a finite number ({want})')
    if (low is not None and (out <= low if low_open else out < low)) or (
            high is not None and out > high):
        raise InvalidValue(field, int(out) if integer else out, want)
    return out


@dataclass(frozen=True)
class NumberRange:
    """The domain of a number: its range, whether it must be whole, and its unit.

    Attributes:
        low: the smallest accepted value, or None.
        high: the largest accepted value, or None.
        low_open: ``> low`` instead of ``>= low``.
        integer: only whole numbers.
        unit: the unit, for messages and tables (``N·m``).
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    integer: bool = False
    unit: str = ''

    def expected(self) -> str:
        """Return what a valid value looks like (``a number > 0 and <= 10000 [N·m]``)."""
        return expected_number(low=self.low, high=self.high, low_open=self.low_open,
                               integer=self.integer, unit=self.unit)

    def check(self, field: str, value: Any) -> float:
        """Return ``value`` as a float if it is in the range (see :func:`check_number`)."""
        return check_number(field, value, low=self.low, high=self.high,
                            low_open=self.low_open, integer=self.integer, unit=self.unit)


def load_yaml(path: str | Path) -> Any:
    """Return the parsed content of the YAML file ``path`` (None for an empty file).

    Args:
        path: the file.

    Returns:
        What ``yaml.safe_load`` returns.

    Raises:
        YamlFileError: the file is missing or unreadable (``readable`` false; ``missing``
            tells which), or not valid YAML (the message gives the line and the parser's
            problem).
    """
    import yaml  # here, not at the top: core/ imports this module and holds no file format

    file = Path(path)
    try:
        text = file.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, 'strerror', None) or str(err)
        raise YamlFileError(file, f'cannot read ({reason})', reason, readable=False,
                            missing=isinstance(err, FileNotFoundError)) from err
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        problem = getattr(err, 'problem', None) or type(err).__name__
        raise YamlFileError(file, f'not valid YAML{where} ({problem})', problem) from err
