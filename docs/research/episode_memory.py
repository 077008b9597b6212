"""Experiment (not in the product): a new model first learns the last few episodes, not only the last.

With the defaults, each new model learns the episode that ended its predecessor before it acts
(``restart_learns_episode``), and with the optimistic ``q_init`` that pushes it away from what failed
there. Every earlier episode is lost with the model that played it, so the search over priors never
accumulates what it learned. This variant keeps the last ``MEMORY`` stacks learned (of any model) and
has each new model learn them, oldest first, before the stack of the episode that ended its
predecessor.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class episode_memory.MemoryQIGMN \\
        --env sb3_qigmn_tune/CartPoleStrongPush-v1 --seeds 2552-2567 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from collections import deque

from sb3_qigmn import QIGMN
from sb3_qigmn.buffers import StackContents

# Chosen before any run: four earlier episodes, so a new model has seen five.
MEMORY = 4


class MemoryQIGMN(QIGMN):
    """QIGMN whose every new model first learns the last ``MEMORY`` stacks."""

    def _setup_model(self) -> None:
        super()._setup_model()
        self._memory: deque[StackContents] = deque(maxlen=MEMORY)
        self._fresh = False  # a new model has not learned the memory yet

    def _restart(self) -> None:
        super()._restart()
        self._fresh = True

    def _learn_stack(self, env_idx: int, stack: StackContents) -> None:
        if self._fresh and not self.frozen_ and not self._stale_stacks[env_idx]:
            self._fresh = False
            for old in list(self._memory):
                super()._learn_stack(env_idx, old)
        super()._learn_stack(env_idx, stack)
        self._memory.append(stack)


class CostMemoryQIGMN(MemoryQIGMN):
    """:class:`MemoryQIGMN` on a task that pays costs only (every reward seen <= 0), as the lost-try cut.

    Why (twelfth session): the memory lost far on CartPole (first-100 -154 and -193) but solved more of
    the Acrobot heavy link (11/16 against 8/16, first-100 about the same), and the cost tasks are where
    learning does not count in the suite (the learning-off row is as good). On a task that pays rewards > 0
    it is the defaults exactly.
    """

    def _learn_stack(self, env_idx: int, stack: StackContents) -> None:
        if self._max_reward > 0.0:
            QIGMN._learn_stack(self, env_idx, stack)
            return
        super()._learn_stack(env_idx, stack)
