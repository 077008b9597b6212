"""The single-pass replay stack of Q-IGMN (paper, section 5: "sampled from the most
recent observation to the oldest one, in a single pass ... after that, it is
emptied again")."""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["LIFOReplayBuffer", "StackContents"]

ReplayOrder = Literal["lifo", "fifo", "random"]


class StackContents(NamedTuple):
    """One env's stack, in the order it is to be learned.

    Shapes: ``observations`` and ``next_observations`` (n, *obs_shape),
    ``actions`` (n, action_dim), ``rewards``, ``terminated`` and ``truncated`` (n,).
    ``terminated`` excludes time-limit truncations (those are bootstrapped).
    """

    observations: np.ndarray
    next_observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray


class LIFOReplayBuffer(ReplayBuffer):
    """Per-environment stacks of transitions, popped once and then emptied.

    Each env pushes onto its own stack; when that stack is full or that env's
    episode ends (:meth:`ready_envs`), :meth:`pop` returns every transition
    once (newest first by default) and empties the stack.  Nothing is ever
    sampled twice.

    :param buffer_size: depth of *each* env's stack (the paper sets it to the
        episode length).  Unlike SB3's ``ReplayBuffer``, it is not divided by
        ``n_envs``: one env's learning must not depend on how many run beside it.
    :param observation_space: observation space
    :param action_space: action space
    :param device: unused (kept for the ``ReplayBuffer`` signature)
    :param n_envs: number of parallel environments
    :param optimize_memory_usage: not supported (must be False)
    :param handle_timeout_termination: record ``TimeLimit.truncated`` so that
        truncated transitions are bootstrapped (must be True)
    :param order: ``"lifo"`` (paper), ``"fifo"`` (oldest first) or
        ``"random"`` (a random permutation of the stack; the tuned CartPole configs use it).
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "cpu",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        order: ReplayOrder = "lifo",
    ) -> None:
        if optimize_memory_usage or not handle_timeout_termination:
            raise ValueError("LIFOReplayBuffer needs optimize_memory_usage=False and handle_timeout_termination=True")
        if order not in ("lifo", "fifo", "random"):
            raise ValueError(f"order must be 'lifo', 'fifo' or 'random', got {order!r}")
        if not isinstance(buffer_size, (int, np.integer)) or buffer_size < 1:
            raise ValueError(f"buffer_size must be a positive integer, got {buffer_size!r}")
        # The parent divides by n_envs; undo that so each stack has depth buffer_size.
        super().__init__(buffer_size * n_envs, observation_space, action_space, device, n_envs=n_envs)
        self.order = order
        self.env_pos = np.zeros(n_envs, dtype=np.int64)
        self._env_index = np.arange(n_envs)
        self._rng = np.random.default_rng()

    def seed(self, seed: int | None) -> None:
        """Seed the generator of ``order="random"``."""
        self._rng = np.random.default_rng(seed)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Push one transition per env onto that env's stack."""
        # Called once per env step: plain-int bookkeeping, since numpy reductions on an (n_envs,)
        # array cost microseconds each, more than the copies themselves.
        positions = self.env_pos.tolist()
        if max(positions) >= self.buffer_size:
            full = [i for i, p in enumerate(positions) if p >= self.buffer_size]
            raise RuntimeError(f"stack of env(s) {full} is full: pop() it before pushing more transitions")
        if self.n_envs == 1:
            # One env (the common case): row p of each array, one basic-index copy per array (a fancy-index
            # scatter and the per-env list below cost more than the copies themselves).
            row: Any = positions[0]
            truncated: Any = infos[0].get("TimeLimit.truncated", False)
        else:
            row = (self.env_pos, self._env_index)
            truncated = np.array([info.get("TimeLimit.truncated", False) for info in infos]).reshape(-1)
        shape = (self.n_envs, *self.obs_shape)
        self.observations[row] = np.asarray(obs).reshape(shape)
        self.next_observations[row] = np.asarray(next_obs).reshape(shape)
        self.actions[row] = np.asarray(action).reshape((self.n_envs, self.action_dim))
        self.rewards[row] = reward
        self.dones[row] = done
        # As SB3's ReplayBuffer: a flag per env, given as a bool or as a one-element array.
        self.timeouts[row] = truncated
        if self.n_envs == 1:
            self.env_pos[0] = row + 1  # a scalar store: an in-place ufunc costs microseconds here
        else:
            self.env_pos += 1
        self.pos = max(positions) + 1
        self.full = min(positions) + 1 == self.buffer_size

    def ready_envs(self) -> np.ndarray:
        """Indices of the envs whose stack is full or whose last transition ended an episode."""
        # Called once per env step, like add(): a Python loop over n_envs beats numpy's per-call cost.
        if self.n_envs == 1:  # the common case, without the enumerate and list
            return np.array([0] if self._is_ready(0, int(self.env_pos[0])) else [], dtype=np.int64)
        return np.array([i for i, p in enumerate(self.env_pos.tolist()) if self._is_ready(i, p)], dtype=np.int64)

    def any_ready(self) -> bool:
        """Whether some env's stack is ready (``ready_envs().size > 0``, without building the array)."""
        if self.n_envs == 1:
            return self._is_ready(0, int(self.env_pos[0]))
        return any(self._is_ready(i, p) for i, p in enumerate(self.env_pos.tolist()))

    def _is_ready(self, env_idx: int, p: int) -> bool:
        """Whether env ``env_idx``'s stack, holding ``p`` transitions, is full or ended its episode."""
        return p > 0 and (p >= self.buffer_size or self.dones[p - 1, env_idx] > 0)

    def pop(self, env_idx: int) -> StackContents:
        """Return env ``env_idx``'s transitions once, in ``order``, and empty its stack."""
        n = int(self.env_pos[env_idx])
        if self.order == "lifo":
            idx = np.arange(n - 1, -1, -1)
        elif self.order == "fifo":
            idx = np.arange(n)
        else:
            idx = self._rng.permutation(n)
        done = self.dones[idx, env_idx] > 0
        truncated = self.timeouts[idx, env_idx] > 0
        contents = StackContents(
            observations=self.observations[idx, env_idx].copy(),
            next_observations=self.next_observations[idx, env_idx].copy(),
            actions=self.actions[idx, env_idx].copy(),
            rewards=self.rewards[idx, env_idx].astype(np.float64),
            terminated=done & ~truncated,
            truncated=truncated,
        )
        self.env_pos[env_idx] = 0
        self.pos = int(self.env_pos.max())
        self.full = False
        return contents

    def size(self) -> int:
        """Number of transitions currently held, over all envs."""
        return int(self.env_pos.sum())

    def reset(self) -> None:
        super().reset()
        self.env_pos[:] = 0

    def sample(self, batch_size: int, env: VecNormalize | None = None):  # type: ignore[override]
        raise NotImplementedError("LIFOReplayBuffer is popped once per stack (pop()), never sampled")
