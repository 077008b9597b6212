"""Experiment (not in the product): a try that can no longer reach the threshold hands over mid-episode.

The defaults try each new model for one whole episode. On Acrobot most random linear policies never swing
the arm up and play out all 500 steps (-500), though after 101 steps of -1 the threshold of -100 is out
of their reach. On a task that pays costs (every reward seen <= 0, a threshold < 0), a try whose return
has already fallen below the threshold cannot reach it with rewards like those seen: this variant then
starts a new model at once, in the same episode, and judges each model on the return of its own try (the
episode's return less what it had earned before the model began). Tasks with a reward > 0 seen
(CartPole, LunarLander) are untouched.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class lost_tries.LostTryQIGMN \\
        --env sb3_qigmn_tune/AcrobotHeavyLink-v1 --seeds 2161-2176 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_qigmn import QIGMN


class LostTryQIGMN(QIGMN):
    """QIGMN whose tries end when their return falls below a (published or adaptive) threshold < 0 on a
    task whose rewards seen are all <= 0."""

    def _setup_model(self) -> None:
        super()._setup_model()
        self._episode_return = np.zeros(self.n_envs)  # each env's return so far in its episode
        self._before_try = np.zeros(self.n_envs)  # the part of it earned before the present model began
        self._max_reward_seen = -math.inf
        self.n_lost_tries = 0

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        raw = reward if self._vec_normalize_env is None else self._vec_normalize_env.get_original_reward()
        raw = np.asarray(raw, dtype=np.float64).reshape(-1)
        self._max_reward_seen = max(self._max_reward_seen, float(raw.max()))
        self._episode_return += raw
        self._episode_return[np.asarray(dones, dtype=bool)] = 0.0

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        OffPolicyAlgorithm._update_info_buffer(self, infos, dones)
        if self.episode_control is None:
            return
        returns = []
        ended = np.zeros(self.n_envs, dtype=bool)
        for i, info in enumerate(infos):
            if info.get("episode") is not None:
                returns.append(float(info["episode"]["r"]) - self._before_try[i])
                self._before_try[i] = 0.0
                ended[i] = True
        for event in self.episode_control.end_episodes(returns):
            if event.kind == "frozen":
                self.exploration_rate = 0.0
            elif event.kind == "restart":
                self._restart()
                # The episodes still under way: their tries begin now (an ended one's next begins at 0).
                self._before_try[:] = np.where(ended, 0.0, self._episode_return)

    def _on_step(self) -> None:
        control = self.episode_control
        if control is not None and not control.frozen and self._max_reward_seen <= 0.0:
            threshold = control.threshold
            if threshold is not None and threshold < 0.0:
                if np.any(self._episode_return - self._before_try < threshold):
                    self._lose_try()
        super()._on_step()

    def _lose_try(self) -> None:
        """A new model now, counted as a restart; every env's try begins at this step."""
        control = self.episode_control
        control.n_restarts += 1
        control._returns.clear()
        control._unfrozen_in_a_row = 0
        self.n_lost_tries += 1
        self._restart()
        self._before_try[:] = self._episode_return
