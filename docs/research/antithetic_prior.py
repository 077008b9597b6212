"""Experiment (not in the product): antithetic prior draws, ``W`` then ``-W``.

With the defaults every new model draws its prior ``W`` blind. A linear policy that fails often fails
because it acts against the task (it pushes the cart the way the pole falls, it brakes the swing
that Acrobot must pump): its negation ``-W``, whose greedy action is the least preferred of ``W``'s,
then acts with it. This variant draws priors in antithetic pairs: after a model with a fresh draw
``W``, the next new model takes ``-W``; the one after draws fresh again.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class antithetic_prior.AntitheticPriorQIGMN \\
        --env sb3_qigmn_tune/CartPoleStrongPush-v1 --seeds 2103-2110 --max-episodes 300 --full '{}'
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_qigmn import QIGMN


class AntitheticPriorQIGMN(QIGMN):
    """QIGMN whose new priors come in pairs ``W, -W``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._pending: np.ndarray | None = None  # -W of the last fresh draw, not yet used
        super().__init__(*args, **kwargs)

    def _draw_prior(self) -> np.ndarray | None:
        if self._pending is not None:
            weights, self._pending = self._pending, None
            return weights
        weights = super()._draw_prior()
        self._pending = None if weights is None else -weights
        return weights
