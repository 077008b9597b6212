"""Thaw and restart levers for CartPole-v1 and Acrobot-v1, tried on tuning seeds (docs/tuning.md).

A QIGMN subclass for ``benchmarks/sweep.py --model-class thaw_levers.ThawQIGMN``, kept so that the
figures in docs/tuning.md can be reproduced; the package does not ship either lever.

- ``thaw_restore``: keep a copy of the best frozen model, scored by the mean training return over the
  episodes it played frozen. When a thaw ends a spell that scored lower, learning resumes from that
  copy instead of from the model that just failed.
- ``thaw_lr_decay``: multiply alpha (the Q-dims rate, ``learning_rate``) by this factor at every thaw,
  so each relearning disturbs the model less than the one before.

    python benchmarks/sweep.py --env CartPole-v1 --seeds 395-414 --max-episodes 300 --workers 2 \\
        --model-class thaw_levers.ThawQIGMN "<the zoo entry as JSON, with {\"thaw_restore\": true}>"

A third, for Acrobot-v1 (``UnfreezeWindowQIGMN``, also not adopted): judge the thaw on the mean of the
last ``unfreeze_window`` training returns instead of the last ``freeze_window``, so that a policy frozen
on one lucky episode is replaced when it falls short on average.

A fourth Acrobot-v1 lever, the thaw on the frozen spell's mean against a rising bar, was prototyped
here and then adopted into the package as ``QIGMN(unfreeze_margin=...)`` (docs/tuning.md).

A fifth, for Acrobot-v1 (``KeepEstimatorQIGMN``): restarts that draw a new prior but keep the
estimator, so that each new random linear policy acts on an IGMN that learned every failed episode.

A sixth, for Acrobot-v1 (``RelearnQIGMN``): each new model also learns the last ``relearn_stacks``
stacks, with the residual targets recomputed against its own prior. Neither was adopted.
"""

from __future__ import annotations

import copy
from collections import deque
from typing import Any

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.buffers import StackContents
from sb3_qigmn.igmn import IGMN


class ThawQIGMN(QIGMN):
    """QIGMN with the two thaw levers above (both off by default: then it is QIGMN)."""

    def __init__(self, *args: Any, thaw_restore: bool = False, thaw_lr_decay: float | None = None, **kwargs: Any):
        if thaw_lr_decay is not None and not 0.0 < thaw_lr_decay <= 1.0:
            raise ValueError(f"thaw_lr_decay must be in (0, 1], got {thaw_lr_decay!r}")
        self.thaw_restore = thaw_restore
        self.thaw_lr_decay = thaw_lr_decay
        self._spell_returns: list[float] = []  # training returns of the episodes played in this frozen spell
        self._best_frozen: tuple[float, IGMN] | None = None  # (spell score, copy of that frozen model)
        super().__init__(*args, **kwargs)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        was_frozen = self.frozen_
        super()._update_info_buffer(infos, dones)
        if was_frozen:
            self._spell_returns += [float(info["episode"]["r"]) for info in infos if "episode" in info]
        if was_frozen and not self.frozen_:
            self._on_thaw(float(np.mean(self._spell_returns)))
            self._spell_returns = []

    def _on_thaw(self, score: float) -> None:
        """Apply the levers once the spell that scored ``score`` has ended."""
        assert self.igmn is not None
        if self.thaw_restore:
            if self._best_frozen is not None and self._best_frozen[0] > score:
                # No learning happens while frozen, so the copy is the model as it was frozen.
                self.igmn = copy.deepcopy(self._best_frozen[1])
                self.policy.set_estimator(self.igmn)
            else:
                self._best_frozen = (score, copy.deepcopy(self.igmn))
        if self.thaw_lr_decay is not None:
            alpha = float(self.lr_schedule(self._current_progress_remaining)) * self.thaw_lr_decay
            self.lr_schedule = lambda _progress: alpha


class UnfreezeWindowQIGMN(QIGMN):
    """QIGMN whose thaw reads the last ``unfreeze_window`` returns (None: ``freeze_window``, then it is QIGMN)."""

    def __init__(self, *args: Any, unfreeze_window: int | None = None, **kwargs: Any):
        if unfreeze_window is not None and not (isinstance(unfreeze_window, int) and unfreeze_window >= 1):
            raise ValueError(f"unfreeze_window must be an int >= 1 or None, got {unfreeze_window!r}")
        self.unfreeze_window = unfreeze_window
        super().__init__(*args, **kwargs)
        self._train_returns = deque(maxlen=max(self.freeze_window, self._thaw_window))

    @property
    def _thaw_window(self) -> int:
        return self.freeze_window if self.unfreeze_window is None else self.unfreeze_window


class KeepEstimatorQIGMN(QIGMN):
    """QIGMN whose restarts draw a new prior but keep the estimator (``keep_estimator``; False: QIGMN).

    With one-episode tries each new model learns only the episode that ended the one before; kept, the
    estimator has learned every failed episode when the next random linear policy acts on it.
    """

    def __init__(self, *args: Any, keep_estimator: bool = False, **kwargs: Any):
        self.keep_estimator = keep_estimator
        super().__init__(*args, **kwargs)

    def _build_estimator(self) -> IGMN:
        if self.keep_estimator and self.igmn is not None:
            return self.igmn  # a restart: only the prior is new
        return super()._build_estimator()


class RelearnQIGMN(QIGMN):
    """QIGMN whose new models also learn the last ``relearn_stacks`` learned stacks (0: QIGMN).

    Unlike ``KeepEstimatorQIGMN`` the residual targets are recomputed against the new prior: at each
    restart the new estimator replays the kept stacks, oldest first, before the stack of the episode
    that ended the last model (which ``train`` learns next, as in QIGMN).
    """

    def __init__(self, *args: Any, relearn_stacks: int = 0, **kwargs: Any):
        if not (isinstance(relearn_stacks, int) and relearn_stacks >= 0):
            raise ValueError(f"relearn_stacks must be an int >= 0, got {relearn_stacks!r}")
        self.relearn_stacks = relearn_stacks
        self._recent: deque[StackContents] = deque(maxlen=max(relearn_stacks, 1))
        super().__init__(*args, **kwargs)

    def _learn_stack(self, stack: StackContents) -> None:
        super()._learn_stack(stack)
        if self.relearn_stacks:
            self._recent.append(StackContents(*(np.array(a, copy=True) for a in stack)))

    def _count_for_restart(self, n_episodes: int) -> None:
        restarts = self.n_restarts_
        super()._count_for_restart(n_episodes)
        if self.relearn_stacks and self.n_restarts_ != restarts:
            for stack in list(self._recent):
                QIGMN._learn_stack(self, stack)  # not re-kept
