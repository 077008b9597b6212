"""Tuning through the launcher: a PostgreSQL study that loses no trial to a killed worker, the merge of
nested draws, and the episodes-before-solve objective.

The PostgreSQL test needs a server: ``SB3_QIGMN_TEST_POSTGRES`` (a SQLAlchemy URL), else
``scripts/postgres.sh start`` (which installs and starts one as root). CI runs it (``.ci/run`` starts
the server); elsewhere it is skipped when no server can be had.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
import warnings
from pathlib import Path

import optuna
import pytest
from optuna.storages import RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from sb3_qigmn.evaluation import censored_episodes_before_solve
from sb3_qigmn.tuning import TuningOptions, heartbeat_storage, is_database_url, merge_draw

ROOT = Path(__file__).resolve().parents[1]


def _postgres_url() -> str:
    url = os.environ.get("SB3_QIGMN_TEST_POSTGRES")
    if url:
        return url
    try:
        done = subprocess.run(
            ["bash", str(ROOT / "scripts" / "postgres.sh"), "start"], capture_output=True, text=True, timeout=600
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        done = None
        reason = repr(exc)
    if done is not None and done.returncode == 0 and done.stdout.strip():
        return done.stdout.strip().splitlines()[-1]
    reason = done.stderr.strip() if done is not None else reason
    if os.environ.get("CI") == "true":
        pytest.fail(f"no PostgreSQL server for the tuning test in CI: {reason}")
    pytest.skip(f"no PostgreSQL server: {reason}")


def _worker(url: str, study: str, n_trials: int, log_dir: Path, index: int) -> subprocess.Popen:
    """One launcher worker of the shared study (its own process, like a worker on another machine)."""
    cmd = [
        sys.executable, "-m", "sb3_qigmn.zoo", "train", "--algo", "qigmn", "--env", "CartPole-v1",
        "-optimize", "--max-total-trials", str(n_trials), "--storage", url, "--study-name", study,
        "--sampler", "random", "--pruner", "none", "-n", "3000", "--n-evaluations", "1", "--eval-episodes", "2",
        "-f", str(log_dir / f"w{index}"), "--seed", str(index),
        "--storage-heartbeat", "1", "--storage-grace-period", "3", "--storage-retries", "3",
    ]  # fmt: skip
    log = open(log_dir / f"w{index}.txt", "w")  # noqa: SIM115 (closed with the process)
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=log_dir)


def _running_trial_of(study: optuna.Study, pid: int) -> optuna.trial.FrozenTrial | None:
    """The RUNNING trial of worker ``pid`` once it has drawn its parameters (then it trains for seconds)."""
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if str(trial.user_attrs.get("worker", "")).endswith(f":{pid}") and trial.params:
            return trial
    return None


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning")
# 3 trials for 3 workers: the dead worker's trial fills the study's last place, so no live worker starts
# another trial (where Optuna itself would fail the stale one); they must wait for it to go stale.
@pytest.mark.parametrize("n_trials", [8, 3])
def test_a_postgres_study_loses_no_trial_to_a_killed_worker(tmp_path: Path, n_trials: int) -> None:
    url = _postgres_url()
    name = f"kill-{uuid.uuid4().hex[:8]}"
    workers = [_worker(url, name, n_trials, tmp_path, i) for i in range(3)]
    try:
        victim = workers[0]
        storage = optuna.storages.RDBStorage(url)
        deadline, killed = time.monotonic() + 240, None
        while killed is None and time.monotonic() < deadline and victim.poll() is None:
            try:
                study = optuna.load_study(study_name=name, storage=storage)
            except KeyError:  # not created yet
                time.sleep(0.2)
                continue
            killed = _running_trial_of(study, victim.pid)
            if killed is None:
                time.sleep(0.1)
        assert killed is not None, "the victim never ran a trial"
        os.kill(victim.pid, signal.SIGKILL)  # mid-trial: no chance to mark the trial failed
        victim.wait(timeout=30)
        for w in workers[1:]:
            assert w.wait(timeout=300) == 0, (tmp_path / f"w{workers.index(w)}.txt").read_text()[-3000:]
    finally:
        for w in workers:
            if w.poll() is None:
                w.kill()
    trials = optuna.load_study(study_name=name, storage=storage).get_trials(deepcopy=False)
    states = [t.state for t in trials]
    assert TrialState.RUNNING not in states, (
        f"trials left RUNNING: {[t.number for t in trials if t.state == TrialState.RUNNING]}"
    )
    assert states.count(TrialState.COMPLETE) == n_trials
    failed = next(t for t in trials if t.number == killed.number)
    assert failed.state == TrialState.FAIL
    retries = [t for t in trials if RetryHeartbeatStaleTrialCallback.retried_trial_number(t) == killed.number]
    assert retries and retries[-1].state == TrialState.COMPLETE
    # The retry ran with the parameters the killed trial had drawn before it died (the rest drawn afresh).
    assert failed.params and failed.params.items() <= retries[-1].params.items()


_COUNTED = (TrialState.COMPLETE, TrialState.RUNNING, TrialState.PRUNED)  # rl_zoo3's --max-total-trials count


def _study_with_a_stale_trial(tmp_path: Path, max_retry: int = 3) -> tuple[optuna.Study, optuna.Trial]:
    """A SQLite study (heartbeat 1 s, grace 1 s) whose one trial drew a parameter and then stopped beating."""
    options = TuningOptions(heartbeat_interval=1, grace_period=1, max_retry=max_retry)
    storage = heartbeat_storage(f"sqlite:///{tmp_path / 'study.db'}", options)
    study = optuna.create_study(storage=storage, study_name="stale")
    trial = study.ask()
    trial.suggest_float("x", 0.0, 1.0)
    trial.set_user_attr("worker", "dead:1")
    storage.record_heartbeat(trial._trial_id)
    time.sleep(2.5)  # the database's clock (seconds) must pass the grace period
    return study, trial


def _fail_stale(study: optuna.Study) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


def test_a_stale_trial_fails_only_once_its_retry_holds_its_place(tmp_path: Path) -> None:
    """No moment in which the study is a trial short by rl_zoo3's count and has no WAITING trial (a live
    worker that counted and asked then would start a fresh trial and strand the retry)."""
    study, stale = _study_with_a_stale_trial(tmp_path)
    storage = study._storage._backend  # the HeartbeatStorage under Optuna's cache
    reader = optuna.storages.RDBStorage(storage.url)  # another process's view of the database
    seen: list[list[TrialState]] = []
    set_state = storage.set_trial_state_values

    def spy(trial_id: int, state: TrialState, values: object = None) -> bool:
        if trial_id == stale._trial_id and state == TrialState.FAIL:
            seen.append([t.state for t in reader.get_all_trials(study._study_id, deepcopy=False)])
        return set_state(trial_id, state, values)

    storage.set_trial_state_values = spy
    _fail_stale(study)
    assert len(seen) == 1
    # Just before the stale trial fails: it and a second trial that rl_zoo3 counts.
    assert sum(state in _COUNTED for state in seen[0]) == 2, seen[0]
    trials = study.get_trials(deepcopy=False)
    assert [t.state for t in trials] == [TrialState.FAIL, TrialState.WAITING]
    retry = trials[1]
    assert retry.params == stale.params and retry.user_attrs == {"worker": "dead:1"}
    assert retry.system_attrs["failed_trial"] == 0 and retry.system_attrs["retry_history"] == [0]
    assert storage.queued == 1
    assert study.ask().number == 1  # the next ask takes the retry


def test_a_stale_trial_failed_by_another_worker_first_is_retried_once(tmp_path: Path) -> None:
    study, stale = _study_with_a_stale_trial(tmp_path)
    storage = study._storage._backend
    other = optuna.storages.RDBStorage(storage.url)
    create = storage.create_new_trial

    def create_then_lose(study_id: int, template_trial: object = None) -> int:
        trial_id = create(study_id, template_trial)
        other.set_trial_state_values(stale._trial_id, TrialState.FAIL)  # the other worker wins the race
        return trial_id

    storage.create_new_trial = create_then_lose
    _fail_stale(study)
    trials = study.get_trials(deepcopy=False)
    assert [t.state for t in trials] == [TrialState.FAIL, TrialState.FAIL]
    assert trials[1].system_attrs.get("duplicate_retry_of") == 0 and "failed_trial" not in trials[1].system_attrs
    assert storage.queued == 0


def test_a_trial_is_not_retried_past_max_retry(tmp_path: Path) -> None:
    study, _ = _study_with_a_stale_trial(tmp_path, max_retry=0)
    _fail_stale(study)
    assert [t.state for t in study.get_trials(deepcopy=False)] == [TrialState.FAIL]
    assert study._storage._backend.queued == 0


def test_merge_draw_keeps_the_config_keys_of_nested_dicts() -> None:
    config = {"prior": {"scale": 30.0, "features": [4]}, "episode_control": {"freeze_threshold": -100.0}}
    draw = {"beta": 0.2, "prior": {"scale": 3.0}, "episode_control": {"freeze_window": 2}}
    assert merge_draw(config, draw) == {
        "beta": 0.2,
        "prior": {"scale": 3.0, "features": [4]},
        "episode_control": {"freeze_threshold": -100.0, "freeze_window": 2},
    }
    # A config without an episode control cannot take a freeze window; a prior is laid over the default's.
    assert merge_draw({}, draw) == {"beta": 0.2, "prior": {"scale": 3.0, "flat_episodes": 10}}


def test_is_database_url() -> None:
    assert is_database_url("postgresql+psycopg://u@127.0.0.1:5432/db")
    assert is_database_url("sqlite:///study.db")
    assert not is_database_url("logs/study.log")
    assert not is_database_url(None)


def test_censored_episodes_before_solve() -> None:
    solved = [0.0] * 10 + [200.0] * 100  # the window from episode 8 holds 2 zeros: mean 196 >= 195
    assert censored_episodes_before_solve(solved, 195.0) == 8.0
    unsolved = [0.0] * 150
    assert censored_episodes_before_solve(unsolved, 195.0) == 51.0
    # Stopped early by a step budget: censored at the episode budget, never better than a full run.
    assert censored_episodes_before_solve(unsolved[:40], 195.0, budget_episodes=300) == 201.0


def test_episodes_objective_through_the_launcher(tmp_path: Path) -> None:
    """Two trials on a journal file, scored by minus the mean episodes-before-solve of two seeds each."""
    storage = tmp_path / "study.log"
    cmd = [
        sys.executable, "-m", "sb3_qigmn.zoo", "train", "--algo", "qigmn", "--env", "CartPole-v1", "-optimize",
        "--n-trials", "2", "--storage", str(storage), "--study-name", "eps", "--sampler", "random",
        "--pruner", "none", "-n", "4000", "-f", str(tmp_path / "logs"),
        "--tuning-objective", "episodes", "--tuning-seeds", "2", "--tuning-max-episodes", "150",
    ]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    journal = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage)))
    trials = optuna.load_study(study_name="eps", storage=journal).get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 2
    for t in trials:
        scores = t.user_attrs["episodes_before_solve"]
        assert len(scores) == 2 and all(0.0 <= s <= 51.0 for s in scores)
        assert t.value == pytest.approx(-sum(scores) / 2)


def test_launcher_refuses_bad_tuning_flags() -> None:
    for flags, match in (
        (["--tuning-objective", "greedy"], "invalid choice: 'greedy'"),
        (["--tuning-max-episodes", "50"], "must be above 100"),
        (["--storage-heartbeat", "x"], "invalid int value"),
    ):
        cmd = [sys.executable, "-m", "sb3_qigmn.zoo", "train", "--algo", "qigmn", "--env", "CartPole-v1", *flags]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
        assert done.returncode == 2 and match in done.stderr, done.stderr


def test_tuning_options_defaults() -> None:
    options = TuningOptions()
    assert (options.heartbeat_interval, options.grace_period, options.max_retry) == (60, 120, 3)
    assert options.objective == "eval"
