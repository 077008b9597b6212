"""Experiment (not in the product): every other restart goes back to the best model so far.

With the defaults, a restart always builds a new model (a new IGMN and a new draw of the prior). This
variant keeps a copy of the model that played the best training return so far (as it was when it played
it) and, at every second restart, starts again from that copy instead: the copy then learns the episode
that just ended, as a new model would, so learning adds up along the best line of models while fresh
draws keep exploring.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class best_restart.BestRestartQIGMN \\
        --env sb3_qigmn_tune/AcrobotLightArm-v1 --seeds 2059-2062 --max-episodes 300 --full '{}'
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_qigmn import IGMN, QIGMN


class BestRestartQIGMN(QIGMN):
    """QIGMN whose every second restart returns to a copy of the best-playing model so far."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._best_return = -math.inf
        self._best_model: tuple[dict[str, Any], np.ndarray | None] | None = None
        self._n_best_restarts = 0
        super().__init__(*args, **kwargs)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        # Before the episode control acts (and maybe restarts): the model in place played these returns.
        returns = [float(info["episode"]["r"]) for info in infos if info.get("episode") is not None]
        if returns and max(returns) > self._best_return and self.igmn is not None:
            self._best_return = max(returns)
            weights = self.prior_weights_
            self._best_model = (self.igmn.get_state(), None if weights is None else weights.copy())
        super()._update_info_buffer(infos, dones)

    def _restart(self) -> None:
        super()._restart()
        self._n_best_restarts += 1
        if self._best_model is not None and self._n_best_restarts % 2 == 0:
            state, weights = self._best_model
            self.policy.set_estimator(IGMN.from_state(state), None if weights is None else weights.copy())
