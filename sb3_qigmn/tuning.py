"""Hyperparameter search for the zoo launcher: a database study that survives a dead worker, and a
data-efficiency objective.

rl_zoo3's ``ExperimentManager`` hands ``--storage`` to Optuna as a bare string, so a trial whose worker
died stays RUNNING for ever, and it scores a trial by one greedy evaluation. The launcher installs
:class:`TuningExperimentManager` in its place (``rl_zoo3.train`` looks the class up by name), which

- builds Optuna's ``RDBStorage`` for a database URL with a heartbeat, and fails a stale trial and queues
  it again with its parameters (as Optuna's ``RetryHeartbeatStaleTrialCallback`` does, but with the retry
  holding the trial's place before the trial fails, so that no live worker starts a fresh trial instead);
- with ``--max-total-trials``, keeps a worker that finds the study full while other trials still run
  until those end or go stale, so that a dead worker's trial, which counts as running, is retried
  rather than left RUNNING with the study one trial short;
- lays nested dicts the sampler draws (``prior``, ``episode_control``, ``igmn_kwargs``) over the
  config's dicts instead of replacing them;
- with ``objective="episodes"``, scores a trial by Gym's episodes-before-solve over several seeds.
"""

from __future__ import annotations

import os
import socket
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import optuna
from optuna.exceptions import UpdateFinishedTrialError
from optuna.storages import RDBStorage
from optuna.trial import FrozenTrial, TrialState
from rl_zoo3 import hyperparams_opt
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import ALGOS

from sb3_qigmn.evaluation import SOLVE_THRESHOLDS, EpisodeRecorder, censored_episodes_before_solve
from sb3_qigmn.qigmn import DEFAULT_PRIOR

__all__ = ["HeartbeatStorage", "TuningExperimentManager", "TuningOptions", "is_database_url", "merge_draw"]

#: URL schemes Optuna's RDBStorage (SQLAlchemy) takes; anything else (a ``.log`` path) is the zoo's business.
_DATABASE_SCHEMES = ("postgresql", "mysql", "sqlite", "oracle", "mssql")


@dataclass
class TuningOptions:
    """What the launcher's own flags set (see ``sb3-qigmn train --help`` and the README).

    :param heartbeat_interval: seconds between a running trial's heartbeats (database storages).
    :param grace_period: seconds without a heartbeat after which a trial counts as dead.
    :param max_retry: times a dead worker's trial is queued again (with the same parameters).
    :param objective: ``"eval"`` (the zoo's: mean greedy return of its periodic evaluations) or
        ``"episodes"``: minus the mean episodes-before-solve over ``seeds`` runs.
    :param seeds: runs per trial with ``"episodes"`` (seeds ``seed``, ``seed + 1``, ... of ``--seed``).
    :param max_episodes: budget of each run with ``"episodes"``; an unsolved run is censored there.
    """

    heartbeat_interval: int = 60
    grace_period: int = 120
    max_retry: int = 3
    objective: str = "eval"
    seeds: int = 3
    max_episodes: int = 300


def is_database_url(storage: object) -> bool:
    """Whether ``storage`` is a SQLAlchemy database URL (``postgresql+psycopg://...``, ``sqlite:///...``)."""
    if not isinstance(storage, str) or "://" not in storage:
        return False
    return storage.split("://", 1)[0].split("+", 1)[0] in _DATABASE_SCHEMES


class HeartbeatStorage(RDBStorage):
    """Optuna's RDBStorage with a heartbeat, which fails a stale trial and queues its retry itself.

    rl_zoo3 tests ``storage.endswith(".log")`` to pick its journal storage and otherwise hands the
    value to ``optuna.create_study``; a database storage answers False, and prints as its URL.

    Optuna's ``fail_stale_trials`` (run before each trial and by the launcher's wait) fails a stale trial
    and only then has its callback queue the retry. In between, the study is a trial short by rl_zoo3's
    count (COMPLETE, RUNNING, PRUNED; not WAITING) and holds no WAITING trial, so a live worker that
    counts and asks then starts a fresh trial, which fills ``--max-total-trials`` and strands the retry
    (seen once in a few dozen runs of the three-worker test). Here the retry is created RUNNING first,
    so that it is counted, then the stale trial fails, then the retry turns WAITING for the next ask.

    :param max_retry: times one trial is queued again (its ``retry_history`` as Optuna's callback keeps it).
    """

    def __init__(self, url: str, *, max_retry: int | None = None, **kwargs: Any) -> None:
        super().__init__(url, **kwargs)
        self.max_retry = max_retry
        self.queued = 0  # retries this process queued: which worker owns a retry (see _retry_queued_here)

    def endswith(self, suffix: str) -> bool:
        return self.url.endswith(suffix)

    def __str__(self) -> str:
        return self.url

    def _get_stale_trial_ids(self, study_id: int) -> list[int]:
        """Fail and retry each stale trial here; none is left for ``fail_stale_trials`` to fail."""
        for trial_id in super()._get_stale_trial_ids(study_id):
            self._fail_and_retry(study_id, self.get_trial(trial_id))
        return []

    def _fail_and_retry(self, study_id: int, stale: FrozenTrial) -> None:
        """Fail ``stale`` and queue it again with its parameters, the retry taking its place first."""
        history = [*stale.system_attrs.get("retry_history", []), stale.number]
        if self.max_retry is not None and len(history) > self.max_retry:
            _fail_if_unfinished(self, stale._trial_id)
            return
        # RUNNING, so counted at once; with no heartbeat, so never taken for a stale trial itself (a heartbeat
        # recorded now would be old when a worker pops the retry). A worker killed in the milliseconds until
        # the retry turns WAITING leaves it RUNNING: a narrower window than Optuna's own, which loses the retry.
        retry = self.create_new_trial(study_id, _retry_template(stale))
        if not _fail_if_unfinished(self, stale._trial_id):
            # Another process failed it first and queues its own retry: this one never runs.
            self.set_trial_system_attr(retry, "duplicate_retry_of", stale.number)
            self.set_trial_state_values(retry, TrialState.FAIL)
            return
        self.set_trial_system_attr(retry, "failed_trial", stale.system_attrs.get("failed_trial", stale.number))
        self.set_trial_system_attr(retry, "retry_history", history)
        self.set_trial_state_values(retry, TrialState.WAITING)
        self.queued += 1


def _retry_template(stale: FrozenTrial) -> FrozenTrial:
    """A RUNNING trial with ``stale``'s parameters and user attributes (no values, no retry marks yet)."""
    system_attrs = {k: v for k, v in stale.system_attrs.items() if k not in ("failed_trial", "retry_history")}
    return optuna.create_trial(
        state=TrialState.RUNNING,
        params=stale.params,
        distributions=stale.distributions,
        user_attrs=stale.user_attrs,
        system_attrs=system_attrs,
    )


def _fail_if_unfinished(storage: RDBStorage, trial_id: int) -> bool:
    """Mark a trial FAIL; False when another process had finished it (the row lock orders the two)."""
    try:
        return storage.set_trial_state_values(trial_id, TrialState.FAIL)
    except UpdateFinishedTrialError:
        return False


def heartbeat_storage(url: str, options: TuningOptions) -> HeartbeatStorage:
    """The RDBStorage of ``url`` with a heartbeat and the retry of stale trials."""
    return HeartbeatStorage(
        url,
        heartbeat_interval=options.heartbeat_interval,
        grace_period=options.grace_period,
        max_retry=options.max_retry,
    )


def merge_draw(config: dict[str, Any], draw: dict[str, Any]) -> dict[str, Any]:
    """A sampler's draw, with its nested dicts laid over the config's dicts of the same name.

    The zoo merges a draw with ``dict.update``, so a drawn ``prior: {scale: 3}`` would drop the config's
    ``prior: {features: [4]}``. Here each nested draw keeps the config's other keys. A nested draw for a
    dict the config does not have is dropped, except ``prior``, laid over QIGMN's default prior (so a drawn
    scale keeps the default's other keys, as it keeps a config's): an ``episode_control`` needs the
    config's threshold, which a search over several envs cannot draw.
    """
    merged: dict[str, Any] = {}
    for key, value in draw.items():
        if not isinstance(value, dict):
            merged[key] = value
        elif isinstance(config.get(key), dict):
            merged[key] = {**config[key], **value}
        elif key == "prior":
            merged[key] = {**DEFAULT_PRIOR, **value}
    return merged


def _merging_sampler(sampler: Callable[..., dict[str, Any]], config: dict[str, Any]) -> Callable[..., dict[str, Any]]:
    def sample(*args: Any) -> dict[str, Any]:
        return merge_draw(config, sampler(*args))

    return sample


class TuningExperimentManager(ExperimentManager):
    """rl_zoo3's ExperimentManager with a database storage that survives a dead worker, nested draws
    merged into the config, and the episodes-before-solve objective (:class:`TuningOptions`)."""

    options = TuningOptions()  # set by the launcher before rl_zoo3.train builds the manager

    def hyperparameters_optimization(self) -> None:
        if is_database_url(self.storage):
            self.storage = heartbeat_storage(self.storage, self.options)  # type: ignore[assignment]
        super().hyperparameters_optimization()
        while self._retry_queued_here():
            super().hyperparameters_optimization()  # counts the study again and runs the queued retry

    def _retry_queued_here(self) -> bool:
        """Once this worker's search has ended: while other trials still run, fail those whose heartbeat
        went stale; True when this worker queued the retry of one and no other trial runs (it then runs it).

        rl_zoo3 counts RUNNING trials towards ``--max-total-trials``, so a dead worker's trial fills the
        study's last place and the live workers stop before its heartbeat goes stale. The wait is bounded
        by the grace period and two heartbeats: a trial dead when it began is stale by then, and a trial
        still beating then is alive. A live worker that is still running a trial takes a queued retry
        itself when that trial ends (Optuna hands out WAITING trials first, and rl_zoo3 does not count
        them), so the retry is run here only once no trial has run for a heartbeat: two workers that
        both ran it would add a trial past the total.
        """
        storage = self.storage
        if not isinstance(storage, HeartbeatStorage) or self.max_total_trials is None:
            return False
        study = optuna.load_study(study_name=self.study_name, storage=storage)
        queued = storage.queued
        interval = float(self.options.heartbeat_interval)
        deadline = time.monotonic() + self.options.grace_period + 2 * interval
        quiet = 0  # polls in a row that saw no running trial

        def settled() -> bool:
            # A second quiet poll only when this worker queued a retry: a worker that queued none is done
            # at once when nothing runs (the common end of a search).
            return quiet >= (2 if storage.queued > queued else 1)

        while not settled() and time.monotonic() < deadline:
            with warnings.catch_warnings():  # Optuna marks it experimental; optimize() calls it as well
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                optuna.storages.fail_stale_trials(study)
            quiet = quiet + 1 if not study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)) else 0
            if not settled():
                time.sleep(min(interval, max(0.0, deadline - time.monotonic())))
        if not settled() or storage.queued == queued:
            return False
        return bool(study.get_trials(deepcopy=False, states=(TrialState.WAITING,)))

    def objective(self, trial: optuna.Trial) -> float:
        # Which worker ran a trial (for a study shared by several processes or machines).
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        sampler = hyperparams_opt.HYPERPARAMS_SAMPLER[self.algo]
        hyperparams_opt.HYPERPARAMS_SAMPLER[self.algo] = _merging_sampler(sampler, self._hyperparams)
        try:
            if self.options.objective == "episodes":
                return self._episodes_objective(trial)
            return super().objective(trial)
        finally:
            hyperparams_opt.HYPERPARAMS_SAMPLER[self.algo] = sampler

    def _threshold(self) -> float:
        """The solve threshold: the env's published ``reward_threshold``, else Gym's table."""
        import gymnasium as gym

        spec = gym.spec(self.env_name.gym_id)
        threshold = spec.reward_threshold if spec.reward_threshold is not None else SOLVE_THRESHOLDS.get(spec.id)
        if threshold is None:
            raise ValueError(
                f"{spec.id} publishes no reward_threshold: the episodes objective needs one "
                "(use the zoo's objective, --tuning-objective eval)"
            )
        return float(threshold)

    def _episodes_objective(self, trial: optuna.Trial) -> float:
        """Minus the mean episodes-before-solve (censored at ``max_episodes``) over ``seeds`` runs."""
        threshold = self._threshold()
        kwargs = self._hyperparams.copy()
        kwargs.update(hyperparams_opt.HYPERPARAMS_SAMPLER[self.algo](trial, self.n_actions, self.n_envs, {}))
        scores = []
        for i in range(self.options.seeds):
            env = self.create_envs(self.n_envs, no_log=True)
            model = ALGOS[self.algo](
                env=env, tensorboard_log=None, seed=self.seed + i, verbose=0, device=self.device, **kwargs
            )
            recorder = EpisodeRecorder(self.options.max_episodes, threshold, stop_when_solved=True)
            try:
                model.learn(self.n_timesteps, callback=recorder)
            finally:
                env.close()
            scores.append(
                censored_episodes_before_solve(
                    recorder.log.returns, threshold, budget_episodes=self.options.max_episodes
                )
            )
            trial.report(-float(np.mean(scores)), step=i)
            if trial.should_prune():
                raise optuna.TrialPruned()
        trial.set_user_attr("episodes_before_solve", scores)
        return -float(np.mean(scores))
