"""A randomized prior function for Q-IGMN, tried on tuning seeds and not adopted (docs/tuning.md).

A QIGMN subclass for ``benchmarks/sweep.py --model-class prior_levers.PriorQIGMN``, kept so that the
figures in docs/tuning.md can be reproduced. The package's ``QIGMN(prior_scale=...)`` is this subclass
with ``prior_norm="none"``, ``prior_mode="residual"`` and no anneal (the same draws, bit for bit); the
other variants here were not adopted.

The lever (Osband et al. 2018, "Randomized prior functions for deep reinforcement learning"): the
Q-values the agent acts on and bootstraps from are

    Q(s, a) = Q_igmn(s, a) + c * p(s, a),    p(s, a) = W_a . z(s),    W ~ N(0, prior_scale**2 I)

with ``W`` (n_actions, state_dim) drawn once at setup and again at every restart (``restart_episodes``),
and ``c`` 1, or annealed linearly to 0 over the first ``prior_fraction`` of training. ``z(s)`` is the
raw observation (``prior_norm="none"``) or ``(s - centre) / range`` over the space's ranges
(``"range"``). The IGMN learns the residual, ``target - c * p(s, a)`` (``prior_mode="residual"``),
or the plain target with the prior used only to act (``"behavior"``). Why: a fresh IGMN recalls the
same Q for every action, so its greedy policy repeats one action; with the prior, each new model
starts as a random linear policy, and on Acrobot about a quarter of those reach the goal.

    python benchmarks/sweep.py --env Acrobot-v1 --seeds 803-812 --max-episodes 300 --workers 2 \\
        --model-class prior_levers.PriorQIGMN "<the zoo entry as JSON, with {\"prior_scale\": 30, ...}>"
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from sb3_qigmn import QIGMN
from sb3_qigmn.buffers import StackContents


class PriorQIGMN(QIGMN):
    """QIGMN acting on (and learning around) a random linear prior; ``prior_scale=0`` is QIGMN."""

    def __init__(
        self,
        *args: Any,
        prior_scale: float = 0.0,
        prior_norm: Literal["none", "range"] = "range",
        prior_mode: Literal["residual", "behavior"] = "residual",
        prior_fraction: float | None = None,
        **kwargs: Any,
    ) -> None:
        if not (math.isfinite(prior_scale) and prior_scale >= 0.0):
            raise ValueError(f"prior_scale must be a finite number >= 0, got {prior_scale!r}")
        if prior_norm not in ("none", "range") or prior_mode not in ("residual", "behavior"):
            raise ValueError(f"unknown prior_norm {prior_norm!r} or prior_mode {prior_mode!r}")
        if prior_fraction is not None and not 0.0 < prior_fraction <= 1.0:
            raise ValueError(f"prior_fraction must be in (0, 1] or None, got {prior_fraction!r}")
        # Its own attribute, not ``prior_scale``: QIGMN.__init__ sets ``self.prior_scale`` from its own
        # (default 0) argument, which zeroed this lever's W from the day the package gained the prior
        # (2799e8c) until it was caught (docs/tuning.md, MountainCar). QIGMN's prior stays off here.
        self.lever_prior_scale = prior_scale
        self.prior_norm = prior_norm
        self.prior_mode = prior_mode
        self.prior_fraction = prior_fraction
        super().__init__(*args, **kwargs)

    def _draw_prior(self) -> None:
        """New ``W`` (n_actions, state_dim) and the affine map ``z(s) = (s - centre) / scale``.

        QIGMN calls this at setup and at every restart; returning None keeps QIGMN's own prior off.
        """
        state_dim = self.policy.state_dim
        self._prior_w = np.random.standard_normal((self.policy.n_actions, state_dim)) * self.lever_prior_scale
        if self.prior_norm == "range":
            low = self.observation_space.low.astype(np.float64).reshape(-1)
            high = self.observation_space.high.astype(np.float64).reshape(-1)
            bounded = np.isfinite(low) & np.isfinite(high) & (np.abs(low) < 1e30) & (np.abs(high) < 1e30)
            self._prior_centre = np.where(bounded, (low + high) / 2, 0.0)
            self._prior_range = self._observation_ranges()
        else:
            self._prior_centre = np.zeros(state_dim)
            self._prior_range = np.ones(state_dim)

    def _prior_weight(self) -> float:
        """``c``: 1, or linear from 1 to 0 over the first ``prior_fraction`` of training."""
        if self.prior_fraction is None:
            return 1.0
        return max(0.0, 1.0 - (1.0 - self._current_progress_remaining) / self.prior_fraction)

    def prior(self, states: np.ndarray) -> np.ndarray:
        """``c * p(s, a)`` for states (n, state_dim); returns (n, n_actions)."""
        z = (np.asarray(states, dtype=np.float64).reshape(-1, self.policy.state_dim) - self._prior_centre) / (
            self._prior_range
        )
        return self._prior_weight() * (z @ self._prior_w.T)

    def _setup_model(self) -> None:
        super()._setup_model()  # draws this lever's prior through _draw_prior
        greedy_q = type(self.policy).q_values.__get__(self.policy)
        # The policy acts on Q_igmn + prior in every mode (training and deterministic calls alike).
        self.policy.q_values = lambda states: greedy_q(states) + self.prior(states)  # type: ignore[method-assign]

    def _learn_stack(self, stack: StackContents) -> None:
        """QIGMN's single pass, with the prior in the bootstrap and (residual mode) out of the target."""
        assert self.igmn is not None
        state_dim, n_actions = self.policy.state_dim, self.policy.n_actions
        n = len(stack.rewards)
        states = stack.observations.reshape(n, state_dim).astype(np.float64)
        next_states = stack.next_observations.reshape(n, state_dim).astype(np.float64)
        actions = stack.actions.reshape(n).astype(np.int64)
        self.igmn.alpha = float(self.lr_schedule(self._current_progress_remaining))
        discount = self.gamma * (~stack.terminated)
        residual = self.prior_mode == "residual"
        prior_now = self.prior(states) if residual else np.zeros((n, n_actions))
        prior_next = self.prior(next_states) if residual else np.zeros((n, n_actions))
        x = np.full((n, state_dim + n_actions), np.nan)
        x[:, :state_dim] = states
        for i in range(n):
            q_next = self.igmn.recall(next_states[i], state_dim, check_input=False) + prior_next[i]
            target = float(stack.rewards[i] + discount[i] * q_next.max())
            if self.q_clip is not None:
                target = min(max(target, self.q_clip[0]), self.q_clip[1])
            if not math.isfinite(target):
                raise ValueError(f"non-finite Q-learning target {target} at step {self.num_timesteps}: Q diverged")
            x[i, state_dim + actions[i]] = target - prior_now[i, actions[i]]
            self.igmn.learn(x[i], check_input=False)
        self._n_updates += n
        self.logger.record("igmn/n_components", self.igmn.n_components_)
