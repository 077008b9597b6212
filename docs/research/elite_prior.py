"""Experiment (not in the product): the next prior drawn from the best priors tried so far (cross-entropy).

With the defaults every new model draws its prior ``W`` blind from ``N(0, scale**2)``, so the search
over random linear policies learns nothing from the models that failed. This variant records, for
every model, its prior and the mean of the training returns it played; after ``n_blind`` blind draws,
each new prior comes from a Gaussian fitted to the elite (the best ``elite_fraction`` of the models
tried, at least two), per weight: the elite mean, and the elite std widened by a floor of
``floor * scale`` so that the search never collapses. Ranks only: no return scale enters.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class elite_prior.ElitePriorQIGMN \\
        --env sb3_qigmn_tune/CartPoleShortPole-v1 --seeds 2095-2102 --max-episodes 300 --full \\
        -- '{"prior": {"scale": 10.0, "antithetic": false}}'

The blind draws it starts from were the defaults' when it was run; since the defaults draw antithetic
pairs, the config above asks for blind draws to reproduce tuning.md's rows.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_qigmn import QIGMN


class ElitePriorQIGMN(QIGMN):
    """QIGMN whose new priors are drawn around the priors of its best models so far.

    :param n_blind: models drawn blind before the elite takes over.
    :param elite_fraction: share of the models tried so far whose priors make up the elite.
    :param floor: the draws' std never falls below ``floor * prior.scale``.
    """

    def __init__(
        self, *args: Any, n_blind: int = 3, elite_fraction: float = 0.2, floor: float = 0.1, **kwargs: Any
    ) -> None:
        self.n_blind, self.elite_fraction, self.floor = n_blind, elite_fraction, floor
        self._tried: list[tuple[np.ndarray, list[float]]] = []  # (W, the returns the model played)
        super().__init__(*args, **kwargs)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        # Before the episode control acts (and maybe restarts): the model in place played these returns.
        returns = [float(info["episode"]["r"]) for info in infos if info.get("episode") is not None]
        weights = self.prior_weights_
        if returns and weights is not None:
            if not self._tried or self._tried[-1][0] is not weights:
                self._tried.append((weights, []))
            self._tried[-1][1].extend(returns)
        super()._update_info_buffer(infos, dones)

    def _draw_prior(self) -> np.ndarray | None:
        if self.prior is None or len(self._tried) < self.n_blind:
            return super()._draw_prior()
        scores = np.array([np.mean(r) for _, r in self._tried])
        n_elite = max(2, math.ceil(self.elite_fraction * len(scores)))
        elite = np.stack([self._tried[i][0] for i in np.argsort(-scores, kind="stable")[:n_elite]])
        std = np.sqrt(elite.var(axis=0) + (self.floor * self.prior.scale) ** 2)
        return elite.mean(axis=0) + std * np.random.standard_normal(elite.shape[1:])
