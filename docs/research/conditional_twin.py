"""Experiment (not in the product): the antithetic partner ``-W`` only after a poor try.

With the defaults a fresh draw ``W`` is always followed by ``-W``. On CartPole the short tries of the
defaults are exactly these partners: a diagnosis of seeds 2648-2650 (CartPole-v1, the first 40
episodes) found every try of 8-10 steps to be a constant-action policy, and nearly all of them came
right after a try of 100-300 steps. The negation of a policy that nearly balances pushes the way the
pole falls. This variant skips the partner when the try that just ended returned more than the median
of every judged try so far, and draws fresh instead. A try cut as lost (a published cost threshold)
keeps its partner: there every failed try returns about the same, so nothing is above the median and
the variant acts as the defaults.

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class conditional_twin.ConditionalTwinQIGMN \\
        --env sb3_qigmn_tune/CartPoleStrongPush-v1 --seeds 2648-2663 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_qigmn import QIGMN


class ConditionalTwinQIGMN(QIGMN):
    """QIGMN whose prior takes ``-W`` only after a try at or below the median judged return."""

    def _setup_model(self) -> None:
        self._judged: list[float] = []
        self._good_try = False
        super()._setup_model()

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        super()._update_info_buffer(infos, dones)
        self._good_try = False  # consumed by a restart at this step, or stale: never carried to a later cut

    def _try_returns(self, infos: list[dict[str, Any]], ended: list[int]) -> list[float]:
        returns = super()._try_returns(infos, ended)
        self._judged.extend(returns)
        self._good_try = bool(returns) and max(returns) > float(np.median(self._judged))
        return returns

    def _restart(self) -> None:
        if self._good_try and self.prior is not None:
            self.prior._pending = None  # a fresh draw instead of the negation of a try that did well
        super()._restart()
