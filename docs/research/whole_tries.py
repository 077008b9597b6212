"""Experiments (not in the product): how a try that began mid-episode is judged.

With ``cut_lost_tries`` (the defaults) at a published threshold, a model that took over mid-episode (after
a cut) and whose try ended with the episode is judged on its own part of the episode. That part began
wherever the lost try left the task (an Acrobot arm already swinging), so a short lucky finish passes a
cost threshold, and the model is then kept, frozen and uncut, for a whole episode (seed 2489 on the
Acrobot heavy link: kept on a -23 finish at step 226, then -500 frozen).

- ``WholeTriesQIGMN`` leaves every such try unjudged, as the product already does without a time limit
  at the adaptive threshold: its model plays the next episode whole, unfrozen.
- ``ProbationQIGMN`` keeps it (frozen, so it does not learn that episode), but on probation: in its first
  whole episode it is cut as a lost try would be, once that episode's return falls below the threshold.
- ``CertainThawQIGMN`` and ``CertainThawFullQIGMN`` leave any kept model mid-episode once its thaw at the
  episode's end is certain (the second widens the span as the played-out episode would); the second is
  also kept as product code in ``cut_kept_try.patch``.

None was adopted: results in tuning.md, "How a model that took over mid-episode is judged".

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class whole_tries.ProbationQIGMN \\
        --env sb3_qigmn_tune/AcrobotHeavyLink-v1 --seeds 2488-2503 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from sb3_qigmn import QIGMN


class WholeTriesQIGMN(QIGMN):
    """QIGMN that judges a model only on tries that began with their episode."""

    def _unjudged_mid_tries(self) -> bool:
        return True


class ProbationQIGMN(QIGMN):
    """QIGMN whose model kept on a mid-episode try is cut, in its first whole episode, once that has lost."""

    _probation = False

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: Any = None) -> None:
        control = self.episode_control
        ended = [i for i, info in enumerate(infos) if info.get("episode") is not None]
        was_frozen = control is not None and control.frozen
        mid = self._cuts_tries() and bool(ended) and bool(self._mid_try[ended].any())
        super()._update_info_buffer(infos, dones)
        if control is None or not ended:
            return
        # Its first whole episode ended while it was still kept: the probation is over.
        self._probation = control.frozen and not was_frozen and mid

    def _on_step(self) -> None:
        control = self.episode_control
        if self._probation and control.frozen and self._max_reward <= 0.0 and self._cuts_tries():
            threshold = control.freeze_threshold
            if threshold is not None and threshold < 0.0 and self._worst_try_return() < threshold:
                control.frozen, control._spell = False, []
                self._probation = False
                if self.verbose >= 2:
                    print(f"QIGMN: unfrozen at step {self.num_timesteps} (probation lost)")
        super()._on_step()

    def _restart(self) -> None:
        self._probation = False
        super()._restart()


class CertainThawQIGMN(QIGMN):
    """QIGMN that leaves a kept model mid-episode once its thaw at the episode's end is certain.

    On a task that pays costs, at a published threshold < 0, the return of the episode under way can
    only fall. So once the thaw rules would thaw the kept model with that episode's return so far, and
    with any lower return, they will at its end: the model is left at once (a thaw and a restart, as at
    the end), as a lost try is cut, and the partial return widens the span from below only, as an
    endless try's does.
    """

    def _on_step(self) -> None:
        control = self.episode_control
        if control is not None and control.frozen and self._cuts_tries() and self._max_reward <= 0.0:
            threshold = control.freeze_threshold
            if threshold is not None and threshold < 0.0 and self._time_limit is not None:
                partial = self._worst_try_return()
                if self._thaws(partial) and self._thaws(partial - 1e9):
                    control._worst = min(control._worst, self._left_return(partial))
                    control.frozen, control._spell = False, []
                    control._count_restart()
                    if self.verbose >= 2:
                        print(f"QIGMN: unfrozen at step {self.num_timesteps} (thaw certain at {partial:.1f})")
                    self._restart()
        super()._on_step()

    def _left_return(self, partial: float) -> float:
        """The return recorded as the low end of the span for a kept model left mid-episode."""
        return partial

    def _thaws(self, episode_return: float) -> bool:
        """Whether the control would thaw if the episode under way ended now with ``episode_return``."""
        trial = copy.deepcopy(self.episode_control)
        return any(event.kind == "unfrozen" for event in trial.end_episodes([episode_return]))


class CertainThawFullQIGMN(CertainThawQIGMN):
    """As :class:`CertainThawQIGMN`, but the span's low end widens to the worst the episode could have
    returned had the model played it out: its return so far plus the steps left to the time limit at
    the lowest reward seen (a failing kept model mostly plays to the limit: Acrobot's -500)."""

    def _left_return(self, partial: float) -> float:
        i = int(np.argmin(self._episode_return - self._try_start))
        steps_left = max(int(self._time_limit) - int(self._episode_steps[i]), 0)
        return partial + steps_left * min(self._reward_range[0], 0.0)
