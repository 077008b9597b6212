"""Which parts of Q-IGMN carry the result: one change at a time from the zoo config, many seeds.

Each variant is ``zoo_configs/qigmn.yml``'s entry for the env with one
hyperparameter changed, trained through rl_zoo3's ExperimentManager exactly as
in ``benchmarks/episodes_to_solve.py`` (same recorder, same censoring) on seeds
disjoint from the tuning and the reporting seeds (default 200-209).

    python benchmarks/ablations.py --envs CartPole-v1 Acrobot-v1 MountainCar-v0 --seeds 200-209 \\
        --max-episodes 200 --workers 2
    python benchmarks/ablations.py --report-only

Writes ``docs/ablations.md``; per-run records go to ``benchmarks/results/ablations/``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from episodes_to_solve import (  # noqa: E402
    ROOT,
    WINDOW,
    censored_score,
    format_median,
    machine_description,
    parse_seeds,
    run_one,
)

# name -> (what it tests, hyperparameter overrides; igmn_kwargs entries are merged into the config's)
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "config": ("the zoo config as is", {}),
    "lifo": ("single pass newest-first (the paper's LIFO)", {"replay_order": "lifo"}),
    "fifo": ("single pass oldest-first", {"replay_order": "fifo"}),
    "random": ("single pass in random order", {"replay_order": "random"}),
    "no-alpha": ("no separate rate for the Q dims (p/sp everywhere)", {"separate_q_rate": False}),
    "alpha": ("the separate rate alpha = 0.5 for the Q dims (paper)", {"separate_q_rate": True, "learning_rate": 0.5}),
    # separate_q_rate on, or a config without it (both CartPoles) would not use the schedule at all.
    "alpha-schedule": (
        "alpha annealed linearly to 0 (zoo 'lin_' schedule)",
        {"separate_q_rate": True, "learning_rate": "lin_{lr}"},
    ),
    # No freeze means nothing to unfreeze or to count restarts by (QIGMN refuses both without a freeze).
    "no-freeze": (
        "no freeze-on-threshold",
        {"freeze_threshold": None, "unfreeze_threshold": None, "unfreeze_margin": None, "restart_episodes": None},
    ),
    "no-unfreeze": (
        "a freeze is final (paper): no unfreeze_threshold or unfreeze_margin",
        {"unfreeze_threshold": None, "unfreeze_margin": None},
    ),
    "no-restart": ("no restart of the estimator after episodes unfrozen", {"restart_episodes": None}),
    "novelty-all": ("novelty test on all observed dims (paper)", {"novelty": "all"}),
    "posterior-all": ("update posteriors from all observed dims (paper)", {"posterior": "all"}),
    "missing-keep": (
        "missing Q entries untouched (paper's null rule)",
        {"igmn_kwargs": {"missing_covariance": "keep"}},
    ),
    "missing-mean": (
        "missing Q entries filled with the component mean",
        {"igmn_kwargs": {"missing_covariance": "mean"}},
    ),
    "missing-impute": (
        "missing Q entries imputed by online EM (conditional mean and covariance)",
        {"igmn_kwargs": {"missing_covariance": "impute"}},
    ),
    "rate-per-dim": (
        "covariance scaled per dim (geometric cross terms)",
        {"igmn_kwargs": {"covariance_rate": "per_dim"}},
    ),
    "rate-max": ("covariance at the largest rate", {"igmn_kwargs": {"covariance_rate": "max"}}),
    "exact-cov": (
        "exact weighted covariance instead of the IGMN recursion",
        {"igmn_kwargs": {"covariance_update": "exact"}},
    ),
    "pd-0.5": ("PD rule: min_shrink 0.5 instead of 0.1", {"igmn_kwargs": {"min_shrink": 0.5}}),
    "delta-x0.5": ("sigma_ini rule: half the component size", {"delta": "x0.5"}),
    "delta-x2": ("sigma_ini rule: twice the component size", {"delta": "x2"}),
    "not-optimistic": ("initial Q at the pessimistic end of q_clip", {"q_init": "low"}),
    "no-q-clip": ("no clipping of the Q-learning targets", {"q_clip": None}),
    # Levers beyond the paper that issue 5 names, measured against the config (neither is adopted).
    "thompson": ("Thompson sampling from the recalled Q Gaussian", {"exploration": "thompson"}),
    "thompson-0.1": (
        "Thompson sampling at temperature 0.1",
        {"exploration": "thompson", "thompson_scale": 0.1},
    ),
    "background": (
        "background pseudo-component: optimism fading with visits",
        {"igmn_kwargs": {"background_weight": 1.0}},
    ),
    "merge": (
        "merge overlapping components after every stack",
        {"igmn_kwargs": {"merge_threshold": 1.0}},
    ),
    # The config's single Gaussian (Q linear in the state per action, the paper's one-component case).
    "many-components": ("no cap on the number of components (the config has one)", {"max_components": None}),
    # prior_features goes with the prior: QIGMN refuses dims to read when there is no prior.
    "no-prior": ("no randomized prior function (prior_scale 0)", {"prior_scale": 0.0, "prior_features": None}),
    # The Acrobot config's two levers beyond the paper (docs/tuning.md, sixteenth sweep).
    "prior-all-dims": ("the prior reads every observation dim (no prior_features)", {"prior_features": None}),
    "restart-learns": (
        "a new model learns the old one's last episode (restart_learns_episode on)",
        {"restart_learns_episode": True},
    ),
    # The CartPole configs' tries (docs/tuning.md, thirteenth sweep): each new model judged on one episode.
    "no-learning": (
        "learning off (alpha 0 on the Q dims): the prior's random policies alone",
        {"separate_q_rate": True, "learning_rate": 0.0},
    ),
    "two-episode-tries": (
        "restart and freeze judged on 2 episodes (restart_episodes, freeze_window 2)",
        {"restart_episodes": 2, "freeze_window": 2},
    ),
    "epsilon": (
        "epsilon-greedy from 0.1 to 0 over the first 10% of training",
        {"exploration_initial_eps": 0.1, "exploration_final_eps": 0.0, "exploration_fraction": 0.1},
    ),
}


# A config entry with planner_kwargs (MountainCar-v0) is model-based: the Q-learning variants above do not
# apply (QIGMN refuses most of them beside a planner), so its parts are ablated by these instead.
PLANNER_VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "config": ("the zoo config as is", {}),
    "plan-cells-8": (
        "8 bins per dim for the visit counts and rewards (the config has 6)",
        {"planner_kwargs": {"cells": 8}},
    ),
    "plan-no-lookahead": (
        "act on the grid's Q interpolated at the state, not one model step from it",
        {"planner_kwargs": {"lookahead": False}},
    ),
    "plan-gamma-0.99": ("gamma 0.99 (warm-started plans) instead of 1", {"gamma": 0.99}),
    "plan-no-rmax": (
        "no R-max: an untried pair is worth -300, a failed horizon, instead of 0",
        {"planner_kwargs": {"optimistic_value": -300.0}},
    ),
    "plan-delta-x2": ("dynamics components twice as wide (delta 0.1)", {"planner_kwargs": {"delta": 0.1}}),
    "plan-grid-41": ("a 41 x 41 value grid instead of 81 x 81", {"planner_kwargs": {"grid_size": 41}}),
}


def variants_for(env_id: str, config: dict[str, Any]) -> dict[str, tuple[str, dict[str, Any]]]:
    """The variant table that applies to the env's config entry: the planner's, or the Q-learning one."""
    return PLANNER_VARIANTS if "planner_kwargs" in config[env_id] else VARIANTS


def variant_hyperparams(env_id: str, name: str, config: dict[str, Any]) -> dict[str, Any]:
    """Overrides for the zoo's ``hyperparams`` (applied on top of the config entry)."""
    base = config[env_id]
    _, change = variants_for(env_id, config)[name]
    out: dict[str, Any] = {}
    for key, value in change.items():
        if key in ("igmn_kwargs", "planner_kwargs"):
            out[key] = {**base.get(key, {}), **value}
        elif key == "learning_rate" and isinstance(value, str):
            out[key] = value.format(lr=base.get("learning_rate", 0.5))  # 0.5: QIGMN's default rate
        elif key == "delta" and isinstance(value, str):
            out[key] = base.get("delta", 0.5) * float(value[1:])
        elif key == "q_init" and value == "low":
            out[key] = base["q_clip"][0] if base.get("q_clip") else base.get("q_init", 0.0) - 100.0
        else:
            out[key] = value
    return out


def _qigmn_defaults() -> dict[str, Any]:
    """QIGMN's keyword defaults: what a key the config entry leaves out is set to."""
    import inspect

    from sb3_qigmn import QIGMN

    return {k: p.default for k, p in inspect.signature(QIGMN.__init__).parameters.items() if p.default is not p.empty}


def is_noop(env_id: str, name: str, config: dict[str, Any]) -> bool:
    """True when the variant changes nothing in this config entry (e.g. "random" when the config replays randomly).

    A key the entry leaves out counts as QIGMN's default, so a variant that sets the default is a no-op too.
    """
    base, defaults = config[env_id], _qigmn_defaults()
    overrides = variant_hyperparams(env_id, name, config)
    return name != "config" and all(base.get(k, defaults.get(k)) == v for k, v in overrides.items())


def config_digest(env_id: str, name: str, config: dict[str, Any]) -> str:
    """Fingerprint of the config entry plus the variant's overrides: a record made with another config is stale."""
    payload = json.dumps([config[env_id], variant_hyperparams(env_id, name, config)], sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _run(job: dict[str, Any], path: Path) -> dict[str, Any]:
    name, digest = job.pop("variant"), job.pop("config_digest")
    result = run_one(**job)
    result["variant"], result["config_digest"] = name, digest
    path.write_text(json.dumps(result))
    return result


def write_report(
    runs: list[dict[str, Any]],
    command: str,
    out: Path,
    config: dict[str, Any],
    same_as_config: dict[str, list[str]] | None = None,
) -> str:
    from episodes_to_solve import summarize

    same_as_config = same_as_config or {}

    lines = [
        "# Ablations of Q-IGMN",
        "",
        "Generated by `benchmarks/ablations.py`; do not edit by hand. Command:",
        "",
        f"    {command}",
        "",
        f"Machine: {machine_description()}.",
        "",
        "Each row changes one thing in `zoo_configs/qigmn.yml`'s entry and trains through rl_zoo3 as in",
        "`docs/results.md`: episodes before solve (Gym's 100-episode window; unsolved runs censored at the",
        "first window start they never reached, `>` marks a statistic that includes them), IQM with a 95%",
        "stratified-bootstrap CI (rliable), mean training return of the first and of the last 100 episodes.",
        "A row marked `= config` is a variant the config already uses (its runs are the config row's).",
        "An env whose entry sets `planner_kwargs` (model-based, docs/design.md) gets the planner's variants.",
        "",
    ]
    for env_id in sorted({r["env"] for r in runs}):
        group = [r for r in runs if r["env"] == env_id]
        seeds = sorted({r["seed"] for r in group})
        lines += [
            f"## {env_id} (threshold {group[0]['threshold']:g}; seeds {seeds[0]}-{seeds[-1]}, "
            f"at most {group[0]['max_episodes']} episodes)",
            "",
            "| variant | change | solved | median | IQM [95% CI] | first 100 | last 100 | steps/s |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name, (what, _) in variants_for(env_id, config).items():
            v = [r for r in group if r["variant"] == name]
            if name in same_as_config.get(env_id, ()):
                lines.append(f"| {name} | {what} | = config | | | | | |")
                continue
            if not v:
                continue
            s = summarize(v)
            mark = "" if s["all_solved"] else ">"
            first = np.mean([np.mean(r["returns"][:WINDOW]) for r in v])
            last = np.mean([np.mean(r["returns"][-WINDOW:]) for r in v])
            lo, hi = s["iqm_ci"]
            lines.append(
                f"| {name} | {what} | {s['solved']}/{s['n']} | {mark}{format_median(s['median'])} "
                f"| {mark}{s['iqm']:.1f} "
                f"[{lo:.1f}, {hi:.1f}] | {first:.1f} | {last:.1f} | {s['steps_per_second']:,.0f} |"
            )
        lines.append("")
    text = "\n".join(lines)
    out.write_text(text)
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1"])
    every = list(dict.fromkeys([*VARIANTS, *PLANNER_VARIANTS]))
    parser.add_argument(
        "--variants", nargs="+", default=every, choices=every, help="each env runs those that apply to its entry"
    )
    parser.add_argument("--seeds", nargs="+", default=["200-209"])
    parser.add_argument("--max-episodes", type=int, default=300)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--config", default=str(ROOT / "zoo_configs" / "qigmn.yml"))
    parser.add_argument("--report", default=str(ROOT / "docs" / "ablations.md"))
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()

    config = yaml.safe_load(Path(args.config).read_text())
    out_dir = ROOT / "benchmarks" / "results" / "ablations"
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    applicable = {e: [n for n in args.variants if n in variants_for(e, config)] for e in args.envs}
    digests = {(e, n): config_digest(e, n, config) for e in args.envs for n in applicable[e]}
    same_as_config = {e: [n for n in applicable[e] if is_noop(e, n, config)] for e in args.envs}
    for env_id in args.envs:
        for name in applicable[env_id]:
            if name in same_as_config[env_id]:
                continue
            for seed in parse_seeds(args.seeds):
                path = out_dir / f"{name}_{env_id}_{seed}.json"
                fresh = path.exists() and json.loads(path.read_text()).get("config_digest") == digests[env_id, name]
                if args.report_only or (fresh and not args.force):
                    continue
                job = {
                    "variant": name,
                    "config_digest": digests[env_id, name],
                    "algo": "qigmn",
                    "env_id": env_id,
                    "seed": seed,
                    "max_episodes": args.max_episodes,
                    "stop_when_solved": False,  # the last-100 column needs the whole budget
                    "qigmn_config": args.config,
                    "hyperparams": variant_hyperparams(env_id, name, config),
                }
                jobs.append((job, path))
    start = time.time()
    if jobs:
        print(f"{len(jobs)} runs, {args.workers} worker(s)", flush=True)
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = {pool.submit(_run, dict(job), path): job for job, path in jobs}
            for done, future in enumerate(as_completed(futures), 1):
                job = futures[future]
                try:
                    r = future.result()
                except Exception as exc:
                    print(f"[{done}/{len(jobs)}] {job['variant']} seed {job['seed']}: FAILED {exc!r}", flush=True)
                    continue
                print(
                    f"[{done}/{len(jobs)}] {r['variant']:<15} {r['env']:<15} seed {r['seed']}: "
                    f"solved at {r['solved_at']}, score {censored_score(r):.0f}, last-100 mean "
                    f"{np.mean(r['returns'][-WINDOW:]):.1f} ({time.time() - start:.0f} s elapsed)",
                    flush=True,
                )
    runs = [json.loads(p.read_text()) for p in sorted(out_dir.glob("*.json"))]
    # Only records made with the current config entry (older ones are stale and were rerun above).
    runs = [
        r
        for r in runs
        if r["env"] in args.envs
        and r["variant"] in applicable[r["env"]]
        and r.get("config_digest") == digests.get((r["env"], r["variant"]))
    ]
    if not runs:
        sys.exit("no runs recorded")
    command = "python " + " ".join([os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]])
    print(write_report(runs, command, Path(args.report), config, same_as_config))


if __name__ == "__main__":
    main()
