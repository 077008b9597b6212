"""Experiment: without a published threshold, a task that pays one reward > 0 every step has a known best.

The adaptive threshold (a task that publishes no ``reward_threshold``) is the best training return seen
less a tenth of the returns' span, and the thaw bar follows that best return. Before any try has
reached the time limit, a plateau model (a CartPole that falls after 150-400 steps) can sit at the best
return seen and is kept; the suite's heavy cart (no threshold) ended four seeds of ten on such models.
On a task whose every episode so far returned ``c * length`` with one ``c > 0`` (CartPole's +1 a step),
the best return reachable is ``c * spec.max_episode_steps``, which the task publishes. This variant
takes that ceiling as the best return seen from the first episode on; a task whose returns break the
rule (any other reward) runs as the defaults do.

Adopted (session of 2026-12-20, second): the product's ``EpisodeControl.return_ceiling``, set by
``QIGMN._observe_return_ceiling``, implements this rule and reran the short pole's tuning row identically
(tuning.md, "Survival tasks without a threshold"). Since then this class reproduces its rows only at the
commit before (the product's own ceiling is then already set; this class sets it again to the same value).
The held bar, :class:`CeilingHeldQIGMN` below, was adopted the same session (so it is now the product's
defaults, and the "defaults (the ceiling)" rows of tuning.md are the product at commit 4b16641); the
standard-error bar was not. The product then moved the held bar into ``EpisodeControl._judge`` (the
branch of a published threshold), where ``_adaptive_floor`` is no longer read at a ceiling: so
``CeilingHeldQIGMN`` is now the product, and ``CeilingStandardErrorQIGMN`` reproduces its rows at commit
4b16641 (or any commit up to e9df2fe), not after.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class survival_ceiling.SurvivalCeilingQIGMN \\
        --env sb3_qigmn_tune/CartPoleShortPole-v1 --seeds 2354-2369 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl, is_auto


class SurvivalCeilingControl(EpisodeControl):
    """:class:`EpisodeControl` whose adaptive threshold counts ``ceiling`` (when set) as a return seen."""

    ceiling: float | None = None

    def _judge(self) -> Any:
        if self.freeze_threshold is None and self.ceiling is not None:
            self._best = max(self._best, self.ceiling)
        return super()._judge()


class SurvivalCeilingQIGMN(QIGMN):
    """QIGMN whose default (adaptive) control knows the ceiling of a constant-reward task."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._rate: float | None = None  # the reward per step every episode so far paid (nan: broken)
        self._time_limit: int | None = None
        super().__init__(*args, **kwargs)

    def _resolve_episode_control(self) -> None:
        was_auto = is_auto(self.episode_control)
        super()._resolve_episode_control()
        default = self.episode_control
        if not (was_auto and isinstance(default, EpisodeControl) and default.freeze_threshold is None):
            return
        self.episode_control = SurvivalCeilingControl(
            freeze_threshold=None,
            freeze_window=default.freeze_window,
            span_tolerance=default.span_tolerance,
            restart_episodes=default.restart_episodes,
            cut_lost_tries=default.cut_lost_tries,
        )
        spec = self.env.get_attr("spec", indices=[0])[0] if self.env is not None else None
        self._time_limit = getattr(spec, "max_episode_steps", None)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: Any = None) -> None:
        control = self.episode_control
        if isinstance(control, SurvivalCeilingControl) and self._time_limit is not None:
            for info in infos:
                episode = info.get("episode")
                if episode is None:
                    continue
                rate = float(episode["r"]) / max(int(episode["l"]), 1)
                if self._rate is None:
                    self._rate = rate
                elif not math.isclose(rate, self._rate, rel_tol=1e-6, abs_tol=1e-6):
                    self._rate = math.nan
            ok = self._rate is not None and self._rate > 0.0  # nan compares False
            control.ceiling = self._rate * self._time_limit if ok else None  # type: ignore[operator]
        super()._update_info_buffer(infos, dones)


class _AdaptiveControlQIGMN(QIGMN):
    """QIGMN whose default adaptive control (``episode_control="auto"``, no published threshold) is
    ``control_class``, built with the default's arguments."""

    control_class: type[EpisodeControl] = EpisodeControl

    def _resolve_episode_control(self) -> None:
        was_auto = is_auto(self.episode_control)
        super()._resolve_episode_control()
        default = self.episode_control
        if was_auto and isinstance(default, EpisodeControl) and default.freeze_threshold is None:
            self.episode_control = self.control_class(
                freeze_threshold=None,
                freeze_window=default.freeze_window,
                span_tolerance=default.span_tolerance,
                restart_episodes=default.restart_episodes,
                cut_lost_tries=default.cut_lost_tries,
            )


class CeilingStandardErrorControl(EpisodeControl):
    """With a return ceiling, the thaw bar is the freeze threshold less twice the standard error of the
    spell's mean, ``ceiling - span_tolerance * span - 2 * sd / sqrt(n)``, instead of the adaptive bar
    ``best - 2 * sd - span_tolerance * span / sqrt(n)``: a known ceiling is not a lucky return, so a
    model's own spread need not lower the bar for good (the suite's heavy cart kept two plateau models
    of mean 270-390 on that spread). Without a ceiling, the defaults' bar."""

    def _adaptive_floor(self) -> float:
        if self.return_ceiling is None:
            return super()._adaptive_floor()
        n = len(self._spell)
        spread = float(np.std(self._spell, ddof=1)) if n > 1 else 0.0
        return self._best - self._span_allowance() - 2.0 * spread / math.sqrt(n)


class CeilingStandardErrorQIGMN(_AdaptiveControlQIGMN):
    """QIGMN (with the product's return ceiling) whose default adaptive control is
    :class:`CeilingStandardErrorControl`.

        PYTHONPATH=docs/research python benchmarks/sweep.py --model-class survival_ceiling.CeilingStandardErrorQIGMN \\
            --env sb3_qigmn_tune/CartPoleShortPole-v1 --seeds 2370-2385 --max-episodes 300 --workers 2 --full '{}'
    """

    control_class = CeilingStandardErrorControl


class CeilingHeldControl(EpisodeControl):
    """With a return ceiling, the thaw is the published-threshold rule at the ceiling's threshold:
    leave when the spell's mean falls below ``threshold - span_tolerance * span / n ** 0.25``, with
    ``threshold = ceiling - span_tolerance * span``; a known ceiling makes the adaptive threshold one more
    fixed bar, so it is held as a published one is. Without a ceiling, the defaults' bar."""

    def _adaptive_floor(self) -> float:
        if self.return_ceiling is None:
            return super()._adaptive_floor()
        threshold = self._best - self._span_allowance()
        return threshold - self._span_allowance() / len(self._spell) ** 0.25


class CeilingHeldQIGMN(_AdaptiveControlQIGMN):
    """QIGMN (with the product's return ceiling) whose default adaptive control is
    :class:`CeilingHeldControl`.

        PYTHONPATH=docs/research python benchmarks/sweep.py --model-class survival_ceiling.CeilingHeldQIGMN \\
            --env sb3_qigmn_tune/CartPoleLightCart-v1 --seeds 2370-2385 --max-episodes 300 --workers 2 --full '{}'
    """

    control_class = CeilingHeldControl
