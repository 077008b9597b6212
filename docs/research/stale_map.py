"""Experiment (not in the product): a settled prior map that finds nothing for a while flips again.

The default prior (``RandomPrior(flat_episodes=10)``) flips its map while the tries say nothing and
settles for good at the first signal. On MountainCar-v0 that signal can be a chain's luck: a try begun
mid-episode on a car its predecessors left swinging reaches the goal on the raw map, the span appears,
and the map settles raw, where no draw reaches the goal (seed 2816: settled at episode 22, then 127
episodes at -200). Here a settled map is unsettled when ``stale_episodes`` training episodes in a row
end with no try judged (on a task that pays costs under the lost-try cut: no try reached the goal, and no
model was kept); it flips, flips again after every ``flat_episodes`` such episodes, and the next kept
model (any try) settles its own map. A task whose every episode is judged (CartPole, LunarLander: a
reward > 0, so no cut) runs as with the defaults.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class stale_map.StaleMapQIGMN \\
        --env MountainCar-v0 --seeds 2816-2827 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from typing import Any

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import RandomPrior
from sb3_qigmn.qigmn import DEFAULT_PRIOR


class StaleMapPrior(RandomPrior):
    """:class:`RandomPrior` whose settled map flips again after ``stale_episodes`` barren episodes."""

    def __init__(self, *args: Any, stale_episodes: int = 10, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.stale_episodes = stale_episodes
        self.judged = True  # set by StaleMapQIGMN before each episodes_ended: a try of those episodes was judged
        self._barren = 0  # training episodes in a row with no try judged
        self._restless = False  # unsettled by a stale spell: the next kept model settles the map

    def kept(self, whole_try: bool) -> None:
        if self._restless:
            self._restless = False
            self._settle(self.centre is not None)
            return
        super().kept(whole_try)

    def episodes_ended(self, n: int, span: bool) -> None:
        if not (self._settled or self._restless) or self.flat_episodes is None:
            super().episodes_ended(n, span)  # before the first signal: the defaults' flips
            return
        if self.judged:
            self._barren = 0
            return
        for _ in range(n):
            self._barren += 1
            limit = self.flat_episodes if self._restless else self.stale_episodes
            if self._barren >= limit:
                self._barren = 0
                self._settled, self._restless = False, True
                self._scaled = not self._scaled


class StaleMapQIGMN(QIGMN):
    """QIGMN with a :class:`StaleMapPrior` (the default prior's arguments) that learns which episodes judged a try."""

    stale_episodes = 10

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        prior = kwargs.pop("prior", DEFAULT_PRIOR)
        if isinstance(prior, dict):
            prior = StaleMapPrior(**prior, stale_episodes=self.stale_episodes)
        super().__init__(*args, prior=prior, **kwargs)

    def _try_returns(self, infos: list[dict[str, Any]], ended: list[int]) -> list[float]:
        returns = super()._try_returns(infos, ended)
        if isinstance(self.prior, StaleMapPrior):
            self.prior.judged = bool(returns)
        return returns


class Stale30MapQIGMN(StaleMapQIGMN):
    """The same, unsettled only after 30 barren episodes."""

    stale_episodes = 30
