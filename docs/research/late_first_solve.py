"""Probe (research record): the unreached switch on a CartPole whose first 475 comes late.

``EpisodeControl.default`` gives up a published threshold that none of the first 20 judged returns reached
(``unreached_episodes=20``) for the adaptive one, whose bar on CartPole sits near the return ceiling less a
tenth of the span (about 451). The risk recorded when it was adopted: on a CartPole-like task whose first
return of 475 comes after episode 20, that bar can keep a model that returns 451-475 and cost a solve. This
probe makes such a task (CartPole-v1 with its physics changed, as ``--physics``; threshold 475, limit 500)
and runs the defaults against the same control without the switch. One JSON line per seed and arm, then a
summary per arm.

    python docs/research/late_first_solve.py --physics force_mag=4.0 length=1.0 --seeds 2892-2903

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

THRESHOLD = 475.0


def run(job: tuple[str, dict[str, float], int]) -> dict[str, Any]:
    arm, physics, seed = job
    import numpy as np
    import torch
    from generality import _cartpole
    from several_envs import EndedReturns

    from sb3_qigmn import QIGMN
    from sb3_qigmn.episode_control import EpisodeControl
    from sb3_qigmn.evaluation import episodes_before_solve

    torch.set_num_threads(1)
    env = _cartpole(**physics)()  # the suite's maker: it recomputes CartPole's derived masses
    control: Any = "auto"
    if arm == "no_switch":
        control = EpisodeControl.default(THRESHOLD)
        control.unreached_episodes = None
    model = QIGMN(env, seed=seed, episode_control=control)
    recorder = EndedReturns(300)
    model.learn(200_000, callback=recorder)
    r = np.array(recorder.returns[:300])
    reached = np.flatnonzero(r >= THRESHOLD)
    return {
        "arm": arm,
        "seed": seed,
        "solved": episodes_before_solve(r, THRESHOLD),
        "first_475": int(reached[0]) if reached.size else None,
        "first100": round(float(r[:100].mean()), 1),
        "last100": round(float(r[-100:].mean()), 1),
        "switched": model.episode_control.freeze_threshold is None,
    }


def _physics(pairs: list[str]) -> dict[str, float]:
    out = {}
    for pair in pairs:
        name, value = pair.split("=")
        out[name] = float(value)
    return out


def main() -> None:
    from episodes_to_solve import parse_seeds

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--physics", nargs="+", default=["force_mag=4.0"])
    parser.add_argument("--seeds", nargs="+", default=["2892-2903"])
    parser.add_argument("--arms", nargs="+", default=["defaults", "no_switch"], choices=["defaults", "no_switch"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    physics = _physics(args.physics)
    jobs = [(arm, physics, seed) for arm in args.arms for seed in parse_seeds(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, jobs))
    for row in rows:
        print(json.dumps(row), flush=True)
    for arm in args.arms:
        mine = [r for r in rows if r["arm"] == arm]
        solved = [r for r in mine if r["solved"] is not None]
        print(
            f"{arm}: solved {len(solved)}/{len(mine)}, switched {sum(r['switched'] for r in mine)}, "
            f"first-100 {statistics.mean(r['first100'] for r in mine):.1f}, "
            f"last-100 {statistics.mean(r['last100'] for r in mine):.1f}"
        )


if __name__ == "__main__":
    main()
