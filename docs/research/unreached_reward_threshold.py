"""Experiment (not in the product): on a task that pays rewards > 0, a published threshold that no try
reaches gives way to the adaptive one.

On LunarLander no random linear prior lands at 200, so the defaults never keep a model and every episode
is a fresh draw: the suite's first-100 mean is -463, below uniform random actions (-192). Keeping the best
models seen from the start did better there (tuning.md, "LunarLander: a published threshold that no try
reaches": -313 against -502 on the windy variant) but keeps models below 475 on CartPole. This variant is
:class:`unreached_threshold.UnreachedThresholdQIGMN` for the other kind of task: once ``REACH_EPISODES``
training episodes have ended, a reward > 0 has been seen and no try has returned the published threshold,
the episode control switches to the adaptive threshold, its statistics started afresh. On CartPole a try
returns 475 within the first episodes on nearly every seed, so the switch should seldom act.

    PYTHONPATH=docs/research python benchmarks/sweep.py \\
        --model-class unreached_reward_threshold.UnreachedRewardThresholdQIGMN \\
        --env sb3_qigmn_tune/LunarLanderWind-v3 --seeds 2828-2837 --max-episodes 300 --workers 2 \\
        --full '{"n_timesteps": 300000}'
"""

from __future__ import annotations

from typing import Any

from unreached_threshold import REACH_EPISODES, UnreachedThresholdQIGMN


class UnreachedRewardThresholdQIGMN(UnreachedThresholdQIGMN):
    """QIGMN whose published threshold on a task that pays rewards > 0 gives way to the adaptive one while
    no try reaches it (every try is a whole episode there: no cut)."""

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: Any = None) -> None:
        control = self.episode_control
        ended = [i for i, info in enumerate(infos) if info.get("episode") is not None]
        watching = control is not None and bool(ended) and not (self._switched or self._reached)
        if watching and control.freeze_threshold is not None:
            self._reached = any(float(infos[i]["episode"]["r"]) >= control.freeze_threshold for i in ended)
        super(UnreachedThresholdQIGMN, self)._update_info_buffer(infos, dones)
        if not watching or self._reached or control.freeze_threshold is None:
            return
        self._episodes += len(ended)
        if self._episodes >= REACH_EPISODES and self._max_reward > 0.0:
            self._switch(control)
