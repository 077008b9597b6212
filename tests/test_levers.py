"""The benchmark-only levers (benchmarks/prior_levers.py) act as their docstrings say."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from prior_levers import PriorQIGMN  # noqa: E402


def test_prior_lever_acts_on_its_own_draw() -> None:
    """Regression: QIGMN.__init__ once reset the subclass's scale to 0, so its W was all zeros."""
    model = PriorQIGMN("IGMNPolicy", "MountainCar-v0", prior_scale=30.0, prior_norm="range", max_components=1, seed=4)
    assert model.prior_weights_ is None  # the package's own prior stays off under the lever
    w = model._prior_w
    assert w.shape == (3, 2) and np.all(w != 0.0)
    # Direct computation of W . (s - centre) / range over MountainCar's space.
    low, high = np.array([-1.2, -0.07]), np.array([0.6, 0.07])
    states = np.array([[-0.5, 0.0], [0.1, -0.03], [-1.0, 0.06]])
    expected = ((states - (low + high) / 2) / (high - low)) @ w.T
    np.testing.assert_allclose(model.prior(states), expected, rtol=1e-6)
    # The greedy policy acts on Q_igmn + prior: a fresh one-component model recalls one value for every
    # action, so the prior alone picks the action.
    np.testing.assert_array_equal(model.policy.q_values(states).argmax(axis=1), expected.argmax(axis=1))


def test_prior_lever_draws_a_new_prior_at_each_restart() -> None:
    model = PriorQIGMN(
        "IGMNPolicy",
        "CartPole-v1",
        prior_scale=10.0,
        prior_norm="none",
        max_components=1,
        restart_episodes=1,
        freeze_threshold=475.0,
        seed=5,
    )
    first = model._prior_w.copy()
    model._count_for_restart(1)
    assert model.n_restarts_ == 1
    assert not np.allclose(model._prior_w, first) and np.all(model._prior_w != 0.0)


def test_prior_lever_rejects_a_bad_scale() -> None:
    with pytest.raises(ValueError, match="prior_scale"):
        PriorQIGMN("IGMNPolicy", "CartPole-v1", prior_scale=-1.0)
