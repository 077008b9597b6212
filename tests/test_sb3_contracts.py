"""The Stable-Baselines3 contracts that SB3's own tests check on DQN, as QIGMN and IGMNPlanner keep them.

Each contract is tested on both algorithms: QIGMN on CartPole-v1, IGMNPlanner on MountainCar-v0. Where
their scope differs from DQN's by design (Discrete actions only, and Box, Discrete, MultiDiscrete or
MultiBinary observations, the planner Box ones only: others are refused with a TypeError naming the
space; no torch parameters; the CPU only) the test checks the designed behaviour.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Callable, Mapping
from copy import deepcopy
from pathlib import Path
from typing import Any
from unittest import mock

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from sb3_qigmn import QIGMN, IGMNPlanner, IGMNPolicy, LIFOReplayBuffer, PlannerPolicy
from sb3_qigmn.common import StackAlgorithm

# name -> (algorithm, its env, its policy class)
ALGOS: dict[str, tuple[type[StackAlgorithm], str, type]] = {
    "QIGMN": (QIGMN, "CartPole-v1", IGMNPolicy),
    "IGMNPlanner": (IGMNPlanner, "MountainCar-v0", PlannerPolicy),
}
both = pytest.mark.parametrize("name", list(ALGOS))


# A short stack for QIGMN: a default model that balances keeps its whole episode on the stack (500 steps),
# and the contracts about learning need passes within a few hundred steps.
MAKE_KWARGS: dict[str, dict[str, Any]] = {"QIGMN": {"buffer_size": 50}, "IGMNPlanner": {}}


def make(name: str, env: Any = None, **kwargs: Any) -> StackAlgorithm:
    cls, env_id, _ = ALGOS[name]
    return cls(env=env_id if env is None else env, **{"seed": 0, **MAKE_KWARGS[name], **kwargs})


def trained(name: str, steps: int = 300, **kwargs: Any) -> StackAlgorithm:
    """A model after ``steps`` of learning, queried once: the planner replans lazily at a query, so its
    state is then settled until it learns again."""
    model = make(name, **kwargs).learn(steps)
    model.predict(probe(model, n=1), deterministic=True)
    return model


def probe(model: StackAlgorithm, n: int = 64, seed: int = 0) -> np.ndarray:
    """``n`` observations spread over the observation box (huge or infinite bounds cut to +-2)."""
    space = model.observation_space
    low = np.where(np.abs(space.low) < 1e6, space.low, -2.0)
    high = np.where(np.abs(space.high) < 1e6, space.high, 2.0)
    return np.random.default_rng(seed).uniform(low, high, size=(n, *space.shape)).astype(space.dtype)


def greedy(model: Any, obs: np.ndarray) -> np.ndarray:
    return model.predict(obs, deterministic=True)[0]


def same_state(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Same keys in the same order, tensors of the same dtype and values, Python values equal."""
    if list(a) != list(b):
        return False
    for key, va in a.items():
        vb = b[key]
        if isinstance(va, th.Tensor) != isinstance(vb, th.Tensor):
            return False
        if isinstance(va, th.Tensor):
            if va.dtype != vb.dtype or not np.array_equal(va.numpy(), vb.numpy(), equal_nan=True):
                return False
        elif type(va) is not type(vb) or va != vb:
            return False
    return True


def without(state: Mapping[str, Any], key: str) -> dict[str, Any]:
    return {k: v for k, v in state.items() if k != key}


def model_of(model: StackAlgorithm) -> Any:
    """The object the policy acts with (the estimator or the planner)."""
    return model.policy.igmn if isinstance(model, QIGMN) else model.policy.planner


def fitted_arrays(model: StackAlgorithm) -> dict[str, np.ndarray]:
    if isinstance(model, QIGMN):
        igmn = model.igmn
        return {"means_": igmn.means_, "precisions_": igmn.precisions_, "sp_": igmn.sp_}
    planner = model.planner
    arrays = {"values_": planner.values_, "q_grid_": planner.q_grid_, "visits_": planner.visits_}
    arrays.update({f"models.{a}.means_": m.means_ for a, m in enumerate(planner.models)})
    return arrays


class LineEnv(gym.Env):
    """A bounded 1-D Box and two actions: another env's model for set_parameters."""

    observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        return np.full(1, self.t / 10, np.float32), 1.0, self.t >= 10, False, {}


class SpaceEnv(gym.Env):
    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        return self.observation_space.sample(), 0.0, False, False, {}


# ---------------------------------------------------------------------------
# save / load
# ---------------------------------------------------------------------------
@both
def test_save_load_round_trip_without_env(tmp_path: Path, name: str) -> None:
    model = trained(name)
    obs = probe(model)
    model.save(tmp_path / "model")
    loaded = type(model).load(tmp_path / "model.zip")
    assert loaded.env is None and loaded.get_env() is None
    assert same_state(loaded.policy.state_dict(), model.policy.state_dict())
    for key, array in fitted_arrays(model).items():
        np.testing.assert_array_equal(fitted_arrays(loaded)[key], array, err_msg=key)
    np.testing.assert_array_equal(greedy(loaded, obs), greedy(model, obs))
    assert loaded.num_timesteps == model.num_timesteps == 300
    if isinstance(model, QIGMN):
        assert (loaded.buffer_size, loaded.replay_order, loaded.gamma) == (model.buffer_size, "random", 0.99)
    else:
        assert loaded.planner_kwargs == model.planner_kwargs


@both
def test_load_with_env_continues_learning(tmp_path: Path, name: str) -> None:
    model = trained(name)
    obs = probe(model)
    model.save(tmp_path / "model")
    env = make_vec_env(ALGOS[name][1], n_envs=1, seed=1)
    loaded = type(model).load(tmp_path / "model.zip", env=env)
    assert loaded.get_env() is env
    np.testing.assert_array_equal(greedy(loaded, obs), greedy(model, obs))
    before = deepcopy(loaded.policy.state_dict())
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps == 400
    assert not same_state(loaded.policy.state_dict(), before)


@both
def test_save_exclude_include_and_custom_objects(tmp_path: Path, name: str) -> None:
    model = make(name, verbose=2)
    model.save(tmp_path / "model", exclude=["verbose"])
    assert type(model).load(tmp_path / "model.zip").verbose == 0
    model.save(tmp_path / "model", exclude=["verbose"], include=["verbose"])
    loaded = type(model).load(tmp_path / "model.zip", custom_objects={"gamma": 0.5, "dummy": 1.0})
    assert loaded.verbose == 2 and loaded.gamma == 0.5 and not hasattr(loaded, "dummy")


@both
def test_compiled_policy_saves_and_loads(tmp_path: Path, name: str) -> None:
    model = trained(name, steps=100)
    state = deepcopy(model.policy.state_dict())
    model.policy = th.compile(model.policy)  # type: ignore[assignment]
    model.save(tmp_path / "model")
    assert same_state(type(model).load(tmp_path / "model.zip").policy.state_dict(), state)


@both
def test_replay_buffer_save_load(tmp_path: Path, name: str) -> None:
    # buffer_size 50: QIGMN's stack still holds the unfinished episode; the planner's is always popped
    model = trained(name, steps=130, **({"buffer_size": 50} if name == "QIGMN" else {}))
    old = deepcopy(model.replay_buffer)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    model.replay_buffer = None  # type: ignore[assignment]
    model.load_replay_buffer(tmp_path / "buffer.pkl")
    buf = model.replay_buffer
    assert isinstance(buf, LIFOReplayBuffer) and buf.device == model.device
    for attr in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts", "env_pos"):
        np.testing.assert_array_equal(getattr(buf, attr), getattr(old, attr), err_msg=attr)
    assert buf.order == old.order and buf.size() == old.size()
    if name == "QIGMN":
        assert buf.size() > 0
    model.learn(100, reset_num_timesteps=False)
    assert model.num_timesteps == 230


# ---------------------------------------------------------------------------
# get_parameters / set_parameters
# ---------------------------------------------------------------------------
@both
def test_get_parameters_carries_the_model(name: str) -> None:
    model = trained(name)
    params = model.get_parameters()
    assert list(params) == ["policy"]
    assert same_state(params["policy"], model.policy.state_dict())
    prefix = "igmn." if name == "QIGMN" else "planner."
    own = {"prior_weights"} if name == "QIGMN" else set()  # the default prior's W, beside the estimator
    assert params["policy"] and all(key.startswith(prefix) or key in own for key in params["policy"])


@both
@pytest.mark.parametrize("source", ["dict", "path"])
def test_set_parameters_transfers_the_model(tmp_path: Path, name: str, source: str) -> None:
    model = trained(name)
    obs = probe(model)
    target = trained(name, steps=150, seed=7)
    assert not same_state(target.policy.state_dict(), model.policy.state_dict())
    if source == "dict":
        target.set_parameters(model.get_parameters())
    else:
        model.save(tmp_path / "model")
        target.set_parameters(str(tmp_path / "model.zip"))
    assert same_state(target.policy.state_dict(), model.policy.state_dict())
    np.testing.assert_array_equal(greedy(target, obs), greedy(model, obs))
    assert model_of(target) is not model_of(model)  # a copy, not the same object
    state = deepcopy(model.policy.state_dict())
    target.learn(50)  # shares no array with the source
    assert same_state(model.policy.state_dict(), state)
    assert not same_state(target.policy.state_dict(), state)


def _mismatched(name: str, case: str, params: dict[str, Any]) -> tuple[dict[str, Any], type[Exception], str]:
    """(the parameters, the error SB3/torch raises on them, a pattern of its message)."""
    state = params["policy"]
    if case == "other_env":
        return make(name, env=LineEnv()).get_parameters(), RuntimeError, "Error.s. in loading state_dict"
    if case == "other_algo":
        other = "IGMNPlanner" if name == "QIGMN" else "QIGMN"
        return make(other).get_parameters(), RuntimeError, "Missing key.s.*Unexpected key.s."
    if case == "missing_key":
        dropped = next(k for k in state if k.endswith("means_"))
        return {"policy": {k: v for k, v in state.items() if k != dropped}}, RuntimeError, "Missing key"
    if case == "extra_key":
        return {"policy": {**state, "bogus.entry": th.zeros(3)}}, RuntimeError, "Unexpected key.*bogus.entry"
    if case == "invalid_object":
        return {"not_an_object": {}, "policy": state}, ValueError, "invalid object name"
    assert case == "missing_object"
    return {}, ValueError, "Names of parameters do not match"


@both
@pytest.mark.parametrize(
    "case", ["other_env", "other_algo", "missing_key", "extra_key", "invalid_object", "missing_object"]
)
def test_set_parameters_with_a_mismatched_state_raises_and_leaves_the_model(name: str, case: str) -> None:
    model = trained(name)
    obs = probe(model)
    acts, attached = greedy(model, obs), model_of(model)
    before = deepcopy(model.policy.state_dict())
    params, error, match = _mismatched(name, case, deepcopy(model.get_parameters()))
    with pytest.raises(error, match=match):
        model.set_parameters(params, exact_match=True)
    assert model_of(model) is attached
    assert same_state(model.policy.state_dict(), before)
    np.testing.assert_array_equal(greedy(model, obs), acts)


@both
def test_set_parameters_exact_match_false_takes_a_partial_dict(name: str) -> None:
    model = trained(name)
    obs = probe(model)
    state = deepcopy(model.policy.state_dict())
    # A count of the estimator's, which the actions do not read.
    counter = next(key for key in state if key.endswith("n_repaired_"))
    assert isinstance(state[counter], int)
    partial = {"policy": {counter: state[counter] + 7}}
    with pytest.raises(RuntimeError, match="Missing key"):
        model.set_parameters(partial, exact_match=True)
    assert same_state(model.policy.state_dict(), state)
    model.set_parameters(partial, exact_match=False)
    after = model.policy.state_dict()
    assert after[counter] == state[counter] + 7
    assert same_state(without(after, counter), without(state, counter))

    # SB3's own pattern: every entry but the last from another state; the last one stays
    other_model = trained(name, steps=150, seed=7)
    other, current = other_model.policy.state_dict(), deepcopy(model.policy.state_dict())
    last = counter
    assert other[last] != current[last]  # the + 7 above
    model.set_parameters({"policy": without(other, last)}, exact_match=False)
    after = model.policy.state_dict()
    assert after[last] == current[last]
    assert same_state(without(after, last), without(other, last))
    np.testing.assert_array_equal(greedy(model, obs), greedy(other_model, obs))


@both
def test_set_parameters_exact_match_false_ignores_extra_keys_and_checks_the_whole(name: str) -> None:
    model = trained(name)
    state = deepcopy(model.policy.state_dict())
    model.set_parameters({"policy": {"bogus.entry": th.zeros(2)}}, exact_match=False)
    assert same_state(model.policy.state_dict(), state)
    # a partial dict that makes the whole state inconsistent (means one dim short) is refused
    key = next(k for k in state if k.endswith("means_"))
    with pytest.raises(RuntimeError, match="shape"):
        model.set_parameters({"policy": {key: state[key][..., :-1]}}, exact_match=False)
    assert same_state(model.policy.state_dict(), state)


# ---------------------------------------------------------------------------
# the policy on its own
# ---------------------------------------------------------------------------
@both
def test_policy_save_and_load_predicts_on_its_own(tmp_path: Path, name: str) -> None:
    model = trained(name)
    obs = probe(model)
    policy_class = ALGOS[name][2]
    assert type(model.policy) is policy_class
    model.policy.save(tmp_path / "policy.pkl")
    policy = policy_class.load(tmp_path / "policy.pkl")
    assert type(policy) is policy_class and policy is not model.policy
    assert same_state(policy.state_dict(), model.policy.state_dict())
    actions, state = policy.predict(obs, deterministic=True)
    assert state is None
    np.testing.assert_array_equal(actions, greedy(model, obs))
    single, _ = policy.predict(obs[0], deterministic=True)
    assert isinstance(single, np.ndarray) and single.shape == () and single == actions[0]


@both
def test_policy_load_state_dict_round_trip(name: str) -> None:
    model, other = trained(name), trained(name, steps=150, seed=7)
    obs = probe(model)
    result = other.policy.load_state_dict(model.policy.state_dict())
    assert list(result.missing_keys) == [] and list(result.unexpected_keys) == []
    np.testing.assert_array_equal(greedy(other.policy, obs), greedy(model, obs))


# ---------------------------------------------------------------------------
# predict
# ---------------------------------------------------------------------------
@both
def test_predict_return_types_and_shapes(name: str) -> None:
    model = trained(name, steps=100)
    env = gym.make(ALGOS[name][1])
    obs, _ = env.reset(seed=0)
    for exploration_rate, deterministic in [(model.exploration_rate, True), (1.0, False)]:
        model.exploration_rate = exploration_rate
        action, state = model.predict(obs, deterministic=deterministic)
        assert isinstance(action, np.ndarray) and action.shape == () and state is None
        assert np.issubdtype(action.dtype, np.integer) and env.action_space.contains(action)
        env.step(action)  # a gymnasium env takes it as it is

        batch = probe(model, n=5)
        actions, _ = model.predict(batch, deterministic=deterministic)
        assert isinstance(actions, np.ndarray) and actions.shape == (5,)
        assert all(env.action_space.contains(a) for a in actions)

        vec_env = make_vec_env(ALGOS[name][1], n_envs=3, seed=0)
        vec_obs = vec_env.reset()
        actions, _ = model.predict(vec_obs, deterministic=deterministic)
        assert isinstance(actions, np.ndarray) and actions.shape == (3,)
        vec_env.step(actions)
    with pytest.raises(ValueError, match="mixing Gym API"):
        model.predict(env.reset())  # type: ignore[arg-type]


@both
def test_deterministic_predict_is_repeatable_and_greedy(name: str) -> None:
    model = trained(name, steps=200)
    obs = probe(model, n=256)
    q_greedy = model.policy.q_values(obs.reshape(len(obs), -1)).argmax(axis=1)
    model.exploration_rate = 1.0
    first, second = greedy(model, obs), greedy(model, obs)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first, q_greedy)
    assert (model.predict(obs, deterministic=False)[0] != first).any()  # epsilon = 1 does explore


@both
def test_seeded_runs_are_identical(name: str) -> None:
    def run(seed: int) -> tuple[dict[str, Any], list[np.ndarray], list[np.ndarray]]:
        model = make(name, seed=seed, exploration_initial_eps=0.5, exploration_final_eps=0.2).learn(300)
        env = model.get_env()
        assert env is not None
        obs, actions, rewards = env.reset(), [], []
        for _ in range(50):
            action, _ = model.predict(obs, deterministic=False)
            obs, reward, _, _ = env.step(action)
            actions.append(action)
            rewards.append(reward)
        return model.policy.state_dict(), actions, rewards

    state_a, actions_a, rewards_a = run(3)
    state_b, actions_b, rewards_b = run(3)
    assert same_state(state_a, state_b)
    np.testing.assert_array_equal(actions_a, actions_b)
    np.testing.assert_array_equal(rewards_a, rewards_b)
    state_c, actions_c, _ = run(4)
    assert not same_state(state_a, state_c) or not np.array_equal(actions_a, actions_c)


# ---------------------------------------------------------------------------
# device
# ---------------------------------------------------------------------------
@both
@pytest.mark.parametrize("device", ["cpu", "auto", th.device("cpu")])
def test_model_and_policy_devices_agree(name: str, device: Any) -> None:
    model = make(name, device=device)
    assert model.device == model.policy.device == th.device("cpu")


@both
def test_set_training_mode_switches_the_policy_and_its_modules(name: str) -> None:
    """The policy skips the module walk when the mode is unchanged; a change must still reach every module."""
    model = make(name)
    child = th.nn.Identity()
    model.policy.add_module("probe", child)  # a module of the policy, as a user's subclass might add
    for mode in (True, True, False, False, True):
        model.policy.set_training_mode(mode)
        assert model.policy.training is mode and child.training is mode
    model.learn(20)  # SB3's collect_rollouts puts it in evaluation mode
    assert model.policy.training is False and child.training is False


@both
@pytest.mark.parametrize("device", ["cuda", "cuda:0", th.device("cuda"), "mps"])
def test_a_non_cpu_device_is_ignored_with_a_warning(tmp_path: Path, name: str, device: Any) -> None:
    with pytest.warns(UserWarning, match=f"{name} runs in numpy on the CPU: device=.* is ignored"):
        model = make(name, device=device)
    assert model.device == model.policy.device == th.device("cpu")
    model.learn(20)
    model.save(tmp_path / "model")
    if str(device) != "mps":  # SB3's load maps the saved tensors to "mps" first (torch.load), as for DQN
        with pytest.warns(UserWarning, match="is ignored"):
            loaded = type(model).load(tmp_path / "model.zip", device=device)
        assert loaded.device == loaded.policy.device == th.device("cpu")


# ---------------------------------------------------------------------------
# callbacks
# ---------------------------------------------------------------------------
@both
@pytest.mark.parametrize("threshold", [-1e9, 1e9])
def test_eval_checkpoint_and_stop_on_reward_threshold(tmp_path: Path, name: str, threshold: float) -> None:
    model = make(name)
    stop = StopTrainingOnRewardThreshold(reward_threshold=threshold)
    evaluate = EvalCallback(
        gym.make(ALGOS[name][1]),
        callback_on_new_best=stop,
        n_eval_episodes=1,
        eval_freq=100,
        best_model_save_path=str(tmp_path / "best"),
        log_path=str(tmp_path / "eval"),
        warn=False,
    )
    checkpoint = CheckpointCallback(save_freq=100, save_path=str(tmp_path / "checkpoints"))
    model.learn(300, callback=[checkpoint, evaluate])
    stops = threshold < 0  # the first evaluation is a new best; it reaches -1e9, never 1e9
    assert model.num_timesteps == (100 if stops else 300)
    assert evaluate.evaluations_timesteps == ([100] if stops else [100, 200, 300])
    assert np.isfinite(evaluate.last_mean_reward)
    logged = np.load(tmp_path / "eval" / "evaluations.npz")["timesteps"]
    np.testing.assert_array_equal(logged, evaluate.evaluations_timesteps)
    best = type(model).load(tmp_path / "best" / "best_model.zip")
    assert best.predict(probe(model, n=3), deterministic=True)[0].shape == (3,)
    saved = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert saved == (["rl_model_100_steps.zip"] if stops else [f"rl_model_{n}_steps.zip" for n in (100, 200, 300)])
    first = type(model).load(tmp_path / "checkpoints" / "rl_model_100_steps.zip")
    assert first.num_timesteps == 100


class HookRecorder(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.calls: dict[str, int] = dict.fromkeys(
            ["training_start", "rollout_start", "step", "rollout_end", "training_end"], 0
        )
        self.missing_locals: set[str] = set()

    def _on_training_start(self) -> None:
        self.calls["training_start"] += 1

    def _on_rollout_start(self) -> None:
        self.calls["rollout_start"] += 1

    def _on_step(self) -> bool:
        self.calls["step"] += 1
        self.missing_locals |= {"new_obs", "rewards", "dones", "infos", "actions"} - set(self.locals)
        return True

    def _on_rollout_end(self) -> None:
        self.calls["rollout_end"] += 1

    def _on_training_end(self) -> None:
        self.calls["training_end"] += 1


@both
def test_a_custom_callbacks_hooks_are_all_called(name: str) -> None:
    model = make(name)
    recorder = HookRecorder()
    model.learn(150, callback=recorder)
    calls = recorder.calls
    assert calls["training_start"] == calls["training_end"] == 1
    assert calls["step"] == recorder.n_calls == recorder.num_timesteps == model.num_timesteps == 150
    assert calls["rollout_start"] == calls["rollout_end"] >= 1
    assert recorder.model is model and recorder.training_env is model.get_env()
    assert not recorder.missing_locals
    assert model.observation_space.contains(recorder.locals["new_obs"][0])


class ReadyStacks(BaseCallback):
    """Records, at each step's callback (before that step's transition is stored), how many stacks are
    ready but not yet learned, and how many rollouts have started."""

    def __init__(self) -> None:
        super().__init__()
        self.ready: list[int] = []
        self.rollouts = 0

    def _on_rollout_start(self) -> None:
        self.rollouts += 1

    def _on_step(self) -> bool:
        self.ready.append(len(self.model.replay_buffer.ready_envs()))
        return True


@both
@pytest.mark.parametrize("n_envs", [1, 2])
def test_every_ready_stack_is_learned_before_the_next_action(name: str, n_envs: int) -> None:
    # The stacks are learned after every env step although one rollout runs the whole budget: a stack
    # that its episode's end made ready is learned before the next action is chosen.
    env = make_vec_env(lambda: gym.wrappers.TimeLimit(gym.make(ALGOS[name][1]), 40), n_envs=n_envs, seed=0)
    model = make(name, env=env)
    recorder = ReadyStacks()
    model.learn(201, callback=recorder)
    assert len(recorder.ready) == -(-201 // n_envs) and max(recorder.ready) == 0
    assert recorder.rollouts == 1 and len(model.ep_info_buffer) >= 2 * n_envs  # episodes ended mid-rollout
    assert model._n_updates > 0
    # learn(n) stops where SB3 stops with train_freq=(1, "step"): the first step with num_timesteps >= n
    assert model.num_timesteps == n_envs * -(-201 // n_envs)
    model.learn(10, reset_num_timesteps=False)  # a second call runs to its own budget
    assert model.num_timesteps == n_envs * -(-201 // n_envs) + n_envs * -(-10 // n_envs)


class StopAtOnce(BaseCallback):
    def __init__(self, value: Any) -> None:
        super().__init__()
        self.value = value

    def _on_step(self) -> bool:
        return self.value


@both
@pytest.mark.parametrize("value", [False, np.bool_(False), th.tensor(False)], ids=["bool", "np.bool_", "tensor"])
def test_a_callback_returning_false_stops_training(name: str, value: Any) -> None:
    model = make(name)
    callback = StopAtOnce(value)
    model.learn(50, callback=callback)
    assert callback.n_calls == 1 and model.num_timesteps == 1


@both
def test_checkpoint_with_replay_buffer_and_vecnormalize(tmp_path: Path, name: str) -> None:
    venv = DummyVecEnv([lambda: gym.make(ALGOS[name][1])])
    env = VecNormalize(venv, norm_obs=name == "QIGMN")  # the planner's grid needs raw observations
    checkpoint = CheckpointCallback(
        save_freq=100, save_path=str(tmp_path), save_replay_buffer=True, save_vecnormalize=True
    )
    model = make(name, env=env).learn(200, callback=checkpoint)
    # the checkpoint of step 200 is taken at the callback of that step, before its transition is stored
    stats = VecNormalize.load(str(tmp_path / "rl_model_vecnormalize_200_steps.pkl"), venv)
    assert stats.ret_rms.count > 100 and stats.norm_obs == (name == "QIGMN")
    loaded = type(model).load(tmp_path / "rl_model_200_steps.zip", env=stats, force_reset=False)
    assert loaded.num_timesteps == 200 and loaded.get_vec_normalize_env() is stats
    loaded.load_replay_buffer(tmp_path / "rl_model_replay_buffer_200_steps.pkl")
    assert isinstance(loaded.replay_buffer, LIFOReplayBuffer) and loaded.replay_buffer.n_envs == 1
    loaded.learn(50, reset_num_timesteps=False)
    assert loaded.num_timesteps == 250


# ---------------------------------------------------------------------------
# logging
# ---------------------------------------------------------------------------
COMMON_KEYS = {
    "time/total_timesteps",
    "time/episodes",
    "time/fps",
    "time/time_elapsed",
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "rollout/exploration_rate",
    "train/n_updates",
    "igmn/n_components",
}
# train/learning_rate only where the rate is used (separate_q_rate=True), as SB3 logs what it applies.
OWN_KEYS = {"QIGMN": {"train/td_error"}, "IGMNPlanner": {"planner/n_plans"}}


@both
def test_logger_output_keys_csv_and_json(tmp_path: Path, name: str) -> None:
    model = make(name)
    model.set_logger(configure(str(tmp_path), ["csv", "json"]))
    model.learn(450, log_interval=1)
    model.logger.close()
    with open(tmp_path / "progress.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    lines = [json.loads(line) for line in (tmp_path / "progress.json").read_text().splitlines()]
    assert len(rows) == len(lines) == model._episode_num >= 2
    expected = COMMON_KEYS | OWN_KEYS[name]
    assert expected <= set(rows[0])
    assert expected <= set().union(*lines)
    steps = [int(line["time/total_timesteps"]) for line in lines]
    assert steps == sorted(steps) and steps[-1] <= model.num_timesteps
    assert [int(row["time/total_timesteps"]) for row in rows] == steps


@both
def test_tensorboard_run_is_named_after_the_class(tmp_path: Path, name: str) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = make(name, tensorboard_log=str(tmp_path))
    evaluate = EvalCallback(gym.make(ALGOS[name][1]), eval_freq=101, n_eval_episodes=1, warn=False)
    model.learn(303, callback=evaluate)
    acc = EventAccumulator(str(tmp_path / f"{name}_1"))
    acc.Reload()
    assert [event.step for event in acc.Scalars("eval/mean_reward")] == [101, 202, 303]


@both
@pytest.mark.parametrize("stats_window_size", [1, 42])
def test_stats_window_size(name: str, stats_window_size: int) -> None:
    model = make(name, stats_window_size=stats_window_size).learn(10)
    assert model.ep_info_buffer.maxlen == model.ep_success_buffer.maxlen == stats_window_size


@both
def test_learn_with_a_frozen_clock(name: str) -> None:
    with mock.patch("time.time", lambda: 42.0), mock.patch("time.time_ns", lambda: 42):
        model = make(name).learn(50)
    assert model.num_timesteps == 50


# ---------------------------------------------------------------------------
# learn, set_env, several envs
# ---------------------------------------------------------------------------
@both
def test_learn_reset_num_timesteps_false_continues(name: str) -> None:
    model = make(name)
    model.learn(100)
    episodes = model._episode_num
    model.learn(100, reset_num_timesteps=False)
    assert model.num_timesteps == 200 and model._episode_num >= episodes
    model.learn(100)  # reset_num_timesteps=True resets the counters, not the model
    assert model.num_timesteps == 100
    learned = model._n_updates + model.replay_buffer.size()  # each step learned or still on its stack
    assert learned == 300
    if name == "IGMNPlanner":
        assert model.planner.n_learned_ == 300


@both
def test_set_env(tmp_path: Path, name: str) -> None:
    env_id = ALGOS[name][1]
    model = make(name, env=DummyVecEnv([lambda: gym.make(env_id)])).learn(64)
    model.set_env(DummyVecEnv([lambda: gym.make(env_id)]), force_reset=True)
    assert model._last_obs is None
    model.learn(64, reset_num_timesteps=True)
    assert model.num_timesteps == 64
    with pytest.raises(AssertionError):
        model.set_env(make_vec_env(env_id, n_envs=2))
    model.set_env(model.get_env(), force_reset=False)
    assert model._last_obs is not None
    model.learn(64, reset_num_timesteps=False)
    assert model.num_timesteps == 128
    model.save(tmp_path / "model")
    loaded = type(model).load(tmp_path / "model.zip", env=model.get_env(), force_reset=False)
    assert loaded._last_obs is not None
    loaded.learn(64, reset_num_timesteps=False)
    assert loaded.num_timesteps == 192
    two = type(model).load(tmp_path / "model.zip", env=make_vec_env(env_id, n_envs=2))
    assert two.n_envs == two.replay_buffer.n_envs == 2
    two.learn(64)


@both
def test_vec_env_with_several_envs(name: str) -> None:
    env_id = ALGOS[name][1]
    env = make_vec_env(lambda: gym.wrappers.TimeLimit(gym.make(env_id), 30), n_envs=3, seed=0)
    model = make(name, env=env, buffer_size=1) if name == "QIGMN" else make(name, env=env)
    assert model.n_envs == model.replay_buffer.n_envs == 3
    model.learn(150)
    assert model.num_timesteps == 150
    # a stack of depth 1: every transition of every env is learned at the step that collects it, unless it
    # is under way at a restart (QIGMN._restart: another model's episode); nothing stays pending
    dropped = getattr(model, "_n_dropped", 0)  # the planner learns every transition
    assert model._n_updates + dropped == model.num_timesteps and model.replay_buffer.size() == 0
    assert model.logger.name_to_value["train/n_updates"] == model._n_updates
    assert model.predict(env.reset(), deterministic=True)[0].shape == (3,)
    assert len(model.ep_info_buffer) >= 3  # the time limit ended episodes in every env


# ---------------------------------------------------------------------------
# LIFOReplayBuffer and TimeLimit.truncated
# ---------------------------------------------------------------------------
def _add(buf: LIFOReplayBuffer, done: list[bool], infos: list[dict[str, Any]], step: int) -> None:
    n = buf.n_envs
    obs = np.full((n, 1), step, np.float32)
    buf.add(obs, obs + 1, np.zeros((n, 1)), np.ones(n), np.array(done, dtype=float), infos)


@pytest.mark.parametrize(
    "flag",
    [bool, np.bool_, lambda v: np.array([v]), lambda v: np.array([float(v)])],
    ids=["bool", "np.bool_", "bool array (1,)", "float array (1,)"],
)
def test_timelimit_truncated_as_an_array_or_a_bool(flag: Callable[[bool], Any]) -> None:
    buf = LIFOReplayBuffer(4, spaces.Box(-10, 10, (1,)), spaces.Discrete(2), n_envs=2)
    _add(buf, [False, False], [{}, {}], 0)  # no key: not truncated
    _add(buf, [True, True], [{"TimeLimit.truncated": flag(True)}, {"TimeLimit.truncated": flag(False)}], 1)
    np.testing.assert_array_equal(buf.timeouts[:2], [[0, 0], [1, 0]])
    assert list(buf.ready_envs()) == [0, 1]
    truncated_env, terminated_env = buf.pop(0), buf.pop(1)
    np.testing.assert_array_equal(truncated_env.truncated, [True, False])  # newest first
    np.testing.assert_array_equal(truncated_env.terminated, [False, False])  # truncation is not termination
    np.testing.assert_array_equal(terminated_env.terminated, [True, False])


def test_buffer_extend_takes_the_timeouts_rows_as_infos() -> None:
    # SB3's pattern: infos = [[{"TimeLimit.truncated": row}] for row in buffer.timeouts], each row of shape (1,)
    source = LIFOReplayBuffer(5, spaces.Box(-10, 10, (1,)), spaces.Discrete(2))
    for step, truncated in enumerate([False, True, False]):
        _add(source, [truncated], [{"TimeLimit.truncated": truncated}], step)
    target = LIFOReplayBuffer(5, spaces.Box(-10, 10, (1,)), spaces.Discrete(2))
    infos = [[{"TimeLimit.truncated": row}] for row in source.timeouts[:3]]
    assert infos[1][0]["TimeLimit.truncated"].shape == (1,)
    target.extend(
        source.observations[:3], source.next_observations[:3], source.actions[:3], source.rewards[:3],
        source.dones[:3], infos,
    )  # fmt: skip
    np.testing.assert_array_equal(target.timeouts[:3], [[0], [1], [0]])
    np.testing.assert_array_equal(target.observations[:3], source.observations[:3])


# ---------------------------------------------------------------------------
# spaces
# ---------------------------------------------------------------------------
BOX = spaces.Box(-1.0, 1.0, (2,), np.float32)
UNSUPPORTED: list[tuple[str, spaces.Space, spaces.Space, Callable[[spaces.Space, spaces.Space], spaces.Space]]] = [
    ("Tuple obs", spaces.Tuple((spaces.Discrete(3), BOX)), spaces.Discrete(2), lambda o, a: o),
    ("Dict obs", spaces.Dict({"a": BOX, "b": BOX}), spaces.Discrete(2), lambda o, a: o),
    ("image obs", spaces.Box(0, 255, (3, 16, 16), np.uint8), spaces.Discrete(2), lambda o, a: o),
    ("Box action", BOX, spaces.Box(-2.0, 2.0, (1,), np.float32), lambda o, a: a),
    ("MultiDiscrete action", BOX, spaces.MultiDiscrete([2, 2]), lambda o, a: a),
    ("MultiBinary action", BOX, spaces.MultiBinary(3), lambda o, a: a),
    # SB3 passes the action index 0..n-1 to the env as it is: an action space from -1 got the wrong actions.
    ("Discrete action from -1", BOX, spaces.Discrete(3, start=-1), lambda o, a: a),
]


@both
@pytest.mark.parametrize(("label", "obs_space", "action_space", "named"), UNSUPPORTED, ids=[u[0] for u in UNSUPPORTED])
def test_unsupported_spaces_raise_a_type_error_naming_the_space(
    name: str, label: str, obs_space: spaces.Space, action_space: spaces.Space, named: Callable
) -> None:
    with pytest.raises(TypeError, match=re.escape(str(named(obs_space, action_space)))):
        ALGOS[name][0](env=SpaceEnv(obs_space, action_space))


@both
def test_a_vec_env_of_an_unsupported_space_is_refused_too(name: str) -> None:
    venv: VecEnv = DummyVecEnv([lambda: SpaceEnv(spaces.Tuple((spaces.Discrete(5),)), spaces.Discrete(2))])
    with pytest.raises(TypeError, match=re.escape("Tuple(Discrete(5))")):
        ALGOS[name][0](env=venv)


# DQN reads these one-hot (SB3's preprocess_obs), and so does QIGMN; the planner's grid spans a Box's bounds.
ENCODED = [spaces.Discrete(3), spaces.MultiDiscrete([2, 3]), spaces.MultiBinary(4)]


@pytest.mark.parametrize("obs_space", ENCODED, ids=str)
def test_the_planner_refuses_the_observations_qigmn_reads_as_indicators(obs_space: spaces.Space) -> None:
    with pytest.raises(TypeError, match=re.escape(str(obs_space)) + ".*use QIGMN"):
        IGMNPlanner(env=SpaceEnv(obs_space, spaces.Discrete(2)))
    with pytest.raises(TypeError, match=re.escape(str(obs_space))):
        PlannerPolicy(obs_space, spaces.Discrete(2))
