"""Probe (not in the product): how good are random linear greedy policies that read only k random dims?

The defaults' search over priors plays ``a = argmax_a W_a . s`` with a dense ``W`` drawn at random. The
Acrobot zoo entry's prior reads one dim picked by hand (the first joint's velocity) and solves at once;
MountainCar's classic heuristic (push the way the car moves) also reads one dim. This probe asks how
often a draw that reads ``k`` dims chosen at random (the other columns zero) reaches the threshold in one
greedy episode, with no IGMN at all, on every tuning variant: ``--draws`` draws per ``k``, raw state.

    python docs/research/sparse_prior_probe.py --draws 300 --seed 2290
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from prior_scaling import feature_maps, greedy_return, print_row, probe_args  # noqa: E402


def sparse_draw(rng: np.random.Generator, n_actions: int, dim: int, k: int | None) -> np.ndarray:
    """``W`` (n_actions, dim), standard normal on ``k`` random columns (all of them for None), else 0."""
    weights = rng.standard_normal((n_actions, dim))
    if k is not None and k < dim:
        unread = rng.permutation(dim)[k:]
        weights[:, unread] = 0.0
    return weights


def probe(env_id: str, threshold: float, draws: int, seed: int, ks: list[int | None]) -> None:
    """Print one row per ``k``: the returns of ``draws`` random sparse linear greedy policies."""
    env = gym.make(env_id)
    n_actions, dim = int(env.action_space.n), env.observation_space.shape[0]
    raw = feature_maps(env.observation_space)["raw"]
    for k in ks:
        rng = np.random.default_rng(seed)
        returns = np.array(
            [greedy_return(env, sparse_draw(rng, n_actions, dim, k), raw, 10 * seed + i) for i in range(draws)]
        )
        print_row(env_id, "all" if k is None else str(k), returns, threshold)
    env.close()


def main() -> None:
    args, thresholds = probe_args(__doc__, 300, 2290, "dims read")
    for env_id in args.envs:
        probe(env_id, thresholds[env_id], args.draws, args.seed, [None, 1, 2])


if __name__ == "__main__":
    main()
