"""Probe (research record): the constructor defaults on LunarLander-v3 with strong wind, 300 episodes.

``gym.make("LunarLander-v3", enable_wind=True, wind_power=15.0, turbulence_power=1.5)``: a variant that
neither the suite nor the tuning variants use (the windy tuning variant has wind power 5). Prints one JSON
line per seed (the first-100 and last-100 means of the training returns) and their means. Results in
tuning.md, "A published threshold that no try reaches, on a task that pays rewards".

    python docs/research/strong_wind.py --seeds 2850-2859

Run it with ``PYTHONPATH=<worktree>`` to measure another version of the package.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))


def run(seed: int, episodes: int = 300) -> dict[str, Any]:
    import gymnasium as gym
    import torch
    from several_envs import train_and_summarize

    from sb3_qigmn import QIGMN

    torch.set_num_threads(1)
    env = gym.make("LunarLander-v3", enable_wind=True, wind_power=15.0, turbulence_power=1.5)
    summary = train_and_summarize(QIGMN(env, seed=seed), None, episodes, 400_000)
    return {"seed": seed, "first100": round(summary["first100"], 1), "last100": round(summary["last100"], 1)}


def main() -> None:
    from episodes_to_solve import parse_seeds

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", nargs="+", default=["2850-2859"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, parse_seeds(args.seeds)))
    for row in rows:
        print(json.dumps(row), flush=True)
    print(
        f"mean first-100 {statistics.mean(r['first100'] for r in rows):.1f}, "
        f"mean last-100 {statistics.mean(r['last100'] for r in rows):.1f}"
    )


if __name__ == "__main__":
    main()
