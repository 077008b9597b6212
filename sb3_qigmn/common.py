"""What QIGMN and IGMNPlanner share: SB3's off-policy loop around a per-env stack, epsilon-greedy acting,
and the checks that keep non-finite data out of the model."""

from __future__ import annotations

import warnings
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    RolloutReturn,
    Schedule,
    TrainFreq,
    TrainFrequencyUnit,
)
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv

from sb3_qigmn.buffers import LIFOReplayBuffer, ReplayOrder, StackContents
from sb3_qigmn.igmn import all_finite
from sb3_qigmn.policies import ArrayQPolicy, check_spaces

__all__ = [
    "StackAlgorithm",
    "add_moments",
    "box_bounds",
    "carry_over_correlation",
    "merge_moments",
    "next_state_r2",
    "own_value_r2",
    "paired_correlation",
    "row_moments",
    "transition_moments",
]

# A bound at or beyond this magnitude is treated as "unbounded" (some envs use float32 max instead of inf).
_UNBOUNDED = 1e30


def box_bounds(space: spaces.Box) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flattened ``low`` and ``high`` (float64) of a Box, and a mask of the dims bounded on both sides."""
    low = space.low.astype(np.float64).reshape(-1)
    high = space.high.astype(np.float64).reshape(-1)
    bounded = np.isfinite(low) & np.isfinite(high) & (np.abs(low) < _UNBOUNDED) & (np.abs(high) < _UNBOUNDED)
    return low, high, bounded


def bounds_scaling(space: spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-width per flattened dim, (d,) each, so that ``(s - centre) / half`` spans [-1, 1]
    on every dim bounded on both sides; 0 and 1 on the others (left raw)."""
    low, high, bounded = box_bounds(space)
    bounded = bounded & (high > low)
    centre = np.where(bounded, (np.where(bounded, low, 0.0) + np.where(bounded, high, 0.0)) / 2.0, 0.0)
    half = np.where(bounded, (np.where(bounded, high, 1.0) - np.where(bounded, low, -1.0)) / 2.0, 1.0)
    return centre, half


def transition_moments(
    states: np.ndarray, actions: np.ndarray, next_states: np.ndarray, n_actions: int
) -> tuple[np.ndarray, np.ndarray]:
    """The mean and the co-moment matrix of ``z = [s, one_hot(a), s']`` over a batch of transitions.

    :param states: array of shape (n, d), n >= 1
    :param actions: int array of shape (n,)
    :param next_states: array of shape (n, d)
    :param n_actions: the number of actions
    :return: arrays of shape (q,) and (q, q), ``q = 2 d + n_actions``: the mean of ``z`` and the sum over
        the batch of the outer products of ``z - mean``
    """
    return row_moments(np.concatenate([states, np.eye(n_actions)[actions], next_states], axis=1))


def row_moments(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mean and the co-moment matrix (the sum of the outer products of ``z - mean``) of the rows of ``z``.

    :param z: array of shape (n, q), n >= 1
    :return: arrays of shape (q,) and (q, q)
    """
    mean = z.mean(axis=0)
    dev = z - mean
    return mean, dev.T @ dev


def merge_moments(
    a: tuple[np.ndarray, np.ndarray], n_a: int, b: tuple[np.ndarray, np.ndarray], n_b: int
) -> tuple[np.ndarray, np.ndarray]:
    """The mean and co-moment matrix (:func:`transition_moments`) of two batches together, from theirs (Chan,
    Golub and LeVeque's pairwise update: no sums of raw squares, so a dim far from 0 keeps its spread's digits).

    :param a: the mean (q,) and co-moment (q, q) of ``n_a`` rows
    :param b: the same of ``n_b`` rows
    :return: the mean (q,) and co-moment (q, q) of the ``n_a + n_b`` rows
    """
    n = n_a + n_b
    delta = b[0] - a[0]
    return a[0] + delta * (n_b / n), a[1] + b[1] + np.outer(delta, delta) * (n_a * n_b / n)


def add_moments(
    total: tuple[np.ndarray, np.ndarray] | None, count: int, batch: tuple[np.ndarray, np.ndarray], n: int
) -> tuple[tuple[np.ndarray, np.ndarray], int]:
    """A running total of moments (:func:`row_moments`) with a batch of ``n`` rows added; a total that is None or
    of another width (a new observation space) is replaced by the batch.

    :return: the moments (q,) and (q, q) of every row so far, and their count
    """
    if total is None or total[0].shape != batch[0].shape:
        return batch, n
    return merge_moments(total, count, batch, n), count + n


def next_state_r2(comoment: np.ndarray, state_dim: int, n_actions: int) -> tuple[np.ndarray, int]:
    """Per state dim, the share of the variance of its next value that a linear function of the state and the
    action explains (the R^2 of least squares), from the co-moment of ``[s, one_hot(a), s']``.

    :param comoment: array of shape (q, q), ``q = 2 * state_dim + n_actions``
    :return: array of shape (state_dim,) (nan where the next value never varies), and the number of
        regressors ``p = state_dim + n_actions - 1`` (the first action's column is the intercept's)
    """
    inputs = np.r_[np.arange(state_dim), state_dim + np.arange(1, n_actions)]
    outputs = state_dim + n_actions + np.arange(state_dim)
    c_xx = comoment[np.ix_(inputs, inputs)]
    c_xy = comoment[np.ix_(inputs, outputs)]
    beta = np.linalg.lstsq(c_xx, c_xy, rcond=None)[0]  # least squares: singular for a dim that never varies
    explained = np.einsum("id,id->d", c_xy, beta)
    total = np.diag(comoment)[outputs]
    varies = total > 0.0
    return np.where(varies, explained / np.where(varies, total, 1.0), np.nan), len(inputs)


def own_value_r2(comoment: np.ndarray, state_dim: int, n_actions: int) -> np.ndarray:
    """Per state dim, the share of the variance of its next value that a linear function of its own value
    explains (the squared correlation of ``s_i`` and ``s'_i``), from the co-moment of ``[s, one_hot(a), s']``.

    :param comoment: array of shape (q, q), ``q = 2 * state_dim + n_actions``
    :return: array of shape (state_dim,); nan where either value never varies
    """
    return paired_correlation(comoment, np.arange(state_dim), state_dim + n_actions + np.arange(state_dim)) ** 2


def carry_over_correlation(comoment: np.ndarray, state_dim: int) -> np.ndarray:
    """Per state dim, the correlation between its value at an episode's end and at the next episode's start,
    from the co-moment (:func:`row_moments`) of the rows ``[end, start]`` of the episode boundaries seen.

    :param comoment: array of shape (2 * state_dim, 2 * state_dim)
    :return: array of shape (state_dim,); nan where either value never varies (a start the reset fixes)
    """
    return paired_correlation(comoment, np.arange(state_dim), state_dim + np.arange(state_dim))


def paired_correlation(comoment: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The correlation of column ``first[i]`` with column ``second[i]``, from a co-moment matrix.

    :param comoment: array of shape (q, q)
    :param first: int array of shape (k,)
    :param second: int array of shape (k,)
    :return: array of shape (k,); nan where either column never varies
    """
    spread = np.diag(comoment)[first] * np.diag(comoment)[second]
    varies = spread > 0.0
    return np.where(varies, comoment[first, second] / np.sqrt(np.where(varies, spread, 1.0)), np.nan)


def _next_observations(new_obs: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> list[Any]:
    """Each env's observation after a step: its terminal observation where the episode ended (the VecEnv
    has already reset it, so ``new_obs`` holds the next episode's first), else its row of ``new_obs``."""
    observations = []
    for i in range(len(dones)):
        terminal = infos[i].get("terminal_observation") if dones[i] else None
        observations.append(new_obs[i] if terminal is None else terminal)
    return observations


SelfStackAlgorithm = TypeVar("SelfStackAlgorithm", bound="StackAlgorithm")


class StackAlgorithm(OffPolicyAlgorithm):
    """An SB3 off-policy algorithm whose model learns each transition once, from a per-env stack.

    Subclasses set ``policy_aliases`` (the first alias is the default policy) and implement
    :meth:`_learn_stack`. Arguments as in :class:`~stable_baselines3.DQN`; ``policy`` may also be the
    environment itself (``QIGMN("CartPole-v1")``).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {}
    policy: ArrayQPolicy
    replay_buffer: LIFOReplayBuffer
    exploration_schedule: Schedule

    def __init__(
        self,
        policy: str | type[BasePolicy] | GymEnv,
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        buffer_size: int,
        gamma: float,
        exploration_fraction: float,
        exploration_initial_eps: float,
        exploration_final_eps: float,
        replay_order: ReplayOrder,
        stats_window_size: int,
        tensorboard_log: str | None,
        policy_kwargs: dict[str, Any] | None,
        verbose: int,
        seed: int | None,
        device: th.device | str,
    ) -> None:
        policy, env = self._resolve_policy_and_env(policy, env)
        device = self._cpu_device(device)
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=0,  # a stack is learned as soon as it is ready
            batch_size=1,  # unused: every transition is learned once
            tau=1.0,
            gamma=gamma,
            # The stacks are checked after every env step, in _on_step (see collect_rollouts).
            train_freq=(1, "step"),
            gradient_steps=1,
            action_noise=None,
            replay_buffer_class=LIFOReplayBuffer,
            replay_buffer_kwargs={"order": replay_order},
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=None,  # checked below, with a TypeError that names the space
            support_multi_env=True,
        )
        if self.env is not None:
            try:
                # The policy class says whether it reads Discrete-like observations (the planner's does not).
                encoded = getattr(self.policy_class, "encoded_observations", True)
                check_spaces(self.observation_space, self.action_space, type(self).__name__, encoded)
            except TypeError:
                self.env.close()
                raise
        self.exploration_fraction = exploration_fraction
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.replay_order = replay_order
        self.exploration_rate = 0.0

    @classmethod
    def _resolve_policy_and_env(
        cls, policy: str | type[BasePolicy] | GymEnv, env: GymEnv | str | None
    ) -> tuple[str | type[BasePolicy], GymEnv | str | None]:
        """Accept ``Algo(env)``, ``Algo("<Policy>", env)`` and ``Algo(env=..., policy=...)``.

        A first argument that is an environment, or a string that is not a policy alias, is the
        environment (with the default policy). A policy *class* (as ``load()`` passes) is always a
        policy, and ``env=None`` is allowed.
        """
        default = next(iter(cls.policy_aliases))
        if isinstance(policy, (gym.Env, VecEnv)):
            if env is not None:
                raise TypeError(f"{cls.__name__} got an environment as `policy` and another as `env`")
            return default, policy
        if isinstance(policy, str) and policy not in cls.policy_aliases:
            if env is not None:
                raise ValueError(f"Policy {policy!r} unknown: {cls.__name__}'s policy is {default!r}")
            return default, policy
        return policy, env

    @classmethod
    def _cpu_device(cls, device: th.device | str) -> th.device:
        """The CPU: the model runs in numpy and the policy holds no torch parameters, so SB3's
        ``policy.device`` (inferred from parameters) is always the CPU; ``model.device`` must agree."""
        requested = th.device(device) if not isinstance(device, str) or device != "auto" else th.device("cpu")
        if requested.type != "cpu":
            warnings.warn(f"{cls.__name__} runs in numpy on the CPU: device={str(device)!r} is ignored", stacklevel=3)
        return th.device("cpu")

    @staticmethod
    def _check_common_hyperparameters(params: dict[str, Any], name: str) -> None:
        """ValueError naming the first bad hyperparameter shared by both algorithms (before any env is built)."""
        checks = {
            "gamma": 0.0 <= params["gamma"] <= 1.0,
            "exploration_fraction": 0.0 <= params["exploration_fraction"] <= 1.0,
            "exploration_initial_eps": 0.0 <= params["exploration_initial_eps"] <= 1.0,
            "exploration_final_eps": 0.0 <= params["exploration_final_eps"] <= 1.0,
        }
        for key, ok in checks.items():
            if not ok:
                raise ValueError(f"invalid {name} hyperparameter {key}={params[key]!r}")

    def _setup_model(self) -> None:
        super()._setup_model()
        self.replay_buffer.seed(self.seed)
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )

    # ----------------------------------------------------------------- acting
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy action (``deterministic=True``), else epsilon-greedy, one draw per env (as DQN)."""
        actions, state = self.policy.predict(observation, state, episode_start, deterministic)
        if deterministic:
            return actions, state
        return self._explore(actions), state

    def _explore(self, actions: np.ndarray) -> np.ndarray:
        """Epsilon-greedy on greedy ``actions`` (any shape): each replaced by a uniform one with
        probability ``exploration_rate``, one draw per entry from numpy's global generator (as DQN)."""
        if self.exploration_rate <= 0.0:
            return actions
        flat = np.atleast_1d(actions).copy()
        explore = np.random.rand(len(flat)) < self.exploration_rate
        if explore.any():
            flat[explore] = np.random.randint(self.policy.n_actions, size=int(explore.sum()))
        return flat.reshape(np.shape(actions))

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """The training loop's action: :meth:`predict`'s epsilon-greedy on the policy's Q-values, without
        its input checks. ``_last_obs`` is the VecEnv's batch, shape (n_envs, *obs_shape), and every one
        was checked finite on arrival (``_setup_learn``, ``_store_transition``); the checks cost about
        half of an acting step's own time on CartPole. The actions are the same, bit for bit."""
        assert self._last_obs is not None, "self._last_obs was not set"
        states = self.policy.obs_to_states(self._last_obs)
        actions = self._explore(self._greedy_actions(self.policy._q_values(states)))
        return actions, actions  # a Discrete action space: the buffer stores the actions as taken

    def _greedy_actions(self, q: np.ndarray) -> np.ndarray:
        """The training loop's greedy actions on Q-values (n_envs, n_actions): the first best (argmax)."""
        return q.argmax(axis=1)

    def _current_exploration_rate(self) -> float:
        """Epsilon for the next step: the schedule's (QIGMN makes it 0 while frozen)."""
        return self.exploration_schedule(self._current_progress_remaining)

    def _on_step(self) -> None:
        """Update epsilon from its schedule, as DQN does, then learn every stack that is ready.

        SB3 calls this after each env step's transition is stored: learning here is what
        ``train_freq=(1, "step")`` with one gradient step would do, without a rollout per step. The
        ``train/*`` records are then those of the last step that learned a stack (an episode's end).
        """
        self.exploration_rate = self._current_exploration_rate()
        self.logger.record("rollout/exploration_rate", self.exploration_rate)
        # Most steps leave every stack filling: train() (and its logger records) only when one is ready.
        if self.replay_buffer.any_ready():
            self.train(gradient_steps=self.gradient_steps, batch_size=self.batch_size)

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """SB3's ``collect_rollouts``, run over the rest of ``learn()``'s budget in one rollout.

        The stacks are learned after every step (:meth:`_on_step`), so a rollout's end marks no
        learning. One rollout per step cost a tenth of the training time (SB3's per-rollout calls and
        callbacks) on a model that acts in microseconds; the steps, their order and the model are the
        same. The budget is counted as SB3 counts it: ``learn(n)`` stops at the first step with
        ``num_timesteps >= n``.
        """
        remaining = -(-(self._total_timesteps - self.num_timesteps) // env.num_envs)  # vec steps, rounded up
        rollout = TrainFreq(max(1, remaining), TrainFrequencyUnit.STEP)
        return super().collect_rollouts(
            env, callback, rollout, replay_buffer, action_noise, learning_starts, log_interval  # type: ignore[arg-type]
        )

    # ------------------------------------------------------ storing, checking
    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        result = super()._setup_learn(*args, **kwargs)
        if self._last_obs is not None and not np.all(np.isfinite(self._last_obs)):
            raise ValueError("env.reset() returned a non-finite observation (NaN or inf)")
        return result

    def _store_transition(
        self,
        replay_buffer: LIFOReplayBuffer,  # type: ignore[override]
        buffer_action: np.ndarray,
        new_obs: np.ndarray,  # type: ignore[override]
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Refuse non-finite data before it reaches the stack, naming the step and env."""
        # The per-env test only when an episode ended (its terminal observation is in infos) or the
        # step's arrays are not all finite: all_finite is one reduction per array in the common case.
        if dones.any() or not all_finite(new_obs, reward):
            self._check_finite_transition(new_obs, reward, dones, infos)
        if not self.policy._box_observations:
            self._check_encodable(new_obs, dones, infos)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _check_encodable(self, new_obs: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Raise a ValueError naming the env whose next (or terminal) observation is outside a Discrete,
        MultiDiscrete or MultiBinary observation space (its indicators do not exist)."""
        for i, obs_i in enumerate(_next_observations(new_obs, dones, infos)):
            try:
                self.policy.obs_to_states(np.asarray(obs_i)[None])
            except ValueError:
                raise ValueError(
                    f"env {i} returned observation {np.asarray(obs_i).tolist()} at step {self.num_timesteps}, "
                    f"outside the observation space {self.observation_space}. The transition was not stored; "
                    "the model is unchanged."
                ) from None

    def _check_finite_transition(
        self, new_obs: np.ndarray, reward: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]
    ) -> None:
        """Raise a ValueError naming the env whose next (or terminal) observation or reward is not finite."""
        for i, obs_i in enumerate(_next_observations(new_obs, dones, infos)):
            if not (np.all(np.isfinite(obs_i)) and np.isfinite(reward[i])):
                what = "reward" if np.all(np.isfinite(obs_i)) else "observation"
                raise ValueError(
                    f"env {i} returned a non-finite {what} (NaN or inf) at step {self.num_timesteps}: "
                    f"observation={np.asarray(obs_i).tolist()}, reward={float(reward[i])}. The transition was "
                    "not stored; the model is unchanged (wrap the env in VecCheckNan to find the cause)."
                )

    # --------------------------------------------------------------- learning
    def train(self, gradient_steps: int, batch_size: int) -> None:
        """Learn every stack that is ready (full, or its episode ended), once, then empty it.

        Called after every env step (:meth:`_on_step`), and by SB3's loop after each rollout, when
        no stack is left ready. The arguments are unused: every transition is learned once.
        """
        for env_idx in self.replay_buffer.ready_envs():
            self._learn_stack(int(env_idx), self.replay_buffer.pop(int(env_idx)))

    def _learn_stack(self, env_idx: int, stack: StackContents) -> None:
        """Learn one popped stack of env ``env_idx``."""
        raise NotImplementedError

    def _stack_arrays(self, stack: StackContents) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A popped stack's states and next states as the model reads them (not normalized), (n, state_dim)
        float64, and actions, (n,) int64."""
        n = len(stack.rewards)
        states = self.policy.obs_to_states(stack.observations)
        next_states = self.policy.obs_to_states(stack.next_observations)
        return states, next_states, stack.actions.reshape(n).astype(np.int64)

    def learn(
        self: SelfStackAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfStackAlgorithm:
        """SB3's ``learn``; TensorBoard runs are named after the class unless ``tb_log_name`` is given."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    # ----------------------------------------------------------- persistence
    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        # The model lives in the policy's state_dict (tensors and Python values), so SB3's save/load and
        # get_parameters/set_parameters carry it; there is no optimizer.
        return ["policy"], []
