"""QIGMN as a Stable-Baselines3 algorithm (issue 3, acceptance 1)."""

from __future__ import annotations

import glob
import inspect
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

from sb3_qigmn import IGMN, QIGMN, IGMNPolicy, LIFOReplayBuffer
from sb3_qigmn.episode_control import EpisodeControl, RandomPrior
from sb3_qigmn.evaluation import EpisodeRecorder

# The paper's loop without the default recipe's extras: the newest-first pass, no prior, no episode
# control, no target bounds (the tests that do not set q_init give 0.0: "auto" rebuilds the first model).
# The tests of the pass and of the target rule pin it, so they test those mechanisms alone.
PAPER_LOOP: dict[str, Any] = {"replay_order": "lifo", "episode_control": None, "prior": None, "q_clip": None}


class ChainEnv(gym.Env):
    """obs = [t / 10]; the reward of step t (t = 1, 2, ...) is t; terminates after ``length`` steps.

    ``bad_at`` makes the ``bad_at``-th step since construction return a NaN observation
    (``bad="obs"``) or an inf reward.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, length: int = 5, bad_at: int | None = None, bad: str = "obs") -> None:
        self.observation_space = spaces.Box(-1.0, 10.0, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.length, self.bad_at, self.bad = length, bad_at, bad
        self.t = self.total_steps = 0
        self.actions: list[int] = []  # every action taken, in order

    def _obs(self) -> np.ndarray:
        return np.array([self.t / 10.0], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        self.total_steps += 1
        self.actions.append(int(action))
        obs, reward = self._obs(), float(self.t)
        if self.total_steps == self.bad_at:
            if self.bad == "obs":
                obs[0] = np.nan
            else:
                reward = math.inf
        return obs, reward, self.t >= self.length, False, {}


class CostEnv(gym.Env):
    """Pays -1 per step (a task that pays costs); terminates after ``goal_at`` steps (None: never), and
    its spec publishes ``reward_threshold`` -5 (make it with ``TimeLimit``, as gymnasium does)."""

    metadata: dict[str, Any] = {"render_modes": []}
    spec = gym.envs.registration.EnvSpec("sb3_qigmn_test/Cost-v0", reward_threshold=-5.0, max_episode_steps=20)

    def __init__(self, goal_at: int | None = None) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.goal_at, self.t = goal_at, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        return np.zeros(1, np.float32), -1.0, self.t == self.goal_at, False, {}


def _cost_task(goal_at: int | None = None, n_envs: int = 1) -> DummyVecEnv:
    return make_vec_env(lambda: TimeLimit(CostEnv(goal_at), 20), n_envs=n_envs)  # Monitor: the returns


class EpisodeCountingEnv(gym.Env):
    """A one-dim zero observation and two actions; counts its episodes (the first is 0) and their steps, so a
    subclass's rewards and ends can follow a schedule."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.episodes, self.t = -1, 0  # counted at each reset

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.episodes, self.t = self.episodes + 1, 0
        return np.zeros(1, np.float32), {}


class FarThresholdEnv(EpisodeCountingEnv):
    """Pays +1 per step, and +0.5 per step in every other episode (a task that pays rewards, with no one rate
    a step, so QIGMN reads no return ceiling); its spec publishes a ``reward_threshold`` (1000) that no episode of its
    time limit (5 steps, with ``TimeLimit``) can reach."""

    spec = gym.envs.registration.EnvSpec("sb3_qigmn_test/FarThreshold-v0", reward_threshold=1000.0, max_episode_steps=5)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        return np.zeros(1, np.float32), 0.5 if self.episodes % 2 else 1.0, False, False, {}


class SpaceEnv(gym.Env):
    """An env with arbitrary spaces, for the bad-input checks."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        return self.observation_space.sample(), 0.0, True, False, {}


def _record(model: QIGMN) -> tuple[list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
    """Wrap the estimator's learn/recall to record every learned vector and every recall."""
    learned: list[np.ndarray] = []
    recalled: list[tuple[np.ndarray, np.ndarray]] = []
    igmn = model.igmn
    learn, recall = igmn.learn, igmn.recall

    def recording_learn(x: np.ndarray, check_input: bool = True) -> IGMN:
        learned.append(np.array(x))
        return learn(x, check_input=check_input)

    def recording_recall(x_in: np.ndarray, n_inputs: int | None = None, **kw: Any) -> Any:
        out = recall(x_in, n_inputs, **kw)
        if np.ndim(x_in) == 1:
            recalled.append((np.array(x_in), np.array(out)))
        return out

    igmn.learn, igmn.recall = recording_learn, recording_recall  # type: ignore[method-assign]
    return learned, recalled


# ---------------------------------------------------------------------------
# Construction forms
# ---------------------------------------------------------------------------
def test_env_id_as_first_argument() -> None:
    model = QIGMN("CartPole-v1", seed=0)
    assert model.policy_class is IGMNPolicy and model.n_envs == 1
    model.learn(300)


def test_sb3_positional_form() -> None:
    model = QIGMN("IGMNPolicy", gym.make("CartPole-v1"), seed=0).learn(200)
    assert isinstance(model.policy, IGMNPolicy)


def test_zoo_keyword_form_with_schedule() -> None:
    env = make_vec_env("CartPole-v1", n_envs=1, seed=0)
    seen: list[float] = []

    def schedule(progress_remaining: float) -> float:
        seen.append(progress_remaining)
        return 0.2 * progress_remaining

    model = QIGMN(env=env, policy="IGMNPolicy", learning_rate=schedule, buffer_size=50, separate_q_rate=True, seed=0)
    model.learn(400)
    assert seen and min(seen) < 0.5  # called as training progressed
    assert model.igmn is not None and model.igmn.alpha == pytest.approx(0.2 * min(seen[1:]), rel=0.5)


def test_unknown_policy_name_with_env() -> None:
    with pytest.raises(ValueError, match="Policy 'MlpPolicy' unknown"):
        QIGMN("MlpPolicy", "CartPole-v1")


# ---------------------------------------------------------------------------
# Learning smoke runs
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("n_envs", [1, 2])
def test_learn_with_truncation(n_envs: int) -> None:
    env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=0, env_kwargs={"max_episode_steps": 20})
    # The defaults' control without the unreached-threshold switch: with 20 steps 475 is out of reach, and
    # the switch would keep models (a kept model learns nothing); this counts the learning of unkept ones.
    control = {"freeze_threshold": 475.0, "freeze_window": 1, "span_tolerance": 0.1, "restart_episodes": 1}
    model = QIGMN(env=env, buffer_size=8, seed=0, episode_control={**control, "cut_lost_tries": True})
    model.learn(600)
    assert not model.frozen_ and model.episode_control.freeze_threshold == 475.0
    assert model.num_timesteps >= 600
    assert model._n_updates > 0 and model.igmn.n_components_ >= 1
    # every stored transition is learned exactly once, or dropped with a stack under way at a restart (with
    # several envs); at most one partial stack per env is pending
    assert model._n_updates + model._n_dropped + model.replay_buffer.size() == model.num_timesteps
    assert (model._n_dropped > 0) == (n_envs > 1)


def test_subproc_vec_env() -> None:
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    try:
        model = QIGMN(env=env, seed=0).learn(400)
        assert model._n_updates + model._n_dropped + model.replay_buffer.size() == model.num_timesteps
    finally:
        env.close()


def test_seeded_runs_are_identical() -> None:
    runs = []
    for _ in range(2):
        model = QIGMN("CartPole-v1", seed=3).learn(1500)
        runs.append((model.igmn.means_, model.igmn.precisions_, [ep["r"] for ep in model.ep_info_buffer]))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]
    other = QIGMN("CartPole-v1", seed=4).learn(1500)
    assert [ep["r"] for ep in other.ep_info_buffer] != runs[0][2]


def test_evaluate_policy_and_greedy_predict() -> None:
    model = QIGMN("CartPole-v1", seed=0).learn(1000)
    mean, std = evaluate_policy(model, model.get_env(), n_eval_episodes=3)
    assert 1 <= mean <= 500 and std >= 0
    obs = np.random.default_rng(0).uniform(-0.1, 0.1, size=(16, 4)).astype(np.float32)
    model.exploration_rate = 1.0  # deterministic=True must ignore exploration
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(actions, np.argmax(model.policy.q_values(obs), axis=1))
    single, _ = model.predict(obs[0], deterministic=True)
    assert single.shape == () and single == actions[0]


def test_predict_of_one_observation_is_a_0d_array() -> None:
    """SB3's contract: one observation gives a 0-d ``np.ndarray`` action, greedy or epsilon-greedy."""
    model = QIGMN("CartPole-v1", seed=0).learn(300)
    obs = np.zeros(4, dtype=np.float32)
    greedy = model.predict(obs, deterministic=True)[0]
    assert isinstance(greedy, np.ndarray) and greedy.shape == ()
    model.exploration_rate = 1.0  # every call explores
    np.random.seed(0)
    explored = [model.predict(obs)[0] for _ in range(50)]
    for action in explored:
        assert isinstance(action, np.ndarray) and action.shape == ()
    assert {int(a) for a in explored} == {0, 1}  # really random actions, not the greedy one only
    model.exploration_rate = 0.3  # some calls explore, some act greedily
    for _ in range(20):
        action = model.predict(obs)[0]
        assert isinstance(action, np.ndarray) and action.shape == ()
    batch = model.predict(np.zeros((3, 4), dtype=np.float32))[0]
    assert isinstance(batch, np.ndarray) and batch.shape == (3,)


def test_exploration_is_epsilon_greedy() -> None:
    model = QIGMN("CartPole-v1", seed=0).learn(200)
    obs = np.zeros((4000, 4), dtype=np.float32)
    greedy = model.predict(obs, deterministic=True)[0]
    model.exploration_rate = 0.5
    np.random.seed(0)
    acted = model.predict(obs, deterministic=False)[0]
    # a random action equals the greedy one half the time: expected mismatch rate 0.25
    assert 0.2 < np.mean(acted != greedy) < 0.3


# ---------------------------------------------------------------------------
# The single LIFO pass and the target rule, on a hand-made environment
# ---------------------------------------------------------------------------
def test_lifo_order_and_single_use() -> None:
    env = DummyVecEnv([lambda: ChainEnv(length=5)])
    model = QIGMN(env=env, buffer_size=2, gamma=0.5, exploration_initial_eps=0.0, q_init=0.0, seed=0, **PAPER_LOOP)
    learned, _ = _record(model)
    model.learn(10)  # two episodes of 5 steps; the stack of 2 fills at steps 2 and 4, the episode ends at 5
    states = [round(float(x[0]) * 10) for x in learned]
    assert states == [1, 0, 3, 2, 4] * 2
    assert model._n_updates == 10 and model.replay_buffer.size() == 0


def test_target_goes_in_the_taken_action_slot() -> None:
    chain = ChainEnv(length=5)
    model = QIGMN(
        env=DummyVecEnv([lambda: chain]),
        buffer_size=5,
        exploration_initial_eps=0.5,
        exploration_fraction=1.0,
        q_init=0.0,
        seed=1,
        **PAPER_LOOP,
    )
    learned, _ = _record(model)
    model.learn(20)  # four episodes of 5 steps, one pass each, newest first
    taken = np.array(chain.actions)
    assert len(set(taken.tolist())) == 2  # both actions occur, so a wrong slot would show
    for row, x in enumerate(learned):
        episode, t = divmod(row, 5)[0], 4 - row % 5  # state t/10 is the start of that episode's transition t
        assert round(float(x[0]) * 10) == t
        assert np.flatnonzero(~np.isnan(x[1:])).tolist() == [taken[episode * 5 + t]]


@pytest.mark.parametrize("order", ["fifo", "random"])
def test_other_replay_orders_still_use_each_transition_once(order: str) -> None:
    env = DummyVecEnv([lambda: ChainEnv(length=6)])
    model = QIGMN(env=env, buffer_size=6, seed=0, q_init=0.0, **{**PAPER_LOOP, "replay_order": order})
    learned, _ = _record(model)
    model.learn(6)
    states = [round(float(x[0]) * 10) for x in learned]
    assert sorted(states) == list(range(6))
    if order == "fifo":
        assert states == list(range(6))


def test_target_rule_terminal_and_truncated() -> None:
    """Terminal: target = r.  Truncated by a TimeLimit: target = r + gamma max_a Q(s'), s' the last obs."""
    gamma = 0.5
    env = DummyVecEnv([lambda: TimeLimit(ChainEnv(length=3), max_episode_steps=10)])
    model = QIGMN(env=env, buffer_size=10, gamma=gamma, exploration_initial_eps=0.0, q_init=7.0, seed=0, **PAPER_LOOP)
    learned, recalled = _record(model)
    model.learn(3)  # one episode, terminated at t = 3
    first = learned[0]  # newest first: the terminal transition 2 -> 3 with reward 3
    assert round(float(first[0]) * 10) == 2
    assert np.nansum(first[1:]) == pytest.approx(3.0) and np.isnan(first[1:]).sum() == 1

    env = DummyVecEnv([lambda: TimeLimit(ChainEnv(length=100), max_episode_steps=3)])
    model = QIGMN(env=env, buffer_size=10, gamma=gamma, exploration_initial_eps=0.0, q_init=7.0, seed=0, **PAPER_LOOP)
    learned, recalled = _record(model)
    model.learn(3)  # one episode, truncated at t = 3
    first = learned[0]
    assert round(float(first[0]) * 10) == 2
    pass_recalls = [(s, q) for s, q in recalled if s.shape == (1,)]
    s_next, q_next = pass_recalls[0]
    assert s_next[0] == pytest.approx(0.3)  # the terminal observation, not the reset one
    assert np.nansum(first[1:]) == pytest.approx(3.0 + gamma * q_next.max())
    assert q_next.max() > 0  # the bootstrap term is really there (q_init = 7)
    # and every later transition of the pass bootstraps from the model as just updated
    for x, (s, q) in zip(learned[1:], pass_recalls[1:]):
        t = round(float(x[0]) * 10)
        assert s[0] == pytest.approx((t + 1) / 10)
        assert np.nansum(x[1:]) == pytest.approx(t + 1 + gamma * q.max())


def test_default_q_target_is_r_plus_gamma_max_q_next() -> None:
    """``_q_target`` computed directly: ``r + discount * max Q(s')``, clipped to q_clip, non-finite refused."""
    model = QIGMN("CartPole-v1", seed=0)
    q_next = np.array([1.5, -2.0, 4.25])
    assert model._q_target(3.0, 0.9, q_next) == 3.0 + 0.9 * 4.25
    assert model._q_target(3.0, 0.0, q_next) == 3.0  # terminated: no bootstrap
    assert model._q_target(-1.0, 0.5, np.array([-8.0, -6.0])) == -1.0 + 0.5 * -6.0
    assert isinstance(model._q_target(np.float32(1.0), np.float64(0.5), q_next), float)
    clipped = QIGMN("CartPole-v1", seed=0, q_clip=(0.0, 5.0))
    assert clipped._q_target(3.0, 0.9, q_next) == 5.0  # 6.825 clipped to the high bound
    assert clipped._q_target(-3.0, 0.9, np.array([1.0, 2.0])) == 0.0  # -1.2 clipped to the low bound
    assert clipped._q_target(1.0, 0.9, np.array([1.0, 2.0])) == pytest.approx(2.8)  # inside: unchanged
    with pytest.raises(ValueError, match="non-finite Q-learning target"):
        model._q_target(0.0, 0.9, np.array([np.inf, 0.0]))
    with pytest.raises(ValueError, match="non-finite Q-learning target"):
        clipped._q_target(0.0, 0.9, np.array([np.nan, np.nan]))  # NaN is refused even with clipping


def test_the_pass_learns_what_q_target_returns() -> None:
    """Every learned target is ``_q_target``'s result, on ``r + gamma max Q(s')`` recalled during the pass."""
    gamma = 0.5
    calls: list[tuple[float, float, np.ndarray, float]] = []

    class Recording(QIGMN):
        def _q_target(self, reward: float, discount: float, q_next: np.ndarray) -> float:
            target = super()._q_target(reward, discount, q_next)
            calls.append((float(reward), float(discount), np.array(q_next), target))
            return target

    env = DummyVecEnv([lambda: TimeLimit(ChainEnv(length=4), max_episode_steps=10)])
    kwargs = {"buffer_size": 10, "gamma": gamma, "exploration_initial_eps": 0.0, "q_init": 7.0, "seed": 0}
    model = Recording(env=env, **kwargs, **PAPER_LOOP)
    learned, recalled = _record(model)
    model.learn(4)  # one episode, terminated at t = 4, learned newest first
    pass_recalls = [q for s_, q in recalled if s_.shape == (1,)]
    assert len(calls) == len(learned) == len(pass_recalls) == 4
    for (reward, discount, q_next, target), x, q in zip(calls, learned, pass_recalls):
        t = round(float(x[0]) * 10)
        assert reward == t + 1
        assert discount == (0.0 if t == 3 else gamma)  # the last transition terminated
        np.testing.assert_array_equal(q_next, q)  # the Q of s' recalled in the pass (no prior here)
        assert target == reward + discount * q.max()
        assert np.nansum(x[1:]) == target and np.isnan(x[1:]).sum() == 1


def test_a_subclass_overriding_q_target_changes_what_is_learned() -> None:
    """A constant target: every learned vector holds it, and the recalled Q of the taken action moves toward it."""
    constant = 42.0

    class ConstantTarget(QIGMN):
        def _q_target(self, reward: float, discount: float, q_next: np.ndarray) -> float:
            return constant

    def make(cls: type[QIGMN]) -> QIGMN:
        env = DummyVecEnv([lambda: ChainEnv(length=5)])
        return cls(env=env, buffer_size=5, gamma=0.5, exploration_initial_eps=0.0, q_init=0.0, seed=0, **PAPER_LOOP)

    model, plain = make(ConstantTarget), make(QIGMN)
    states = np.arange(5, dtype=np.float32)[:, None] / 10.0  # the states of one episode, t = 0..4
    before = model.policy.q_values(states)
    np.testing.assert_array_equal(before, plain.policy.q_values(states))  # same start
    learned, _ = _record(model)
    plain_learned, _ = _record(plain)
    # One episode, one pass each, from the same random stream: a fresh model (no prior) ties every action,
    # and training breaks the ties with draws from numpy's global generator.
    model.set_random_seed(0)
    model.learn(5)
    plain.set_random_seed(0)
    plain.learn(5)
    taken = [int(np.flatnonzero(~np.isnan(x[1:]))[0]) for x in learned]
    assert taken == [int(np.flatnonzero(~np.isnan(x[1:]))[0]) for x in plain_learned]  # the same actions
    assert [np.nansum(x[1:]) for x in learned] == [constant] * 5
    assert all(np.nansum(x[1:]) != constant for x in plain_learned)  # the default would not learn it
    order = [round(float(x[0]) * 10) for x in learned]  # the state t of each learned vector
    after = model.policy.q_values(states)
    for t, a in zip(order, taken):
        assert abs(after[t, a] - constant) < abs(before[t, a] - constant)
    plain_after = plain.policy.q_values(states)
    assert np.abs(after[order, taken] - constant).max() < np.abs(plain_after[order, taken] - constant).min()


# ---------------------------------------------------------------------------
# Save / load
# ---------------------------------------------------------------------------
def test_save_load_round_trip(tmp_path: Path) -> None:
    # No episode control: a restart would replace the estimator, and this test follows one estimator.
    model = QIGMN("CartPole-v1", seed=0, buffer_size=100, episode_control=None).learn(1500)
    path = tmp_path / "qigmn.zip"
    model.save(path)
    loaded = QIGMN.load(path, env=make_vec_env("CartPole-v1", n_envs=1, seed=1))
    obs = np.random.default_rng(0).uniform(-0.2, 0.2, size=(32, 4)).astype(np.float32)
    np.testing.assert_array_equal(loaded.policy.q_values(obs), model.policy.q_values(obs))
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(loaded.igmn.precisions_, model.igmn.precisions_)
    assert loaded.policy.igmn is loaded.igmn
    before = loaded.igmn.n_updates_
    loaded.learn(500, reset_num_timesteps=False)
    assert loaded.igmn.n_updates_ > before
    assert not np.array_equal(loaded.policy.q_values(obs), model.policy.q_values(obs))


def test_load_without_env_can_predict(tmp_path: Path) -> None:
    model = QIGMN("CartPole-v1", seed=0).learn(500)
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m.zip")
    obs = np.zeros(4, dtype=np.float32)
    assert loaded.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]


def test_load_gives_back_the_q_clip_tuple(tmp_path: Path) -> None:
    QIGMN("CartPole-v1", seed=0, q_clip=[0, 100]).save(tmp_path / "m")  # SB3 stores it as a JSON list
    assert QIGMN.load(tmp_path / "m.zip").q_clip == (0.0, 100.0)


# ---------------------------------------------------------------------------
# Logging
# ---------------------------------------------------------------------------
def test_logged_keys_csv_and_tensorboard(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = QIGMN("CartPole-v1", seed=0, tensorboard_log=str(tmp_path / "tb"))
    model.learn(2000, log_interval=1)
    events = glob.glob(str(tmp_path / "tb" / "QIGMN_1" / "events.out.tfevents.*"))
    assert events
    acc = EventAccumulator(events[0])
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for key in [
        "rollout/exploration_rate",
        "rollout/ep_rew_mean",
        "igmn/n_components",
        "igmn/components_created",
        "train/td_error",
        "time/fps",
    ]:
        assert key in tags, key

    csv_model = QIGMN("CartPole-v1", seed=0)
    csv_model.set_logger(configure(str(tmp_path / "csv"), ["csv"]))
    csv_model.learn(1000, log_interval=1)
    header = (tmp_path / "csv" / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ["train/n_updates", "train/td_error", "igmn/n_components", "rollout/exploration_rate"]:
        assert key in header, key


def test_progress_bar() -> None:
    QIGMN("CartPole-v1", seed=0).learn(200, progress_bar=True)


# ---------------------------------------------------------------------------
# Paper's freeze-on-threshold trick, and the thaw and restart rules (EpisodeControl)
# ---------------------------------------------------------------------------
def test_freeze_on_threshold_stops_learning_and_exploring() -> None:
    model = QIGMN(
        "CartPole-v1",
        seed=0,
        episode_control={"freeze_threshold": 1.0, "freeze_window": 3},
        exploration_initial_eps=0.5,
    )
    model.learn(300)
    assert model.frozen_ and model.exploration_rate == 0.0
    updates = model.igmn.n_updates_ + model.igmn.n_created_
    model.learn(300, reset_num_timesteps=False)
    assert model.igmn.n_updates_ + model.igmn.n_created_ == updates


def test_default_episode_control_reads_the_env_spec(tmp_path: Path) -> None:
    """``episode_control="auto"``: the published ``reward_threshold``, else the adaptive threshold."""
    model = QIGMN("CartPole-v1", seed=0)
    assert isinstance(model.episode_control, EpisodeControl)
    assert model.episode_control.freeze_threshold == gym.spec("CartPole-v1").reward_threshold == 475.0
    assert model.episode_control.freeze_window == 1 and model.episode_control.restart_episodes == 1
    acrobot = QIGMN("Acrobot-v1", seed=0)
    assert acrobot.episode_control.freeze_threshold == -100.0
    # ChainEnv is made without a spec: no threshold to read, so the adaptive one.
    no_spec = QIGMN(env=make_vec_env(lambda: ChainEnv(length=5), n_envs=1), seed=0)  # Monitor: returns
    assert no_spec.episode_control.freeze_threshold is None and no_spec.episode_control.span_tolerance == 0.1
    no_spec.learn(20)
    no_spec.save(tmp_path / "m.zip")
    loaded = QIGMN.load(tmp_path / "m.zip")  # no env: the saved control, not "auto"
    assert isinstance(loaded.episode_control, EpisodeControl) and loaded.episode_control.freeze_threshold is None
    assert loaded.episode_control.n_restarts == no_spec.episode_control.n_restarts > 0
    with pytest.raises(TypeError, match="QIGMN episode_control must be .* 'auto' or None, got 'Auto'"):
        QIGMN("CartPole-v1", episode_control="Auto")  # type: ignore[arg-type]


def _unpublished_cartpole_id() -> str:
    """CartPole-v1's physics and time limit (500), registered without a ``reward_threshold``."""
    env_id = "sb3_qigmn_test/CartPoleUnpublished-v1"
    if env_id not in gym.registry:
        gym.register(env_id, entry_point=gym.spec("CartPole-v1").entry_point, max_episode_steps=500)
    return env_id


def test_a_constant_reward_and_a_time_limit_give_the_adaptive_threshold_its_ceiling(tmp_path: Path) -> None:
    """CartPole pays +1 a step: with ``spec.max_episode_steps`` 500 the best return is 500, and the
    default (adaptive) control knows it from the first episode on; it survives a save and load."""
    model = QIGMN(_unpublished_cartpole_id(), seed=0)
    assert model.episode_control.freeze_threshold is None and model.episode_control.return_ceiling is None
    model.learn(300)
    assert model.episode_control.return_ceiling == 500.0
    assert model.episode_control.threshold >= 500.0 - 0.1 * 500.0  # the ceiling less a tenth of the span
    model.save(tmp_path / "m.zip")
    loaded = QIGMN.load(tmp_path / "m.zip", env=make_vec_env(_unpublished_cartpole_id(), n_envs=1))
    assert loaded.episode_control.return_ceiling == 500.0 and loaded._reward_rate == 1.0


def test_a_published_threshold_no_episode_reaches_gives_way_on_a_paying_task(capsys: pytest.CaptureFixture) -> None:
    """The defaults (``unreached_episodes=20``): after 20 episodes below the threshold, the adaptive one."""
    model = QIGMN(make_vec_env(lambda: TimeLimit(FarThresholdEnv(), 5)), seed=0, verbose=2)
    model.learn(19 * 5)  # 19 episodes of 5 steps
    assert model.episode_control.freeze_threshold == 1000.0
    model.learn(5, reset_num_timesteps=False)  # the 20th
    assert model.episode_control.freeze_threshold is None
    message = "QIGMN: adaptive at step 100 (no return of 20 reached the published threshold 1000.0)"
    assert message in capsys.readouterr().out


def test_a_published_threshold_above_zero_gives_way_at_once_on_a_task_that_pays_costs(
    capsys: pytest.CaptureFixture,
) -> None:
    """CartPole-v1 with Sutton and Barto's reward (0 a step, -1 at the fall) keeps the published 475, which
    no return of rewards <= 0 reaches: the defaults take the adaptive threshold after the first episode."""
    model = QIGMN(gym.make("CartPole-v1", sutton_barto_reward=True), seed=0, verbose=2)
    model.learn(600)
    assert model.episode_control.freeze_threshold is None
    first = model.ep_info_buffer[0]
    assert first["r"] == -1.0  # the first episode fell (a random linear prior does not hold 600 steps)
    message = (
        f"QIGMN: adaptive at step {first['l']} (the published threshold 475.0 is above any return of rewards <= 0)"
    )
    assert message in capsys.readouterr().out


def test_a_published_threshold_above_the_best_return_reachable_gives_way_after_the_second_episode(
    capsys: pytest.CaptureFixture,
) -> None:
    """CartPole-v1 under a 200-step time limit: +1 a step, so no return exceeds 200 and the published 475 is
    out of reach; the defaults take the adaptive threshold once two episodes have shown the one rate.
    Under its own 500-step limit the threshold stays."""
    model = QIGMN(gym.make("CartPole-v1", max_episode_steps=200), seed=0, verbose=2)
    model.learn(400)
    first, second = model.ep_info_buffer[0], model.ep_info_buffer[1]
    assert model.episode_control.freeze_threshold is None and model.episode_control.return_ceiling == 200.0
    reason = "the published threshold 475.0 is above the best return reachable 200.0"
    message = f"QIGMN: adaptive at step {first['l'] + second['l']} ({reason})"
    assert message in capsys.readouterr().out
    plain = QIGMN("CartPole-v1", seed=0).learn(300)
    assert plain.episode_control.return_ceiling == 500.0 and plain.episode_control.freeze_threshold == 475.0


class BonusAtLimitEnv(EpisodeCountingEnv):
    """Pays +1 a step; its episodes end (terminated) after 3 and 4 steps, then run to the 10-step time limit,
    where the last step pays +100 more. Its spec publishes 50: above the 10 that the first two episodes read
    as the best return reachable, below the 110 a whole episode can return."""

    spec = gym.envs.registration.EnvSpec("sb3_qigmn_test/BonusAtLimit-v0", reward_threshold=50.0, max_episode_steps=10)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        terminated = self.episodes < 2 and self.t == 3 + self.episodes
        reward = 1.0 + (100.0 if self.t == 10 else 0.0)
        return np.zeros(1, np.float32), reward, terminated, False, {}


def test_a_threshold_given_up_below_a_ceiling_comes_back_when_an_episode_shows_none(
    capsys: pytest.CaptureFixture,
) -> None:
    """The first two episodes (3 and 4, one reward a step) read a ceiling of 10, below the published 50, so
    the threshold gives way; the third returns 110 at the time limit, the ceiling is then unknown, and the
    published threshold comes back at the end of that episode."""
    model = QIGMN(make_vec_env(lambda: TimeLimit(BonusAtLimitEnv(), 10)), seed=0, verbose=2)
    model.learn(7)  # the first two episodes
    assert model.episode_control.freeze_threshold is None and model.episode_control.return_ceiling == 10.0
    model.learn(10, reset_num_timesteps=False)  # the third, to its time limit
    assert [info["r"] for info in model.ep_info_buffer] == [3.0, 4.0, 110.0]
    assert model.episode_control.return_ceiling is None and model.episode_control.freeze_threshold == 50.0
    out = capsys.readouterr().out
    assert "QIGMN: adaptive at step 7 (the published threshold 50.0 is above the best return reachable 10.0)" in out
    assert "QIGMN: published at step 17 (the published threshold 50.0 again: the episodes show no ceiling)" in out


def test_the_return_ceiling_switch_waits_for_two_judged_returns_with_several_envs() -> None:
    """With 4 envs a try that began mid-episode is not judged, so episodes end before two returns are
    judged: the published 475 (above the ceiling of 200) stays until two are, then gives way."""
    env = make_vec_env(lambda: gym.make("CartPole-v1", max_episode_steps=200), n_envs=4, seed=0)
    model = QIGMN(env, seed=0).learn(400)
    control = model.episode_control
    assert control.return_ceiling == 200.0 and len(model.ep_info_buffer) >= 2
    assert control._judged < 2 and control.freeze_threshold == 475.0
    model.learn(2600, reset_num_timesteps=False)
    assert control._judged >= 2 and control.freeze_threshold is None


def test_a_published_threshold_no_episode_reaches_stays_on_a_task_that_pays_costs() -> None:
    model = QIGMN(_cost_task(), seed=0)  # threshold -5, every episode -20 (the goal is never reached)
    model.learn(30 * 20)
    assert model.episode_control.freeze_threshold == -5.0


def test_no_ceiling_from_costs_or_from_rewards_that_vary() -> None:
    """MountainCar pays -1 a step (a shorter episode is the better one: no ceiling); a task whose returns
    are not one rate times the length (ChainEnv pays t at step t) has none, and never gets one back."""
    mountaincar = QIGMN("MountainCar-v0", seed=0)
    mountaincar.learn(450)  # two time-limit episodes of 200 steps
    assert mountaincar._reward_rate == -1.0 and mountaincar.episode_control.return_ceiling is None
    chain = QIGMN(env=make_vec_env(lambda: TimeLimit(ChainEnv(length=5), 100), n_envs=1), seed=0)
    ended = [0]
    chain._time_limit = 100
    chain._observe_return_ceiling([{"episode": {"r": 5.0, "l": 5}}], ended)
    assert chain._reward_rate == 1.0 and chain.episode_control.return_ceiling == 100.0  # 1 a step, 100 steps
    chain._observe_return_ceiling([{"episode": {"r": 15.0, "l": 5}}], ended)
    assert math.isnan(chain._reward_rate) and chain.episode_control.return_ceiling is None
    chain._observe_return_ceiling([{"episode": {"r": 5.0, "l": 5}}], ended)
    assert chain.episode_control.return_ceiling is None


# EpisodeControl.default's rules with each try a whole episode.
CUTLESS_DEFAULT: dict[str, Any] = {
    "freeze_threshold": -5.0,
    "freeze_window": 1,
    "span_tolerance": 0.1,
    "restart_episodes": 1,
}


@pytest.mark.parametrize("normalized", [False, True])
def test_a_lost_try_hands_over_mid_episode(normalized: bool) -> None:
    """The defaults on a task that pays costs: a try below the threshold (-5) is cut at once.

    Episode 1 (20 steps): cuts at steps 6, 12 and 18; the model from step 18 is cut short by the time
    limit, so it is not judged and plays episode 2 whole, which is cut at 6, 12 and 18 again. The rule
    reads the raw rewards (VecNormalize scales the ones the model learns from).
    """
    env = _cost_task()
    model = QIGMN(env=VecNormalize(env, norm_obs=False) if normalized else env, seed=0)
    assert model.episode_control.cut_lost_tries and model.episode_control.freeze_threshold == -5.0
    model.learn(20)
    assert model.episode_control.n_restarts == 3 and not model.frozen_
    model.learn(20, reset_num_timesteps=False)
    assert model.episode_control.n_restarts == 6 and not model.frozen_
    whole = QIGMN(env=_cost_task(), seed=0, episode_control={**CUTLESS_DEFAULT})
    whole.learn(40)
    assert whole.episode_control.n_restarts == 2  # one model per episode


def test_a_try_is_judged_on_its_own_return() -> None:
    """The goal at step 8: the model that began at step 6 (after the cut) earned -2 of the episode's -8,
    which reaches the threshold -5, so it is kept; judged on the episode's return it would be replaced."""
    model = QIGMN(env=_cost_task(goal_at=8), seed=0)
    model.learn(8)
    assert model.frozen_ and model.episode_control.n_restarts == 1
    whole = QIGMN(env=_cost_task(goal_at=8), seed=0, episode_control={**CUTLESS_DEFAULT})
    whole.learn(8)
    assert not whole.frozen_ and whole.episode_control.n_restarts == 1


def test_a_cut_drops_the_other_envs_stacks_under_way() -> None:
    """Two envs in step, both cut at step 6: the new model learns the cut try's stack (env 0, the first
    worst), not env 1's, which holds the old model's steps of another episode; one env keeps its stack."""
    two = QIGMN(env=_cost_task(n_envs=2), seed=0)
    two.learn(2 * 6)
    assert two.episode_control.n_restarts == 1 and two._stale_stacks.tolist() == [False, True]
    one = QIGMN(env=_cost_task(), seed=0)
    one.learn(6)
    assert one.episode_control.n_restarts == 1 and one._stale_stacks.tolist() == [False]


def test_every_env_starts_a_new_try_at_a_cut() -> None:
    """Two envs in step: the cut at step 6 starts the new model's tries in both, so the next cut is at 12."""
    model = QIGMN(env=_cost_task(n_envs=2), seed=0)
    model.learn(2 * 6)
    assert model.episode_control.n_restarts == 1
    model.learn(2 * 6, reset_num_timesteps=False)
    assert model.episode_control.n_restarts == 2


# The defaults' rules at a threshold no episode of ChainEnv(5) reaches (15): every judged try is a restart.
UNREACHED: dict[str, Any] = {
    "freeze_threshold": 100.0,
    "freeze_window": 1,
    "span_tolerance": 0.1,
    "restart_episodes": 1,
    "cut_lost_tries": True,
}


@pytest.mark.parametrize("cut_lost_tries", [True, False])
def test_a_try_taken_over_mid_episode_on_a_paying_task_is_not_judged(cut_lost_tries: bool) -> None:
    """Two envs whose episodes last 3 and 5 steps whatever the actions, rewards > 0. The restart at step 3
    (env 0's end) takes over env 1's episode under way: that try (ending at step 5) is neither judged nor
    learned, and so is env 1's next episode (taken over at step 6), so only env 0's whole episodes restart:
    at 3, 6 and 9 in 10 steps. Judged whole (without cut_lost_tries, as before), env 1's ends at 5 and 10
    restart too."""
    env = DummyVecEnv([lambda: Monitor(ChainEnv(length=3)), lambda: Monitor(ChainEnv(length=5))])
    model = QIGMN(env=env, seed=0, episode_control={**UNREACHED, "cut_lost_tries": cut_lost_tries})
    model.learn(2 * 3)
    if cut_lost_tries:
        assert model._stale_stacks.tolist() == [False, True]  # env 1's steps under way: dropped when popped
    model.learn(2 * 7, reset_num_timesteps=False)
    assert model.episode_control.n_restarts == (3 if cut_lost_tries else 5)


class Corridor(gym.Env):
    """A walk from cell 0 to cell ``length`` (terminates there); action 1 steps right, 0 left (a wall at 0).
    Pays ``reward`` a step; no time limit and no spec. obs = [1 + cell], never 0, so a linear prior prefers
    one action everywhere: a model that prefers left paces at the wall for good."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, length: int = 5, reward: float = -1.0) -> None:
        self.observation_space = spaces.Box(1.0, 1.0 + length, (1,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.length, self.reward, self.cell = length, reward, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.cell = 0
        return np.array([1.0], np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.cell = max(0, self.cell + (1 if action == 1 else -1))
        return np.array([1.0 + self.cell], np.float32), self.reward, self.cell >= self.length, False, {}


def _corridor_returns(env: gym.Env, seed: int, steps: int = 3000) -> tuple[QIGMN, list[float], list[int]]:
    """The defaults (a stack of 50 steps) on ``env`` for ``steps`` steps: the model, returns and lengths."""
    monitored = Monitor(env)
    model = QIGMN(env=monitored, buffer_size=50, seed=seed)
    model.learn(steps)
    return model, list(monitored.get_episode_rewards()), list(monitored.get_episode_lengths())


def test_a_try_without_an_end_hands_over_after_a_stack() -> None:
    """No time limit, costs only: a try that has played ``buffer_size`` steps without an end has lost and a
    new model takes over mid-episode. Before the rule, 5 of these 8 seeds kept a model that paced at the
    wall for all 3,000 steps (0 to 2 episodes ended); with it every seed ends 100 episodes or more, the last 10
    the straight walk of 5 cells (-5), on a kept model. A try that began where a cut one left off is not
    judged at this adaptive threshold, so no best above the whole walk's -5 is ever seen (one did: a 3-step
    try from a walker mid-way set the best at -3, and each model that walked -5 was left; seed 4 restarted
    68 times and its last 10 episodes were not all -5)."""
    for seed in range(8):
        model, returns, _ = _corridor_returns(Corridor(), seed)
        control = model.episode_control
        assert model._time_limit is None and control.n_restarts >= 1, seed
        assert len(returns) >= 100 and returns[-10:] == [-5.0] * 10, (seed, len(returns), returns[-10:])
        assert control._best == -5.0 and control.frozen, (seed, control._best)


def test_a_time_limit_read_from_its_wrapper_is_no_endless_try() -> None:
    """``TimeLimit(env, n)`` without a spec publishes its limit: the model reads it, and a model that paces
    at the wall plays its episode to the limit (1,000 steps), not cut at the stack's 50."""
    first_lengths = []
    for seed in range(8):
        model, _, lengths = _corridor_returns(TimeLimit(Corridor(), 1000), seed)
        assert model._time_limit == 1000
        first_lengths.append(lengths[0])
    assert max(first_lengths) == 1000, first_lengths


def test_the_time_limit_is_the_first_envs() -> None:
    """Read from the first env's spec or its ``TimeLimit`` wrapper, as the threshold is; none without either."""
    wrapped_first = DummyVecEnv([lambda: TimeLimit(Corridor(), 77), lambda: Corridor()])
    assert QIGMN(env=wrapped_first, seed=0)._read_time_limit() == 77
    bare_first = DummyVecEnv([lambda: Corridor(), lambda: TimeLimit(Corridor(), 77)])
    assert QIGMN(env=bare_first, seed=0)._read_time_limit() is None
    assert QIGMN(env=gym.make("CartPole-v1", max_episode_steps=66), seed=0)._read_time_limit() == 66


def test_a_task_that_pays_rewards_is_never_cut_for_its_length() -> None:
    """Without a time limit an endless episode of rewards > 0 is what the agent wants: no try is cut."""
    model, returns, _ = _corridor_returns(Corridor(length=10**9, reward=1.0), 0, steps=1000)
    assert returns == [] and model.episode_control.n_restarts == 0


def test_auto_q_bounds_and_optimism_come_from_the_rewards_seen() -> None:
    """``q_clip="auto"``: ``(min(0, r_min), max(0, r_max)) / (1 - gamma)``; ``q_init="auto"``: its upper end."""
    gamma = 0.5
    env = DummyVecEnv([lambda: ChainEnv(length=5)])  # rewards 1, 2, 3, 4, 5
    model = QIGMN(env=env, buffer_size=10, gamma=gamma, seed=0, **{**PAPER_LOOP, "q_clip": "auto"})
    assert model._return_bounds() is None and model._initial_q() == 0.0  # no reward seen yet
    np.testing.assert_array_equal(model.igmn.mean_ini[1:], [0.0, 0.0])
    model.learn(5)  # one episode, one pass
    low, high = model._return_bounds()
    assert (low, high) == (0.0, 5.0 / (1.0 - gamma))  # min(0, 1) = 0: an episode may end
    # The first model, empty at its first pass, was rebuilt at the optimistic bound before it learned.
    np.testing.assert_array_equal(model.igmn.mean_ini[1:], [10.0, 10.0])
    assert model.igmn.n_updates_ + model.igmn.n_created_ == 5
    # The targets are clipped to the bounds.
    assert model._q_target(5.0, gamma, np.array([100.0, 0.0])) == 10.0
    assert model._q_target(-3.0, 0.0, np.array([0.0, 0.0])) == 0.0
    assert model._q_target(1.0, gamma, np.array([4.0, 2.0])) == 3.0  # inside: unchanged


def test_auto_q_bounds_of_negative_rewards() -> None:
    model = QIGMN("Acrobot-v1", seed=0, gamma=0.9)
    model._reward_range = (-1.0, 0.0)  # Acrobot's rewards
    assert model._return_bounds() == (-1.0 / (1.0 - 0.9), 0.0) and model._initial_q() == 0.0
    fixed = QIGMN("Acrobot-v1", seed=0, q_init=3.0, q_clip=(-5.0, 5.0))
    fixed._reward_range = (-1.0, 0.0)
    assert fixed._initial_q() == 3.0 and fixed._q_target(-10.0, 0.0, np.zeros(3)) == -5.0
    with pytest.raises(ValueError, match="invalid QIGMN hyperparameter q_init='high'"):
        QIGMN("Acrobot-v1", q_init="high")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="invalid QIGMN hyperparameter q_clip='wide'"):
        QIGMN("Acrobot-v1", q_clip="wide")  # type: ignore[arg-type]


def test_frozen_is_read_only_and_forced_through_the_episode_control() -> None:
    plain = QIGMN("CartPole-v1", seed=0, episode_control=None)
    assert plain.episode_control is None and not plain.frozen_
    with pytest.raises(AttributeError):
        plain.frozen_ = True  # type: ignore[misc]
    model = QIGMN(
        "CartPole-v1",
        seed=0,
        episode_control={"freeze_threshold": 1e4},
        exploration_initial_eps=1.0,
        exploration_final_eps=1.0,
        buffer_size=10,
    )
    model.learn(100)
    assert not model.frozen_ and model.exploration_rate > 0.0
    updates = model.igmn.n_updates_ + model.igmn.n_created_
    assert updates > 0
    model.episode_control.frozen = True
    assert model.frozen_
    model.learn(200, reset_num_timesteps=False)
    assert model.exploration_rate == 0.0  # a frozen model acts greedily
    assert model.igmn.n_updates_ + model.igmn.n_created_ == updates  # and learns nothing


def _episode_ends(model: QIGMN, returns: list[float]) -> None:
    """Report finished training episodes with these returns, one call each, as SB3's rollout loop does."""
    if model.ep_info_buffer is None:
        model.learn(1)  # builds SB3's episode buffers; one step ends no episode
    for r in returns:
        model._update_info_buffer([{"episode": {"r": r, "l": 1, "t": 0.0}}], np.array([True]))


def test_unfreeze_when_the_frozen_policy_stops_holding_up() -> None:
    model = QIGMN(
        "CartPole-v1",
        seed=0,
        episode_control={"freeze_threshold": 450.0, "freeze_window": 3, "unfreeze_threshold": 300.0},
    )
    _episode_ends(model, [500.0, 500.0, 400.0])  # mean 466.7
    assert model.frozen_
    _episode_ends(model, [350.0])  # mean 416.7: below the freeze level, above the unfreeze one
    assert model.frozen_
    _episode_ends(model, [100.0])  # mean 283.3
    assert not model.frozen_
    _episode_ends(model, [500.0, 500.0, 500.0])
    assert model.frozen_  # and it can freeze again


def test_a_freeze_is_final_without_unfreeze_threshold() -> None:
    model = QIGMN("CartPole-v1", seed=0, episode_control={"freeze_threshold": 450.0, "freeze_window": 3})
    _episode_ends(model, [500.0, 500.0, 500.0, 10.0, 10.0, 10.0])
    assert model.frozen_


@pytest.mark.parametrize(
    ("episode_control", "match"),
    [
        # no freeze threshold: the dict is refused (EpisodeControl cannot be built without one)
        ({"unfreeze_threshold": 300.0}, r"invalid QIGMN episode_control=\{'unfreeze_threshold': 300.0\}.*freeze_thr"),
        ({"freeze_threshold": 450.0, "unfreeze_threshold": 450.0}, "invalid EpisodeControl argument unfreeze_thr"),
    ],
)
def test_unfreeze_threshold_needs_a_higher_freeze_threshold(episode_control: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        QIGMN("CartPole-v1", episode_control=episode_control)


def test_no_freeze_below_threshold() -> None:
    model = QIGMN("CartPole-v1", seed=0, episode_control={"freeze_threshold": 10_000.0, "freeze_window": 3})
    model.learn(300)
    assert not model.frozen_


def test_restart_after_restart_episodes_unfrozen_episodes() -> None:
    model = QIGMN(
        "CartPole-v1",
        seed=0,
        episode_control={"freeze_threshold": 450.0, "freeze_window": 3, "restart_episodes": 4},
    )
    control = model.episode_control
    _episode_ends(model, [])  # SB3's episode buffers, no episode ended
    first = model.igmn
    first.learn(np.zeros(6))  # a component, so a new estimator is told apart from the old
    _episode_ends(model, [10.0, 10.0, 10.0])
    assert model.igmn is first and control.n_restarts == 0
    _episode_ends(model, [10.0])  # the fourth in a row not frozen
    assert control.n_restarts == 1 and model.igmn is not first and model.igmn.n_components_ == 0
    assert model.policy.igmn is model.igmn  # the policy acts with the new model
    assert len(control._returns) == 0  # the freeze rule judges the new model on its own returns
    _episode_ends(model, [10.0, 10.0, 10.0, 10.0])
    assert control.n_restarts == 2


def test_a_frozen_episode_resets_the_restart_count() -> None:
    model = QIGMN(
        "CartPole-v1",
        seed=0,
        episode_control={
            "freeze_threshold": 450.0,
            "freeze_window": 3,
            "unfreeze_threshold": 300.0,
            "restart_episodes": 5,
        },
    )
    control = model.episode_control
    # 2 unfrozen, then frozen by the third (mean 466.7), 3 more frozen, one more (mean 336.7: held), then
    # thawed by the second 10 (mean 173.3), which counts as unfrozen, as does the 100 after it.
    _episode_ends(model, [400.0, 500.0, 500.0, 500.0, 500.0, 500.0, 10.0, 10.0, 100.0])
    assert not model.frozen_ and control.n_restarts == 0 and control._unfrozen_in_a_row == 2
    _episode_ends(model, [10.0, 10.0])  # 4 since the thaw (8 unfrozen in all: the freeze reset the count)
    assert control.n_restarts == 0
    _episode_ends(model, [10.0])  # the 5th unfrozen episode since the freeze ended
    assert control.n_restarts == 1 and control._unfrozen_in_a_row == 0


def test_one_episode_tries_as_the_cartpole_configs_use_them() -> None:
    # freeze_window 1 and restart_episodes 1 (docs/research/tuning.md, thirteenth sweep): each model is judged
    # on one episode; a frozen one that falls below the unfreeze level is replaced at once.
    model = QIGMN(
        "CartPole-v1",
        seed=0,
        episode_control={
            "freeze_threshold": 475.0,
            "freeze_window": 1,
            "unfreeze_threshold": 400.0,
            "restart_episodes": 1,
        },
        prior={"scale": 10.0},
    )
    control = model.episode_control
    _episode_ends(model, [])
    priors = [model.prior_weights_]
    _episode_ends(model, [474.0])  # one below the threshold: replaced
    assert control.n_restarts == 1 and not model.frozen_
    priors.append(model.prior_weights_)
    _episode_ends(model, [475.0])  # one at it: frozen, kept
    assert model.frozen_ and control.n_restarts == 1
    _episode_ends(model, [400.0, 500.0])  # not below the unfreeze level: still frozen, still the same model
    assert model.frozen_ and control.n_restarts == 1 and model.prior_weights_ is priors[-1]
    _episode_ends(model, [399.0])  # thawed by one episode, and that unfrozen episode ends the model
    assert not model.frozen_ and control.n_restarts == 2 and len(control._returns) == 0
    assert not any(np.array_equal(model.prior_weights_, w) for w in priors)


def test_unfreeze_margin_judges_the_frozen_spell_against_a_rising_bar() -> None:
    # Acrobot-v1's config (docs/research/tuning.md, fifteenth sweep): after n episodes played frozen, thaw
    # when their mean falls below freeze_threshold - margin / sqrt(n). The bars here: n=1 -130, n=4 -115,
    # n=9 -110.
    model = QIGMN(
        "Acrobot-v1",
        seed=0,
        episode_control={"freeze_threshold": -100.0, "freeze_window": 1, "unfreeze_margin": 30.0},
        max_components=1,
    )
    control = model.episode_control
    _episode_ends(model, [-60.0])  # frozen; the lucky episode is not part of the spell
    assert model.frozen_ and control._spell == []
    _episode_ends(model, [-130.0])  # mean -130, not below -130
    assert model.frozen_
    _episode_ends(model, [-100.0, -100.0, -130.0])  # mean of 4: -115.0, not below -115
    assert model.frozen_
    _episode_ends(model, [-100.0] * 4)  # mean of 8: -107.5 against -100 - 30 / sqrt(8) = -110.6
    assert model.frozen_
    _episode_ends(model, [-130.0])  # mean of 9: (-860 - 130) / 9 = -110.0, against -110: held
    assert model.frozen_
    _episode_ends(model, [-101.0])  # mean of 10: -109.1 against -109.49: still held
    assert model.frozen_ and len(control._spell) == 10
    _episode_ends(model, [-120.0])  # mean of 11: -110.09 against -109.05: thawed
    assert not model.frozen_ and control._spell == []
    spell = [-130.0, -100.0, -100.0, -130.0, -100.0, -100.0, -100.0, -100.0, -130.0, -101.0, -120.0]
    means = np.cumsum(spell) / np.arange(1, len(spell) + 1)
    bars = -100.0 - 30.0 / np.sqrt(np.arange(1, len(spell) + 1))
    assert np.flatnonzero(means < bars).tolist() == [len(spell) - 1]  # the direct computation agrees
    _episode_ends(model, [-200.0])  # unfrozen: a bad episode is not a spell episode
    assert control._spell == [] and not model.frozen_
    _episode_ends(model, [-90.0])  # frozen again: the new spell starts empty
    assert model.frozen_ and control._spell == []
    _episode_ends(model, [-139.0])  # -139 < -130 thaws it at once
    assert not model.frozen_


def test_restart_counts_the_episodes_of_every_env_and_keeps_their_stacks() -> None:
    # Two envs whose 4-step episodes end together: 2 episodes end at env steps 4, 8 and 12, counted
    # in one shared count (SB3's num_timesteps counts both envs: 8 per 4 env steps).
    env = make_vec_env(lambda: ChainEnv(length=4), n_envs=2, seed=0)
    model = QIGMN(env=env, buffer_size=10, seed=0, episode_control={"freeze_threshold": 1e4, "restart_episodes": 3})
    control = model.episode_control
    model.learn(16)  # the 3rd episode (env step 8) restarts, the 4th starts the new count
    assert control.n_restarts == 1 and control._unfrozen_in_a_row == 1
    model.learn(8, reset_num_timesteps=False)  # 6 episodes: the second restart, at env step 12
    assert control.n_restarts == 2 and control._unfrozen_in_a_row == 0
    # The restart comes before the stacks of the ending episodes are learned: the new model holds
    # exactly those 2 x 4 transitions, one IGMN update or creation each, from both envs.
    assert model.igmn.n_updates_ + model.igmn.n_created_ == 8
    assert model.replay_buffer.size() == 0


def test_restart_learns_episode_false_drops_the_stacks_under_way_and_only_those() -> None:
    # As above, with restart_learns_episode=False: the stacks under way at a restart hold the old
    # model's steps and are dropped; the stacks after them are learned as usual.
    env = make_vec_env(lambda: ChainEnv(length=4), n_envs=2, seed=0)
    model = QIGMN(
        env=env,
        buffer_size=10,
        seed=0,
        episode_control={"freeze_threshold": 1e4, "restart_episodes": 3, "restart_learns_episode": False},
    )
    control = model.episode_control
    model.learn(8)  # env step 4: 2 episodes, no restart; both stacks learned into the first model
    first = model.igmn
    assert first.n_updates_ + first.n_created_ == 8
    model.learn(8, reset_num_timesteps=False)  # env step 8: the 3rd episode restarts
    assert control.n_restarts == 1 and model.igmn is not first
    assert model.igmn.n_updates_ + model.igmn.n_created_ == 0 and model.replay_buffer.size() == 0
    assert first.n_updates_ + first.n_created_ == 8  # the old model did not learn them either
    model.learn(8, reset_num_timesteps=False)  # env step 12: episodes 2 and 3 of the new count: restart
    assert control.n_restarts == 2 and model.igmn.n_updates_ + model.igmn.n_created_ == 0
    model.learn(8, reset_num_timesteps=False)  # env step 16: 2 episodes, no restart: both learned
    assert control.n_restarts == 2 and model.igmn.n_updates_ + model.igmn.n_created_ == 8


@pytest.mark.parametrize("bad", ["no", 0, None])
def test_bad_restart_learns_episode(bad: Any) -> None:
    with pytest.raises(ValueError, match="invalid EpisodeControl argument restart_learns_episode="):
        QIGMN("CartPole-v1", episode_control={"freeze_threshold": 450.0, "restart_learns_episode": bad})


def test_restart_survives_save_and_load(tmp_path: Path) -> None:
    model = QIGMN(
        "CartPole-v1",
        seed=0,
        episode_control={"freeze_threshold": 450.0, "freeze_window": 3, "restart_episodes": 3},
    )
    _episode_ends(model, [10.0, 10.0, 10.0, 10.0])
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m", env=make_vec_env("CartPole-v1", n_envs=1, seed=1))
    control = loaded.episode_control
    assert isinstance(control, EpisodeControl) and control is not model.episode_control
    assert control.restart_episodes == 3 and control.n_restarts == 1 and control._unfrozen_in_a_row == 1
    assert list(control._returns) == [10.0] and control._returns.maxlen == 3


def test_episode_control_messages_at_verbose_2_only(capsys: pytest.CaptureFixture[str]) -> None:
    """Every decision is printed at verbose 2 (with the step and the reason), none at verbose 0 or 1."""

    def qigmn_lines(verbose: int, episode_control: dict) -> list[str]:
        env = make_vec_env(lambda: ChainEnv(length=5), n_envs=1, seed=0)  # every episode returns 1 + ... + 5
        QIGMN(env=env, buffer_size=10, seed=0, verbose=verbose, episode_control=episode_control).learn(10)
        return [line for line in capsys.readouterr().out.splitlines() if line.startswith("QIGMN")]

    restarts = {"freeze_threshold": 1e4, "restart_episodes": 1}
    assert qigmn_lines(2, restarts) == [
        "QIGMN: restart at step 5 (1 episode in a row unfrozen)",
        "QIGMN: restart at step 10 (1 episode in a row unfrozen)",
    ]
    assert qigmn_lines(2, {"freeze_threshold": 1e4, "restart_episodes": 2}) == [
        "QIGMN: restart at step 10 (2 episodes in a row unfrozen)"
    ]
    assert qigmn_lines(2, {"freeze_threshold": 15.0, "freeze_window": 1}) == [
        "QIGMN: frozen at step 5 (mean return 15.0 of the last 1)"
    ]
    assert qigmn_lines(1, restarts) == []
    assert qigmn_lines(0, restarts) == []
    assert qigmn_lines(1, {"freeze_threshold": 15.0, "freeze_window": 1}) == []


def test_episode_control_and_prior_take_objects_as_well_as_dicts() -> None:
    control, prior = EpisodeControl(450.0, freeze_window=3), RandomPrior(5.0, features=[1, 3])
    model = QIGMN("CartPole-v1", seed=0, episode_control=control, prior=prior)
    assert model.episode_control is control and model.prior is prior
    assert model.prior.features == (1, 3)
    np.testing.assert_array_equal(model.prior_weights_[:, [0, 2]], 0.0)  # type: ignore[index]
    _episode_ends(model, [500.0, 500.0, 500.0])
    assert control.frozen and model.frozen_
    from_dict = QIGMN("CartPole-v1", seed=0, episode_control={"freeze_threshold": 450.0}, prior={"scale": 5.0})
    assert isinstance(from_dict.episode_control, EpisodeControl) and from_dict.episode_control.freeze_window == 100
    assert isinstance(from_dict.prior, RandomPrior) and from_dict.prior.features is None
    plain = QIGMN("CartPole-v1", seed=0, episode_control=None, prior=None)
    assert plain.episode_control is None and plain.prior is None and plain.prior_weights_ is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"episode_control": 475.0}, "QIGMN episode_control must be a dict of EpisodeControl arguments"),
        ({"episode_control": [475.0]}, "QIGMN episode_control must be a dict"),
        ({"prior": 10.0}, "QIGMN prior must be a dict of RandomPrior arguments or a RandomPrior"),
    ],
)
def test_episode_control_and_prior_of_another_type_raise_type_error(kwargs: dict, match: str) -> None:
    with pytest.raises(TypeError, match=match):
        QIGMN("CartPole-v1", **kwargs)


def test_prior_adds_a_random_linear_prior_to_the_recalled_q() -> None:
    obs = np.random.default_rng(0).uniform(-0.5, 0.5, size=(64, 4)).astype(np.float32)
    plain = QIGMN("CartPole-v1", seed=0, prior=None)
    assert plain.prior_weights_ is None and plain.policy.prior_weights is None
    np.testing.assert_array_equal(plain.policy.q_values(obs), plain.igmn.recall(obs.astype(np.float64), 4))
    model = QIGMN("CartPole-v1", seed=0, q_init=3.0, prior={"scale": 10.0})
    w = model.prior_weights_
    assert w is not None and w.shape == (2, 4) and np.all(w != 0) and model.policy.prior_weights is w
    assert 3.0 < np.std(w) < 30.0  # N(0, 10^2): a scale-1 or scale-100 draw would fail this
    states = obs.astype(np.float64)
    expected = model.igmn.recall(states, 4) + np.einsum("nj,aj->na", states, w)  # direct: Q_igmn + W_a . s
    np.testing.assert_allclose(model.policy.q_values(obs), expected, rtol=1e-12)
    # The empty model recalls q_init for both actions, so the greedy policy is the prior's, and not constant.
    greedy = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(greedy, np.argmax(states @ w.T, axis=1))
    assert 0 < greedy.sum() < len(greedy)
    assert np.all(plain.predict(obs, deterministic=True)[0] == 0)  # without it: one action everywhere


def test_prior_bootstraps_from_the_full_q_and_learns_the_residual() -> None:
    """Target = r + gamma max_a (Q_igmn(s', a) + W_a . s'); the IGMN learns target - W_a . s."""
    gamma = 0.5
    env = DummyVecEnv([lambda: TimeLimit(ChainEnv(length=100), max_episode_steps=3)])
    model = QIGMN(
        env=env,
        buffer_size=10,
        gamma=gamma,
        exploration_initial_eps=0.0,
        q_init=7.0,
        seed=0,
        **{**PAPER_LOOP, "prior": {"scale": 2.0}},
    )
    w = model.prior_weights_
    assert w is not None
    learned, recalled = _record(model)
    model.learn(3)  # one episode, truncated at t = 3: every transition bootstraps
    pass_recalls = [(s_, q) for s_, q in recalled if s_.shape == (1,)]
    assert len(learned) == len(pass_recalls) == 3
    for x, (s_next, q_next) in zip(learned, pass_recalls):
        t = round(float(x[0]) * 10)
        action = int(np.flatnonzero(~np.isnan(x[1:]))[0])
        assert s_next[0] == pytest.approx((t + 1) / 10)
        target = (t + 1) + gamma * max(q_next[a] + w[a, 0] * s_next[0] for a in range(2))
        assert x[1 + action] == pytest.approx(target - w[action, 0] * x[0], rel=1e-12)
    assert abs(w[0, 0] - w[1, 0]) * 0.3 > 1e-3  # the prior terms are large enough for a wrong sign to show


def test_prior_is_redrawn_at_a_restart_and_kept_by_save_load(tmp_path: Path) -> None:
    model = QIGMN(
        "CartPole-v1",
        seed=0,
        episode_control={"freeze_threshold": 450.0, "freeze_window": 3, "restart_episodes": 2},
        prior={"scale": 5.0},
    )
    first = model.prior_weights_
    _episode_ends(model, [10.0, 10.0])
    assert model.episode_control.n_restarts == 1 and model.prior_weights_ is not None
    assert not np.array_equal(model.prior_weights_, first)  # a new model is a new random linear policy
    assert model.policy.prior_weights is model.prior_weights_
    model.learn(300, reset_num_timesteps=False)
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m", env=make_vec_env("CartPole-v1", n_envs=1, seed=1))
    np.testing.assert_array_equal(loaded.prior_weights_, model.prior_weights_)
    assert isinstance(loaded.prior, RandomPrior) and loaded.prior.scale == 5.0
    obs = np.random.default_rng(1).uniform(-0.5, 0.5, size=(32, 4)).astype(np.float32)
    np.testing.assert_array_equal(loaded.policy.q_values(obs), model.policy.q_values(obs))


def test_a_scaled_prior_reads_the_state_centred_and_scaled_by_the_box_bounds(tmp_path: Path) -> None:
    """On the scaled map the prior term is ``W_a . (s - c) / h`` with c, h the Box's centre and half-width."""
    model = QIGMN("MountainCar-v0", seed=0, prior={"scale": 3.0, "flat_episodes": 1})
    assert model.policy.prior_centre is None  # the first model reads the raw map
    _episode_ends(model, [-200.0, -200.0])  # two flat episodes: a new model per episode, the map flipped
    low, high = model.observation_space.low.astype(float), model.observation_space.high.astype(float)
    centre, half = (low + high) / 2, (high - low) / 2
    np.testing.assert_allclose(model.policy.prior_centre, centre, rtol=1e-12)
    raw_draw = model.prior_weights_ * half  # the N(0, 3^2) draw itself
    assert 0.5 < np.std(raw_draw) < 9.0  # a draw left unscaled (std ~3 / half ~ 40-70) would fail this
    obs = np.random.default_rng(2).uniform(low, high, size=(50, 2)).astype(np.float32)
    states = obs.astype(np.float64)
    expected = model.igmn.recall(states, 2) + ((states - centre) / half) @ raw_draw.T
    np.testing.assert_allclose(model.policy.q_values(obs), expected, rtol=1e-10, atol=1e-10)
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m")
    np.testing.assert_array_equal(loaded.policy.prior_centre, model.policy.prior_centre)
    np.testing.assert_array_equal(loaded.policy.q_values(obs), model.policy.q_values(obs))


@pytest.mark.parametrize("mid_episode", [False, True])
def test_a_model_kept_on_a_try_begun_mid_episode_does_not_settle_the_prior_map(mid_episode: bool) -> None:
    model = QIGMN("MountainCar-v0", seed=0, prior={"scale": 1.0, "flat_episodes": 2})
    _episode_ends(model, [])  # builds SB3's episode buffers
    model._mid_try[:] = mid_episode  # the present model began its try in the episode under way (or with it)
    _episode_ends(model, [-50.0])  # its try returns -50 >= -110: kept
    assert model.frozen_
    assert model.prior._settled is not mid_episode  # a whole try settles the map at once
    assert model.prior._first_kept is False  # the kept model read the raw map either way


def test_the_defaults_flip_the_prior_map_only_while_every_try_returns_the_same() -> None:
    """MountainCar: every lost try is cut at -111 and none is judged, so after 10 episodes the draws read
    the scaled state; CartPole: the second episode's return differs from the first, so the map stays raw."""
    flat = QIGMN("MountainCar-v0", seed=1)
    flat.learn(10 * 200 + 1)
    assert not flat.episode_control.has_span and flat.policy.prior_centre is None  # the 10th just ended
    flat.learn(3 * 200, reset_num_timesteps=False)
    assert flat.policy.prior_centre is not None
    varied = QIGMN("CartPole-v1", seed=1)
    varied.learn(3_000)
    assert varied.episode_control.has_span and len(varied.ep_info_buffer) > 20
    assert varied.policy.prior_centre is None


def test_prior_features_zero_the_columns_the_prior_does_not_read(tmp_path: Path) -> None:
    """The chosen columns keep the full prior's draws, the others are 0, at setup and at every restart."""
    control = {"freeze_threshold": -100.0, "freeze_window": 1, "restart_episodes": 1}
    full = QIGMN("Acrobot-v1", seed=3, episode_control=control, prior={"scale": 30.0})
    model = QIGMN("Acrobot-v1", seed=3, episode_control=control, prior={"scale": 30.0, "features": [4, 5]})
    w = model.prior_weights_
    assert w is not None and w.shape == (3, 6)
    np.testing.assert_array_equal(w[:, :4], 0.0)
    np.testing.assert_array_equal(w[:, 4:], full.prior_weights_[:, 4:])  # type: ignore[index]
    assert np.all(w[:, 4:] != 0)
    # The recalled Q reads only the velocities: a direct W . s over dims 4 and 5.
    obs = np.random.default_rng(0).uniform(-1.0, 1.0, size=(32, 6)).astype(np.float32)
    states = obs.astype(np.float64)
    expected = model.igmn.recall(states, 6) + states[:, 4:] @ w[:, 4:].T
    np.testing.assert_allclose(model.policy.q_values(obs), expected, rtol=1e-12)
    _episode_ends(model, [-500.0])
    redrawn = model.prior_weights_
    assert model.episode_control.n_restarts == 1 and redrawn is not None and not np.array_equal(redrawn, w)
    np.testing.assert_array_equal(redrawn[:, :4], 0.0)
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m")
    assert loaded.prior.features == (4, 5)
    np.testing.assert_array_equal(loaded.prior_weights_, redrawn)


def test_prior_features_past_the_observation_raise_and_close_the_env(monkeypatch: pytest.MonkeyPatch) -> None:
    env = DummyVecEnv([lambda: gym.make("CartPole-v1")])
    closed: list[bool] = []
    monkeypatch.setattr(env, "close", lambda: closed.append(True))
    match = r"invalid RandomPrior argument features=\[4\]: the observation has 4 dims \(indices 0 to 3\)"
    with pytest.raises(ValueError, match=match):
        QIGMN(env=env, prior={"scale": 10.0, "features": [4]})
    assert closed == [True]  # the env QIGMN built its check on is not leaked


def test_policy_refuses_prior_weights_of_the_wrong_shape() -> None:
    model = QIGMN("CartPole-v1", seed=0, prior=None)
    with pytest.raises(ValueError, match=r"prior_weights must be finite with shape \(2, 4\)"):
        model.policy.set_estimator(model.igmn, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="prior_weights must be finite"):
        model.policy.set_estimator(model.igmn, np.full((2, 4), np.nan))
    assert model.policy.prior_weights is None and model.policy.igmn is model.igmn  # state kept


@pytest.mark.parametrize(
    ("episode_control", "match"),
    [
        ({"restart_episodes": 0, "freeze_threshold": 450.0}, "invalid EpisodeControl argument restart_episodes=0"),
        ({"restart_episodes": 2.5, "freeze_threshold": 450.0}, "invalid EpisodeControl argument restart_episodes=2.5"),
        # no freeze rule: nothing would ever reset the count, and the dict is refused
        ({"restart_episodes": 50}, r"invalid QIGMN episode_control=\{'restart_episodes': 50\}.*'freeze_threshold'"),
    ],
)
def test_bad_restart_episodes(episode_control: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        QIGMN("CartPole-v1", episode_control=episode_control)


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("env", "match"),
    [
        (lambda: gym.make("Pendulum-v1"), "Discrete action spaces, got action space Box"),
        (lambda: SpaceEnv(spaces.Box(-1, 1, (3,)), spaces.MultiDiscrete([2, 3])), "got action space MultiDiscrete"),
        (lambda: SpaceEnv(spaces.Box(-1, 1, (3,)), spaces.MultiBinary(3)), "got action space MultiBinary"),
        (
            lambda: SpaceEnv(spaces.Dict({"a": spaces.Box(-1, 1, (2,))}), spaces.Discrete(2)),
            "Dict observation spaces.*FlattenObservation",
        ),
        (
            lambda: SpaceEnv(spaces.Box(0, 255, (32, 32, 3), np.uint8), spaces.Discrete(2)),
            "image observations",
        ),
        (
            lambda: SpaceEnv(spaces.Tuple((spaces.Discrete(5), spaces.Discrete(2))), spaces.Discrete(2)),
            "Box, Discrete, MultiDiscrete and MultiBinary observation spaces.*Tuple",
        ),
    ],
)
def test_unsupported_spaces_raise_type_error(env: Any, match: str) -> None:
    with pytest.raises(TypeError, match=match):
        QIGMN(env())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gamma": 1.5}, "gamma"),
        ({"beta": 0.0}, "beta"),
        ({"delta": -1.0}, "delta"),
        ({"learning_rate": 1.0}, "learning_rate"),
        ({"buffer_size": 0}, "buffer_size"),
        ({"novelty": "some"}, "novelty"),
        ({"obs_range": [1.0, 2.0]}, "obs_range"),
        ({"prior": {"scale": -1.0}}, r"invalid RandomPrior argument scale=-1.0"),
        ({"prior": {"scale": float("nan")}}, r"invalid RandomPrior argument scale=nan"),
        ({"prior": {"scale": "big"}}, r"invalid RandomPrior argument scale='big'"),
        ({"prior": {"scale": 0.0, "features": [0]}}, r"invalid RandomPrior argument scale=0.0"),  # off: prior=None
        ({"prior": {"scale": 10.0, "features": []}}, r"invalid RandomPrior argument features=\[\]"),
        ({"prior": {"scale": 10.0, "features": [1, 1]}}, r"invalid RandomPrior argument features=\[1, 1\]"),
        ({"prior": {"scale": 10.0, "features": [-1]}}, r"invalid RandomPrior argument features=\[-1\]"),
        ({"prior": {"scale": 10.0, "features": [0.5]}}, r"invalid RandomPrior argument features=\[0.5\]"),
        ({"prior": {"features": [0]}}, r"invalid QIGMN prior=\{'features': \[0\]\}.*'scale'"),  # no scale
        ({"prior": {"scale": 1.0, "feature": [0]}}, r"invalid QIGMN prior=.*'feature'"),  # an unknown key
        # no freeze_threshold: no bar to fall below, and the dict is refused
        ({"episode_control": {"unfreeze_margin": 30.0}}, r"invalid QIGMN episode_control=\{'unfreeze_margin': 30.0\}"),
        (
            {"episode_control": {"unfreeze_margin": -1.0, "freeze_threshold": 400.0}},
            "invalid EpisodeControl argument unfreeze_margin=-1.0",
        ),
        (
            {"episode_control": {"unfreeze_margin": float("inf"), "freeze_threshold": 400.0}},
            "invalid EpisodeControl argument unfreeze_margin=inf",
        ),
        (
            {"episode_control": {"freeze_threshold": 400.0, "freeze_windows": 3}},  # an unknown key
            r"invalid QIGMN episode_control=\{'freeze_threshold': 400.0, 'freeze_windows': 3\}.*'freeze_windows'",
        ),
        # QIGMN's own argument, passed through igmn_kwargs: was a bare TypeError from inside _setup_model
        ({"igmn_kwargs": {"max_components": 1}}, r"'max_components' is set by QIGMN.*QIGMN\(max_components="),
        ({"igmn_kwargs": {"mean_ini": 1.0}}, r"'mean_ini' is set by QIGMN.*q_init"),
        ({"igmn_kwargs": {"covarience_rate": "min"}}, "'covarience_rate' is not an IGMN argument"),
    ],
)
def test_bad_hyperparameters(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        QIGMN("CartPole-v1", **kwargs)


def test_every_igmn_argument_qigmn_sets_is_refused_in_igmn_kwargs(monkeypatch: pytest.MonkeyPatch) -> None:
    """The refusal table must follow _build_estimator: an argument it sets, passed again, is a TypeError."""
    import sb3_qigmn.qigmn as qigmn_module

    captured: dict[str, Any] = {}

    def recording_igmn(*args: Any, **kwargs: Any) -> IGMN:
        names = list(inspect.signature(IGMN.__init__).parameters)[1:]
        captured.update(dict(zip(names, args)), **kwargs)
        return IGMN(*args, **kwargs)

    monkeypatch.setattr(qigmn_module, "IGMN", recording_igmn)
    QIGMN("CartPole-v1")
    defaults_overridable = {"missing_covariance"}  # QIGMN's default, igmn_kwargs may change it
    assert set(captured) - defaults_overridable == set(qigmn_module._IGMN_KWARGS_SET_BY_QIGMN)


def test_v_min_and_sp_min_go_through_igmn_kwargs() -> None:
    model = QIGMN("CartPole-v1", seed=0, igmn_kwargs={"v_min": 5.0, "sp_min": 3.0})
    assert model.igmn.v_min == 5.0 and model.igmn.sp_min == 3.0
    assert model.igmn.missing_covariance == "keep"  # QIGMN's default, kept beside them
    assert QIGMN("CartPole-v1", igmn_kwargs={"missing_covariance": "keep"}).igmn.missing_covariance == "keep"


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("v_min", 5.0),
        ("sp_min", 3.0),
        ("freeze_threshold", 475.0),  # now episode_control={"freeze_threshold": ...}
        ("restart_episodes", 1),
        ("prior_scale", 10.0),  # now prior={"scale": ...}
        ("prior_features", [0]),
        ("planner_kwargs", {}),  # now the IGMNPlanner algorithm
        ("exploration", "thompson"),
        ("thompson_scale", 1.0),
        ("exploration_hold_mu", 2.0),
    ],
)
def test_arguments_of_the_old_api_are_refused(name: str, value: Any) -> None:
    with pytest.raises(TypeError, match=f"unexpected keyword argument '{name}'"):
        QIGMN("CartPole-v1", **{name: value})


@pytest.mark.parametrize(("bad", "match"), [("obs", "non-finite observation"), ("reward", "non-finite reward")])
def test_non_finite_step_raises_and_model_stays_usable(tmp_path: Path, bad: str, match: str) -> None:
    env = DummyVecEnv([lambda: ChainEnv(length=4, bad_at=7, bad=bad)])
    model = QIGMN(env=env, buffer_size=10, seed=0)
    with pytest.raises(ValueError, match=f"{match}.*at step 7"):
        model.learn(20)
    assert model._n_updates == 4  # the first episode was learned; nothing from the bad step
    assert model.replay_buffer.size() == 2  # steps 5 and 6 of the second episode wait on the stack
    assert np.all(np.isfinite(model.igmn.precisions_)) and np.all(np.isfinite(model.igmn.means_))
    model.predict(np.zeros(1, dtype=np.float32), deterministic=True)
    model.save(tmp_path / "after_error")
    model.set_env(DummyVecEnv([lambda: ChainEnv(length=4)]))
    model.learn(8)
    assert QIGMN.load(tmp_path / "after_error.zip").igmn.n_updates_ >= 1


def test_non_finite_terminal_observation_raises() -> None:
    """The terminal observation (moved to infos by the VecEnv, beside a finite reset observation) is checked too."""
    env = DummyVecEnv([lambda: ChainEnv(length=4, bad_at=8)])  # step 8 ends the second episode
    model = QIGMN(env=env, buffer_size=10, seed=0)
    with pytest.raises(ValueError, match="non-finite observation.*at step 8"):
        model.learn(20)
    assert model._n_updates == 4 and model.replay_buffer.size() == 3  # steps 5-7 wait; step 8 never stored


def test_non_finite_observation_in_predict() -> None:
    model = QIGMN("CartPole-v1", seed=0).learn(100)
    with pytest.raises(ValueError, match="NaN or inf"):
        model.predict(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))


def test_buffer_refuses_to_overflow_and_is_never_sampled() -> None:
    buf = LIFOReplayBuffer(2, spaces.Box(-1, 1, (1,)), spaces.Discrete(2))
    for _ in range(2):
        buf.add(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), np.zeros(1), np.zeros(1), [{}])
    with pytest.raises(RuntimeError, match="full"):
        buf.add(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), np.zeros(1), np.zeros(1), [{}])
    with pytest.raises(NotImplementedError):
        buf.sample(1)
    assert list(buf.ready_envs()) == [0] and buf.any_ready()
    assert buf.pop(0).rewards.shape == (2,) and buf.size() == 0 and not buf.any_ready()


def test_buffer_keeps_one_stack_per_env() -> None:
    """Two envs at different depths: each push lands on its own env's stack; pos, full and ready_envs follow."""
    buf = LIFOReplayBuffer(3, spaces.Box(-100, 100, (1,)), spaces.Discrete(2), n_envs=2)

    def push(obs: list[float], done: list[bool]) -> None:
        o = np.array(obs)[:, None]
        buf.add(o, o + 1, np.array([0, 1]), np.array(obs), np.array(done), [{}, {}])

    push([0, 10], [False, False])
    assert not buf.any_ready()
    push([1, 11], [False, True])  # env 1's episode ends
    assert buf.ready_envs().tolist() == [1] and buf.any_ready() and buf.pos == 2 and not buf.full
    assert buf.pop(1).observations[:, 0].tolist() == [11, 10]  # newest first
    push([2, 20], [False, False])
    assert buf.env_pos.tolist() == [3, 1] and buf.ready_envs().tolist() == [0] and buf.pos == 3 and not buf.full
    with pytest.raises(RuntimeError, match=r"env\(s\) \[0\] is full"):
        push([3, 21], [False, False])
    assert buf.env_pos.tolist() == [3, 1]  # the refused push changed nothing
    stack = buf.pop(0)
    assert stack.observations[:, 0].tolist() == [2, 1, 0] and stack.rewards.tolist() == [2, 1, 0]
    assert buf.pop(1).observations[:, 0].tolist() == [20]
    for t in range(3):
        push([t, 30 + t], [False, False])
    assert buf.full and buf.pos == 3 and buf.ready_envs().tolist() == [0, 1]


@pytest.mark.parametrize("epsilon", [0.0, 0.5])
def test_the_training_loops_actions_are_predicts(epsilon: float) -> None:
    """``_sample_action`` skips predict()'s input checks but takes the same actions from the same draws."""
    model = QIGMN(env=make_vec_env("CartPole-v1", n_envs=3, seed=0), seed=0)
    model._last_obs = model.env.reset()  # type: ignore[assignment]
    model.exploration_rate = epsilon
    for _ in range(20):
        np.random.seed(1)
        sampled, buffered = model._sample_action(0, None, 3)
        np.random.seed(1)
        predicted, _ = model.predict(model._last_obs, deterministic=False)
        assert np.array_equal(sampled, predicted) and sampled is buffered and sampled.shape == (3,)
        model._last_obs, *_ = model.env.step(sampled)  # type: ignore[assignment]


def test_load_leaves_the_prior_as_saved(tmp_path: Path) -> None:
    """load() rebuilt the model through _setup_model, which drew a prior: the loaded model's next model was
    a fresh draw where the saved one's was the pending antithetic ``-W``."""
    model = QIGMN("CartPole-v1", seed=0, episode_control={"freeze_threshold": 450.0, "restart_episodes": 1})
    _episode_ends(model, [10.0])  # a restart: the second model takes -W, so the next one draws afresh
    _episode_ends(model, [10.0])  # the third model: a fresh draw, its negation pending
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m", env=make_vec_env("CartPole-v1", n_envs=1, seed=1))
    np.testing.assert_array_equal(loaded.prior_weights_, model.prior_weights_)
    third = model.prior_weights_.copy()
    _episode_ends(model, [10.0])
    _episode_ends(loaded, [10.0])
    np.testing.assert_array_equal(model.prior_weights_, -third)  # the pending negation, as designed
    np.testing.assert_array_equal(loaded.prior_weights_, model.prior_weights_)


def test_a_model_drawn_before_its_prior_map_flipped_saves_and_loads(tmp_path: Path) -> None:
    """With several envs, the map can flip on another env's episode end after the present model was drawn;
    load() then drew a model on the new map, whose state_dict had a prior_centre that the saved one lacked."""
    model = QIGMN("MountainCar-v0", seed=0, prior={"scale": 1.0, "flat_episodes": 1})
    # A flat episode flips the map for fresh draws, but the restart's model takes the first one's pending
    # negation, on the raw map it was drawn on (so does a model drawn before another env's episode ended).
    _episode_ends(model, [-200.0])
    assert model.policy.prior_centre is None
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m")
    assert loaded.policy.prior_centre is None
    obs = np.random.default_rng(3).uniform([-1.2, -0.07], [0.6, 0.07], size=(20, 2)).astype(np.float32)
    np.testing.assert_array_equal(loaded.policy.q_values(obs), model.policy.q_values(obs))


def _cartpole_in_units(scale: float) -> str:
    """CartPole-v1 with every reward (and its published threshold) times ``scale``: the same task in other units."""
    env_id = f"sb3_qigmn_test/CartPoleRewardTimes{scale:g}-v1"
    if env_id not in gym.registry:
        gym.register(
            env_id,
            entry_point=lambda: gym.wrappers.TransformReward(gym.make("CartPole-v1").unwrapped, lambda r: scale * r),
            max_episode_steps=500,
            reward_threshold=475.0 * scale,
        )
    return env_id


def _episode_lengths(model: QIGMN, n_episodes: int) -> list[int]:
    recorder = EpisodeRecorder(n_episodes, math.inf, 100, stop_when_solved=False)
    model.learn(100_000, callback=recorder)
    return recorder.log.lengths


@pytest.mark.parametrize("scale", [0.01, 100.0])
def test_the_defaults_play_the_same_episodes_in_any_reward_units(scale: float) -> None:
    """Every reward times c: the prior's draws and the Q std follow the largest reward seen (reward_scale
    "auto"), as q_init, q_clip and the thresholds do, so the episodes are the unit task's. With the unit
    fixed at 1 the prior is too small (c = 100: the learned Q swamps it) or too large (c = 0.01)."""
    unit = _episode_lengths(QIGMN("CartPole-v1", seed=7), 25)
    assert _episode_lengths(QIGMN(_cartpole_in_units(scale), seed=7), 25) == unit
    assert _episode_lengths(QIGMN(_cartpole_in_units(scale), seed=7, reward_scale=1.0), 25) != unit


def test_the_defaults_play_the_same_episodes_under_normalized_rewards() -> None:
    """VecNormalize(norm_obs=False, norm_reward=True) divides every reward by one running std, a change of
    units: the return bounds and the reward unit follow it (``_learned_reward_factor``), so the episodes
    are those without it. Before, with the bounds from the normalized rewards seen (the first steps' large
    values) and the unit from the raw ones, they differed from the second episode on (seed 0: 156 steps
    against 125)."""
    plain = _episode_lengths(QIGMN(make_vec_env("CartPole-v1", n_envs=1, seed=0), seed=0), 10)
    env = VecNormalize(make_vec_env("CartPole-v1", n_envs=1, seed=0), norm_obs=False, norm_reward=True)
    model = QIGMN(env, seed=0)
    assert _episode_lengths(model, 10) == plain
    norm = model.get_vec_normalize_env()
    factor = 1.0 / np.sqrt(norm.ret_rms.var + norm.epsilon)
    assert factor < 0.5  # the running std has grown: the learned rewards are far from the raw ones
    assert model._learned_reward_factor() == pytest.approx(factor, rel=1e-12)
    assert model._return_bounds() == pytest.approx((0.0, 100.0 * factor), rel=1e-12)  # r in [1, 1], gamma 0.99


@pytest.mark.parametrize("wrap", ["VecNormalize", "NormalizeObservation", "norm_obs=False", "none"])
def test_learn_warns_when_the_observations_are_normalized_by_running_statistics(wrap: str) -> None:
    """``VecNormalize(norm_obs=True)`` and gymnasium's ``NormalizeObservation`` move the observations' units
    while the model trains: ``learn`` says so once per call, naming the fix; raw observations, or
    VecNormalize with ``norm_obs=False``, raise no such warning."""
    import warnings

    from gymnasium.wrappers import NormalizeObservation

    if wrap == "NormalizeObservation":
        env = make_vec_env("CartPole-v1", n_envs=1, seed=0, wrapper_class=NormalizeObservation)
    else:
        env = make_vec_env("CartPole-v1", n_envs=1, seed=0)
        if wrap != "none":
            env = VecNormalize(env, norm_obs=wrap == "VecNormalize", norm_reward=False)
    model = QIGMN(env, seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(20)
    moving = [w for w in caught if "running statistics" in str(w.message)]
    if wrap in ("VecNormalize", "NormalizeObservation"):
        assert len(moving) == 1 and issubclass(moving[0].category, UserWarning)
        assert "norm_obs=False" in str(moving[0].message)
    else:
        assert moving == []
    assert model.num_timesteps == 20  # a warning, not a refusal: training goes on


def test_a_new_models_prior_is_drawn_in_the_units_of_the_largest_reward_seen() -> None:
    model = QIGMN(_cartpole_in_units(100.0), seed=0)
    first = model.prior_weights_.copy()  # before any reward: unit 1
    model.learn(5)  # rewards of 100 seen, no episode ended
    _episode_ends(model, [500.0])  # a restart: the first draw's negation, now in units of 100
    np.testing.assert_array_equal(model.prior_weights_, -100.0 * first)
    assert model.igmn.sigma_ini[-1] == 100.0 * 30.0
    fixed = QIGMN(_cartpole_in_units(100.0), seed=0, reward_scale=2.5)
    np.testing.assert_array_equal(fixed.prior_weights_, 2.5 * first)  # the same first draw, in the given unit
    assert fixed.igmn.sigma_ini[-1] == 2.5 * 30.0


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, "Auto"])
def test_reward_scale_must_be_auto_or_a_positive_number(bad: Any) -> None:
    with pytest.raises(ValueError, match="invalid QIGMN hyperparameter reward_scale"):
        QIGMN("CartPole-v1", reward_scale=bad)


class _SilentBandit(gym.Env):
    """Ten pulls an episode, the observation always zero: only the third arm pays (1)."""

    observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = spaces.Discrete(3)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(3, np.float32), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        return np.zeros(3, np.float32), float(action == 2), self.t >= 10, False, {}


class _FirstBestQIGMN(QIGMN):
    def _greedy_actions(self, q: np.ndarray) -> np.ndarray:
        return q.argmax(axis=1)  # the tie-break off: the first best, as before


def test_the_defaults_try_every_action_where_nothing_tells_them_apart() -> None:
    """On an all-zero observation the prior's term is 0 and a fresh model recalls one Q for all actions:
    with the first best taken every time, the paying arm was never pulled."""
    model = QIGMN(_SilentBandit(), seed=0)
    model.learn(1_000)
    assert evaluate_policy(model, model.get_env(), n_eval_episodes=2)[0] == 10.0
    first_best = _FirstBestQIGMN(_SilentBandit(), seed=0)
    first_best.learn(1_000)
    assert evaluate_policy(first_best, first_best.get_env(), n_eval_episodes=2)[0] == 0.0


def test_greedy_ties_are_broken_uniformly_and_only_ties_draw() -> None:
    model = QIGMN("CartPole-v1", seed=0)
    np.random.seed(1)
    state = np.random.get_state()[1].copy()
    q = np.array([[0.5, 2.0], [3.0, -1.0]])
    np.testing.assert_array_equal(model._greedy_actions(q), [1, 0])
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # no tie: no draw, the run's stream kept
    tied = np.array([[1.0, 1.0, 0.0]] * 4000)
    counts = np.bincount(model._greedy_actions(tied), minlength=3)
    assert counts[2] == 0 and abs(counts[0] - 2000) < 200  # about half each (binomial sd 32)


def _cartpole_observed_in(scale: float) -> str:
    """CartPole-v1 with every observation times ``scale``, in a Box that declares no bounds."""
    env_id = f"sb3_qigmn_test/CartPoleObservationsTimes{scale:g}-v1"
    if env_id not in gym.registry:
        box = spaces.Box(-np.inf, np.inf, (4,), np.float32)
        gym.register(
            env_id,
            entry_point=lambda: gym.wrappers.TransformObservation(
                gym.make("CartPole-v1").unwrapped, lambda o: (o * scale).astype(np.float32), box
            ),
            max_episode_steps=500,
            reward_threshold=475.0,
        )
    return env_id


def test_the_defaults_play_the_same_episodes_in_any_smaller_observation_units() -> None:
    """Unbounded dims a thousand and ten thousand times smaller than the defaults assume: each new model
    reads them in their own units (their spread seen), so both tasks play the same episodes; with the
    absolute range (obs_range fixed at 2, the rule off) every model plays about 9 steps."""
    rule = _episode_lengths(QIGMN(_cartpole_observed_in(1e-3), seed=7), 25)
    assert _episode_lengths(QIGMN(_cartpole_observed_in(1e-4), seed=7), 25) == rule
    absolute = _episode_lengths(QIGMN(_cartpole_observed_in(1e-3), seed=7, obs_range=[2.0] * 4), 25)
    assert max(rule) > 2 * max(absolute)


class _ZeroBox(gym.Env):
    """Observes zeros in ``Box(low, high)`` (4 dims); every episode ends at its first step."""

    action_space = spaces.Discrete(2)

    def __init__(self, low: list[float], high: list[float]) -> None:
        self.observation_space = spaces.Box(np.array(low), np.array(high), dtype=np.float64)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(4), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        return np.zeros(4), 0.0, True, False, {}


def _half_bounded() -> _ZeroBox:
    """Dim 0 bounded in [-1, 1]; dims 1-3 unbounded."""
    return _ZeroBox([-1.0, -np.inf, -np.inf, -np.inf], [1.0, np.inf, np.inf, np.inf])


def test_an_unbounded_dim_outside_the_band_is_read_in_its_own_units() -> None:
    """Against the numbers: a spread of 0.001 is below 2 / 30 (read in its own units); 1.0 and 500 are not
    (the default range 2), and the bounded dim keeps its bounds' range whatever its spread."""
    model = QIGMN(_half_bounded(), seed=0)
    states = np.array([[0.0, 0.0, 0.0, -200.0], [0.001, 0.001, 1.0, 300.0]])
    model._observe_states(states, states[::-1])
    ranges, own = model._unbounded_ranges()
    np.testing.assert_array_equal(own, [False, True, False, False])
    np.testing.assert_allclose(model._observation_ranges(), [2.0, 0.001, 2.0, 2.0])
    np.testing.assert_allclose(model._build_estimator().sigma_ini[:4], 0.1 * np.array([2.0, 0.001, 2.0, 2.0]))
    weights = np.ones((2, 4))
    np.testing.assert_allclose(model._in_state_units(weights), [[1.0, 2000.0, 1.0, 1.0]] * 2)
    # A wider spread later widens the range: the running bounds of every state learned from.
    model._observe_states(np.array([[0.0, -0.001, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(model._observation_ranges()[1], 0.002)


def _wide_bounded() -> _ZeroBox:
    """Dim 0 in [-1, 1], dim 1 in [0, 500] (a step count), dim 2 in [-10, 10], dim 3 unbounded (read as 2)."""
    return _ZeroBox([-1.0, 0.0, -10.0, -np.inf], [1.0, 500.0, 10.0, np.inf])


def test_the_prior_reads_a_wide_dim_as_spanning_the_median_range_on_the_raw_map() -> None:
    """Against the numbers: ranges 2, 500, 20 and 2 have the median 11, and 500 > 30 * 11 is read as spanning
    11 (its column times 11 / 500); 20 is not above the band. The first model's prior is the same draw as a
    model told by ``obs_range`` that no dim is wide, with that one column scaled."""
    model = QIGMN(_wide_bounded(), seed=0)
    assert model.prior.centre is None  # the raw map
    np.testing.assert_allclose(model._in_state_units(np.ones((2, 4))), [[1.0, 11.0 / 500.0, 1.0, 1.0]] * 2)
    narrow = QIGMN(_wide_bounded(), seed=0, obs_range=[2.0, 50.0, 20.0, 2.0])
    np.testing.assert_array_equal(model.prior_weights_[:, [0, 2, 3]], narrow.prior_weights_[:, [0, 2, 3]])
    np.testing.assert_allclose(model.prior_weights_[:, 1], narrow.prior_weights_[:, 1] * (11.0 / 500.0), rtol=1e-15)
    # On the scaled map the draw reads (s - centre) / half already: no second scaling.
    model.prior.centre = np.zeros(4)
    np.testing.assert_array_equal(model._in_state_units(np.ones((2, 4))), np.ones((2, 4)))


def test_dims_declared_alike_wide_keep_their_draws() -> None:
    """Every dim in Box(-1e6, 1e6): none is wide against the median, so the prior is the raw draw, the same
    as with every range declared 2 by ``obs_range``."""
    env = SpaceEnv(spaces.Box(-1e6, 1e6, (3,), np.float64), spaces.Discrete(2))
    model, narrow = QIGMN(env, seed=0), QIGMN(env, seed=0, obs_range=[2.0] * 3)
    np.testing.assert_array_equal(model._in_state_units(np.ones((2, 3))), np.ones((2, 3)))
    np.testing.assert_array_equal(model.prior_weights_, narrow.prior_weights_)


def test_the_defaults_learn_cartpole_with_the_step_count_in_the_observation() -> None:
    """gymnasium's TimeAwareObservation appends the step count (range 500). Without the wide-dims rule
    ``W_t * t`` decided every action after a few steps and no model held the pole (0 of 12 tuning seeds
    solved in 300 episodes, first-100 mean 16); with it the first 10,000 steps reach a 500 return."""
    from gymnasium.wrappers import TimeAwareObservation

    model = QIGMN(TimeAwareObservation(gym.make("CartPole-v1")), seed=0).learn(10_000)
    assert max(info["r"] for info in model.ep_info_buffer) >= 475.0 and model.frozen_


def test_the_states_units_are_left_alone_on_bounded_tasks_and_saved(tmp_path: Path) -> None:
    model = QIGMN("CartPole-v1", seed=0).learn(600)
    assert not model._unbounded_ranges()[1].any()  # CartPole's velocities stay inside the band
    assert model._state_low is not None and model._state_low[1] < 0.0 < model._state_high[1]
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m")
    np.testing.assert_array_equal(loaded._state_low, model._state_low)
    np.testing.assert_array_equal(loaded._state_high, model._state_high)
    bounded = QIGMN("Acrobot-v1", seed=0).learn(600)
    assert bounded._state_low is None  # no unbounded dim: nothing tracked


def _transitions(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n transitions of 4 dims and 3 actions: dims 0-1 move linearly with the state and the action, dim 2 is
    white noise, dim 3 a constant 7.0 far from 0 with a small wobble that follows dim 0."""
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(n, 4))
    states[:, 3] = 7.0 + 1e-3 * states[:, 0]
    actions = rng.integers(0, 3, size=n)
    next_states = np.empty_like(states)
    next_states[:, 0] = 0.9 * states[:, 0] + 0.1 * states[:, 1] + 0.2 * (actions == 1) + 0.05 * rng.normal(size=n)
    next_states[:, 1] = states[:, 1] - 0.3 * (actions == 2) + 0.05 * rng.normal(size=n)
    next_states[:, 2] = rng.normal(size=n)
    next_states[:, 3] = 7.0 + 1e-3 * next_states[:, 0]
    return states, actions, next_states


def test_next_state_r2_is_the_least_squares_r2_and_merges_batch_by_batch() -> None:
    """Against direct computation: numpy's lstsq on [1, s, one_hot(a)[:, 1:]] per next dim, and np.cov of the
    rows ``[s, one_hot(a), s']`` for the moments merged from three batches."""
    from sb3_qigmn.common import merge_moments, next_state_r2, transition_moments

    states, actions, next_states = _transitions(0, 300)
    parts = [slice(0, 1), slice(1, 120), slice(120, 300)]
    moments, count = None, 0
    for part in parts:
        batch = transition_moments(states[part], actions[part], next_states[part], 3)
        moments = batch if moments is None else merge_moments(moments, count, batch, len(states[part]))
        count += len(states[part])
    z = np.concatenate([states, np.eye(3)[actions], next_states], axis=1)
    np.testing.assert_allclose(moments[0], z.mean(axis=0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(moments[1], (len(z) - 1) * np.cov(z.T), rtol=1e-9, atol=1e-9)
    r2, p = next_state_r2(moments[1], 4, 3)
    assert p == 6
    design = np.concatenate([np.ones((300, 1)), states, np.eye(3)[actions][:, 1:]], axis=1)
    for d in range(4):
        fit = design @ np.linalg.lstsq(design, next_states[:, d], rcond=None)[0]
        centred = next_states[:, d] - next_states[:, d].mean()
        direct = 1.0 - np.sum((next_states[:, d] - fit) ** 2) / np.sum(centred**2)
        np.testing.assert_allclose(r2[d], direct, rtol=1e-6, atol=1e-9)
    assert r2[2] < 0.05 and min(r2[0], r2[1], r2[3]) > 0.9


def test_the_prior_leaves_out_white_noise_dims_once_the_transitions_show_them(tmp_path: Path) -> None:
    """Dim 2 of ``_transitions`` is white noise: after 64 transitions nothing is read as noise (the margin
    2 / sqrt(n) is still 0.25), after 300 dim 2 is, and the prior's column of it is 0; the constant-like dim 3
    and the moving dims keep their draws. On a Discrete observation space nothing is tracked."""
    model = QIGMN(SpaceEnv(spaces.Box(-np.inf, np.inf, (4,), np.float64), spaces.Discrete(3)), seed=0)
    states, actions, next_states = _transitions(1, 300)
    model._observe_transitions(states[:64], actions[:64], next_states[:64])
    assert not model._white_noise_dims().any()
    model._observe_transitions(states[64:], actions[64:], next_states[64:])
    np.testing.assert_array_equal(model._white_noise_dims(), [False, False, True, False])
    weights = model._in_state_units(np.ones((3, 4)))
    np.testing.assert_array_equal(weights[:, 2], 0.0)
    assert np.all(weights[:, [0, 1, 3]] != 0.0)
    model.save(tmp_path / "m")  # the moments are the model's: a loaded model reads the same dims as noise
    loaded = QIGMN.load(tmp_path / "m")
    assert loaded._transition_count == 300
    np.testing.assert_array_equal(loaded._transition_moments[1], model._transition_moments[1])
    np.testing.assert_array_equal(loaded._white_noise_dims(), [False, False, True, False])
    discrete = QIGMN(SpaceEnv(spaces.Discrete(5), spaces.Discrete(2)), seed=0)
    discrete._observe_transitions(np.eye(5)[[0, 1, 2]], np.array([0, 1, 0]), np.eye(5)[[1, 2, 3]])
    assert discrete._transition_moments is None


def test_a_balancing_controller_s_velocities_are_not_white_noise() -> None:
    """CartPole-v1's zoo entry on seed 1 flips its push nearly every step once it balances: the velocities'
    lag-one correlation falls to 0.06 and -0.05 (a rule on it cut their prior columns), but the push explains
    their change, so no dim is read as noise."""
    import yaml

    from sb3_qigmn.zoo import DEFAULT_CONFIGS

    entry = yaml.safe_load(DEFAULT_CONFIGS["qigmn"].read_text())["CartPole-v1"]
    kwargs = {k: v for k, v in entry.items() if k not in ("n_timesteps", "policy")}
    model = QIGMN("IGMNPolicy", "CartPole-v1", seed=1, **kwargs).learn(3_000)
    assert model._transition_count > 1_000
    assert not model._white_noise_dims().any()


def test_the_defaults_balance_cartpole_with_white_noise_sensors_appended() -> None:
    """Four dims of N(0, 1) noise appended to CartPole-v1: the defaults keep a model that reaches 500 within
    15,000 steps (seed 3), and the new models' priors have zero columns on the noise dims. Without the rule
    the best of the last 100 episodes there was 106, and nothing was kept."""

    class Noise(gym.ObservationWrapper):
        def __init__(self, env: gym.Env) -> None:
            super().__init__(env)
            low, high = env.observation_space.low, env.observation_space.high
            self.observation_space = spaces.Box(np.r_[low, [-np.inf] * 4], np.r_[high, [np.inf] * 4], dtype=np.float64)
            self.rng = np.random.default_rng(0)

        def observation(self, observation: np.ndarray) -> np.ndarray:
            return np.r_[observation, self.rng.normal(size=4)]

    model = QIGMN(Noise(gym.make("CartPole-v1")), seed=3).learn(15_000)
    np.testing.assert_array_equal(model._white_noise_dims(), [False] * 4 + [True] * 4)
    np.testing.assert_array_equal(model.prior_weights_[:, 4:], 0.0)
    assert max(info["r"] for info in model.ep_info_buffer) >= 475.0 and model.frozen_


def test_carry_over_correlation_is_the_end_to_start_correlation_and_merges_batch_by_batch() -> None:
    """Against np.corrcoef of the rows ``[end, start]``, from moments merged over three batches; a start the
    reset fixes has no correlation (nan)."""
    from sb3_qigmn.common import carry_over_correlation, merge_moments, row_moments

    rng = np.random.default_rng(0)
    ends = rng.normal(size=(200, 3))
    starts = np.c_[rng.normal(size=200), 0.8 * ends[:, 1] + 0.6 * rng.normal(size=200), np.full(200, 2.0)]
    rows = np.concatenate([ends, starts], axis=1)
    moments, count = None, 0
    for part in (slice(0, 1), slice(1, 50), slice(50, 200)):
        batch = row_moments(rows[part])
        moments = batch if moments is None else merge_moments(moments, count, batch, len(rows[part]))
        count += len(rows[part])
    r = carry_over_correlation(moments[1], 3)
    for d in range(2):
        np.testing.assert_allclose(r[d], np.corrcoef(ends[:, d], starts[:, d])[0, 1], rtol=1e-9, atol=1e-12)
    assert np.isnan(r[2]) and abs(r[0]) < 0.2 and r[1] > 0.7


def test_the_carry_over_test_is_fishers_z_two_standard_errors_above_one_half() -> None:
    """``QIGMN._carried_over_dims`` on streams of m boundaries whose end-to-start correlation is 0 (dim 0),
    0.95 (dim 1) or 1 (dim 2: the start copies the end), with no dim driven by the state: the mask is
    ``atanh(r) - 2 / sqrt(m - 3) > atanh(0.5)`` with ``r`` from np.corrcoef, it is all False below four
    boundaries, chance reads dim 0 on under 2% of 6-boundary streams, and dim 1 is read on over 85% of
    12-boundary streams (a bound ``r - 2 / sqrt(m) > 0.5`` reads it on none: it would need r > 1.07)."""
    from sb3_qigmn.common import row_moments

    model = QIGMN(SpaceEnv(spaces.Box(-np.inf, np.inf, (3,), np.float64), spaces.Discrete(2)), seed=0)
    model._driven_dims = lambda: np.zeros(3, dtype=bool)  # type: ignore[method-assign]
    rng = np.random.default_rng(0)
    reads: dict[int, list[np.ndarray]] = {3: [], 6: [], 12: [], 40: []}
    for m in reads:
        for _ in range(400):
            ends = rng.normal(size=(m, 3))
            follow = 0.95 * ends[:, 1] + np.sqrt(1 - 0.95**2) * rng.normal(size=m)
            starts = np.c_[rng.normal(size=m), follow, ends[:, 2]]
            model._boundary_moments, model._boundary_count = row_moments(np.c_[ends, starts]), m
            mask = model._carried_over_dims()
            if m > 3:
                r = np.array([np.corrcoef(ends[:, d], starts[:, d])[0, 1] for d in range(2)])
                np.testing.assert_array_equal(mask[:2], np.arctanh(r) - 2.0 / np.sqrt(m - 3) > np.arctanh(0.5))
                assert mask[2]
            reads[m].append(mask)
    rate = {m: np.mean(masks, axis=0) for m, masks in reads.items()}
    np.testing.assert_array_equal(rate[3], 0.0)
    assert rate[6][0] < 0.02 and rate[40][0] == 0.0
    assert rate[12][1] > 0.85 and rate[40][1] == 1.0


def _boundaries(model: QIGMN, rng: np.random.Generator, n: int, carried: np.ndarray) -> np.ndarray:
    """Feed ``n`` episode boundaries of 4 dims to ``model``: dim 0 drawn afresh at each reset, dims 1 and 3
    carried over it (the start is the end plus a little noise), dim 2 fixed by the reset at 0. Returns the
    carried dims' last values (2,)."""
    for _ in range(n):
        end = np.r_[rng.normal(), carried[0] + 0.1 * rng.normal(), rng.normal(), carried[1] + 0.1 * rng.normal()]
        carried = end[[1, 3]] + 0.05 * rng.normal(size=2)
        start = np.r_[rng.normal(), carried[0], 0.0, carried[1]]
        model._observe_boundaries(start[None, :], np.array([True]), [{"terminal_observation": end}])
    return carried


def _drifts(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n transitions of ``_boundaries``' 4 dims and 2 actions: dim 1 drifts on its own (AR(1), 0.95), dims 0 and
    2 follow the action and dim 0, dim 3 moves with the action (a position the reset does not put back)."""
    states, actions = rng.normal(size=(n, 4)), rng.integers(0, 2, size=n)
    push = np.where(actions == 1, 0.3, -0.3)
    next_states = np.c_[
        0.5 * states[:, 0] + push + 0.05 * rng.normal(size=n),
        0.95 * states[:, 1] + np.sqrt(1 - 0.95**2) * rng.normal(size=n),
        states[:, 2] + 0.2 * states[:, 0] + 0.05 * rng.normal(size=n),
        states[:, 3] + push + 0.05 * rng.normal(size=n),
    ]
    return states, actions, next_states


def test_own_value_r2_is_the_squared_correlation_and_the_partial_r2_reads_what_drives_a_dim() -> None:
    """``own_value_r2`` against np.corrcoef; the partial R^2 beyond a dim's own value (``QIGMN._driven_dims``)
    reads the autonomous drift (dim 1 of ``_drifts``) as not driven and every other dim as driven."""
    from sb3_qigmn.common import own_value_r2, transition_moments

    rng = np.random.default_rng(0)
    states, actions, next_states = _drifts(rng, 400)
    _, comoment = transition_moments(states, actions, next_states, 2)
    own = own_value_r2(comoment, 4, 2)
    for d in range(4):
        np.testing.assert_allclose(own[d], np.corrcoef(states[:, d], next_states[:, d])[0, 1] ** 2, rtol=1e-9)
    model = QIGMN(SpaceEnv(spaces.Box(-np.inf, np.inf, (4,), np.float64), spaces.Discrete(2)), seed=0)
    assert model._driven_dims().all()  # no transition yet
    model._observe_transitions(states, actions, next_states)
    np.testing.assert_array_equal(model._driven_dims(), [True, False, True, True])
    # The partial R^2 by direct computation: 1 - SSE(full design) / SSE([1, s_d]), from numpy's lstsq.
    full = np.c_[np.ones(400), states, actions == 1]
    scores = []
    for d in range(4):
        own_design = np.c_[np.ones(400), states[:, d]]
        sse = [
            np.sum((next_states[:, d] - x @ np.linalg.lstsq(x, next_states[:, d], rcond=None)[0]) ** 2)
            for x in (full, own_design)
        ]
        scores.append(1.0 - sse[0] / sse[1] - 4 / 400 + 2 / np.sqrt(400))
    np.testing.assert_array_equal(model._driven_dims(), np.array(scores) >= 0.25)
    assert scores[1] < 0.15 and min(scores[0], scores[2], scores[3]) > 0.5


def test_a_dim_carried_over_resets_is_left_out_of_each_new_model(tmp_path: Path) -> None:
    """Dims 1 and 3 of ``_boundaries`` keep their values through the resets; dim 3 moves with the action, dim 1
    on its own (``_drifts``). After one boundary nothing is read as carried over, after 40 dim 1 is (dim 3,
    which the actions move, is not), and the next model learns nothing from it (its Q, recalled directly
    from the IGMN, is the same at any value of dim 1 after a pass, while it moves with dim 0), it leaves dim
    1 out of its creation test and posteriors, and its prior's column of dim 1 is 0. The moments and the
    mask are saved with the model. On a Discrete observation space nothing is tracked."""
    model = QIGMN(SpaceEnv(spaces.Box(-np.inf, np.inf, (4,), np.float64), spaces.Discrete(2)), seed=0)
    rng = np.random.default_rng(0)
    model._observe_transitions(*_drifts(rng, 300))
    carried = _boundaries(model, rng, 1, np.zeros(2))
    assert not model._carried_over_dims().any()
    _boundaries(model, rng, 39, carried)
    np.testing.assert_array_equal(model._carried_over_dims(), [False, True, False, False])
    assert model._unlearned_dims is None  # the present model was built before: it reads every dim
    model._new_model()
    np.testing.assert_array_equal(model._unlearned_dims, [False, True, False, False])
    np.testing.assert_array_equal(model.prior_weights_[:, 1], 0.0)
    assert np.all(model.prior_weights_[:, [0, 2, 3]] != 0.0)
    np.testing.assert_array_equal(model.igmn.novelty_dims, [0, 2, 3])
    np.testing.assert_array_equal(model.igmn.posterior_dims, [0, 2, 3])
    states = rng.normal(size=(30, 4))
    states[:, 1] = np.linspace(-1.0, 1.0, 30)  # a drift along dim 1 that the Q-targets follow
    rewards = np.linspace(1.0, -1.0, 30) + states[:, 0]
    for i in range(30):
        row = np.r_[states[i], np.nan, np.nan]
        row[4 + i % 2] = rewards[i]
        row[1] = np.nan  # as QIGMN's pass hands it (the check below recalls the IGMN without QIGMN)
        model.igmn.learn(row)
    probe = np.array([[0.3, -5.0, 0.1, 0.0], [0.3, 5.0, 0.1, 0.0], [1.3, 5.0, 0.1, 0.0]])
    q = model.igmn.recall(probe, 4)
    np.testing.assert_allclose(q[0], q[1], rtol=0, atol=1e-9)
    assert np.all(np.abs(q[2] - q[1]) > 1e-3)
    model.save(tmp_path / "m")
    loaded = QIGMN.load(tmp_path / "m")
    assert loaded._boundary_count == 40
    np.testing.assert_array_equal(loaded._unlearned_dims, [False, True, False, False])
    np.testing.assert_array_equal(loaded._carried_over_dims(), [False, True, False, False])
    np.testing.assert_array_equal(loaded.igmn.novelty_dims, [0, 2, 3])
    np.testing.assert_allclose(loaded.igmn.recall(probe, 4), q, rtol=0, atol=1e-12)
    discrete = QIGMN(SpaceEnv(spaces.Discrete(5), spaces.Discrete(2)), seed=0)
    discrete._observe_boundaries(np.eye(5)[[0]], np.array([True]), [{"terminal_observation": np.eye(5)[3]}])
    assert discrete._boundary_moments is None


def test_the_pass_hands_the_carried_over_dims_to_the_igmn_as_missing() -> None:
    """QIGMN's own pass over a stack (``_learn_stack``): in a model built with dim 1 left out, every row the
    IGMN learns has NaN there and nowhere else in the state; in one built with every dim, no row has."""
    from sb3_qigmn.buffers import StackContents

    model = QIGMN(SpaceEnv(spaces.Box(-np.inf, np.inf, (3,), np.float64), spaces.Discrete(2)), seed=0)
    model.set_logger(configure(None, []))
    rng = np.random.default_rng(1)
    stack = StackContents(
        observations=rng.normal(size=(6, 3)),
        next_observations=rng.normal(size=(6, 3)),
        actions=rng.integers(0, 2, size=(6, 1)),
        rewards=np.ones(6),
        terminated=np.zeros(6, dtype=bool),
        truncated=np.zeros(6, dtype=bool),
    )
    model._observe_rewards(stack.rewards)  # the rewards seen: the pass does not rebuild the empty model
    for carried in (np.zeros(3, dtype=bool), np.array([False, True, False])):
        model._carried_over_dims = lambda carried=carried: carried  # type: ignore[method-assign]
        model._new_model()
        rows: list[np.ndarray] = []
        learn = model.igmn.learn

        def recording(x: np.ndarray, check_input: bool = True, learn: Any = learn, rows: list = rows) -> Any:
            rows.append(x.copy())
            return learn(x, check_input)

        model.igmn.learn = recording
        model._learn_stack(0, stack)
        np.testing.assert_array_equal(np.isnan(np.array(rows)[:, :3]), np.tile(carried, (6, 1)))


def test_the_defaults_balance_cartpole_with_slowly_drifting_sensors_appended() -> None:
    """Four dims of AR(1) noise appended to CartPole-v1 (lag-one correlation 0.95, unit spread, carried over the
    resets): the defaults read exactly those as carried over and keep a model that reaches 500 within 15,000
    steps (seed 1). Without the rule the best of the last 100 episodes there was 121, and nothing was kept
    (docs/research/held_out_uses.py's ``no_carry_over`` arm). CartPole-v1 itself, whose reset draws every
    dim afresh, reads none as carried over (without a prior or episode control: many short episodes)."""

    class Drift(gym.ObservationWrapper):
        def __init__(self, env: gym.Env) -> None:
            super().__init__(env)
            low, high = env.observation_space.low, env.observation_space.high
            self.observation_space = spaces.Box(np.r_[low, [-np.inf] * 4], np.r_[high, [np.inf] * 4], dtype=np.float64)
            self.rng, self.x = np.random.default_rng(0), np.zeros(4)

        def observation(self, observation: np.ndarray) -> np.ndarray:
            self.x = 0.95 * self.x + np.sqrt(1.0 - 0.95**2) * self.rng.normal(size=4)
            return np.r_[observation, self.x]

    model = QIGMN(Drift(gym.make("CartPole-v1")), seed=1).learn(15_000)
    np.testing.assert_array_equal(model._carried_over_dims(), [False] * 4 + [True] * 4)
    np.testing.assert_array_equal(model._unlearned_dims, [False] * 4 + [True] * 4)
    np.testing.assert_array_equal(model.prior_weights_[:, 4:], 0.0)
    assert max(info["r"] for info in model.ep_info_buffer) >= 475.0 and model.frozen_
    plain = QIGMN("CartPole-v1", seed=0, prior=None, episode_control=None).learn(2_000)  # short episodes
    assert plain._boundary_count > 50
    assert not plain._carried_over_dims().any() and plain._unlearned_dims is None
