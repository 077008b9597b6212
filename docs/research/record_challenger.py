"""Experiment (not in the product): without a published threshold, a new model challenges the kept one
now and then, and replaces it only by setting a record.

With the adaptive threshold, a model frozen on a low plateau (CartPole returns of 15 or 50 in every
episode) is kept for good: the best return seen is its own, so it never falls short of it. Only another
model can show that better exists. This variant plays a challenger, a new model (a new IGMN and a new
draw of the prior, frozen: it neither learns nor explores), for one episode after the kept model's 2nd,
4th, 8th, ... frozen episode (a power of two, so a kept model that is good pays a few episodes in a
run). The challenger replaces the kept model only if its return beats the best training return seen so
far: on noisy returns (Acrobot's random start states) a single lucky episode of a worse model rarely
sets a record, where "above the adaptive threshold" (the challenger tried before, every 10 episodes;
docs/research/tuning.md) let it in. A challenger that loses leaves no trace: the kept model comes back
and its return is not counted by the episode control. Tasks with a published threshold are unchanged.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class record_challenger.RecordChallengerQIGMN \\
        --env sb3_qigmn_tune/CartPoleShortPole-v1 --seeds 2063-2068 --max-episodes 300 --full '{}'
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_qigmn import IGMN, QIGMN


class RecordChallengerQIGMN(QIGMN):
    """QIGMN whose kept model (adaptive threshold) is challenged after its 2nd, 4th, 8th, ... frozen episode."""

    per_model = True  # the count of frozen episodes starts again with each model frozen

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._kept: tuple[IGMN, np.ndarray | None] | None = None  # the kept model while a challenger plays
        self._kept_episodes = 0  # frozen episodes of the kept model
        self.n_challengers = 0
        self.n_records = 0
        super().__init__(*args, **kwargs)

    def _adaptive(self) -> bool:
        control = self.episode_control
        return control is not None and not isinstance(control, str) and control.freeze_threshold is None

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        returns = [float(info["episode"]["r"]) for info in infos if info.get("episode") is not None]
        control = self.episode_control
        if returns and self._kept is not None:  # the challenger's episode ended
            kept, self._kept = self._kept, None
            if returns[0] > control._best:  # a record: the challenger is kept from now on
                self.n_records += 1
                control._spell = []  # its frozen spell starts with this return
                if self.per_model:
                    self._kept_episodes = 0
            else:  # it lost: the kept model comes back, and the challenger's return is not counted
                self.policy.set_estimator(*kept)
                OffPolicyAlgorithm._update_info_buffer(self, infos, dones)
                return
        super()._update_info_buffer(infos, dones)
        if not returns:
            return
        if not (self._adaptive() and control.frozen):
            if self.per_model:
                self._kept_episodes = 0
            return
        self._kept_episodes += len(returns)
        n = self._kept_episodes
        if n >= 2 and n & (n - 1) == 0:  # after the 2nd, 4th, 8th, ... frozen episode
            self._kept = (self.igmn, self.prior_weights_)
            self.policy.set_estimator(self._build_estimator(), self._draw_prior())
            self.n_challengers += 1


class RunRecordChallengerQIGMN(RecordChallengerQIGMN):
    """The same, with the frozen episodes counted over the whole run: a challenger after the run's 2nd, 4th,
    8th, ... frozen episode, whichever model is kept (fewer challengers where models freeze and thaw often)."""

    per_model = False
