"""The benchmark helpers whose verdicts the speed work relies on."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from agreement import ROWS, max_relative_difference, outputs  # noqa: E402


def test_max_relative_difference() -> None:
    old = np.array([[1.0, -200.0], [0.5, 3e5]])
    assert max_relative_difference(old, old.copy()) == 0.0
    new = old.copy()
    new[1, 1] *= 1 + 1e-9
    assert np.isclose(max_relative_difference(old, new), 1e-9, rtol=1e-6)  # relative above 1
    new = old.copy()
    new[1, 0] += 1e-9
    assert np.isclose(max_relative_difference(old, new), 1e-9, rtol=1e-6)  # absolute below 1
    assert max_relative_difference(old, old[:1]) == np.inf  # a changed shape (e.g. components) differs
    assert max_relative_difference(old, np.where(old > 1, np.nan, old)) == np.inf  # a new NaN differs
    with_nan = np.where(old > 1, np.nan, old)
    assert max_relative_difference(with_nan, with_nan.copy()) == 0.0  # the same NaN entries agree


def test_agreement_outputs_are_reproducible() -> None:
    """The comparison's premise: a case's outputs depend on nothing but the code (same run, same bits)."""
    first, second = outputs("Q rows, keep, K=1"), outputs("Q rows, keep, K=1")
    assert first.keys() == second.keys()
    for key in first:
        assert np.array_equal(first[key], second[key], equal_nan=True), key
    assert first["counters"][2] == ROWS - 1  # n_updates_: every row after the first one updates


def _zoo_yaml(algo: str, env_id: str) -> dict:
    import rl_zoo3
    import yaml

    return yaml.safe_load((Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml").read_text())[env_id]


def test_dqn_epsilon_decays_over_the_zoos_steps_within_the_longer_budget() -> None:
    """The suite's budget (PPO's 1e6 on Acrobot-v1) must not stretch DQN's tuned epsilon schedule."""
    import generality

    zoo = _zoo_yaml("dqn", "Acrobot-v1")
    entry = generality.config_entry("dqn", generality.BY_ID["Acrobot-v1"])
    assert entry["n_timesteps"] == float(_zoo_yaml("ppo", "Acrobot-v1")["n_timesteps"]) > float(zoo["n_timesteps"])
    decay_steps = entry["exploration_fraction"] * entry["n_timesteps"]
    assert np.isclose(decay_steps, float(zoo["exploration_fraction"]) * float(zoo["n_timesteps"]))


def test_a_baseline_at_its_own_budget_keeps_its_entry() -> None:
    import generality

    zoo = _zoo_yaml("ppo", "CartPole-v1")
    entry = generality.config_entry("ppo", generality.BY_ID["CartPole-v1"])
    assert entry == {**zoo, "n_timesteps": float(zoo["n_timesteps"])}


def test_a_linear_schedule_is_not_stretched_silently(monkeypatch) -> None:
    import generality

    entries = {"dqn": {"n_timesteps": 1e4, "learning_rate": "lin_1e-3"}, "ppo": {"n_timesteps": 1e5}}
    monkeypatch.setattr(generality, "_zoo_entry", lambda algo, base: dict(entries[algo]))
    with pytest.raises(ValueError, match="linear schedules"):
        generality.config_entry("dqn", generality.BY_ID["CartPole-v1"])


def test_a_record_of_the_stretched_schedule_is_not_current() -> None:
    import generality

    task = generality.BY_ID["Acrobot-v1"]
    zoo = _zoo_yaml("dqn", "Acrobot-v1")
    saved = {k: str(v) for k, v in generality.config_entry("dqn", task).items()}
    record = {"algo": "dqn", "env": "Acrobot-v1", "hyperparams": saved}
    assert generality.is_current(record)
    record["hyperparams"] = {**saved, "exploration_fraction": str(zoo["exploration_fraction"])}
    assert not generality.is_current(record)


def _record(algo: str, env_id: str, seed: int, returns: list[float], solved_at: int | None) -> dict:
    return {
        "algo": algo, "env": env_id, "seed": seed, "returns": returns, "episodes": len(returns), "solved_at": solved_at
    }  # fmt: skip


def test_a_tie_between_baselines_that_solve_nothing_names_the_higher_last_100() -> None:
    """Both baselines at 0/10 (equal censored medians): the solve column names the one the first-100
    column compares with, the higher last-100, whichever of the two is listed first."""
    import generality

    env_id = "MountainCar-v0"
    rows = {
        "qigmn": [_record("qigmn", env_id, s, [-200.0] * 300, None) for s in range(10)],
        "dqn": [_record("dqn", env_id, s, [-195.0] * 300, None) for s in range(10)],
        "ppo": [_record("ppo", env_id, s, [-150.0] * 300, None) for s in range(10)],
    }
    line = next(row for row in generality.target_rows({env_id: rows}) if row.startswith(f"| {env_id} |"))
    assert "the better, ppo: 0/10" in line
    assert "against ppo's -150.0" in line
