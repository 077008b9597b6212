"""The benchmark helpers whose verdicts the speed work relies on."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from agreement import ROWS, max_relative_difference, outputs  # noqa: E402


def test_max_relative_difference() -> None:
    old = np.array([[1.0, -200.0], [0.5, 3e5]])
    assert max_relative_difference(old, old.copy()) == 0.0
    new = old.copy()
    new[1, 1] *= 1 + 1e-9
    assert np.isclose(max_relative_difference(old, new), 1e-9, rtol=1e-6)  # relative above 1
    new = old.copy()
    new[1, 0] += 1e-9
    assert np.isclose(max_relative_difference(old, new), 1e-9, rtol=1e-6)  # absolute below 1
    assert max_relative_difference(old, old[:1]) == np.inf  # a changed shape (e.g. components) differs
    assert max_relative_difference(old, np.where(old > 1, np.nan, old)) == np.inf  # a new NaN differs
    with_nan = np.where(old > 1, np.nan, old)
    assert max_relative_difference(with_nan, with_nan.copy()) == 0.0  # the same NaN entries agree


def test_agreement_outputs_are_reproducible() -> None:
    """The comparison's premise: a case's outputs depend on nothing but the code (same run, same bits)."""
    first, second = outputs("Q rows, keep, K=1"), outputs("Q rows, keep, K=1")
    assert first.keys() == second.keys()
    for key in first:
        assert np.array_equal(first[key], second[key], equal_nan=True), key
    assert first["counters"][2] == ROWS - 1  # n_updates_: every row after the first one updates
