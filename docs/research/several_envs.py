"""Probe (research record): QIGMN's constructor defaults on a VecEnv of several envs, 300 episodes.

Prints one JSON line per seed: the episode (0-based) at which the mean of 100 consecutive training
returns first reached the task's threshold (None: never), the first-100 and last-100 means of the
training returns in the order their episodes ended, across envs, and the restarts. Results in
tuning.md, "Several envs".

    python docs/research/several_envs.py --env CartPole-v1 --n-envs 8 --seeds 2704-2715
    python docs/research/several_envs.py --env sb3_qigmn_tune/CartPoleHeavyPole-v1 --n-envs 4 --seeds 2716-2727
    python docs/research/several_envs.py --model-class kept_tries.KeptTriesQIGMN --env Acrobot-v1 --n-envs 4 \
        --seeds 2740-2751

Run it with ``PYTHONPATH=<worktree>`` to measure another version of the package, and with
``--model-class module.Class`` to measure a research variant from docs/research.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))


class EndedReturns(BaseCallback):
    """The training returns in the order their episodes ended; stops after ``n`` episodes."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.n, self.returns = n, []

    def _on_step(self) -> bool:
        self.returns += [float(i["episode"]["r"]) for i in self.locals["infos"] if "episode" in i]
        return len(self.returns) < self.n


def run_arms(run: Callable[[Any], dict[str, Any]], jobs: list[Any], workers: int) -> list[dict[str, Any]]:
    """The probes' pool: each job through ``run`` in ``workers`` processes, one JSON line per row in job order."""
    with ProcessPoolExecutor(workers) as pool:
        rows = list(pool.map(run, jobs))
    for row in rows:
        print(json.dumps(row), flush=True)
    return rows


def print_arm_summaries(rows: list[dict[str, Any]], arms: list[str], label: str) -> None:
    """Per arm: the runs solved (``solved`` not None) and the mean ``first100`` and ``last100`` of its rows."""
    for arm in arms:
        mine = [r for r in rows if r["arm"] == arm]
        solved = [r for r in mine if r["solved"] is not None]
        first, last = np.mean([r["first100"] for r in mine]), np.mean([r["last100"] for r in mine])
        print(f"{label} {arm}: solved {len(solved)}/{len(mine)}, first-100 {first:.1f}, last-100 {last:.1f}")


def train_and_summarize(model: Any, threshold: float | None, episodes: int, steps: int) -> dict[str, Any]:
    """Train ``model`` for ``episodes`` training episodes (at most ``steps`` steps) and summarize them.

    :return: the episode (0-based) at which the mean of 100 consecutive training returns first reached
        ``threshold`` (the suite's criterion; None: never, or no threshold), the first-100 and last-100
        means of the returns in the order their episodes ended, and the episode control's restarts
    """
    from sb3_qigmn.evaluation import episodes_before_solve

    recorder = EndedReturns(episodes)
    model.learn(steps, callback=recorder)
    r = np.array(recorder.returns[:episodes])
    return {
        "solved": None if threshold is None else episodes_before_solve(r, threshold),
        "first100": float(r[:100].mean()),
        "last100": float(r[-100:].mean()),
        "restarts": model.episode_control.n_restarts,
    }


def arm_row(env_id: str, arm: str, seed: int, model: Any, threshold: float | None) -> dict[str, Any]:
    """Train ``model`` for 300 episodes (at most 10^6 steps): the probes' row, first/last-100 means to 0.1."""
    summary = train_and_summarize(model, threshold, 300, 1_000_000)
    first100, last100 = round(summary["first100"], 1), round(summary["last100"], 1)
    return {
        "env": env_id,
        "arm": arm,
        "seed": seed,
        "solved": summary["solved"],
        "first100": first100,
        "last100": last100,
    }


def env_arms_main(run: Callable[[Any], dict[str, Any]], doc: str, env: str, seeds: str, arms: list[str]) -> None:
    """The probes' command line: ``--env``, ``--seeds``, ``--arms`` (the first two as defaults), ``--workers``;
    runs every (env, arm, seed) job and prints the rows and a summary per arm."""
    from episodes_to_solve import parse_seeds

    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--env", default=env)
    parser.add_argument("--seeds", nargs="+", default=[seeds])
    parser.add_argument("--arms", nargs="+", default=arms, choices=arms)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(args.env, arm, seed) for arm in args.arms for seed in parse_seeds(args.seeds)]
    print_arm_summaries(run_arms(run, jobs, args.workers), args.arms, args.env)


def run(env_id: str, n_envs: int, seed: int, episodes: int = 300, model_class: str = "") -> dict[str, Any]:
    import importlib

    from generality import register_tasks  # the tuning variants, in this worker

    from sb3_qigmn import QIGMN

    register_tasks()
    if model_class:  # a research variant, "module.Class" importable from docs/research
        module, name = model_class.rsplit(".", 1)
        QIGMN = getattr(importlib.import_module(module), name)  # noqa: N806
    # The solve criterion of the suite: the base task's threshold (CartPole variants without one: 475).
    threshold = gym.spec(env_id).reward_threshold or (475.0 if "CartPole" in env_id else 200.0)
    model = QIGMN(make_vec_env(env_id, n_envs=n_envs, seed=seed), seed=seed)
    return {"env": env_id, "n_envs": n_envs, "seed": seed, **train_and_summarize(model, threshold, episodes, 10**7)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--seeds", default="2704-2715", help="first-last")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--model-class", default="", help="module.Class of a research variant (docs/research)")
    args = parser.parse_args()
    first, last = (int(s) for s in args.seeds.split("-"))
    with ProcessPoolExecutor(args.workers) as pool:
        jobs = [(args.env, args.n_envs, s, 300, args.model_class) for s in range(first, last + 1)]
        rows = list(pool.map(run, *zip(*jobs)))
    for row in rows:
        print(json.dumps(row))
    solved = [row["solved"] for row in rows]
    median = np.median([300 if s is None else s for s in solved])  # an unsolved seed counts as 300
    first, last = np.mean([r["first100"] for r in rows]), np.mean([r["last100"] for r in rows])
    print(
        f"# solved {sum(s is not None for s in solved)}/{len(rows)}, median episodes before solve {median}, "
        f"first-100 {first:.1f}, last-100 {last:.1f}"
    )


if __name__ == "__main__":
    main()
