"""Probe (not in the product): does the units rule for unbounded dims (QIGMN._unbounded_ranges) act on
CartPole physics whose velocities move far less per step than the suite's? Two weak-push variants (push
3 with a cart 3 heavy: 0.019 a step; push 2), seeds 2450-2455, 300 episodes, the defaults. Prints per run
(force, masscart, seed, first-100, last-100, episodes before solve, the dims read in their own units at
the end, the spreads seen). Run it against the commit before the rule with PYTHONPATH=<worktree> to
compare: every return was the same (tuning.md, "Observations in other units, continued").

    python docs/research/weak_push_units.py
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np

VARIANTS = [(3.0, 3.0), (2.0, 1.0)]  # (force_mag, masscart)
SEEDS = range(2450, 2456)


def make(force: float, masscart: float) -> gym.Env:
    """CartPole-v1 with the push and the cart's mass changed (the derived masses recomputed)."""
    env = gym.make("CartPole-v1")
    core = env.unwrapped
    core.force_mag, core.masscart = force, masscart
    core.total_mass = core.masspole + core.masscart
    core.polemass_length = core.masspole * core.length
    return env


def run(job: tuple[float, float, int]) -> tuple[Any, ...]:
    """One run of the defaults: its figures, and the rule's state at the end (None before the rule)."""
    force, masscart, seed = job
    import torch

    from sb3_qigmn import QIGMN
    from sb3_qigmn.evaluation import EpisodeRecorder, episodes_before_solve

    torch.set_num_threads(1)
    model = QIGMN(make(force, masscart), seed=seed)
    recorder = EpisodeRecorder(300, 475.0, 100, stop_when_solved=False)
    model.learn(10**6, callback=recorder)
    returns = recorder.log.returns
    own = model._unbounded_ranges()[1].tolist() if hasattr(model, "_unbounded_ranges") else None
    low, high = getattr(model, "_state_low", None), getattr(model, "_state_high", None)
    spread = None if low is None else (high - low).round(3).tolist()
    first, last = float(np.mean(returns[:100])), float(np.mean(returns[-100:]))
    return force, masscart, seed, first, last, episodes_before_solve(returns, 475.0), own, spread


def main() -> None:
    jobs = [(force, masscart, seed) for force, masscart in VARIANTS for seed in SEEDS]
    with ProcessPoolExecutor(2) as pool:
        for row in pool.map(run, jobs):
            print(row)


if __name__ == "__main__":
    main()
