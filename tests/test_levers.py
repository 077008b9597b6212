"""The benchmark-only levers (benchmarks/prior_levers.py) act as their docstrings say."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from prior_levers import PriorQIGMN  # noqa: E402
from thaw_levers import KeepEstimatorQIGMN, RelearnQIGMN  # noqa: E402

from sb3_qigmn import QIGMN  # noqa: E402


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


def _one_episode_tries(cls: type, **kwargs: object) -> QIGMN:
    return cls(
        "CartPole-v1",
        seed=6,
        max_components=1,
        prior_scale=10.0,
        freeze_threshold=475.0,
        freeze_window=1,
        restart_episodes=1,
        **kwargs,
    )


def test_keep_estimator_lever_keeps_the_estimator_and_draws_a_new_prior() -> None:
    model = _one_episode_tries(KeepEstimatorQIGMN, keep_estimator=True)
    igmn, prior = model.igmn, model.prior_weights_.copy()
    model._count_for_restart(1)
    assert model.n_restarts_ == 1 and model.igmn is igmn
    assert not np.allclose(model.prior_weights_, prior)
    plain = _one_episode_tries(KeepEstimatorQIGMN)
    igmn = plain.igmn
    plain._count_for_restart(1)
    assert plain.igmn is not igmn  # off: QIGMN's restart


def test_relearn_lever_replays_the_kept_stacks_into_each_new_model() -> None:
    model = _one_episode_tries(RelearnQIGMN, relearn_stacks=2)
    model.learn(300)  # CartPole episodes of a few dozen steps: several tries, each one stack
    assert model.n_restarts_ >= 3 and len(model._recent) == 2
    kept = sum(len(stack.rewards) for stack in model._recent)
    updates, restarts, igmn = model._n_updates, model.n_restarts_, model.igmn
    assert not model.frozen_  # 300 steps hold no 475-step episode: the next episode end restarts
    model._count_for_restart(1)
    assert model.n_restarts_ == restarts + 1 and model.igmn is not igmn
    assert model._n_updates == updates + kept  # the kept stacks learned into the new estimator
    assert len(model._recent) == 2  # replayed stacks are not kept twice
