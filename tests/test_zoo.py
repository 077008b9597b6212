"""rl-baselines3-zoo integration and the episodes-before-solve metric (issue 4, acceptance 2)."""

from __future__ import annotations

import os
import sys
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest
import yaml

from sb3_qigmn import QIGMN, IGMNPlanner
from sb3_qigmn.episode_control import EpisodeControl, RandomPrior
from sb3_qigmn.evaluation import SOLVE_THRESHOLDS, EpisodeRecorder, episodes_before_solve
from sb3_qigmn.tuning import merge_draw
from sb3_qigmn.zoo import (
    DEFAULT_CONFIG,
    DEFAULT_CONFIGS,
    convert_qigmn_params,
    main,
    register,
    sample_igmn_planner_params,
    sample_qigmn_params,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from episodes_to_solve import summarize, target_lines  # noqa: E402

CONFIG = yaml.safe_load(DEFAULT_CONFIG.read_text())
CONFIGS = {algo: yaml.safe_load(path.read_text()) for algo, path in DEFAULT_CONFIGS.items()}
ENTRIES = [(algo, env) for algo, config in CONFIGS.items() for env in config]
CLASSES = {"qigmn": QIGMN, "igmn_planner": IGMNPlanner}
# Constructor arguments the model keeps as objects built from the config's dicts: attribute and class.
COMPOSED = {"episode_control": EpisodeControl, "prior": RandomPrior}


# ---------------------------------------------------------------------------
# episodes_before_solve, against hand-computed cases
# ---------------------------------------------------------------------------
def test_solved_from_the_first_window() -> None:
    assert episodes_before_solve([200.0] * 100, 195.0) == 0


def test_solved_later() -> None:
    returns = [0.0] * 30 + [200.0] * 100
    # window starting at i has mean (100 - (30 - i)) * 200 / 100 for i <= 30: first >= 195 at i = 28 (196)
    assert episodes_before_solve(returns, 195.0) == 28


def test_solved_exactly_at_the_threshold() -> None:
    returns = [195.0] * 100
    assert episodes_before_solve(returns, 195.0) == 0
    assert episodes_before_solve(np.r_[np.full(50, 190.0), np.full(50, 200.0)], 195.0) == 0  # mean exactly 195


def test_never_solved() -> None:
    assert episodes_before_solve([194.0] * 500, 195.0) is None


def test_fewer_episodes_than_the_window() -> None:
    assert episodes_before_solve([500.0] * 99, 195.0) is None
    assert episodes_before_solve([], 195.0) is None


def test_negative_thresholds_and_other_windows() -> None:
    returns = [-200.0] * 10 + [-90.0] * 10
    assert episodes_before_solve(returns, -100.0, window=5) == 10
    # window 9..18 holds one -200 and nine -90: mean -101, not enough for -100; window 10..19 is all -90
    assert episodes_before_solve(returns, -100.0, window=10) == 10
    assert episodes_before_solve(returns, -101.0, window=10) == 9


def test_recorder_stops_at_the_episode_budget_and_when_solved() -> None:
    model = QIGMN("CartPole-v1", seed=0)
    budget = EpisodeRecorder(max_episodes=7)
    model.learn(10_000, callback=budget)
    assert len(budget.log.returns) == 7 and budget.log.steps[-1] == model.num_timesteps
    assert budget.log.returns == [float(x) for x in budget.log.lengths]  # CartPole: return = length
    solved = EpisodeRecorder(threshold=1.0, window=5, stop_when_solved=True)
    model.learn(10_000, callback=solved)
    assert len(solved.log.returns) == 5 and episodes_before_solve(solved.log.returns, 1.0, 5) == 0


# ---------------------------------------------------------------------------
# Configs and launcher
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(("algo", "env_id"), ENTRIES)
def test_config_builds_a_model_for_every_env(algo: str, env_id: str, tmp_path: Path) -> None:
    from rl_zoo3.exp_manager import ExperimentManager

    register()
    entry = CONFIGS[algo][env_id]
    assert entry["policy"] == next(iter(CLASSES[algo].policy_aliases)) and entry["n_timesteps"] > 0
    assert env_id in SOLVE_THRESHOLDS
    exp = ExperimentManager(
        Namespace(), algo, env_id, str(tmp_path), eval_freq=-1, seed=0, verbose=0, config=str(DEFAULT_CONFIGS[algo])
    )
    model, saved = exp.setup_experiment()
    assert isinstance(model, CLASSES[algo])
    for key, value in entry.items():
        if key in ("n_timesteps", "policy", "n_envs", "env_kwargs", "learning_rate"):
            continue
        if key in COMPOSED:  # built from the dict: each key is an attribute of the object
            assert isinstance(getattr(model, key), COMPOSED[key])
            for name, v in value.items():
                assert getattr(getattr(model, key), name) == (tuple(v) if isinstance(v, list) else v), (key, name)
        elif algo == "igmn_planner" and key not in ("gamma", "exploration_initial_eps", "exploration_final_eps"):
            assert model.planner_kwargs[key] == value, key
        else:
            expected = tuple(value) if isinstance(value, list) else value
            assert getattr(model, key) == expected, key
    model.learn(300)


def test_every_entry_has_at_most_one_comment_line() -> None:
    """Product YAML (issue 23): an entry says in one line what it is tuned for, the history lives in docs/research/."""
    for path in DEFAULT_CONFIGS.values():
        entries: dict[str, list[str]] = {}
        for line in path.read_text().splitlines():
            if line and not line[0].isspace() and not line.startswith("#"):
                entries[line] = []  # a top-level key: an env's entry starts
            elif entries and ("#" in line):
                entries[next(reversed(entries))].append(line)
        assert entries and all(len(comments) <= 1 for comments in entries.values()), (path.name, entries)


def _train_args(n_timesteps: int, extra: str = "") -> list[str]:
    """The launcher's argv for a short qigmn CartPole-v1 run logged under ./logs, plus ``extra`` flags."""
    return f"train --algo qigmn --env CartPole-v1 -n {n_timesteps} -f logs --eval-freq -1 {extra}".split()


def test_launcher_train_enjoy_and_zoo_algorithms(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    main(_train_args(400, "--seed 0"))
    saved = tmp_path / "logs" / "qigmn" / "CartPole-v1_1" / "CartPole-v1.zip"
    assert saved.exists()
    config = yaml.load((saved.parent / "CartPole-v1" / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(config)["q_init"] == CONFIG["CartPole-v1"]["q_init"]  # read from our packaged config by default
    loaded = QIGMN.load(saved)
    assert loaded._n_updates > 0  # over all its models (a restart replaces the estimator)
    main(["enjoy", "--algo", "qigmn", "--env", "CartPole-v1", "-f", "logs", "--no-render", "-n", "50"])
    main(["train", "--algo", "ppo", "--env", "CartPole-v1", "-n", "256", "-f", "logs", "--eval-freq", "-1"])
    assert (tmp_path / "logs" / "ppo" / "CartPole-v1_1" / "CartPole-v1.zip").exists()


def test_launcher_honours_a_custom_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    custom = dict(CONFIG["CartPole-v1"], beta=0.0123)
    (tmp_path / "mine.yml").write_text(yaml.safe_dump({"CartPole-v1": custom}))
    main(_train_args(200, "-conf mine.yml"))
    config = yaml.load(
        (tmp_path / "logs" / "qigmn" / "CartPole-v1_1" / "CartPole-v1" / "config.yml").read_text(),
        Loader=yaml.UnsafeLoader,
    )
    assert dict(config)["beta"] == 0.0123


def test_optimize_with_shared_storage(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import optuna

    monkeypatch.chdir(tmp_path)
    args = [
        "train",
        "--algo",
        "qigmn",
        "--env",
        "CartPole-v1",
        "-n",
        "600",
        "-f",
        "logs",
        "-optimize",
        "--n-trials",
        "1",
        "--storage",
        "study.log",
        "--study-name",
        "s",
        "--eval-episodes",
        "2",
        "--n-evaluations",
        "1",
        "--no-optim-plots",
    ]
    main([*args, "--seed", "1"])
    main([*args, "--seed", "2"])  # a second worker joins the same study
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend("study.log"))
    study = optuna.load_study(study_name="s", storage=storage)
    assert len(study.trials) == 2 and all(t.state.name == "COMPLETE" for t in study.trials)


@pytest.mark.parametrize("env_id", ["CartPole-v0", "CartPole-v1", "Acrobot-v1"])
def test_sampled_trials_keep_the_config_and_build_a_model(env_id: str, tmp_path: Path) -> None:
    """Merged over each shipped config the way the zoo's objective merges them (``kwargs.update``), the
    sampler's draws build a valid model (the zoo builds it outside its pruning ``try``, so an invalid
    draw would stop the whole study) and leave the config's ``igmn_kwargs`` as they are."""
    import optuna
    from rl_zoo3.exp_manager import ExperimentManager

    register()
    exp = ExperimentManager(
        Namespace(),
        "qigmn",
        env_id,
        str(tmp_path),
        eval_freq=-1,
        seed=0,
        verbose=0,
        config=str(DEFAULT_CONFIG),
        optimize_hyperparameters=True,
    )
    assert exp.setup_experiment() is None  # the zoo's optimize route: hyperparameters read, no model yet
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0), direction="maximize")
    for n in range(8):
        trial = study.ask()
        sampled = merge_draw(exp._hyperparams, sample_qigmn_params(trial, 2, 1, {}))  # as the launcher merges
        kwargs = exp._hyperparams.copy()
        kwargs.update(sampled)
        model = QIGMN(env=exp.create_envs(1, no_log=True), seed=n, **kwargs)
        assert model.igmn_kwargs == CONFIG[env_id].get("igmn_kwargs", {})
        assert model.gamma == pytest.approx(1.0 - trial.params["one_minus_gamma"])
        # The draw's prior scale and freeze window land in the config's objects, which keep the rest.
        assert model.prior.scale == trial.params["prior_scale"]
        assert model.prior.features == (None if "features" not in CONFIG[env_id].get("prior", {}) else (4,))
        assert model.episode_control.freeze_window == trial.params["freeze_window"]
        assert model.episode_control.freeze_threshold == CONFIG[env_id]["episode_control"]["freeze_threshold"]
        for key in set(sampled) - {"gamma", "learning_rate", "prior", "episode_control"}:
            assert getattr(model, key) == sampled[key], key
        if n == 0:
            model.learn(300)
        model.env.close()
    assert convert_qigmn_params({"one_minus_gamma": 0.02})["gamma"] == pytest.approx(0.98)


def test_planner_sampled_trials_build_a_model(tmp_path: Path) -> None:
    """The planner's own search space, laid over its MountainCar-v0 entry, builds a model that learns."""
    import optuna
    from rl_zoo3.exp_manager import ExperimentManager

    register()
    exp = ExperimentManager(
        Namespace(), "igmn_planner", "MountainCar-v0", str(tmp_path), eval_freq=-1, seed=0, verbose=0,
        config=str(DEFAULT_CONFIGS["igmn_planner"]), optimize_hyperparameters=True,
    )  # fmt: skip
    exp.setup_experiment()
    trial = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask()
    sampled = merge_draw(exp._hyperparams, sample_igmn_planner_params(trial, 3, 1, {}))
    model = IGMNPlanner(env=exp.create_envs(1, no_log=True), **{**exp._hyperparams, **sampled})
    assert model.planner_kwargs["cells"] == trial.params["cells"]
    assert model.planner_kwargs["grid_size"] == CONFIGS["igmn_planner"]["MountainCar-v0"]["grid_size"]
    model.learn(200)


def test_console_script_is_declared() -> None:
    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert 'sb3-qigmn = "sb3_qigmn.zoo:main"' in pyproject
    assert os.path.exists(DEFAULT_CONFIG)


def test_report_statistics_are_reproducible_and_leave_the_global_rng_alone() -> None:
    """The IQM CI of a report row is the same on every call, whatever the run order (rliable's bootstrap
    draws from numpy's global generator, which the benchmark seeds locally and restores)."""
    runs = [
        {
            "seed": s,
            "solved_at": a,
            "episodes": 300,
            "steps_to_solve": None,
            "seconds_to_solve": None,
            "total_steps": 1000,
            "total_seconds": 1.0,
        }
        for s, a in enumerate([3, 40, None, 7, 120, None, 15, 2, 60, None])
    ]
    np.random.seed(123)
    expected_next = np.random.rand()
    np.random.seed(123)
    first = summarize(runs, reps=500)
    assert np.random.rand() == expected_next  # the caller's global stream is untouched
    second = summarize(runs[::-1], reps=500)
    assert first["iqm_ci"] == second["iqm_ci"]
    assert first["iqm_ci"][0] < first["iqm"] < first["iqm_ci"][1]


def _runs(algo: str, env: str, solved_at: list[int | None], steps_per_second: float = 1000.0) -> list[dict]:
    return [
        {
            "algo": algo,
            "env": env,
            "seed": s,
            "solved_at": a,
            "episodes": 400,
            "steps_to_solve": None,
            "seconds_to_solve": None,
            "total_steps": int(steps_per_second),
            "total_seconds": 1.0,
        }
        for s, a in enumerate(solved_at)
    ]


def _target_lines(by_env: dict[str, dict[str, list[dict]]]) -> list[str]:
    return target_lines(by_env, {(e, a): summarize(g) for e, algos in by_env.items() for a, g in algos.items()})


def test_target_table_marks_each_target_from_the_runs() -> None:
    """Issue 5's targets: median and solved-within-300 from the Q-IGMN runs, the ratio against the better
    baseline (more seeds solved first), steps/s on CartPole-v1; censored medians never count as met."""
    met = {
        "qigmn": _runs("qigmn", "CartPole-v1", [2, 3, 4, 5, 5, 6, 7, 8, 9, 250], steps_per_second=6000.0),
        "dqn": _runs("dqn", "CartPole-v1", [None] * 10),  # solves nothing: not the better baseline
        "ppo": _runs("ppo", "CartPole-v1", [150] * 10),  # 150 / 5.5 = 27x
    }
    row = _target_lines({"CartPole-v1": met})[-1]
    assert row.startswith("| CartPole-v1 | qigmn | ")
    assert row.count(": met") == 4 and "not met" not in row and "ppo: 27.3x" in row
    short = {
        "qigmn": _runs("qigmn", "Acrobot-v1", [2, 3, 4, 5, 5, 6, 7, 8, None, None]),  # censored median
        "ppo": _runs("ppo", "Acrobot-v1", [300] * 10),
    }
    row = _target_lines({"Acrobot-v1": short})[-1]
    assert row.startswith("| Acrobot-v1 | qigmn | >5.5 (target <= 10): not met | 8/10 (target >= 9): not met")
    assert "ppo: <54.5x" in row  # median 5.5 (two runs censored at 301)
    assert row.endswith("| - |")  # no steps/s target off CartPole-v1
    assert _target_lines({"Acrobot-v1": {"ppo": short["ppo"]}}) == []  # no Q-IGMN row: no table
