"""Experiment (research record): the defaults on uses of the base tasks that no suite contains; measured,
nothing adopted.

Each task below is a suite base task seen through one wrapper a user might put on it:

- ``Distractor<base>``: ``n`` dims of white noise (a fresh N(0, 1) draw each step, declared unbounded)
  appended to the observation, as from sensors that say nothing about the task (4 on CartPole and
  Acrobot, 2 on MountainCar);
- ``SlowDistractor<base>`` (CartPole-v1, Acrobot-v1): 4 dims of AR(1) noise (lag-one correlation 0.95, unit
  spread) appended: foreseeable from themselves, so not white noise, yet saying nothing about the task;
- ``ConstantDim<base>``: one dim that never varies (0.5, declared in [-1, 1]);
- ``KeepCartCartPole-v1``: CartPole whose reset leaves the cart where the last episode ended (clipped to
  [-1.5, 1.5]): a dim of the task carried over the resets, which the actions drive;
- ``SensorNoise<base>``: N(0, std^2) added to every observed dim (std 0.05 on CartPole, 0.2 on Acrobot),
  the dims then declared unbounded;
- ``ExtraActions<base>``: more actions than the base has, each one of the base's (CartPole's 2 as 4,
  Acrobot's 3 as 5);
- ``specless/CartPole-v1``: CartPole's physics as an instance in a ``TimeLimit`` of 500, with no spec
  (no ``reward_threshold`` nor ``max_episode_steps`` to read; solved at 475);
- gymnasium's own wrappers on CartPole-v1: ``FrameStack2CartPole-v1`` (``FrameStackObservation(env, 2)``),
  ``StickyActionCartPole-v1`` (``StickyAction(env, 0.25)``; also ``StickyActionAcrobot-v1``),
  ``NormalizeObservationCartPole-v1`` and ``TimeAwareCartPole-v1``;
- ``ShortLimitCartPole-v1``: CartPole-v1's physics and published threshold (475) under a 200-step time
  limit, so the threshold is out of reach;
- ``BonusAtLimitCartPole-v1``: CartPole-v1 under a 200-step limit that pays +100 more when the limit ends
  the episode, threshold 250: until a try reaches the limit its returns read a ceiling of 200, below the
  threshold, though 300 is reachable.

The noise is drawn from a generator seeded by the env's reset seed, so a run is repeatable. The arms:
``defaults`` (the package), ``no_white_noise`` and ``no_carry_over`` (the package without the white-noise
rule, or without the carry-over rule), ``bound_on_r_carry_over`` (the carry-over rule as first adopted: a
bound on r instead of Fisher's z), ``wait_for_unreached`` (a published threshold above the best return
reachable gives way only after 20 returns, as before the return-ceiling switch),
``no_restore_published`` (a threshold given up below a ceiling stays given up when the ceiling proves
wrong, as before the restore) and ``prior_on_task_dims`` (the defaults with the prior's columns of the
appended dims set to 0, as if the prior knew which dims are the task's: on the distractor tasks only).

    python docs/research/held_out_uses.py --env sb3_qigmn_research/DistractorCartPole-v1 --seeds 3052-3063

runs the named arms, 300 episodes each, and prints one JSON line per run and a summary per arm (solved
at the task's published threshold by Gym's 100-episode criterion, first-100 and last-100 means).
Results in tuning.md, "Uses no suite contains".
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import (
    FrameStackObservation,
    NormalizeObservation,
    StickyAction,
    TimeAwareObservation,
    TimeLimit,
)

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl, EpisodeEvent


class AppendedDims(gym.ObservationWrapper):
    """The base observation with ``n`` dims appended: white noise (N(0, 1) each step) or a constant 0.5."""

    def __init__(self, env: gym.Env, n: int, constant: bool = False) -> None:
        super().__init__(env)
        self.n, self.constant = n, constant
        self.rng = np.random.default_rng(0)
        bound = np.full(n, 1.0 if constant else np.inf)
        low, high = env.observation_space.low, env.observation_space.high
        self.observation_space = gym.spaces.Box(
            np.concatenate([low, -bound]), np.concatenate([high, bound]), dtype=np.float64
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self.rng = np.random.default_rng(seed + 1)
        return super().reset(seed=seed, options=options)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        extra = np.full(self.n, 0.5) if self.constant else self.rng.normal(size=self.n)
        return np.concatenate([np.asarray(observation, dtype=np.float64), extra])


class SlowNoise(AppendedDims):
    """``n`` appended dims of AR(1) noise, ``x' = rho x + sqrt(1 - rho^2) e`` with ``e`` ~ N(0, 1): unit spread,
    foreseeable from the dim itself, saying nothing about the task."""

    def __init__(self, env: gym.Env, n: int, rho: float) -> None:
        super().__init__(env, n)
        self.rho, self.x = rho, np.zeros(n)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        self.x = self.rho * self.x + np.sqrt(1.0 - self.rho**2) * self.rng.normal(size=self.n)
        return np.concatenate([np.asarray(observation, dtype=np.float64), self.x])


class KeepCart(gym.Wrapper):
    """CartPole whose reset leaves the cart where the last episode ended (clipped to [-1.5, 1.5]): part of the
    task's state carried over the reset, which the actions drive."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.last: float | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        observation, info = self.env.reset(seed=seed, options=options)
        if self.last is not None:
            self.env.unwrapped.state[0] = np.clip(self.last, -1.5, 1.5)
            observation = np.array(self.env.unwrapped.state, dtype=np.float32)
        return observation, info

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.last = float(observation[0])
        return observation, reward, terminated, truncated, info


class SensorNoise(gym.ObservationWrapper):
    """Every observed dim plus N(0, std^2) noise, drawn afresh each step; the dims declared unbounded."""

    def __init__(self, env: gym.Env, std: float) -> None:
        super().__init__(env)
        self.std = std
        self.rng = np.random.default_rng(0)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, env.observation_space.shape, np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self.rng = np.random.default_rng(seed + 1)
        return super().reset(seed=seed, options=options)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(observation, dtype=np.float64) + self.std * self.rng.normal(size=np.shape(observation))


class ExtraActions(gym.ActionWrapper):
    """``Discrete(len(mapping))``: action ``i`` plays the base's action ``mapping[i]``."""

    def __init__(self, env: gym.Env, mapping: list[int]) -> None:
        super().__init__(env)
        self.mapping = mapping
        self.action_space = gym.spaces.Discrete(len(mapping))

    def action(self, action: int) -> int:
        return self.mapping[int(action)]


class BonusAtLimit(gym.Wrapper):
    """A reward of ``bonus`` more on the step where the time limit ends the episode (the pole still up)."""

    def __init__(self, env: gym.Env, bonus: float) -> None:
        super().__init__(env)
        self.bonus = bonus

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if truncated and not terminated:
            reward = float(reward) + self.bonus
        return observation, reward, terminated, truncated, info


def _register(name: str, base: str, wrap: Any) -> None:
    env_id = f"sb3_qigmn_research/{name}"
    if env_id not in gym.registry:

        def make(**kwargs: Any) -> gym.Env:
            return wrap(gym.make(base, **kwargs))

        # The base's TimeLimit is inside; its threshold is the variant's.
        gym.register(env_id, entry_point=make, max_episode_steps=None, reward_threshold=gym.spec(base).reward_threshold)


for _base, _n in (("CartPole-v1", 4), ("Acrobot-v1", 4), ("MountainCar-v0", 2)):
    _register(f"Distractor{_base}", _base, lambda env, n=_n: AppendedDims(env, n))
_register("SlowDistractorCartPole-v1", "CartPole-v1", lambda env: SlowNoise(env, 4, 0.95))
_register("SlowDistractorAcrobot-v1", "Acrobot-v1", lambda env: SlowNoise(env, 4, 0.95))
_register("KeepCartCartPole-v1", "CartPole-v1", KeepCart)
_register("ConstantDimCartPole-v1", "CartPole-v1", lambda env: AppendedDims(env, 1, constant=True))
_register("SensorNoiseCartPole-v1", "CartPole-v1", lambda env: SensorNoise(env, 0.05))
_register("SensorNoiseAcrobot-v1", "Acrobot-v1", lambda env: SensorNoise(env, 0.2))
_register("ExtraActionsCartPole-v1", "CartPole-v1", lambda env: ExtraActions(env, [0, 1, 0, 1]))
_register("ExtraActionsAcrobot-v1", "Acrobot-v1", lambda env: ExtraActions(env, [0, 1, 2, 2, 0]))
# CartPole-v1's physics and published threshold (475) under a 200-step time limit: the threshold is out of reach.
if "sb3_qigmn_research/ShortLimitCartPole-v1" not in gym.registry:
    gym.register(
        "sb3_qigmn_research/ShortLimitCartPole-v1",
        entry_point="gymnasium.envs.classic_control.cartpole:CartPoleEnv",
        max_episode_steps=200,
        reward_threshold=475.0,
    )
# +1 a step and +100 when the 200-step limit ends the episode, threshold 250: until a try first reaches the
# limit, the returns read a ceiling of 200, below the threshold (the risk of the return-ceiling switch).
if "sb3_qigmn_research/BonusAtLimitCartPole-v1" not in gym.registry:
    gym.register(
        "sb3_qigmn_research/BonusAtLimitCartPole-v1",
        entry_point=lambda **kwargs: BonusAtLimit(gym.make("CartPole-v1", max_episode_steps=200, **kwargs), 100.0),
        max_episode_steps=None,
        reward_threshold=250.0,
    )
# gymnasium's own wrappers, as a user would put them on.
_register("FrameStack2CartPole-v1", "CartPole-v1", lambda env: FrameStackObservation(env, 2))
_register("StickyActionCartPole-v1", "CartPole-v1", lambda env: StickyAction(env, 0.25))
_register("StickyActionAcrobot-v1", "Acrobot-v1", lambda env: StickyAction(env, 0.25))
_register("NormalizeObservationCartPole-v1", "CartPole-v1", NormalizeObservation)
_register("TimeAwareCartPole-v1", "CartPole-v1", TimeAwareObservation)


class PriorOnTaskDimsQIGMN(QIGMN):
    """The defaults with the prior's columns of the last ``n_appended`` dims set to 0."""

    def __init__(self, *args: Any, n_appended: int, **kwargs: Any) -> None:
        self.n_appended = n_appended  # before the base class draws the first prior
        super().__init__(*args, **kwargs)

    def _in_state_units(self, weights: np.ndarray) -> np.ndarray:
        weights = super()._in_state_units(weights).copy()
        weights[:, weights.shape[1] - self.n_appended :] = 0.0
        return weights


class NoWhiteNoiseQIGMN(QIGMN):
    """The package without the white-noise rule (as before it): no dim is read as white noise."""

    def _white_noise_dims(self) -> np.ndarray:
        return np.zeros(self.policy.state_dim, dtype=bool)


class NoCarryOverQIGMN(QIGMN):
    """The package without the carry-over rule (as before it): no dim is read as carried over the resets."""

    def _carried_over_dims(self) -> np.ndarray:
        return np.zeros(self.policy.state_dim, dtype=bool)


class BoundOnRCarryOverQIGMN(QIGMN):
    """The carry-over rule as first adopted (commit 587b154): ``r - 2 / sqrt(m) > CARRY_OVER_R`` from two
    boundaries on, instead of the package's Fisher's z, ``atanh(r) - 2 / sqrt(m - 3) > atanh(CARRY_OVER_R)``."""

    def _carried_over_dims(self) -> np.ndarray:
        from sb3_qigmn.common import carry_over_correlation
        from sb3_qigmn.qigmn import CARRY_OVER_R

        dim, m = self.policy.state_dim, self._boundary_count
        if self._boundary_moments is None or self._boundary_moments[0].shape[0] != 2 * dim or m < 2:
            return np.zeros(dim, dtype=bool)
        carried = carry_over_correlation(self._boundary_moments[1], dim) - 2.0 / np.sqrt(m) > CARRY_OVER_R
        return carried & ~self._driven_dims() if carried.any() else carried


class WaitForUnreachedControl(EpisodeControl):
    """The episode control as before the return-ceiling switch: a published threshold above the best return
    reachable gives way only once ``unreached_episodes`` returns have missed it."""

    def give_up_unreached(self, max_reward: float) -> EpisodeEvent | None:
        ceiling, self.return_ceiling = self.return_ceiling, None
        try:
            return super().give_up_unreached(max_reward)
        finally:
            self.return_ceiling = ceiling


class NoRestoreControl(EpisodeControl):
    """The episode control as before the restore: a published threshold given up below a return ceiling
    stays given up when a later episode shows that ceiling was wrong."""

    def give_up_unreached(self, max_reward: float) -> EpisodeEvent | None:
        event = super().give_up_unreached(max_reward)
        self._given_up_for_ceiling = None
        return event


def with_control(control: type[EpisodeControl]) -> type[QIGMN]:
    """The package with ``control`` as the class of its episode control (``<Name>Control`` -> ``<Name>QIGMN``)."""

    class Arm(QIGMN):
        def _resolve_episode_control(self) -> None:
            super()._resolve_episode_control()
            if self.episode_control is not None:
                self.episode_control.__class__ = control

    Arm.__name__ = Arm.__qualname__ = control.__name__.replace("Control", "QIGMN")
    return Arm


WaitForUnreachedQIGMN = with_control(WaitForUnreachedControl)
NoRestoreQIGMN = with_control(NoRestoreControl)


def _make(env_id: str) -> tuple[gym.Env, float | None]:
    """The env of ``env_id`` and its solve threshold."""
    if env_id == "specless/CartPole-v1":
        from gymnasium.envs.classic_control import CartPoleEnv

        return TimeLimit(CartPoleEnv(), 500), 475.0
    env = gym.make(env_id)
    return env, env.spec.reward_threshold


def run(job: tuple[str, str, int]) -> dict[str, Any]:
    env_id, arm, seed = job
    import torch
    from several_envs import arm_row

    torch.set_num_threads(1)
    env, threshold = _make(env_id)
    if arm == "prior_on_task_dims":
        n = env.observation_space.shape[0] - gym.make(_base_of(env_id)).observation_space.shape[0]
        model: QIGMN = PriorOnTaskDimsQIGMN(env, seed=seed, n_appended=n)
    else:
        arms = {
            "no_white_noise": NoWhiteNoiseQIGMN,
            "no_carry_over": NoCarryOverQIGMN,
            "bound_on_r_carry_over": BoundOnRCarryOverQIGMN,
            "wait_for_unreached": WaitForUnreachedQIGMN,
            "no_restore_published": NoRestoreQIGMN,
        }
        model = arms.get(arm, QIGMN)(env, seed=seed)
    return arm_row(env_id, arm, seed, model, threshold)


def _base_of(env_id: str) -> str:
    """The base task of a distractor variant (``sb3_qigmn_research/DistractorCartPole-v1`` -> ``CartPole-v1``)."""
    name = env_id.split("/")[-1]
    for prefix in ("SlowDistractor", "Distractor"):
        if name.startswith(prefix):
            return name[len(prefix) :]
    raise ValueError(f"prior_on_task_dims runs on the distractor tasks only, not {env_id}")


def main() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from several_envs import env_arms_main

    env_arms_main(
        run,
        __doc__,
        "sb3_qigmn_research/DistractorCartPole-v1",
        "3052-3063",
        [
            "defaults",
            "no_white_noise",
            "no_carry_over",
            "bound_on_r_carry_over",
            "wait_for_unreached",
            "no_restore_published",
            "prior_on_task_dims",
        ],
    )


if __name__ == "__main__":
    main()
