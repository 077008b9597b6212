"""Experiment (not in the product): the search's level as the median of the unkept returns, and as a keep bar.

The product holds the adaptive thaw's bar at least at the search's level, the *mean* return of the tries
judged while no model was kept. On LunarLander one episode can return -16,929 (the Moon's seed 105); it drags
that mean down, and it widens the span (best - worst) to about 17,000, so the adaptive *freeze* threshold
(best less a tenth of the span) keeps a try that returned -1,155 (tuning.md, "The adaptive thaw's bar at
least the search's own level", its adoption). Two arms:

- ``MedianLevelQIGMN``: the level is the median of the unkept returns (one wild return does not move it).
- ``MedianKeepQIGMN``: that, and a try is kept only if its return also reaches the level: a model whose try
  earned less than the typical fresh draw is not kept, whatever the span says.

Both read the level only where the adaptive threshold runs without a return ceiling.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class median_level.MedianKeepQIGMN \\
        --env sb3_qigmn_tune/LunarLanderWind-v3 --seeds 2882-2891 --max-episodes 300 --workers 2 \\
        --full '{"n_timesteps": 300000}'
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl, EpisodeEvent, is_auto


class _CountingControl(EpisodeControl):
    """:class:`EpisodeControl` that lists the returns judged (those :meth:`_counts` takes; by default the unkept
    ones), started afresh at the unreached switch, as the product's search level is."""

    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003
        super().__init__(*args, **kwargs)
        self._counted: list[float] = []
        self._switched = False

    def _counts(self) -> bool:
        return not self.frozen

    def end_episodes(self, returns: Sequence[float]) -> list[EpisodeEvent]:
        if self._counts():
            self._counted.extend(float(r) for r in returns)
        return super().end_episodes(returns)

    def give_up_unreached(self, max_reward: float) -> EpisodeEvent | None:
        event = super().give_up_unreached(max_reward)
        if event is not None:
            self._switched, self._counted = True, []
        return event


class MedianLevelControl(_CountingControl):
    """:class:`EpisodeControl` whose search level is the median of the unkept returns."""

    keep_at_level = False

    def _level(self) -> float:
        return float(np.median(self._counted)) if self._counted else -math.inf

    def _adaptive_floor(self) -> float:
        n = len(self._spell)
        spread = float(np.std(self._spell, ddof=1)) if n > 1 else 0.0
        return max(self._best - 2.0 * spread - self._span_allowance() / math.sqrt(n), self._level())

    @property
    def threshold(self) -> float | None:
        threshold = super().threshold
        if threshold is None or not self.keep_at_level:
            return threshold
        if self.freeze_threshold is not None or self.return_ceiling is not None:
            return threshold
        return max(threshold, self._level())


class MedianKeepControl(MedianLevelControl):
    """:class:`MedianLevelControl` that keeps a try only if it reaches the level."""

    keep_at_level = True


def _with_control(control_class: type[EpisodeControl]) -> type[QIGMN]:
    class _QIGMN(QIGMN):
        def _resolve_episode_control(self) -> None:
            auto = is_auto(self.episode_control) and self.env is not None
            super()._resolve_episode_control()
            if auto:
                self.episode_control = control_class.default(self.episode_control.freeze_threshold)

    return _QIGMN


MedianLevelQIGMN = _with_control(MedianLevelControl)
MedianKeepQIGMN = _with_control(MedianKeepControl)


class FencedSpanControl(_CountingControl):
    """:class:`EpisodeControl` whose span, on the adaptive threshold without a return ceiling, reads its worst
    return no lower than Tukey's far-out fence ``Q1 - 3 * IQR`` of the returns judged (since the unreached
    switch): one wild return (a lander spinning for 1,000 steps) no longer sets the span for good."""

    def _counts(self) -> bool:
        return True  # every return judged, kept or not: the span reads them all

    def _span_allowance(self) -> float:
        if self.freeze_threshold is not None or self.return_ceiling is not None or len(self._counted) < 4:
            return super()._span_allowance()
        if self.span_tolerance is None or not self._best > self._worst:
            return 0.0
        q1, q3 = np.percentile(self._counted, [25, 75])
        worst = max(self._worst, q1 - 3.0 * (q3 - q1))
        return self.span_tolerance * max(self._best - worst, 0.0)


FencedSpanQIGMN = _with_control(FencedSpanControl)


class QuartileKeepControl(_CountingControl):
    """:class:`EpisodeControl` that, after the unreached switch and without a return ceiling, keeps a try whose
    return reaches the upper quartile of the unkept returns (at least 4 of them), or the adaptive threshold,
    whichever is lower: where the published threshold is out of the search's reach (LunarLander), a model
    better than three tries in four is worth playing while it earns more than the search (the thaw's level)."""

    # The unkept returns are listed from the start, but read only after the switch, which starts them afresh.
    @property
    def threshold(self) -> float | None:
        threshold = super().threshold
        if threshold is None or not self._switched or self.return_ceiling is not None or len(self._counted) < 4:
            return threshold
        return min(threshold, float(np.percentile(self._counted, 75)))


QuartileKeepQIGMN = _with_control(QuartileKeepControl)
