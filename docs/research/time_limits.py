"""Probe (research record): the constructor defaults on a base task with another time limit, 300 episodes.

``gym.make(env_id, max_episode_steps=limit)`` keeps the task's published ``reward_threshold``. Prints one
JSON line per run: the episode (0-based) at which the mean of 100 consecutive training returns first
reached the threshold (None: never), the first-100 and last-100 means of the training returns, and the
restarts. Results in tuning.md, "The map's signal from whole tries only".

    python docs/research/time_limits.py --envs CartPole-v1 Acrobot-v1 MountainCar-v0 --limit 1000 --seeds 2804-2806
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def run(env_id: str, limit: int, seed: int, episodes: int = 300) -> dict[str, Any]:
    import gymnasium as gym
    from several_envs import EndedReturns

    from sb3_qigmn import QIGMN
    from sb3_qigmn.evaluation import episodes_before_solve

    env = gym.make(env_id, max_episode_steps=limit)
    model = QIGMN(env, seed=seed)
    recorder = EndedReturns(episodes)
    model.learn(10**8, callback=recorder)
    r = np.array(recorder.returns[:episodes])
    threshold = env.spec.reward_threshold
    solved = episodes_before_solve(r, threshold)  # the suite's criterion (Gym's 100-episode window)
    return {
        "env": env_id,
        "limit": limit,
        "seed": seed,
        "threshold": threshold,
        "solved": solved,
        "first100": round(float(r[:100].mean()), 1),
        "last100": round(float(r[-100:].mean()), 1),
        "restarts": model.episode_control.n_restarts,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "Acrobot-v1", "MountainCar-v0"])
    parser.add_argument("--limit", type=int, default=1000)
    parser.add_argument("--seeds", default="2804-2806", help="first-last")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    first, last = (int(s) for s in args.seeds.split("-"))
    jobs = [(env_id, args.limit, s) for env_id in args.envs for s in range(first, last + 1)]
    with ProcessPoolExecutor(args.workers) as pool:
        for row in pool.map(run, *zip(*jobs)):
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
