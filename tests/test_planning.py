"""GridPlanner (model-based Q-values) against direct computation, and the IGMNPlanner algorithm."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator
from scipy.sparse import csr_matrix
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_qigmn.planner import IGMNPlanner, PlannerPolicy
from sb3_qigmn.planning import GridPlanner


def _planner(d: int = 2, **kwargs: object) -> GridPlanner:
    low, high = -np.arange(1, d + 1, dtype=float), np.arange(1, d + 1, dtype=float) * 2.0
    return GridPlanner(low, high, 3, 0.9, **kwargs)  # type: ignore[arg-type]


def _states(planner: GridPlanner, n: int, rng: np.random.Generator) -> np.ndarray:
    return planner.low + rng.random((n, planner.dim)) * (planner.high - planner.low)


@pytest.mark.parametrize("d", [1, 2, 3])
def test_interpolation_is_exact_for_affine_functions(d: int) -> None:
    planner = _planner(d, grid_size=5)
    rng = np.random.default_rng(d)
    slope, offset = rng.normal(size=d), rng.normal()
    values_at_nodes = planner._nodes @ slope + offset
    z = np.vstack([rng.random((50, d)), np.ones((1, d)), np.zeros((1, d))])  # the box's corners included
    nodes, weights = planner._interpolation(z)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0)
    np.testing.assert_allclose((weights * values_at_nodes[nodes]).sum(axis=1), z @ slope + offset, atol=1e-12)


def _fill(planner: GridPlanner, rng: np.random.Generator, skip: tuple[int, int] | None = None) -> list[tuple]:
    """Learn random transitions (next state = state + an action-dependent shift, reward -1 or -2, the
    episode ending past 0.8 of the first dim) until every (action, cell) but ``skip`` is tried."""
    data = []
    shifts = np.array([-0.1, 0.05, 0.15])
    while True:
        unknown = planner.visits_ < 1
        if skip is not None:
            unknown[skip] = False
        if not unknown.any():
            return data
        s = _states(planner, 1, rng)[0]
        a = int(rng.integers(3))
        z = planner._normalize(s[None])[0]
        if skip is not None and a == skip[0] and planner._cell_index(z[None], planner.cells)[0] == skip[1]:
            continue
        z_next = np.clip(z + shifts[a] + 0.02 * rng.normal(size=z.shape), 0.0, 1.0)
        s_next = planner.low + z_next * (planner.high - planner.low)
        reward, ended = (-1.0 if a != 2 else -2.0), bool(z_next[0] >= 0.8)
        planner.learn(s, a, reward, s_next, ended)
        data.append((z, a, reward, z_next, ended))


def test_value_iteration_matches_policy_iteration_by_linear_solves() -> None:
    """``plan()``'s V is the fixed point of ``V = max_a Q_a``, with ``Q_a = r_a + gamma diag(1 - P_end) T_a V``
    for a tried pair and ``optimistic_value`` for an untried one; here solved independently by policy
    iteration, whose evaluations are ``np.linalg.solve`` calls, with ``T_a`` built from scipy's linear
    interpolator and ``r_a``, ``P_end`` counted from the raw data."""
    rng = np.random.default_rng(0)
    g, cells, gamma, optimistic = 6, 3, 0.9, -0.5
    planner = GridPlanner(
        np.array([-1.0, 0.0]), np.array([1.0, 3.0]), 3, gamma,
        grid_size=g, cells=cells, optimistic_value=optimistic, max_iterations=100_000, tol=1e-12,
    )  # fmt: skip
    data = _fill(planner, rng, skip=(1, 4))
    planner.plan()

    nodes = planner._nodes
    n = len(nodes)
    axes = (np.linspace(0, 1, g),) * 2
    z_next = planner.predict_next(nodes)  # the model is given; what is checked is the planning on it
    bins = lambda z, k: np.minimum((z * k).astype(int), k - 1)  # noqa: E731
    fine_ends, fine_all = np.zeros((g - 1, g - 1)), np.zeros((g - 1, g - 1))
    rewards, tries = np.zeros((3, cells, cells)), np.zeros((3, cells, cells))
    for z, a, r, zn, ended in data:
        i, j = bins(z, cells)
        rewards[a, i, j] += r
        tries[a, i, j] += 1
        fi, fj = bins(zn, g - 1)
        fine_all[fi, fj] += 1
        fine_ends[fi, fj] += ended
    node_cells = bins(nodes, cells)
    T, R, known = [], [], []
    for a in range(3):
        columns = [RegularGridInterpolator(axes, np.eye(n)[k].reshape(g, g))(z_next[a]) for k in range(n)]
        fi, fj = bins(z_next[a], g - 1).T
        p_end = fine_ends[fi, fj] / np.maximum(fine_all[fi, fj], 1)
        T.append(gamma * (1 - p_end)[:, None] * np.stack(columns, axis=1))
        t = tries[a, node_cells[:, 0], node_cells[:, 1]]
        R.append(rewards[a, node_cells[:, 0], node_cells[:, 1]] / np.maximum(t, 1))
        known.append(t >= 1)
    assert not all(k.all() for k in known)  # the skipped pair is untried: the optimistic branch is exercised

    def q_of(values: np.ndarray) -> np.ndarray:
        return np.stack([np.where(known[a], R[a] + T[a] @ values, optimistic) for a in range(3)])

    policy = np.zeros(n, dtype=int)
    for _ in range(100):
        rows = np.arange(n)
        T_pi = np.stack([T[a] for a in range(3)])[policy, rows]
        r_pi = np.stack(R)[policy, rows]
        known_pi = np.stack(known)[policy, rows]
        # Unknown rows: V = optimistic exactly (no transition); known rows: V - T_pi V = r_pi.
        A = np.where(known_pi[:, None], np.eye(n) - T_pi, np.eye(n))
        b = np.where(known_pi, r_pi, optimistic)
        values = np.linalg.solve(A, b)
        improved = q_of(values).argmax(axis=0)
        if np.array_equal(improved, policy) or np.allclose(q_of(values).max(axis=0), values, atol=1e-12):
            break
        policy = improved
    np.testing.assert_allclose(planner.values_, values, atol=1e-8)
    np.testing.assert_allclose(planner.q_grid_, q_of(values), atol=1e-8)


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_a_plan_is_the_sparse_matrix_sweeps_bit_for_bit(gamma: float) -> None:
    """``plan()``'s compiled sweeps give the very values of the sweeps they replaced: ``Q = r + P V`` as a
    scipy CSR product (optimistic where untried) and ``V = max_a Q``, to the same stop, compared exactly."""
    rng = np.random.default_rng(3)
    planner = GridPlanner(
        np.array([-1.0, 0.0]), np.array([1.0, 3.0]), 3, gamma, grid_size=17, cells=4, tol=1e-6,
        max_iterations=400, optimistic_value=0.0,
    )  # fmt: skip
    _fill(planner, rng, skip=(2, 5))
    planner.plan()

    cells = planner._cell_index(planner._nodes, planner.cells)
    unknown = ~(planner.visits_[:, cells] >= planner.min_visits).ravel()
    assert unknown.any() and not unknown.all()
    nodes, weights, p_end = planner._next_terms(planner._nodes)
    n, rows = len(planner._nodes), nodes.size // nodes.shape[1]
    data = (gamma * (1.0 - p_end)[:, None] * weights).ravel()
    transition = csr_matrix((data, (np.repeat(np.arange(rows), nodes.shape[1]), nodes.ravel())), shape=(rows, n))
    reward = planner._mean_reward(cells).ravel()
    values, sweeps = np.zeros(n), 0
    while sweeps < planner.max_iterations:
        q = reward + transition @ values
        q[unknown] = planner.optimistic_value
        new_values = q.reshape(3, n).max(axis=0)
        change, values, sweeps = np.max(np.abs(new_values - values)), new_values, sweeps + 1
        if change <= planner.tol:
            break
    assert 1 < sweeps < planner.max_iterations  # stopped by tol, after more than one sweep
    assert planner.n_sweeps_ == sweeps
    np.testing.assert_array_equal(planner.values_, values)
    np.testing.assert_array_equal(planner.q_grid_, q.reshape(3, n))


def test_dynamics_models_recover_linear_dynamics() -> None:
    """Each action's IGMN regression of the change recovers affine dynamics (the exact conditional mean)."""
    rng = np.random.default_rng(1)
    planner = _planner(2, delta=0.3, beta=0.01)
    A = [np.array([[0.01, 0.02], [-0.03, 0.0]]), np.zeros((2, 2)), np.array([[0.0, -0.01], [0.02, 0.01]])]
    b = [np.array([0.02, -0.01]), np.array([0.0, 0.03]), np.array([-0.02, 0.0])]
    for _ in range(3000):
        z = 0.2 + 0.6 * rng.random(2)
        a = int(rng.integers(3))
        s = planner.low + z * (planner.high - planner.low)
        s_next = planner.low + (z + A[a] @ z + b[a]) * (planner.high - planner.low)
        planner.learn(s, a, -1.0, s_next, False)
    z = 0.3 + 0.4 * rng.random((20, 2))
    predicted = planner.predict_next(z)
    for a in range(3):
        np.testing.assert_allclose(predicted[a], z + z @ A[a].T + b[a], atol=1e-4)


def test_untried_actions_look_optimistic_until_tried() -> None:
    planner = _planner(2, cells=4, optimistic_value=0.0)
    s = np.array([[0.1, 0.5]])
    np.testing.assert_array_equal(planner.q_values(s), [[0.0, 0.0, 0.0]])
    planner.learn(s[0], 1, -1.0, s[0] + 0.01, False)
    q = planner.q_values(s)[0]
    assert q[1] < 0.0 and q[0] == 0.0 and q[2] == 0.0  # only the tried pair has a planned (negative) value
    far = np.array([[-0.9, 3.5]])  # another cell: still all untried
    np.testing.assert_array_equal(planner.q_values(far), [[0.0, 0.0, 0.0]])
    # Just across the cell's lower edge in dim 0 (z = 0.249 < 0.25): untried, though one of the grid
    # nodes it interpolates from lies in the tried cell and holds the planned value.
    edge = np.array([[-1.0 + 0.249 * 3.0, 0.5]])
    np.testing.assert_array_equal(planner.q_values(edge), [[0.0, 0.0, 0.0]])


def test_replans_every_replan_every_transitions() -> None:
    planner = _planner(2, replan_every=5)
    rng = np.random.default_rng(2)
    s = _states(planner, 12, rng)
    planner.q_values(s[:1])
    assert planner.n_plans_ == 0  # nothing learned: nothing to plan
    for i in range(11):
        planner.learn(s[i], i % 3, -1.0, s[i + 1], False)
        planner.q_values(s[:1])
        # The first transition, then 5 new ones since the last plan: plans at 1, 6 and 11 learned.
        assert planner.n_plans_ == 1 + i // 5, i


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"grid_size": 1}, "grid_size"),
        ({"cells": 0}, "cells"),
        ({"min_visits": 0}, "min_visits"),
        ({"delta": 0.0}, "delta"),
        ({"beta": 1.5}, "beta"),
        ({"optimistic_value": float("inf")}, "optimistic_value"),
        ({"replan_every": 0}, "replan_every"),
        ({"grid_size": 1001}, "exceeds"),
    ],
)
def test_bad_parameters_name_themselves(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _planner(2, **kwargs)


@pytest.mark.parametrize(
    ("transition", "match"),
    [
        (([0.0, np.nan], 0, -1.0, [0.0, 0.0], False), "NaN or inf"),
        (([0.0, 0.0], 0, np.inf, [0.0, 0.0], False), "NaN or inf"),
        (([0.0, 0.0], 3, -1.0, [0.0, 0.0], False), "action"),
        (([0.0, 0.0, 0.0], 0, -1.0, [0.0, 0.0], False), "dims"),
    ],
)
def test_a_bad_transition_is_refused_and_changes_nothing(transition: tuple, match: str) -> None:
    planner = _planner(2)
    planner.learn(np.zeros(2), 1, -1.0, np.full(2, 0.1), False)
    before = (planner.visits_.copy(), planner.models[0].n_components_, planner.n_learned_)
    with pytest.raises(ValueError, match=match):
        planner.learn(*transition)
    assert np.array_equal(planner.visits_, before[0]) and planner.models[0].n_components_ == before[1]
    assert planner.n_learned_ == before[2]


def test_q_values_refuse_non_finite_states() -> None:
    with pytest.raises(ValueError, match="NaN or inf"):
        _planner(2).q_values(np.array([[0.0, np.nan]]))


def test_unbounded_box_and_bad_gamma_are_refused() -> None:
    with pytest.raises(ValueError, match="low/high.*finite"):
        GridPlanner(np.array([0.0, -np.inf]), np.array([1.0, 1.0]), 2, 0.9)
    with pytest.raises(ValueError, match="gamma"):
        GridPlanner(np.zeros(2), np.ones(2), 2, 1.5)


# ------------------------------------------------------------------ IGMNPlanner
MC = "MountainCar-v0"


def test_planner_options_reach_the_grid_planner() -> None:
    model = IGMNPlanner(
        MC,
        gamma=0.95,
        grid_size=11,
        cells=4,
        min_visits=2,
        optimistic_value=-1.0,
        max_iterations=7,
        tol=1e-3,
        replan_every=9,
        lookahead=False,
        igmn_kwargs={"min_shrink": 0.2},
        seed=0,
    )
    planner = model.planner
    assert isinstance(planner, GridPlanner) and isinstance(model.policy, PlannerPolicy)
    assert model.policy.planner is planner and model.policy_class is PlannerPolicy
    assert planner.gamma == 0.95 and planner.grid_size == 11 and planner.cells == 4 and planner.min_visits == 2
    assert planner.optimistic_value == -1.0 and planner.max_iterations == 7 and planner.tol == 1e-3
    assert planner.replan_every == 9 and planner.lookahead is False
    np.testing.assert_array_equal(planner.low, model.observation_space.low)
    np.testing.assert_array_equal(planner.high, model.observation_space.high)
    assert planner.n_actions == 3 and len(planner.models) == 3
    assert all(m.min_shrink == 0.2 for m in planner.models)  # the dynamics models' IGMN options
    assert model.buffer_size == 1 and model.replay_buffer.buffer_size == 1  # every transition learned at once


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"grid_size": 1}, "grid_size"),
        ({"cells": 0}, "cells"),
        ({"replan_every": 0}, "replan_every"),
        ({"gamma": 1.5}, "invalid IGMNPlanner hyperparameter gamma=1.5"),
        ({"exploration_initial_eps": -0.1}, "invalid IGMNPlanner hyperparameter exploration_initial_eps"),
    ],
)
def test_planner_bad_arguments_name_themselves(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        IGMNPlanner(MC, **kwargs)


def test_a_bad_planner_argument_closes_the_env(monkeypatch: pytest.MonkeyPatch) -> None:
    env = DummyVecEnv([lambda: gym.make(MC)])
    closed: list[bool] = []
    monkeypatch.setattr(env, "close", lambda: closed.append(True))
    with pytest.raises(ValueError, match="grid_size"):
        IGMNPlanner(env, grid_size=1)
    assert closed == [True]


def test_planner_takes_no_q_learning_arguments() -> None:
    for name, value in [("learning_rate", 0.1), ("buffer_size", 10), ("planner_kwargs", {})]:
        with pytest.raises(TypeError, match=name):
            IGMNPlanner(MC, **{name: value})


def test_planner_needs_a_bounded_observation_space(monkeypatch: pytest.MonkeyPatch) -> None:
    env = DummyVecEnv([lambda: gym.make("CartPole-v1")])  # CartPole's velocities are unbounded
    closed: list[bool] = []
    monkeypatch.setattr(env, "close", lambda: closed.append(True))
    with pytest.raises(ValueError, match=r"IGMNPlanner needs a bounded observation space: dims \[1, 3\] of "):
        IGMNPlanner(env)
    assert closed == [True]  # the env is not leaked
    with pytest.raises(ValueError, match=r"dims \[1, 3\]"):
        IGMNPlanner("CartPole-v1")


def test_planner_refuses_normalized_observations() -> None:
    env = VecNormalize(DummyVecEnv([lambda: gym.make(MC)]))
    model = IGMNPlanner(env)
    with pytest.raises(ValueError, match="IGMNPlanner needs raw observations: "):
        model.learn(10)
    raw = IGMNPlanner(VecNormalize(DummyVecEnv([lambda: gym.make(MC)]), norm_obs=False), grid_size=11)
    raw.learn(10)  # normalized rewards only: accepted
    assert raw.planner.n_learned_ == 10


def test_planner_predict_of_one_observation_is_a_0d_array() -> None:
    model = IGMNPlanner(MC, grid_size=11, seed=0).learn(50)
    obs = np.array([-0.5, 0.0], dtype=np.float32)
    greedy = model.predict(obs, deterministic=True)[0]
    assert isinstance(greedy, np.ndarray) and greedy.shape == ()
    assert int(greedy) == int(np.argmax(model.policy.q_values(obs[None])[0]))
    model.exploration_rate = 1.0
    np.random.seed(0)
    explored = [model.predict(obs)[0] for _ in range(60)]
    assert all(isinstance(a, np.ndarray) and a.shape == () for a in explored)
    assert {int(a) for a in explored} == {0, 1, 2}


def test_planner_policy_without_a_planner_refuses_to_act() -> None:
    env = gym.make(MC)
    policy = PlannerPolicy(env.observation_space, env.action_space)
    with pytest.raises(RuntimeError, match="no planner attached"):
        policy.q_values(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="planner has state dim 2 and 2 actions, expected 2 and 3"):
        policy.set_planner(GridPlanner(np.array([-1.2, -0.07]), np.array([0.6, 0.07]), 2, 0.99))


def test_planner_learns_every_transition_and_survives_save_and_load(tmp_path) -> None:
    model = IGMNPlanner(MC, grid_size=21, replan_every=20, seed=0)
    model.learn(300)
    assert model.planner.n_learned_ == 300 and model.planner.n_plans_ >= 300 // 20
    assert model._n_updates == 300 and model.replay_buffer.size() == 0
    states = np.array([[-0.5, 0.0], [-1.0, 0.05], [0.3, -0.03]])
    before = model.policy.q_values(states)
    model.save(tmp_path / "m.zip")
    loaded = IGMNPlanner.load(tmp_path / "m.zip", env=gym.make(MC))
    assert isinstance(loaded.planner, GridPlanner) and loaded.policy.planner is loaded.planner
    np.testing.assert_array_equal(loaded.policy.q_values(states), before)
    np.testing.assert_array_equal(loaded.planner.visits_, model.planner.visits_)
    loaded.learn(50, reset_num_timesteps=False)  # and it goes on learning
    assert loaded.planner.n_learned_ == 350
    assert IGMNPlanner.load(tmp_path / "m.zip").planner.n_learned_ == 300  # loads without an env too


def test_planner_seeded_runs_are_identical() -> None:
    runs = []
    for _ in range(2):
        model = IGMNPlanner(MC, grid_size=11, replan_every=20, exploration_initial_eps=0.5, seed=3).learn(300)
        runs.append((model.planner.visits_.copy(), model.planner.values_.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    other = IGMNPlanner(MC, grid_size=11, replan_every=20, exploration_initial_eps=0.5, seed=4).learn(300)
    assert not np.array_equal(other.planner.visits_, runs[0][0])


def _spy_on_the_planner(model: IGMNPlanner) -> list[tuple]:
    """The transitions the planner learns, as (state, action, reward, next_state, terminated), in order."""
    seen: list[tuple] = []
    original = model.planner.learn

    def spy(state, action, reward, next_state, terminated):  # type: ignore[no-untyped-def]
        seen.append((np.array(state), action, reward, np.array(next_state), terminated))
        original(state, action, reward, next_state, terminated)

    model.planner.learn = spy  # type: ignore[method-assign]
    return seen


def test_planner_transitions_reach_the_planner_with_terminal_states() -> None:
    """Each transition is learned once, with the terminal observation (not the reset one) when it ended."""
    model = IGMNPlanner(MC, grid_size=11, seed=0)
    seen = _spy_on_the_planner(model)
    model.learn(250)  # 200-step episodes: one time-limit truncation
    assert len(seen) == 250
    # A truncated step is not a termination, and its next state continues the trajectory (a step away).
    assert not any(t for *_, t in seen)
    s199, s200 = seen[199][0], seen[199][3]
    assert np.all(np.abs(s200 - s199) < 0.1)
    for (_, _, _, nxt, _), (cur, *_) in itertools.pairwise(seen[:199]):
        np.testing.assert_array_equal(nxt, cur)
    assert all(r == -1.0 for _, _, r, _, _ in seen)  # MountainCar's reward reaches the planner as is


class _GoalEnv(gym.Env):
    """A walk on the positions 0, 0.1, .., 1 from 0.5: action 1 steps up, action 0 down (not below 0); reaching 1
    terminates with reward 0, every other step pays -1."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.position = 5

    def reset(self, *, seed=None, options=None):  # type: ignore[no-untyped-def]
        super().reset(seed=seed)
        self.position = 5
        return np.array([self.position / 10], dtype=np.float32), {}

    def step(self, action):  # type: ignore[no-untyped-def]
        self.position = max(self.position + (1 if action == 1 else -1), 0)
        done = self.position == 10
        return np.array([self.position / 10], dtype=np.float32), 0.0 if done else -1.0, done, False, {}


def test_planner_terminal_transitions_reach_the_planner_as_terminations() -> None:
    """A terminated step is learned with terminated=True and its terminal observation, not the reset one."""
    # Random actions (a walk reaches the goal in ~75 steps on average), so that several episodes end.
    env = DummyVecEnv([_GoalEnv])
    model = IGMNPlanner(env, grid_size=11, exploration_initial_eps=1.0, exploration_final_eps=1.0, seed=0)
    seen = _spy_on_the_planner(model)
    model.learn(400)
    assert len(seen) == 400
    ends = [i for i, (*_, t) in enumerate(seen) if t]
    assert len(ends) >= 2, "fewer than two episodes reached the goal"
    for i in ends:
        state, action, reward, next_state, _ = seen[i]
        assert action == 1 and reward == 0.0 and next_state[0] == pytest.approx(1.0)  # not the reset 0.5
        assert state[0] == pytest.approx(0.9)
        if i + 1 < len(seen):
            assert seen[i + 1][0][0] == pytest.approx(0.5)  # the next episode starts from the reset state
    assert all(r == -1.0 for i, (_, _, r, _, _) in enumerate(seen) if i not in ends)
