"""Data-efficiency measurement: Gym's episodes-before-solve, and a callback that records training episodes."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

__all__ = [
    "SOLVE_THRESHOLDS",
    "EpisodeLog",
    "EpisodeRecorder",
    "censored_episodes_before_solve",
    "episodes_before_solve",
]

#: Gym's reward thresholds (mean over 100 consecutive episodes).
SOLVE_THRESHOLDS: dict[str, float] = {
    "CartPole-v0": 195.0,
    "CartPole-v1": 475.0,
    "MountainCar-v0": -110.0,
    "Acrobot-v1": -100.0,
    "LunarLander-v3": 200.0,
}


def episodes_before_solve(returns: Sequence[float], threshold: float, window: int = 100) -> int | None:
    """Gym's old scorer: index of the first episode that starts a solving window.

    The task counts as solved by the first ``window`` consecutive episodes whose
    mean return reaches ``threshold``; the score is the index of that window's
    first episode, so 0 means the very first ``window`` episodes already average
    above it.  Every training episode counts, exploration included.

    :param returns: return of every training episode, in order
    :param threshold: the env's reward threshold
    :param window: episodes in the averaging window
    :return: the index, or None when no complete window reaches the threshold
        (never solved, or fewer than ``window`` episodes)
    """
    r = np.asarray(returns, dtype=np.float64)
    if len(r) < window:
        return None
    means = np.convolve(r, np.ones(window) / window, mode="valid")  # means[i] = mean(r[i:i+window])
    # Tolerance for the rounding of the running mean (an exact 195.0 average must count).
    solved = np.flatnonzero(means >= threshold - 1e-9 * max(1.0, abs(threshold)))
    return int(solved[0]) if solved.size else None


def censored_episodes_before_solve(
    returns: Sequence[float], threshold: float, window: int = 100, budget_episodes: int | None = None
) -> float:
    """Episodes before solve, or for an unsolved run the first window start it never reached.

    An unsolved run counts as ``max(len(returns), budget_episodes) - window + 1`` (at least 0): the
    benchmark's censoring, with the budget in episodes when one is given, so that a run stopped early
    by its step budget is not scored better than one that ran out its episodes.
    """
    solved = episodes_before_solve(returns, threshold, window)
    if solved is not None:
        return float(solved)
    return float(max(max(len(returns), budget_episodes or 0) - window + 1, 0))


@dataclass
class EpisodeLog:
    """Every training episode of one run (in completion order over all envs)."""

    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)  # env steps done when the episode ended
    seconds: list[float] = field(default_factory=list)  # training wall-clock seconds when it ended

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class EpisodeRecorder(BaseCallback):
    """Record every training episode's return (via the ``Monitor`` info) and stop at a budget.

    :param max_episodes: stop training after this many episodes (None: no limit)
    :param threshold: with ``stop_when_solved``, the reward threshold
    :param window: episodes in the solving window
    :param stop_when_solved: stop as soon as a complete window reaches ``threshold``
    """

    def __init__(
        self,
        max_episodes: int | None = None,
        threshold: float | None = None,
        window: int = 100,
        stop_when_solved: bool = False,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.max_episodes = max_episodes
        self.threshold = threshold
        self.window = window
        self.stop_when_solved = stop_when_solved and threshold is not None
        self.log = EpisodeLog()
        self._start = 0.0
        self._window_sum = 0.0

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()

    @property
    def solved(self) -> bool:
        """Whether the last complete window reaches the threshold."""
        if self.threshold is None or len(self.log.returns) < self.window:
            return False
        return self._window_sum / self.window >= self.threshold - 1e-9 * max(1.0, abs(self.threshold))

    def _on_step(self) -> bool:
        keep_going = True
        for info in self.locals.get("infos", []):
            episode = info.get("episode")
            if episode is None:
                continue
            self.log.returns.append(float(episode["r"]))
            self.log.lengths.append(int(episode["l"]))
            self.log.steps.append(int(self.num_timesteps))
            self.log.seconds.append(time.perf_counter() - self._start)
            self._window_sum += self.log.returns[-1]
            if len(self.log.returns) > self.window:
                self._window_sum -= self.log.returns[-1 - self.window]
            # Checked per episode: several envs can end episodes in the same step.
            if self.stop_when_solved and self.solved:
                keep_going = False
        if self.max_episodes is not None and len(self.log.returns) >= self.max_episodes:
            keep_going = False
        return keep_going
