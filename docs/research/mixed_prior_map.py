"""Experiment (not in the product): every second pair of prior draws reads the state scaled by its bounds.

The defaults draw ``W`` (antithetic pairs ``W``, ``-W``) and play ``W . s`` over the raw observation.
``prior_scaling.py`` found that the same draws over ``z = (s - centre) / half-width`` (every dim whose Box
bounds are finite; others raw) find balancing CartPole policies about four times as often and the only
MountainCar policies that reach -110, but no Acrobot policy at -100, where the raw map finds 4-4.5%. This
variant alternates the two maps by pair of draws (raw, raw, scaled, scaled, raw, ...), so that each map
gets half of the tries and either kind of task keeps some of its rate.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class mixed_prior_map.MixedMapQIGMN \\
        --env sb3_qigmn_tune/CartPoleShortPole-v1 --seeds 2226-2241 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from centred_prior import CentredPriorQIGMN, bounds_scaling


class MixedMapQIGMN(CentredPriorQIGMN):
    """QIGMN whose prior reads ``(s - centre) / half-width`` on the bounded dims for every second pair
    of draws; ``prior_weights`` then holds ``W / half-width`` (per column) and ``centre`` is subtracted."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._draws = 0
        self._scaled = False  # the present pair's map
        super().__init__(*args, **kwargs)

    def _pair_scaled(self, pair: int) -> bool:
        """Whether pair number ``pair`` of draws reads the scaled state: every second pair."""
        return pair % 2 == 1

    def _draw_prior(self) -> np.ndarray | None:
        weights = super()._draw_prior()
        if self._draws % 2 == 0:  # a fresh draw starts a pair; its antithetic twin keeps the map
            self._scaled = self._pair_scaled(self._draws // 2)
        self._draws += 1
        if weights is None or not self._scaled:
            self._centre = 0.0
            return weights
        assert isinstance(self.observation_space, spaces.Box)
        centre, half = bounds_scaling(self.observation_space)
        self._centre = centre
        return weights / half
