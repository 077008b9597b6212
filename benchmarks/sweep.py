"""Quick tuning sweeps of QIGMN on tuning seeds (never the reported 100-109 or the ablation 200-209).

Each config is a JSON object of QIGMN keyword arguments (``n_timesteps`` optional);
every (config, seed) trains until ``--max-episodes`` episodes or solved, and the
script prints, per config, the episodes before solve of each seed and the mean
training return of its first and last 100 episodes.

    python benchmarks/sweep.py --env CartPole-v1 --seeds 0-2 --max-episodes 200 --workers 2 \\
        '{"learning_rate": 0.5, "delta": 0.05, "posterior": "state", "q_init": 100, "q_clip": [0, 100]}' \\
        '{"learning_rate": 0.5, "delta": 0.05, "posterior": "all", "q_init": 100, "q_clip": [0, 100]}'
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from episodes_to_solve import parse_seeds  # noqa: E402


def _model_class(spec: str) -> type:
    """``"module.Name"`` (e.g. ``sb3_qigmn.QIGMN``, or a benchmark script's subclass) to the class.

    The zoo's dotted form, resolved by rl_zoo3's own ``get_class_by_name``.
    """
    from rl_zoo3.utils import get_class_by_name

    if "." not in spec:  # rl_zoo3 would fail with "Empty module name"
        raise ValueError(f"--model-class must be 'module.ClassName', got {spec!r}")
    return get_class_by_name(spec)


def run(job: tuple[str, dict[str, Any], int, int, str, bool]) -> dict[str, Any]:
    env_id, kwargs, seed, max_episodes, model_class, full = job
    import torch
    from generality import BY_ID, TUNING_BY_ID, register_tasks

    from sb3_qigmn.evaluation import SOLVE_THRESHOLDS, EpisodeRecorder, episodes_before_solve

    torch.set_num_threads(1)
    register_tasks()  # the suite's variants and the tuning variants, by their ids
    task = BY_ID.get(env_id) or TUNING_BY_ID.get(env_id)
    threshold = task.threshold if task is not None else SOLVE_THRESHOLDS[env_id]
    kwargs = dict(kwargs)
    steps = int(kwargs.pop("n_timesteps", 200_000))
    if isinstance(kwargs.get("learning_rate"), str):
        # zoo-style "lin_0.5": the same schedule rl_zoo3's ExperimentManager builds from the YAML.
        from rl_zoo3.utils import linear_schedule

        kind, initial = kwargs["learning_rate"].split("_")
        if kind != "lin":
            raise ValueError(f"unknown learning_rate schedule {kwargs['learning_rate']!r}; only 'lin_<value>'")
        kwargs["learning_rate"] = linear_schedule(float(initial))
    model = _model_class(model_class)(env_id, seed=seed, **kwargs)
    recorder = EpisodeRecorder(max_episodes, threshold, 100, stop_when_solved=not full)
    start = time.perf_counter()
    model.learn(steps, callback=recorder)
    returns = recorder.log.returns
    return {
        "solved": episodes_before_solve(returns, threshold),
        "first100": float(np.mean(returns[:100])),
        "last100": float(np.mean(returns[-100:])),
        "K": model.n_components_,
        "sps": model.num_timesteps / (time.perf_counter() - start),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("configs", nargs="+", help="JSON objects of keyword arguments of the --model-class")
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--seeds", nargs="+", default=["0-2"])
    parser.add_argument("--max-episodes", type=int, default=200)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument(
        "--model-class",
        default="sb3_qigmn.QIGMN",
        help="module.ClassName of the algorithm: sb3_qigmn.QIGMN, sb3_qigmn.IGMNPlanner or a subclass of one",
    )
    parser.add_argument("--full", action="store_true", help="train every episode (do not stop at the solve)")
    args = parser.parse_args()
    configs = [json.loads(c) for c in args.configs]
    _model_class(args.model_class)  # a bad spec fails here, before any worker starts
    seeds = parse_seeds(args.seeds)
    jobs = [(args.env, c, s, args.max_episodes, args.model_class, args.full) for c in configs for s in seeds]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run, jobs))
    for i, config in enumerate(configs):
        rs = results[i * len(seeds) : (i + 1) * len(seeds)]
        print(
            json.dumps(config),
            "| solved at",
            [r["solved"] if r["solved"] is not None else "-" for r in rs],
            "| first 100",
            [_short(r["first100"]) for r in rs],
            "| last 100",
            [_short(r["last100"]) for r in rs],
            "| components",
            [r["K"] for r in rs],
            f"| {np.mean([r['sps'] for r in rs]):.0f} steps/s",
            f"| solved {sum(r['solved'] is not None for r in rs)}/{len(rs)},"
            f" mean first 100 {_short(np.mean([r['first100'] for r in rs]), 4)},"
            f" mean last 100 {_short(np.mean([r['last100'] for r in rs]), 4)}",
            flush=True,
        )


def _short(value: float, digits: int = 3) -> float:
    """A return as printed: whole numbers from 100 up, else ``digits`` significant digits (a task in small
    reward units, such as CartPole's steps times 0.01, would otherwise print as 0-5)."""
    return round(value) if abs(value) >= 100 and digits == 3 else float(f"{value:.{digits}g}")


if __name__ == "__main__":
    main()
