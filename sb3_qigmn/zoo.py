"""rl-baselines3-zoo launcher that knows the project's algorithms, ``qigmn`` and ``igmn_planner``.

rl_zoo3 has no plugin hook: ``--algo`` choices come from ``rl_zoo3.utils.ALGOS``
and are checked before ``--gym-packages`` are imported.  This launcher adds
the project algorithms to ``ALGOS`` (and their Optuna samplers to ``HYPERPARAMS_SAMPLER``)
and then runs the zoo's own scripts, so every zoo flag and every zoo algorithm
keeps working::

    python -m sb3_qigmn.zoo train --algo qigmn --env CartPole-v1
    python -m sb3_qigmn.zoo train --algo igmn_planner --env MountainCar-v0
    python -m sb3_qigmn.zoo train --algo qigmn --env CartPole-v1 -optimize --n-trials 20 --storage logs/study.log
    python -m sb3_qigmn.zoo enjoy --algo qigmn --env CartPole-v1 -f logs/ --no-render
    python -m sb3_qigmn.zoo train --algo ppo --env CartPole-v1   # the zoo's algorithms too

``sb3-qigmn`` (console script) is the same entry point; ``sb3-qigmn --help`` lists the subcommands.
With a project ``--algo`` and no ``-conf``, the hyperparameters come from that algorithm's packaged
config, ``DEFAULT_CONFIGS[algo]`` (``zoo_configs/qigmn.yml``, ``zoo_configs/igmn_planner.yml``).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

import optuna

__all__ = [
    "ALGORITHMS",
    "DEFAULT_CONFIG",
    "DEFAULT_CONFIGS",
    "build_parser",
    "config_envs",
    "convert_qigmn_params",
    "main",
    "register",
    "sample_igmn_planner_params",
    "sample_qigmn_params",
]

_CONFIG_DIR = Path(__file__).resolve().parent / "zoo_configs"

#: The packaged zoo config of each project algorithm: the launcher's ``-conf`` when none is given.
DEFAULT_CONFIGS: dict[str, Path] = {
    "qigmn": _CONFIG_DIR / "qigmn.yml",
    "igmn_planner": _CONFIG_DIR / "igmn_planner.yml",
}
#: The qigmn config (kept for compatibility: ``DEFAULT_CONFIGS["qigmn"]``).
DEFAULT_CONFIG = DEFAULT_CONFIGS["qigmn"]

#: Project algorithm -> (its class, a one-line description), for ``--help``.
ALGORITHMS: dict[str, tuple[str, str]] = {
    "qigmn": ("sb3_qigmn.qigmn.QIGMN", "Q-learning on an Incremental Gaussian Mixture Network (Q-IGMN)"),
    "igmn_planner": (
        "sb3_qigmn.planner.IGMNPlanner",
        "model-based: IGMN dynamics models planned by value iteration on a grid, R-max exploration",
    ),
}

#: The zoo scripts the launcher runs, each with a one-line description, for ``--help``.
_SCRIPTS: dict[str, str] = {
    "train": "train an agent, or tune its hyperparameters with -optimize (rl_zoo3.train)",
    "enjoy": "run a trained agent from a log folder and print its episode returns (rl_zoo3.enjoy)",
    "plot_train": "plot the training curves of a log folder's Monitor files (rl_zoo3.plots.plot_train)",
    "plot_from_file": "plot the post-processed results all_plots saved with -o (rl_zoo3.plots.plot_from_file)",
    "all_plots": "gather the evaluations of several runs, plot them and print a table (rl_zoo3.plots.all_plots)",
}


def convert_qigmn_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Optuna's flat parameters -> QIGMN keyword arguments (``HYPERPARAMS_CONVERTER`` entry)."""
    hyperparams = dict(sampled_params)
    if "one_minus_gamma" in hyperparams:
        hyperparams["gamma"] = 1.0 - hyperparams.pop("one_minus_gamma")
    return hyperparams


def sample_qigmn_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """Optuna search space of Q-IGMN (``HYPERPARAMS_SAMPLER`` entry).

    Each draw is laid over the env's config entry: a top-level key replaces the config's value, and
    the nested ``prior`` and ``episode_control`` draws are merged into the config's dicts of that name
    by the launcher (:func:`sb3_qigmn.tuning.merge_draw`), so a drawn ``prior: {scale}`` keeps the
    config's ``features`` and ``episode_control: {freeze_window}`` its thresholds (a config without an
    ``episode_control`` ignores that draw). The env-specific keys (``q_init``, ``q_clip``, the
    thresholds) are left to the config.

    The paper names beta (its tau) and sigma_ini (our delta) as the sensitive ones; the ranges cover
    its reported settings. The prior's scale, the freeze window and ``max_components`` are the levers
    beyond the paper that the shipped configs rest on (docs/research/tuning.md).
    """
    params: dict[str, Any] = {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 0.01, 0.9, log=True),
        "separate_q_rate": trial.suggest_categorical("separate_q_rate", [True, False]),
        "beta": trial.suggest_float("beta", 1e-4, 0.5, log=True),
        "delta": trial.suggest_float("delta", 0.02, 2.0, log=True),
        "q_std_ini": trial.suggest_float("q_std_ini", 0.1, 300.0, log=True),
        "exploration_initial_eps": trial.suggest_float("exploration_initial_eps", 0.0, 0.5),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.1),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.01, 0.5),
        "novelty": trial.suggest_categorical("novelty", ["all", "state"]),
        "max_components": trial.suggest_categorical("max_components", [1, None]),
        "prior": {"scale": trial.suggest_float("prior_scale", 1.0, 100.0, log=True)},
        "episode_control": {"freeze_window": trial.suggest_int("freeze_window", 1, 5)},
    }
    trial.set_user_attr("gamma", 1.0 - params["one_minus_gamma"])
    return convert_qigmn_params(params)


def sample_igmn_planner_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """Optuna search space of the IGMN planner (``HYPERPARAMS_SAMPLER["igmn_planner"]``).

    Only top-level ``IGMNPlanner`` arguments are drawn, laid over the env's config entry: the dynamics
    models' width ``delta`` and novelty ``beta``, the reward models' ``target_std``, the value grid's
    ``cells`` per dimension, how often it replans (``replan_every``), the one-step ``lookahead``, and
    the discount (as ``one_minus_gamma`` in [1e-3, 0.1], log scale, as for Q-IGMN). The config keeps
    ``grid_size``, ``min_visits``, ``optimistic_value`` (it depends on the env's reward scale),
    ``max_iterations``, ``tol``, ``igmn_kwargs`` and ``exploration_*`` (R-max explores).
    """
    params: dict[str, Any] = {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True),
        "delta": trial.suggest_float("delta", 0.02, 0.2, log=True),
        "beta": trial.suggest_float("beta", 0.01, 0.5, log=True),
        "target_std": trial.suggest_float("target_std", 0.01, 0.1, log=True),
        "cells": trial.suggest_int("cells", 4, 10),
        "replan_every": trial.suggest_categorical("replan_every", [25, 50, 100, 200]),
        "lookahead": trial.suggest_categorical("lookahead", [True, False]),
    }
    trial.set_user_attr("gamma", 1.0 - params["one_minus_gamma"])
    return convert_qigmn_params(params)


def register() -> None:
    """Make ``qigmn`` and ``igmn_planner`` zoo algorithms, and tune with :mod:`sb3_qigmn.tuning` (idempotent).

    ``rl_zoo3.train`` builds its ``ExperimentManager`` by name: the launcher puts
    :class:`~sb3_qigmn.tuning.TuningExperimentManager` there (for every algorithm: a database storage
    then survives a dead worker whatever is tuned). rl_zoo3's ``enjoy`` keeps a hard-coded, function-local
    list of off-policy algorithms (it loads those with ``buffer_size=1`` to save memory) that no plugin
    can extend, and neither algorithm needs it: QIGMN loads with its saved ``buffer_size`` (a stack of
    a few hundred transitions) and IGMNPlanner's stack holds one transition anyway.
    """
    import rl_zoo3.train
    from rl_zoo3 import hyperparams_opt, utils

    from sb3_qigmn.planner import IGMNPlanner
    from sb3_qigmn.qigmn import QIGMN
    from sb3_qigmn.tuning import TuningExperimentManager

    utils.ALGOS["qigmn"] = QIGMN
    utils.ALGOS["igmn_planner"] = IGMNPlanner
    hyperparams_opt.HYPERPARAMS_SAMPLER["qigmn"] = sample_qigmn_params
    hyperparams_opt.HYPERPARAMS_CONVERTER["qigmn"] = convert_qigmn_params
    hyperparams_opt.HYPERPARAMS_SAMPLER["igmn_planner"] = sample_igmn_planner_params
    hyperparams_opt.HYPERPARAMS_CONVERTER["igmn_planner"] = convert_qigmn_params
    rl_zoo3.train.ExperimentManager = TuningExperimentManager  # type: ignore[misc]


def config_envs(config: Path | str) -> list[str]:
    """The env ids a zoo config file has entries for, in file order (``[]`` if the file is missing).

    Only the top-level keys are read: tags such as ``!!python/name`` are not constructed.
    """
    import yaml

    class _KeysLoader(yaml.SafeLoader):
        pass

    _KeysLoader.add_multi_constructor("", lambda loader, suffix, node: None)
    path = Path(config)
    if not path.is_file():
        return []
    entries = yaml.load(path.read_text(), Loader=_KeysLoader)
    return [str(key) for key in entries] if isinstance(entries, dict) else []


def _option_value(args: Sequence[str], *names: str) -> str | None:
    """Value of ``--name value`` or ``--name=value`` in ``args``, the last one winning."""
    value = None
    for i, arg in enumerate(args):
        for name in names:
            if arg == name and i + 1 < len(args):
                value = args[i + 1]
            elif arg.startswith(name + "="):
                value = arg.split("=", 1)[1]
    return value


def _script(name: str) -> Callable[[], None]:
    """The zoo's script ``name`` (imported lazily: the plot scripts pull in rliable and pandas)."""
    if name == "train":
        from rl_zoo3.train import train

        return train
    if name == "enjoy":
        from rl_zoo3.enjoy import enjoy

        return enjoy
    from rl_zoo3 import plots

    return getattr(plots, name)


def _prog() -> str:
    return "python -m sb3_qigmn.zoo" if Path(sys.argv[0]).name == "zoo.py" else "sb3-qigmn"


def _item(name: str, text: str, width: int) -> list[str]:
    """``name`` and ``text`` as a help-list item, wrapped to 100 columns under the text's column."""
    return textwrap.wrap(
        text, 100, initial_indent=f"  {name:<{width - 2}}", subsequent_indent=" " * width, break_on_hyphens=False
    )


def _help_text(prog: str) -> str:
    """The subcommands, the project algorithms with their default configs, and examples."""
    width = 2 + max(map(len, [*_SCRIPTS, *ALGORITHMS])) + 2
    lines = ["subcommands:"]
    for name, description in _SCRIPTS.items():
        lines += _item(name, description, width)
    lines += ["", "project algorithms (--algo takes these besides the zoo's own: ppo, dqn, ...):"]
    for algo, (cls, description) in ALGORITHMS.items():
        config = DEFAULT_CONFIGS[algo]
        envs = config_envs(config)
        shown = f"{config.parent.parent.name}/{config.parent.name}/{config.name}"
        lines += _item(algo, f"{description} ({cls})", width)
        lines += _item("", f"default -conf {shown}, " + (f"entries: {', '.join(envs)}" if envs else "not found"), width)
    lines += [
        "",
        f"Every other argument goes to the zoo's script: `{prog} train --help` prints the zoo's own flags",
        f"(likewise `{prog} enjoy --help`, ...).",
        "",
        "the launcher's own train flags, for -optimize (see the README, 'Tuning'):",
        *(line for flag, text in _TUNING_HELP.items() for line in _item(flag, text, 28)),
        "",
        "examples:",
        f"  {prog} train --algo qigmn --env CartPole-v1",
        f"  {prog} train --algo igmn_planner --env MountainCar-v0 --seed 3 --progress",
        f"  {prog} train --algo qigmn --env Acrobot-v1 -optimize --n-trials 20 --storage logs/study.log",
        f"  {prog} enjoy --algo qigmn --env CartPole-v1 -f logs --no-render",
        f"  {prog} train --algo ppo --env CartPole-v1",
    ]
    return "\n".join(lines)


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    """The launcher's own parser: its usage line and help (the zoo's scripts parse everything after)."""
    prog = prog or _prog()
    description = (
        "Run an rl-baselines3-zoo script with the sb3-qigmn algorithms registered: every zoo flag and zoo "
        "algorithm keeps working, and --algo also takes the project algorithms below."
    )
    return argparse.ArgumentParser(
        prog=prog,
        usage=f"%(prog)s {{{','.join(_SCRIPTS)}}} [zoo arguments...]",
        description=textwrap.fill(description, 100),
        epilog=_help_text(prog),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        add_help=False,  # -h/--help is only the launcher's before a subcommand: main() handles it
    )


#: The launcher's own train flags (taken out before the zoo parses the rest): flag -> (option, type).
TUNING_FLAGS: dict[str, tuple[str, type]] = {
    "--storage-heartbeat": ("heartbeat_interval", int),
    "--storage-grace-period": ("grace_period", int),
    "--storage-retries": ("max_retry", int),
    "--tuning-objective": ("objective", str),
    "--tuning-seeds": ("seeds", int),
    "--tuning-max-episodes": ("max_episodes", int),
}


_TUNING_HELP = {
    "--storage-heartbeat S": "seconds between a trial's heartbeats, with a database URL as --storage (default 60)",
    "--storage-grace-period S": "seconds without a heartbeat before a trial counts as dead (default 120)",
    "--storage-retries N": "times a dead worker's trial is queued again with its parameters (default 3)",
    "--tuning-objective O": "eval: the zoo's greedy evaluation (default); episodes: minus the mean "
    "episodes-before-solve over --tuning-seeds runs (default 3) of at most --tuning-max-episodes (default 300)",
}


def _take_tuning_options(parser: argparse.ArgumentParser, args: list[str]) -> list[str]:
    """Set :class:`~sb3_qigmn.tuning.TuningOptions` from the launcher's own flags; the other args, in order."""
    from sb3_qigmn.tuning import TuningExperimentManager, TuningOptions

    values: dict[str, Any] = {}
    rest: list[str] = []
    i = 0
    while i < len(args):
        flag, _, inline = args[i].partition("=")
        if flag not in TUNING_FLAGS:
            rest.append(args[i])
            i += 1
            continue
        name, kind = TUNING_FLAGS[flag]
        if not inline and i + 1 >= len(args):
            _error(parser, f"argument {flag}: expected one argument")
        raw = inline or args[i + 1]
        i += 1 if inline else 2
        try:
            values[name] = kind(raw)
        except ValueError:
            _error(parser, f"argument {flag}: invalid {kind.__name__} value: {raw!r}")
        if kind is int and values[name] < 1:
            _error(parser, f"argument {flag}: must be at least 1, got {raw}")
    if values.get("max_episodes", 300) <= 100:  # Gym's criterion needs a full 100-episode window, and one more
        _error(
            parser,
            f"argument --tuning-max-episodes: must be above 100 (the solve window), got {values['max_episodes']}",
        )
    if values.get("objective", "eval") not in ("eval", "episodes"):
        choice = values["objective"]
        _error(parser, f"argument --tuning-objective: invalid choice: {choice!r} (choose from 'eval', 'episodes')")
    TuningExperimentManager.options = TuningOptions(**values)
    return rest


def _error(parser: argparse.ArgumentParser, message: str) -> NoReturn:
    parser.error(message)  # usage and message on stderr, exit status 2


def main(argv: Sequence[str] | None = None) -> None:
    """``sb3-qigmn <train|enjoy|plot_train|plot_from_file|all_plots> [zoo arguments]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not args or args[0] in ("-h", "--help"):
        parser.print_help()
        return
    script, rest = args[0], args[1:]
    if script not in _SCRIPTS:
        choices = ", ".join(repr(name) for name in _SCRIPTS)
        _error(parser, f"argument subcommand: invalid choice: {script!r} (choose from {choices})")
    register()
    algo = _option_value(rest, "--algo")
    if script == "train":
        rest = _take_tuning_options(parser, rest)
    if script == "train" and algo in DEFAULT_CONFIGS and _option_value(rest, "-conf", "--conf-file") is None:
        rest += ["-conf", str(DEFAULT_CONFIGS[algo])]
    sys.argv = [f"{parser.prog} {script}", *rest]  # the zoo's scripts parse sys.argv
    _script(script)()


if __name__ == "__main__":
    main()
