"""rl-baselines3-zoo launcher that knows Q-IGMN.

rl_zoo3 has no plugin hook: ``--algo`` choices come from ``rl_zoo3.utils.ALGOS``
and are checked before ``--gym-packages`` are imported.  This launcher adds
``"qigmn"`` to ``ALGOS`` (and its Optuna sampler to ``HYPERPARAMS_SAMPLER``)
and then runs the zoo's own scripts, so every zoo flag and every zoo algorithm
keeps working::

    python -m sb3_qigmn.zoo train --algo qigmn --env CartPole-v1
    python -m sb3_qigmn.zoo train --algo qigmn --env CartPole-v1 -optimize --n-trials 20 --storage logs/study.log
    python -m sb3_qigmn.zoo enjoy --algo qigmn --env CartPole-v1 -f logs/ --no-render
    python -m sb3_qigmn.zoo train --algo ppo --env CartPole-v1   # the zoo's algorithms too

``sb3-qigmn`` (console script) is the same entry point.  With ``--algo qigmn``
and no ``-conf``, the hyperparameters come from the packaged
``zoo_configs/qigmn.yml``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import optuna

__all__ = ["DEFAULT_CONFIG", "convert_qigmn_params", "main", "register", "sample_qigmn_params"]

DEFAULT_CONFIG = Path(__file__).resolve().parent / "zoo_configs" / "qigmn.yml"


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

    The zoo's objective merges the draw over the env's config with ``dict.update``, so each key drawn
    here replaces the config's value and every other key keeps it. Hence:

    - only top-level QIGMN arguments are drawn, never ``igmn_kwargs``: a drawn dict would replace the
      config's whole ``igmn_kwargs`` (every shipped config sets ``missing_covariance`` and
      ``covariance_rate`` there), so each trial would tune a different model from the one it reports;
    - each drawn value is valid whatever the config holds: ``prior_scale`` stays above 0 because a
      config with ``prior_features`` rejects an off prior, and the rules that need ``freeze_threshold``
      (``restart_episodes``, ``unfreeze_*``) and the env-specific ones (``q_init``, ``q_clip``,
      ``prior_features``) are left to the config.

    The paper names beta (its tau) and sigma_ini (our delta) as the sensitive ones; the ranges cover
    its reported settings. ``prior_scale``, ``freeze_window`` and ``max_components`` are the levers
    beyond the paper that the shipped configs rest on (docs/tuning.md).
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
        "prior_scale": trial.suggest_float("prior_scale", 1.0, 100.0, log=True),
        "freeze_window": trial.suggest_int("freeze_window", 1, 5),
        "max_components": trial.suggest_categorical("max_components", [1, None]),
    }
    trial.set_user_attr("gamma", 1.0 - params["one_minus_gamma"])
    return convert_qigmn_params(params)


def register() -> None:
    """Make ``qigmn`` a zoo algorithm (idempotent)."""
    from rl_zoo3 import hyperparams_opt, utils

    from sb3_qigmn.qigmn import QIGMN

    utils.ALGOS["qigmn"] = QIGMN
    hyperparams_opt.HYPERPARAMS_SAMPLER["qigmn"] = sample_qigmn_params
    hyperparams_opt.HYPERPARAMS_CONVERTER["qigmn"] = convert_qigmn_params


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


_SCRIPTS = ("train", "enjoy", "plot_train", "plot_from_file", "all_plots")


def main(argv: Sequence[str] | None = None) -> None:
    """``sb3-qigmn <train|enjoy|plot_train|...> [zoo arguments]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(__doc__)
        return
    script, rest = args[0], args[1:]
    if script not in _SCRIPTS:
        raise SystemExit(f"sb3-qigmn: unknown script {script!r}; use one of {', '.join(_SCRIPTS)}")
    register()
    if (
        script == "train"
        and _option_value(rest, "--algo") == "qigmn"
        and _option_value(rest, "-conf", "--conf-file") is None
    ):
        rest += ["-conf", str(DEFAULT_CONFIG)]
    sys.argv = [f"sb3-qigmn {script}", *rest]  # the zoo's scripts parse sys.argv
    _script(script)()


if __name__ == "__main__":
    main()
