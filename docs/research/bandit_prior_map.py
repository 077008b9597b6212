"""Experiment (not in the product): the prior's map (raw state or scaled by its bounds) chosen per pair
of draws by Thompson sampling on how often each map's models were kept.

``mixed_prior_map.py`` alternates the two maps by pair of draws: it solved MountainCar's strong-engine
variant on 5 of 16 tuning seeds (the defaults none) but lost on the CartPole short pole and the Acrobot
heavy link, where half of its tries went to the map that does worse there. Here a model counts as a
success when the episode control keeps it (a "frozen" event) and as a failure when it is replaced
without having been kept. The map of each new pair is the one whose Beta(1 + successes, 1 + failures)
draw is larger. (The mean return of each map's tries was tried first: under the lost-try cut every lost
try on a cost task returns just below the threshold, so it carried no signal.)

The Thompson draws come from a generator of their own, seeded from the model's seed, so the prior's
own draws are the defaults' stream. One env only (the experiment's runs).

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class bandit_prior_map.BanditMapQIGMN \\
        --env sb3_qigmn_tune/MountainCarStrongEngine-v0 --seeds 2242-2257 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from typing import Any

import numpy as np
from mixed_prior_map import MixedMapQIGMN

from sb3_qigmn.episode_control import EpisodeEvent


class BanditMapQIGMN(MixedMapQIGMN):
    """:class:`MixedMapQIGMN` whose map per pair of draws is chosen by Thompson sampling on kept models."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._kept = {False: 0, True: 0}  # per map (True: scaled), models kept
        self._dropped = {False: 0, True: 0}  # models replaced without having been kept
        self._judged = False  # the present model was kept at some point
        self._thompson: np.random.Generator | None = None
        super().__init__(*args, **kwargs)

    def _on_event(self, event: EpisodeEvent) -> None:
        if event.kind == "frozen" and not self._judged:
            self._kept[self._scaled] += 1
            self._judged = True
        elif event.kind == "restart" and not self._judged:
            self._dropped[self._scaled] += 1
        super()._on_event(event)

    def _pair_scaled(self, pair: int) -> bool:
        """Thompson sampling: the map whose Beta draw of its keep rate is larger."""
        if self._thompson is None:
            self._thompson = np.random.default_rng(None if self.seed is None else self.seed + 1_000_003)
        draw = {m: self._thompson.beta(1 + self._kept[m], 1 + self._dropped[m]) for m in (False, True)}
        return bool(draw[True] > draw[False])

    def _draw_prior(self) -> np.ndarray | None:
        self._judged = False  # a new model
        return super()._draw_prior()


class RawFirstBanditMapQIGMN(BanditMapQIGMN):
    """:class:`BanditMapQIGMN` whose first ``raw_pairs`` pairs of draws are the defaults' (raw map), so
    a task that the raw map serves keeps the defaults' early tries; the Thompson choice starts after
    them, its counts including those raw tries.

        PYTHONPATH=docs/research python benchmarks/sweep.py --model-class bandit_prior_map.RawFirstBanditMapQIGMN \\
            --env sb3_qigmn_tune/MountainCarStrongEngine-v0 --seeds 2258-2273 --max-episodes 300 --workers 2 --full '{}'
    """

    raw_pairs = 20

    def _pair_scaled(self, pair: int) -> bool:
        return False if pair < self.raw_pairs else super()._pair_scaled(pair)
