"""Experiment (not in the product): the product's rule for unbounded dims (read a dim in its own units when
the spread seen is below its assumed range / 30) applied to bounded dims too, where the assumed range is
``high - low``. Would a bound declared far wider than the values seen (LunarLander's velocities at +-10,
Acrobot's at 4 pi and 9 pi) be better read by the values?

Only probed, never swept (tuning.md, "Observations in other units, continued"): after 3,000 steps of
the defaults on LunarLander-v3 and Acrobot-v1 (seed 0) no dim's spread is below its range / 30, so the
rule would not act there:

    PYTHONPATH=docs/research python -c "from bounded_units import BoundedUnitsQIGMN as B; \\
        m = B('LunarLander-v3', seed=0).learn(3000); print(m._state_low, m._state_high, m._unbounded_ranges())"
"""

from __future__ import annotations

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.common import box_bounds
from sb3_qigmn.qigmn import UNITS_BAND


class BoundedUnitsQIGMN(QIGMN):
    """QIGMN whose every dim (``obs_range`` unset) is read in its own units below the band."""

    def _assumed_ranges(self) -> np.ndarray:
        """Per dim, (state_dim,): ``high - low`` where bounded, else ``unbounded_range``."""
        low, high, bounded = box_bounds(self.policy.state_space)
        return np.where(bounded & (high > low), high - low, float(self.unbounded_range))

    def _unbounded_dims(self) -> np.ndarray:
        # Every dim is tracked and may be read in its own units (the product: the unbounded ones only).
        return np.full(self.policy.state_dim, self.obs_range is None)

    def _unbounded_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        assumed = self._assumed_ranges()
        if self._state_low is None or self._state_high is None or len(self._state_low) != len(assumed):
            return assumed, np.zeros(len(assumed), dtype=bool)
        spread = self._state_high - self._state_low
        own = self._unbounded_dims() & (spread > 0.0) & (spread < assumed / UNITS_BAND)
        return np.where(own, spread, assumed), own

    def _observation_ranges(self) -> np.ndarray:
        if self.obs_range is not None:
            return super()._observation_ranges()
        return self._unbounded_ranges()[0]

    def _in_state_units(self, weights: np.ndarray) -> np.ndarray:
        ranges, own = self._unbounded_ranges()
        if not own.any():
            return weights
        return weights * np.where(own, self._assumed_ranges() / ranges, 1.0)[None, :]
