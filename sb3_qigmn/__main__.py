"""The main job: train a project algorithm with its packaged zoo config via the zoo launcher, then print the result.

python -m sb3_qigmn                       # CartPole-v1 with qigmn, seed 0, logs in ./logs
python -m sb3_qigmn --env Acrobot-v1 --seed 3
python -m sb3_qigmn --env MountainCar-v0  # igmn_planner: the env's entry is in igmn_planner.yml
"""

from __future__ import annotations

import argparse
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_qigmn.zoo import DEFAULT_CONFIGS, config_envs

#: Name of each project algorithm in the printout.
_DISPLAY_NAMES = {"qigmn": "Q-IGMN", "igmn_planner": "IGMN planner"}

_EPILOG = """\
what it prints:
  before training, one line: the algorithm, env, seed, config file and number of timesteps; then the
  zoo's own lines (the hyperparameters it read, the log path) and SB3's progress bar (--no-progress
  turns it off); after training, a line saying it is evaluating; then the result: the run folder
  (<log-folder>/<algo>/<env>_<n>), the training episodes and steps, the Gaussian components, the
  episodes before solve (Gym's 100-episode criterion, for the envs with a solve threshold), the mean
  training return of the last 100 episodes, and the greedy evaluation's mean +/- std.

packaged configs (the algorithm is the one whose config has an entry for --env):
"""


def select_algo(
    env_id: str, configs: Mapping[str, Path | str] | None = None, algo: str | None = None
) -> tuple[str, Path]:
    """The project algorithm for ``env_id`` and its config: the one whose config has an entry for it.

    ``configs`` maps each algorithm to its config file (default: the packaged ``DEFAULT_CONFIGS``); a
    missing file has no entries. ``algo`` forces the algorithm, whose config must still have the env.
    ValueError, naming the envs available, for an env in no config (or not in the forced one's), and
    naming the algorithms for an env in several configs without ``algo``.
    """
    configs = {name: Path(path) for name, path in (DEFAULT_CONFIGS if configs is None else configs).items()}
    if algo is not None and algo not in configs:
        raise ValueError(f"unknown algorithm {algo!r}; use one of {', '.join(configs)}")
    envs = {name: config_envs(path) for name, path in configs.items()}
    if algo is not None:
        if not configs[algo].is_file():
            raise ValueError(f"the config of {algo}, {configs[algo]}, is not found")
        if env_id not in envs[algo]:
            available = ", ".join(envs[algo]) or "none"
            raise ValueError(f"{configs[algo]} has no entry for {env_id!r}; envs available for {algo}: {available}")
        return algo, configs[algo]
    matches = [name for name, ids in envs.items() if env_id in ids]
    if not matches:
        available = "; ".join(f"{name}: {', '.join(ids) or 'none'}" for name, ids in envs.items())
        raise ValueError(f"no packaged config has an entry for {env_id!r}; envs available: {available}")
    if len(matches) > 1:
        raise ValueError(f"{env_id!r} has an entry in the configs of {' and '.join(matches)}: choose one with --algo")
    return matches[0], configs[matches[0]]


def _config_entry(config: Path, env_id: str) -> dict[str, Any]:
    """The env's entry of a zoo config, read as the zoo reads it."""
    import yaml

    return yaml.load(config.read_text(), Loader=yaml.UnsafeLoader)[env_id]


def _algo_class(algo: str) -> type:
    if algo == "igmn_planner":
        from sb3_qigmn.planner import IGMNPlanner

        return IGMNPlanner
    from sb3_qigmn.qigmn import QIGMN

    return QIGMN


def _latest_run(log_folder: Path, algo: str, env_id: str) -> Path:
    runs = sorted(log_folder.glob(f"{algo}/{env_id}_*"), key=lambda p: int(p.name.rsplit("_", 1)[1]))
    if not runs:
        raise SystemExit(f"no run of {algo} on {env_id} in {log_folder}")
    return runs[-1]


def build_parser() -> argparse.ArgumentParser:
    """The main job's command line: every flag has a help string."""
    configs = "\n".join(
        f"  {algo:<14}{path.parent.parent.name}/{path.parent.name}/{path.name}: "
        + (", ".join(config_envs(path)) or "not found")
        for algo, path in DEFAULT_CONFIGS.items()
    )
    parser = argparse.ArgumentParser(
        prog="python -m sb3_qigmn",
        description=textwrap.fill(
            "The main job: train a project algorithm on --env with its packaged zoo config, through the zoo "
            "launcher (python -m sb3_qigmn.zoo train), then evaluate the greedy policy and print the result.",
            100,
        ),
        epilog=_EPILOG + configs,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--env",
        default="CartPole-v1",
        help="Gymnasium env id with an entry in a packaged config (default: %(default)s)",
    )
    parser.add_argument(
        "--algo",
        choices=list(DEFAULT_CONFIGS),
        default=None,
        help="project algorithm to train (default: the one whose packaged config has an entry for --env)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the training; the evaluation env gets seed + 10000 (default: 0)"
    )
    parser.add_argument(
        "-f",
        "--log-folder",
        default="logs",
        help="folder the zoo saves the run in, as LOG_FOLDER/<algo>/<env>_<n> (default: %(default)s)",
    )
    parser.add_argument(
        "-n",
        "--n-timesteps",
        type=int,
        default=-1,
        help="training timesteps, overriding the config entry's n_timesteps (default: -1, the config's)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=20,
        help="episodes of the greedy evaluation after training (default: %(default)s)",
    )
    parser.add_argument(
        "--no-progress", action="store_true", help="do not show SB3's progress bar during training (shown by default)"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        algo, config = select_algo(args.env, algo=args.algo)
    except ValueError as error:
        parser.error(str(error))
    n_timesteps = (
        args.n_timesteps if args.n_timesteps > 0 else int(float(_config_entry(config, args.env)["n_timesteps"]))
    )
    source = "-n" if args.n_timesteps > 0 else "the config's n_timesteps"

    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import load_results

    from sb3_qigmn.evaluation import SOLVE_THRESHOLDS, episodes_before_solve
    from sb3_qigmn.zoo import main as zoo_main

    print(
        f"Training {algo} on {args.env} (seed {args.seed}) with {config} for {n_timesteps:,} timesteps ({source}), "
        f"logs in {args.log_folder}/{algo}/",
        flush=True,
    )
    zoo_args = ["train", "--algo", algo, "--env", args.env, "--seed", str(args.seed), "-conf", str(config)]
    zoo_args += ["-f", args.log_folder, "--eval-freq", "-1", "-n", str(args.n_timesteps), "--verbose", "0"]
    if not args.no_progress:
        zoo_args.append("--progress")
    zoo_main(zoo_args)
    run = _latest_run(Path(args.log_folder), algo, args.env)
    print(
        f"Evaluating the greedy policy over {args.eval_episodes} episodes (env seed {args.seed + 10_000})", flush=True
    )
    returns = load_results(str(run))["r"].to_numpy()
    threshold = SOLVE_THRESHOLDS.get(args.env)
    model = _algo_class(algo).load(run / f"{args.env}.zip")
    env = make_vec_env(args.env, n_envs=1, seed=args.seed + 10_000)
    mean, std = evaluate_policy(model, env, n_eval_episodes=args.eval_episodes, deterministic=True)
    print(f"\n{_DISPLAY_NAMES[algo]} on {args.env} (seed {args.seed}), model saved in {run}")
    print(f"  training: {len(returns)} episodes, {model.num_timesteps} steps, {_components(model)}")
    if threshold is not None:
        solved = episodes_before_solve(returns, threshold)
        status = f"{solved}" if solved is not None else f"not solved within {len(returns)} episodes"
        print(f"  episodes before solve (Gym's 100-episode window >= {threshold:g}): {status}")
    print(f"  mean training return of the last 100 episodes: {np.mean(returns[-100:]):.1f}")
    print(f"  greedy evaluation over {args.eval_episodes} episodes: {mean:.1f} +/- {std:.1f}")


def _components(model: object) -> str:
    """The model's Gaussian components, and why there are none when that is so."""
    n = int(getattr(model, "n_components_", 0))
    if n:
        return f"{n} Gaussian component{'s' if n != 1 else ''}"
    # With episode control a model can hold without learning anything: the Acrobot-v1 entry drops the
    # episodes of restarted models, and a restart builds a new, empty model. It then acts on its prior.
    return "0 Gaussian components (this model has learned no transition: it acts on its prior alone)"


if __name__ == "__main__":
    main()
