"""The generality suite: QIGMN's constructor defaults on tasks nobody tuned for, beside DQN and PPO.

Eleven tasks: CartPole-v0 and v1, Acrobot-v1, MountainCar-v0, LunarLander-v3 and six physics variants
registered here (a longer, heavier pole; a weaker push; a heavier cart on a task that publishes no
``reward_threshold``; a heavier, longer first link; a weaker engine on MountainCar; the Moon's gravity on
LunarLander). Per task and seed, four rows:

- ``qigmn``: ``QIGMN(env)`` with its constructor defaults and nothing else;
- ``qigmn_off``: the same with learning turned off (the stacks are popped and dropped);
- ``dqn`` and ``ppo``: rl_zoo3's tuned hyperparameters for the base task (DQN's epsilon schedule kept in
  env steps: :func:`config_entry`).

Every run trains 300 episodes (never stopped at the solve) with a step budget of at least what the zoo
gives the baselines on the base task (the larger of DQN's and PPO's ``n_timesteps``). Scores use the
base task's threshold, also on the task that does not publish one (the agent never sees it). Records go
to ``benchmarks/results/generality.jsonl`` after every run (a stopped suite keeps what it finished);
the report to ``docs/generality.md`` and ``docs/img/generality_*.png``.

    python benchmarks/generality.py --seeds 100-109 --workers 2
    python benchmarks/generality.py --report-only
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from episodes_to_solve import (  # noqa: E402
    ROOT,
    WINDOW,
    censored_score,
    format_median,
    load_records,
    parse_seeds,
    record_key,
    run_one,
    save_records,
)

EPISODES = 300
ALGOS = ("qigmn", "qigmn_off", "dqn", "ppo")


# --------------------------------------------------------------------------- tasks
def _cartpole(**physics: float) -> Callable[..., gym.Env]:
    """A CartPole-v1 maker with its physics changed (``total_mass`` and ``polemass_length`` recomputed)."""

    def make(**kwargs: Any) -> gym.Env:
        env = gym.make("CartPole-v1", **kwargs)
        core = env.unwrapped
        for name, value in physics.items():
            setattr(core, name, value)
        core.total_mass = core.masspole + core.masscart
        core.polemass_length = core.masspole * core.length
        return env

    return make


def _physics(base: str, **attributes: float) -> Callable[..., gym.Env]:
    """A maker of ``base`` with attributes of ``env.unwrapped`` set (Acrobot's links, MountainCar's force)."""

    def make(**kwargs: Any) -> gym.Env:
        env = gym.make(base, **kwargs)
        for name, value in attributes.items():
            setattr(env.unwrapped, name, value)
        return env

    return make


def _reward_scaled(base: str, scale: float) -> Callable[..., gym.Env]:
    """A maker of ``base`` whose every reward is multiplied by ``scale`` (the same task in other units)."""

    def make(**kwargs: Any) -> gym.Env:
        return gym.wrappers.TransformReward(gym.make(base, **kwargs), lambda r: scale * r)

    return make


@dataclass(frozen=True)
class Task:
    """A suite task: its env id, the base task whose threshold and zoo entries it uses, how it is made."""

    env_id: str
    base: str
    threshold: float
    what: str
    make: Callable[..., gym.Env] | None = None  # None: a gymnasium task as registered
    max_episode_steps: int | None = None
    publishes_threshold: bool = True
    kwargs: dict[str, Any] = field(default_factory=dict)


TASKS: tuple[Task, ...] = (
    Task("CartPole-v0", "CartPole-v0", 195.0, "gymnasium"),
    Task("CartPole-v1", "CartPole-v1", 475.0, "gymnasium"),
    Task("Acrobot-v1", "Acrobot-v1", -100.0, "gymnasium"),
    Task("MountainCar-v0", "MountainCar-v0", -110.0, "gymnasium"),
    Task("LunarLander-v3", "LunarLander-v3", 200.0, "gymnasium (box2d)"),
    Task(
        "sb3_qigmn/CartPoleLongPole-v1", "CartPole-v1", 475.0, "pole twice as long (length 1.0) and twice as heavy",
        _cartpole(length=1.0, masspole=0.2), 500,
    ),
    Task(
        "sb3_qigmn/CartPoleWeakPush-v1", "CartPole-v1", 475.0, "push force 6 instead of 10",
        _cartpole(force_mag=6.0), 500,
    ),
    Task(
        "sb3_qigmn/CartPoleHeavyCart-v1", "CartPole-v1", 475.0,
        "cart twice as heavy (masscart 2.0); publishes no reward_threshold",
        _cartpole(masscart=2.0), 500, publishes_threshold=False,
    ),
    Task(
        "sb3_qigmn/AcrobotHeavyArm-v1", "Acrobot-v1", -100.0, "first link 1.2 long and 1.3 heavy (1.0 and 1.0)",
        _physics("Acrobot-v1", LINK_LENGTH_1=1.2, LINK_MASS_1=1.3), 500,
    ),
    Task(
        "sb3_qigmn/MountainCarWeakEngine-v0", "MountainCar-v0", -110.0, "engine force 0.0009 instead of 0.001",
        _physics("MountainCar-v0", force=0.0009), 200,
    ),
    Task(
        "sb3_qigmn/LunarLanderMoon-v3", "LunarLander-v3", 200.0, "gravity -5 instead of -10",
        None, 1000, kwargs={"gravity": -5.0},
    ),
)  # fmt: skip
# Tuning variants: for choosing the defaults (with tuning seeds, 2051+), never reported in the suite.
TUNING_TASKS: tuple[Task, ...] = (
    Task(
        "sb3_qigmn_tune/CartPoleShortPole-v1", "CartPole-v1", 475.0, "pole 0.3 long, 0.05 heavy; no threshold",
        _cartpole(length=0.3, masspole=0.05), 500, publishes_threshold=False,
    ),
    Task(
        "sb3_qigmn_tune/CartPoleLightCart-v1", "CartPole-v1", 475.0, "cart 0.5 heavy (1.0); no threshold",
        _cartpole(masscart=0.5), 500, publishes_threshold=False,
    ),
    Task(
        "sb3_qigmn_tune/CartPoleHeavyPole-v1", "CartPole-v1", 475.0, "pole 0.3 heavy (0.1); no threshold",
        _cartpole(masspole=0.3), 500, publishes_threshold=False,
    ),
    Task(
        "sb3_qigmn_tune/CartPoleStrongPush-v1", "CartPole-v1", 475.0, "push force 15",
        _cartpole(force_mag=15.0), 500,
    ),
    Task(
        "sb3_qigmn_tune/AcrobotLightArm-v1", "Acrobot-v1", -100.0, "second link 0.8 heavy; no threshold",
        _physics("Acrobot-v1", LINK_MASS_2=0.8), 500, publishes_threshold=False,
    ),
    Task(
        "sb3_qigmn_tune/AcrobotHeavyLink-v1", "Acrobot-v1", -100.0, "second link 1.2 heavy",
        _physics("Acrobot-v1", LINK_MASS_2=1.2), 500,
    ),
    Task(
        "sb3_qigmn_tune/MountainCarStrongEngine-v0", "MountainCar-v0", -110.0, "engine force 0.0011",
        _physics("MountainCar-v0", force=0.0011), 200,
    ),
    Task(
        "sb3_qigmn_tune/LunarLanderWind-v3", "LunarLander-v3", 200.0, "wind (power 5)",
        None, 1000, kwargs={"enable_wind": True, "wind_power": 5.0},
    ),
    # Physics not yet looked at (first measured with the defaults as they stood on 2026-12-20, third session).
    Task(
        "sb3_qigmn_tune/CartPoleHighGravity-v1", "CartPole-v1", 475.0, "gravity 15 (9.8)",
        _cartpole(gravity=15.0), 500,
    ),
    Task(
        "sb3_qigmn_tune/AcrobotLightFirstLink-v1", "Acrobot-v1", -100.0, "first link 0.8 heavy (1.0)",
        _physics("Acrobot-v1", LINK_MASS_1=0.8), 500,
    ),
    Task(
        "sb3_qigmn_tune/MountainCarLowGravity-v0", "MountainCar-v0", -110.0, "gravity 0.0022 (0.0025)",
        _physics("MountainCar-v0", gravity=0.0022), 200,
    ),
    # The same tasks in other reward units: a recipe read from the task must not depend on them.
    Task(
        "sb3_qigmn_tune/CartPoleRewardCents-v1", "CartPole-v1", 4.75, "every reward x 0.01 (threshold 4.75)",
        _reward_scaled("CartPole-v1", 0.01), 500,
    ),
    Task(
        "sb3_qigmn_tune/CartPoleRewardHundreds-v1", "CartPole-v1", 47_500.0, "every reward x 100; no threshold",
        _reward_scaled("CartPole-v1", 100.0), 500, publishes_threshold=False,
    ),
    Task(
        "sb3_qigmn_tune/AcrobotRewardTenths-v1", "Acrobot-v1", -10.0, "every reward x 0.1 (threshold -10)",
        _reward_scaled("Acrobot-v1", 0.1), 500,
    ),
)  # fmt: skip
BY_ID = {t.env_id: t for t in TASKS}
TUNING_BY_ID = {t.env_id: t for t in TUNING_TASKS}


def register_tasks() -> None:
    """Register the variants and the tuning variants with gymnasium.

    Idempotent; each process that makes them must call it.
    """
    for task in (*TASKS, *TUNING_TASKS):
        if task.env_id in gym.registry or task.env_id == task.base:
            continue
        if task.make is None:  # a gymnasium task with other make kwargs
            entry_point = gym.spec(task.base).entry_point
        else:
            entry_point = task.make
        gym.register(
            task.env_id,
            entry_point=entry_point,
            max_episode_steps=task.max_episode_steps,
            reward_threshold=task.threshold if task.publishes_threshold else None,
            kwargs=task.kwargs,
        )


# --------------------------------------------------------------------------- runs
@functools.cache
def _zoo_file(algo: str) -> dict[str, Any]:
    """rl_zoo3's hyperparameter file of ``algo``, parsed once (the report asks for it per record)."""
    import rl_zoo3
    import yaml

    return yaml.safe_load((Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml").read_text())


def _zoo_entry(algo: str, base: str) -> dict[str, Any]:
    """rl_zoo3's tuned entry of ``algo`` for ``base`` (CartPole-v0 borrows CartPole-v1's, as in the benchmark)."""
    zoo = _zoo_file(algo)
    entry = zoo.get(base) or zoo.get("CartPole-v1" if base == "CartPole-v0" else "")
    if entry is None:
        raise KeyError(f"rl_zoo3 has no {algo} entry for {base}")
    return dict(entry)


def step_budget(base: str) -> int:
    """The larger of the zoo's DQN and PPO ``n_timesteps`` for ``base``: no fewer steps than the baselines get."""
    return int(max(float(_zoo_entry(a, base)["n_timesteps"]) for a in ("dqn", "ppo")))


def config_entry(algo: str, task: Task) -> dict[str, Any]:
    """The zoo config entry of a run: the defaults for QIGMN, the base task's tuned entry for DQN/PPO.

    A baseline whose own ``n_timesteps`` is below the suite's budget keeps its schedules in env steps:
    SB3 runs ``exploration_fraction`` over the ``total_timesteps`` given to ``learn()``, so DQN's epsilon
    on Acrobot-v1 (zoo: 0.12 of 1e5 steps) would otherwise decay over 0.12 of 1e6, longer than its 300
    episodes last. Scaled, epsilon reaches its final value after as many steps as the zoo tuned it for.
    """
    budget = float(step_budget(task.base))
    if algo in ("qigmn", "qigmn_off"):
        return {"n_timesteps": budget, "policy": "IGMNPolicy"}
    entry = _zoo_entry(algo, task.base)
    own = float(entry["n_timesteps"])
    if own < budget:
        stretched = [k for k, v in entry.items() if isinstance(v, str) and v.startswith("lin_")]
        if stretched:  # a schedule of the progress: stretching the budget would change it too
            raise ValueError(f"{algo} on {task.base}: linear schedules {stretched} over a longer budget")
        if "exploration_fraction" in entry:
            entry["exploration_fraction"] = float(entry["exploration_fraction"]) * own / budget
    return {**entry, "n_timesteps": budget}


def is_current(record: dict[str, Any]) -> bool:
    """Whether a record ran with the config :func:`config_entry` gives now (its numbers match).

    The records keep the zoo's hyperparameters as strings; only the numeric ones are compared, so a
    record from before a change of the protocol (the DQN epsilon schedule above) drops out of the report.
    """
    expected = config_entry(record["algo"], BY_ID[record["env"]])
    saved = record.get("hyperparams", {})
    for key, value in expected.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool) and key in saved:
            try:
                if not math.isclose(float(saved[key]), float(value), rel_tol=1e-9):
                    return False
            except ValueError:  # a string the zoo keeps as it is (e.g. a schedule)
                continue
    return True


def run_task(algo: str, env_id: str, seed: int) -> dict[str, Any]:
    """One (algo, task, seed) run of 300 episodes (in a worker process)."""
    from rl_zoo3.utils import ALGOS as ZOO_ALGOS

    from sb3_qigmn.qigmn import QIGMN
    from sb3_qigmn.zoo import register

    class NoLearningQIGMN(QIGMN):
        """QIGMN with learning turned off: every stack is popped and dropped, so the model stays as built."""

        def _learn_stack(self, env_idx: int, stack: Any) -> None:
            return None

    register_tasks()
    register()
    ZOO_ALGOS["qigmn_off"] = NoLearningQIGMN
    task = BY_ID[env_id]
    record = run_one(
        algo, env_id, seed, EPISODES, False, "", threshold=task.threshold, config_entry=config_entry(algo, task)
    )
    record["algo"] = algo
    return record


# --------------------------------------------------------------------------- report
def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _summary(runs: list[dict[str, Any]]) -> tuple[int, float, float, float]:
    """(solved runs, median censored episodes before solve, mean first-100, mean last-100) of a row."""
    solved = sum(r["solved_at"] is not None for r in runs)
    median = float(np.median([censored_score(r) for r in runs]))
    first = _mean([_mean(r["returns"][:WINDOW]) for r in runs])
    last = _mean([_mean(r["returns"][-WINDOW:]) for r in runs])
    return solved, median, first, last


def task_row(task: Task, algo: str, runs: list[dict[str, Any]]) -> str:
    """One table row: solved, median episodes before solve, first/last-100 means, steps/s."""
    solved, median, first, last = _summary(runs)
    mark = "" if solved == len(runs) else ">"
    sps = sum(r["total_steps"] for r in runs) / max(sum(r["total_seconds"] for r in runs), 1e-9)
    return (
        f"| {task.env_id} | {algo} | {solved}/{len(runs)} | {mark}{format_median(median)} "
        f"| {first:.1f} | {last:.1f} | {sps:,.0f} |"
    )


def aggregates(by_task: dict[str, dict[str, list[dict[str, Any]]]]) -> list[str]:
    """rliable aggregates over tasks: IQM and median of the normalized final return, and the fraction solved.

    The normalized return of a run is its last-100 mean rescaled so that the uniform-random policy's
    first-100 mean under ``qigmn_off`` scores 0 and the threshold scores 1 on each task.
    """
    from rliable import library as rly
    from rliable import metrics

    algos = [a for a in ALGOS if all(a in runs for runs in by_task.values())]
    tasks = sorted(by_task)
    if not algos or not tasks:
        return []
    n_seeds = min(len(by_task[t][a]) for t in tasks for a in algos)
    scores: dict[str, np.ndarray] = {}
    for algo in algos:
        table = np.zeros((n_seeds, len(tasks)))
        for j, env_id in enumerate(tasks):
            floor = _mean([_mean(r["returns"][:WINDOW]) for r in by_task[env_id].get("qigmn_off", [])])
            top = BY_ID[env_id].threshold
            for i, r in enumerate(sorted(by_task[env_id][algo], key=lambda r: r["seed"])[:n_seeds]):
                table[i, j] = (_mean(r["returns"][-WINDOW:]) - floor) / (top - floor)
        scores[algo] = table
    state = np.random.get_state()
    np.random.seed(0)  # rliable's bootstrap draws from the global generator: a fixed, restored stream
    try:
        point, ci = rly.get_interval_estimates(
            scores,
            lambda s: np.array([metrics.aggregate_iqm(s), metrics.aggregate_median(s)]),
            reps=2000,
        )
    finally:
        np.random.set_state(state)
    lines = [
        "| algo | IQM [95% CI] | median [95% CI] | tasks solved on every seed | runs solved |",
        "|---|---|---|---|---|",
    ]
    for algo in algos:
        runs = [r for t in tasks for r in by_task[t][algo]]
        every = sum(all(r["solved_at"] is not None for r in by_task[t][algo]) for t in tasks)
        solved = sum(r["solved_at"] is not None for r in runs)
        (iqm, med), (lo, hi) = point[algo], ci[algo]
        lines.append(
            f"| {algo} | {iqm:.2f} [{lo[0]:.2f}, {hi[0]:.2f}] | {med:.2f} [{lo[1]:.2f}, {hi[1]:.2f}] "
            f"| {every}/{len(tasks)} | {solved}/{len(runs)} |"
        )
    return lines


def target_rows(by_task: dict[str, dict[str, list[dict[str, Any]]]]) -> list[str]:
    """The generality issue's targets, task by task, from the recorded rows (a missing row: "not run").

    - solve: where the better baseline (more seeds solved, then the lower median, then the higher
      last-100) solves at least half its seeds within the budget, Q-IGMN solves 9 of 10 (the same
      fraction of its seeds) with a median at most a fifth of that baseline's (an episode-0 solve counts
      as 1 in the ratio);
    - first 100: Q-IGMN's first-100 mean is at least the better baseline's last-100 mean (the higher one);
    - learning counts: ``qigmn_off`` solves fewer seeds, or its median is at least twice Q-IGMN's.
    """
    lines = [
        "| task | solve target | first-100 target | learning counts |",
        "|---|---|---|---|",
    ]
    for task in TASKS:
        rows = by_task.get(task.env_id, {})
        q = rows.get("qigmn")
        baselines = {a: _summary(rows[a]) + (len(rows[a]),) for a in ("dqn", "ppo") if rows.get(a)}
        if not q:
            lines.append(f"| {task.env_id} | not run | not run | not run |")
            continue
        q_solved, q_median, q_first, _ = _summary(q)
        if baselines:
            # A tie on both (0 solved each, median censored alike) goes to the higher last-100, so the
            # row names the same baseline as the first-100 column rather than whichever was listed first.
            best = min(
                baselines,
                key=lambda a: (-baselines[a][0] / baselines[a][4], baselines[a][1], -baselines[a][3]),
            )
            b_solved, b_median, _, _, b_n = baselines[best]
            if b_solved * 2 < b_n:
                solve = f"n/a: no baseline solves half its seeds (the better, {best}: {b_solved}/{b_n})"
            else:
                ok = q_solved * 10 >= 9 * len(q) and max(q_median, 1.0) * 5 <= max(b_median, 1.0)
                solve = (
                    f"{'met' if ok else 'NOT met'}: {q_solved}/{len(q)}, median {format_median(q_median)} "
                    f"against {best}'s {format_median(b_median)} ({b_solved}/{b_n})"
                )
            top = max(baselines, key=lambda a: baselines[a][3])
            top_last = baselines[top][3]
            first = f"{'met' if q_first >= top_last else 'NOT met'}: {q_first:.1f} against {top}'s {top_last:.1f}"
        else:
            solve = first = "no baseline run"
        off = rows.get("qigmn_off")
        if off:
            o_solved, o_median, _, _ = _summary(off)
            counts = o_solved < q_solved or o_median >= 2 * max(q_median, 1.0)
            learning = (
                f"{'yes' if counts else 'NO'}: off {o_solved}/{len(off)} (median {format_median(o_median)}), "
                f"on {q_solved}/{len(q)} ({format_median(q_median)})"
            )
        else:
            learning = "not run"
        lines.append(f"| {task.env_id} | {solve} | {first} | {learning} |")
    return lines


def plot(by_task: dict[str, dict[str, list[dict[str, Any]]]], img_dir: Path) -> str:
    """One panel per task: the 100-episode running mean of the training return, mean over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted(by_task)
    cols = 4
    rows = -(-len(tasks) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for ax, env_id in zip(axes.ravel(), tasks):
        for algo in ALGOS:
            runs = by_task[env_id].get(algo)
            if not runs:
                continue
            curves = np.array([_running_mean(r["returns"]) for r in runs])
            ax.plot(np.arange(1, curves.shape[1] + 1), curves.mean(axis=0), label=algo)
        ax.axhline(BY_ID[env_id].threshold, color="k", ls="--", lw=0.8)
        ax.set_title(env_id.split("/")[-1], fontsize=9)
        ax.set_xlabel("training episode", fontsize=8)
    for ax in axes.ravel()[len(tasks) :]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    img_dir.mkdir(parents=True, exist_ok=True)
    path = img_dir / "generality_curves.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def _running_mean(returns: list[float]) -> np.ndarray:
    """The mean of the last (up to) 100 returns at every episode, padded with the last value to 300."""
    r = np.asarray(returns, dtype=float)
    csum = np.cumsum(np.r_[0.0, r])
    idx = np.arange(1, r.size + 1)
    mean = (csum[idx] - csum[np.maximum(idx - WINDOW, 0)]) / np.minimum(idx, WINDOW)
    return np.r_[mean, np.full(max(EPISODES - r.size, 0), mean[-1] if r.size else np.nan)][:EPISODES]


def write_report(runs: list[dict[str, Any]], command: str, out: Path) -> str:
    by_task: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in runs:
        by_task.setdefault(r["env"], {}).setdefault(r["algo"], []).append(r)
    lines = [
        "# Generality: the constructor defaults on tasks nobody tuned for",
        "",
        "Generated by `benchmarks/generality.py`; do not edit by hand. Command:",
        "",
        f"    {command}",
        "",
        f"Every run: {EPISODES} training episodes (not stopped at the solve), a step budget of at least the zoo's",
        "for the baselines on the base task. `qigmn`: `QIGMN(env)`, the constructor defaults; `qigmn_off`: the",
        "same with learning turned off; `dqn`, `ppo`: rl_zoo3's tuned hyperparameters for the base task",
        "(DQN's `exploration_fraction` scaled so that its epsilon reaches its final value after as many steps",
        "as in the zoo, within the larger budget). A row with fewer than 10 runs was not finished.",
        "Solved and episodes before solve use the base task's threshold (Gym's 100-episode criterion; an",
        "unsolved run is censored at its first window start never reached, `>`). First/last 100: the mean",
        "training return of the first and of the last 100 episodes, averaged over seeds.",
        "",
        "## Tasks",
        "",
        "| task | base | threshold | what changes |",
        "|---|---|---|---|",
        *[f"| {t.env_id} | {t.base} | {t.threshold:g} | {t.what} |" for t in TASKS],
        "",
        "## Per task",
        "",
        "| task | algo | solved | median episodes before solve | first 100 | last 100 | steps/s |",
        "|---|---|---|---|---|---|---|",
    ]
    for task in TASKS:
        for algo in ALGOS:
            group = by_task.get(task.env_id, {}).get(algo)
            if group:
                lines.append(task_row(task, algo, sorted(group, key=lambda r: r["seed"])))
    lines += [
        "",
        "## The targets",
        "",
        "The generality issue's targets, computed from the rows above (`target_rows` in the script says how):",
        "",
        *target_rows(by_task),
    ]
    complete = {t: a for t, a in by_task.items() if all(x in a for x in ALGOS)}
    agg = aggregates(complete)
    if agg:
        lines += [
            "",
            f"## Across the {len(complete)} tasks with every row",
            "",
            "Normalized final return: the last-100 mean, 0 at `qigmn_off`'s first-100 mean, 1 at the threshold;",
            "IQM and median over runs with 95% stratified-bootstrap CIs (rliable).",
            "",
            *agg,
        ]
    if by_task:
        lines += ["", f"![training curves](img/{plot(by_task, out.parent / 'img')})"]
    text = "\n".join(lines) + "\n"
    out.write_text(text)
    return text


def _merge_record(path: Path, record: dict[str, Any]) -> dict[tuple[str, str, int], dict[str, Any]]:
    """Add one record to the file under a lock, re-reading it first: two suites may run side by side
    (e.g. one worker each for different algos) without losing each other's records."""
    import fcntl

    with open(path.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        records = load_records(path)
        records[record_key(record)] = record
        save_records(path, records)
    return records


# --------------------------------------------------------------------------- CLI
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=[t.env_id for t in TASKS])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--seeds", nargs="+", default=["100-109"])
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--report", default=str(ROOT / "docs" / "generality.md"))
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument("--force", action="store_true", help="rerun runs whose record exists")
    args = parser.parse_args()
    unknown = sorted(set(args.tasks) - set(BY_ID))
    if unknown:
        parser.error(f"unknown tasks {unknown}; the suite has {sorted(BY_ID)}")
    out_path = ROOT / "benchmarks" / "results" / "generality.jsonl"
    records = load_records(out_path)
    jobs = [
        (algo, env_id, seed)
        for env_id in args.tasks
        for algo in args.algos
        for seed in parse_seeds(args.seeds)
        if not args.report_only and (args.force or (algo, env_id, seed) not in records)
    ]
    start = time.time()
    if jobs:
        print(f"{len(jobs)} runs, {args.workers} worker(s)", flush=True)
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = {pool.submit(run_task, *job): job for job in jobs}
            for done, future in enumerate(as_completed(futures), 1):
                algo, env_id, seed = futures[future]
                try:
                    r = future.result()
                except Exception as exc:  # report, keep the other runs going
                    print(f"[{done}/{len(jobs)}] {algo} {env_id} seed {seed}: FAILED {exc!r}", flush=True)
                    continue
                records = _merge_record(out_path, r)
                status = f"solved at {r['solved_at']}" if r["solved_at"] is not None else "not solved"
                print(
                    f"[{done}/{len(jobs)}] {algo:>9} {env_id:<34} seed {seed}: {status:<16} "
                    f"last-100 {_mean(r['returns'][-WINDOW:]):8.1f} {r['total_steps']:>7} steps "
                    f"{r['total_seconds']:6.0f} s ({time.time() - start:.0f} s elapsed)",
                    flush=True,
                )
    # The report covers every recorded run of the suite at these seeds, not only this call's tasks and
    # algos: a run that adds one baseline must not rewrite docs/generality.md without the others.
    suite, seeds = {t.env_id for t in TASKS}, set(parse_seeds(args.seeds))
    runs = [r for r in records.values() if r["env"] in suite and r["seed"] in seeds and is_current(r)]
    if not runs:
        sys.exit("no runs recorded")
    command = "python " + " ".join([os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]])
    print(write_report(runs, command, Path(args.report)))


if __name__ == "__main__":
    main()
