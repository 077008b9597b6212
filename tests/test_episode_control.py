"""EpisodeControl (freeze, thaw, restart) and RandomPrior, on their own: no env, no algorithm."""

from __future__ import annotations

import copy
import math
import re
from typing import Any

import numpy as np
import pytest

from sb3_qigmn.episode_control import (
    EpisodeControl,
    EpisodeEvent,
    RandomPrior,
    as_episode_control,
    as_prior,
)


def _kinds(events: list[EpisodeEvent]) -> list[str]:
    return [event.kind for event in events]


def _one_at_a_time(control: EpisodeControl, returns: list[float]) -> list[list[str]]:
    """The event kinds of each episode, reported one call each."""
    return [_kinds(control.end_episodes([r])) for r in returns]


# ---------------------------------------------------------------------------
# Freeze
# ---------------------------------------------------------------------------
def test_defaults() -> None:
    control = EpisodeControl(475)
    assert control.freeze_threshold == 475.0 and isinstance(control.freeze_threshold, float)
    assert control.freeze_window == 100 and control._returns.maxlen == 100
    assert control.unfreeze_threshold is None and control.unfreeze_margin is None
    assert control.restart_episodes is None and control.restart_learns_episode is True
    assert not control.frozen and control.n_restarts == 0 and control._unfrozen_in_a_row == 0
    assert control._spell == [] and len(control._returns) == 0
    assert control.end_episodes([]) == []  # nothing ended: nothing decided, nothing changed
    assert len(control._returns) == 0 and control._unfrozen_in_a_row == 0


def test_freeze_on_the_mean_of_the_window() -> None:
    control = EpisodeControl(450.0, freeze_window=3)
    # Fewer than freeze_window episodes: no mean yet, whatever the returns.
    assert _one_at_a_time(control, [1000.0, 1000.0]) == [[], []]
    assert not control.frozen
    control = EpisodeControl(450.0, freeze_window=3)
    returns = [500.0, 300.0, 400.0, 500.0, 450.0]
    kinds = _one_at_a_time(control, returns)
    means = [np.mean(returns[max(0, i - 2) : i + 1]) if i >= 2 else None for i in range(len(returns))]
    # By hand: 400 (not >= 450), 400, then (400 + 500 + 450) / 3 = 450 (>= 450: frozen, the bar is inclusive).
    assert means[2:] == [400.0, 400.0, 450.0]
    assert kinds == [[], [], [], [], ["frozen"]]
    assert control.frozen and list(control._returns) == [400.0, 500.0, 450.0]


def test_freeze_event_says_why() -> None:
    control = EpisodeControl(450.0, freeze_window=3)
    events = control.end_episodes([500.0, 500.0, 400.0])
    assert events == [EpisodeEvent("frozen", f"mean return {np.mean([500.0, 500.0, 400.0]):.1f} of the last 3")]
    assert events[0].reason == "mean return 466.7 of the last 3"
    with pytest.raises(AttributeError):
        events[0].kind = "restart"  # type: ignore[misc]  # an event is immutable


def test_a_freeze_is_final_without_a_thaw_rule() -> None:
    control = EpisodeControl(450.0, freeze_window=3)
    control.end_episodes([500.0, 500.0, 500.0])
    assert control.frozen
    assert _one_at_a_time(control, [-1e6] * 10) == [[]] * 10
    assert control.frozen and control._spell == []  # no margin: the spell is not even recorded


# ---------------------------------------------------------------------------
# Thaw
# ---------------------------------------------------------------------------
def test_thaw_by_unfreeze_threshold() -> None:
    control = EpisodeControl(450.0, freeze_window=3, unfreeze_threshold=300.0)
    returns = [500.0, 500.0, 500.0, 400.0, 100.0, 300.0, 200.0, 500.0, 500.0, 500.0]
    kinds = _one_at_a_time(control, returns)
    # Window means after each episode, by hand: -, -, 500 (frozen), 466.7, 333.3, 266.7 (< 300: thawed),
    # 200, 333.3, 400, 500 (frozen again).
    assert kinds == [[], [], ["frozen"], [], [], ["unfrozen"], [], [], [], ["frozen"]]
    assert control.frozen


def test_thaw_by_unfreeze_threshold_is_strict() -> None:
    control = EpisodeControl(450.0, freeze_window=2, unfreeze_threshold=300.0)
    control.end_episodes([450.0, 450.0])
    assert control.frozen
    assert _kinds(control.end_episodes([150.0])) == []  # mean (450 + 150) / 2 = 300: not below 300
    assert control.frozen
    events = control.end_episodes([149.0])  # mean 149.5
    assert events == [EpisodeEvent("unfrozen", "mean return 149.5 of the last 2")] and not control.frozen


def test_thaw_by_unfreeze_margin_against_the_rising_bar() -> None:
    """After n episodes played frozen, thaw when their mean < freeze_threshold - margin / sqrt(n)."""
    threshold, margin = -100.0, 30.0
    control = EpisodeControl(threshold, freeze_window=1, unfreeze_margin=margin)
    assert _kinds(control.end_episodes([-60.0])) == ["frozen"]
    assert control._spell == []  # the episode that froze the model is not in the spell
    spell = [-130.0, -100.0, -100.0, -130.0, -100.0, -100.0, -100.0, -100.0, -130.0, -101.0, -120.0]
    thawed_at = None
    for n, r in enumerate(spell, start=1):
        events = control.end_episodes([r])
        played = spell[:n]
        mean = sum(played) / n
        bar = threshold - margin / math.sqrt(n)  # by hand: -130, -121.2, -117.3, -115, ..., -109.05
        if mean < bar:
            thawed_at = n
            assert events == [EpisodeEvent("unfrozen", f"mean return {mean:.1f} of the {n} played frozen")]
            assert not control.frozen and control._spell == []
            break
        assert events == [] and control.frozen and control._spell == played
    # n = 1: -130 against -130; n = 4: -115 against -115; n = 9: -110 against -110: each held at the bar.
    # n = 10: -109.1 against -109.49, held; n = 11: -110.09 against -109.05, thawed.
    assert thawed_at == 11
    control.end_episodes([-200.0])  # unfrozen: not a spell episode
    assert control._spell == [] and not control.frozen
    control.end_episodes([-90.0])  # frozen again: a new, empty spell
    assert control.frozen and control._spell == []
    assert _kinds(control.end_episodes([-131.0])) == ["unfrozen"]  # n = 1: -131 < -130


def test_unfreeze_margin_zero_thaws_below_the_freeze_threshold() -> None:
    control = EpisodeControl(10.0, freeze_window=1, unfreeze_margin=0.0)
    control.end_episodes([10.0])
    assert _kinds(control.end_episodes([10.0])) == [] and control.frozen  # mean 10, not below 10
    assert _kinds(control.end_episodes([9.0])) == ["unfrozen"]  # mean 9.5 < 10


def test_either_thaw_rule_thaws() -> None:
    # The threshold rule on the window, the margin rule on the spell: each alone is enough.
    by_threshold = EpisodeControl(100.0, freeze_window=1, unfreeze_threshold=50.0, unfreeze_margin=1000.0)
    by_threshold.end_episodes([100.0])
    assert _kinds(by_threshold.end_episodes([49.0])) == ["unfrozen"]  # the margin's bar is -900
    assert by_threshold._spell == []
    by_margin = EpisodeControl(100.0, freeze_window=1, unfreeze_threshold=-1000.0, unfreeze_margin=10.0)
    by_margin.end_episodes([100.0])
    assert _kinds(by_margin.end_episodes([89.0])) == ["unfrozen"]  # 89 < 100 - 10, and not < -1000
    assert by_margin._spell == []


# ---------------------------------------------------------------------------
# The span rules: a thaw scaled by the returns' span, and the adaptive threshold
# ---------------------------------------------------------------------------
def test_span_thaw_below_the_threshold_less_a_share_of_the_span() -> None:
    control = EpisodeControl(100.0, freeze_window=1, span_tolerance=0.1)
    # Returns 0 then 100: frozen at 100 (span 100, so after n frozen returns the floor is 100 - 10 / n**0.25).
    assert _one_at_a_time(control, [0.0, 100.0]) == [[], ["frozen"]]
    # Played frozen: 95 (mean 95 >= 90), 86 (mean 90.5 < 100 - 10 / 2**0.25 = 91.59): thawed on the second.
    assert _one_at_a_time(control, [95.0, 86.0]) == [[], ["unfrozen"]]
    assert not control.frozen and control._spell == []


def test_span_thaw_floor_widens_with_the_span_and_closes_in_with_the_spell() -> None:
    control = EpisodeControl(100.0, freeze_window=1, span_tolerance=0.1)
    assert _one_at_a_time(control, [-200.0, 100.0]) == [[], ["frozen"]]
    # Span 300: after n frozen returns the floor is 100 - 30 / n**0.25 (70 at n = 1). A model that earns 85,
    # below the threshold, after a first 75, is left once the floor passes its mean: by hand at n = 14
    # (mean 84.29 < 84.49; at n = 13, 84.23 >= 84.20).
    spell = [75.0] + [85.0] * 20
    means = np.cumsum(spell) / np.arange(1, len(spell) + 1)
    floors = 100.0 - 30.0 / np.arange(1, len(spell) + 1) ** 0.25
    n_thaw = int(np.argmax(means < floors)) + 1
    assert n_thaw == 14
    events = _one_at_a_time(control, spell[:n_thaw])
    assert events == [[]] * (n_thaw - 1) + [["unfrozen"]]


def test_a_model_that_holds_the_threshold_on_average_is_kept_for_good() -> None:
    control = EpisodeControl(100.0, freeze_window=1, span_tolerance=0.1)
    assert _one_at_a_time(control, [-200.0, 100.0]) == [[], ["frozen"]]
    # Its returns swing about the threshold, but their mean never falls below it less the allowance.
    assert _one_at_a_time(control, [90.0, 110.0] * 50) == [[]] * 100
    assert control.frozen


def _held_floors(threshold: float, span: float, spell: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """By hand, after each return of ``spell``: the spell mean and the bar at a fixed threshold,
    ``threshold - max(0.1 * span / n ** 0.25, 2 * sd / sqrt(n))`` (sd with ddof 1, from two returns on)."""
    means, floors = [], []
    for n in range(1, len(spell) + 1):
        head = spell[:n]
        error = 2.0 * float(np.std(head, ddof=1)) / math.sqrt(n) if n > 1 else 0.0
        means.append(float(np.mean(head)))
        floors.append(threshold - max(0.1 * span / n**0.25, error))
    return np.array(means), np.array(floors)


def test_the_held_bar_allows_twice_the_standard_error_of_a_noisy_spell() -> None:
    # Sticky-action CartPole: a kept model returns 500 on most episodes and falls early on some. Frozen at
    # 500 after a 9 (span 491), it plays a fall in every fourth episode (mean 388.75 a block): below 475 on
    # average, so it is left in the end, but not at the running mean's first dips.
    spell = [500.0, 500.0, 500.0, 55.0] * 25
    means, floors = _held_floors(475.0, 491.0, spell)
    n_thaw = int(np.argmax(means < floors)) + 1
    span_only = 475.0 - 49.1 / np.arange(1, len(spell) + 1) ** 0.25
    n_span_only = int(np.argmax(means < span_only)) + 1
    assert n_span_only == 4 and n_thaw > 4 * n_span_only  # the term this test is about changes the decision
    control = EpisodeControl(475.0, freeze_window=1, span_tolerance=0.1)
    assert _one_at_a_time(control, [9.0, 500.0]) == [[], ["frozen"]]
    assert _one_at_a_time(control, spell[:n_thaw]) == [[]] * (n_thaw - 1) + [["unfrozen"]]
    # A spell of little spread is judged by the span's share, as before: 450s and 460s leave at the n
    # computed here (37: a mean of 454.86 below 475 - 49.1 / 37 ** 0.25 = 455.09; 455.0 above 454.96 at 36).
    steady = [450.0, 460.0] * 150
    means, floors = _held_floors(475.0, 491.0, steady)
    n_steady = int(np.argmax(means < floors)) + 1
    assert n_steady == 37 and floors[n_steady - 1] == (475.0 - 49.1 / np.arange(1, 301) ** 0.25)[n_steady - 1]
    control = EpisodeControl(475.0, freeze_window=1, span_tolerance=0.1)
    _one_at_a_time(control, [9.0, 500.0])
    assert _one_at_a_time(control, steady[:n_steady]) == [[]] * (n_steady - 1) + [["unfrozen"]]


def test_adaptive_threshold_by_hand() -> None:
    control = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    assert control.threshold is None
    # Every return alike: no span, no threshold, no freeze; each unfrozen episode restarts.
    assert _one_at_a_time(control, [-200.0, -200.0]) == [["restart"], ["restart"]]
    assert control.threshold is None and not control.frozen
    # -150 against best -150, worst -200: threshold -150 - 0.1 * 50 = -155; -150 >= -155: frozen.
    assert _one_at_a_time(control, [-150.0]) == [["frozen"]]
    assert math.isclose(control.threshold, -155.0)
    # Frozen, n returns played: the floor is best - 2 sd - 5 / sqrt(n) (sd 0 for one): -155, so -153 holds.
    assert _one_at_a_time(control, [-153.0]) == [[]]
    # -154: mean -153.5, sd 0.707, floor -150 - 1.414 - 3.536 = -154.95: holds.
    assert _one_at_a_time(control, [-154.0]) == [[]]
    # -199 (worst stays -200): mean -168.7, sd 26.3, floor -205.5: holds, the spread widens the bar.
    assert _one_at_a_time(control, [-199.0]) == [[]]
    # Then -160s: the thaw comes at the first n where the mean falls below the floor, computed here.
    spell = [-153.0, -154.0, -199.0]
    while True:
        spell.append(-160.0)
        floor = -150.0 - 2 * np.std(spell, ddof=1) - 5.0 / math.sqrt(len(spell))
        expected = [["unfrozen", "restart"]] if np.mean(spell) < floor else [[]]
        assert _one_at_a_time(control, [-160.0]) == expected, len(spell)
        if expected != [[]]:
            break
        assert len(spell) < 200
    assert not control.frozen
    # A new best raises the threshold: 0 gives span 200, threshold 0 - 20 = -20.
    assert _one_at_a_time(control, [0.0]) == [["frozen"]]
    assert math.isclose(control.threshold, -20.0)


def test_adaptive_threshold_freezes_below_the_best() -> None:
    control = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    _one_at_a_time(control, [0.0, 100.0])  # the second return froze (threshold 90)
    assert control.frozen
    _one_at_a_time(control, [40.0])  # spell mean 40 < 90 - 10: thawed and restarted
    assert not control.frozen
    # 91 is not a new best but lies within a tenth of the span (threshold 90): a keeper.
    assert _one_at_a_time(control, [91.0]) == [["frozen"]]


def test_adaptive_thaw_leaves_a_plateau_below_the_best_and_keeps_the_best() -> None:
    control = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    _one_at_a_time(control, [10.0, 140.0])  # frozen at 140 (threshold 140 - 13 = 127)
    assert control.frozen
    # A model that plays 130: floor 140 - 13 / sqrt(n) is 127 at n = 1 (holds), 130.8 at n = 2 (thawed).
    assert _one_at_a_time(control, [130.0, 130.0]) == [[], ["unfrozen", "restart"]]
    # A model that keeps earning the best return is never thawed (its mean is the best).
    _one_at_a_time(control, [140.0])
    assert control.frozen
    assert _one_at_a_time(control, [140.0] * 50) == [[]] * 50 and control.frozen


def test_a_return_ceiling_counts_as_a_return_seen_at_the_adaptive_threshold() -> None:
    control = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    control.return_ceiling = 500.0
    # One return of 20: best 500 (the ceiling), worst 20, threshold 500 - 0.1 * 480 = 452.
    assert _one_at_a_time(control, [20.0]) == [["restart"]]
    assert math.isclose(control.threshold, 452.0) and control.has_span
    # A plateau of 300 is the best whole return seen, but not a keeper: without the ceiling it would be.
    assert _one_at_a_time(control, [300.0]) == [["restart"]]
    plain = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    assert _one_at_a_time(plain, [20.0, 300.0]) == [["restart"], ["frozen"]]
    # 460 lies within a tenth of the span of the ceiling: kept.
    assert _one_at_a_time(control, [460.0]) == [["frozen"]]
    # The thaw holds the ceiling's threshold as a published one: 452 - max(48 / n ** 0.25, 2 sd / sqrt(n)).
    # 420, the first return played frozen (the freezing 460 is not in the spell), is above 452 - 48: kept.
    assert _one_at_a_time(control, [420.0]) == [[]]
    spell = [420.0]
    while True:  # then 415s: left at the first n where the mean falls below the floor, computed here
        spell.append(415.0)
        floor = 452.0 - max(48.0 / len(spell) ** 0.25, 2.0 * float(np.std(spell, ddof=1)) / math.sqrt(len(spell)))
        expected = [["unfrozen", "restart"]] if np.mean(spell) < floor else [[]]
        assert _one_at_a_time(control, [415.0]) == expected, len(spell)
        if expected != [[]]:
            break
        assert len(spell) < 200
    assert len(spell) > 2  # not at once: the allowance closes in with the spell
    # The spread lowers the bar by twice the mean's standard error, not by 2 sd: after 480, 350, 350, 350 the
    # ceiling's control leaves the model (mean 382.5 below 452 - max(48 / 4 ** 0.25, 2 * 65 / 2) = 387.0;
    # after three, 393.3 against 452 - 86.7 = 365.3), where the bar best - 2 sd - span / 10 / sqrt(n) of a
    # control without a ceiling (480 - 130 - 23 = 327) keeps it.
    held = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    held.return_ceiling = 500.0
    plain = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    assert _one_at_a_time(held, [20.0, 460.0]) == _one_at_a_time(plain, [20.0, 460.0]) == [["restart"], ["frozen"]]
    assert _one_at_a_time(held, [480.0, 350.0, 350.0, 350.0]) == [[], [], [], ["unfrozen", "restart"]]
    assert _one_at_a_time(plain, [480.0, 350.0, 350.0, 350.0]) == [[], [], [], []]


def test_a_return_ceiling_leaves_a_published_threshold_alone() -> None:
    control = EpisodeControl(195.0, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    control.return_ceiling = 500.0
    assert _one_at_a_time(control, [20.0, 196.0]) == [["restart"], ["frozen"]]
    assert control.threshold == 195.0


def _adaptive() -> EpisodeControl:
    return EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)


def _sd_bar(best: float, worst: float, spell: list[float]) -> float:
    """The adaptive thaw bar without the search level, by hand: best - 2 sd - 0.1 * span / sqrt(n)."""
    sd = float(np.std(spell, ddof=1)) if len(spell) > 1 else 0.0
    return best - 2.0 * sd - 0.1 * (best - worst) / math.sqrt(len(spell))


def test_the_adaptive_thaw_bar_is_never_below_the_search_level() -> None:
    control = _adaptive()
    # Judged unkept: -100 (no span), -300 (threshold -100 - 20 = -120: missed), -100 (kept): level -500 / 3.
    assert _one_at_a_time(control, [-100.0, -300.0, -100.0]) == [["restart"], ["restart"], ["frozen"]]
    level = (-100.0 - 300.0 - 100.0) / 3
    # Played kept: -100 holds (bar max(-120, -166.7) = -120).
    assert _one_at_a_time(control, [-100.0]) == [[]]
    # Then one wild return: the spread drops the sd bar to about -2,920, far below the spell's mean of
    # -1,050, which would keep the model; the search level (-166.7) does not, and leaves it.
    spell = [-100.0, -2000.0]
    assert _sd_bar(-100.0, -2000.0, spell) < np.mean(spell) < level
    events = control.end_episodes([-2000.0])
    assert _kinds(events) == ["unfrozen", "restart"]
    assert events[0].reason == f"mean return -1050.0 of the 2 played frozen, below {level:.1f}"


def test_the_search_level_counts_only_the_returns_judged_unkept() -> None:
    control = _adaptive()
    # Unkept: -100 (no span), 100 (kept at 80): the level is 0. The kept returns are not in it.
    assert _one_at_a_time(control, [-100.0, 100.0, 100.0, 100.0, 100.0]) == [["restart"], ["frozen"], [], [], []]
    spell = [100.0, 100.0, 100.0, -700.0]
    assert _sd_bar(100.0, -700.0, spell) < np.mean(spell) < 0.0
    events = control.end_episodes([-700.0])
    # The bar is 0.0: with the kept returns counted it would read (-100 + 100 + 300 - 700) / 6 = -66.7.
    assert _kinds(events) == ["unfrozen", "restart"]
    assert events[0].reason == "mean return -100.0 of the 4 played frozen, below 0.0"


def test_an_episode_control_pickled_before_return_ceilings_knows_none() -> None:
    control = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1)
    state = {k: v for k, v in control.__dict__.items() if k != "return_ceiling"}
    restored = EpisodeControl.__new__(EpisodeControl)
    restored.__setstate__(state)
    assert restored.return_ceiling is None
    assert _one_at_a_time(restored, [20.0, 300.0]) == [["restart"], ["frozen"]]


def test_default_reads_the_published_threshold() -> None:
    published = EpisodeControl.default(475.0)
    assert published.freeze_threshold == 475.0 and published.threshold == 475.0
    assert published.freeze_window == 1 and published.restart_episodes == 1
    assert published.span_tolerance == 0.1 and published.unfreeze_threshold is None
    assert published.cut_lost_tries and EpisodeControl(475.0).cut_lost_tries is False
    adaptive = EpisodeControl.default(None)
    assert adaptive.freeze_threshold is None and adaptive.threshold is None


# ---------------------------------------------------------------------------
# Restart
# ---------------------------------------------------------------------------
def test_restart_after_restart_episodes_unfrozen_episodes() -> None:
    control = EpisodeControl(450.0, freeze_window=3, restart_episodes=4)
    assert _one_at_a_time(control, [10.0] * 3) == [[], [], []]
    assert control._unfrozen_in_a_row == 3 and control.n_restarts == 0
    events = control.end_episodes([10.0])
    assert events == [EpisodeEvent("restart", "4 episodes in a row unfrozen")]
    assert control.n_restarts == 1 and control._unfrozen_in_a_row == 0
    assert len(control._returns) == 0  # the new model is judged on its own returns
    assert _one_at_a_time(control, [10.0] * 4) == [[], [], [], ["restart"]]
    assert control.n_restarts == 2


def test_restart_message_of_one_episode() -> None:
    control = EpisodeControl(450.0, freeze_window=1, restart_episodes=1)
    assert control.end_episodes([10.0]) == [EpisodeEvent("restart", "1 episode in a row unfrozen")]


def test_a_frozen_episode_resets_the_restart_count() -> None:
    control = EpisodeControl(450.0, freeze_window=3, unfreeze_threshold=300.0, restart_episodes=5)
    _one_at_a_time(control, [400.0, 500.0])  # 2 unfrozen
    assert control._unfrozen_in_a_row == 2
    assert _one_at_a_time(control, [500.0]) == [["frozen"]]  # mean 466.7: frozen, and that episode counts as frozen
    assert control._unfrozen_in_a_row == 0
    _one_at_a_time(control, [500.0, 500.0, 500.0])
    assert control._unfrozen_in_a_row == 0 and control.frozen
    assert _one_at_a_time(control, [10.0, 10.0]) == [[], ["unfrozen"]]  # means 336.7 (held), 173.3 (thawed)
    assert control._unfrozen_in_a_row == 1  # the thawing episode counts as unfrozen
    # 8 unfrozen episodes in all by the end, but only 5 in a row: the restart comes with the last one.
    assert _one_at_a_time(control, [10.0, 10.0, 10.0, 10.0]) == [[], [], [], ["restart"]]
    assert control.n_restarts == 1


def test_no_restart_while_frozen_and_one_after_the_thaw() -> None:
    control = EpisodeControl(450.0, freeze_window=2, unfreeze_threshold=300.0, restart_episodes=2)
    control.end_episodes([500.0])
    assert _kinds(control.end_episodes([500.0])) == ["frozen"]
    assert _one_at_a_time(control, [400.0] * 5) == [[]] * 5  # frozen: no count, however long
    assert control.n_restarts == 0 and control._unfrozen_in_a_row == 0
    # (400 + 0) / 2 = 200: thawed, the 1st unfrozen episode; then the 2nd: a restart, the window emptied.
    assert _one_at_a_time(control, [0.0, 0.0]) == [["unfrozen"], ["restart"]]
    assert not control.frozen and len(control._returns) == 0 and control.n_restarts == 1


# ---------------------------------------------------------------------------
# Several episodes ending in one call (several envs)
# ---------------------------------------------------------------------------
def test_several_episodes_in_one_call_are_judged_once_on_all_of_them() -> None:
    # One at a time, 20 freezes (window 1); in one call the rule sees the window after both: 10.
    one_by_one = EpisodeControl(15.0, freeze_window=1)
    assert _one_at_a_time(one_by_one, [20.0, 10.0]) == [["frozen"], []]
    together = EpisodeControl(15.0, freeze_window=1)
    assert together.end_episodes([20.0, 10.0]) == [] and not together.frozen
    assert list(together._returns) == [10.0]
    window_2 = EpisodeControl(15.0, freeze_window=2)
    assert _kinds(window_2.end_episodes([20.0, 10.0])) == ["frozen"]  # the mean of both: 15
    # A thaw likewise: judged once, after all of them.
    thaw = EpisodeControl(15.0, freeze_window=1, unfreeze_threshold=5.0)
    thaw.end_episodes([20.0])
    assert thaw.end_episodes([0.0, 20.0]) == [] and thaw.frozen


def test_several_episodes_in_one_call_each_count_towards_a_restart() -> None:
    control = EpisodeControl(1e4, freeze_window=1, restart_episodes=2)
    events = control.end_episodes([1.0, 1.0, 1.0, 1.0, 1.0])
    assert events == [EpisodeEvent("restart", "2 episodes in a row unfrozen")] * 2
    assert control.n_restarts == 2 and control._unfrozen_in_a_row == 1
    every = EpisodeControl(1e4, freeze_window=1, restart_episodes=1)
    assert _kinds(every.end_episodes([1.0, 2.0, 3.0])) == ["restart"] * 3 and every.n_restarts == 3


def test_a_freeze_in_a_call_counts_all_its_episodes_as_frozen() -> None:
    # The rules are judged first, then each episode counts: a call that freezes restarts nothing.
    control = EpisodeControl(15.0, freeze_window=1, restart_episodes=1)
    assert _kinds(control.end_episodes([10.0, 20.0])) == ["frozen"]
    assert control.n_restarts == 0 and control._unfrozen_in_a_row == 0
    # A call that thaws counts all of its episodes as unfrozen, and its events come in order.
    thawing = EpisodeControl(15.0, freeze_window=1, unfreeze_threshold=5.0, restart_episodes=2)
    thawing.end_episodes([20.0])
    assert _kinds(thawing.end_episodes([20.0, 0.0])) == ["unfrozen", "restart"]
    assert thawing.n_restarts == 1


def test_the_spell_takes_every_episode_of_a_frozen_call() -> None:
    # One at a time, -140 thaws at once (n = 1: -140 < -130).
    one_by_one = EpisodeControl(-100.0, freeze_window=1, unfreeze_margin=30.0)
    one_by_one.end_episodes([-50.0])
    assert _kinds(one_by_one.end_episodes([-140.0])) == ["unfrozen"]
    # In one call the spell holds both: mean -120 against -100 - 30 / sqrt(2) = -121.2, held.
    control = EpisodeControl(-100.0, freeze_window=1, unfreeze_margin=30.0)
    control.end_episodes([-50.0])
    assert control.end_episodes([-140.0, -100.0]) == []
    assert control.frozen and control._spell == [-140.0, -100.0]
    # A third: mean -120 against -100 - 30 / sqrt(3) = -117.3, thawed.
    assert _kinds(control.end_episodes([-120.0])) == ["unfrozen"]
    assert not control.frozen and control._spell == []


# ---------------------------------------------------------------------------
# Lost tries
# ---------------------------------------------------------------------------
def _cutting(threshold: float | None = -100.0) -> EpisodeControl:
    return EpisodeControl(threshold, freeze_window=1, span_tolerance=0.1, restart_episodes=1, cut_lost_tries=True)


def test_a_try_below_a_cost_threshold_is_cut_and_counts_as_a_restart() -> None:
    control = _cutting()
    assert control.cut_try(-100.0, -1.0) is None  # at the threshold: not lost yet
    event = control.cut_try(-101.0, -1.0)
    assert event == EpisodeEvent("restart", "the try's return -101.0 fell below the threshold -100.0")
    assert control.n_restarts == 1 and control._unfrozen_in_a_row == 0 and not control.frozen
    assert control._best == -math.inf  # a cut try's return is not a return: the statistics are untouched


@pytest.mark.parametrize(
    ("control", "try_return", "max_reward"),
    [
        (EpisodeControl(-100.0, freeze_window=1, restart_episodes=1), -101.0, -1.0),  # not asked for
        (_cutting(), -101.0, 0.5),  # a reward > 0 was seen: a try may still recover
        (_cutting(10.0), -1.0, -1.0),  # a threshold >= 0 with costs only: every try would be cut at once
        (_cutting(0.0), -1.0, -1.0),
        (_cutting(None), -1e6, -1.0),  # the adaptive threshold before two returns differ: none yet
        (_cutting(), float("nan"), -1.0),
    ],
)
def test_no_cut_unless_every_condition_holds(control: EpisodeControl, try_return: float, max_reward: float) -> None:
    assert control.cut_try(try_return, max_reward) is None and control.n_restarts == 0


def test_no_cut_while_frozen() -> None:
    control = _cutting()
    assert _kinds(control.end_episodes([-80.0])) == ["frozen"]
    assert control.cut_try(-150.0, -1.0) is None and control.n_restarts == 0


def test_no_cut_at_the_adaptive_threshold() -> None:
    control = _cutting(None)
    control.end_episodes([-500.0])
    control.end_episodes([-200.0])  # best -200, span 300: threshold -230, frozen on this one
    assert control.threshold == pytest.approx(-230.0) and control.frozen
    control.end_episodes([-500.0, -500.0])  # the thaw: the frozen spell fell below its bar
    assert not control.frozen
    assert control.cut_try(-1e6, -1.0) is None and control.n_restarts == 3  # the episodes' restarts only


def test_an_endless_try_sets_the_low_end_of_the_span_only() -> None:
    """A try cut for its length (no time limit, costs only) is lost: its return so far widens the span
    from below, never the best, so the first try that ends is measured against it (hand-computed)."""
    control = _cutting(None)
    event = control.cut_endless_try(-500.0, 500)
    assert event == EpisodeEvent("restart", "the try played 500 steps (return -500.0) without an end")
    assert control.n_restarts == 1 and control._worst == -500.0 and control._best == -math.inf
    assert not control.has_span and control.threshold is None  # no try has ended: nothing to keep yet
    # The first try that ends (-20): span 480, threshold -20 - 48 = -68, so it is kept at once.
    assert _kinds(control.end_episodes([-20.0])) == ["frozen"]
    assert control.threshold == pytest.approx(-68.0)
    # A kept model whose next try does not end either has lost too: left, and counted as a restart.
    event = control.cut_endless_try(-30.0, 500)
    assert event.kind == "restart" and not control.frozen and control._spell == [] and control.n_restarts == 2
    assert control._worst == -500.0 and control._best == -20.0  # -30 is neither a new worst nor a best


def test_an_episode_control_pickled_before_cuts_judges_whole_episodes() -> None:
    old = EpisodeControl.__new__(EpisodeControl)
    state = {k: v for k, v in _cutting().__dict__.items() if k != "cut_lost_tries"}
    old.__setstate__(state)
    assert old.cut_lost_tries is False and old.cut_try(-500.0, -1.0) is None


# ---------------------------------------------------------------------------
# A published threshold that no return reaches (unreached_episodes)
# ---------------------------------------------------------------------------
def _unreached(n: int = 3) -> EpisodeControl:
    return EpisodeControl(200.0, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=n)


def test_default_gives_up_a_published_threshold_after_20_returns() -> None:
    assert EpisodeControl.default(200.0).unreached_episodes == 20
    assert EpisodeControl(200.0).unreached_episodes is None


def test_a_threshold_no_return_reaches_gives_way_to_the_adaptive_one() -> None:
    control = _unreached()
    for r in (-300.0, -100.0):
        assert _kinds(control.end_episodes([r])) == ["restart"]
        assert control.give_up_unreached(1.0) is None  # 1 and 2 returns judged: not yet
    control.end_episodes([-250.0])
    event = control.give_up_unreached(1.0)
    assert event == EpisodeEvent("adaptive", "no return of 3 reached the published threshold 200.0")
    assert control.freeze_threshold is None and not control.frozen
    # The returns before the switch are forgotten: the adaptive threshold is measured afresh.
    assert control.threshold is None and not control.has_span and len(control._returns) == 0
    assert control.give_up_unreached(1.0) is None  # once only
    # By hand: 10 (no span yet: no threshold), then 50 >= 50 - 0.1 * (50 - 10) = 46: kept.
    assert _one_at_a_time(control, [10.0, 50.0]) == [["restart"], ["frozen"]]
    assert control.threshold == pytest.approx(46.0)


def test_a_threshold_once_reached_is_kept() -> None:
    control = _unreached()
    _one_at_a_time(control, [-300.0, 250.0, -100.0, -50.0])  # 250 reached it (kept, then thawed)
    assert control.give_up_unreached(1.0) is None and control.freeze_threshold == 200.0


def test_a_task_that_pays_costs_keeps_its_threshold() -> None:
    control = EpisodeControl(-100.0, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=2)
    _one_at_a_time(control, [-500.0] * 5)
    for max_reward in (-1.0, 0.0, -math.inf):  # costs only, or no reward seen: the rule does not act
        assert control.give_up_unreached(max_reward) is None
    assert control.freeze_threshold == -100.0
    assert control.give_up_unreached(0.5) is not None  # a reward > 0 seen: it does


def test_a_threshold_above_zero_on_a_task_that_pays_costs_gives_way_at_the_first_return() -> None:
    """Costs only so far (CartPole with Sutton and Barto's reward: 0 a step, -1 at the fall): every return
    is <= 0, so the published 475 is out of reach at once, not after ``unreached_episodes`` returns."""
    control = EpisodeControl(475.0, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=20)
    assert control.give_up_unreached(-math.inf) is None  # nothing judged yet
    control.end_episodes([-1.0])
    event = control.give_up_unreached(0.0)  # the largest reward seen is 0 (the steps before the fall)
    assert event == EpisodeEvent("adaptive", "the published threshold 475.0 is above any return of rewards <= 0")
    assert control.freeze_threshold is None and not control.has_span  # the first return is forgotten
    # By hand, afresh: -1 (no span), then 0 >= 0 - 0.1 * (0 - -1) = -0.1: kept.
    assert _one_at_a_time(control, [-1.0, 0.0]) == [["restart"], ["frozen"]]
    assert control.threshold == pytest.approx(-0.1)


def test_a_threshold_above_the_best_return_reachable_gives_way_at_the_second_return() -> None:
    """A return ceiling (the algorithm's ``c * time limit``) below the published threshold: out of reach once
    two returns are judged (CartPole-v1's 475 under a 200-step limit). A ceiling at or above it, or none,
    waits for the ``unreached_episodes`` returns as before."""
    for ceiling, gives_way in ((200.0, True), (475.0, False), (500.0, False), (None, False)):
        control = EpisodeControl(475.0, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=20)
        control.return_ceiling = ceiling
        assert control.give_up_unreached(1.0) is None  # nothing judged yet
        control.end_episodes([120.0])
        assert control.give_up_unreached(1.0) is None  # one return: one rate, which any episode has
        control.end_episodes([150.0])
        event = control.give_up_unreached(1.0)
        if gives_way:
            assert event == EpisodeEvent(
                "adaptive", "the published threshold 475.0 is above the best return reachable 200.0"
            )
            assert control.freeze_threshold is None and len(control._returns) == 0
            # Afresh, with the ceiling as a return seen: 150 >= 200 - 0.1 * (200 - 150) = 195 fails, 196 holds.
            assert _one_at_a_time(control, [150.0, 196.0]) == [["restart"], ["frozen"]]
        else:
            assert event is None and control.freeze_threshold == 475.0


def test_a_threshold_given_up_below_a_ceiling_comes_back_when_the_ceiling_proves_wrong() -> None:
    """+1 a step under a 200-step limit reads a ceiling of 200, below a published 250; an episode paid
    otherwise (300: a bonus at the limit) makes the ceiling unknown, and the published threshold comes back.
    A ceiling that stays known, or a switch for another reason, is left as it was."""
    control = EpisodeControl(250.0, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=20)
    control.return_ceiling = 200.0
    control.end_episodes([120.0])
    control.end_episodes([150.0])
    assert control.give_up_unreached(1.0) is not None and control.freeze_threshold is None
    assert control.give_up_unreached(1.0) is None  # the ceiling still known: the adaptive threshold stays
    # 300 breaks the rate (the algorithm then reads no ceiling): kept at the adaptive threshold (the best).
    control.return_ceiling = None
    assert _one_at_a_time(control, [150.0, 300.0]) == [["restart"], ["frozen"]]
    event = control.give_up_unreached(1.0)
    assert event == EpisodeEvent("published", "the published threshold 250.0 again: the episodes show no ceiling")
    assert control.freeze_threshold == 250.0 and control.frozen and control._spell == []
    assert control.give_up_unreached(1.0) is None  # once: 300 reached it, so it is not given up again
    # Judged against 250 from here: a model that earns 300 now and then and 190 else (mean 217.5) is left
    # (by hand: at 12, the first n where the spell mean falls below 250 - max(0.1 * 150 / n ** 0.25,
    # 2 sd / sqrt(n)), span 300 - 150), where the adaptive bar 300 - 2 sd - 0.1 * 150 / sqrt(n) stays below
    # the spell mean and would keep it for good.
    spell = [300.0, 190.0, 190.0, 190.0] * 10
    means, floors = _held_floors(250.0, 150.0, spell)
    adaptive = [300.0 - 2.0 * np.std(spell[:n], ddof=1) - 15.0 / math.sqrt(n) for n in range(2, len(spell) + 1)]
    assert all(bar < mean for bar, mean in zip(adaptive, means[1:]))
    n_thaw = int(np.argmax(means < floors)) + 1
    assert n_thaw == 12
    assert _one_at_a_time(control, spell[:n_thaw]) == [[]] * (n_thaw - 1) + [["unfrozen", "restart"]]
    # A switch at 20 returns that never reached the threshold is not undone by a ceiling that is unknown.
    other = EpisodeControl(475.0, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=2)
    other.end_episodes([10.0])
    other.end_episodes([20.0])
    assert other.give_up_unreached(1.0) is not None and other.freeze_threshold is None
    assert other.give_up_unreached(1.0) is None and other.freeze_threshold is None
    # Pickled before this rule: nothing to restore.
    state = copy.deepcopy(control.__dict__)
    del state["_given_up_for_ceiling"]
    old = EpisodeControl.__new__(EpisodeControl)
    old.__setstate__(state)
    assert old._given_up_for_ceiling is None


def test_a_threshold_of_zero_or_below_on_a_task_that_pays_costs_stays() -> None:
    for threshold in (0.0, -100.0):
        control = EpisodeControl(
            threshold, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=1
        )
        _one_at_a_time(control, [-500.0] * 3)
        assert control.give_up_unreached(0.0) is None and control.freeze_threshold == threshold
    control = EpisodeControl(475.0, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=20)
    control.end_episodes([-1.0])
    assert control.give_up_unreached(-1.0) is not None  # a reward of -1 the largest seen: costs only too


def test_the_search_level_is_counted_afresh_at_the_switch() -> None:
    control = _unreached()
    _one_at_a_time(control, [-1000.0] * 3)
    assert control.give_up_unreached(1.0) is not None
    # After the switch: 0 (no span), 100 (kept at 90); the search level is 50. Counted with the three
    # returns of -1,000 before the switch it would be -580, below the sd bar, and the model would stay.
    assert _one_at_a_time(control, [0.0, 100.0]) == [["restart"], ["frozen"]]
    spell = [100.0, -200.0]
    assert (-3000.0 + 0.0 + 100.0) / 5 < _sd_bar(100.0, -200.0, spell) < np.mean(spell) < 50.0
    assert _one_at_a_time(control, [100.0, -200.0]) == [[], ["unfrozen", "restart"]]


def test_an_adaptive_control_has_no_threshold_to_give_up() -> None:
    control = EpisodeControl(None, freeze_window=1, span_tolerance=0.1, restart_episodes=1, unreached_episodes=1)
    _one_at_a_time(control, [1.0, 2.0, 3.0])
    assert control.give_up_unreached(1.0) is None and control.freeze_threshold is None


def test_an_episode_control_pickled_before_unreached_episodes_keeps_its_threshold() -> None:
    old = EpisodeControl.__new__(EpisodeControl)
    state = {k: v for k, v in _unreached(1).__dict__.items() if k not in ("unreached_episodes", "_judged")}
    old.__setstate__(state)
    _one_at_a_time(old, [-300.0, -200.0])
    assert old.unreached_episodes is None and old.give_up_unreached(1.0) is None and old.freeze_threshold == 200.0


def test_an_episode_control_pickled_before_the_search_level_counts_it_from_the_load() -> None:
    saved = _adaptive()
    _one_at_a_time(saved, [0.0, 100.0])  # kept at 90, the level 50 not pickled
    state = {k: copy.deepcopy(v) for k, v in saved.__dict__.items() if k not in ("_search_sum", "_search_n")}
    old = EpisodeControl.__new__(EpisodeControl)
    old.__setstate__(state)
    # No unkept return counted since the load: the bar is the sd bar (about -346), and the spell's mean
    # of -50 keeps the model, where the control that counted the level (50) leaves it.
    spell = [100.0, -200.0]
    assert _sd_bar(100.0, -200.0, spell) < np.mean(spell) < 50.0
    assert _one_at_a_time(old, spell) == [[], []] and old.frozen
    assert _one_at_a_time(saved, spell) == [[], ["unfrozen", "restart"]]


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"freeze_threshold": float("nan")}, "freeze_threshold=nan"),
        ({"freeze_threshold": float("inf")}, "freeze_threshold=inf"),
        ({"freeze_threshold": "high"}, "freeze_threshold='high'"),
        # The adaptive threshold needs span_tolerance (else a model frozen on its first return never thaws).
        ({"freeze_threshold": None}, "span_tolerance=None"),
        ({"freeze_threshold": None, "span_tolerance": 0.1, "unfreeze_threshold": 100.0}, "unfreeze_threshold=100.0"),
        ({"span_tolerance": -0.1}, "span_tolerance=-0.1"),
        ({"span_tolerance": 1.5}, "span_tolerance=1.5"),
        ({"span_tolerance": float("nan")}, "span_tolerance=nan"),
        ({"span_tolerance": "tight"}, "span_tolerance='tight'"),
        ({"freeze_threshold": True}, "freeze_threshold=True"),
        ({"freeze_window": 0}, "freeze_window=0"),
        ({"freeze_window": -3}, "freeze_window=-3"),
        ({"freeze_window": 2.5}, "freeze_window=2.5"),
        ({"freeze_window": 3.0}, "freeze_window=3.0"),
        ({"freeze_window": True}, "freeze_window=True"),
        ({"unfreeze_threshold": 450.0}, "unfreeze_threshold=450.0"),  # not below the freeze threshold
        ({"unfreeze_threshold": 500.0}, "unfreeze_threshold=500.0"),
        ({"unfreeze_threshold": float("nan")}, "unfreeze_threshold=nan"),
        ({"unfreeze_threshold": float("-inf")}, "unfreeze_threshold=-inf"),
        ({"unfreeze_threshold": "low"}, "unfreeze_threshold='low'"),
        ({"unfreeze_margin": -1.0}, "unfreeze_margin=-1.0"),
        ({"unfreeze_margin": float("inf")}, "unfreeze_margin=inf"),
        ({"unfreeze_margin": float("nan")}, "unfreeze_margin=nan"),
        ({"unfreeze_margin": "wide"}, "unfreeze_margin='wide'"),
        ({"restart_episodes": 0}, "restart_episodes=0"),
        ({"restart_episodes": 2.5}, "restart_episodes=2.5"),
        ({"restart_episodes": True}, "restart_episodes=True"),
        ({"restart_learns_episode": "no"}, "restart_learns_episode='no'"),
        ({"restart_learns_episode": 0}, "restart_learns_episode=0"),
        ({"restart_learns_episode": None}, "restart_learns_episode=None"),
        ({"cut_lost_tries": "yes"}, "cut_lost_tries='yes'"),
        ({"cut_lost_tries": 1, "restart_episodes": 1}, "cut_lost_tries=1"),
        # A lost try ends its model, so a model cannot also be given several episodes.
        ({"cut_lost_tries": True}, "cut_lost_tries=True"),
        ({"cut_lost_tries": True, "restart_episodes": 3}, "cut_lost_tries=True"),
        ({"unreached_episodes": 0, "span_tolerance": 0.1}, "unreached_episodes=0"),
        ({"unreached_episodes": 2.5, "span_tolerance": 0.1}, "unreached_episodes=2.5"),
        ({"unreached_episodes": True, "span_tolerance": 0.1}, "unreached_episodes=True"),
        # The adaptive threshold it switches to needs span_tolerance.
        ({"unreached_episodes": 20}, "unreached_episodes=20"),
    ],
)
def test_bad_arguments_name_themselves(kwargs: dict[str, Any], name: str) -> None:
    arguments = {"freeze_threshold": 450.0, **kwargs}
    with pytest.raises(ValueError, match=f"^invalid EpisodeControl argument {re.escape(name)}$"):
        EpisodeControl(**arguments)


def test_good_arguments_are_accepted() -> None:
    control = EpisodeControl(
        np.float32(-100.0),
        freeze_window=5,
        unfreeze_threshold=-300,
        unfreeze_margin=0,
        restart_episodes=np.int32(1),
        restart_learns_episode=np.bool_(False),
    )
    assert control.freeze_threshold == -100.0 and type(control.freeze_threshold) is float
    assert control._returns.maxlen == 5
    assert _kinds(control.end_episodes([-500.0])) == ["restart"]  # a numpy restart_episodes counts as well


def test_a_numpy_integer_freeze_window_is_accepted() -> None:
    control = EpisodeControl(450.0, freeze_window=np.int64(3))
    assert control._returns.maxlen == 3
    assert _kinds(control.end_episodes([500.0, 500.0, 500.0])) == ["frozen"]


# ---------------------------------------------------------------------------
# RandomPrior
# ---------------------------------------------------------------------------
def test_prior_draws_from_numpys_global_generator() -> None:
    np.random.seed(0)
    w = RandomPrior(2.5).draw(3, 6)
    np.random.seed(0)
    np.testing.assert_array_equal(w, np.random.standard_normal((3, 6)) * 2.5)
    assert w.shape == (3, 6) and np.all(w != 0)
    assert not np.array_equal(RandomPrior(2.5).draw(3, 6), RandomPrior(2.5).draw(3, 6))  # a new draw each time


def test_antithetic_prior_draws_each_fresh_draw_then_its_negation() -> None:
    np.random.seed(3)
    prior = RandomPrior(2.0)
    draws = [prior.draw(2, 4) for _ in range(5)]
    np.random.seed(3)
    fresh = [np.random.standard_normal((2, 4)) * 2.0 for _ in range(3)]  # only the fresh draws use the generator
    for got, want in zip(draws, [fresh[0], -fresh[0], fresh[1], -fresh[1], fresh[2]]):
        np.testing.assert_array_equal(got, want)


def test_prior_without_antithetic_draws_fresh_every_time() -> None:
    np.random.seed(3)
    prior = RandomPrior(2.0, antithetic=False)
    draws = [prior.draw(2, 4) for _ in range(3)]
    np.random.seed(3)
    for got in draws:
        np.testing.assert_array_equal(got, np.random.standard_normal((2, 4)) * 2.0)


def test_antithetic_prior_negates_only_the_read_columns() -> None:
    prior = RandomPrior(3.0, features=[1])
    first, second = prior.draw(3, 4), prior.draw(3, 4)
    np.testing.assert_array_equal(second, -first)
    np.testing.assert_array_equal(second[:, [0, 2, 3]], 0.0)
    assert np.all(second[:, 1] != 0)


def test_a_prior_pickled_before_antithetic_draws_keeps_drawing_blind() -> None:
    old = RandomPrior.__new__(RandomPrior)
    old.__setstate__({"scale": 2.0, "features": None})  # the attributes of the older version
    assert old.antithetic is False
    np.random.seed(3)
    draws = [old.draw(2, 4) for _ in range(2)]
    np.random.seed(3)
    for got in draws:
        np.testing.assert_array_equal(got, np.random.standard_normal((2, 4)) * 2.0)


def test_a_prior_pickled_before_flat_episodes_reads_the_raw_map_and_keeps_its_pending_twin() -> None:
    old = RandomPrior.__new__(RandomPrior)
    pending = np.arange(8.0).reshape(2, 4)
    old.__setstate__({"scale": 2.0, "features": None, "antithetic": True, "_pending": pending})
    np.testing.assert_array_equal(old.draw(2, 4, _SCALING), pending)  # the saved twin, on the raw map
    assert old.centre is None and old.flat_episodes is None
    old.episodes_ended(50, span=False)  # no flat_episodes: never flips
    old.draw(2, 4, _SCALING)
    assert old.centre is None


_SCALING = (np.array([1.0, -2.0, 0.0, 0.5]), np.array([0.5, 4.0, 1.0, 0.25]))  # centre, half per dim


def _fresh_draw(seed: int, scale: float = 2.0, shape: tuple[int, int] = (2, 4)) -> np.ndarray:
    np.random.seed(seed)
    return np.random.standard_normal(shape) * scale


def test_the_map_flips_after_flat_episodes_and_the_antithetic_twin_keeps_its_map() -> None:
    prior = RandomPrior(2.0, flat_episodes=3)
    np.random.seed(5)
    raw = prior.draw(2, 4, _SCALING)
    assert prior.centre is None
    np.testing.assert_array_equal(raw, _fresh_draw(5))
    prior.episodes_ended(2, span=False)  # two flat episodes: not yet
    prior.draw(2, 4, _SCALING)  # the twin -W, raw
    assert prior.centre is None
    prior.episodes_ended(1, span=False)  # the third: the map flips for the next fresh draw
    np.random.seed(6)
    scaled = prior.draw(2, 4, _SCALING)
    np.testing.assert_array_equal(scaled, _fresh_draw(6) / _SCALING[1])  # W / half, per column
    np.testing.assert_array_equal(prior.centre, _SCALING[0])
    prior.episodes_ended(3, span=False)  # flips back to raw, but the pending twin stays on its own map
    np.testing.assert_array_equal(prior.draw(2, 4, _SCALING), -scaled)
    np.testing.assert_array_equal(prior.centre, _SCALING[0])
    prior.draw(2, 4, _SCALING)
    assert prior.centre is None  # the next fresh draw reads the raw map again


def test_two_returns_that_differ_settle_the_map_in_use() -> None:
    prior = RandomPrior(1.0, flat_episodes=2)
    prior.episodes_ended(2, span=False)  # flipped to scaled
    prior.episodes_ended(1, span=True)  # a signal: scaled for good
    prior.episodes_ended(40, span=False)
    prior.draw(2, 4, _SCALING)
    np.testing.assert_array_equal(prior.centre, _SCALING[0])


def test_a_kept_whole_try_settles_its_map_and_a_kept_mid_episode_try_does_not() -> None:
    prior = RandomPrior(1.0, flat_episodes=2)
    prior.episodes_ended(2, span=False)
    prior.draw(2, 4, _SCALING)  # a scaled model ...
    prior.kept(whole_try=False)  # ... kept on a try that began mid-episode: no settling
    prior.episodes_ended(2, span=False)  # so the map still flips (to raw)
    prior.draw(2, 4, _SCALING)
    prior.draw(2, 4, _SCALING)
    assert prior.centre is None
    prior.episodes_ended(1, span=True)  # the signal settles the first kept model's map, not the present one
    prior.draw(2, 4, _SCALING)  # the raw draw's twin
    assert prior.centre is None
    prior.draw(2, 4, _SCALING)
    np.testing.assert_array_equal(prior.centre, _SCALING[0])

    whole = RandomPrior(1.0, flat_episodes=2)
    whole.draw(2, 4, _SCALING)  # a raw model, kept on a whole try: raw for good
    whole.kept(whole_try=True)
    whole.episodes_ended(10, span=False)
    whole.draw(2, 4, _SCALING)
    whole.draw(2, 4, _SCALING)
    assert whole.centre is None


def test_without_scaling_every_draw_reads_the_raw_map() -> None:
    prior = RandomPrior(2.0, flat_episodes=1)
    prior.episodes_ended(1, span=False)
    np.random.seed(5)
    np.testing.assert_array_equal(prior.draw(2, 4), _fresh_draw(5))
    assert prior.centre is None


@pytest.mark.parametrize("features", [[1, 4], (4, 1), [5], [0, 1, 2, 3, 4, 5]])
def test_prior_features_zero_the_unread_columns_and_keep_the_full_draws(features: Any) -> None:
    np.random.seed(7)
    full = RandomPrior(3.0).draw(2, 6)
    np.random.seed(7)
    part = RandomPrior(3.0, features=features).draw(2, 6)
    read = sorted(features)
    unread = [j for j in range(6) if j not in read]
    np.testing.assert_array_equal(part[:, read], full[:, read])
    np.testing.assert_array_equal(part[:, unread], 0.0)
    assert np.all(part[:, read] != 0)


def test_prior_keeps_its_arguments() -> None:
    prior = RandomPrior(np.float64(10), features=[4, np.int64(5)])
    assert prior.scale == 10.0 and type(prior.scale) is float
    assert prior.features == (4, 5) and isinstance(prior.features, tuple)
    assert RandomPrior(1.0).features is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scale": 0.0}, r"scale=0.0: a finite number > 0"),
        ({"scale": -1.0}, r"scale=-1.0"),
        ({"scale": float("nan")}, r"scale=nan"),
        ({"scale": float("inf")}, r"scale=inf"),
        ({"scale": "big"}, r"scale='big'"),
        ({"scale": True}, r"scale=True"),
        ({"scale": None}, r"scale=None"),
        ({"scale": 1.0, "features": []}, r"features=\[\]: distinct indices >= 0"),
        ({"scale": 1.0, "features": [1, 1]}, r"features=\[1, 1\]"),
        ({"scale": 1.0, "features": [-1]}, r"features=\[-1\]"),
        ({"scale": 1.0, "features": [0.5]}, r"features=\[0.5\]"),
        ({"scale": 1.0, "features": [1.0]}, r"features=\[1.0\]"),
        ({"scale": 1.0, "features": [True]}, r"features=\[True\]"),
        ({"scale": 1.0, "features": ["a"]}, r"features=\['a'\]"),
        ({"scale": 1.0, "antithetic": 1}, r"antithetic=1: True or False"),
        ({"scale": 1.0, "antithetic": "yes"}, r"antithetic='yes'"),
        ({"scale": 1.0, "flat_episodes": 0}, r"flat_episodes=0: an integer >= 1 or None"),
        ({"scale": 1.0, "flat_episodes": 2.5}, r"flat_episodes=2.5"),
        ({"scale": 1.0, "flat_episodes": True}, r"flat_episodes=True"),
    ],
)
def test_prior_bad_arguments_name_themselves(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match="^invalid RandomPrior argument " + match):
        RandomPrior(**kwargs)


def test_prior_features_past_the_state_are_refused() -> None:
    prior = RandomPrior(1.0, features=[2, 4])
    prior.check_state_dim(5)  # index 4 is the last of 5 dims
    with pytest.raises(
        ValueError,
        match=r"^invalid RandomPrior argument features=\[2, 4\]: the observation has 4 dims \(indices 0 to 3\)$",
    ):
        prior.check_state_dim(4)
    RandomPrior(1.0).check_state_dim(1)  # no features: every state is fine


# ---------------------------------------------------------------------------
# as_episode_control, as_prior
# ---------------------------------------------------------------------------
def test_as_episode_control_takes_a_dict_an_object_or_none() -> None:
    assert as_episode_control(None) is None
    control = EpisodeControl(1.0)
    assert as_episode_control(control) is control
    built = as_episode_control({"freeze_threshold": 475.0, "freeze_window": 1, "restart_episodes": 1})
    assert isinstance(built, EpisodeControl)
    assert built.freeze_threshold == 475.0 and built.freeze_window == 1 and built.restart_episodes == 1
    with pytest.raises(ValueError, match="invalid EpisodeControl argument freeze_window=0"):
        as_episode_control({"freeze_threshold": 475.0, "freeze_window": 0})  # the argument's own error


def test_as_prior_takes_a_dict_an_object_or_none() -> None:
    assert as_prior(None) is None
    prior = RandomPrior(1.0)
    assert as_prior(prior) is prior
    built = as_prior({"scale": 30.0, "features": [4]})
    assert isinstance(built, RandomPrior) and built.scale == 30.0 and built.features == (4,)
    with pytest.raises(ValueError, match="invalid RandomPrior argument scale=-1"):
        as_prior({"scale": -1})


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ({"freeze_threshold": 1.0, "window": 3}, r"^invalid QIGMN episode_control=\{'freeze_threshold': 1.0, 'window'"),
        ({"freeze_window": 3}, r"^invalid QIGMN episode_control=\{'freeze_window': 3\}: .*'freeze_threshold'"),
        ({}, r"^invalid QIGMN episode_control=\{\}: .*'freeze_threshold'"),
    ],
)
def test_as_episode_control_refuses_a_dict_of_unknown_or_missing_keys(value: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        as_episode_control(value)


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ({"scale": 1.0, "feature": [0]}, r"^invalid QIGMN prior=\{'scale': 1.0, 'feature': \[0\]\}: .*'feature'"),
        ({"features": [0]}, r"^invalid QIGMN prior=\{'features': \[0\]\}: .*'scale'"),
    ],
)
def test_as_prior_refuses_a_dict_of_unknown_or_missing_keys(value: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        as_prior(value)


@pytest.mark.parametrize("value", [475.0, "freeze", [475.0], (475.0,), True, RandomPrior(1.0)])
def test_as_episode_control_refuses_other_types(value: Any) -> None:
    with pytest.raises(TypeError, match="^QIGMN episode_control must be a dict of EpisodeControl arguments or an? "):
        as_episode_control(value)


@pytest.mark.parametrize("value", [10.0, "big", [10.0], False, EpisodeControl(1.0)])
def test_as_prior_refuses_other_types(value: Any) -> None:
    with pytest.raises(TypeError, match="^QIGMN prior must be a dict of RandomPrior arguments or a RandomPrior, got"):
        as_prior(value)
