# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.core.runs: the runs of True in a boolean series."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np

from nullspace_collision.core.runs import true_runs


@settings(max_examples=200, deadline=None)
@given(st.lists(st.booleans(), max_size=60))
def test_true_runs_reconstruct_the_mask(values: list[bool]) -> None:
    """The runs [start, stop) cover exactly the True samples, in order, with gaps between."""
    runs = true_runs(values)
    rebuilt = np.zeros(len(values), dtype=bool)
    for a, b in runs:
        assert a < b
        rebuilt[a:b] = True
    assert np.array_equal(rebuilt, np.asarray(values, dtype=bool))
    assert np.all(runs[1:, 0] > runs[:-1, 1])


def test_true_runs_of_known_masks() -> None:
    """Runs at both ends, a lone sample and an empty or all-False mask give the expected rows."""
    np.testing.assert_array_equal(true_runs([1, 1, 0, 1, 0, 0, 1]), [[0, 2], [3, 4], [6, 7]])
    assert true_runs([]).shape == (0, 2)
    assert true_runs(np.zeros(5, dtype=bool)).shape == (0, 2)
    assert true_runs(np.ones(4, dtype=bool)).tolist() == [[0, 4]]
    assert true_runs([True]).dtype == np.int64
