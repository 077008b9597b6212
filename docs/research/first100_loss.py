"""Where the defaults lose their first-100 return on the capped tasks of the generality suite.

For each seed of the ``qigmn`` rows: the return lost against the episode cap within the first 100
training episodes, split at the first episode that reaches the cap. The part before it is the cost of
the search over random priors; the part after it is what the freeze and thaw rules give away once a
model that can balance has been found. Reads the suite's records only (no training):

    python docs/research/first100_loss.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
from episodes_to_solve import WINDOW, load_records  # noqa: E402
from generality import TASKS, register_tasks  # noqa: E402


def capped_tasks() -> dict[str, float]:
    """The suite's CartPole tasks and their return caps: CartPole pays 1 per step, so the cap is the
    registered ``max_episode_steps`` (the first-100 target there is near the cap: docs/generality.md)."""
    register_tasks()
    return {t.env_id: float(gym.spec(t.env_id).max_episode_steps) for t in TASKS if t.base.startswith("CartPole")}


SEEDS = range(100, 110)


def split_loss(returns: np.ndarray, cap: float) -> tuple[int, float, float]:
    """(first episode at the cap or len(returns), loss before it, loss from it on) over ``returns`` (n,)."""
    at_cap = np.flatnonzero(returns >= cap)
    first = int(at_cap[0]) if at_cap.size else len(returns)
    loss = cap - returns
    return first, float(loss[:first].sum()), float(loss[first:].sum())


def main() -> None:
    records = load_records(ROOT / "benchmarks" / "results" / "generality.jsonl")
    print("| task | seed | first-100 | first episode at the cap | lost before it | lost after it |")
    print("|---|---|---|---|---|---|")
    for env_id, cap in capped_tasks().items():
        before_total = after_total = 0.0
        for seed in SEEDS:
            run = records.get(("qigmn", env_id, seed))
            if run is None:
                continue
            returns = np.asarray(run["returns"][:WINDOW], dtype=float)
            first, before, after = split_loss(returns, cap)
            before_total, after_total = before_total + before, after_total + after
            shown = str(first) if first < len(returns) else "never"
            print(f"| {env_id} | {seed} | {returns.mean():.1f} | {shown} | {before:.0f} | {after:.0f} |")
        share = before_total / max(before_total + after_total, 1e-9)
        print(f"| {env_id} | all | | | {before_total:.0f} ({share:.0%}) | {after_total:.0f} |")


if __name__ == "__main__":
    main()
