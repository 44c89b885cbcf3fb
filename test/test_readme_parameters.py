# SPDX-License-Identifier: BSD-3-Clause
"""The README's table of detector parameters is the one generated from the declaration."""

from __future__ import annotations

import difflib
from pathlib import Path

import pytest

from nullspace_collision.config import parameter_table

README = Path(__file__).resolve().parents[1] / 'README.md'
BEGIN = '<!-- parameters:begin -->'
END = '<!-- parameters:end -->'
COMMAND = 'python -m nullspace_collision.config'


def test_readme_table_is_the_declaration() -> None:
    """The table between the README's parameter markers equals parameter_table()."""
    text = README.read_text(encoding='utf-8')
    if BEGIN not in text or END not in text or text.index(BEGIN) > text.index(END):
        pytest.fail(f'README.md has no parameter table between the lines {BEGIN!r} and '
                    f'{END!r}: put those two lines around the table and the output of '
                    f'`{COMMAND}` between them')
    inside = text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip('\n') + '\n'
    expected = parameter_table()
    if inside != expected:
        diff = ''.join(difflib.unified_diff(inside.splitlines(True), expected.splitlines(True),
                                            'README.md', 'parameter_table()'))
        pytest.fail(f'the README\'s parameter table differs from the declaration in '
                    f'nullspace_collision/config.py; replace it with the output of '
                    f'`{COMMAND}`:\n{diff}')
