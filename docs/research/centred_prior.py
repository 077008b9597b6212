"""Shared by the prior experiments (not in the product): a prior term ``W (s - centre)`` instead of ``W s``.

A subclass sets ``self._centre`` (a (d,) array, or 0.0 for the raw prior) whenever it draws a new
model's prior weights; acting and the Q-targets then both read the centred prior.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_qigmn import QIGMN
from sb3_qigmn.common import box_bounds


def bounds_scaling(space: spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-width per flattened dim, (d,) each, so that ``(s - centre) / half`` spans [-1, 1]
    on every dim bounded on both sides; 0 and 1 on the others (left raw)."""
    low, high, bounded = box_bounds(space)
    bounded = bounded & (high > low)
    centre = np.where(bounded, (np.where(bounded, low, 0.0) + np.where(bounded, high, 0.0)) / 2.0, 0.0)
    half = np.where(bounded, (np.where(bounded, high, 1.0) - np.where(bounded, low, -1.0)) / 2.0, 1.0)
    return centre, half


class CentredPriorQIGMN(QIGMN):
    """QIGMN whose policy's prior term is ``(s - self._centre) . W_a``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._centre: np.ndarray | float = 0.0
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        policy = self.policy

        def prior_values(states: np.ndarray) -> np.ndarray:
            assert policy.prior_weights is not None
            return np.dot(states - self._centre, policy.prior_weights.T)

        policy.prior_values = prior_values  # type: ignore[method-assign]
