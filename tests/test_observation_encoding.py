"""Discrete, MultiDiscrete and MultiBinary observations: read as indicators, as SB3's preprocess_obs gives DQN.

The encoding is checked against gymnasium's own ``spaces.flatten`` (an independent implementation of the
same one-hot), and the algorithm on a contextual bandit whose table a model linear in an ordinal index
cannot represent.
"""

from __future__ import annotations

import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_qigmn import QIGMN
from sb3_qigmn.policies import encode_observations, state_space

MULTI_DISCRETE_START = (
    spaces.MultiDiscrete([3, 2], start=[-1, 4]) if hasattr(spaces.MultiDiscrete([2]), "start") else None
)
SPACES = [
    spaces.Discrete(5),
    spaces.Discrete(4, start=-2),
    spaces.MultiDiscrete([2, 3, 4]),
    spaces.MultiDiscrete([[2, 3], [4, 2]]),
    spaces.MultiBinary(4),
    spaces.MultiBinary((2, 3)),
    *([MULTI_DISCRETE_START] if MULTI_DISCRETE_START is not None else []),
]


@pytest.mark.parametrize("space", SPACES, ids=str)
def test_the_states_are_gymnasiums_flattened_observations(space: spaces.Space) -> None:
    space.seed(0)
    samples = [space.sample() for _ in range(40)]
    expected = np.stack([spaces.flatten(space, x) for x in samples]).astype(np.float64)
    states = encode_observations(np.stack([np.asarray(x) for x in samples]), space)
    np.testing.assert_array_equal(states, expected)
    box = state_space(space)
    assert box.shape == (expected.shape[1],) and np.all(box.low == 0.0) and np.all(box.high == 1.0)
    # A single observation is a batch of one.
    np.testing.assert_array_equal(encode_observations(np.asarray(samples[0]), space), expected[:1])


@pytest.mark.parametrize(
    ("space", "bad"),
    [
        (spaces.Discrete(5), 5),
        (spaces.Discrete(4, start=-2), -3),
        (spaces.Discrete(5), 1.5),
        (spaces.MultiDiscrete([2, 3]), [1, 3]),
        (spaces.MultiBinary(3), [0, 2, 1]),
    ],
    ids=str,
)
def test_a_value_outside_the_space_is_refused_naming_it(space: spaces.Space, bad: Any) -> None:
    with pytest.raises(ValueError, match=r"not in the observation space " + re.escape(str(space))):
        encode_observations(np.asarray(bad)[None], space)


class ContextBandit(gym.Env):
    """One-step episodes: the observation is one of six labels; label i pays 1 for action ``BEST[i]``, else 0."""

    BEST = np.array([2, 0, 1, 1, 2, 0])

    def __init__(self, ordinal: bool = False) -> None:
        # ordinal: the label as a number in a Box, which a model linear in the state cannot map to BEST.
        self.observation_space = spaces.Box(0, 5, (1,), np.float32) if ordinal else spaces.Discrete(6)
        self.action_space = spaces.Discrete(3)
        self._label = 0

    def _obs(self) -> Any:
        return np.array([self._label], np.float32) if isinstance(self.observation_space, spaces.Box) else self._label

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self._label = int(self.np_random.integers(6))
        return self._obs(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        return self._obs(), float(action == self.BEST[self._label]), True, False, {}


# The estimator's table, not the defaults' search: no prior, no episode control, a constant epsilon, and Q
# starting at 0 (the defaults' optimism, r_max / (1 - gamma) = 100 on one-step episodes, fades slowly here).
BANDIT_KWARGS: dict[str, Any] = {
    "prior": None,
    "episode_control": None,
    "q_init": 0.0,
    "exploration_initial_eps": 0.3,
    "exploration_final_eps": 0.3,
}


def _greedy_labels(model: QIGMN, ordinal: bool) -> np.ndarray:
    obs = np.arange(6, dtype=np.float32)[:, None] if ordinal else np.arange(6)
    return model.predict(obs, deterministic=True)[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_qigmn_learns_a_table_over_discrete_observations(seed: int) -> None:
    model = QIGMN(ContextBandit(), seed=seed, **BANDIT_KWARGS).learn(600)
    np.testing.assert_array_equal(_greedy_labels(model, False), ContextBandit.BEST)
    assert model.policy.state_dim == 6


def test_the_same_labels_read_as_one_number_are_not_learned() -> None:
    """The control: the encoding is what makes the table learnable (a linear map of one number is not BEST)."""
    for seed in (0, 1, 2):
        model = QIGMN(ContextBandit(ordinal=True), seed=seed, **BANDIT_KWARGS).learn(600)
        assert not np.array_equal(_greedy_labels(model, True), ContextBandit.BEST)


def test_predict_save_load_and_evaluate_on_frozen_lake(tmp_path: Any) -> None:
    model = QIGMN("FrozenLake-v1", seed=0).learn(300)
    single, _ = model.predict(3, deterministic=True)
    batch, _ = model.predict(np.arange(16), deterministic=True)
    assert np.shape(single) == () and batch.shape == (16,)
    assert int(single) == int(batch[3])
    model.save(tmp_path / "lake")
    loaded = QIGMN.load(tmp_path / "lake")
    np.testing.assert_array_equal(loaded.predict(np.arange(16), deterministic=True)[0], batch)
    mean, _ = evaluate_policy(loaded, Monitor(gym.make("FrozenLake-v1")), n_eval_episodes=3)
    assert 0.0 <= mean <= 1.0


class LeavesItsSpace(gym.Env):
    """A Discrete(4) env whose third step returns 4, outside its space."""

    observation_space = spaces.Discrete(4)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self._t = 0
        return 0, {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self._t += 1
        return (4 if self._t == 3 else self._t), 1.0, False, False, {}


def test_an_observation_outside_the_space_is_not_stored() -> None:
    model = QIGMN(LeavesItsSpace(), seed=0, buffer_size=10)
    with pytest.raises(
        ValueError, match=r"env 0 returned observation 4 at step 3, outside .*Discrete\(4\).*not stored"
    ):
        model.learn(10)
    assert model.replay_buffer.env_pos.tolist() == [2]  # the two steps before it, and not the bad one
