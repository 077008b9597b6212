"""The prior's scale in the task's reward units: an experiment on the defaults (results in tuning.md).

The defaults' random linear prior ``W ~ N(0, 10^2)`` (``RandomPrior(scale=10)``) is added to Q-values
whose scale is the rewards': on CartPole (+1 a step) a prior term of about 10 steers the first
models and the learned residual takes over after an episode. On the same task in other units (every
reward times 100, or times 0.01) the balance moves: times 100, the learned Q swamps the prior at once;
times 0.01, the prior swamps what is learned. :class:`RewardScaledPriorQIGMN` multiplies each new
model's draw by the largest reward magnitude seen so far (1 before a reward other than 0 is seen), the
statistic that ``q_init="auto"`` and ``q_clip="auto"`` already scale with, so the recipe reads the
same on a task in any reward units. On tasks whose rewards are at most 1 in magnitude and reach it
(CartPole, Acrobot, MountainCar) the factor is 1 and every run is bit for bit the defaults'.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class reward_scale.RewardScaledPriorQIGMN \\
        --env sb3_qigmn_tune/CartPoleRewardHundreds-v1 --seeds 2402-2417 --max-episodes 300 --workers 2 --full '{}'

``RewardScaledQStdQIGMN`` (the prior and ``q_std_ini`` both in reward units) is what the product adopted.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_qigmn import QIGMN


class RewardScaledPriorQIGMN(QIGMN):
    """QIGMN whose new models' prior draws are scaled by the largest reward magnitude seen so far.

    Written before the product took the rule (``QIGMN(reward_scale="auto")``, after 68d808a): the product's
    own unit is held at 1 here, so these classes run as they did then; the defaults' arm of the
    measurement is ``'{"reward_scale": 1.0}'`` on ``sb3_qigmn.QIGMN`` today.
    """

    _largest_reward: float = 0.0  # the largest |r| of a stored step; 0 before any (class attribute: old pickles)

    def _reward_unit(self) -> float:
        return 1.0  # the product's rule off: this class applies its own

    def _store_transition(self, replay_buffer: Any, buffer_action: np.ndarray, new_obs: np.ndarray,
                          reward: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> None:  # fmt: skip
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        largest = float(np.max(np.abs(reward)))
        if largest > self._largest_reward:
            self._largest_reward = largest

    def _draw_prior(self) -> np.ndarray | None:
        weights = super()._draw_prior()
        if weights is None or self._largest_reward == 0.0:
            return weights
        return weights * self._largest_reward


class RewardScaledQStdQIGMN(RewardScaledPriorQIGMN):
    """Also each new model's initial Q std (``q_std_ini``, 30) in the same units."""

    def _build_estimator(self) -> Any:
        unit = self._largest_reward or 1.0
        saved, self.q_std_ini = self.q_std_ini, self.q_std_ini * unit  # research only: the product would pass it
        try:
            return super()._build_estimator()
        finally:
            self.q_std_ini = saved
