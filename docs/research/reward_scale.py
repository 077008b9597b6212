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

import numpy as np

from sb3_qigmn import QIGMN


class RewardScaledPriorQIGMN(QIGMN):
    """QIGMN whose new models' prior draws are scaled by the largest reward magnitude seen so far, while
    ``q_std_ini`` stays as given.

    Written before the product took the rule (``QIGMN(reward_scale="auto")``, after 68d808a); it now reads
    the product's own tracking of the largest reward (``_largest_reward``) and holds the product's unit at
    1 for the Q std. The defaults' arm of the measurement is ``'{"reward_scale": 1.0}'`` on
    ``sb3_qigmn.QIGMN`` today.
    """

    def _reward_unit(self) -> float:
        return 1.0  # the Q std as given; the prior is scaled in _draw_prior

    def _draw_prior(self) -> np.ndarray | None:
        weights = super()._draw_prior()
        # x * 1.0 is x: before any reward other than 0 the draw is the prior's own.
        return None if weights is None else weights * (self._largest_reward or 1.0)


# The prior and the Q std both in reward units: the rule the product adopted, bit for bit (its rerun of the
# tuning rows gave the same solve episodes, tuning.md "Rewards in other units").
RewardScaledQStdQIGMN = QIGMN
