"""The main job: train Q-IGMN with the zoo config through the zoo launcher, then print the result.

python -m sb3_qigmn                       # CartPole-v1, seed 0, logs in ./logs
python -m sb3_qigmn --env Acrobot-v1 --seed 3
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def _latest_run(log_folder: Path, env_id: str) -> Path:
    runs = sorted(log_folder.glob(f"qigmn/{env_id}_*"), key=lambda p: int(p.name.rsplit("_", 1)[1]))
    if not runs:
        raise SystemExit(f"no run of qigmn on {env_id} in {log_folder}")
    return runs[-1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("-f", "--log-folder", default="logs")
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1, help="override the config's n_timesteps")
    parser.add_argument("--eval-episodes", type=int, default=20)
    args = parser.parse_args()

    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import load_results

    from sb3_qigmn.evaluation import SOLVE_THRESHOLDS, episodes_before_solve
    from sb3_qigmn.qigmn import QIGMN
    from sb3_qigmn.zoo import main as zoo_main

    zoo_main(
        [
            "train",
            "--algo",
            "qigmn",
            "--env",
            args.env,
            "--seed",
            str(args.seed),
            "-f",
            args.log_folder,
            "--eval-freq",
            "-1",
            "-n",
            str(args.n_timesteps),
            "--verbose",
            "0",
        ]
    )
    run = _latest_run(Path(args.log_folder), args.env)
    returns = load_results(str(run))["r"].to_numpy()
    threshold = SOLVE_THRESHOLDS.get(args.env)
    model = QIGMN.load(run / f"{args.env}.zip")
    env = make_vec_env(args.env, n_envs=1, seed=args.seed + 10_000)
    mean, std = evaluate_policy(model, env, n_eval_episodes=args.eval_episodes, deterministic=True)
    print(f"\nQ-IGMN on {args.env} (seed {args.seed}), model saved in {run}")
    print(
        f"  training: {len(returns)} episodes, {model.num_timesteps} steps, {model.n_components_} Gaussian components"
    )
    if threshold is not None:
        solved = episodes_before_solve(returns, threshold)
        status = f"{solved}" if solved is not None else f"not solved within {len(returns)} episodes"
        print(f"  episodes before solve (Gym's 100-episode window >= {threshold:g}): {status}")
    print(f"  mean training return of the last 100 episodes: {np.mean(returns[-100:]):.1f}")
    print(f"  greedy evaluation over {args.eval_episodes} episodes: {mean:.1f} +/- {std:.1f}")


if __name__ == "__main__":
    main()
