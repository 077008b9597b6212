"""Experiment (research record): the prior reads a dim whose range is far wider than the others' as spanning
their median range; adopted in ``QIGMN._in_state_units``.

The defaults' prior ``W . s`` reads the raw state, with every weight drawn at the same scale, so a dim whose
values run far wider than the others' decides the greedy action alone. ``TimeAwareObservation`` appends the
step count, a bounded dim of range 500 on CartPole-v1: ``W_t * t`` outweighs the pole's angle after a few steps,
every model pushes one way, and the pole falls at once. The rule scales the prior's column of a dim whose
range (``obs_range``, else ``high - low``, else the unbounded range) exceeds ``UNITS_BAND`` (30, the band of
the units rule for small dims) times the median range of the dims by ``median / range``, on the raw map only
(the scaled map reads every bounded dim on [-1, 1] already). A first version held the range against an
absolute ``unbounded_range * UNITS_BAND`` (60): the same on the time-aware CartPole and Acrobot (their median
range is 2, that of ``unbounded_range``), but it scaled every dim of a placeholder ``Box(-1e6, 1e6)`` alike
(``BoxMillionCartPole-v1``: 1/12 solved against 4/12), so the median replaced it. No suite task has such a
dim (the widest against its median: Acrobot's second velocity, 18 pi = 56.5 against 2), so every suite run
is as before by construction. The arms: ``defaults`` (the package; with the rule since it was adopted) and
``no_wide`` (``NoWideDimsQIGMN``: the package without the rule, as before it).

    python docs/research/wide_dims.py --env sb3_qigmn_research/TimeAwareCartPole-v1 --seeds 2968-2979

runs both arms (``defaults``, ``no_wide``), 300 episodes each, and prints one JSON line per run and a summary per
arm (solved at the task's published threshold by Gym's 100-episode criterion, first-100 and last-100 means).
The time-aware tasks are registered here as ``sb3_qigmn_research/TimeAware<base>`` for CartPole-v1,
Acrobot-v1, MountainCar-v0 and LunarLander-v3, ``sb3_qigmn_research/BoxMillionCartPole-v1`` (every dim declared
in ``Box(-1e6, 1e6)``) and ``sb3_qigmn_research/FrameStackCartPole-v1`` (the last 4 observations, flattened);
any registered id runs too.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import FlattenObservation, FrameStackObservation, TimeAwareObservation

from sb3_qigmn import QIGMN


def _time_aware(base: str) -> Any:
    def make(**kwargs: Any) -> gym.Env:
        return TimeAwareObservation(gym.make(base, **kwargs))

    return make


for _base, _name in (
    ("CartPole-v1", "TimeAwareCartPole-v1"),
    ("Acrobot-v1", "TimeAwareAcrobot-v1"),
    ("MountainCar-v0", "TimeAwareMountainCar-v0"),
    ("LunarLander-v3", "TimeAwareLunarLander-v3"),
):
    _id = f"sb3_qigmn_research/{_name}"
    if _id not in gym.registry:
        _spec = gym.spec(_base)
        gym.register(
            _id,
            entry_point=_time_aware(_base),
            max_episode_steps=None,  # the base's TimeLimit is inside
            reward_threshold=_spec.reward_threshold,
        )


class _DeclaredBox(gym.ObservationWrapper):
    """The same observations, declared in ``Box(-bound, bound)`` on every dim (a placeholder bound)."""

    def __init__(self, env: gym.Env, bound: float) -> None:
        super().__init__(env)
        shape = env.observation_space.shape
        self.observation_space = gym.spaces.Box(-bound, bound, shape, np.float64)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(observation, dtype=np.float64)


def _declared(base: str, bound: float) -> Any:
    def make(**kwargs: Any) -> gym.Env:
        return _DeclaredBox(gym.make(base, **kwargs), bound)

    return make


for _base, _name, _bound in (
    ("CartPole-v1", "BoxMillionCartPole-v1", 1e6),
    ("Acrobot-v1", "BoxThousandAcrobot-v1", 1e3),
):
    _id = f"sb3_qigmn_research/{_name}"
    if _id not in gym.registry:
        _spec = gym.spec(_base)
        gym.register(_id, entry_point=_declared(_base, _bound), reward_threshold=_spec.reward_threshold)


def _frame_stack(base: str, n: int) -> Any:
    def make(**kwargs: Any) -> gym.Env:
        return FlattenObservation(FrameStackObservation(gym.make(base, **kwargs), n))

    return make


if "sb3_qigmn_research/FrameStackCartPole-v1" not in gym.registry:  # the last 4 observations, flattened (16 dims)
    gym.register(
        "sb3_qigmn_research/FrameStackCartPole-v1",
        entry_point=_frame_stack("CartPole-v1", 4),
        reward_threshold=gym.spec("CartPole-v1").reward_threshold,
    )


class NoWideDimsQIGMN(QIGMN):
    """The defaults without the wide-dims rule: only the unbounded dims' own units, as before it."""

    def _in_state_units(self, weights: np.ndarray) -> np.ndarray:
        ranges, own = self._unbounded_ranges()
        if not own.any():
            return weights
        return weights * np.where(own, self.unbounded_range / ranges, 1.0)[None, :]


def run(job: tuple[str, str, int]) -> dict[str, Any]:
    env_id, arm, seed = job
    import torch
    from several_envs import arm_row

    torch.set_num_threads(1)
    env = gym.make(env_id)
    threshold = env.spec.reward_threshold
    model = (NoWideDimsQIGMN if arm == "no_wide" else QIGMN)(env, seed=seed)
    return arm_row(env_id, arm, seed, model, threshold)


def main() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from several_envs import env_arms_main

    env_arms_main(run, __doc__, "sb3_qigmn_research/TimeAwareCartPole-v1", "2968-2979", ["defaults", "no_wide"])


if __name__ == "__main__":
    main()
