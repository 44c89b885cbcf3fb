# SPDX-License-Identifier: BSD-3-Clause
"""Tests of values.py: the one number check and the one YAML reader."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from nullspace_collision.exceptions import ConfigError, InvalidValue, YamlFileError
from nullspace_collision.values import NumberRange, check_number, is_number, load_yaml


@pytest.mark.parametrize('value', [0, 1, -3, 2.5, math.nan, math.inf, np.float32(1.5),
                                   np.int64(7), np.float64(-0.0)])
def test_numbers_are_numbers(value: object) -> None:
    """Python and numpy ints and floats are numbers (finiteness is checked elsewhere)."""
    assert is_number(value)


@pytest.mark.parametrize('value', [True, False, np.bool_(True), '1', None, [1.0], b'1',
                                   1 + 2j])
def test_bools_and_others_are_not_numbers(value: object) -> None:
    """Bools (which Python counts as ints), strings, None, lists and complex are not."""
    assert not is_number(value)


def test_integers() -> None:
    """With integer, only ints (Python or numpy) pass, never floats or bools."""
    assert is_number(3, integer=True) and is_number(np.int32(3), integer=True)
    assert not is_number(3.0, integer=True)
    assert not is_number(True, integer=True)


def test_check_number_range_and_messages() -> None:
    """check_number returns a float; out of range, non-finite and non-numbers name the field."""
    assert check_number('x', 3, low=0.0) == 3.0
    with pytest.raises(InvalidValue, match=r"^x: 'a' is invalid, expected a number > 0 \[N·m\]"):
        check_number('x', 'a', low=0.0, low_open=True, unit='N·m')
    with pytest.raises(InvalidValue, match=r'^x: 0.0 is invalid, expected a number > 0$'):
        check_number('x', 0.0, low=0.0, low_open=True)
    with pytest.raises(InvalidValue, match=r'^x: nan is invalid, expected a finite number'):
        check_number('x', math.nan)
    with pytest.raises(InvalidValue, match=r'^x: 11.0 is invalid, expected a number >= 0 and '
                                           r'<= 10$'):
        check_number('x', 11.0, low=0.0, high=10.0)
    with pytest.raises(InvalidValue, match='^x: True'):
        check_number('x', True)


def test_check_number_integers() -> None:
    """A whole float passes for an integer; a fraction and an out-of-range integer do not."""
    assert check_number('n', 3.0, integer=True) == 3.0
    with pytest.raises(InvalidValue, match='^n: 2.5 is invalid, expected an integer'):
        check_number('n', 2.5, integer=True)
    with pytest.raises(InvalidValue, match=r'^n: 0 is invalid, expected an integer >= 1'):
        check_number('n', 0, low=1, integer=True)


def test_number_range() -> None:
    """NumberRange says and checks what check_number does with the same arguments."""
    domain = NumberRange(low=0.0, high=1.0e4, low_open=True, unit='N·m')
    assert domain.expected() == 'a number > 0 and <= 10000 [N·m]'
    assert domain.check('threshold', 7) == 7.0
    with pytest.raises(InvalidValue, match='^threshold: -1.0'):
        domain.check('threshold', -1.0)


def test_load_yaml(tmp_path: Path) -> None:
    """load_yaml returns the content, None for an empty file."""
    file = tmp_path / 'a.yaml'
    file.write_text('a: [1, 2]\n', encoding='utf-8')
    assert load_yaml(file) == {'a': [1, 2]}
    file.write_text('', encoding='utf-8')
    assert load_yaml(file) is None


def test_load_yaml_errors(tmp_path: Path) -> None:
    """A missing file and bad YAML are YamlFileError (a ConfigError) naming file and line."""
    with pytest.raises(YamlFileError, match=r'none.yaml: cannot read \(No such file') as info:
        load_yaml(tmp_path / 'none.yaml')
    assert info.value.missing and not info.value.readable
    with pytest.raises(YamlFileError, match='is a directory|cannot read') as info:
        load_yaml(tmp_path)
    assert not info.value.missing and not info.value.readable
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: 1\nb: [1, 2\n', encoding='utf-8')
    with pytest.raises(ConfigError, match=r'bad.yaml: not valid YAML at line \d+ \(') as info:
        load_yaml(bad)
    assert info.value.readable and info.value.problem.startswith('not valid YAML at line')
