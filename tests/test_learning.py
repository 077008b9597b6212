"""Learning with the zoo config (issue 5, acceptance 3), through the same path as the benchmark."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from episodes_to_solve import run_one  # noqa: E402

from sb3_qigmn.zoo import DEFAULT_CONFIG  # noqa: E402


def test_cartpole_config_learns_beyond_random() -> None:
    """Smoke: 100 training episodes of the CartPole-v1 config (seed 0) average far above random play (~22)."""
    run = run_one("qigmn", "CartPole-v1", 0, 100, False, str(DEFAULT_CONFIG))
    assert run["episodes"] == 100
    assert np.mean(run["returns"][50:]) > 60.0, np.mean(run["returns"][50:])


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 5's target (episodes before solve <= 10 on CartPole-v1) is not reached yet: see docs/results.md",
)
def test_cartpole_config_solves_within_the_target() -> None:
    """The target itself: Gym's episodes-before-solve <= 10 on one fixed seed."""
    run = run_one("qigmn", "CartPole-v1", 0, 110, True, str(DEFAULT_CONFIG))
    assert run["solved_at"] is not None and run["solved_at"] <= 10, run["solved_at"]
