"""IGMNPlanner: model-based RL on IGMN models of the dynamics, planned by value iteration on a grid.

Beyond the paper. One IGMN per action learns the state's change, which unlike Q is smooth in the
state; value iteration plans on that model over a grid of the observation box, with reward and
termination counted from the data and R-max exploration (:class:`~sb3_qigmn.planning.GridPlanner`).
For low-dimensional, bounded observation spaces (MountainCar-v0's two dims).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv

from sb3_qigmn.buffers import StackContents
from sb3_qigmn.common import StackAlgorithm, box_bounds
from sb3_qigmn.planning import GridPlanner
from sb3_qigmn.policies import ArrayQPolicy

__all__ = ["IGMNPlanner", "PlannerPolicy"]


class PlannerPolicy(ArrayQPolicy):
    """Greedy policy over the Q-values a :class:`~sb3_qigmn.planning.GridPlanner` plans.

    :class:`IGMNPlanner` builds the planner and attaches it with :meth:`set_planner`; it is then the
    policy's state (``planner.*`` in its ``state_dict``), so the policy saves, loads and acts on its own.
    """

    planner: GridPlanner | None = None  # attached by set_planner (or load_state_dict)
    encoded_observations: ClassVar[bool] = False  # the grid spans a Box's bounds

    def set_planner(self, planner: GridPlanner) -> None:
        """Attach the planner (its state dim and actions must match the spaces)."""
        if planner.dim != self.state_dim or planner.n_actions != self.n_actions:
            raise ValueError(
                f"planner has state dim {planner.dim} and {planner.n_actions} actions, "
                f"expected {self.state_dim} and {self.n_actions}"
            )
        self.planner = planner

    def _model_state(self) -> dict[str, Any] | None:
        return None if self.planner is None else {"planner": self.planner.get_state()}

    def _set_model_state(self, state: dict[str, Any]) -> None:
        self.set_planner(GridPlanner.from_state(state["planner"]))

    def _q_values(self, states: np.ndarray) -> np.ndarray:
        if self.planner is None:
            raise RuntimeError("PlannerPolicy has no planner attached: use it through IGMNPlanner")
        return self.planner.q_values(states)


class IGMNPlanner(StackAlgorithm):
    """Model-based Q-values: IGMN dynamics models, value iteration on a grid, R-max exploration.

    Every transition is learned as soon as it is stored (a stack of depth 1): into its action's
    dynamics model, the reward table and the visit counts. The policy acts greedily on the planned
    Q-values; a plan is redone after ``replan_every`` new transitions.

    :param policy: ``"PlannerPolicy"`` (the default), or the environment itself.
    :param env: the environment (gymnasium env, VecEnv or registered id); its observation space must
        be a bounded Box. ``None`` only for loading.
    :param gamma: discount factor; 1 plans a finite horizon of ``max_iterations`` sweeps.
    :param exploration_fraction: fraction of training over which epsilon goes linearly from
        ``exploration_initial_eps`` to ``exploration_final_eps``.
    :param exploration_initial_eps: initial probability of a random action (R-max explores: 0 by default).
    :param exploration_final_eps: final probability of a random action.
    :param delta: initial std of a dynamics component along each state dim, as a fraction of its range.
    :param beta: IGMN novelty level of the dynamics models.
    :param target_std: initial std of a component along each predicted change, in box-normalized units.
    :param grid_size: nodes per dim of the value grid.
    :param cells: bins per dim of the visit counts (exploration) and of the reward table.
    :param min_visits: tries of ``(action, cell)`` before it counts as known.
    :param optimistic_value: value of an unknown ``(action, cell)``: at least the best return reachable
        (0 for tasks that pay -1 per step until the goal).
    :param max_iterations: cap on value-iteration sweeps per plan.
    :param tol: a plan stops early when no value moves by more than this in a sweep.
    :param replan_every: transitions learned between plans.
    :param lookahead: act on one model step from the state itself (True) or on the grid's Q
        interpolated at the state (False, cheaper).
    :param igmn_kwargs: further :class:`~sb3_qigmn.IGMN` options for the dynamics models.
    :param stats_window_size: window of the rollout/* logging means.
    :param tensorboard_log: the log location for tensorboard (if None, no logging).
    :param policy_kwargs: extra arguments for the policy (it takes none of its own).
    :param verbose: 0 silent, 1 info, 2 debug.
    :param seed: seed of the pseudo-random generators.
    :param device: torch device; the policy has no torch parameters, so "cpu".
    :param _init_setup_model: whether to build the model at construction.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"PlannerPolicy": PlannerPolicy}
    policy: PlannerPolicy

    def __init__(
        self,
        policy: str | type[PlannerPolicy] | GymEnv = "PlannerPolicy",
        env: GymEnv | str | None = None,
        gamma: float = 0.99,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 0.0,
        exploration_final_eps: float = 0.0,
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
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        self._check_common_hyperparameters(locals(), "IGMNPlanner")
        super().__init__(
            policy,
            env,
            0.0,  # no learning rate: the models learn at the IGMN's own rate
            1,  # every transition reaches the models at once
            gamma,
            exploration_fraction,
            exploration_initial_eps,
            exploration_final_eps,
            "lifo",  # a stack of one: the order is moot
            stats_window_size,
            tensorboard_log,
            policy_kwargs,
            verbose,
            seed,
            device,
        )
        self.planner_kwargs = {
            "delta": delta,
            "beta": beta,
            "target_std": target_std,
            "grid_size": grid_size,
            "cells": cells,
            "min_visits": min_visits,
            "optimistic_value": optimistic_value,
            "max_iterations": max_iterations,
            "tol": tol,
            "replan_every": replan_every,
            "lookahead": lookahead,
            "igmn_kwargs": igmn_kwargs,
        }
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        # A new planner; load() then replaces it with the saved one (set_parameters: the policy's state).
        self.policy.set_planner(self._build_planner())

    @property
    def planner(self) -> GridPlanner | None:
        """The planner the policy acts with (the policy's state; None before the model is set up)."""
        policy = getattr(self, "policy", None)
        return None if policy is None else policy.planner

    def _build_planner(self) -> GridPlanner:
        """The GridPlanner over the observation box (ValueError, env closed, if the box is unbounded)."""
        assert isinstance(self.observation_space, spaces.Box)
        low, high, bounded = box_bounds(self.observation_space)
        if not bounded.all():
            if self.env is not None:
                self.env.close()
            raise ValueError(
                f"IGMNPlanner needs a bounded observation space: dims {np.flatnonzero(~bounded).tolist()} of "
                f"{self.observation_space} are unbounded (wrap the env to clip them, or use QIGMN)"
            )
        try:
            return GridPlanner(low, high, self.policy.n_actions, self.gamma, **self.planner_kwargs)
        except ValueError:
            if self.env is not None:
                self.env.close()
            raise

    @property
    def n_components_(self) -> int:
        """Gaussian components over all the dynamics models."""
        return 0 if self.planner is None else self.planner.n_components_

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        result = super()._setup_learn(*args, **kwargs)
        if self._vec_normalize_env is not None and self._vec_normalize_env.norm_obs:
            # The grid spans the observation space's bounds, which normalized observations ignore.
            raise ValueError("IGMNPlanner needs raw observations: use VecNormalize(norm_obs=False) or no VecNormalize")
        return result

    def _learn_stack(self, env_idx: int, stack: StackContents) -> None:
        """The stack's transitions into the planner's models, each once (the order is moot)."""
        assert self.planner is not None
        states, next_states, actions = self._stack_arrays(stack)
        for i in range(len(actions)):
            self.planner.learn(
                states[i], int(actions[i]), float(stack.rewards[i]), next_states[i], bool(stack.terminated[i])
            )
        self._n_updates += len(actions)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("planner/n_plans", self.planner.n_plans_)
        self.logger.record("igmn/n_components", self.planner.n_components_)
