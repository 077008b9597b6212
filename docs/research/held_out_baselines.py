"""Experiment (research record): DQN and PPO with rl_zoo3's entries for the base task on a task of
``held_out_uses.py``, run as the generality suite runs its baselines (300 episodes, the suite's budget
and schedules, ``benchmarks/generality.py``'s ``config_entry`` and ``run_one``), so the defaults' rows
there have a baseline beside them.

    PYTHONPATH=docs/research python docs/research/held_out_baselines.py \\
        --env sb3_qigmn_research/StickyActionCartPole-v1 --base CartPole-v1 --algo ppo --seeds 3328-3339

prints one JSON line per run and the summary (solved at the base task's threshold, first-100 and last-100
means). Results in tuning.md, "A kept model's noisy returns".
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def run(algo: str, env_id: str, base: str, seed: int) -> dict[str, Any]:
    """One baseline run of 300 episodes on ``env_id`` with the zoo's entry for ``base``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    sys.path.insert(0, str(ROOT / "docs" / "research"))
    import held_out_uses  # noqa: F401  (registers its tasks in this worker)
    import torch
    from episodes_to_solve import run_one
    from generality import EPISODES, Task, config_entry

    torch.set_num_threads(1)
    import gymnasium as gym

    threshold = float(gym.spec(base).reward_threshold)
    task = Task(env_id, base, threshold, "held-out use")
    record = run_one(
        algo, env_id, seed, EPISODES, False, "", threshold=threshold, config_entry=config_entry(algo, task)
    )
    returns = record["returns"]
    return {
        "env": env_id,
        "algo": algo,
        "seed": seed,
        "solved": record["solved_at"],
        "first100": round(float(np.mean(returns[:100])), 1),
        "last100": round(float(np.mean(returns[-100:])), 1),
        "steps": record["total_steps"],
    }


def main() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from episodes_to_solve import parse_seeds

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", required=True)
    parser.add_argument("--base", required=True, help="the gymnasium task whose zoo entry and threshold are used")
    parser.add_argument("--algo", choices=["dqn", "ppo"], default="ppo")
    parser.add_argument("--seeds", nargs="+", required=True)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, [args.algo] * len(seeds), [args.env] * len(seeds), [args.base] * len(seeds), seeds))
    for row in rows:
        print(json.dumps(row))
    solved = sum(r["solved"] is not None for r in rows)
    print(
        f"{args.env} {args.algo}: solved {solved}/{len(rows)}, first-100 {np.mean([r['first100'] for r in rows]):.1f}, "
        f"last-100 {np.mean([r['last100'] for r in rows]):.1f}"
    )


if __name__ == "__main__":
    main()
