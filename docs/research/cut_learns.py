"""Experiment (not in the product): at a cut, the new model first learns the stack under way.

With ``cut_lost_tries`` (the defaults), a model that takes over mid-episode plays its prior alone until the
episode ends, when the stack is learned; at an episode's end, by contrast, the new model learns the ended
episode before it acts. This variant pops every stack under way at a cut and has the new model learn it
at once, so a model that takes over mid-episode has learned where the lost try went.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class cut_learns.CutLearnsQIGMN \\
        --env sb3_qigmn_tune/AcrobotHeavyLink-v1 --seeds 2177-2192 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from sb3_qigmn import QIGMN


class CutLearnsQIGMN(QIGMN):
    """QIGMN whose new model, after a cut, learns the stacks under way before it acts."""

    def _on_step(self) -> None:
        restarts = self.episode_control.n_restarts if self._cuts_tries() else None
        super()._on_step()
        cut = restarts is not None and self.episode_control.n_restarts > restarts
        if cut and self.episode_control.restart_learns_episode:
            for env_idx in range(self.n_envs):
                if self.replay_buffer.env_pos[env_idx] > 0:
                    self._learn_stack(env_idx, self.replay_buffer.pop(env_idx))


class NoLearningQIGMN(QIGMN):
    """The defaults with learning turned off, as the generality suite's ``qigmn_off``: stacks are dropped.

    The learning-off arm of either class above (with learning off, a stack learned at the cut is dropped too).
    """

    def _learn_stack(self, env_idx: int, stack: object) -> None:
        return None
