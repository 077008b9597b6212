"""Shared by the prior experiments (not in the product): a prior term ``W (s - centre)`` instead of ``W s``.

A subclass sets ``self._centre`` (a (d,) array, or 0.0 for the raw prior) whenever it draws a new
model's prior weights; acting and the Q-targets then both read the centred prior.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.common import bounds_scaling  # noqa: F401 (the research scripts import it from here)


class CentredPriorQIGMN(QIGMN):
    """QIGMN whose policy's prior term is ``(s - self._centre) . W_a``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._centre: np.ndarray | float = 0.0
        # The defaults' prior when these experiments ran: the raw map only (the product's flat_episodes
        # since then draws on the scaled map itself, which these subclasses do by hand).
        kwargs.setdefault("prior", {"scale": 10.0})
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        policy = self.policy

        def prior_values(states: np.ndarray) -> np.ndarray:
            assert policy.prior_weights is not None
            return np.dot(states - self._centre, policy.prior_weights.T)

        policy.prior_values = prior_values  # type: ignore[method-assign]
