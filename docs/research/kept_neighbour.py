"""Experiment (not in the product): after a kept model is left, draw the next priors near its prior.

The defaults keep a model whose one-episode try reached the threshold, and leave it when its frozen
returns fall below the thaw bar; the search then starts over with blind draws, although the prior it
left was good enough to reach the threshold once (Acrobot heavy link and MountainCar strong engine:
kept models averaging -105 to -120 against a threshold of -100 or -110). Here, once a model has been
kept, every later new model's prior is the last kept model's ``W`` plus noise of std ``rho * scale``
(on the kept model's map: divided by the half-widths on the scaled map), in antithetic pairs
``W + e``, ``W - e``: a (1+1) search around the incumbent. Before the first kept model the draws are
the defaults'.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class kept_neighbour.KeptNeighbourQIGMN \\
        --env sb3_qigmn_tune/AcrobotHeavyLink-v1 --seeds 2338-2353 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.common import bounds_scaling


class KeptNeighbourQIGMN(QIGMN):
    """QIGMN whose new models, after the first kept one, draw their prior near the last kept prior."""

    rho = 0.3  # the neighbourhood's std as a fraction of the prior's scale (chosen before any run)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._incumbent: tuple[np.ndarray, np.ndarray | None] | None = None  # W and centre of the last kept
        self._twin: tuple[np.ndarray, np.ndarray | None] | None = None  # the antithetic neighbour, pending
        super().__init__(*args, **kwargs)

    def _on_event(self, event: Any) -> None:
        if event.kind == "frozen" and self.prior_weights_ is not None:
            self._incumbent = (self.prior_weights_.copy(), self.policy.prior_centre)
            self._twin = None
        super()._on_event(event)

    def _new_model(self) -> None:
        if self._incumbent is None or self.prior is None:
            super()._new_model()
            return
        if self._twin is not None:
            weights, centre = self._twin
            self._twin = None
        else:
            base, centre = self._incumbent
            noise = np.random.standard_normal(base.shape) * self.prior.scale * self.rho
            if centre is not None:  # the kept model read the scaled map: its W is stored divided by half
                noise = noise / bounds_scaling(self.observation_space)[1]
            weights, self._twin = base + noise, (base - noise, centre)
        self.policy.set_estimator(self._build_estimator(), weights, centre)


class KeptNeighbourWideQIGMN(KeptNeighbourQIGMN):
    """:class:`KeptNeighbourQIGMN` with a wider neighbourhood, ``rho = 1``."""

    rho = 1.0
