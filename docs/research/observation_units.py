"""Probe (not in the product): the defaults on FrozenLake-v1 (one-hot observations) and on CartPole-v1
with every observation times c, declared unbounded, raw or under VecNormalize.

Each kind runs 300 training episodes per seed, 2 workers, and prints the solved count, the mean of the
first and the last 100 training returns over seeds, and each seed's first-100 mean:

    python docs/research/observation_units.py FrozenLake-v1,random 3000 3009
    python docs/research/observation_units.py cart:0.001:norm,cart:1:norm,cart:1000:norm 2434 2439
    KW='{"unbounded_range": 0.002}' python docs/research/observation_units.py cart:0.001:raw 2434 2439

Kinds: a gymnasium id (the defaults, threshold 0.7), ``random`` (uniform actions on FrozenLake-v1),
``cart:<c>:raw`` or ``cart:<c>:norm`` (VecNormalize of the observations only). ``KW``: QIGMN keyword
arguments as JSON, for the CartPole kinds.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import numpy as np

EPISODES = 300


def make_scaled(c: float) -> Callable[[], gym.Env]:
    """CartPole-v1 with every observation times ``c``, in a Box unbounded on every dim."""

    def make() -> gym.Env:
        box = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
        return gym.wrappers.TransformObservation(gym.make("CartPole-v1"), lambda o: (o * c).astype(np.float32), box)

    return make


def random_returns(seed: int) -> list[float]:
    """Uniform random actions on FrozenLake-v1 for EPISODES episodes."""
    env, rng, returns = gym.make("FrozenLake-v1"), np.random.default_rng(seed), []
    env.reset(seed=seed)
    for _ in range(EPISODES):
        env.reset()
        done, total = False, 0.0
        while not done:
            _, reward, terminated, truncated, _ = env.step(int(rng.integers(4)))
            total, done = total + float(reward), terminated or truncated
        returns.append(total)
    return returns


def run(job: tuple[str, int]) -> tuple[str, int, float, float, int | None]:
    """One seed of one kind: (kind, seed, first-100 mean, last-100 mean, episodes before solve or None)."""
    kind, seed = job
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_qigmn import QIGMN
    from sb3_qigmn.evaluation import EpisodeRecorder, episodes_before_solve

    torch.set_num_threads(1)
    if kind == "random":
        returns = random_returns(seed)
        return kind, seed, float(np.mean(returns[:100])), float(np.mean(returns[-100:])), None
    if kind.startswith("cart:"):
        _, c, norm = kind.split(":")
        venv = make_vec_env(make_scaled(float(c)), n_envs=1, seed=seed)
        if norm == "norm":
            venv = VecNormalize(venv, norm_obs=True, norm_reward=False)
        threshold, model = 475.0, QIGMN(venv, seed=seed, **json.loads(os.environ.get("KW", "{}")))
    else:
        threshold, model = 0.7, QIGMN(kind, seed=seed)
    recorder = EpisodeRecorder(EPISODES, threshold, 100, stop_when_solved=False)
    model.learn(10**6, callback=recorder)
    returns = recorder.log.returns
    first, last = float(np.mean(returns[:100])), float(np.mean(returns[-100:]))
    return kind, seed, first, last, episodes_before_solve(returns, threshold)


def main() -> None:
    kinds, seeds = sys.argv[1].split(","), range(int(sys.argv[2]), int(sys.argv[3]) + 1)
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(run, [(k, s) for k in kinds for s in seeds]))
    for kind in kinds:
        rows = [r for r in results if r[0] == kind]
        solved = sorted(r[4] for r in rows if r[4] is not None)
        first, last = np.mean([r[2] for r in rows]), np.mean([r[3] for r in rows])
        print(f"{kind} solved {len(solved)}/{len(rows)} {solved} first100 {first:.4g} last100 {last:.4g}")
        print("   per seed first100", [round(r[2], 3) for r in rows])


if __name__ == "__main__":
    main()
