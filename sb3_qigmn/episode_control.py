"""Small objects QIGMN holds beside its estimator: the episode control and the randomized prior.

Both are built from plain dicts (the zoo's YAML: ``episode_control: {freeze_threshold: 475.0, ...}``,
``prior: {scale: 10.0}``), validate their own arguments and own their state, so the algorithm only
asks them what to do at the end of an episode and what its new model's prior is.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from sb3_qigmn.igmn import is_finite_real

__all__ = ["EpisodeControl", "EpisodeEvent", "RandomPrior", "as_episode_control", "as_prior", "is_auto", "is_count"]


@dataclass(frozen=True)
class EpisodeEvent:
    """What :meth:`EpisodeControl.end_episodes` decided: ``kind`` and why (for the verbose log)."""

    kind: Literal["frozen", "unfrozen", "restart", "adaptive", "published"]
    reason: str


# A tenth of the returns' span: measured on tuning seeds and variants (docs/research/tuning.md).
DEFAULT_SPAN_TOLERANCE = 0.1
# A fifth of the first 100 episodes, chosen before any run (docs/research/tuning.md, "A published threshold
# that no try reaches, on a task that pays rewards").
DEFAULT_UNREACHED_EPISODES = 20


def is_count(value: object) -> bool:
    """Whether a value is an integer >= 1 (a numpy integer too; a bool is not a count)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1


class EpisodeControl:
    """The paper's early stop at a reward threshold (freeze), and two rules beyond it (thaw, restart).

    All rules read the training returns (exploration included), so they see what the agent earns.

    :param freeze_threshold: the paper's trick: once the mean of the last ``freeze_window`` training returns
        reaches it, exploration stops and the estimator is no longer updated. None: a threshold read from
        the returns themselves, for a task that publishes none: the best training return so far less
        ``span_tolerance`` times the span (best - worst) of the training returns so far; no freeze while
        that span is 0 (every episode alike says nothing about which model is better). When the algorithm
        knows the best return reachable (:attr:`return_ceiling`), it counts as a return seen.
    :param freeze_window: number of training episodes in that mean.
    :param unfreeze_threshold: once frozen, learning (and exploration) resume when the mean of the last
        ``freeze_window`` training returns falls below it; below ``freeze_threshold``. None: a freeze is
        final, as in the paper.
    :param unfreeze_margin: once frozen, learning also resumes when the mean of the ``n`` returns played
        since the freeze falls below ``freeze_threshold - unfreeze_margin / sqrt(n)``: a few bad episodes
        do not thaw a policy that holds on average, a policy frozen on one lucky episode is caught in the
        end. The episode that froze the model is not in that mean. None: off.
    :param span_tolerance: once frozen, learning also resumes when the mean of the ``n`` returns played
        since the freeze falls below ``freeze_threshold - span_tolerance * span / n ** 0.25``: the span of the
        returns seen makes the rule scale-free (a CartPole return and a LunarLander return need no margin
        of their own), and the allowance shrinks as the spell grows, so a model kept on a lucky episode
        whose mean stays below the threshold is left in the end (Gym's 100-episode criterion is then out
        of its reach; docs/research/tuning.md, "A kept model must hold a published threshold"), but not
        while it lies within twice its standard error of the threshold, ``2 * sd / sqrt(n)`` when that is
        the larger allowance (a model whose returns are noisy is not left at the first few falls). With
        ``freeze_threshold=None`` it also sets the threshold (above), and the thaw compares the mean of the
        ``n`` returns played frozen with ``best - 2 * sd - span_tolerance * span / sqrt(n)`` (never below
        the mean return of the tries judged while no model was kept), or, with a :attr:`return_ceiling`,
        with the threshold less the published threshold's allowance, as a published one; required then.
        None: off.
    :param restart_episodes: after this many training episodes in a row that end unfrozen, the algorithm
        discards its estimator and builds a new one (a frozen episode resets the count). None: never.
    :param restart_learns_episode: whether the new model learns the stacks under way (the episode that
        ended the old model) before it acts; False drops them, so a new model plays its prior alone.
    :param cut_lost_tries: on a task that pays costs (every reward seen <= 0), a try whose return has
        fallen below ``freeze_threshold`` < 0 cannot reach it with rewards like those seen: the algorithm then
        starts a new model at once, mid-episode (:meth:`cut_try`), and judges each model on the return of
        its own try (the episode's return less what it had earned before the model began). A try cut
        short by the time limit after it began mid-episode is not judged: its model plays the next
        episode whole. On a task that pays costs and has no time limit, a try (kept or not) that has
        played as many steps as the algorithm's stack holds without its episode ending has lost too
        (:meth:`cut_endless_try`). Needs ``restart_episodes=1`` (a lost try ends its model). False: every
        try is a whole episode.
    :param unreached_episodes: on a task that pays rewards > 0, once this many training returns have been
        judged and none reached the published ``freeze_threshold``, that threshold gives way to the adaptive
        one (``freeze_threshold=None``, the returns' statistics started afresh; :meth:`give_up_unreached`,
        which the algorithm calls with the largest reward seen). Why: a threshold out of the search's reach
        (LunarLander's 200 for random linear priors) keeps no model, so every episode is a fresh draw, and
        the training returns stay those of random linear policies. Not on a task that pays costs: there the
        same switch kept MountainCar's models a little below -110 for good and lost every solve (tuning.md,
        "A published cost threshold that no whole try reaches"). But while every reward seen is <= 0, a
        published threshold > 0 gives way at the first return judged: no return can reach it then
        (CartPole with Sutton and Barto's reward, 0 a step and -1 at the fall, keeps the published 475;
        tuning.md, "A threshold above zero on a task that pays costs"). So too, once two returns are judged, a
        published threshold above the :attr:`return_ceiling` (CartPole-v1's 475 under a 200-step time
        limit); that one comes back once an episode shows the ceiling was wrong (:meth:`_restore_published`).
        Needs ``span_tolerance``. None: never.
    """

    # The best return reachable, when the algorithm can tell it from what the task publishes and pays (a
    # reward c > 0 on every step and a time limit T: c * T); None: unknown. Read only by the adaptive
    # threshold. A class attribute, so an EpisodeControl pickled before it existed reads None.
    return_ceiling: float | None = None
    # Standard errors of the spell mean in the held bar's allowance (:meth:`_held_floor`); the research
    # record's arms set 0 (the bar before the term) and 1 on a subclass.
    _held_errors = 2.0

    def __init__(
        self,
        freeze_threshold: float | None,
        freeze_window: int = 100,
        unfreeze_threshold: float | None = None,
        unfreeze_margin: float | None = None,
        span_tolerance: float | None = None,
        restart_episodes: int | None = None,
        restart_learns_episode: bool = True,
        cut_lost_tries: bool = False,
        unreached_episodes: int | None = None,
    ) -> None:
        self.freeze_threshold = float(freeze_threshold) if is_finite_real(freeze_threshold) else freeze_threshold
        self.freeze_window = freeze_window
        self.unfreeze_threshold = unfreeze_threshold
        self.unfreeze_margin = unfreeze_margin
        self.span_tolerance = span_tolerance
        self.restart_episodes = restart_episodes
        self.restart_learns_episode = restart_learns_episode
        self.cut_lost_tries = cut_lost_tries
        self.unreached_episodes = unreached_episodes
        self._check_parameters()
        self.frozen = False
        self.n_restarts = 0
        self.freeze_window = int(freeze_window)  # a numpy integer from a YAML or a sampler: deque needs an int
        self._returns: deque[float] = deque(maxlen=self.freeze_window)  # the last freeze_window training returns
        self._spell: list[float] = []  # returns played frozen since the last freeze (unfreeze_margin, span_tolerance)
        self._best = -math.inf  # best and worst training return so far (span_tolerance, adaptive threshold)
        self._worst = math.inf
        self._unfrozen_in_a_row = 0
        self._judged = 0  # training returns judged so far (unreached_episodes)
        self._search_sum = 0.0  # sum and count of the returns judged while no model was kept (_adaptive_floor)
        self._search_n = 0
        self._given_up_for_ceiling: float | None = None  # the published threshold given up below a ceiling

    def _check_parameters(self) -> None:
        """ValueError naming the first bad argument."""
        adaptive = self.freeze_threshold is None
        checks = {
            "freeze_threshold": adaptive or is_finite_real(self.freeze_threshold),
            "freeze_window": is_count(self.freeze_window),
            # Below the freeze threshold, or the model would freeze and thaw on the same mean.
            "unfreeze_threshold": self.unfreeze_threshold is None
            or (
                not adaptive
                and is_finite_real(self.unfreeze_threshold)
                and self.unfreeze_threshold < self.freeze_threshold  # type: ignore[operator]
            ),
            "unfreeze_margin": self.unfreeze_margin is None
            or (is_finite_real(self.unfreeze_margin) and self.unfreeze_margin >= 0.0),
            # Required by the adaptive threshold: without it a model frozen on its first return never thaws.
            "span_tolerance": (self.span_tolerance is None and not adaptive)
            or (is_finite_real(self.span_tolerance) and 0.0 <= self.span_tolerance <= 1.0),
            "restart_episodes": self.restart_episodes is None or is_count(self.restart_episodes),
            "restart_learns_episode": isinstance(self.restart_learns_episode, (bool, np.bool_)),
            # A lost try ends its model: with more episodes per model the cut would overrule that count.
            "cut_lost_tries": isinstance(self.cut_lost_tries, (bool, np.bool_))
            and (not self.cut_lost_tries or self.restart_episodes == 1),
            # The adaptive threshold it switches to needs span_tolerance (see above).
            "unreached_episodes": self.unreached_episodes is None
            or (is_count(self.unreached_episodes) and self.span_tolerance is not None),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"invalid EpisodeControl argument {name}={getattr(self, name)!r}")

    @classmethod
    def default(cls, reward_threshold: float | None) -> EpisodeControl:
        """QIGMN's default: one-episode tries of each new model, kept while they hold (docs/design.md).

        Freeze at the task's published ``reward_threshold`` after one episode, or, for a task that
        publishes none, at the adaptive threshold; thaw when the returns played frozen fall a tenth of
        the returns' span below it; a new model after every unfrozen episode, and at once when a try on
        a task that pays costs has lost (``cut_lost_tries``); on a task that pays rewards > 0, the
        adaptive threshold once 20 returns have missed a published one, or once two have when it is
        above the best return reachable (:attr:`return_ceiling`), and on a task that has paid costs
        only, at once when the published one is > 0 (``unreached_episodes``).
        Nothing in it is per task.
        """
        return cls(
            freeze_threshold=reward_threshold,
            freeze_window=1,
            span_tolerance=DEFAULT_SPAN_TOLERANCE,
            restart_episodes=1,
            cut_lost_tries=True,
            unreached_episodes=DEFAULT_UNREACHED_EPISODES,
        )

    def end_episodes(self, returns: Sequence[float]) -> list[EpisodeEvent]:
        """Take the returns of the training episodes that just ended (in order) and say what follows.

        The freeze and thaw rules are judged once on all of them, then each episode counts towards a
        restart; a ``"restart"`` event asks the caller for a new model (and the rules judge that model
        on its own returns only).
        """
        if not returns:
            return []
        if not self.frozen:  # judged while no model is kept: what the search itself earns (_adaptive_floor)
            self._search_sum += float(sum(returns))
            self._search_n += len(returns)
        for r in returns:
            self._judged += 1
            self._returns.append(float(r))
            self._best, self._worst = max(self._best, float(r)), min(self._worst, float(r))
            if self.frozen and (self.unfreeze_margin is not None or self.span_tolerance is not None):
                self._spell.append(float(r))
        events = [event] if (event := self._judge()) is not None else []
        for _ in returns:
            self._unfrozen_in_a_row = 0 if self.frozen else self._unfrozen_in_a_row + 1
            if self.restart_episodes is not None and self._unfrozen_in_a_row >= self.restart_episodes:
                n = self._unfrozen_in_a_row
                self._count_restart()
                events.append(EpisodeEvent("restart", f"{n} episode{'s' if n != 1 else ''} in a row unfrozen"))
        return events

    def give_up_unreached(self, max_reward: float) -> EpisodeEvent | None:
        """An ``"adaptive"`` event when the published threshold gives way to the adaptive one
        (``unreached_episodes``), else None. The algorithm calls it after :meth:`end_episodes`.

        The switch: ``freeze_threshold`` becomes None, and the returns seen (best, worst, the last
        ``freeze_window``) are forgotten, so the adaptive threshold is measured from the tries that follow
        (no model is frozen then: none reached the threshold).

        :param max_reward: the largest raw reward seen so far (-inf before any)
        """
        if self._given_up_for_ceiling is not None and self.return_ceiling is None:
            return self._restore_published()
        if self.unreached_episodes is None or self.freeze_threshold is None:
            return None
        if max_reward <= 0.0:
            # Costs only so far: no return exceeds 0, so a threshold > 0 is out of reach from the first
            # return judged, without waiting for 20 (CartPole with Sutton and Barto's reward, 0 a step and
            # -1 at the fall, keeps the published 475). A threshold <= 0 stays (MountainCar, above).
            if self.freeze_threshold <= 0.0 or self._judged < 1:
                return None
            reason = f"the published threshold {self.freeze_threshold:.1f} is above any return of rewards <= 0"
        elif self.return_ceiling is not None and self._judged >= 2 and self.freeze_threshold > self.return_ceiling:
            # Above the best return reachable (c a step times the time limit): out of reach once two
            # returns agree on the rate c, without waiting for 20 (CartPole-v1 under a 200-step limit,
            # fresh seeds 3256-3291: first-100 186.5 against 157.3, last-100 198.8 against 197.9;
            # tuning.md, "A published threshold above the best return reachable"). Two, not one: any
            # single episode has some rate, and a task whose rewards vary would read a ceiling from it.
            reason = (
                f"the published threshold {self.freeze_threshold:.1f} is above the best return reachable "
                f"{self.return_ceiling:.1f}"
            )
            self._given_up_for_ceiling = self.freeze_threshold
        elif self._best >= self.freeze_threshold or self._judged < self.unreached_episodes:
            return None  # reached once (the best of all judged so far), or not yet judged often enough
        else:
            reason = f"no return of {self._judged} reached the published threshold {self.freeze_threshold:.1f}"
        self.freeze_threshold = None
        self.frozen, self._spell = False, []
        self._returns.clear()
        self._best, self._worst = -math.inf, math.inf
        self._search_sum, self._search_n = 0.0, 0
        return EpisodeEvent("adaptive", reason)

    def _restore_published(self) -> EpisodeEvent:
        """The published threshold given up below a return ceiling comes back once the ceiling is unknown.

        Why: that switch rests on the ceiling, a reading of the episodes so far (the same reward every step),
        and an episode paid otherwise (a bonus when the time limit ends it) shows the reading was wrong, so
        the threshold may be in reach after all. Left at the adaptive threshold, whose bar allows twice the
        returns' spread, a model that earns the bonus now and then was kept for good below the published
        threshold (CartPole under a 200-step limit, +100 at the limit, threshold 250; tuning.md, "A
        published threshold given up below a ceiling that proved wrong"). The model kept now, if any,
        stays kept and is judged against the published threshold from its next return on.
        """
        threshold, self._given_up_for_ceiling = self._given_up_for_ceiling, None
        self.freeze_threshold, self._spell = threshold, []
        self._returns.clear()
        return EpisodeEvent("published", f"the published threshold {threshold:.1f} again: the episodes show no ceiling")

    def cut_try(self, try_return: float, max_reward: float) -> EpisodeEvent | None:
        """A ``"restart"`` event when the try under way has lost (``cut_lost_tries``), else None.

        Lost: not frozen, every reward seen <= 0 (``max_reward``), and the try's return already below a
        ``freeze_threshold`` < 0, so rewards like those seen cannot bring it back. With a threshold >= 0
        and costs only, no try could reach it and every try would be cut at its first step: no cut then.
        Nor at the adaptive threshold: it follows the best return seen, and a try that began mid-episode
        (an Acrobot arm already swinging) can return more than any whole episode, so the bar rose past
        what whole tries reach and the search stalled (tuning: Acrobot's light arm, 0/16 solved against
        2/16, three seeds at last-100 returns near -400; docs/research/tuning.md, "Lost tries"). The cut
        counts as an unfrozen try (a restart), without a return: a cut try's return says only that it
        lost, so the thaw keeps judging by returns of tries that ended.

        :param try_return: the lowest return so far of the present model's tries under way (one per env)
        :param max_reward: the largest raw reward seen so far (-inf before any)
        """
        if not self.cut_lost_tries or self.frozen or max_reward > 0.0:
            return None
        threshold = self.freeze_threshold
        if threshold is None or threshold >= 0.0 or not try_return < threshold:
            return None
        self._count_restart()
        return EpisodeEvent("restart", f"the try's return {try_return:.1f} fell below the threshold {threshold:.1f}")

    def cut_endless_try(self, try_return: float, steps: int) -> EpisodeEvent:
        """A ``"restart"`` event for a try that has played ``steps`` steps without its episode ending, on a
        task that pays costs (every reward seen <= 0) and has no time limit; the caller decides that.

        Why: such an episode may never end (CliffWalking's walker that paces between two cells, with no
        time limit), and a model is judged, replaced or thawed only at the end of its try, so the
        defaults played one model for good and never learned (CliffWalking-v1: no episode ended in
        20,000 steps). Costs only, so an endless try costs without bound: it has lost, kept or not (a
        model kept on an earlier try is left too). Its return so far counts as a return seen on the low
        side of the span only, never as a best (the whole episode would have cost more), so that a first
        try that ends is measured against it. Counts as an unfrozen try (a restart), as :meth:`cut_try`.

        :param try_return: the lowest return so far of the present model's tries under way (one per env)
        :param steps: the steps the longest of those tries has played
        """
        self._worst = min(self._worst, float(try_return))
        self.frozen = False
        self._spell = []
        self._count_restart()
        return EpisodeEvent("restart", f"the try played {steps} steps (return {try_return:.1f}) without an end")

    def _count_restart(self) -> None:
        """A new model follows: its returns are judged alone, and the count of unfrozen episodes restarts."""
        self._returns.clear()
        self._unfrozen_in_a_row = 0
        self.n_restarts += 1

    def __setstate__(self, state: dict[str, Any]) -> None:
        # An EpisodeControl pickled (saved with a QIGMN) by a version before lost tries were cut judged whole
        # episodes, and one before unreached_episodes kept its published threshold.
        # Before the search level (_adaptive_floor) it had no statistics of the search: they start at the load.
        defaults = {
            "cut_lost_tries": False,
            "unreached_episodes": None,
            "_judged": 0,
            "_search_sum": 0.0,
            "_search_n": 0,
            "_given_up_for_ceiling": None,
        }
        self.__dict__.update({**defaults, **state})

    def _judge(self) -> EpisodeEvent | None:
        """Freeze on the mean of the last ``freeze_window`` returns; thaw by either rule."""
        if self.freeze_threshold is None and self.return_ceiling is not None:
            # The ceiling as a return seen: a plateau below it (a pole that falls after 150-400 steps) is
            # not the best there is, so it is neither kept nor held as the bar (tuning.md, "Survival
            # tasks without a threshold").
            self._best = max(self._best, self.return_ceiling)
        threshold = self.threshold
        if not self.frozen:
            mean = self._mean_of_last()
            if mean is not None and threshold is not None and mean >= threshold:
                self.frozen = True
                return EpisodeEvent("frozen", f"mean return {mean:.1f} of the last {self.freeze_window}")
            return None
        reason = None
        if self.unfreeze_threshold is not None:
            mean = self._mean_of_last()
            if mean is not None and mean < self.unfreeze_threshold:
                reason = f"mean return {mean:.1f} of the last {self.freeze_window}"
        if reason is None and self.unfreeze_margin is not None and self._spell:
            n = len(self._spell)
            spell_mean = float(np.mean(self._spell))
            if spell_mean < self.freeze_threshold - self.unfreeze_margin / math.sqrt(n):  # type: ignore[operator]
                reason = f"mean return {spell_mean:.1f} of the {n} played frozen"
        if reason is None and self.span_tolerance is not None and self._spell:
            spell_mean = float(np.mean(self._spell))
            if self.freeze_threshold is not None or self.return_ceiling is not None:
                # A fixed bar: the published threshold, or the ceiling's (ceiling - span_tolerance * span),
                # which is not a lucky return, so no spread term (a plateau with a wide spread kept its own
                # bar low: tuning.md, "Survival tasks without a threshold", 93 against 90 of 96 tuning runs
                # solved). The fourth root: against sqrt(n), the same solves on the tuning seeds, and a
                # model is left later, so less of the training return goes to searching (tuning.md, "A kept
                # model must hold a published threshold, again").
                floor = self._held_floor()
            else:
                floor = self._adaptive_floor()
            if spell_mean < floor:
                reason = f"mean return {spell_mean:.1f} of the {len(self._spell)} played frozen, below {floor:.1f}"
        if reason is None:
            return None
        self.frozen = False  # the frozen policy stopped holding up: learn again
        self._spell = []
        return EpisodeEvent("unfrozen", reason)

    @property
    def has_span(self) -> bool:
        """Whether two of the training returns judged so far differ (the search has a signal)."""
        return self._best > self._worst

    @property
    def threshold(self) -> float | None:
        """The freeze threshold now: ``freeze_threshold``, or the adaptive one (None while the span is 0)."""
        if self.freeze_threshold is not None:
            return self.freeze_threshold
        if not self.has_span:
            return None
        return self._best - self._span_allowance()

    def _held_floor(self) -> float:
        """The thaw bar at a fixed threshold (a published one, or the ceiling's), after ``n`` returns played
        frozen: ``threshold - max(span_tolerance * span / n ** 0.25, 2 * sd / sqrt(n))``, ``sd`` the std of
        those returns (ddof 1; the second term from two returns on).

        Why the standard error: the bar is checked after every episode, so a model whose returns are noisy
        (CartPole under sticky actions: 500 on most episodes, a fall after a few dozen steps on some) was
        left at the running mean's first dip though it held the threshold on average, and the search that
        followed earned far less. Twice the standard error of the mean, as the adaptive bar's ``2 * sd``.
        On tuning seeds 3292-3327, sticky-action CartPole's first-100 mean rose from 218.5 to 302.3 (36
        seeds, 11 solved against 9); Acrobot's heavy link solved 21 against 22 of 36, CartPole's strong
        push 35 against 36, MountainCar's strong engine 5 against 4 of 24 (tuning.md, "A kept model's
        noisy returns"). Returns of little spread (a model that holds CartPole's 500, an Acrobot model
        within some 20 of its mean) leave the span's share the larger after a few episodes.
        """
        n = len(self._spell)
        allowance = max(self._span_allowance() / n**0.25, self._held_errors * self._spell_sd() / math.sqrt(n))
        return self.threshold - allowance  # type: ignore[operator]

    def _adaptive_floor(self) -> float:
        """The thaw bar without a published threshold, after ``n`` returns played frozen.

        ``best - 2 * sd - span_tolerance * span / sqrt(n)``, ``sd`` the std of those returns (0 for one).
        The longer a model is kept, the closer its mean must come to the best return seen, less twice
        its own spread: a plateau below the best (a model that earns 130 where 140 was seen, with little
        spread) is left in the end and the search goes on; a model that keeps earning the best (a capped
        return) is kept for good; a noisy model (a random start state) is not judged against the luckiest
        single return it or another model ever had. (With a :attr:`return_ceiling` the bar is the fixed
        one of :meth:`_judge` instead.)

        The bar is never below the search's own level, the mean of the returns judged while no model was
        kept (counted afresh at :meth:`give_up_unreached`): a kept model that earns less than a fresh draw
        does on average is left. Why: heavy-tailed returns. One LunarLander episode of -15,730 widened the
        spread to 1,171, and a model averaging -903 was kept for 229 episodes with the bar at -2,594
        (tuning.md, "The adaptive thaw's bar at least the search's own level"). Kept models on Acrobot and
        CartPole earn far more than the search, so there it does not bind.
        """
        bar = self._best - 2.0 * self._spell_sd() - self._span_allowance() / math.sqrt(len(self._spell))
        if self._search_n:
            bar = max(bar, self._search_sum / self._search_n)
        return bar

    def _spell_sd(self) -> float:
        """The std (ddof 1) of the returns played frozen; 0 for fewer than two."""
        return float(np.std(self._spell, ddof=1)) if len(self._spell) > 1 else 0.0

    def _span_allowance(self) -> float:
        """``span_tolerance * (best - worst)`` of the training returns so far (0 before two differ)."""
        if self.span_tolerance is None or not self._best > self._worst:
            return 0.0
        return self.span_tolerance * (self._best - self._worst)

    def _mean_of_last(self) -> float | None:
        """Mean of the last ``freeze_window`` training returns; None while fewer episodes have ended."""
        if len(self._returns) < self.freeze_window:
            return None
        return float(np.mean(list(self._returns)))

    def __repr__(self) -> str:
        return f"EpisodeControl(freeze_threshold={self.freeze_threshold}, frozen={self.frozen})"


class RandomPrior:
    """A randomized prior function (Osband et al. 2018), beyond the paper.

    The agent acts on and bootstraps from ``Q(s, a) = Q_igmn(s, a) + W_a . s`` over the raw observation,
    with ``W`` of shape (n_actions, state_dim) drawn from ``N(0, scale**2)`` for every new model; the
    IGMN learns the residual. A fresh IGMN recalls the same Q for every action (its greedy policy repeats
    one action); with the prior each new model starts as a different random linear policy.

    The draws come in antithetic pairs by default: a new model after a fresh draw ``W`` takes ``-W``,
    whose greedy action is the one ``W`` likes least. A linear policy that fails often fails by acting
    against the task (it pushes the cart the way the pole falls, it brakes the swing it should pump),
    and its negation then acts with it. Measured on tuning variants and seeds (docs/research/tuning.md,
    "The search over priors"): the CartPole strong push's first-100 return 441 against 412 over 16
    seeds, every seed solved either way; the short pole 13/16 solved against 11/16; Acrobot's light arm
    6/24 against 4/24, first-100 about the same.

    With ``flat_episodes``, the map the draws read flips while the search has no signal. A draw on the
    scaled map reads ``(s - centre) / half`` (every dim bounded on both sides spans [-1, 1]; others raw),
    stored as ``W / half`` and the centre. The map starts raw and flips after every ``flat_episodes``
    training episodes before the first signal: the first kept model whose try began with its episode
    (that model's map is kept for good), or the first two judged returns that differ (the map of the
    first kept model is kept, else the present one). Why: while every try returns the same (MountainCar:
    each lost try is cut at -111) the search learns nothing about its draws, and the raw map can be
    blind there (MountainCar's velocity spans 0.14 against the position's 1.8, so no raw draw reaches
    its goal); a task whose returns differ early (CartPole, LunarLander, Acrobot on every tuning seed)
    runs as with the raw map alone. A kept try that began mid-episode inherits the state its
    predecessor left, so it does not settle the map alone. (docs/research/tuning.md, "Flat returns".)

    :param scale: std of the prior's weights, > 0.
    :param features: indices into the flattened observation that the prior reads; ``W``'s other columns
        are zero (drawn, then zeroed, so the chosen columns get the draws of the full prior). None: all.
    :param antithetic: every second draw is the negation of the one before it (above); False: every draw
        is fresh.
    :param flat_episodes: training episodes without a signal after which the map flips (above); None:
        the raw map always.
    """

    def __init__(
        self,
        scale: float,
        features: Sequence[int] | None = None,
        antithetic: bool = True,
        flat_episodes: int | None = None,
    ) -> None:
        self.scale = scale
        self.features = None if features is None else tuple(features)
        self.antithetic = antithetic
        self.flat_episodes = flat_episodes
        self._pending: tuple[np.ndarray, np.ndarray | None] | None = None  # -W and centre, for the next model
        self.centre: np.ndarray | None = None  # the last draw's centre (None: the raw map)
        self._scaled = False  # the map that fresh draws read
        self._flat = 0  # training episodes ended before the first signal
        self._settled = flat_episodes is None
        self._first_kept: bool | None = None  # whether the first kept model read the scaled map
        if not (is_finite_real(scale) and scale > 0.0):
            raise ValueError(f"invalid RandomPrior argument scale={scale!r}: a finite number > 0")
        if not isinstance(antithetic, (bool, np.bool_)):
            raise ValueError(f"invalid RandomPrior argument antithetic={antithetic!r}: True or False")
        if self.features is not None and not (
            self.features
            and all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) and i >= 0 for i in self.features)
            and len(set(self.features)) == len(self.features)
        ):
            raise ValueError(f"invalid RandomPrior argument features={features!r}: distinct indices >= 0")
        if flat_episodes is not None and not is_count(flat_episodes):
            raise ValueError(f"invalid RandomPrior argument flat_episodes={flat_episodes!r}: an integer >= 1 or None")
        self.scale = float(scale)

    def check_state_dim(self, state_dim: int) -> None:
        """ValueError when a feature index lies past the observation's last dim."""
        if self.features is not None and max(self.features) >= state_dim:
            raise ValueError(
                f"invalid RandomPrior argument features={list(self.features)!r}: the observation has "
                f"{state_dim} dims (indices 0 to {state_dim - 1})"
            )

    def draw(self, n_actions: int, state_dim: int, scaling: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """``W``, shape (n_actions, state_dim): from numpy's global generator (which SB3 seeds), or with
        ``antithetic`` every second time the negation of the draw before (on the same map). On the scaled
        map it is ``W / half`` and :attr:`centre` is set (else None).

        :param scaling: centre and half-width, (state_dim,) each (``common.bounds_scaling``); None: the
            raw map only
        """
        pending = self._pending
        if pending is not None and pending[0].shape == (n_actions, state_dim):
            self._pending = None
            weights, self.centre = pending
            return weights
        weights = np.random.standard_normal((n_actions, state_dim)) * self.scale
        if self.features is not None:
            unread = np.ones(state_dim, dtype=bool)
            unread[list(self.features)] = False  # a tuple would index dims, not entries
            weights[:, unread] = 0.0
        self.centre = None
        if self._scaled and scaling is not None:
            self.centre, weights = scaling[0], weights / scaling[1]
        self._pending = (-weights, self.centre) if self.antithetic else None
        return weights

    def kept(self, whole_try: bool) -> None:
        """The episode control kept the present model (a ``"frozen"`` event); ``whole_try``: its try began
        at its episode's first step."""
        if self._settled:
            return
        if self._first_kept is None:
            self._first_kept = self.centre is not None
        if whole_try:
            self._settle(self.centre is not None)

    def episodes_ended(self, n: int, span: bool) -> None:
        """``n`` training episodes ended; ``span``: two judged returns so far differ."""
        if self._settled:
            return
        if span:
            self._settle(self._scaled if self._first_kept is None else self._first_kept)
            return
        for _ in range(n):
            self._flat += 1
            if self._flat % self.flat_episodes == 0:  # type: ignore[operator]
                self._scaled = not self._scaled

    def _settle(self, scaled: bool) -> None:
        self._settled, self._scaled = True, scaled

    def __setstate__(self, state: dict[str, Any]) -> None:
        # A RandomPrior pickled (saved with a QIGMN) by an earlier version: blind draws (before antithetic
        # pairs), the raw map only (before flat_episodes); its pending twin was a bare array then.
        defaults = {"antithetic": False, "_pending": None, "flat_episodes": None, "centre": None, "_scaled": False}
        self.__dict__.update({**defaults, "_flat": 0, "_settled": True, "_first_kept": None, **state})
        if isinstance(self._pending, np.ndarray):
            self._pending = (self._pending, None)

    def __repr__(self) -> str:
        return (
            f"RandomPrior(scale={self.scale}, features={self.features}, antithetic={self.antithetic}, "
            f"flat_episodes={self.flat_episodes})"
        )


def _from_dict(value: Any, cls: type, name: str) -> Any:
    """``cls(**value)`` for a dict, the object itself, or None; a TypeError naming ``name`` otherwise."""
    if value is None or isinstance(value, cls):
        return value
    if isinstance(value, dict):
        try:
            return cls(**value)
        except TypeError as exc:  # an unknown or missing key: name the dict, not the constructor
            raise ValueError(f"invalid QIGMN {name}={value!r}: {exc}") from None
    raise TypeError(f"QIGMN {name} must be a dict of {cls.__name__} arguments or a {cls.__name__}, got {value!r}")


def is_auto(value: object) -> bool:
    """Whether a hyperparameter is the string "auto" (an array or tuple compared to it would be elementwise)."""
    return isinstance(value, str) and value == "auto"


def as_episode_control(
    value: EpisodeControl | dict[str, Any] | Literal["auto"] | None,
) -> EpisodeControl | Literal["auto"] | None:
    """The :class:`EpisodeControl` of QIGMN's ``episode_control`` argument (a dict, an object or None).

    ``"auto"`` stays as it is: :meth:`EpisodeControl.default` needs the env's spec, which QIGMN reads
    once it has the env.
    """
    if is_auto(value):
        return "auto"
    if isinstance(value, str):  # a misspelt "auto" or a threshold as text: a type error naming the choices
        raise TypeError(
            f"QIGMN episode_control must be a dict of EpisodeControl arguments or an EpisodeControl, "
            f"'auto' or None, got {value!r}"
        )
    return _from_dict(value, EpisodeControl, "episode_control")


def as_prior(value: RandomPrior | dict[str, Any] | None) -> RandomPrior | None:
    """The :class:`RandomPrior` of QIGMN's ``prior`` argument (a dict, an object or None)."""
    return _from_dict(value, RandomPrior, "prior")
