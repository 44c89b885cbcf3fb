# SPDX-License-Identifier: BSD-3-Clause
"""The docs' table of detector parameters is the one generated from the declaration."""

from __future__ import annotations

import difflib
from pathlib import Path

import pytest

from nullspace_collision.config import parameter_table

PAGE = Path(__file__).resolve().parents[1] / 'docs' / 'parameters_and_topics.md'
BEGIN = '<!-- parameters:begin -->'
END = '<!-- parameters:end -->'
COMMAND = 'python -m nullspace_collision.config'


def test_docs_table_is_the_declaration() -> None:
    """The table between the parameter markers of the docs page equals parameter_table()."""
    text = PAGE.read_text(encoding='utf-8')
    if BEGIN not in text or END not in text or text.index(BEGIN) > text.index(END):
        pytest.fail(f'docs/parameters_and_topics.md has no parameter table between the lines '
                    f'{BEGIN!r} and {END!r}: put those two lines around the table and '
                    f'the output of `{COMMAND}` between them')
    inside = text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip('\n') + '\n'
    expected = parameter_table()
    if inside != expected:
        diff = ''.join(difflib.unified_diff(inside.splitlines(True), expected.splitlines(True),
                                            'docs/parameters_and_topics.md', 'parameter_table()'))
        pytest.fail(f'the docs\' parameter table differs from the declaration in '
                    f'nullspace_collision/config.py; replace it with the output of '
                    f'`{COMMAND}`:\n{diff}')
