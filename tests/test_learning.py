"""Learning with the zoo config (issue 5, acceptance 3), through the same path as the benchmark."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from gymnasium.wrappers import TimeLimit

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from episodes_to_solve import run_one  # noqa: E402

from sb3_qigmn import QIGMN  # noqa: E402
from sb3_qigmn.evaluation import EpisodeRecorder  # noqa: E402
from sb3_qigmn.zoo import DEFAULT_CONFIG, DEFAULT_CONFIGS  # noqa: E402


def test_cartpole_config_learns_beyond_random() -> None:
    """Smoke: on most of three seeds, episodes 30-60 of the CartPole-v1 config average far above random (~22).

    Several seeds and a majority, because one seed's outcome is chaotic: reordering two float operations
    in the update once turned seed 0's run from learning (196) into not learning (21).
    """
    means = []
    for seed in (0, 1, 2):
        run = run_one("qigmn", "CartPole-v1", seed, 60, False, str(DEFAULT_CONFIG))
        assert run["episodes"] == 60
        means.append(float(np.mean(run["returns"][30:])))
    assert sorted(means)[1] > 60.0, means  # the median seed


@pytest.mark.slow
def test_cartpole_config_solves_within_the_target() -> None:
    """The target itself: Gym's episodes-before-solve <= 10 on one fixed seed (seed 0, fixed since the test
    was written as a strict xfail; the config met it there first with ``separate_q_rate: false``, at 9, and
    solves at 0 since the one-episode tries of docs/research/tuning.md's thirteenth sweep).

    One seed is chaotic (see the smoke test above): docs/results.md has the median over ten seeds.
    """
    run = run_one("qigmn", "CartPole-v1", 0, 110, True, str(DEFAULT_CONFIG))
    assert run["solved_at"] is not None and run["solved_at"] <= 10, run["solved_at"]


def test_acrobot_config_solves_every_seed_within_the_target() -> None:
    """Acrobot-v1's targets on three fixed seeds (0-2, not among the tuning seeds of the config's sweep):
    each solves within 300 episodes, and the median seed within 10.

    The config never learns (docs/research/tuning.md, sixteenth sweep): this checks its random search over the
    prior's policies with the freeze and thaw rules, end to end through the zoo config.
    """
    solved = [run_one("qigmn", "Acrobot-v1", seed, 300, True, str(DEFAULT_CONFIG))["solved_at"] for seed in (0, 1, 2)]
    assert None not in solved, solved
    assert sorted(solved)[1] <= 10, solved


@pytest.mark.slow
def test_mountaincar_config_solves_every_seed_within_the_target() -> None:
    """MountainCar-v0's targets on three fixed seeds (0-2; the planner was tuned on seeds 2031-2044): each
    solves within 300 episodes, and the median seed within 10.

    The config is model-based (the ``igmn_planner`` algorithm, ``IGMNPlanner``, docs/design.md): this checks
    the dynamics models, the planner and R-max exploration end to end through the zoo config, about 30 s a seed.
    """
    config = str(DEFAULT_CONFIGS["igmn_planner"])
    solved = [run_one("igmn_planner", "MountainCar-v0", seed, 300, True, config)["solved_at"] for seed in (0, 1, 2)]
    assert None not in solved, solved
    assert sorted(solved)[1] <= 10, solved


class _UnpublishedCartPole(CartPoleEnv):
    """CartPole made without a spec: no ``reward_threshold`` to read, so the defaults' adaptive threshold."""


def _default_returns(env: Any, seed: int, episodes: int) -> list[float]:
    model = QIGMN(env, seed=seed)
    recorder = EpisodeRecorder(max_episodes=episodes)
    model.learn(10**6, callback=recorder)
    return recorder.log.returns


def test_the_defaults_learn_cartpole() -> None:
    """Smoke of the constructor defaults (``QIGMN("CartPole-v1")``, nothing else): on seeds 0-2, the median
    seed's mean training return over episodes 30-60 is far above a random policy's (~22) and near the cap.

    The generality suite (``benchmarks/generality.py``) measures the defaults on ten seeds and eleven tasks.
    """
    means = [float(np.mean(_default_returns("CartPole-v1", seed, 60)[30:])) for seed in (0, 1, 2)]
    assert sorted(means)[1] > 300.0, means


@pytest.mark.slow
def test_the_defaults_learn_without_a_published_threshold() -> None:
    """The same on a CartPole that publishes no threshold (the adaptive threshold), over 200 episodes: the
    median of seeds 0-2 averages near the cap over episodes 150-200. Its ``TimeLimit`` wrapper publishes
    the limit (read without a spec), so the best return is known (500, the return ceiling: docs/design.md,
    "The defaults"): seeds 0-2 average 480.6, 500 and 500 there. Before the wrapper was read, seed 0 stayed
    on a plateau model (about 60) for 200 episodes.
    """
    means = []
    for seed in (0, 1, 2):
        env = TimeLimit(_UnpublishedCartPole(), max_episode_steps=500)
        assert env.spec is None
        means.append(float(np.mean(_default_returns(env, seed, 200)[150:])))
    assert sorted(means)[1] > 400.0, means
