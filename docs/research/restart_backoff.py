"""Experiment (not in the product): restarts that back off when they stop finding better models.

The defaults start a new model after every episode that misses the threshold (``restart_episodes=1``). On
a task where one episode of learning cannot reach it, every model then learns one episode and learning
never builds up; the learning-off row of the generality suite is as good there. This variant doubles
``restart_episodes`` (up to ``cap``) after a model that ends without beating the best return of the
models before it, and goes back to 1 when one does.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class restart_backoff.BackoffQIGMN \\
        --env sb3_qigmn_tune/AcrobotLightArm-v1 --seeds 2055-2058 --max-episodes 300 --full '{}'
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl, EpisodeEvent, is_auto


class BackoffControl(EpisodeControl):
    """:meth:`EpisodeControl.default`'s rules, with ``restart_episodes`` doubled after a model that did
    not beat the best return of the models before it (at most ``cap``), and reset to 1 after one that did."""

    def __init__(self, *args, cap: int = 64, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.cap = cap
        self._best_of_earlier_models = -math.inf
        self._best_of_this_model = -math.inf

    def end_episodes(self, returns: Sequence[float]) -> list[EpisodeEvent]:
        for r in returns:
            self._best_of_this_model = max(self._best_of_this_model, float(r))
        events = super().end_episodes(returns)
        if any(event.kind == "restart" for event in events):
            improved = self._best_of_this_model > self._best_of_earlier_models
            self._best_of_earlier_models = max(self._best_of_earlier_models, self._best_of_this_model)
            self._best_of_this_model = -math.inf
            self.restart_episodes = 1 if improved else min(self.cap, 2 * int(self.restart_episodes))
        return events


class BackoffQIGMN(QIGMN):
    """QIGMN whose ``episode_control="auto"`` is :class:`BackoffControl` at the env's published threshold."""

    def _resolve_episode_control(self) -> None:
        was_auto = is_auto(self.episode_control)
        super()._resolve_episode_control()
        default = self.episode_control
        if was_auto and isinstance(default, EpisodeControl):
            self.episode_control = BackoffControl(
                freeze_threshold=default.freeze_threshold,
                freeze_window=default.freeze_window,
                span_tolerance=default.span_tolerance,
                restart_episodes=default.restart_episodes,
            )
