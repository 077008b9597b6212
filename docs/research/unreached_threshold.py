"""Experiment (not in the product): a published cost threshold that no whole try reaches gives way to
the adaptive one.

On MountainCar the published threshold (-110) is near the optimum: the defaults' random linear priors
rarely reach it from a whole episode's start, so models that reach the goal in 120-150 steps are
replaced like those that never do, and the first-100 mean stays near -197 (the suite), far below
PPO's last-100 -144. This variant watches the whole tries (those that began with their episode): on a
task that pays costs, once ``REACH_EPISODES`` training episodes have ended without a whole try at
the published threshold, the episode control switches to the adaptive threshold (the best return seen
less a tenth of the span), its statistics started afresh so that the partial returns of tries begun
mid-episode do not set its bar. The lost-try cut reads published thresholds only, so tries are whole
episodes from then on.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class unreached_threshold.UnreachedThresholdQIGMN \\
        --env sb3_qigmn_tune/MountainCarStrongEngine-v0 --seeds 2536-2551 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

import math
from typing import Any

from sb3_qigmn import QIGMN

# Chosen before any run: a fifth of the first 100 episodes.
REACH_EPISODES = 20


class UnreachedThresholdQIGMN(QIGMN):
    """QIGMN whose published cost threshold gives way to the adaptive one while no whole try reaches it."""

    _reached = False  # a whole try has reached the published threshold
    _switched = False
    _episodes = 0

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: Any = None) -> None:
        control = self.episode_control
        ended = [i for i, info in enumerate(infos) if info.get("episode") is not None]
        watching = control is not None and bool(ended) and not (self._switched or self._reached)
        if watching and control.freeze_threshold is not None:
            whole = [i for i in ended if not (self._cuts_tries() and self._mid_try[i])]  # read before super clears it
            self._reached = any(float(infos[i]["episode"]["r"]) >= control.freeze_threshold for i in whole)
        super()._update_info_buffer(infos, dones)
        if not watching or self._reached or control.freeze_threshold is None:
            return
        self._episodes += len(ended)
        if self._episodes >= REACH_EPISODES and self._max_reward <= 0.0:
            self._switch(control)

    def _switch(self, control: Any) -> None:
        control.freeze_threshold = None
        if control.span_tolerance is None:
            control.span_tolerance = 0.1
        control.frozen, control._spell = False, []
        control._returns.clear()
        control._best, control._worst = -math.inf, math.inf
        self._switched = True
        if self.verbose >= 2:
            print(f"QIGMN: adaptive threshold from step {self.num_timesteps} (no whole try reached the published one)")
