"""Probe (research record): the defaults under ``VecNormalize(norm_obs=False, norm_reward=True)``.

rl-baselines3-zoo configs often normalize the rewards. The Q-learning then learns the normalized rewards, while
the episode control, the lost-try cut and ``reward_scale="auto"`` read the raw ones. Before this probe the
return bounds of ``q_init`` and ``q_clip`` "auto" came from the normalized rewards seen (which hold the first
steps' large values, taken before VecNormalize's running std grew) and the reward unit of a new model's prior
and Q std from the raw ones, so each model was optimistic and its prior weighed far more than the learned Q.
Since, both are read from the raw rewards and put in the learned units at their use
(``QIGMN._learned_reward_factor``). The arms: ``plain`` (one Monitor-wrapped env), ``norm_reward`` (the
package under ``VecNormalize(norm_obs=False, norm_reward=True)``) and ``norm_reward_before``
(``BeforeQIGMN``: the rule before it, under the same VecNormalize). One JSON line per run, then per arm the
mean first-100 and last-100 training returns (raw, from Monitor) of 300 episodes and the solved count at the
task's published threshold.

    python docs/research/normalized_rewards.py --env Acrobot-v1 --seeds 3016-3027
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _before_class() -> type:
    import numpy as np

    from sb3_qigmn import QIGMN

    class BeforeQIGMN(QIGMN):
        """The return bounds from the normalized rewards seen, the reward unit from the raw ones (as before)."""

        def _learned_reward_factor(self) -> float:
            return 1.0

        def _observe_rewards(self, rewards: np.ndarray) -> None:
            norm = self._vec_normalize_env
            super()._observe_rewards(rewards if norm is None else norm.normalize_reward(rewards))

    return BeforeQIGMN


def run(job: tuple[str, str, int]) -> dict[str, Any]:
    env_id, arm, seed = job
    import gymnasium as gym
    import torch
    from several_envs import arm_row
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_qigmn import QIGMN

    torch.set_num_threads(1)
    env = make_vec_env(env_id, n_envs=1, seed=seed)
    if arm != "plain":
        env = VecNormalize(env, norm_obs=False, norm_reward=True)
    model = (_before_class() if arm == "norm_reward_before" else QIGMN)(env, seed=seed)
    return arm_row(env_id, arm, seed, model, gym.spec(env_id).reward_threshold)


def main() -> None:
    from several_envs import env_arms_main

    env_arms_main(run, __doc__, "Acrobot-v1", "3016-3027", ["plain", "norm_reward", "norm_reward_before"])


if __name__ == "__main__":
    main()
