"""The command lines' first contact: ``sb3-qigmn --help``, ``python -m sb3_qigmn --help``, the choice of
algorithm and config, and the planner's Optuna search space."""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import optuna
import pytest
import yaml

from sb3_qigmn import zoo
from sb3_qigmn.__main__ import build_parser, select_algo
from sb3_qigmn.__main__ import main as main_job
from sb3_qigmn.zoo import DEFAULT_CONFIG, DEFAULT_CONFIGS, sample_igmn_planner_params

SUBCOMMANDS = ["train", "enjoy", "plot_train", "plot_from_file", "all_plots"]
PLANNER_CONFIG = DEFAULT_CONFIGS["igmn_planner"]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(args, capture_output=True, text=True, timeout=120, check=False)


def _config_keys(path: Path) -> list[str]:
    return list(yaml.load(path.read_text(), Loader=yaml.UnsafeLoader))


def _check_launcher_help(text: str, prog: str) -> None:
    lines = text.splitlines()
    assert lines[0] == f"usage: {prog} {{{','.join(SUBCOMMANDS)}}} [zoo arguments...]"
    for name in SUBCOMMANDS:  # each subcommand on its own line, with a description
        assert re.search(rf"^  {name} +\w", text, re.MULTILINE), name
    for algo in ("qigmn", "igmn_planner"):
        assert re.search(rf"^  {algo} +\w", text, re.MULTILINE), algo
        assert DEFAULT_CONFIGS[algo].name in text
    assert f"{prog} train --help" in text
    assert "``" not in text and "::" not in text  # not the reST module docstring


# ---------------------------------------------------------------------------
# sb3-qigmn / python -m sb3_qigmn.zoo
# ---------------------------------------------------------------------------
def test_console_script_help_lists_usage_subcommands_and_algorithms() -> None:
    script = Path(sys.executable).with_name("sb3-qigmn")
    assert script.exists(), "the console script is not installed (pip install -e .)"
    result = _run(str(script), "--help")
    assert result.returncode == 0, result.stderr
    _check_launcher_help(result.stdout, "sb3-qigmn")


def test_module_help_and_no_arguments_print_the_same_help(capsys: pytest.CaptureFixture[str]) -> None:
    result = _run(sys.executable, "-m", "sb3_qigmn.zoo", "--help")
    assert result.returncode == 0, result.stderr
    _check_launcher_help(result.stdout, "python -m sb3_qigmn.zoo")
    for argv in ([], ["-h"], ["--help"]):
        zoo.main(argv)
        out = capsys.readouterr().out
        _check_launcher_help(out, "sb3-qigmn")


def test_unknown_subcommand_exits_2_naming_it_and_the_valid_ones(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        zoo.main(["trian", "--algo", "qigmn"])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("usage: sb3-qigmn {")
    assert "error:" in captured.err and "'trian'" in captured.err
    for name in SUBCOMMANDS:
        assert f"'{name}'" in captured.err, name


def test_train_gets_the_default_config_of_its_project_algorithm(monkeypatch: pytest.MonkeyPatch) -> None:
    """``-conf`` defaults per project algorithm; an explicit one, and the zoo's own algorithms, are left alone."""
    seen: list[list[str]] = []
    monkeypatch.setattr(zoo, "register", lambda: None)
    monkeypatch.setattr(zoo, "_script", lambda name: lambda: seen.append(list(sys.argv)))
    monkeypatch.setattr(sys, "argv", ["sb3-qigmn"])
    assert DEFAULT_CONFIG == DEFAULT_CONFIGS["qigmn"] and set(DEFAULT_CONFIGS) == {"qigmn", "igmn_planner"}
    zoo.main(["train", "--algo", "igmn_planner", "--env", "MountainCar-v0"])
    zoo.main(["train", "--algo", "qigmn", "--env", "CartPole-v1"])
    zoo.main(["train", "--algo", "qigmn", "--env", "CartPole-v1", "-conf", "mine.yml"])
    zoo.main(["train", "--algo", "ppo", "--env", "CartPole-v1"])
    zoo.main(["enjoy", "--algo", "igmn_planner", "--env", "MountainCar-v0"])
    assert seen[0][-2:] == ["-conf", str(DEFAULT_CONFIGS["igmn_planner"])]
    assert seen[1][-2:] == ["-conf", str(DEFAULT_CONFIGS["qigmn"])]
    assert seen[2].count("-conf") == 1 and seen[2][-1] == "mine.yml"
    assert "-conf" not in seen[3] and "-conf" not in seen[4]
    assert seen[0][0] == "sb3-qigmn train" and seen[4][0] == "sb3-qigmn enjoy"


def test_register_adds_both_project_algorithms_and_the_tuning_manager() -> None:
    import rl_zoo3.train
    from rl_zoo3 import hyperparams_opt, utils

    from sb3_qigmn import QIGMN, IGMNPlanner
    from sb3_qigmn.tuning import TuningExperimentManager

    tables = (utils.ALGOS, hyperparams_opt.HYPERPARAMS_SAMPLER, hyperparams_opt.HYPERPARAMS_CONVERTER)
    saved = [dict(table) for table in tables]
    manager = rl_zoo3.train.ExperimentManager
    try:
        zoo.register()
        assert utils.ALGOS["qigmn"] is QIGMN and utils.ALGOS["igmn_planner"] is IGMNPlanner
        assert hyperparams_opt.HYPERPARAMS_SAMPLER["igmn_planner"] is sample_igmn_planner_params
        assert hyperparams_opt.HYPERPARAMS_SAMPLER["qigmn"] is zoo.sample_qigmn_params
        assert hyperparams_opt.HYPERPARAMS_CONVERTER["igmn_planner"]({"one_minus_gamma": 0.01})["gamma"] == 0.99
        assert rl_zoo3.train.ExperimentManager is TuningExperimentManager
    finally:
        rl_zoo3.train.ExperimentManager = manager
        for table, before in zip(tables, saved):
            table.clear()
            table.update(before)


# ---------------------------------------------------------------------------
# python -m sb3_qigmn (the main job)
# ---------------------------------------------------------------------------
def test_main_job_parser_documents_every_flag() -> None:
    parser = build_parser()
    flags = set()
    for action in parser._actions:
        assert action.help and action.help != argparse.SUPPRESS and action.help.strip(), action.option_strings
        flags.update(action.option_strings)
    assert {"--env", "--algo", "--seed", "-f", "--log-folder", "-n", "--n-timesteps", "--eval-episodes"} <= flags
    assert "--no-progress" in flags
    text = parser.format_help()
    assert "what it prints:" in text and "greedy evaluation" in text
    result = _run(sys.executable, "-m", "sb3_qigmn", "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: python -m sb3_qigmn ")
    for flag in flags:
        assert flag in result.stdout, flag


def test_select_algo_from_the_configs_entries(tmp_path: Path) -> None:
    qigmn, planner = tmp_path / "qigmn.yml", tmp_path / "igmn_planner.yml"
    qigmn.write_text("CartPole-v1:\n  n_timesteps: !!float 1e3\nAcrobot-v1:\n  gamma: 0.99\n")
    planner.write_text("MountainCar-v0:\n  policy_kwargs: !!python/name:builtins.dict\n")  # tags are not built
    configs = {"qigmn": qigmn, "igmn_planner": planner}
    assert select_algo("CartPole-v1", configs) == ("qigmn", qigmn)
    assert select_algo("Acrobot-v1", configs) == ("qigmn", qigmn)
    assert select_algo("MountainCar-v0", configs) == ("igmn_planner", planner)
    with pytest.raises(ValueError, match=r"'Pong-v5'.*CartPole-v1, Acrobot-v1.*igmn_planner: MountainCar-v0"):
        select_algo("Pong-v5", configs)
    with pytest.raises(ValueError, match=r"no entry for 'CartPole-v1'.*igmn_planner: MountainCar-v0"):
        select_algo("CartPole-v1", configs, algo="igmn_planner")
    assert select_algo("MountainCar-v0", configs, algo="igmn_planner") == ("igmn_planner", planner)
    both = tmp_path / "both.yml"
    both.write_text("MountainCar-v0: {}\n")
    with pytest.raises(ValueError, match="--algo"):
        select_algo("MountainCar-v0", {"qigmn": both, "igmn_planner": planner})
    missing = {"qigmn": qigmn, "igmn_planner": tmp_path / "absent.yml"}
    assert select_algo("CartPole-v1", missing) == ("qigmn", qigmn)
    with pytest.raises(ValueError, match="not found"):
        select_algo("MountainCar-v0", missing, algo="igmn_planner")


def test_select_algo_on_the_packaged_configs() -> None:
    qigmn_envs = _config_keys(DEFAULT_CONFIGS["qigmn"])
    assert "CartPole-v1" in qigmn_envs and select_algo("CartPole-v1") == ("qigmn", DEFAULT_CONFIGS["qigmn"])
    if not PLANNER_CONFIG.is_file():
        pytest.skip(f"{PLANNER_CONFIG.name} is not there yet: MountainCar-v0 still in {DEFAULT_CONFIG.name}")
    planner_envs = _config_keys(PLANNER_CONFIG)
    assert "MountainCar-v0" in planner_envs and "MountainCar-v0" not in qigmn_envs
    assert select_algo("MountainCar-v0") == ("igmn_planner", PLANNER_CONFIG)
    for env_id in qigmn_envs:
        assert select_algo(env_id)[0] == "qigmn", env_id


class _Stop(Exception):
    pass


@pytest.mark.parametrize("extra", [[], ["--no-progress"], ["-n", "1234", "--seed", "7"]])
def test_main_job_announces_the_run_and_asks_for_the_progress_bar(
    extra: list[str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    calls: list[list[str]] = []

    def fake_zoo_main(argv: list[str]) -> None:
        calls.append(list(argv))
        raise _Stop

    monkeypatch.setattr(zoo, "main", fake_zoo_main)
    with pytest.raises(_Stop):
        main_job(["--env", "CartPole-v1", *extra])
    (argv,) = calls
    config = DEFAULT_CONFIGS["qigmn"]
    assert argv[:3] == ["train", "--algo", "qigmn"]
    assert argv[argv.index("-conf") + 1] == str(config)
    assert ("--progress" in argv) == ("--no-progress" not in extra)
    line = capsys.readouterr().out.strip()
    steps = (
        1234
        if "-n" in extra
        else int(float(yaml.load(config.read_text(), Loader=yaml.UnsafeLoader)["CartPole-v1"]["n_timesteps"]))
    )
    seed = 7 if "--seed" in extra else 0
    assert line.startswith(f"Training qigmn on CartPole-v1 (seed {seed}) with {config} for {steps:,} timesteps")
    assert argv[argv.index("-n") + 1] == ("1234" if "-n" in extra else "-1")


def test_main_job_refuses_an_env_without_a_config(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main_job(["--env", "Pong-v5"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "'Pong-v5'" in err and "CartPole-v1" in err


def test_main_job_end_to_end(tmp_path: Path) -> None:
    """A short real run: the announcement, the zoo's progress bar, the evaluation line and the result."""
    result = subprocess.run(
        [sys.executable, "-m", "sb3_qigmn", "-n", "300", "--eval-episodes", "1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    out = result.stdout
    assert out.startswith("Training qigmn on CartPole-v1 (seed 0)")
    assert "300/300" in out  # SB3's (rich) progress bar
    assert "Evaluating the greedy policy over 1 episodes" in out
    assert "Q-IGMN on CartPole-v1 (seed 0), model saved in logs/qigmn/CartPole-v1_1" in out
    assert re.search(r"training: \d+ episodes, 300 steps, \d+ Gaussian components?", out)
    assert "greedy evaluation over 1 episodes:" in out


# ---------------------------------------------------------------------------
# The planner's Optuna search space
# ---------------------------------------------------------------------------
PLANNER_SPACE = {"gamma", "delta", "beta", "target_std", "cells", "replan_every", "lookahead"}


def _check_planner_draw(params: dict) -> None:
    assert set(params) == PLANNER_SPACE
    assert 0.9 - 1e-12 <= params["gamma"] <= 0.999 + 1e-12
    assert 0.02 <= params["delta"] <= 0.2
    assert 0.01 <= params["beta"] <= 0.5
    assert 0.01 <= params["target_std"] <= 0.1
    assert isinstance(params["cells"], int) and 4 <= params["cells"] <= 10
    assert params["replan_every"] in (25, 50, 100, 200)
    assert params["lookahead"] in (True, False)


def test_planner_sampler_draws_the_planner_interface_within_its_ranges() -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0), direction="maximize")
    draws = []
    for _ in range(60):
        trial = study.ask()
        params = sample_igmn_planner_params(trial, 3, 1, {})
        _check_planner_draw(params)
        assert params["gamma"] == pytest.approx(1.0 - trial.params["one_minus_gamma"])
        assert trial.user_attrs["gamma"] == params["gamma"]
        draws.append(params)
        study.tell(trial, 0.0)
    # the ranges are drawn on a log scale: a fair share of draws in the lower decade
    assert sum(p["delta"] < math.sqrt(0.02 * 0.2) for p in draws) >= 15
    assert {p["cells"] for p in draws} == set(range(4, 11))
    assert {p["lookahead"] for p in draws} == {True, False}


def test_planner_sampler_at_the_ends_of_its_ranges() -> None:
    """FixedTrial warns for a value outside the range the sampler asks for: none at the ends, one just outside."""
    low = {"one_minus_gamma": 1e-3, "delta": 0.02, "beta": 0.01, "target_std": 0.01, "cells": 4}
    high = {"one_minus_gamma": 0.1, "delta": 0.2, "beta": 0.5, "target_std": 0.1, "cells": 10}
    for ends, replan, lookahead in ((low, 25, True), (high, 200, False)):
        trial = optuna.trial.FixedTrial({**ends, "replan_every": replan, "lookahead": lookahead})
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            params = sample_igmn_planner_params(trial, 3, 1, {})
        _check_planner_draw(params)
        assert params["gamma"] == pytest.approx(1.0 - ends["one_minus_gamma"])
        assert params["cells"] == ends["cells"] and params["replan_every"] == replan
        assert params["lookahead"] is lookahead
    fixed = {**low, "replan_every": 50, "lookahead": True}
    for name in low:
        for outside in (low[name] * 0.9 if name != "cells" else 3, high[name] * 1.1 if name != "cells" else 11):
            with pytest.warns(UserWarning, match=f"'{name}' is out of the range"):
                sample_igmn_planner_params(optuna.trial.FixedTrial({**fixed, name: outside}), 3, 1, {})
    with pytest.raises(ValueError):  # not one of the choices
        sample_igmn_planner_params(optuna.trial.FixedTrial({**fixed, "replan_every": 75}), 3, 1, {})
