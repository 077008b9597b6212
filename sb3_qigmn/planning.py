"""Model-based Q-values: per-action IGMN models of the dynamics, planned on a grid by value iteration.

Beyond the paper. Q-IGMN's Q-learning never solved MountainCar-v0 (docs/research/tuning.md): the -110 window
needs a near-optimal policy from the first episodes, and the Q of MountainCar is far from what a few
Gaussian components can fit. Its dynamics are not: they are smooth in the state, so an IGMN regression
of the state change, one per action, is accurate after a few episodes. This module plans on that
model instead of learning Q directly:

* **Dynamics.** For each action ``a`` an :class:`~sb3_qigmn.IGMN` over ``[z(s), z(s') - z(s)]``, with
  ``z(s) = (s - low) / (high - low)`` the box-normalized state; ``recall`` of the change given ``z(s)``
  (Gaussian-mixture regression) predicts the next state.
* **Reward and termination** are tabular: the mean reward of ``(a, cell of s)`` over ``cells`` bins per
  dim, and the fraction of the observed next states in each fine cell (the value grid's cells) that
  ended the episode.
* **Exploration** is R-max (Brafman & Tennenholtz 2002): a pair ``(a, cell of s)`` tried fewer than
  ``min_visits`` times is worth ``optimistic_value``, so the greedy policy heads for what it has not
  tried, and stops doing so once everything reachable is known.
* **Planning** is value iteration on a ``grid_size``-per-dim grid of the box: the model's next state
  from every node, the value there by multilinear interpolation between the nodes,
  ``Q(s, a) = r(s, a) + gamma (1 - P(end | s')) V(s')`` and ``V = max_a Q``, for at most
  ``max_iterations`` sweeps, from the last plan's ``V`` when ``gamma < 1`` and from ``V = 0`` when
  ``gamma = 1`` (a finite horizon). The policy's Q-values at a state are one model step from the state
  itself with ``V`` interpolated there (``lookahead``), or else the grid's Q interpolated. A plan is
  redone when ``replan_every`` transitions were learned since the last one, at the next query.

The grid has ``grid_size ** d`` nodes, so this is for low-dimensional, bounded states (MountainCar's 2
dims); :class:`GridPlanner` refuses more than ``MAX_GRID_NODES``.

This module stays free of torch, gymnasium and stable-baselines3 imports, like ``igmn.py``.
"""

from __future__ import annotations

import itertools
from typing import Any

import numba
import numpy as np

from sb3_qigmn.igmn import IGMN, all_finite

__all__ = ["GridPlanner", "MAX_GRID_NODES"]

# Value iteration touches every node x action x 2^d corners per sweep; past this it is no longer interactive.
MAX_GRID_NODES = 1_000_000
# What get_state / from_state carry besides the models.
_CONSTRUCTOR_ARGS = (
    "low", "high", "n_actions", "gamma", "delta", "beta", "target_std", "grid_size", "cells", "min_visits",
    "optimistic_value", "max_iterations", "tol", "replan_every", "lookahead", "igmn_kwargs",
)  # fmt: skip
_FITTED = ("visits_", "reward_sums_", "next_visits_", "next_ends_", "values_", "q_grid_")
_COUNTERS = ("n_learned_", "n_plans_", "n_sweeps_", "_learned_at_plan")


@numba.njit(cache=True)
def _value_iteration(
    reward: np.ndarray,
    unknown: np.ndarray,
    optimistic_value: float,
    corners: np.ndarray,
    coefs: np.ndarray,
    values: np.ndarray,
    max_iterations: int,
    tol: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Sweeps of ``Q = r + P V`` (R-max: ``optimistic_value`` where unknown) and ``V = max_a Q``, compiled.

    Each row's sum runs over its corners in order from 0, as a CSR matrix-vector product does: the
    same values as the sparse product this replaced, without a (A N,) temporary per operation.

    Parameters
    ----------
    reward : ndarray of shape (A * N,), rows in (action, node) order
    unknown : ndarray of bool, shape (A * N,)
    optimistic_value : float
    corners : ndarray of int, shape (A * N, 2^d): the node indices of each row's interpolation
    coefs : ndarray of shape (A * N, 2^d): ``gamma (1 - P(end))`` times the interpolation weights
    values : ndarray of shape (N,): the start
    max_iterations : int
    tol : float
        Stop after the first sweep in which no value moved by more than ``tol``.

    Returns
    -------
    values : ndarray of shape (N,)
    q : ndarray of shape (A * N,): the last sweep's Q
    sweeps : int
    """
    n_nodes = values.size
    n_actions = reward.size // n_nodes
    q = np.empty(reward.size)
    values = values.copy()
    new_values = np.empty(n_nodes)
    sweeps = 0
    while sweeps < max_iterations:
        for row in range(reward.size):
            if unknown[row]:
                q[row] = optimistic_value  # R-max: the untried look as good as possible
                continue
            acc = 0.0
            for c in range(corners.shape[1]):
                acc += coefs[row, c] * values[corners[row, c]]
            q[row] = reward[row] + acc
        change = 0.0
        for node in range(n_nodes):
            best = q[node]
            for a in range(1, n_actions):
                best = max(best, q[a * n_nodes + node])
            change = max(change, abs(best - values[node]))
            new_values[node] = best
        values, new_values = new_values, values
        sweeps += 1
        if change <= tol:
            break
    return values, q, sweeps


class GridPlanner:
    """Q-values planned on a grid over a learned IGMN model of the dynamics (see the module docstring).

    Parameters
    ----------
    low, high : array-like of shape (d,)
        Finite bounds of the state box; states are clipped into it.
    n_actions : int
    gamma : float
        Discount in [0, 1].
    delta : float, default=0.05
        Initial std of a dynamics component along each state dim, as a fraction of its range.
    beta : float, default=0.1
        IGMN novelty level of the dynamics models.
    target_std : float, default=0.03
        Initial std of a component along each predicted change, in box-normalized units.
    grid_size : int, default=81
        Nodes per dim of the value grid (>= 2).
    cells : int, default=6
        Bins per dim of the visit counts (exploration) and the reward table. Fewer bins, less to explore
        (docs/research/tuning.md compares 6 and 8 on MountainCar-v0).
    min_visits : int, default=1
        Tries of ``(action, cell)`` before it counts as known.
    optimistic_value : float, default=0.0
        Value of an unknown ``(action, cell)``; it should be at least the best return reachable
        (0 for tasks that pay -1 per step until the goal).
    max_iterations : int, default=300
        Cap on value-iteration sweeps per plan.
    tol : float, default=1e-4
        A plan stops early when no value moves by more than this in a sweep.
    replan_every : int, default=50
        Transitions learned between plans.
    lookahead : bool, default=True
        Act on one step of the model from the state itself, ``r + gamma (1 - P(end)) V(model(s, a))``
        (``n_actions`` recalls per query); False interpolates the grid's Q at the state instead (cheaper;
        on MountainCar-v0 the two were not separated by the tuning seeds: docs/research/tuning.md).
    igmn_kwargs : dict, optional
        Further :class:`~sb3_qigmn.IGMN` options for the dynamics models.
    """

    def __init__(
        self,
        low: np.ndarray,
        high: np.ndarray,
        n_actions: int,
        gamma: float,
        *,
        delta: float = 0.05,
        beta: float = 0.1,
        target_std: float = 0.03,
        grid_size: int = 81,
        cells: int = 6,
        min_visits: int = 1,
        optimistic_value: float = 0.0,
        max_iterations: int = 300,
        tol: float = 1e-4,
        replan_every: int = 50,
        lookahead: bool = True,
        igmn_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.low = np.asarray(low, dtype=np.float64).reshape(-1)
        self.high = np.asarray(high, dtype=np.float64).reshape(-1)
        self.n_actions = int(n_actions)
        self.gamma = float(gamma)
        self.grid_size = grid_size
        self.cells = cells
        self.min_visits = min_visits
        self.optimistic_value = float(optimistic_value)
        self.max_iterations = max_iterations
        self.tol = tol
        self.replan_every = replan_every
        self.lookahead = lookahead
        self.delta, self.beta, self.target_std = delta, beta, target_std
        self.igmn_kwargs = None if igmn_kwargs is None else dict(igmn_kwargs)
        self._check_parameters(delta, beta, target_std)
        d = self.dim
        self.models = [
            IGMN(
                2 * d,
                np.concatenate([np.full(d, delta), np.full(d, target_std)]),
                beta,
                # Mixture of experts: the state alone places a point (and creates components), as in recall.
                novelty_dims=np.arange(d),
                posterior_dims=np.arange(d),
                **(igmn_kwargs or {}),
            )
            for _ in range(self.n_actions)
        ]
        self.visits_ = np.zeros((self.n_actions, cells**d))
        self.reward_sums_ = np.zeros((self.n_actions, cells**d))
        n_fine = (grid_size - 1) ** d
        self.next_visits_ = np.zeros(n_fine)
        self.next_ends_ = np.zeros(n_fine)
        axes = [np.linspace(0.0, 1.0, grid_size)] * d
        # (grid_size**d, d) box-normalized nodes, the last dim varying fastest (C order).
        self._nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
        # The 2^d corners of a grid cell, in itertools.product((0, 1), repeat=d) order: as 0/1 steps per dim,
        # and as offsets of the flat (C order) node index from the cell's lower corner.
        self._strides = np.array([grid_size ** (d - 1 - i) for i in range(d)], dtype=np.int64)
        self._corner_bits = np.array(list(itertools.product((False, True), repeat=d)))
        self._corner_offsets = self._corner_bits @ self._strides
        self.values_ = np.zeros(len(self._nodes))  # V on the nodes
        self.q_grid_ = np.full((self.n_actions, len(self._nodes)), self.optimistic_value)
        self.n_learned_ = 0
        self.n_plans_ = 0
        self.n_sweeps_ = 0  # of the last plan
        self._learned_at_plan = 0

    def _check_parameters(self, delta: float, beta: float, target_std: float) -> None:
        d = self.low.size
        checks = {
            "low/high": self.low.shape == self.high.shape
            and d >= 1
            and bool(np.all(np.isfinite(self.low) & np.isfinite(self.high) & (self.high > self.low))),
            "n_actions": self.n_actions >= 1,
            "gamma": 0.0 <= self.gamma <= 1.0,
            "delta": delta > 0.0 and np.isfinite(delta),
            "beta": 0.0 < beta <= 1.0,
            "target_std": target_std > 0.0 and np.isfinite(target_std),
            "grid_size": isinstance(self.grid_size, (int, np.integer)) and self.grid_size >= 2,
            "cells": isinstance(self.cells, (int, np.integer)) and self.cells >= 1,
            "min_visits": isinstance(self.min_visits, (int, np.integer)) and self.min_visits >= 1,
            "optimistic_value": bool(np.isfinite(self.optimistic_value)),
            "max_iterations": isinstance(self.max_iterations, (int, np.integer)) and self.max_iterations >= 1,
            "tol": self.tol >= 0.0,
            "replan_every": isinstance(self.replan_every, (int, np.integer)) and self.replan_every >= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(
                    f"invalid GridPlanner parameter {name}: got {self._shown(name, delta, beta, target_std)}"
                )
        if self.grid_size**d > MAX_GRID_NODES:
            raise ValueError(
                f"GridPlanner grid of {self.grid_size}^{d} = {self.grid_size**d:,} nodes exceeds {MAX_GRID_NODES:,}: "
                "the planner is for low-dimensional states; lower grid_size"
            )

    def _shown(self, name: str, delta: float, beta: float, target_std: float) -> str:
        local = {"delta": delta, "beta": beta, "target_std": target_std}
        if name == "low/high":
            return f"low={self.low.tolist()!r}, high={self.high.tolist()!r} (need finite bounds, high > low)"
        return repr(local.get(name, getattr(self, name, None)))

    # ------------------------------------------------------------ state
    def get_state(self) -> dict[str, Any]:
        """Everything that defines the planner, as numpy arrays, Python values and its models' states."""
        state: dict[str, Any] = {name: getattr(self, name) for name in _CONSTRUCTOR_ARGS}
        state["low"], state["high"] = self.low.copy(), self.high.copy()
        state.update({name: getattr(self, name).copy() for name in _FITTED})
        state.update({name: int(getattr(self, name)) for name in _COUNTERS})
        state["models"] = [m.get_state() for m in self.models]
        return state

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> GridPlanner:
        """The planner :meth:`get_state` described (KeyError for a missing entry, ValueError for a bad one)."""
        missing = [k for k in (*_CONSTRUCTOR_ARGS, *_FITTED, *_COUNTERS, "models") if k not in state]
        if missing:
            raise KeyError(f"GridPlanner state is missing {missing}")
        planner = cls(**{name: state[name] for name in _CONSTRUCTOR_ARGS})
        for name in _FITTED:
            value = np.array(state[name], dtype=np.float64)
            expected = getattr(planner, name).shape
            if value.shape != expected or not np.all(np.isfinite(value)):
                raise ValueError(f"GridPlanner state {name} must be finite with shape {expected}, got {value.shape}")
            setattr(planner, name, value)
        for name in _COUNTERS:
            setattr(planner, name, int(state[name]))
        if len(state["models"]) != planner.n_actions:
            raise ValueError(f"GridPlanner state has {len(state['models'])} models, expected {planner.n_actions}")
        models = [IGMN.from_state(m) for m in state["models"]]
        if any(m.dim != 2 * planner.dim for m in models):
            raise ValueError(f"GridPlanner state models must have dim {2 * planner.dim}")
        planner.models = models
        return planner

    @property
    def dim(self) -> int:
        """Dimension ``d`` of the state."""
        return self.low.size

    # ------------------------------------------------------------ geometry
    def _normalize(self, states: np.ndarray) -> np.ndarray:
        """(n, d) states to box-normalized coordinates in [0, 1] (clipped)."""
        return np.clip((states - self.low) / (self.high - self.low), 0.0, 1.0)

    def _cell_index(self, z: np.ndarray, bins: int) -> np.ndarray:
        """(n, d) normalized points to flat indices of ``bins`` equal bins per dim, shape (n,)."""
        idx = np.minimum((z * bins).astype(np.int64), bins - 1)
        return np.ravel_multi_index(tuple(idx.T), (bins,) * self.dim)

    def _interpolation(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Multilinear interpolation onto the grid: corner node indices and weights, each (n, 2^d).

        ``(weights * f[nodes]).sum(1)`` is exact for any f affine in z (tested).
        """
        g = self.grid_size - 1
        pos = z * g
        base = np.minimum(pos.astype(np.int64), g - 1)  # the cell's lower corner (z = 1 in the last cell)
        frac = pos - base
        nodes = (base @ self._strides)[:, None] + self._corner_offsets[None]
        # The product over dims, in dim order, of frac where the corner is the upper one and 1 - frac else.
        weights = np.prod(np.where(self._corner_bits[None], frac[:, None, :], 1.0 - frac[:, None, :]), axis=2)
        return nodes, weights

    # ------------------------------------------------------------ learning
    def learn(self, state: np.ndarray, action: int, reward: float, next_state: np.ndarray, terminated: bool) -> None:
        """Learn one transition: its action's dynamics model, the reward table, the counts.

        :param state: array of shape (d,)
        :param next_state: array of shape (d,): the true next state (the terminal one when ``terminated``)
        :param terminated: the episode ended in ``next_state`` (not a time-limit truncation)
        """
        state = np.asarray(state, dtype=np.float64).reshape(1, -1)
        next_state = np.asarray(next_state, dtype=np.float64).reshape(1, -1)
        # Checked before anything is updated, so a bad transition leaves the planner as it was.
        if state.shape[1] != self.dim or next_state.shape[1] != self.dim:
            raise ValueError(f"expected states of {self.dim} dims, got {state.shape[1]} and {next_state.shape[1]}")
        if not (isinstance(action, (int, np.integer)) and 0 <= action < self.n_actions):
            raise ValueError(f"action must be an int in [0, {self.n_actions}), got {action!r}")
        if not all_finite(state, next_state, np.asarray(reward, dtype=np.float64)):
            raise ValueError("transition contains NaN or inf (state, next_state or reward)")
        z = self._normalize(state)
        z_next = self._normalize(next_state)
        self.models[action].learn(np.concatenate([z[0], z_next[0] - z[0]]), check_input=False)
        cell = self._cell_index(z, self.cells)[0]
        self.visits_[action, cell] += 1
        self.reward_sums_[action, cell] += reward
        fine = self._cell_index(z_next, self.grid_size - 1)[0]
        self.next_visits_[fine] += 1
        self.next_ends_[fine] += float(terminated)
        self.n_learned_ += 1

    def predict_next(self, z: np.ndarray) -> np.ndarray:
        """The models' next states (normalized, clipped) from normalized states ``z`` (n, d): (n_actions, n, d)."""
        out = np.empty((self.n_actions, len(z), self.dim))
        for a, model in enumerate(self.models):
            change = model.recall(z, self.dim, check_input=False) if model.n_components_ else 0.0
            out[a] = np.clip(z + change, 0.0, 1.0)
        return out

    def _mean_reward(self, cells: np.ndarray) -> np.ndarray:
        """Mean observed reward of each (action, coarse cell) in ``cells`` (n,): (n_actions, n); 0 if untried."""
        return self.reward_sums_[:, cells] / np.maximum(self.visits_[:, cells], 1)

    def _next_terms(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each action's predicted next state from normalized states ``z`` (n, d), as the grid sees it.

        :return: the next states' interpolation corners and weights, each (n_actions * n, 2^d), rows in
            (action, state) order, and the chance that each ends the episode, (n_actions * n,)
        """
        flat = self.predict_next(z).reshape(-1, self.dim)
        nodes, weights = self._interpolation(flat)
        fine = self._cell_index(flat, self.grid_size - 1)
        return nodes, weights, self.next_ends_[fine] / np.maximum(self.next_visits_[fine], 1)

    # ------------------------------------------------------------ planning
    def plan(self) -> None:
        """Value iteration on the grid over the current model (the module docstring's equations)."""
        cells = self._cell_index(self._nodes, self.cells)
        known = self.visits_[:, cells] >= self.min_visits  # (A, N)
        nodes, weights, p_end = self._next_terms(self._nodes)  # rows (A * N)
        # Row (a, node) of the discounted, interpolated transition: gamma (1 - P(end)) times the 2^d
        # interpolation weights of that node's predicted next state, on its corner nodes.
        n_nodes = len(self._nodes)
        coefs = self.gamma * (1.0 - p_end)[:, None] * weights
        reward = self._mean_reward(cells).ravel()
        # Warm start from the last plan when gamma < 1 (a contraction: the same fixed point from any start,
        # in far fewer sweeps). With gamma = 1 the cap on sweeps is the horizon, so each plan starts at 0.
        start = self.values_.copy() if self.gamma < 1.0 else np.zeros(n_nodes)
        # int32 corners (the grid has at most MAX_GRID_NODES): half the memory a sweep reads, same sums.
        corners = nodes.astype(np.int32)
        values, q, sweeps = _value_iteration(
            reward, ~known.ravel(), self.optimistic_value, corners, coefs, start, self.max_iterations, self.tol
        )
        q = q.reshape(self.n_actions, n_nodes)
        self.values_, self.q_grid_ = values, q
        self.n_plans_ += 1
        self.n_sweeps_ = sweeps
        self._learned_at_plan = self.n_learned_

    def q_values(self, states: np.ndarray) -> np.ndarray:
        """Planned Q-values, replanning first when ``replan_every`` transitions are new.

        :param states: array of shape (n, d)
        :return: array of shape (n, n_actions): the grid's Q interpolated at each state, and
            ``optimistic_value`` for an action not yet known in the state's cell
        """
        if self.n_learned_ - self._learned_at_plan >= self.replan_every or (self.n_plans_ == 0 and self.n_learned_):
            self.plan()
        states = np.asarray(states, dtype=np.float64).reshape(-1, self.dim)
        if not all_finite(states):
            raise ValueError("states contain NaN or inf")
        z = self._normalize(states)
        cells = self._cell_index(z, self.cells)
        if self.lookahead:
            q = self._lookahead(z, cells)
        else:
            nodes, weights = self._interpolation(z)
            q = np.einsum("ank,nk->na", self.q_grid_[:, nodes], weights)
        known = self.visits_[:, cells] >= self.min_visits  # (A, n)
        return np.where(known.T, q, self.optimistic_value)

    def _lookahead(self, z: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """One step of the model from the states themselves, then V interpolated: (n, n_actions)."""
        nodes, weights, p_end = self._next_terms(z)
        v_next = (weights * self.values_[nodes]).sum(axis=1).reshape(self.n_actions, -1)
        p_end = p_end.reshape(self.n_actions, -1)
        return (self._mean_reward(cells) + self.gamma * (1.0 - p_end) * v_next).T

    @property
    def n_components_(self) -> int:
        """Components over all the dynamics models."""
        return sum(m.n_components_ for m in self.models)
