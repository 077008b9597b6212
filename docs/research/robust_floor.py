"""Experiment (not in the product): the adaptive thaw with a spread that outliers do not inflate.

Without a published threshold (and without a return ceiling) a kept model is left when the mean of its
``n`` frozen returns falls below ``best - 2 * sd - span_tolerance * span / sqrt(n)``. On LunarLander, where
a single episode can return -15,000, one such return makes ``sd`` so large that the bar falls below any
mean: with 4 envs, seed 2860 kept a model for 229 episodes at a mean of -903 (sd 1,171, bar -2,594). Here
``sd`` is replaced by ``1.4826 * MAD`` (the median absolute deviation, scaled to match ``sd`` for normal
returns), so a few wild returns no longer widen the bar.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class robust_floor.RobustFloorQIGMN \\
        --env sb3_qigmn_tune/LunarLanderWind-v3 --seeds 2828-2837 --max-episodes 300 --workers 2 \\
        --full '{"n_timesteps": 300000}'
"""

from __future__ import annotations

import math

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl, is_auto


class RobustFloorControl(EpisodeControl):
    """:class:`EpisodeControl` whose adaptive thaw bar reads the MAD of the frozen returns, not their std."""

    def _adaptive_floor(self) -> float:
        n = len(self._spell)
        spell = np.asarray(self._spell)
        spread = 1.4826 * float(np.median(np.abs(spell - np.median(spell)))) if n > 1 else 0.0
        return self._best - 2.0 * spread - self._span_allowance() / math.sqrt(n)


class RobustFloorQIGMN(QIGMN):
    """QIGMN whose default episode control is a :class:`RobustFloorControl` with the defaults' arguments."""

    def _resolve_episode_control(self) -> None:
        auto = is_auto(self.episode_control) and self.env is not None
        super()._resolve_episode_control()
        if auto:
            default = self.episode_control
            self.episode_control = RobustFloorControl.default(default.freeze_threshold)
