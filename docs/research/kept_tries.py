"""Research variant (tuning.md, "Several envs: a kept model's other tries"): on a task that pays costs
with several envs, a model kept on its first try to end is left once another of its tries, under way
at the freeze, loses.

With several envs every try of a model starts at its creation, so on a cost task (Acrobot: -1 a step)
it is kept when any one of them reaches the goal within the threshold, and its other tries go on
frozen and uncut. A try that began mid-episode and reaches the time limit is not judged, so a kept
model whose other tries never reach the goal is left only after its next whole episode ends (4 envs:
500 steps in each). Here those tries stay under the lost-try cut: when one's own part falls below the
published threshold, the model is left (unfrozen) and a new one starts, as an unfrozen model's lost try
would be cut. One env: no try is under way at a freeze, so nothing changes.

    python docs/research/several_envs.py --model-class kept_tries.KeptTriesQIGMN \
        --env Acrobot-v1 --n-envs 4 --seeds 2740-2751
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.episode_control import EpisodeControl, EpisodeEvent


class KeptTriesQIGMN(QIGMN):
    """QIGMN whose kept model stays under the lost-try cut in its tries under way at the freeze."""

    def _reset_tries(self) -> None:
        super()._reset_tries()
        self._on_probation = np.zeros(self.n_envs, dtype=bool)  # tries under way when the model was kept

    def _try_returns(self, infos: list[dict[str, Any]], ended: list[int]) -> list[float]:
        returns = super()._try_returns(infos, ended)
        self._on_probation[ended] = False  # the try ended: the thaw judges it, if it is judged at all
        return returns

    def _on_event(self, event: EpisodeEvent) -> None:
        super()._on_event(event)
        if event.kind == "frozen" and self._cuts_tries() and self._max_reward <= 0.0:
            self._on_probation[:] = ~self._ending
        elif event.kind in ("restart", "unfrozen"):
            self._on_probation[:] = False

    def _cut_tries(self) -> None:
        control = self.episode_control
        assert isinstance(control, EpisodeControl)
        threshold = control.freeze_threshold
        if control.frozen and self._on_probation.any() and threshold is not None and threshold < 0.0:
            own = np.where(self._on_probation, self._episode_return - self._try_start, np.inf)
            if float(own.min()) < threshold:
                control.frozen = False  # left as a thaw leaves it, then a new model as at a cut
                control._spell = []
                control._count_restart()
                self._set_ending([int(np.argmin(own))])
                self._on_event(EpisodeEvent("restart", f"a kept model's try fell to {own.min():.1f}"))
                return
        super()._cut_tries()
