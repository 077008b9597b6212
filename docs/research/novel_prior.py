"""Experiment (not in the product): a fresh prior draw that acts unlike the worst recent tries.

With the defaults every fresh draw of the prior is blind: a new random linear policy that may act
just as a model that already failed did (on CartPole most failures are "push one way", on Acrobot
"never pump"), and so fail the same way. Learning the failed episode pushes the new model off the
actions taken there, but only on that one episode's states. This variant draws ``CANDIDATES`` priors
for every fresh draw (an antithetic partner ``-W`` is kept as it is) and takes the one whose greedy
actions agree least with the worst recent tries: for each candidate, its agreement with a try is the
fraction of that try's states where the prior's greedy action is the action the try took; its score
is its largest agreement over the tries in memory; the lowest score wins. The memory holds the last
``MEMORY`` stacks learned whose return is at most the median of every stack's return so far (only bad
tries: a try that nearly balanced acts as a good one does on most of its states, and must not repel).

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class novel_prior.NovelPriorQIGMN \\
        --env sb3_qigmn_tune/CartPoleStrongPush-v1 --seeds 2568-2583 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from collections import deque

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.buffers import StackContents

# Chosen before any run.
CANDIDATES = 8  # priors drawn per fresh draw
MEMORY = 8  # bad tries remembered
MAX_STATES = 200  # states kept per try (evenly spaced), to bound the scoring cost


class NovelPriorQIGMN(QIGMN):
    """QIGMN whose fresh prior draws are the least like the worst recent tries' behaviour."""

    def _setup_model(self) -> None:
        self._bad_tries: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=MEMORY)
        self._stack_returns: list[float] = []
        super()._setup_model()

    def _learn_stack(self, env_idx: int, stack: StackContents) -> None:
        states, _, actions = self._stack_arrays(stack)
        ret = float(np.sum(stack.rewards))
        self._stack_returns.append(ret)
        if ret <= float(np.median(self._stack_returns)):
            keep = np.unique(np.linspace(0, len(actions) - 1, min(MAX_STATES, len(actions))).astype(int))
            self._bad_tries.append((states[keep], actions[keep]))
        super()._learn_stack(env_idx, stack)

    def _new_model(self) -> None:
        prior = self.prior
        fresh = prior is not None and (prior._pending is None or not prior.antithetic)
        if not fresh or not getattr(self, "_bad_tries", None):
            super()._new_model()
            return
        assert prior is not None
        candidates = []
        for _ in range(CANDIDATES):
            prior._pending = None
            weights = self._draw_prior()
            assert weights is not None
            candidates.append((weights, prior.centre))
        scores = [self._agreement(w, c) for w, c in candidates]
        weights, centre = candidates[int(np.argmin(scores))]
        prior.centre = centre
        prior._pending = (-weights, centre) if prior.antithetic else None
        # As QIGMN._new_model, with the chosen draw.
        weights = self._in_state_units(weights * self._reward_unit())
        self.policy.set_estimator(self._build_estimator(), weights, centre)

    def _agreement(self, weights: np.ndarray, centre: np.ndarray | None) -> float:
        """The largest fraction, over the bad tries, of a try's states where the prior's greedy action
        (in the states' units, as the policy reads it) is the action taken."""
        w = self._in_state_units(weights * self._reward_unit())
        worst = 0.0
        for states, actions in self._bad_tries:
            values = (states if centre is None else states - centre) @ w.T
            worst = max(worst, float(np.mean(values.argmax(axis=1) == actions)))
        return worst
