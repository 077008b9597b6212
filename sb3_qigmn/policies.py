"""Policies that act greedily on Q-values computed in numpy: IGMNPolicy (paper, Algorithm 4)."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.common.utils import is_vectorized_box_observation, is_vectorized_observation

from sb3_qigmn.igmn import IGMN, all_finite

__all__ = [
    "ArrayQPolicy",
    "IGMNPolicy",
    "check_spaces",
    "encode_observations",
    "flatten_state",
    "state_space",
    "unflatten_state",
]

# Observation spaces that are encoded as a vector of indicators (one-hot), as SB3's preprocess_obs does for DQN.
_ENCODED = (spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)


def _plain(value: Any) -> Any:
    """A leaf of a model's state as ``torch.load(weights_only=True)`` takes it: arrays become tensors,
    numpy scalars Python ones (str, None and Python scalars stay)."""
    if isinstance(value, np.ndarray):
        return th.from_numpy(np.array(value, copy=True))
    if isinstance(value, np.generic):
        return value.item()
    return value


def flatten_state(state: Mapping[str, Any], prefix: str = "") -> OrderedDict[str, Any]:
    """A nested model state (dicts, lists of dicts, numpy leaves) as a flat ``state_dict``.

    Keys are dotted paths (``"igmn.means_"``, ``"planner.models.0.sp_"``), as torch names the
    parameters of nested modules; an empty dict is kept as a leaf.
    """
    flat: OrderedDict[str, Any] = OrderedDict()
    for key, value in state.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(flatten_state(value, name + "."))
        elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            flat.update(flatten_state({str(i): v for i, v in enumerate(value)}, name + "."))
        else:
            flat[name] = _plain(value)
    return flat


def _listify(node: Any) -> Any:
    """Dicts whose keys are 0..n-1 (from :func:`flatten_state`'s lists) back to lists."""
    if not isinstance(node, dict) or not node:
        return node
    node = {k: _listify(v) for k, v in node.items()}
    if all(k.isdigit() for k in node) and sorted(map(int, node)) == list(range(len(node))):
        return [node[str(i)] for i in range(len(node))]
    return node


def unflatten_state(flat: Mapping[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`flatten_state`: nested dicts and lists, tensors back to numpy arrays."""
    root: dict[str, Any] = {}
    for name, value in flat.items():
        *path, leaf = name.split(".")
        node = root
        for part in path:
            node = node.setdefault(part, {})
        node[leaf] = value.detach().cpu().numpy() if isinstance(value, th.Tensor) else value
    return _listify(root)


def check_spaces(
    observation_space: spaces.Space,
    action_space: spaces.Space,
    algorithm: str = "QIGMN",
    encoded_observations: bool = True,
) -> None:
    """Raise a TypeError naming the space when Q-IGMN cannot handle it.

    Q-IGMN models the joint vector [state, Q_1..Q_|A|]: the state must be a small real vector (a Box, or
    a Discrete, MultiDiscrete or MultiBinary observation read as indicators: :func:`encode_observations`)
    and the actions a finite set.

    :param encoded_observations: whether the algorithm takes the indicator-encoded spaces (the planner,
        whose grid spans a Box's bounds, does not)
    """
    if not isinstance(action_space, spaces.Discrete):
        hint = {
            spaces.Box: "continuous actions need an actor (see SAC/TD3) or a discretizing ActionWrapper",
            spaces.MultiDiscrete: "flatten the action combinations into one Discrete space with an ActionWrapper",
            spaces.MultiBinary: "map the binary vectors to one gymnasium.spaces.Discrete with an ActionWrapper",
        }.get(type(action_space), "use a gymnasium.spaces.Discrete action space")
        raise TypeError(f"{algorithm} supports only Discrete action spaces, got action space {action_space}: {hint}")
    if int(action_space.start) != 0:
        # SB3 picks actions as indices 0..n-1 and passes them to the env as they are (its env checker warns).
        raise TypeError(
            f"{algorithm} supports only Discrete action spaces that start at 0, got action space {action_space}: "
            "shift the actions with a gymnasium.ActionWrapper (action + start)"
        )
    if isinstance(observation_space, _ENCODED):
        if not encoded_observations:
            raise TypeError(
                f"{algorithm} supports only Box observation spaces, got observation space {observation_space}: "
                "its grid spans a Box's bounds (use QIGMN, which reads these observations one-hot)"
            )
        return
    if isinstance(observation_space, spaces.Dict):
        raise TypeError(
            f"{algorithm} does not support Dict observation spaces, got observation space {observation_space}: "
            "wrap the env with gymnasium.wrappers.FlattenObservation"
        )
    if not isinstance(observation_space, spaces.Box):
        kinds = "Box, Discrete, MultiDiscrete and MultiBinary" if encoded_observations else "Box"
        raise TypeError(
            f"{algorithm} supports only {kinds} observation spaces, got observation space {observation_space}: "
            "wrap the env with gymnasium.wrappers.FlattenObservation"
        )
    if is_image_space(observation_space, check_channels=False) or len(observation_space.shape) > 2:
        raise TypeError(
            f"{algorithm} does not support image observations, got observation space {observation_space}: "
            "an IGMN update costs O(dim^2), so reduce images to a small feature vector first (a pretrained encoder, "
            "or gymnasium.wrappers.ResizeObservation + GrayscaleObservation + FlattenObservation to a few dozen dims)"
        )


def state_space(observation_space: spaces.Space) -> spaces.Box:
    """The Box of the state vector the model reads: a Box itself (flattened where it is used); a Discrete
    or MultiDiscrete observation as one indicator per value, and MultiBinary's bits, in [0, 1].

    Why indicators: a Discrete observation's index is a label, not a position (state 3 is not between
    states 2 and 4), so a model linear in the state would read an order that is not there. One-hot, as
    SB3's ``preprocess_obs`` gives DQN, a single component's Q is linear in the indicators: a table's
    shape, one value per state (learned slowly from one action's target at a time: docs/research/tuning.md,
    "One-hot states").
    """
    if isinstance(observation_space, spaces.Box):
        return observation_space
    if isinstance(observation_space, spaces.Discrete):
        dim = int(observation_space.n)
    elif isinstance(observation_space, spaces.MultiDiscrete):
        dim = int(np.sum(observation_space.nvec))
    elif isinstance(observation_space, spaces.MultiBinary):
        dim = int(np.prod(observation_space.shape))
    else:
        raise TypeError(f"no state vector for observation space {observation_space} (check_spaces refuses it)")
    return spaces.Box(0.0, 1.0, (dim,), np.float64)


def _indicator_rows(values: np.ndarray, starts: np.ndarray, sizes: np.ndarray, space: spaces.Space) -> np.ndarray:
    """One-hot rows of integer ``values`` (n, m), sub-space j taking ``sizes[j]`` values from ``starts[j]``.

    :return: array of shape (n, sum(sizes)), float64: a 1 at each sub-space's offset plus its index
    """
    index = values - starts
    inside = np.all((index >= 0) & (index < sizes) & (index == np.round(index)), axis=1)
    if not inside.all():
        bad = np.flatnonzero(~inside).tolist()
        raise ValueError(f"observation rows {bad} are not in the observation space {space}")
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    states = np.zeros((len(values), int(np.sum(sizes))))
    states[np.arange(len(values))[:, None], (offsets + index).astype(np.int64)] = 1.0
    return states


def encode_observations(observations: np.ndarray, observation_space: spaces.Space) -> np.ndarray:
    """A batch of observations as the states the model reads (:func:`state_space`).

    :param observations: array of shape (n, *observation_space.shape), or a single observation
    :return: array of shape (n, state_dim), float64 (ValueError for a value outside a non-Box space)
    """
    if isinstance(observation_space, spaces.Box):
        return np.asarray(observations, dtype=np.float64).reshape(-1, int(np.prod(observation_space.shape)))
    obs = np.asarray(observations, dtype=np.float64)
    if not all_finite(obs):
        raise ValueError(f"observations contain NaN or inf (observation space {observation_space})")
    if isinstance(observation_space, spaces.Discrete):
        start, size = np.array([observation_space.start]), np.array([observation_space.n])
        return _indicator_rows(obs.reshape(-1, 1), start, size, observation_space)
    if isinstance(observation_space, spaces.MultiDiscrete):
        sizes = np.asarray(observation_space.nvec).reshape(-1)  # start: gymnasium >= 1.0 (0 before)
        starts = np.broadcast_to(np.asarray(getattr(observation_space, "start", 0)).reshape(-1), sizes.shape)
        return _indicator_rows(obs.reshape(-1, len(sizes)), starts, sizes, observation_space)
    bits = obs.reshape(-1, int(np.prod(observation_space.shape)))
    inside = np.all((bits == 0.0) | (bits == 1.0), axis=1)
    if not inside.all():
        bad = np.flatnonzero(~inside).tolist()
        raise ValueError(f"observation rows {bad} are not in the observation space {observation_space}")
    return bits


class ArrayQPolicy(BasePolicy):
    """Greedy policy over Q-values that a numpy model computes (no torch parameters).

    Subclasses implement :meth:`_q_values` on validated states, and :meth:`_model_state` /
    :meth:`_set_model_state`: the model the policy acts with is its ``state_dict``, so the policy saves,
    loads and predicts on its own (``policy.save``, ``IGMNPolicy.load``) and SB3's ``get_parameters`` /
    ``set_parameters`` carry it. The entries are tensors (the arrays, exactly) and Python values, as
    ``torch.load(weights_only=True)`` takes them.

    :param observation_space: a Box observation space (flattened to the state vector), or a Discrete,
        MultiDiscrete or MultiBinary one (read as indicators: :func:`state_space`)
    :param action_space: a Discrete action space
    :param lr_schedule: unused (no optimizer), kept for the SB3 signature
    """

    # Whether the policy takes Discrete, MultiDiscrete and MultiBinary observations (as indicators).
    encoded_observations: ClassVar[bool] = True

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule | None = None,
        **kwargs: Any,
    ) -> None:
        check_spaces(observation_space, action_space, type(self).__name__, self.encoded_observations)
        super().__init__(observation_space, action_space, **kwargs)
        self.state_space = state_space(observation_space)
        self.state_dim = int(np.prod(self.state_space.shape))  # type: ignore[arg-type]
        self.n_actions = int(action_space.n)  # type: ignore[attr-defined]
        self._box_observations = isinstance(observation_space, spaces.Box)

    def obs_to_states(self, observations: np.ndarray) -> np.ndarray:
        """Observations as the states the model reads: (n, *obs_shape) -> (n, state_dim) float64.

        A Box's are its values, flattened (a reshape: the training loop's hot path); the other spaces' are
        indicators (:func:`encode_observations`).
        """
        if self._box_observations:
            return np.asarray(observations, dtype=np.float64).reshape(-1, self.state_dim)
        return encode_observations(observations, self.observation_space)

    def set_training_mode(self, mode: bool) -> None:
        """Put the policy in training or evaluation mode (``nn.Module.train``), only when it changes.

        SB3 calls this at every rollout; the module walk costs more than a step's recall, so a call that
        changes nothing returns at once. The policy has no layers whose mode matters.
        """
        if self.training != mode:
            super().set_training_mode(mode)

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

    # ------------------------------------------------------------ state
    def _model_state(self) -> dict[str, Any] | None:
        """The model's nested state (numpy leaves), or None when no model is attached."""
        raise NotImplementedError

    def _set_model_state(self, state: dict[str, Any]) -> None:
        """Attach the model a nested state describes (KeyError / ValueError when it is not valid)."""
        raise NotImplementedError

    def state_dict(self, *args: Any, destination: Any = None, prefix: str = "", keep_vars: bool = False) -> Any:
        """The attached model as a flat ``state_dict`` (empty without one)."""
        state = self._model_state()
        return OrderedDict() if state is None else flatten_state(state, prefix)

    def load_state_dict(self, state_dict: Mapping[str, Any], strict: bool = True, assign: bool = False) -> Any:
        """Attach the model ``state_dict`` describes, with torch's errors for mismatched keys.

        ``strict``: the keys must be exactly this policy's (a policy with no model yet takes any
        complete state). Otherwise the given entries replace the current ones and the rest stay. The
        result is checked whole before it is attached: on any error the policy keeps its model.
        """
        current = self.state_dict()
        missing = [k for k in current if k not in state_dict]
        unexpected = [k for k in state_dict if current and k not in current]
        name = type(self).__name__
        if strict and (missing or unexpected):
            raise RuntimeError(
                f"Error(s) in loading state_dict for {name}:\n\t"
                + (f"Missing key(s) in state_dict: {', '.join(map(repr, missing))}. " if missing else "")
                + (f"Unexpected key(s) in state_dict: {', '.join(map(repr, unexpected))}." if unexpected else "")
            )
        merged = {**current, **{k: v for k, v in state_dict.items() if k not in unexpected}}
        try:
            self._set_model_state(unflatten_state(merged))
        except (KeyError, ValueError, TypeError) as exc:
            raise RuntimeError(f"Error(s) in loading state_dict for {name}:\n\t{exc}") from exc
        return th.nn.modules.module._IncompatibleKeys(missing, unexpected)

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
        # A batch of Box observations is answered by its shape; any other shape (and any other space) goes
        # to SB3's tests, which also raise their error for a wrong one.
        if self._box_observations:
            vectorized = obs.shape[1:] == self.observation_space.shape or is_vectorized_box_observation(
                obs, self.observation_space  # type: ignore[arg-type]
            )
        else:
            vectorized = is_vectorized_observation(obs, self.observation_space)
        actions = self.q_values(self.obs_to_states(obs)).argmax(axis=1)
        return (actions if vectorized else actions.squeeze(axis=0)), state

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        states = self.obs_to_states(th.as_tensor(observation).cpu().numpy())
        return th.as_tensor(np.argmax(self.q_values(states), axis=1))

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)


def _check_finite(name: str, value: np.ndarray | None, shape: tuple[int, ...]) -> None:
    """ValueError unless ``value`` is None or a finite array of ``shape``."""
    if value is not None and (np.shape(value) != shape or not np.all(np.isfinite(value))):
        raise ValueError(f"{name} must be finite with shape {shape}, got shape {np.shape(value)}")


class IGMNPolicy(ArrayQPolicy):
    """Greedy policy over the Q-values the IGMN recalls from the state (plus the prior, if any).

    :class:`~sb3_qigmn.QIGMN` builds the estimator and attaches it with :meth:`set_estimator`; it is
    then the policy's state (``igmn.*`` and ``prior_weights`` in its ``state_dict``).
    """

    igmn: IGMN | None = None  # attached by set_estimator (or load_state_dict)
    prior_weights: np.ndarray | None = None
    prior_centre: np.ndarray | None = None

    def set_estimator(
        self, igmn: IGMN, prior_weights: np.ndarray | None = None, prior_centre: np.ndarray | None = None
    ) -> None:
        """Attach the joint [state, Q] estimator (dim = state_dim + n_actions).

        :param prior_weights: the prior's weights ``W``, shape (n_actions, state_dim): the Q-values
            become ``recall + states @ W.T``; None: the recall alone
        :param prior_centre: shape (state_dim,): the prior term reads ``(states - prior_centre) @ W.T``
            (a prior drawn on the state scaled by its bounds); None: the raw states
        """
        if igmn.dim != self.state_dim + self.n_actions:
            raise ValueError(f"estimator has dim {igmn.dim}, expected {self.state_dim} + {self.n_actions}")
        _check_finite("prior_weights", prior_weights, (self.n_actions, self.state_dim))
        _check_finite("prior_centre", prior_centre, (self.state_dim,))
        if prior_centre is not None and prior_weights is None:
            raise ValueError("prior_centre needs prior_weights")
        self.igmn = igmn
        self.prior_weights = prior_weights
        self.prior_centre = prior_centre

    def _model_state(self) -> dict[str, Any] | None:
        if self.igmn is None:
            return None
        state: dict[str, Any] = {"igmn": self.igmn.get_state()}
        if self.prior_weights is not None:
            state["prior_weights"] = self.prior_weights
        if self.prior_centre is not None:
            state["prior_centre"] = self.prior_centre
        return state

    def _set_model_state(self, state: dict[str, Any]) -> None:
        prior, centre = state.get("prior_weights"), state.get("prior_centre")  # no centre: saved raw (or before it)
        self.set_estimator(
            IGMN.from_state(state["igmn"]),
            None if prior is None else np.asarray(prior, dtype=float),
            None if centre is None else np.asarray(centre, dtype=float),
        )

    def _q_values(self, states: np.ndarray) -> np.ndarray:
        if self.igmn is None:
            raise RuntimeError("IGMNPolicy has no estimator attached: build it with QIGMN, or load a saved policy")
        q = self.igmn.recall(states, self.state_dim, check_input=False)
        if self.prior_weights is not None:
            q += self.prior_values(states)  # recall's result is a new array, so adding in place is safe
        return q  # type: ignore[return-value]

    def prior_values(self, states: np.ndarray) -> np.ndarray:
        """The prior's term ``W_a . (s - centre)`` of the Q-values (needs ``prior_weights``; no centre: ``W_a . s``).

        :param states: array of shape (n, state_dim), float64
        :return: array of shape (n, n_actions)
        """
        assert self.prior_weights is not None
        # np.dot: the same BLAS product as ``@`` (bit for bit), with less of numpy's dispatch per call.
        if self.prior_centre is None:
            return np.dot(states, self.prior_weights.T)
        return np.dot(states - self.prior_centre, self.prior_weights.T)
