"""Experiment (not in the product): the random linear prior reads the observation in units of its own spread.

With the defaults the prior is ``W . s`` over the raw observation, so a dim's weight in the random
policy depends on its units: MountainCar's velocity (about 0.01) barely enters, Acrobot's joint
velocities (up to 28) dominate. This variant draws ``W`` as before and applies it to
``(s - m) / sd``, ``m`` and ``sd`` the mean and std of every state learned from so far (frozen into
each new model at its draw, so a model's policy does not drift). Before any state is seen it is the
default prior.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class standardized_prior.StandardizedPriorQIGMN \\
        --env sb3_qigmn_tune/CartPoleStrongPush-v1 --seeds 2103-2110 --max-episodes 300 --full \\
        -- '{"prior": {"scale": 10.0, "antithetic": false}}'

The draws it rescales were the defaults' blind draws when it was run; since the defaults draw
antithetic pairs, the config above asks for blind draws to reproduce tuning.md's rows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from centred_prior import CentredPriorQIGMN

from sb3_qigmn.buffers import StackContents


class StandardizedPriorQIGMN(CentredPriorQIGMN):
    """QIGMN whose prior is linear in the standardized state, ``W (s - m) / sd``.

    The policy's prior term is replaced by one that subtracts the centre ``m`` frozen at the draw;
    ``prior_weights`` holds ``W / sd`` (per column).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._count = 0
        self._sum: np.ndarray | None = None
        self._sum_sq: np.ndarray | None = None
        super().__init__(*args, **kwargs)

    def _learn_stack(self, env_idx: int, stack: StackContents) -> None:
        states = np.asarray(stack.observations, dtype=np.float64).reshape(len(stack.actions), -1)
        if self._sum is None:
            self._sum, self._sum_sq = np.zeros(states.shape[1]), np.zeros(states.shape[1])
        self._count += len(states)
        self._sum += states.sum(axis=0)
        self._sum_sq += (states**2).sum(axis=0)
        super()._learn_stack(env_idx, stack)

    def _draw_prior(self) -> np.ndarray | None:
        weights = super()._draw_prior()
        if weights is None or self._count < 2:
            self._centre = 0.0
            return weights
        assert self._sum is not None and self._sum_sq is not None
        mean = self._sum / self._count
        sd = np.sqrt(np.maximum(self._sum_sq / self._count - mean**2, 0.0))
        moved = sd > 1e-12  # a dim that never moved cannot tell states apart: no weight
        self._centre = mean
        return np.where(moved, weights / np.where(moved, sd, 1.0), 0.0)
