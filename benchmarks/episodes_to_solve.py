"""Episodes to solve: Q-IGMN against SB3's DQN and PPO, same env ids, same seeds, one run.

Q-IGMN is configured by ``zoo_configs/qigmn.yml``; DQN and PPO by the tuned
hyperparameters shipped in the installed rl_zoo3 package (CartPole-v0 has no
zoo entry for them: their CartPole-v1 entry is used).  Every run is built by
rl_zoo3's ``ExperimentManager`` (its env wrappers, normalization, schedules)
and trained for its zoo ``n_timesteps``, stopping early once solved or after
``--max-episodes`` episodes.  Every training episode's return is recorded
(exploration included) and scored with Gym's episodes-before-solve
(``sb3_qigmn.evaluation.episodes_before_solve``); an unsolved run is censored
at the first window start it never reached (``episodes - 100 + 1``), never dropped.

    python benchmarks/episodes_to_solve.py --envs CartPole-v1 --algos qigmn dqn ppo --seeds 100-109 --workers 2
    python benchmarks/episodes_to_solve.py --report-only --tag main    # rebuild docs/ from saved runs

Per-run records go to ``benchmarks/results/<tag>.jsonl`` (one line per run, only what the report
needs); the report to ``docs/results.md`` and ``docs/img/``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
import uuid
from argparse import Namespace
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
WINDOW = 100
# No rl_zoo3 entry exists for these: borrow the entry of the same task's other version.
ZOO_FALLBACK = {"CartPole-v0": "CartPole-v1"}
# Issue 5's targets for Q-IGMN: (median episodes before solve, seeds solved within `WITHIN` episodes
# (None: no such target)).  On every env the median must also be at least `RATIO` times smaller than
# the better of DQN and PPO in the same report, and CartPole-v1 training at least `MIN_SPS` steps/s.
TARGETS: dict[str, tuple[float, float | None]] = {
    "CartPole-v1": (10, 0.9),
    "CartPole-v0": (5, None),
    "MountainCar-v0": (10, 0.9),
    "Acrobot-v1": (10, 0.9),
}
WITHIN, RATIO, MIN_SPS, SPS_ENV = 300, 10.0, 5000.0, "CartPole-v1"
# The project's own algorithms and their zoo configs; every other algo reads the installed rl_zoo3's.
ALGO_CONFIGS: dict[str, Path] = {
    "qigmn": ROOT / "zoo_configs" / "qigmn.yml",
    "igmn_planner": ROOT / "zoo_configs" / "igmn_planner.yml",
}
# Labels of the project's algorithms in the report (the planner is model-based, not the paper's Q-learning).
OURS = {"qigmn": "Q-IGMN", "igmn_planner": "IGMNPlanner (model-based)"}


def project_algo(env_id: str) -> str:
    """The project algorithm whose zoo config has an entry for ``env_id`` (qigmn when none has)."""
    import yaml

    for algo, path in ALGO_CONFIGS.items():
        if env_id in (yaml.safe_load(path.read_text()) or {}):
            return algo
    return "qigmn"


def parse_seeds(tokens: list[str]) -> list[int]:
    """``["100-104", "7"]`` -> ``[100, 101, 102, 103, 104, 7]``."""
    seeds: list[int] = []
    for token in tokens:
        if "-" in token:
            lo, hi = token.split("-")
            seeds.extend(range(int(lo), int(hi) + 1))
        else:
            seeds.append(int(token))
    return seeds


# ---------------------------------------------------------------------------
# One run
# ---------------------------------------------------------------------------
def _config_file(algo: str, env_id: str, workdir: Path, qigmn_config: Path) -> Path:
    """The zoo YAML to read for (algo, env): ours for the project's algorithms, the installed zoo's otherwise."""
    import yaml

    if algo == "qigmn":
        return qigmn_config
    if algo in ALGO_CONFIGS:
        return ALGO_CONFIGS[algo]
    import rl_zoo3

    zoo = yaml.safe_load((Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml").read_text())
    entry = zoo.get(env_id) or zoo.get(ZOO_FALLBACK.get(env_id, ""))
    if entry is None:
        raise KeyError(f"rl_zoo3 has no {algo} hyperparameters for {env_id}")
    path = workdir / f"{algo}.yml"
    path.write_text(yaml.safe_dump({env_id: entry}))
    return path


def run_one(
    algo: str,
    env_id: str,
    seed: int,
    max_episodes: int,
    stop_when_solved: bool,
    qigmn_config: str,
    hyperparams: dict[str, Any] | None = None,
    threshold: float | None = None,
    config_entry: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train one (algo, env, seed) through rl_zoo3's ExperimentManager and record its episodes.

    :param threshold: the solve threshold (default: Gym's for ``env_id``)
    :param config_entry: the zoo config entry to use instead of the algorithm's own for ``env_id``
    """
    import torch as th
    from rl_zoo3.exp_manager import ExperimentManager

    from sb3_qigmn.evaluation import SOLVE_THRESHOLDS, EpisodeRecorder, episodes_before_solve
    from sb3_qigmn.zoo import register

    th.set_num_threads(1)
    register()
    threshold = SOLVE_THRESHOLDS[env_id] if threshold is None else threshold
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        if config_entry is None:
            config = _config_file(algo, env_id, workdir, Path(qigmn_config))
        else:
            import yaml

            config = workdir / f"{algo}.yml"
            config.write_text(yaml.safe_dump({env_id: config_entry}))
        exp = ExperimentManager(
            Namespace(),
            algo,
            env_id,
            str(workdir / "logs"),
            eval_freq=-1,
            hyperparams=dict(hyperparams or {}),
            seed=seed,
            verbose=0,
            config=str(config),
            device="cpu",
            uuid_str=f"_{uuid.uuid4()}",
        )
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):  # the zoo prints its hyperparameters
            model, saved_hyperparams = exp.setup_experiment()
        recorder = EpisodeRecorder(max_episodes, threshold, WINDOW, stop_when_solved)
        model.learn(exp.n_timesteps, callback=recorder, log_interval=None)
        model.env.close()
    log = recorder.log
    solved_at = episodes_before_solve(log.returns, threshold, WINDOW)
    total_seconds = log.seconds[-1] if log.seconds else 0.0
    total_steps = int(model.num_timesteps)
    return {
        "algo": algo,
        "env": env_id,
        "seed": seed,
        "threshold": threshold,
        "budget_steps": int(exp.n_timesteps),
        "max_episodes": max_episodes,
        "episodes": len(log.returns),
        "solved_at": solved_at,
        "steps_to_solve": log.steps[solved_at - 1] if solved_at else (0 if solved_at == 0 else None),
        "seconds_to_solve": log.seconds[solved_at - 1] if solved_at else (0.0 if solved_at == 0 else None),
        "total_steps": total_steps,
        "total_seconds": total_seconds,
        "steps_per_second": total_steps / total_seconds if total_seconds > 0 else None,
        "hyperparams": {k: str(v) for k, v in saved_hyperparams.items()},
        **log.as_dict(),
    }


# What a record keeps: the report's inputs (the per-episode lengths, steps and seconds are reduced to
# the scalars derived from them when the run ends).
RECORD_KEYS = (
    "algo", "env", "seed", "threshold", "budget_steps", "max_episodes", "episodes", "solved_at", "steps_to_solve",
    "seconds_to_solve", "total_steps", "total_seconds", "steps_per_second", "hyperparams", "returns",
)  # fmt: skip


def record_key(run: dict[str, Any]) -> tuple[str, str, int]:
    return run["algo"], run["env"], int(run["seed"])


def load_records(path: Path) -> dict[tuple[str, str, int], dict[str, Any]]:
    """The records of a ``.jsonl`` file by (algo, env, seed); a later line replaces an earlier one."""
    if not path.exists():
        return {}
    runs = (json.loads(line) for line in path.read_text().splitlines() if line.strip())
    return {record_key(r): r for r in runs}


def save_records(path: Path, records: dict[tuple[str, str, int], dict[str, Any]]) -> None:
    """Rewrite ``path`` with one compact record per line, sorted by (algo, env, seed)."""
    lines = [json.dumps({k: records[key][k] for k in RECORD_KEYS}) for key in sorted(records)]
    path.write_text("\n".join(lines) + "\n")


# ---------------------------------------------------------------------------
# Aggregation and report
# ---------------------------------------------------------------------------
def censored_score(run: dict[str, Any]) -> float:
    """Episodes before solve; an unsolved run counts as the first window start it never reached."""
    if run["solved_at"] is not None:
        return float(run["solved_at"])
    return float(max(run["episodes"] - WINDOW + 1, 0))


def summarize(runs: list[dict[str, Any]], reps: int = 2000) -> dict[str, Any]:
    """Median, IQM with a 95% stratified-bootstrap CI (rliable), fraction solved, speed."""
    from rliable import library as rly
    from rliable import metrics

    runs = sorted(runs, key=lambda r: r["seed"])  # the bootstrap resamples by position: fix the order too
    scores = np.array([censored_score(r) for r in runs])
    solved = np.array([r["solved_at"] is not None for r in runs])
    # A fixed bootstrap, so that regenerating the report reproduces the CIs.  rliable's StratifiedBootstrap
    # draws its indices from numpy's *global* generator (its random_state argument is never used for them),
    # so seed that one here and give the caller's global state back afterwards.
    global_state = np.random.get_state()
    np.random.seed(0)
    try:
        point, ci = rly.get_interval_estimates(
            {"x": scores[:, None]}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps
        )
    finally:
        np.random.set_state(global_state)
    steps = [r["steps_to_solve"] for r in runs if r["steps_to_solve"] is not None]
    secs = [r["seconds_to_solve"] for r in runs if r["seconds_to_solve"] is not None]
    total_steps = sum(r["total_steps"] for r in runs)
    total_secs = sum(r["total_seconds"] for r in runs)
    return {
        "n": len(runs),
        "solved": int(solved.sum()),
        "median": float(np.median(scores)),
        "iqm": float(point["x"][0]),
        "iqm_ci": (float(ci["x"][0][0]), float(ci["x"][1][0])),
        "all_solved": bool(solved.all()),
        "median_steps": float(np.median(steps)) if steps and solved.all() else None,
        "median_seconds": float(np.median(secs)) if secs and solved.all() else None,
        "steps_per_second": total_steps / total_secs if total_secs > 0 else float("nan"),
        "seeds": sorted(r["seed"] for r in runs),
    }


def _running_mean_curves(runs: list[dict[str, Any]], length: int) -> np.ndarray:
    """(n_runs, length) 100-episode running mean of the training return; a run that
    stopped (solved) holds its last value."""
    curves = np.full((len(runs), length), np.nan)
    for i, run in enumerate(runs):
        r = np.asarray(run["returns"], dtype=float)
        if r.size == 0:
            continue
        csum = np.cumsum(np.r_[0.0, r])
        idx = np.arange(1, r.size + 1)
        mean = (csum[idx] - csum[np.maximum(idx - WINDOW, 0)]) / np.minimum(idx, WINDOW)
        n = min(length, r.size)
        curves[i, :n] = mean[:n]
        curves[i, n:] = mean[n - 1]
    return curves


def plot_env(env_id: str, by_algo: dict[str, list[dict[str, Any]]], img_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img_dir.mkdir(parents=True, exist_ok=True)
    length = max(len(r["returns"]) for runs in by_algo.values() for r in runs)
    threshold = next(iter(by_algo.values()))[0]["threshold"]
    fig, ax = plt.subplots(figsize=(7, 4))
    rng = np.random.default_rng(0)
    for algo, runs in sorted(by_algo.items()):
        curves = _running_mean_curves(runs, length)
        mean = np.nanmean(curves, axis=0)
        boot = np.nanmean(curves[rng.integers(len(runs), size=(1000, len(runs)))], axis=1)
        lo, hi = np.nanpercentile(boot, [2.5, 97.5], axis=0)
        x = np.arange(1, length + 1)
        ax.plot(x, mean, label=f"{algo} ({len(runs)} seeds)")
        ax.fill_between(x, lo, hi, alpha=0.2)
    ax.axhline(threshold, color="k", ls="--", lw=0.8, label=f"threshold {threshold:g}")
    ax.set(xlabel="training episode", ylabel="mean return of the last 100 episodes", title=env_id)
    ax.set_xscale("log")
    ax.legend(fontsize=8)
    curve_path = img_dir / f"curves_{env_id}.png"
    fig.tight_layout()
    fig.savefig(curve_path, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for algo, runs in sorted(by_algo.items()):
        solved = np.sort([r["solved_at"] for r in runs if r["solved_at"] is not None])
        taus = np.r_[0, solved, length]
        frac = np.r_[0, np.arange(1, solved.size + 1), solved.size] / len(runs)
        ax.step(taus, frac, where="post", label=algo)
    ax.set(xlabel="episodes before solve (tau)", ylabel="fraction of seeds solved by tau", title=env_id, ylim=(0, 1.05))
    ax.set_xscale("symlog")
    ax.set_xlim(0, length)
    ax.legend(fontsize=8)
    profile_path = img_dir / f"profile_{env_id}.png"
    fig.tight_layout()
    fig.savefig(profile_path, dpi=110)
    plt.close(fig)
    return [curve_path.name, profile_path.name]


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import gymnasium
    import stable_baselines3
    import torch

    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, torch {torch.__version__}, "
        f"stable-baselines3 {stable_baselines3.__version__}, gymnasium {gymnasium.__version__}, numpy {np.__version__}"
    )


def _ratio_cell(qigmn: dict[str, Any], best: dict[str, Any] | None) -> tuple[str, bool]:
    """Best baseline median over Q-IGMN's median, marked as a bound when either side is censored.

    A censored median is a lower bound: censored Q-IGMN makes the ratio an upper bound (``<``), a
    censored baseline a lower bound (``>``); with both censored nothing can be said.  Only an
    uncensored Q-IGMN median can show the target met.
    """
    if best is None:
        return "-", False
    q, b = max(qigmn["median"], 1.0), best["median"]  # an episode-0 solve counts as 1 (no division by 0)
    if not qigmn["all_solved"] and not best["all_solved"]:
        return "? (both censored)", False
    ratio = b / q
    if not qigmn["all_solved"]:
        return f"<{ratio:.1f}x", False
    mark = "" if best["all_solved"] else ">"
    return f"{mark}{ratio:.1f}x", ratio >= RATIO


def _verdict(ok: bool) -> str:
    return "met" if ok else "not met"


def target_lines(
    by_env: dict[str, dict[str, list[dict[str, Any]]]], summaries: dict[tuple[str, str], dict[str, Any]]
) -> list[str]:
    """Markdown table of issue 5's Q-IGMN targets against the measured rows (empty without Q-IGMN runs).

    ``summaries`` maps (env, algo) to :func:`summarize` of ``by_env[env][algo]`` (the report's table
    already computed them: the bootstrap is not run twice).
    """
    rows = []
    for env_id in sorted(by_env):
        ours = next((a for a in OURS if a in by_env[env_id]), None)
        if env_id not in TARGETS or ours is None:
            continue
        median_target, fraction_target = TARGETS[env_id]
        group = by_env[env_id][ours]
        q = summaries[env_id, ours]
        median_ok = q["all_solved"] and q["median"] <= median_target
        cells = [
            f"{'' if q['all_solved'] else '>'}{format_median(q['median'])} (target <= {median_target:g}): "
            + _verdict(median_ok)
        ]
        if fraction_target is not None:
            within = sum(r["solved_at"] is not None and r["solved_at"] <= WITHIN for r in group)
            ok = within >= fraction_target * len(group)
            cells.append(f"{within}/{len(group)} (target >= {fraction_target * len(group):g}): " + _verdict(ok))
        else:
            cells.append("-")
        baselines = {a: summaries[env_id, a] for a in ("dqn", "ppo") if a in by_env[env_id]}
        # The better baseline: more seeds solved, then the smaller median.
        best_algo = min(baselines, key=lambda a: (-baselines[a]["solved"], baselines[a]["median"]), default=None)
        ratio, ratio_ok = _ratio_cell(q, baselines.get(best_algo) if best_algo else None)
        cells.append(f"{best_algo or '-'}: {ratio} (target >= {RATIO:g}x): " + _verdict(ratio_ok))
        if env_id == SPS_ENV:
            sps = q["steps_per_second"]
            cells.append(f"{sps:,.0f} (target >= {MIN_SPS:,.0f}): " + _verdict(sps >= MIN_SPS))
        else:
            cells.append("-")
        rows.append(f"| {env_id} | {ours} | " + " | ".join(cells) + " |")
    if not rows:
        return []
    return [
        "",
        "## Issue 5's targets for Q-IGMN",
        "",
        f"Computed from the rows above. Solved within {WITHIN}: episodes before solve <= {WITHIN}. Ratio: the",
        "better baseline's median (more seeds solved, then smaller median) over Q-IGMN's; `<` / `>` mark bounds",
        "from censored medians. Steps/s as in the table. What was tried for each",
        "target not met: [research/tuning.md](research/tuning.md).",
        "",
        f"| env | algo | median | solved within {WITHIN} | vs better of DQN/PPO | steps/s |",
        "|---|---|---|---|---|---|",
        *rows,
    ]


def _fmt(x: float | None, digits: int = 0) -> str:
    return "-" if x is None else f"{x:,.{digits}f}"


def format_median(x: float) -> str:
    """A median of episodes: whole, or .5 when it falls between two seeds (``:.0f`` would round 52.5 to 52)."""
    return f"{x:.0f}" if float(x).is_integer() else f"{x:.1f}"


def write_report(runs: list[dict[str, Any]], command: str, out: Path, img_dir: Path) -> str:
    """Markdown table (and plots) of every (env, algo)."""
    by_env: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for run in runs:
        by_env.setdefault(run["env"], {}).setdefault(run["algo"], []).append(run)
    lines = [
        "# Episodes to solve: Q-IGMN vs DQN vs PPO",
        "",
        "Generated by `benchmarks/episodes_to_solve.py`; do not edit by hand. Command:",
        "",
        f"    {command}",
        "",
        f"Machine: {machine_description()}.",
        "",
        "Score: Gym's episodes-before-solve (index of the first episode of the first 100-episode window whose",
        "mean training return reaches the threshold; every training episode counts, exploration included).",
        "Unsolved runs are censored at the first window start they never reached and are included in the",
        "median and IQM (a `>` marks a statistic that includes censored runs). IQM with a 95% stratified-",
        "bootstrap CI (rliable). Steps and seconds to solve are medians of the training done before the solving",
        "window, shown only when every seed solved. Steps/s: total training steps over total training seconds.",
        "Budgets: each algorithm's zoo `n_timesteps`, and at most `max_episodes` episodes. A censored statistic",
        "is only a lower bound set by the run's budget (a budget of short episodes allows more of them), so",
        "compare algorithms on the solved fraction and on uncensored medians, not on two censored values.",
        "rl_zoo3 has no DQN or PPO entry for "
        + ", ".join(f"{k} (their {v} entry is used)" for k, v in ZOO_FALLBACK.items())
        + ". Steps/s depend on how many runs shared the machine's cores at once (`--workers` in the command).",
        "",
        "| env (threshold) | algo | solved | median | IQM [95% CI] | steps to solve | seconds to solve | steps/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    images: list[str] = []
    summaries: dict[tuple[str, str], dict[str, Any]] = {}
    for env_id in sorted(by_env):
        for algo in sorted(by_env[env_id]):
            group = by_env[env_id][algo]
            s = summaries[env_id, algo] = summarize(group)
            mark = "" if s["all_solved"] else ">"
            lo, hi = s["iqm_ci"]
            lines.append(
                f"| {env_id} ({group[0]['threshold']:g}) | {algo} | {s['solved']}/{s['n']} "
                f"| {mark}{format_median(s['median'])} "
                f"| {mark}{s['iqm']:.1f} [{lo:.1f}, {hi:.1f}] | {_fmt(s['median_steps'])} "
                f"| {_fmt(s['median_seconds'], 1)} | {s['steps_per_second']:,.0f} |"
            )
        images += plot_env(env_id, by_env[env_id], img_dir)
    planned = sorted(env_id for env_id, algos in by_env.items() if "igmn_planner" in algos)
    if planned:
        # The table must not pass a model-based result off as Q-learning (docs/design.md).
        lines += [
            "",
            f"The igmn_planner rows ({', '.join(planned)}) are model-based: IGMN models of the dynamics, planned by",
            "value iteration on a grid with R-max exploration (docs/qigmn.md), not the paper's Q-learning.",
        ]
    lines += target_lines(by_env, summaries)
    lines += ["", "Budgets and seeds per row:", ""]
    for env_id in sorted(by_env):
        for algo in sorted(by_env[env_id]):
            group = by_env[env_id][algo]
            seeds = sorted(r["seed"] for r in group)
            budget = f"budget {group[0]['budget_steps']:,} steps / {group[0]['max_episodes']} episodes"
            by_seed = sorted(group, key=lambda r: r["seed"])
            episodes = ", ".join(str(r["episodes"]) for r in by_seed)
            rates = ", ".join(
                _fmt(r["total_steps"] / r["total_seconds"] if r["total_seconds"] else None) for r in by_seed
            )
            lines.append(
                f"- {env_id} / {algo}: seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}), {budget}; "
                f"episodes run: {episodes}; steps/s: {rates}"
            )
    lines += ["", "## Plots", ""]
    rel = os.path.relpath(img_dir, out.parent)
    lines += [f"![{name}]({rel}/{name})" for name in images]
    text = "\n".join(lines) + "\n"
    out.write_text(text)
    return text


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "CartPole-v0", "MountainCar-v0", "Acrobot-v1"])
    parser.add_argument(
        "--algos", nargs="+", default=["qigmn", "dqn", "ppo"], help="qigmn, igmn_planner, or any zoo algorithm"
    )
    parser.add_argument("--seeds", nargs="+", default=["100-109"], help="e.g. 100-109 or 1 2 3")
    parser.add_argument(
        "--env-seeds", nargs="+", default=[], metavar="ENV=SEEDS", help="per-env seeds, e.g. Acrobot-v1=100-104"
    )
    parser.add_argument("--max-episodes", type=int, default=1000)
    parser.add_argument("--no-stop-when-solved", action="store_true", help="train to the budget even once solved")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes, one per (algo, env, seed)")
    parser.add_argument("--tag", default="main", help="records go to benchmarks/results/<tag>.jsonl")
    parser.add_argument("--config", default=str(ROOT / "zoo_configs" / "qigmn.yml"), help="Q-IGMN zoo config")
    parser.add_argument("--report", default=str(ROOT / "docs" / "results.md"))
    parser.add_argument("--force", action="store_true", help="rerun runs whose record exists")
    parser.add_argument("--report-only", action="store_true", help="only rebuild the report from saved runs")
    args = parser.parse_args()

    out_path = ROOT / "benchmarks" / "results" / f"{args.tag}.jsonl"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    records = load_records(out_path)
    env_seeds = {e: parse_seeds([s]) for e, s in (item.split("=") for item in args.env_seeds)}
    jobs: list[dict[str, Any]] = []
    for env_id in args.envs:
        for algo in args.algos:
            for seed in env_seeds.get(env_id, parse_seeds(args.seeds)):
                if args.report_only or ((algo, env_id, seed) in records and not args.force):
                    continue
                job = {
                    "algo": algo,
                    "env_id": env_id,
                    "seed": seed,
                    "max_episodes": args.max_episodes,
                    "stop_when_solved": not args.no_stop_when_solved,
                    "qigmn_config": args.config,
                }
                jobs.append(job)
    start = time.time()
    if jobs:
        print(f"{len(jobs)} runs, {args.workers} worker(s)", flush=True)
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = {pool.submit(run_one, **job): job for job in jobs}
            for done, future in enumerate(as_completed(futures), 1):
                job = futures[future]
                try:
                    r = future.result()
                except Exception as exc:  # report, keep the other runs going
                    print(
                        f"[{done}/{len(jobs)}] {job['algo']} {job['env_id']} seed {job['seed']}: FAILED {exc!r}",
                        flush=True,
                    )
                    continue
                records[record_key(r)] = r
                save_records(out_path, records)  # after every run: a stopped benchmark keeps what it finished
                status = f"solved at {r['solved_at']}" if r["solved_at"] is not None else "not solved"
                print(
                    f"[{done}/{len(jobs)}] {r['algo']:>5} {r['env']:<15} seed {r['seed']:>4}: {status:<16} "
                    f"{r['episodes']:>5} episodes {r['total_steps']:>7} steps {r['total_seconds']:7.1f} s "
                    f"({time.time() - start:.0f} s elapsed)",
                    flush=True,
                )
    wanted = {(a, e) for a in args.algos for e in args.envs}
    runs = list(records.values())
    runs = [r for r in runs if (r["algo"], r["env"]) in wanted]
    if not runs:
        sys.exit("no runs recorded")
    command = "python " + " ".join([os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]])
    report = Path(args.report)
    text = write_report(runs, command, report, report.parent / "img")
    print(text)


if __name__ == "__main__":
    main()
