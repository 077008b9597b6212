"""Policies that act greedily on Q-values computed in numpy: IGMNPolicy (paper, Algorithm 4)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.common.utils import is_vectorized_observation

from sb3_qigmn.igmn import IGMN, all_finite

__all__ = ["ArrayQPolicy", "IGMNPolicy", "check_spaces"]


def check_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """Raise a TypeError naming the space when Q-IGMN cannot handle it.

    Q-IGMN models the joint vector [state, Q_1..Q_|A|]: the state must be a
    small real vector and the actions a finite set.
    """
    if not isinstance(action_space, spaces.Discrete):
        hint = {
            spaces.Box: "continuous actions need an actor (see SAC/TD3) or a discretizing ActionWrapper",
            spaces.MultiDiscrete: "flatten the action combinations into one Discrete space with an ActionWrapper",
            spaces.MultiBinary: "map the binary vectors to one gymnasium.spaces.Discrete with an ActionWrapper",
        }.get(type(action_space), "use a gymnasium.spaces.Discrete action space")
        raise TypeError(f"QIGMN supports only Discrete action spaces, got action space {action_space}: {hint}")
    if isinstance(observation_space, spaces.Dict):
        raise TypeError(
            f"QIGMN does not support Dict observation spaces, got observation space {observation_space}: "
            "wrap the env with gymnasium.wrappers.FlattenObservation"
        )
    if not isinstance(observation_space, spaces.Box):
        raise TypeError(
            f"QIGMN supports only Box observation spaces, got observation space {observation_space}: "
            "wrap the env with gymnasium.wrappers.FlattenObservation (Discrete observations become one-hot)"
        )
    if is_image_space(observation_space, check_channels=False) or len(observation_space.shape) > 2:
        raise TypeError(
            f"QIGMN does not support image observations, got observation space {observation_space}: an IGMN update "
            "costs O(dim^2), so reduce images to a small feature vector first (e.g. a pretrained encoder, or "
            "gymnasium.wrappers.ResizeObservation + GrayscaleObservation + FlattenObservation to a few dozen dims)"
        )


class ArrayQPolicy(BasePolicy):
    """Greedy policy over Q-values that a numpy model computes (no torch parameters).

    Subclasses implement :meth:`_q_values` on validated states.

    :param observation_space: a Box observation space (flattened to the state vector)
    :param action_space: a Discrete action space
    :param lr_schedule: unused (no optimizer), kept for the SB3 signature
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule | None = None,
        **kwargs: Any,
    ) -> None:
        check_spaces(observation_space, action_space)
        super().__init__(observation_space, action_space, **kwargs)
        self.state_dim = int(np.prod(observation_space.shape))  # type: ignore[arg-type]
        self.n_actions = int(action_space.n)  # type: ignore[attr-defined]

    def q_values(self, states: np.ndarray) -> np.ndarray:
        """Q-values of each state.

        :param states: array of shape (n, state_dim)
        :return: array of shape (n, n_actions)
        """
        states = np.asarray(states, dtype=np.float64)
        if not all_finite(states):
            bad = np.flatnonzero(~np.isfinite(states).all(axis=1)).tolist()
            raise ValueError(f"observation rows {bad} contain NaN or inf")
        if states.ndim != 2 or states.shape[1] != self.state_dim:
            raise ValueError(f"expected states of shape (n, {self.state_dim}), got shape {states.shape}")
        return self._q_values(states)

    def _q_values(self, states: np.ndarray) -> np.ndarray:
        """Q-values of checked, finite float64 states, (n, state_dim) -> (n, n_actions)."""
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy actions, in numpy end to end (no tensor round trip on the hot path).

        Same contract as ``BasePolicy.predict``: a single observation gives a 0-d action array, a
        batch gives shape (n,). Exploration is added by the algorithm's ``predict``, as in DQN.
        """
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(
                "You have passed a tuple to the predict() function instead of a Numpy array. "
                "You are probably mixing Gym API with SB3 VecEnv API: `obs, info = env.reset()` (Gym) "
                "vs `obs = vec_env.reset()` (SB3 VecEnv)."
            )
        if isinstance(observation, dict):
            raise TypeError(f"{type(self).__name__} takes array observations, not dicts (see FlattenObservation)")
        obs = np.asarray(observation)
        vectorized = is_vectorized_observation(obs, self.observation_space)
        actions = self.q_values(obs.reshape(-1, self.state_dim)).argmax(axis=1)
        return (actions if vectorized else actions.squeeze(axis=0)), state

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        states = th.as_tensor(observation).reshape(-1, self.state_dim).cpu().numpy()
        return th.as_tensor(np.argmax(self.q_values(states), axis=1))

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)


class IGMNPolicy(ArrayQPolicy):
    """Greedy policy over the Q-values the IGMN recalls from the state (plus the prior, if any).

    The estimator is owned by :class:`~sb3_qigmn.QIGMN` (pickled with the algorithm, not stored in a
    torch ``state_dict``) and attached here with :meth:`set_estimator`.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        self.igmn: IGMN | None = None
        self.prior_weights: np.ndarray | None = None

    def set_estimator(self, igmn: IGMN, prior_weights: np.ndarray | None = None) -> None:
        """Attach the joint [state, Q] estimator (dim = state_dim + n_actions).

        :param prior_weights: the prior's weights ``W``, shape (n_actions, state_dim): the Q-values
            become ``recall + states @ W.T``; None: the recall alone
        """
        if igmn.dim != self.state_dim + self.n_actions:
            raise ValueError(f"estimator has dim {igmn.dim}, expected {self.state_dim} + {self.n_actions}")
        if prior_weights is not None and (
            np.shape(prior_weights) != (self.n_actions, self.state_dim) or not np.all(np.isfinite(prior_weights))
        ):
            raise ValueError(
                f"prior_weights must be finite with shape ({self.n_actions}, {self.state_dim}), "
                f"got shape {np.shape(prior_weights)}"
            )
        self.igmn = igmn
        self.prior_weights = prior_weights

    def _q_values(self, states: np.ndarray) -> np.ndarray:
        if self.igmn is None:
            raise RuntimeError("IGMNPolicy has no estimator attached: use it through QIGMN")
        q = self.igmn.recall(states, self.state_dim, check_input=False)
        if self.prior_weights is not None:
            q = q + self.prior_values(states)
        return q  # type: ignore[return-value]

    def prior_values(self, states: np.ndarray) -> np.ndarray:
        """The prior's term ``W_a . s`` of the Q-values (needs ``prior_weights``).

        :param states: array of shape (n, state_dim), float64
        :return: array of shape (n, n_actions)
        """
        assert self.prior_weights is not None
        return states @ self.prior_weights.T
