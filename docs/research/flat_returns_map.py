"""Experiment (adopted, see below): the prior's map changes only while the tries tell models nothing apart.

The three map variants before this one (``mixed_prior_map.py``, ``bandit_prior_map.py``) gave the state
scaled by its bounds a share of the tries on every task: it bought MountainCar solves and cost Acrobot's
first-100 return every time. Here the signal is the one the episode control already reads: the span of
the judged returns. While no two judged tries have returned differently (on MountainCar and Acrobot,
every lost try is cut at the same return and none is judged; on CartPole and LunarLander the second
episode already differs), the draws say nothing about which prior is better, so after every
``flat_episodes`` training episodes with no signal the map flips (raw, then scaled, then raw ...). The
first signal settles it (the class docstring has the rule; two simpler rules tried first are in
tuning.md, "Flat returns"). A task whose returns differ from the second episode
on is run exactly as the defaults run it.

Adopted: the product's ``RandomPrior(flat_episodes=10)`` (the default prior since 2026-12-20) implements
this class's rule, and reran its tuning rows identically (seeds 2274-2289, MountainCar strong engine and
Acrobot heavy link). This file stays as the record of the runs (docs/research/tuning.md, "Flat returns");
they were made before the held thaw was adopted (commit eae3590 reproduces them).

    PYTHONPATH=docs/research python benchmarks/sweep.py --model-class flat_returns_map.FlatReturnsMapQIGMN \\
        --env sb3_qigmn_tune/MountainCarStrongEngine-v0 --seeds 2274-2289 --max-episodes 300 --workers 2 --full '{}'
"""

from __future__ import annotations

from typing import Any

from mixed_prior_map import MixedMapQIGMN


class FlatReturnsMapQIGMN(MixedMapQIGMN):
    """:class:`MixedMapQIGMN` whose map flips every ``flat_episodes`` episodes until the search's first signal.

    The signal: the first whole try that the episode control keeps (its model's map is kept), or the
    first two judged returns that differ (the episode control's span; the map of the first kept model
    is kept, or the map then in use if none was). A try that began mid-episode inherits the state its
    predecessor left (a MountainCar car already swinging), so a kept mid-episode try alone does not
    settle the map.
    """

    flat_episodes = 10

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._map_scaled = False
        self._flat = 0  # training episodes ended before the first signal
        self._settled = False
        self._first_kept: bool | None = None  # the map of the first kept model
        self._mid_now = False  # the model under way began its try mid-episode
        super().__init__(*args, **kwargs)

    def _pair_scaled(self, pair: int) -> bool:
        return self._map_scaled

    def _settle(self, scaled: bool) -> None:
        self._settled, self._map_scaled = True, scaled

    def _on_event(self, event: Any) -> None:
        if event.kind == "frozen" and not self._settled:
            if self._first_kept is None:
                self._first_kept = self._scaled  # the kept model's map, before a restart replaces it
            if not self._mid_now:
                self._settle(self._scaled)
        super()._on_event(event)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: Any = None) -> None:
        ended = sum(info.get("episode") is not None for info in infos)
        self._mid_now = bool(ended) and bool(getattr(self, "_mid_try", [False])[0])
        scaled_before = self._scaled
        super()._update_info_buffer(infos, dones)
        self._mid_now = False
        control = self.episode_control
        if self._settled or control is None:
            return
        if control._best > control._worst:
            self._settle(scaled_before if self._first_kept is None else self._first_kept)
            return
        for _ in range(ended):
            self._flat += 1
            if self._flat % self.flat_episodes == 0:
                self._map_scaled = not self._map_scaled
