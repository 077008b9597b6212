"""Research prototype (tuning.md, "Several envs: one model per env"): on a task that pays rewards > 0
with several envs, each env plays its own model, so the search tries ``n_envs`` models at once.

The defaults search one model at a time: with several envs a restart at one env's episode end hands
the new model every env, and the other envs' episodes under way are spent (neither judged nor learned),
so CartPole-v1 with 4 envs needs about five times the episodes of one env to find a model that holds.
Here each env has a slot: a model (estimator and prior draw) that plays that env's episodes whole. An
episode that ends unfrozen is judged as the defaults judge it; missed, only that env's slot gets a new
model, which learns the ended episode as the defaults' new model does. A slot's model that is kept
(frozen) is taken by every slot; the other envs' episodes under way are then neither judged nor learned
(as the defaults' rule for episodes under way at a restart). When the kept model is left, every slot gets
a new model, and the other envs' episodes under way are again neither judged nor learned (without this a
model just left was kept again by a whole episode that began while it was frozen). One env, or a task that
pays costs: the defaults' code runs.

Prototype only: ``predict`` outside training acts with the model attached last, and ``save`` keeps that
one (the kept model once frozen, since every slot holds it then).

    python docs/research/several_envs.py --model-class population.PopulationQIGMN --env CartPole-v1 \\
        --n-envs 4 --seeds 2704-2715
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.noise import ActionNoise

from sb3_qigmn import QIGMN
from sb3_qigmn.buffers import StackContents

Slot = tuple[Any, "np.ndarray | None", "np.ndarray | None"]  # (estimator, prior weights, prior centre)


class PopulationQIGMN(QIGMN):
    """QIGMN with one model per env on tasks that pay rewards > 0 (a prototype)."""

    _slots: list[Slot] | None = None

    def _in_population(self) -> bool:
        return self.n_envs > 1 and self._cuts_tries() and self._max_reward > 0.0

    def _attached(self) -> Slot:
        return (self.policy.igmn, self.policy.prior_weights, self.policy.prior_centre)

    def _use(self, i: int) -> None:
        assert self._slots is not None
        self.policy.igmn, self.policy.prior_weights, self.policy.prior_centre = self._slots[i]

    def _ensure_slots(self) -> None:
        """Every env starts in the model attached now (the population begins mid-run)."""
        if self._slots is None:
            self._slots = [self._attached()] * self.n_envs

    def _new_slot_model(self, i: int) -> None:
        """A new model (estimator and prior draw) in env ``i``'s slot."""
        assert self._slots is not None
        self._new_model()
        self._slots[i] = self._attached()

    def _others(self, i: int) -> list[int]:
        return [j for j in range(self.n_envs) if j != i]

    def _renew_others(self, i: int) -> None:
        """Every env but ``i`` gets a new model; their episodes under way are neither judged nor learned."""
        for j in self._others(i):
            self._new_slot_model(j)
            self._hand_over(j)

    def _hand_over(self, j: int) -> None:
        """Env ``j``'s try under way changes model: not judged, and its stack not learned."""
        self._mixed_try[j] = True
        self._stale_stacks[j] = True

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        if self._slots is None:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        states = self.policy.obs_to_states(self._last_obs)
        q = np.empty((len(states), self.policy.n_actions))
        for i in range(len(states)):
            self._use(i)
            q[i] = self.policy._q_values(states[i : i + 1])[0]
        actions = self._explore(self._greedy_actions(q))
        return actions, actions

    def _learn_stack(self, env_idx: int, stack: StackContents) -> None:
        if self._slots is not None:
            self._use(env_idx)  # the env's own model learns its episode (in place)
        super()._learn_stack(env_idx, stack)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        if not self._in_population() or self.episode_control is None:
            super()._update_info_buffer(infos, dones)
            return
        super(QIGMN, self)._update_info_buffer(infos, dones)  # SB3's episode-info buffer only
        self._ensure_slots()
        for i, info in enumerate(infos):
            if info.get("episode") is not None:
                self._end_episode(infos, i)

    def _end_episode(self, infos: list[dict[str, Any]], i: int) -> None:
        """Judge env ``i``'s ended episode and act on it for that env's slot (or every slot, if kept)."""
        assert self._slots is not None and self.episode_control is not None
        self._observe_return_ceiling(infos, [i])
        whole_try = not bool(self._mixed_try[i])
        self._set_ending([i])
        for event in self.episode_control.end_episodes(self._try_returns(infos, [i])):
            if event.kind == "frozen":
                if self.prior is not None:
                    self.prior.kept(whole_try)
                self.exploration_rate = 0.0
                self._slots = [self._slots[i]] * self.n_envs
                for j in self._others(i):
                    self._hand_over(j)  # episodes under way by other models: neither judged nor learned
            elif event.kind == "unfrozen":
                # The kept model was left: the other slots hold it too, and their episodes under way
                # would judge it again (and keep it on a whole try that began while it was frozen).
                # Each gets a new model there, as the defaults' restart hands every env a new model.
                self._renew_others(i)
            elif event.kind == "restart":
                self._new_slot_model(i)
            if self.verbose >= 2:
                print(f"QIGMN: {event.kind} at step {self.num_timesteps}, env {i} ({event.reason})")
        if self.prior is not None:
            self.prior.episodes_ended(1, self.episode_control.has_span)


class LeaderQIGMN(PopulationQIGMN):
    """One model per env, until one env's model has earned more in its try so far than any try that
    missed the threshold: then every env plays that model (the leader) until its try ends. Kept, it stays
    every env's model; missed, every env gets a new model again. Why: with one model per env, the others'
    short failed episodes pile up while a promising model plays its long one (tuning.md, "Several envs:
    one model per env"); here the others play the promising model meanwhile, as the defaults do.
    Rejected (4 envs, seeds 2704-2715: first-100 286.0 against the defaults' 332.0).

        python docs/research/several_envs.py --model-class population.LeaderQIGMN --env CartPole-v1 \\
            --n-envs 4 --seeds 2704-2715
    """

    _leader: int | None = None
    _best_missed = -np.inf  # the best return of the tries judged and missed so far
    _own_return: np.ndarray | None = None  # each env's return so far under its present model

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:  # type: ignore[no-untyped-def]
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if self._slots is None:
            return
        if self._own_return is None:
            self._own_return = np.zeros(self.n_envs)
        self._own_return += np.asarray(reward, dtype=float).reshape(-1)
        self._own_return[np.asarray(dones, dtype=bool).reshape(-1)] = 0.0

    def _on_step(self) -> None:
        if (
            self._slots is not None
            and self._own_return is not None
            and self._leader is None
            and not self.frozen_
            and np.isfinite(self._best_missed)
        ):
            cand = int(np.argmax(self._own_return))
            if self._own_return[cand] > self._best_missed:
                self._leader = cand
                for j in self._others(cand):
                    self._slots[j] = self._slots[cand]
                    self._hand_over(j)
                    self._own_return[j] = 0.0
        super()._on_step()

    def _end_episode(self, infos: list[dict[str, Any]], i: int) -> None:
        assert self._slots is not None and self.episode_control is not None
        judged = not bool(self._mixed_try[i])
        ret = float(infos[i]["episode"]["r"])
        restarts = self.episode_control.n_restarts
        super()._end_episode(infos, i)
        missed = self.episode_control.n_restarts > restarts
        if judged and missed:
            self._best_missed = max(self._best_missed, ret)
        if self._own_return is not None and missed:
            self._own_return[i] = 0.0
        if i == self._leader:
            self._leader = None
            if missed:  # the others play the leader: each gets a new model, as at the defaults' restart
                self._renew_others(i)
                if self._own_return is not None:
                    self._own_return[self._others(i)] = 0.0


class CostPopulationQIGMN(PopulationQIGMN):
    """One model per env on a task that pays costs too (with a published threshold and a time limit).

    Each env's model is cut on its own try (its own part of the episode below the threshold) and judged on
    it, so a model is kept on one try, as with one env, not on the best of ``n_envs`` tries begun at once
    (tuning.md, "Several envs on a task that pays costs"). A kept model is taken by every env, whose tries
    under way become its own (judged on their own part); when it is left, every env gets a new model.
    Tasks that pay rewards > 0: :class:`PopulationQIGMN`. Not adopted (Acrobot-v1, 4 envs, seeds 2740-2751:
    first-100 -170.3 against the defaults' -161.5, last-100 -101.8 against -115.1, 8/12 solved in both).

        python docs/research/several_envs.py --model-class population.CostPopulationQIGMN --env Acrobot-v1 \\
            --n-envs 4 --seeds 2740-2751
    """

    def _cost_population(self) -> bool:
        control = self.episode_control
        return (
            self.n_envs > 1
            and self._cuts_tries()
            and self._max_reward <= 0.0
            and self._time_limit is not None
            and control.freeze_threshold is not None  # type: ignore[union-attr]
            and control.freeze_threshold < 0.0  # type: ignore[union-attr]
        )

    def _in_population(self) -> bool:
        return super()._in_population() or self._cost_population()

    def _begin_try(self, j: int) -> None:
        """Env ``j``'s try under way now belongs to the model in its slot (judged on its own part)."""
        self._try_start[j] = self._episode_return[j]
        self._mid_try[j] = self._episode_steps[j] > 0
        self._try_steps[j] = 0

    def _cut_tries(self) -> None:
        if not self._cost_population():
            super()._cut_tries()
            return
        self._ensure_slots()
        control = self.episode_control
        assert control is not None and self._slots is not None
        if control.frozen:
            return
        own = self._episode_return - self._try_start
        for i in np.flatnonzero(own < control.freeze_threshold):  # type: ignore[operator]
            event = control.cut_try(float(own[i]), self._max_reward)
            if event is None:
                continue
            self._new_slot_model(int(i))
            self._begin_try(int(i))
            if self.verbose >= 2:
                print(f"QIGMN: restart at step {self.num_timesteps}, env {i} ({event.reason})")

    def _end_episode(self, infos: list[dict[str, Any]], i: int) -> None:
        if not self._cost_population():
            super()._end_episode(infos, i)
            return
        assert self._slots is not None and self.episode_control is not None
        self._observe_return_ceiling(infos, [i])
        whole_try = not bool(self._mid_try[i])
        self._set_ending([i])
        others = self._others(i)
        for event in self.episode_control.end_episodes(self._try_returns(infos, [i])):
            if event.kind == "frozen":
                if self.prior is not None:
                    self.prior.kept(whole_try)
                self.exploration_rate = 0.0
                self._slots = [self._slots[i]] * self.n_envs
                for j in others:
                    self._begin_try(j)
                    self._stale_stacks[j] = True  # other models' steps, as at the defaults' restart
            elif event.kind == "unfrozen":
                for j in others:
                    self._new_slot_model(j)
                    self._begin_try(j)
                    self._stale_stacks[j] = True
            elif event.kind == "restart":
                self._new_slot_model(i)
            if self.verbose >= 2:
                print(f"QIGMN: {event.kind} at step {self.num_timesteps}, env {i} ({event.reason})")
        if self.prior is not None:
            self.prior.episodes_ended(1, self.episode_control.has_span)
