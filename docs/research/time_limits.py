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

sys.path.insert(0, str(Path(__file__).resolve().parent))


def run(env_id: str, limit: int, seed: int, episodes: int = 300) -> dict[str, Any]:
    import gymnasium as gym
    from several_envs import train_and_summarize

    from sb3_qigmn import QIGMN

    env = gym.make(env_id, max_episode_steps=limit)
    threshold = env.spec.reward_threshold
    summary = train_and_summarize(QIGMN(env, seed=seed), threshold, episodes, 10**8)
    summary["first100"], summary["last100"] = round(summary["first100"], 1), round(summary["last100"], 1)
    return {"env": env_id, "limit": limit, "seed": seed, "threshold": threshold, **summary}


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
