"""Experiment, adopted in the twelfth session as ``EpisodeControl._adaptive_floor``; kept as the record of the
measurement (run it against commit 1c63271 on ``PYTHONPATH``: on the product as it is now the class counts each
return twice, which leaves the mean unchanged). A kept model is left once it returns less than the search does.

Without a published threshold (and without a return ceiling) a kept model is left when the mean of its
frozen returns falls below ``best - 2 * sd - span_tolerance * span / sqrt(n)``. A single wild return widens
``sd`` so much that the bar drops below anything (LunarLander with 4 envs, seed 2860: a model kept for 229
episodes at -903, bar -2,594; tuning.md, "The adaptive thaw with a spread that outliers do not inflate").
Here the bar is at least the search's own level: the mean of the returns judged while no model was kept
(statistics started afresh with the adaptive threshold's). A kept model that earns less than a fresh draw
does on average is left; on Acrobot and CartPole kept models earn far more than the search, so the bar
should not bind there.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class search_level_floor.SearchLevelQIGMN \\
        --env sb3_qigmn_tune/LunarLanderWind-v3 --seeds 2828-2837 --max-episodes 300 --workers 2 \\
        --full '{"n_timesteps": 300000}'
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl, EpisodeEvent, is_auto


class SearchLevelControl(EpisodeControl):
    """:class:`EpisodeControl` whose adaptive thaw bar is at least the mean return of the unkept tries."""

    _search_sum = 0.0
    _search_n = 0

    def end_episodes(self, returns: Sequence[float]) -> list[EpisodeEvent]:
        if not self.frozen:  # judged while no model is kept: what the search earns
            self._search_sum += float(sum(returns))
            self._search_n += len(returns)
        return super().end_episodes(returns)

    def give_up_unreached(self, max_reward: float) -> EpisodeEvent | None:
        event = super().give_up_unreached(max_reward)
        if event is not None:
            self._search_sum, self._search_n = 0.0, 0
        return event

    def _adaptive_floor(self) -> float:
        level = self._search_sum / self._search_n if self._search_n else -math.inf
        return max(super()._adaptive_floor(), level)


class SearchLevelQIGMN(QIGMN):
    """QIGMN whose default episode control is a :class:`SearchLevelControl` with the defaults' arguments."""

    def _resolve_episode_control(self) -> None:
        auto = is_auto(self.episode_control) and self.env is not None
        super()._resolve_episode_control()
        if auto:
            self.episode_control = SearchLevelControl.default(self.episode_control.freeze_threshold)
