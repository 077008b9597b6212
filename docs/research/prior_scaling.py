"""Probe (not in the product): how good are random linear greedy policies, on the raw state or on the
state scaled by the observation space's bounds?

The defaults' search over priors plays, in effect, ``a = argmax_a W_a . s`` with ``W`` drawn at random
(``RandomPrior`` over the raw observation) for each new model. This probe draws ``--draws`` such ``W``
(standard normal: the argmax ignores the scale) and plays one greedy episode with each, with no IGMN at
all, on two feature maps of the observation:

- ``raw``: ``s`` itself, as the defaults do;
- ``bounds``: ``(s - centre) / half-width`` on every dim bounded on both sides (others raw), so that
  every bounded dim spans [-1, 1] (``centred_prior.bounds_scaling``, as ``mixed_prior_map.py`` draws).

It prints, per tuning variant and map, the mean, median and 90th percentile of the returns, the best one,
and the fraction of draws whose single episode reached the base task's threshold (what a one-episode try
must do to be kept).

    python docs/research/prior_scaling.py --draws 200 --seed 2225
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from generality import TUNING_TASKS, register_tasks  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from centred_prior import bounds_scaling  # noqa: E402

FeatureMap = Callable[[np.ndarray], np.ndarray]


def feature_maps(space: gym.spaces.Box) -> dict[str, FeatureMap]:
    """The two maps of an observation (d,) to the prior's input (d,)."""
    centre, half = bounds_scaling(space)
    return {
        "raw": lambda s: np.asarray(s, dtype=np.float64),
        "bounds": lambda s: (np.asarray(s, dtype=np.float64) - centre) / half,
    }


def greedy_return(env: gym.Env, weights: np.ndarray, features: FeatureMap, seed: int) -> float:
    """One episode of ``argmax_a weights[a] . features(s)`` from ``env.reset(seed=seed)``."""
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, _ = env.step(int(np.argmax(weights @ features(obs))))
        total += float(reward)
        if terminated or truncated:
            return total


def probe(env_id: str, threshold: float, draws: int, rng: np.random.Generator, reset_seed: int) -> None:
    """Print one row per feature map: the returns of ``draws`` random linear greedy policies."""
    env = gym.make(env_id)
    assert isinstance(env.observation_space, gym.spaces.Box) and isinstance(env.action_space, gym.spaces.Discrete)
    for name, features in feature_maps(env.observation_space).items():
        shape = (int(env.action_space.n), env.observation_space.shape[0])
        returns = np.array(
            [greedy_return(env, rng.standard_normal(shape), features, reset_seed + i) for i in range(draws)]
        )
        print_row(env_id, name, returns, threshold)
    env.close()


def print_row(env_id: str, name: str, returns: np.ndarray, threshold: float) -> None:
    """One markdown row: mean, median, 90th percentile, best, fraction of ``returns`` at ``threshold``."""
    print(
        f"| {env_id} | {name} | {returns.mean():.1f} | {np.median(returns):.1f} | "
        f"{np.quantile(returns, 0.9):.1f} | {returns.max():.1f} | {np.mean(returns >= threshold):.3f} |",
        flush=True,
    )


def probe_args(doc: str, draws: int, seed: int, column: str) -> tuple[argparse.Namespace, dict[str, float]]:
    """The probes' command line (``--draws``, ``--seed``, ``--envs``), the tuning variants registered, their
    thresholds, and the table's header (``column`` names the second column) printed."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--draws", type=int, default=draws)
    parser.add_argument("--seed", type=int, default=seed, help="seed of the draws; episode i resets with 10 * seed + i")
    parser.add_argument("--envs", nargs="*", default=[t.env_id for t in TUNING_TASKS])
    args = parser.parse_args()
    register_tasks()
    print(f"| task | {column} | mean | median | 90th percentile | best | reached the threshold |")
    print("|---|---|---|---|---|---|---|")
    return args, {t.env_id: t.threshold for t in TUNING_TASKS}


def main() -> None:
    args, thresholds = probe_args(__doc__, 200, 2225, "map")
    for env_id in args.envs:
        probe(env_id, thresholds[env_id], args.draws, np.random.default_rng(args.seed), 10 * args.seed)


if __name__ == "__main__":
    main()
