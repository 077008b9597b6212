"""Probe (not in the product): the defaults on tasks that pay costs and publish no time limit, where an
episode may never end (EpisodeControl.cut_endless_try, QIGMN._cut_tries). Acrobot-v1's and
MountainCar-v0's physics as raw envs (no TimeLimit, no spec, so no threshold either) and CliffWalking-v1
(registered without a limit), 30,000 steps each, seeds 2456-2465. Prints per run (task, seed, episodes
ended, new models, the mean length of the last 20 episodes ended, the mean return of all of them), then
per task the medians. Run it against the commit before the rule with PYTHONPATH=<worktree> to compare
(tuning.md, "Tries without an end").

    python docs/research/endless_tries.py [steps] [first_seed-last_seed]
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np

TASKS = ("acrobot", "mountaincar", "cliffwalking")


def make(task: str) -> gym.Env:
    """The task without a time limit (a Monitor records its episodes)."""
    from gymnasium.envs.classic_control import AcrobotEnv, MountainCarEnv
    from stable_baselines3.common.monitor import Monitor

    if task == "cliffwalking":
        return Monitor(gym.make("CliffWalking-v1"))
    return Monitor({"acrobot": AcrobotEnv, "mountaincar": MountainCarEnv}[task]())


def run(job: tuple[str, int, int]) -> tuple[Any, ...]:
    """One run of the defaults: (task, seed, episodes ended, new models, last-20 mean length, mean return)."""
    task, seed, steps = job
    import torch

    from sb3_qigmn import QIGMN

    torch.set_num_threads(1)
    env = make(task)
    model = QIGMN(env, seed=seed)
    model.learn(steps)
    lengths, returns = env.get_episode_lengths(), env.get_episode_rewards()
    last20 = float(np.mean(lengths[-20:])) if len(lengths) >= 20 else float("nan")
    mean_return = float(np.mean(returns)) if returns else float("nan")
    return task, seed, len(lengths), model.episode_control.n_restarts, last20, mean_return


def main() -> None:
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 30_000
    first, last = map(int, (sys.argv[2] if len(sys.argv) > 2 else "2456-2465").split("-"))
    jobs = [(task, seed, steps) for task in TASKS for seed in range(first, last + 1)]
    rows = []
    with ProcessPoolExecutor(2) as pool:
        for row in pool.map(run, jobs):
            print(row, flush=True)
            rows.append(row)
    for task in TASKS:
        mine = [r for r in rows if r[0] == task]
        episodes = [r[2] for r in mine]
        lengths = [r[4] for r in mine if r[2] >= 20]
        print(
            f"{task}: episodes ended median {np.median(episodes):.0f} (min {min(episodes)}, max {max(episodes)}); "
            f"seeds with 20 or more: {len(lengths)}/{len(mine)}; their last-20 mean length, median "
            f"{np.median(lengths) if lengths else float('nan'):.0f}"
        )


if __name__ == "__main__":
    main()
