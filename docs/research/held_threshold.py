"""Experiment (not in the product): at a published threshold, a kept model must hold it on average.

The defaults freeze a model on one episode at the task's published ``reward_threshold`` and thaw it when
the mean of its frozen returns falls below ``threshold - 0.1 * span`` (the span of the training returns
seen). On Acrobot-v1 that bar is about -144: a model that earns -110 on average is kept for good, though
Gym's 100-episode criterion (a mean of -100) is then out of its reach. This variant lets the allowance
shrink with the number ``n`` of returns played frozen, ``threshold - 0.1 * span / sqrt(n)``, as the
adaptive threshold's bar already does: a model whose mean stays below the threshold is left in the end,
and the search goes on.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class held_threshold.HeldThresholdQIGMN \\
        --env sb3_qigmn_tune/AcrobotHeavyLink-v1 --seeds 2145-2160 --max-episodes 300 --workers 2 --full '{}'

The defaults adopted the rule on 2026-12-20 (commit 00c770c, with ``sqrt(n)``), then with ``n ** 0.25``
(tuning.md, "A kept model must hold a published threshold, again"). These classes divide the
product's allowance once more, so they reproduce their rows only at a commit before 00c770c (889c1d1);
the rows of ``sqrt(n)`` and ``n ** 0.25`` as defaults are ``sb3_qigmn.QIGMN`` at 00c770c and at
f1ffa3e.
"""

from __future__ import annotations

import math

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl, is_auto


class HeldThresholdControl(EpisodeControl):
    """:meth:`EpisodeControl.default`'s rules; at a published threshold the thaw allowance is divided by
    ``sqrt(n)``, ``n`` the returns played frozen (the adaptive threshold's bar is unchanged)."""

    def _span_allowance(self) -> float:
        allowance = super()._span_allowance()
        if self.freeze_threshold is not None and self.frozen and self._spell:
            return allowance / math.sqrt(len(self._spell))
        return allowance


class HeldThresholdQIGMN(QIGMN):
    """QIGMN whose ``episode_control="auto"`` is :class:`HeldThresholdControl` (without the lost-try cut,
    as measured in the session of 2026-12-18, third)."""

    cut_lost_tries = False

    def _resolve_episode_control(self) -> None:
        was_auto = is_auto(self.episode_control)
        super()._resolve_episode_control()
        default = self.episode_control
        if was_auto and isinstance(default, EpisodeControl):
            self.episode_control = HeldThresholdControl(
                freeze_threshold=default.freeze_threshold,
                freeze_window=default.freeze_window,
                span_tolerance=default.span_tolerance,
                restart_episodes=default.restart_episodes,
                cut_lost_tries=self.cut_lost_tries and default.cut_lost_tries,
            )


class HeldThresholdCutQIGMN(HeldThresholdQIGMN):
    """:class:`HeldThresholdQIGMN` with the defaults of 2026-12-20: lost tries cut (``cut_lost_tries``)
    and the flat-returns prior map. The held threshold was first measured before the cut existed, when
    the search after a thaw cost whole -500 episodes on Acrobot.

        PYTHONPATH=docs/research python benchmarks/sweep.py --model-class held_threshold.HeldThresholdCutQIGMN \
            --env sb3_qigmn_tune/AcrobotHeavyLink-v1 --seeds 2306-2321 --max-episodes 300 --workers 2 --full '{}'
    """

    cut_lost_tries = True
