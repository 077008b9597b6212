"""Experiment (research record): the thaw at a fixed threshold when a kept model's returns are noisy.

At a published threshold (or a known return ceiling) the defaults left a kept model once the mean of the
``n`` returns it played frozen fell below ``threshold - 0.1 * span / n ** 0.25``. The rule is checked after
every episode, and that allowance does not read the returns' own spread. A kept model whose returns are
noisy (CartPole under ``StickyAction(env, 0.25)``: 500 on most episodes, and a fall after a few dozen steps
on some) was left by the running mean's first dip, even when its true mean was at the threshold: with a
spread of 130 and a span of 491 the allowance is ``0.38 * n ** 0.25`` standard errors of the mean, so a
model that holds 475 exactly dips below it with odds of about a third at each of its first few checks.

The package now takes the larger of the span's share and twice the standard error of the frozen returns'
mean, ``threshold - max(0.1 * span / n ** 0.25, 2 * sd / sqrt(n))`` (sd with ddof 1, from two returns on;
``EpisodeControl._held_floor``). The arms: ``defaults`` (the package), ``span_only_hold`` (the bar as before
it, the span's share alone) and ``one_standard_error_hold`` (one standard error instead of two). With
returns of little spread (a CartPole model that holds 500, an Acrobot model within some 20 of its mean)
the span's share is the larger from a few episodes on, and the arms agree.

    PYTHONPATH=docs/research python docs/research/noisy_hold.py \
        --env sb3_qigmn_research/StickyActionCartPole-v1 --seeds 3328-3351

runs the named arms, 300 episodes each, and prints one JSON line per run and a summary per arm. Tasks: the
gymnasium tasks, the tuning variants of ``benchmarks/generality.py`` and the tasks of ``held_out_uses.py``.
Results in tuning.md, "A kept model's noisy returns".
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from held_out_uses import with_control

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl


class SpanOnlyHoldControl(EpisodeControl):
    """The thaw bar at a fixed threshold as before the standard-error term: ``threshold - 0.1 * span / n ** 0.25``."""

    _held_errors = 0.0


class OneStandardErrorHoldControl(EpisodeControl):
    """The package's bar with one standard error instead of two: ``threshold - max(0.1 * span / n ** 0.25,
    sd / sqrt(n))``."""

    _held_errors = 1.0


SpanOnlyHoldQIGMN = with_control(SpanOnlyHoldControl)
OneStandardErrorHoldQIGMN = with_control(OneStandardErrorHoldControl)


def run(job: tuple[str, str, int]) -> dict[str, Any]:
    env_id, arm, seed = job
    import held_out_uses  # noqa: F401  (registers its tasks)
    import torch
    from generality import BY_ID, TUNING_BY_ID, register_tasks
    from held_out_uses import _make
    from several_envs import arm_row

    torch.set_num_threads(1)
    register_tasks()
    env, threshold = _make(env_id)
    if threshold is None and env_id in {**BY_ID, **TUNING_BY_ID}:  # a variant that publishes none: its base's
        threshold = {**BY_ID, **TUNING_BY_ID}[env_id].threshold
    arms = {"span_only_hold": SpanOnlyHoldQIGMN, "one_standard_error_hold": OneStandardErrorHoldQIGMN}
    model = arms.get(arm, QIGMN)(env, seed=seed)
    return arm_row(env_id, arm, seed, model, threshold)


def main() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from several_envs import env_arms_main

    env_arms_main(
        run,
        __doc__,
        "sb3_qigmn_research/StickyActionCartPole-v1",
        "3328-3351",
        ["defaults", "span_only_hold", "one_standard_error_hold"],
    )


if __name__ == "__main__":
    main()
