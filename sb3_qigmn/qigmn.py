"""Q-IGMN: Q-learning with an Incremental Gaussian Mixture Network as function approximator.

Paper: Pinto, "Fast Reinforcement Learning with Incremental Gaussian Mixture
Models" (``shared/paper``), Algorithm 4 and section 5.
"""

from __future__ import annotations

import inspect
import math
import warnings
from collections.abc import Sequence
from typing import Any, ClassVar, Literal

import numpy as np
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import NormalizeObservation, TimeLimit
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_qigmn.buffers import ReplayOrder, StackContents
from sb3_qigmn.common import (
    StackAlgorithm,
    add_moments,
    bounds_scaling,
    box_bounds,
    carry_over_correlation,
    next_state_r2,
    own_value_r2,
    row_moments,
    transition_moments,
)
from sb3_qigmn.episode_control import (
    EpisodeControl,
    EpisodeEvent,
    RandomPrior,
    as_episode_control,
    as_prior,
    is_auto,
    is_count,
)
from sb3_qigmn.igmn import IGMN, is_finite_real
from sb3_qigmn.policies import IGMNPolicy, state_space

__all__ = ["QIGMN"]

# The default prior: each new model a random linear policy (docs/design.md, "The defaults").
# The map flips after 10 flat episodes: Acrobot's tuning seeds all saw a signal before that (tuning.md, "Flat returns").
DEFAULT_PRIOR: dict[str, Any] = {"scale": 10.0, "flat_episodes": 10}

# An unbounded dim whose spread seen is below unbounded_range / UNITS_BAND is read in its own units
# (QIGMN._unbounded_ranges). Why 30: CartPole's velocities, the unbounded dims the defaults were tuned on,
# move by 0.1-0.2 in one step at a push force of 6-10, so their spread never falls below 2 / 30 and the rule
# leaves every run there as it was; the same task in units of a thousandth or a hundredth is far below it.
UNITS_BAND = 30.0
# The mirror for wide dims: on the raw map the prior reads a dim whose range exceeds UNITS_BAND times the
# median range of the dims as spanning that median (QIGMN._in_state_units). No suite task has one (the widest
# against its median: Acrobot's second velocity, 18 pi = 56.5 against 2), so every suite and zoo run is as it was.
# A dim of a Box observation is read as white noise, and the prior's column of it set to 0, while
# R2 - p / n + 2 / sqrt(n) < WHITE_NOISE_R2: R2 the share of its next value's variance that a linear function of
# the state and action explains over the n transitions learned from, p the regressors (QIGMN._white_noise_dims).
# p / n is the R2 that noise gets by chance; 2 / sqrt(n) keeps a real dim from it while n is small. Why 0.25:
# white noise has R2 near p / n, the suite's moving dims 0.45 (LunarLander's angular velocity) to 1.0 under
# random actions. A contact flag that a lander's legs touch for a step or two is as unforeseeable: one of
# the suite's 220 runs read a leg's contact as noise (LunarLanderMoon-v3 seed 103, R2 0.06 after 1,097
# transitions), which only leaves a random weight on it out of the prior. Not the lag-one correlation of
# the dim alone: under a balancing controller that flips its push each step, CartPole's velocities have one
# near 0 (0.06 and -0.05 on the zoo entry's seed 1), while the push explains their change.
WHITE_NOISE_R2 = 0.25
# A dim of a Box observation is read as carried over the env's resets while the correlation r of its value at an
# episode's end with its value at the next episode's start, over the m episode boundaries seen, is above
# CARRY_OVER_R by two standard errors on Fisher's scale: atanh(r) - 2 / sqrt(m - 3) > atanh(CARRY_OVER_R)
# (QIGMN._carried_over_dims). A reset draws the task afresh, so a dim that keeps its value through one is no part
# of the task's state: a slowly drifting sensor, a condition of the world. Every suite task resets every dim (r
# near 0, or a start the reset fixes, whose r is undefined and never counts), so no suite or zoo run meets the
# rule. Why Fisher's z: atanh(r) has the standard error 1 / sqrt(m - 3) at any correlation, where r's own
# shrinks as r nears 1, so a dim of r = 0.95 is read after some 6 boundaries (some 20 with the bound
# r - 2 / sqrt(m)), and each episode played on such a dim is a lost one; under r = 0 a false read still needs
# atanh(r) some 2 + 0.55 sqrt(m - 3) standard errors above 0. Why 0.5: more than half of the dim's spread
# survives the reset. A dim that the state and action drive (QIGMN._driven_dims: a robot's position that the
# reset leaves where it was) is never read so.
CARRY_OVER_R = 0.5

# IGMN arguments that _build_estimator derives from QIGMN's own hyperparameters, with the one to use instead.
_IGMN_KWARGS_SET_BY_QIGMN = {
    "dim": "the observation and action spaces fix it",
    "sigma_ini": "use QIGMN(delta=..., obs_range=..., q_std_ini=...)",
    "beta": "use QIGMN(beta=...)",
    "novelty_dims": "use QIGMN(novelty='state' | 'all')",
    "posterior_dims": "use QIGMN(posterior='state' | 'all')",
    "alpha_dims": "use QIGMN(separate_q_rate=...)",
    "alpha": "use QIGMN(learning_rate=...)",
    "mean_ini": "use QIGMN(q_init=...)",
    "max_components": "use QIGMN(max_components=...)",
}


def _check_igmn_kwargs(igmn_kwargs: dict[str, Any]) -> None:
    """ValueError for an ``igmn_kwargs`` key that IGMN does not take or that QIGMN sets itself.

    Without it the mistake surfaces as a TypeError from inside ``_setup_model``, which names neither
    the cause nor the fix.
    """
    accepted = set(inspect.signature(IGMN.__init__).parameters) - {"self"}
    for key in igmn_kwargs:
        if key in _IGMN_KWARGS_SET_BY_QIGMN:
            raise ValueError(f"igmn_kwargs key {key!r} is set by QIGMN itself: {_IGMN_KWARGS_SET_BY_QIGMN[key]}")
        if key not in accepted:
            allowed = sorted(accepted - _IGMN_KWARGS_SET_BY_QIGMN.keys())
            raise ValueError(f"igmn_kwargs key {key!r} is not an IGMN argument; igmn_kwargs takes {allowed}")


class QIGMN(StackAlgorithm):
    """Q-IGMN: Q-learning on a joint IGMN of [state, Q_1..Q_|A|].

    Acting: Q-values are recalled from the state (Gaussian-mixture regression), epsilon-greedy.
    Learning: transitions are pushed on a per-env stack; when the stack is full or the episode ends
    it is popped (newest-first by default) and each transition is learned exactly once, as the vector
    ``[s, NaN.., target, NaN..]`` with :meth:`_q_target` in the slot of the *taken* action (the paper's
    pseudo-code uses the next greedy action's slot; this is standard Q-learning). No bootstrap on
    termination, bootstrap on time-limit truncation.

    :param policy: ``"IGMNPolicy"`` (the default), or the environment itself: ``QIGMN("CartPole-v1")``.
    :param env: the environment (gymnasium env, VecEnv or registered id); ``None`` only for loading.
    :param learning_rate: the paper's alpha: rate ``w = p(j|x) * alpha`` of the Q dimensions, in [0, 1);
        a float or a schedule of the progress remaining (1 -> 0). Used with ``separate_q_rate`` only.
    :param buffer_size: depth of each env's stack (the paper: the episode length).
    :param gamma: discount factor.
    :param exploration_fraction: fraction of training over which epsilon goes linearly from
        ``exploration_initial_eps`` to ``exploration_final_eps``.
    :param exploration_initial_eps: initial probability of a random action.
    :param exploration_final_eps: final probability of a random action.
    :param beta: IGMN novelty level in (0, 1]: a component is created when the point lies outside the
        ``1 - beta`` chi-squared region of every component.
    :param delta: initial std of a component along each observation dim, as a fraction of that dim's
        range (``sigma_ini_i = delta * range_i``).
    :param obs_range: per-dim ranges to use instead of the observation space's ``high - low``.
    :param unbounded_range: range used for dims whose bounds are infinite (|bound| >= 1e30), in the units
        the defaults assume: while a dim's spread seen is below ``unbounded_range / 30``, each new model
        reads it in its own units (the spread as its range, and the prior weighing it as a dim of range
        ``unbounded_range``), so the same task with such dims in smaller units plays alike.
    :param q_init: initial Q-value of the empty model and of a new component's unobserved Q entries;
        > 0 is optimistic. ``"auto"``: 0 until a reward is seen, then each new model starts at the upper
        bound of the returns the rewards seen so far allow, ``max(0, r_max) / (1 - gamma)`` (optimism
        in the face of uncertainty, at the task's own scale).
    :param q_std_ini: initial std of a component along each Q dim, in units of ``reward_scale``.
    :param separate_q_rate: the Q dims learn at ``learning_rate`` (the paper's mountain-car variant);
        False: every dim at the IGMN rate p/sp.
    :param novelty: ``"all"`` observed dims (paper) or ``"state"`` dims only enter the creation test.
    :param posterior: the posteriors of an update come from ``"all"`` observed dims (paper) or from the
        ``"state"`` only, as in recall (then a target never picks which component learns it).
    :param max_components: cap on the number of components (None: no cap; 1, the default: each action's
        Q is linear in the state; uncapped, the components grew without bound and learned worse, and a
        cap of 16 or 64 learned worse still: docs/design.md, "The defaults").
    :param replay_order: order of the single pass: ``"lifo"`` (paper), ``"fifo"``, ``"random"``.
    :param q_clip: ``(low, high)`` bounds of the Q-learning targets, e.g. ``(r_min, r_max) / (1 - gamma)``:
        guards against extrapolated Q-values feeding back into their own targets. ``"auto"``: the bounds
        that the rewards seen so far allow, ``(min(0, r_min), max(0, r_max)) / (1 - gamma)`` (0 is in them:
        an episode may end). None: no clipping.
    :param episode_control: an :class:`~sb3_qigmn.episode_control.EpisodeControl` or the dict of its
        arguments: freeze learning at a return threshold (the paper's trick), thaw, restart, cut a lost
        try mid-episode, give up a published threshold that no return reaches. ``"auto"``:
        :meth:`EpisodeControl.default` at the env's ``spec.reward_threshold`` (an adaptive threshold when
        the env publishes none). None: off (learn on every episode).
    :param prior: a :class:`~sb3_qigmn.episode_control.RandomPrior` or the dict of its arguments
        (``scale``, ``features``, ``antithetic``, ``flat_episodes``): each new model starts as a random
        linear policy (the default, scale 10: the search over models that the default episode control runs
        needs models that differ; drawn in antithetic pairs ``W``, ``-W``; on the state scaled by its
        bounds for spells of 10 episodes while every try returns the same); its ``scale`` is in units of
        ``reward_scale``. None: off.
    :param reward_scale: the unit of the rewards in which the prior's draws and ``q_std_ini`` are given:
        each new model's are multiplied by it. ``"auto"``: the largest reward magnitude seen so far (1 until
        a reward other than 0 is seen), so that the same task in other reward units (every reward times c)
        plays the same episodes, as ``q_init``, ``q_clip`` and the episode control already do; on a task
        whose rewards reach 1 in magnitude and no more (CartPole, Acrobot, MountainCar) it is 1. Under
        ``VecNormalize(norm_reward=True)`` the "auto" unit and return bounds are in the normalized units the
        Q-learning learns (the raw ones divided as VecNormalize divides the rewards now).
    :param igmn_kwargs: further :class:`~sb3_qigmn.IGMN` options (``missing_covariance``, default here
        ``"keep"``; ``min_shrink``, ``variance_floor``, ``v_min``/``sp_min``). Keys that QIGMN derives
        from its own arguments raise a ValueError.
    :param stats_window_size: window of the rollout/* logging means.
    :param tensorboard_log: the log location for tensorboard (if None, no logging).
    :param policy_kwargs: extra arguments for the policy (it takes none of its own).
    :param verbose: 0 silent, 1 info, 2 debug (also the episode control's decisions).
    :param seed: seed of the pseudo-random generators (two runs with the same seed are identical).
    :param device: torch device; the policy has no torch parameters, so "cpu".
    :param _init_setup_model: whether to build the model at construction.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"IGMNPolicy": IGMNPolicy}
    policy: IGMNPolicy
    # The reward per step that every episode so far paid (return / length), nan once two differ, None
    # before any; and the env's spec.max_episode_steps (read at each learn()). Class attributes, so a
    # model saved before they existed loads with them unknown.
    _reward_rate: float | None = None
    _time_limit: int | None = None
    # Whether _setup_model has drawn this model's first prior: saved with the model, so load() knows to
    # leave the prior as saved (a class attribute, so a model saved before it existed draws as it did then).
    _model_drawn: bool = False
    # The largest |reward| of a stored step (reward_scale="auto"); 0 before any. A class attribute, so a
    # model saved before it existed loads with none seen.
    _largest_reward: float = 0.0
    # Per state dim, the lowest and highest value learned from (the states' units); None before any. Class
    # attributes, so a model saved before they existed loads with none seen.
    _state_low: np.ndarray | None = None
    _state_high: np.ndarray | None = None
    # The mean and co-moment of [s, one_hot(a), s'] over the transitions learned from (common.transition_moments)
    # and their count; None and 0 before any. Class attributes, so a model saved before they existed loads
    # with none seen.
    _transition_moments: tuple[np.ndarray, np.ndarray] | None = None
    _transition_count: int = 0
    # The mean and co-moment of [end, start] over the episode boundaries seen (an episode's last observation and
    # the next episode's first, per env; common.row_moments) and their count; None and 0 before any. The dims
    # the present model learns nothing from (QIGMN._carried_over_dims when it was built), None: every dim.
    # Class attributes, so a model saved before they existed loads with none seen and learns every dim.
    _boundary_moments: tuple[np.ndarray, np.ndarray] | None = None
    _boundary_count: int = 0
    _unlearned_dims: np.ndarray | None = None

    def __init__(
        self,
        policy: str | type[IGMNPolicy] | GymEnv = "IGMNPolicy",
        env: GymEnv | str | None = None,
        learning_rate: float | Schedule = 0.5,
        buffer_size: int = 500,
        gamma: float = 0.99,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 0.0,
        exploration_final_eps: float = 0.0,
        beta: float = 0.3,
        delta: float = 0.1,
        obs_range: Sequence[float] | None = None,
        unbounded_range: float = 2.0,
        q_init: float | Literal["auto"] = "auto",
        q_std_ini: float = 30.0,
        separate_q_rate: bool = False,
        novelty: Literal["all", "state"] = "state",
        posterior: Literal["all", "state"] = "state",
        max_components: int | None = 1,
        replay_order: ReplayOrder = "random",
        q_clip: Sequence[float] | Literal["auto"] | None = "auto",
        episode_control: EpisodeControl | dict[str, Any] | Literal["auto"] | None = "auto",
        prior: RandomPrior | dict[str, Any] | None = DEFAULT_PRIOR,
        reward_scale: float | Literal["auto"] = "auto",
        igmn_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        self._check_hyperparameters(locals())
        # Built (and so validated) before any env is made: a bad dict raises before anything is opened.
        self.episode_control = as_episode_control(episode_control)
        self.prior = as_prior(prior)
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            gamma,
            exploration_fraction,
            exploration_initial_eps,
            exploration_final_eps,
            replay_order,
            stats_window_size,
            tensorboard_log,
            policy_kwargs,
            verbose,
            seed,
            device,
        )
        if self.env is not None and self.prior is not None:
            try:
                self.prior.check_state_dim(int(np.prod(state_space(self.observation_space).shape)))  # type: ignore[arg-type]
            except ValueError:
                self.env.close()
                raise
        self.beta = beta
        self.delta = delta
        self.obs_range = obs_range
        self.unbounded_range = unbounded_range
        self.q_init = q_init
        self.q_std_ini = q_std_ini
        self.reward_scale = reward_scale
        self.separate_q_rate = separate_q_rate
        self.novelty = novelty
        self.posterior = posterior
        self.max_components = max_components
        self.q_clip = q_clip  # made a float tuple in _setup_model, which load() runs too
        self.igmn_kwargs = dict(igmn_kwargs or {})
        # Per env: the stack under way holds the old model's steps and is dropped (restart_learns_episode).
        self._stale_stacks = np.zeros(0, dtype=bool)
        # The range of the rewards learned from so far (q_init/q_clip "auto"); (inf, -inf) before any.
        self._reward_range = (math.inf, -math.inf)
        self._max_reward = -math.inf  # the largest raw reward seen (lost tries, unreached threshold): the task's kind
        self._last_td_error = float("nan")
        if _init_setup_model:
            self._setup_model()

    @staticmethod
    def _check_hyperparameters(params: dict[str, Any]) -> None:
        """ValueError naming the first bad hyperparameter (before any env is built)."""
        StackAlgorithm._check_common_hyperparameters(params, "QIGMN")
        checks = {
            "beta": 0.0 < params["beta"] <= 1.0,
            "delta": params["delta"] > 0.0 and np.isfinite(params["delta"]),
            "unbounded_range": params["unbounded_range"] > 0.0 and np.isfinite(params["unbounded_range"]),
            "q_std_ini": params["q_std_ini"] > 0.0 and np.isfinite(params["q_std_ini"]),
            "q_init": is_auto(params["q_init"]) or (is_finite_real(params["q_init"])),
            "reward_scale": is_auto(params["reward_scale"])
            or (is_finite_real(params["reward_scale"]) and params["reward_scale"] > 0.0),
            "buffer_size": isinstance(params["buffer_size"], (int, np.integer)) and params["buffer_size"] >= 1,
            "novelty": params["novelty"] in ("all", "state"),
            "posterior": params["posterior"] in ("all", "state"),
            "replay_order": params["replay_order"] in ("lifo", "fifo", "random"),
        }
        q_clip = params["q_clip"]
        if q_clip is not None and not is_auto(q_clip):
            checks["q_clip"] = len(q_clip) == 2 and bool(np.all(np.isfinite(q_clip))) and q_clip[0] < q_clip[1]
        lr = params["learning_rate"]
        if not callable(lr):
            checks["learning_rate"] = 0.0 <= lr < 1.0
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"invalid QIGMN hyperparameter {name}={params[name]!r}")
        _check_igmn_kwargs(params["igmn_kwargs"] or {})

    # ------------------------------------------------------------------ setup
    def _setup_model(self) -> None:
        super()._setup_model()
        self._resolve_episode_control()
        if self._model_drawn:
            # load(): the saved model comes next (set_parameters: the policy's state). A new draw here would
            # take the prior's pending antithetic draw and its map's centre, so the loaded model would draw
            # another next model than the saved one, and fail to load when the map had flipped since its draw.
            self._attach_placeholder()
        else:
            self._new_model()
            self._model_drawn = True
        self._stale_stacks = np.zeros(self.n_envs, dtype=bool)  # a new (or loaded) buffer holds no stacks
        self._n_dropped = 0  # transitions of stale stacks, never learned (_n_updates counts the learned ones)
        self._reset_tries()
        # A tuple here rather than in __init__: load() skips __init__ and hands back SB3's JSON lists.
        if self.q_clip is not None and not is_auto(self.q_clip):
            self.q_clip = (float(self.q_clip[0]), float(self.q_clip[1]))

    def _resolve_episode_control(self) -> None:
        """``episode_control="auto"``: :meth:`EpisodeControl.default` at the env's published threshold.

        The threshold is ``env.spec.reward_threshold`` of the first env (None when the env has no spec or
        publishes none: the adaptive threshold). Only once: a loaded model keeps the control it saved.
        """
        if not is_auto(self.episode_control) or self.env is None:
            return
        threshold = getattr(self._first_env_spec(), "reward_threshold", None)
        self.episode_control = EpisodeControl.default(None if threshold is None else float(threshold))

    def _first_env_spec(self) -> Any:
        """The first env's ``spec`` (what the task publishes); None without an env or a spec."""
        if self.env is None:
            return None
        try:
            return self.env.get_attr("spec", indices=[0])[0]
        except AttributeError:  # a VecEnv whose envs have no spec attribute
            return None

    def _read_time_limit(self) -> int | None:
        """The first env's time limit: ``spec.max_episode_steps``, else the limit of a ``TimeLimit`` it is
        wrapped in without a spec (``TimeLimit(MyEnv(), n)``); None when it publishes neither."""
        limit = getattr(self._first_env_spec(), "max_episode_steps", None)
        if limit is None and self.env is not None and self.env.env_is_wrapped(TimeLimit, indices=[0])[0]:
            # Asked first: a SubprocVecEnv worker dies on a get_attr of an attribute its env lacks.
            limit = self.env.get_attr("_max_episode_steps", indices=[0])[0]
        return int(limit) if is_count(limit) else None

    def _reset_tries(self) -> None:
        """Forget the episodes under way (``cut_lost_tries``' bookkeeping): a new buffer, env or reset."""
        self._episode_return = np.zeros(self.n_envs)  # each env's raw return so far in its episode
        self._episode_steps = np.zeros(self.n_envs, dtype=np.int64)  # and its steps so far
        self._try_steps = np.zeros(self.n_envs, dtype=np.int64)  # the steps of it played by the present model
        self._try_start = np.zeros(self.n_envs)  # the part of it earned before the present model began
        self._mid_try = np.zeros(self.n_envs, dtype=bool)  # whether the present model began mid-episode there
        # Whether it began there mid-episode on a task that pays rewards > 0 (several envs): not judged.
        self._mixed_try = np.zeros(self.n_envs, dtype=bool)
        # The envs whose try ends (or is cut) at this step, set before their events: a restart there leaves
        # their stacks to the new model; the other envs' tries are under way.
        self._ending = np.zeros(self.n_envs, dtype=bool)

    def _cuts_tries(self) -> bool:
        return isinstance(self.episode_control, EpisodeControl) and self.episode_control.cut_lost_tries

    def _watches_rewards(self) -> bool:
        """Whether the episode control reads the largest reward seen (lost tries, an unreached threshold)."""
        control = self.episode_control
        if not isinstance(control, EpisodeControl):
            return False
        return control.cut_lost_tries or control.unreached_episodes is not None

    def _return_bounds(self) -> tuple[float, float] | None:
        """Bounds of any discounted return with rewards in the range seen.

        ``(min(0, r_lo), max(0, r_hi)) / (1 - gamma)``: the 0 is the value of a terminated episode.
        None before any reward was seen.
        """
        low, high = self._reward_range
        if low > high:
            return None
        horizon = 1.0 / (1.0 - self.gamma) if self.gamma < 1.0 else float(self.buffer_size)  # gamma 1: the stack
        factor = self._learned_reward_factor()  # x * 1.0 is x: without VecNormalize the bounds are as before
        return min(0.0, low) * horizon * factor, max(0.0, high) * horizon * factor

    def _learned_reward_factor(self) -> float:
        """What the rewards that the Q-learning learns are the raw ones times: ``1 / sqrt(var + epsilon)`` of
        ``VecNormalize``'s running return statistics now with ``norm_reward``, else 1.

        Why: the return bounds (``q_init``, ``q_clip`` "auto") and the reward unit (``reward_scale="auto"``)
        are read from the raw rewards seen and put in the learned units at their use. From the normalized
        rewards seen they held the first steps' large values, taken before the running std grew, so each
        new model was optimistic and its prior weighed far more than the learned Q. CartPole-v1 under
        ``VecNormalize(norm_obs=False, norm_reward=True)``, fresh seeds 3040-3051: first-100 mean 401.3,
        and 427.7 with the factor, the figure without VecNormalize, seed for seed (a change of reward units
        plays the same episodes); Acrobot-v1 -147.3 and -152.1 against -152.9 (docs/research/tuning.md,
        "Normalized rewards"). Within a model's life the factor moves with the statistics, as the rewards
        VecNormalize hands over do.
        """
        norm = self._vec_normalize_env
        if norm is None or not norm.norm_reward:
            return 1.0
        return 1.0 / float(np.sqrt(norm.ret_rms.var + norm.epsilon))

    def _initial_q(self) -> float:
        """The Q-value a new model starts at: ``q_init``, or with "auto" the upper return bound (0 before any)."""
        if not is_auto(self.q_init):
            return float(self.q_init)
        bounds = self._return_bounds()
        return 0.0 if bounds is None else bounds[1]

    def _observe_rewards(self, rewards: np.ndarray) -> None:
        """Widen the reward range by a stack's rewards; an empty "auto" model restarts at the new bound.

        A model with no component has learned nothing, so building it again with the optimistic
        ``q_init`` of the rewards seen (the first model, before its first pass) loses nothing.
        """
        low, high = self._reward_range
        self._reward_range = (min(low, float(np.min(rewards))), max(high, float(np.max(rewards))))
        if is_auto(self.q_init) and self.igmn is not None and self.igmn.n_components_ == 0:
            if self.igmn.mean_ini[-1] != self._initial_q():
                self.policy.set_estimator(self._build_estimator(), self.prior_weights_, self.policy.prior_centre)

    def _draw_prior(self) -> np.ndarray | None:
        """A new model's prior weights ``W`` (n_actions, state_dim), or None without a prior (its centre,
        on the scaled map, is then ``self.prior.centre``)."""
        if self.prior is None:
            return None
        scaling = bounds_scaling(self.policy.state_space) if self.prior.flat_episodes is not None else None
        return self.prior.draw(self.policy.n_actions, self.policy.state_dim, scaling)  # type: ignore[arg-type]

    def _new_model(self) -> None:
        """Attach a new estimator and a new draw of the prior to the policy (both in reward units).

        The dims carried over the env's resets (:meth:`_carried_over_dims`) are left out of the new model: it
        learns nothing from them (they enter its updates as missing entries, so its Q does not depend on
        them) and its prior has a zero column on them. Why: such a dim barely moves within an episode, and
        the next one starts where the last ended, so what a model learns from its one episode (the try that
        just fell) is read off the value the dim had then and has still. CartPole-v1 with 4 dims of AR(1)
        noise appended (lag-one correlation 0.95) solved 0 of 12 fresh seeds, first-100 mean 15.7: each new
        model pushed one way; with the rule 12 of 12, 316.8 (docs/research/tuning.md, "Dims carried over
        resets"). Every dim carried over (no episode boundary resets anything): the rule is off, as there is
        no task state left to read.
        """
        carried = self._carried_over_dims()
        self._unlearned_dims = carried if carried.any() and not carried.all() else None
        weights = self._draw_prior()
        if weights is not None:
            # x * 1.0 is x exactly: on a task whose unit is 1 the draw is the prior's own, bit for bit.
            weights = weights * self._reward_unit()
            weights = self._in_state_units(weights)
        centre = None if weights is None or self.prior is None else self.prior.centre
        self.policy.set_estimator(self._build_estimator(), weights, centre)

    def _in_state_units(self, weights: np.ndarray) -> np.ndarray:
        """The prior's weights for the states' units: the column of an unbounded dim read in its own units
        (:meth:`_unbounded_ranges`) times ``unbounded_range / range``, so the prior weighs that dim as it
        would a dim of the spread the defaults assume; on the raw map, the column of a dim whose range
        (:meth:`_observation_ranges`) exceeds ``UNITS_BAND`` times the median range of the dims times
        ``median / range``, so the prior weighs it as a dim of the median range. Every other column is left
        as drawn, bit for bit.

        Why the wide dims: every weight is drawn at one scale, so one dim whose values run far wider than
        the others' decides the greedy action alone. CartPole-v1 under gymnasium's ``TimeAwareObservation``
        (the step count appended, a dim of range 500) solved 0 of 12 tuning seeds (first-100 mean 16.0:
        ``W_t * t`` outweighs the pole after a few steps, so each model pushes one way), and 11 of 12 with
        the rule (427.7); Acrobot-v1 so, 1/12 and 12/12 (docs/research/tuning.md, "Wrapped observations,
        and wide dims"). Against the median, not an absolute range: dims declared alike wide (a
        placeholder ``Box(-1e6, 1e6)``) keep their draws, whose greedy action a common factor would not
        change but whose weight against the learned Q it would (an absolute bar cost CartPole so declared
        4/12 solved, down to 1/12). The scaled map reads every bounded dim on [-1, 1] already.

        Why the white-noise dims (:meth:`_white_noise_dims`): a dim whose next value owes nothing to the state
        and action now (sensors that say nothing about the task) makes the prior's action a coin flip at each
        step, so few draws ever balance. CartPole-v1 with 4 such dims appended (a fresh N(0, 1) draw each
        step) solved 6 of 12 tuning seeds, and 7 with the rule; its first-100 mean rose from 93.0 to 197.9,
        against 181.7 for a prior told which dims are the task's; Acrobot-v1 so, 6/12 and 11/12
        (docs/research/tuning.md, "Uses no suite contains"). The learned Q still reads every dim: a dim of
        white noise that the rewards follow (a context drawn afresh each step) is learned from as before.

        :param weights: array of shape (n_actions, state_dim)
        """
        ranges, own = self._unbounded_ranges()
        factors = np.where(own, self.unbounded_range / ranges, 1.0)
        if self.prior is not None and self.prior.centre is None:  # the raw map
            widths = self._observation_ranges()
            median = float(np.median(widths))
            factors = np.where(widths > UNITS_BAND * median, median / widths, factors)
        factors = np.where(self._white_noise_dims(), 0.0, factors)
        if self._unlearned_dims is not None:  # carried over resets (_new_model)
            factors = np.where(self._unlearned_dims, 0.0, factors)
        if np.all(factors == 1.0):
            return weights
        return weights * factors[None, :]

    def _greedy_actions(self, q: np.ndarray) -> np.ndarray:
        """The training loop's greedy actions, exact ties broken uniformly at random.

        Why: a model that has learned nothing recalls the same Q for every action, and the prior cannot
        tell actions apart on an all-zero observation (a task whose observation says nothing, a bandit):
        the first action was then taken every time and the others never tried. The draw comes from numpy's
        global generator (which SB3 seeds) only when a row ties, so a run without ties is bit for bit
        the argmax's. Acting outside training (``predict``, ``evaluate_policy``) stays the first best.

        :param q: array of shape (n_envs, n_actions)
        :return: array of shape (n_envs,)
        """
        actions = q.argmax(axis=1)
        for i, row in enumerate(q.tolist()):  # tolist: a fraction of a vectorized tie test's cost per step
            best = row[actions[i]]
            if row.count(best) > 1:
                actions[i] = np.random.choice(np.flatnonzero(q[i] == best))
        return actions

    def _reward_unit(self) -> float:
        """The unit of the rewards (``reward_scale``) that a new model's prior draw and Q std are scaled by."""
        if not is_auto(self.reward_scale):
            return float(self.reward_scale)
        largest = self._largest_reward if self._largest_reward > 0.0 else 1.0  # raw
        return largest * self._learned_reward_factor()

    def _attach_placeholder(self) -> None:
        """Attach an estimator with the saved model's keys (zero prior weights, the last draw's centre), for
        ``load()`` to replace; the prior's state is left as it was saved."""
        weights = None if self.prior is None else np.zeros((self.policy.n_actions, self.policy.state_dim))
        centre = None if self.prior is None else self.prior.centre
        self.policy.set_estimator(self._build_estimator(), weights, centre)

    def _observation_ranges(self) -> np.ndarray:
        """Per-dim range of the state: ``obs_range``, else ``high - low`` (1 for an indicator), else
        ``unbounded_range``."""
        state_dim = self.policy.state_dim
        if self.obs_range is not None:
            ranges = np.asarray(self.obs_range, dtype=np.float64).reshape(-1)
            if ranges.shape != (state_dim,) or not np.all(np.isfinite(ranges) & (ranges > 0)):
                raise ValueError(f"obs_range must be {state_dim} positive finite numbers, got {self.obs_range!r}")
            return ranges
        low, high, _ = box_bounds(self.policy.state_space)
        return np.where(self._unbounded_dims(), self._unbounded_ranges()[0], high - low)

    def _unbounded_dims(self) -> np.ndarray:
        """Mask (state_dim,) of the dims without both bounds (or with equal ones), when ``obs_range`` is None."""
        if self.obs_range is not None:
            return np.zeros(self.policy.state_dim, dtype=bool)
        low, high, bounded = box_bounds(self.policy.state_space)
        return ~(bounded & (high > low))

    def _unbounded_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """The range of each dim without bounds, ``unbounded_range``, or the spread of the states learned from
        where that spread is below ``unbounded_range / UNITS_BAND`` (the dim is then in smaller units than
        the defaults assume); and the mask of the dims read in their own units.

        Why: ``unbounded_range`` is an absolute scale. It sets a component's initial std on the dim, so on
        states a thousand times smaller the regression of Q on them stays flat, and the prior ``W . s`` is
        a thousand times weaker: CartPole-v1 observed in thousandths or hundredths solved 0/10 tuning seeds,
        8/10 and 9/10 with the rule. Only below: in thousandfold units the absolute range already learned
        (9/10), and reading them in their own units lowered the first-100 mean from 284 to 151
        (docs/research/tuning.md, "Observations in other units"). Read at each new model (the first sees
        no states yet and takes ``unbounded_range``).

        :return: arrays of shape (state_dim,): float ranges (``unbounded_range`` on bounded dims too, unused
            there) and bool
        """
        dim = self.policy.state_dim
        ranges = np.full(dim, float(self.unbounded_range))
        if self._state_low is None or self._state_high is None or len(self._state_low) != dim:
            return ranges, np.zeros(dim, dtype=bool)
        spread = self._state_high - self._state_low
        own = self._unbounded_dims() & (spread > 0.0) & (spread < self.unbounded_range / UNITS_BAND)
        return np.where(own, spread, ranges), own

    def _observe_states(self, states: np.ndarray, next_states: np.ndarray) -> None:
        """Widen the per-dim range of the states learned from (only on a task with unbounded dims: the rule
        of :meth:`_unbounded_ranges` reads it; a pass costs two reductions).

        :param states: array of shape (n, state_dim), as the model reads them
        :param next_states: array of shape (n, state_dim)
        """
        if not self._unbounded_dims().any():
            return
        low = np.minimum(states.min(axis=0), next_states.min(axis=0))
        high = np.maximum(states.max(axis=0), next_states.max(axis=0))
        if self._state_low is not None and self._state_high is not None and len(self._state_low) == len(low):
            low, high = np.minimum(self._state_low, low), np.maximum(self._state_high, high)
        self._state_low, self._state_high = low, high

    def _observe_transitions(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray) -> None:
        """Add a pass's transitions to the moments that :meth:`_white_noise_dims` reads (Box observations only:
        the one-hot or binary code of another space jumps between cells by design).

        :param states: array of shape (n, state_dim), n >= 1, as the model reads them
        :param actions: int array of shape (n,)
        :param next_states: array of shape (n, state_dim)
        """
        if not isinstance(self.observation_space, spaces.Box) or len(states) == 0:
            return
        batch = transition_moments(states, actions, next_states, self.policy.n_actions)
        self._transition_moments, self._transition_count = add_moments(
            self._transition_moments, self._transition_count, batch, len(states)
        )

    def _white_noise_dims(self) -> np.ndarray:
        """Mask (state_dim,) of the dims read as white noise: ``R2 - p / n + 2 / sqrt(n) < WHITE_NOISE_R2``,
        ``R2`` the share of the dim's next value that a linear function of the state and action explains over
        the ``n`` transitions learned from, ``p`` the regressors (a dim that never varies is not noise).
        All False before any transition, and while ``2 / sqrt(n) >= WHITE_NOISE_R2`` (n <= 64)."""
        fit = self._next_state_fit()
        if fit is None:
            return np.zeros(self.policy.state_dim, dtype=bool)
        _, r2, p, n = fit
        return r2 - p / n + 2.0 / np.sqrt(n) < WHITE_NOISE_R2  # nan (a next value that never varies): False

    def _next_state_fit(self) -> tuple[np.ndarray, np.ndarray, int, int] | None:
        """What the two rules on the transitions learned from read (:meth:`_white_noise_dims`,
        :meth:`_driven_dims`): the co-moment of ``[s, one_hot(a), s']``, the per-dim R^2 of least squares and
        its regressors ``p`` (:func:`next_state_r2`), and the count ``n``. None before any transition of the
        present spaces, and while the margin ``2 / sqrt(n) >= WHITE_NOISE_R2`` (n <= 64) leaves no dim to read."""
        dim, n = self.policy.state_dim, self._transition_count
        moments = self._transition_moments
        if moments is None or moments[0].shape[0] != 2 * dim + self.policy.n_actions:
            return None
        if 2.0 / np.sqrt(n) >= WHITE_NOISE_R2:
            return None
        r2, p = next_state_r2(moments[1], dim, self.policy.n_actions)
        return moments[1], r2, p, n

    def _observe_boundaries(self, new_obs: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Add the episode boundaries of a step (each ended env's last observation and its reset's first) to the
        moments that :meth:`_carried_over_dims` reads (Box observations only, as :meth:`_observe_transitions`).

        :param new_obs: array of shape (n_envs, *obs_shape), the reset's observation where an episode ended
        :param dones: array of shape (n_envs,)
        :param infos: the envs' infos, holding ``terminal_observation`` where an episode ended
        """
        if not isinstance(self.observation_space, spaces.Box):
            return
        ended = [i for i in np.flatnonzero(dones) if infos[i].get("terminal_observation") is not None]
        if not ended:
            return
        ends = np.array([np.asarray(infos[i]["terminal_observation"], dtype=np.float64).reshape(-1) for i in ended])
        starts = np.asarray(new_obs, dtype=np.float64).reshape(len(dones), -1)[ended]
        batch = row_moments(np.concatenate([ends, starts], axis=1))
        self._boundary_moments, self._boundary_count = add_moments(
            self._boundary_moments, self._boundary_count, batch, len(ended)
        )

    def _carried_over_dims(self) -> np.ndarray:
        """Mask (state_dim,) of the dims read as carried over the env's resets: ``atanh(r) - 2 / sqrt(m - 3) >
        atanh(CARRY_OVER_R)``, ``r`` the correlation of the dim's value at an episode's end with the next
        episode's first, over the ``m`` boundaries seen (a dim the reset fixes, or that never varies, is not
        carried over), and not driven by the state and action (:meth:`_driven_dims`). All False before four
        boundaries (Fisher's standard error needs m > 3)."""
        dim = self.policy.state_dim
        m = self._boundary_count
        if self._boundary_moments is None or self._boundary_moments[0].shape[0] != 2 * dim or m < 4:
            return np.zeros(dim, dtype=bool)
        # r = +-1 (a start that copies the end) has atanh = +-inf, read as carried over or not; nan: False.
        with np.errstate(divide="ignore"):
            z = np.arctanh(np.clip(carry_over_correlation(self._boundary_moments[1], dim), -1.0, 1.0))
        carried = z - 2.0 / np.sqrt(m - 3) > np.arctanh(CARRY_OVER_R)
        return carried & ~self._driven_dims() if carried.any() else carried

    def _driven_dims(self) -> np.ndarray:
        """Mask (state_dim,) of the dims whose next value the other dims and the action foresee beyond its own
        value: ``partial - (p - 1) / n + 2 / sqrt(n) >= WHITE_NOISE_R2``, ``partial = (R2 - R2_own) / (1 -
        R2_own)`` the share of what the dim's own value leaves unexplained that least squares on the state
        and action explains (``R2`` and ``p`` as in :meth:`_white_noise_dims`). All True before the
        transitions say otherwise (n <= 64, none seen); a next value that never varies counts as driven, one
        that its own value foresees exactly as not.

        Why (read by :meth:`_carried_over_dims`): an env whose reset leaves part of its state as it was (a
        robot the reset only gives a new goal) carries over dims that the actions move, and a model without
        them could not learn the task; a slowly drifting sensor moves on its own.
        """
        fit = self._next_state_fit()
        if fit is None:
            return np.ones(self.policy.state_dim, dtype=bool)
        comoment, r2, p, n = fit
        own = np.nan_to_num(own_value_r2(comoment, self.policy.state_dim, self.policy.n_actions), nan=0.0)
        left = 1.0 - own
        partial = np.where(left > 1e-12, (r2 - own) / np.where(left > 1e-12, left, 1.0), 0.0)
        return ~(partial - (p - 1) / n + 2.0 / np.sqrt(n) < WHITE_NOISE_R2)  # nan R2 (never varies): driven

    def _build_estimator(self) -> IGMN:
        """The joint IGMN over x = [state (S), Q (A)]."""
        state_dim, n_actions = self.policy.state_dim, self.policy.n_actions
        q_std = self.q_std_ini * self._reward_unit()
        sigma_ini = np.concatenate([self.delta * self._observation_ranges(), np.full(n_actions, q_std)])
        q_dims = np.arange(state_dim, state_dim + n_actions)
        # The state dims the model reads: all but those it learns nothing from (_new_model), which would
        # otherwise still weigh in the creation test and the posteriors at their initial statistics.
        read = np.arange(state_dim) if self._unlearned_dims is None else np.flatnonzero(~self._unlearned_dims)
        return IGMN(
            state_dim + n_actions,
            sigma_ini,
            self.beta,
            novelty_dims=read if self.novelty == "state" else None,
            posterior_dims=read if self.posterior == "state" else None,
            alpha_dims=q_dims if self.separate_q_rate else None,
            alpha=float(self.lr_schedule(1.0)) if self.separate_q_rate else 0.1,
            mean_ini=np.concatenate([np.zeros(state_dim), np.full(n_actions, self._initial_q())]),
            max_components=self.max_components,
            # "keep": the untaken actions' Q entries keep their statistics (docs/design.md); the default
            # recipe measured it. igmn_kwargs may override it ("impute": the online-EM imputation).
            **{"missing_covariance": "keep", **self.igmn_kwargs},
        )

    @property
    def igmn(self) -> IGMN | None:
        """The estimator the policy acts with (the policy's state; None before the model is set up)."""
        policy = getattr(self, "policy", None)
        return None if policy is None else policy.igmn

    @property
    def prior_weights_(self) -> np.ndarray | None:
        """The prior's weights ``W``, (n_actions, state_dim), of the current model; None without a prior."""
        policy = getattr(self, "policy", None)
        return None if policy is None else policy.prior_weights

    @property
    def n_components_(self) -> int:
        """Gaussian components of the estimator."""
        return 0 if self.igmn is None else self.igmn.n_components_

    @property
    def frozen_(self) -> bool:
        """Whether the episode control froze learning (always False without one)."""
        return self.episode_control is not None and self.episode_control.frozen

    # ------------------------------------------------------ episode control
    def _current_exploration_rate(self) -> float:
        return 0.0 if self.frozen_ else super()._current_exploration_rate()

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        """Hand the returns of the episodes that ended to the episode control, and act on its decisions."""
        super()._update_info_buffer(infos, dones)
        if self.episode_control is None:
            return
        ended = [i for i, info in enumerate(infos) if info.get("episode") is not None]
        if not ended:  # most steps: no episode ended, so no try ended and nothing is judged
            return
        self._observe_return_ceiling(infos, ended)
        # Read before _try_returns clears it: whether the tries that ended began mid-episode.
        whole_try = not (self._cuts_tries() and bool((self._mid_try | self._mixed_try)[ended].any()))
        self._set_ending(ended)
        for event in self.episode_control.end_episodes(self._try_returns(infos, ended)):
            if event.kind == "frozen" and self.prior is not None:
                self.prior.kept(whole_try)  # before a restart event replaces the kept model
            self._on_event(event)
        if self.prior is not None:
            self.prior.episodes_ended(len(ended), self.episode_control.has_span)
        if (event := self.episode_control.give_up_unreached(self._max_reward)) is not None:
            self._on_event(event)  # after the prior has read this episode's span

    def _observe_return_ceiling(self, infos: list[dict[str, Any]], ended: list[int]) -> None:
        """Tell the episode control the best return reachable, when the episodes that ended show it.

        While every episode has returned ``c * length`` with one ``c > 0`` (CartPole's +1 a step), a
        longer episode is a better one, so the best return is ``c * spec.max_episode_steps``; any other
        episode (or no time limit) leaves it unknown for good. Monitor's raw returns, as the control reads.
        """
        assert self.episode_control is not None
        for i in ended:
            episode = infos[i]["episode"]
            rate = float(episode["r"]) / max(int(episode["l"]), 1)
            if self._reward_rate is None:
                self._reward_rate = rate
            elif not math.isclose(rate, self._reward_rate, rel_tol=1e-6, abs_tol=1e-6):
                self._reward_rate = math.nan  # two rates differ: the return is not the length
        rate, limit = self._reward_rate, self._time_limit
        known = rate is not None and rate > 0.0 and limit is not None  # nan > 0 is False
        self.episode_control.return_ceiling = rate * limit if known else None  # type: ignore[operator]

    def _try_returns(self, infos: list[dict[str, Any]], ended: list[int]) -> list[float]:
        """The returns of the tries that ended with this step's episodes (envs ``ended``), in env order.

        Without ``cut_lost_tries`` a try is the episode (Monitor's return). With it, a try that began
        mid-episode counts only its own part, and one that the time limit cut short is left out (its
        model plays the next episode whole: a short try would pass a cost threshold unearned). On a task
        that pays rewards > 0 a try that began mid-episode is left out too (see :meth:`_restart`).
        """
        if not self._cuts_tries():
            return [float(infos[i]["episode"]["r"]) for i in ended]
        returns = []
        unjudged = self._unjudged_mid_tries()
        for i in ended:
            cut_short = self._mid_try[i] and (unjudged or infos[i].get("TimeLimit.truncated", False))
            if not (cut_short or self._mixed_try[i]):
                returns.append(float(infos[i]["episode"]["r"]) - self._try_start[i])
            # The episode is over: a restart now starts the env's next try at its first step (this step's
            # reward is added, then cleared, when the transition is stored).
            self._episode_return[i], self._episode_steps[i], self._try_steps[i] = 0.0, 0, 0
            self._try_start[i], self._mid_try[i], self._mixed_try[i] = 0.0, False, False
        return returns

    def _unjudged_mid_tries(self) -> bool:
        """Whether a try that began mid-episode and ended with its episode goes unjudged (its model then
        plays the next episode whole): without a time limit, at the adaptive threshold.

        Why: there such tries follow a try cut for its length, from wherever it left the task, often
        nearer the goal than any whole episode starts (a corridor's walker a few cells from its end), so
        their returns beat every whole episode's; as the best return seen, that set a thaw bar above what
        any whole try earns, and every kept model was left after a few episodes (a corridor whose whole
        walk returns -5: a mid-episode try's -3 left each model that walked it, 68 restarts in 3,000
        steps). A published threshold is a fixed bar, so tries are judged there as at a lost-try cut.
        """
        control = self.episode_control
        return self._time_limit is None and isinstance(control, EpisodeControl) and control.freeze_threshold is None

    def _on_event(self, event: EpisodeEvent) -> None:
        """Act on an episode-control decision (and print it with ``verbose=2``)."""
        if event.kind == "frozen":
            self.exploration_rate = 0.0
        elif event.kind == "restart":
            self._restart()
        if self.verbose >= 2:
            print(f"QIGMN: {event.kind} at step {self.num_timesteps} ({event.reason})")

    def _restart(self) -> None:
        """A new estimator, and a new draw of the prior (a new random linear policy).

        With ``cut_lost_tries`` on a task that pays rewards > 0, a restart comes at the end of an episode,
        and with several envs the new model takes over the others' episodes under way. Those tries are
        neither judged nor learned: their returns and steps are mostly the models' before it, so judged
        whole they kept a model for another's long episode and left it for another's fall, and learned they
        moved the new model off its prior before it had played one episode of its own. The model is judged
        on the first episode it plays whole, in any env. One env: no episode is under way at a restart, so
        nothing changes. Measured (docs/research/tuning.md, "Several envs"): CartPole-v1, 8 envs, a
        first-100 mean of 118 before and 225 after (one env: 449). On a task that pays costs each try is
        judged on its own part as before, and the other envs' stacks under way are not learned either (the
        cut try's own stack is, as with one env): Acrobot-v1 with 4 envs, 8/12 seeds solved against 7/12
        and a first-100 mean of -161.5 against -178.4; its last-100 mean fell from -100.7 to -115.1, on two
        seeds of twelve whose search after a thaw ran on (a paired -14.3, standard error 12.3: no measured
        effect; tuning.md, "Several envs on a task that pays costs").
        """
        assert self.episode_control is not None
        self._new_model()
        if self._cuts_tries() and self._max_reward <= 0.0:  # its tries begin now in the episodes under way
            self._try_start[:] = self._episode_return
            self._mid_try[:] = self._episode_steps > 0
            self._try_steps[:] = 0
            # The cut try's own stack is learned, as with one env (an ended try is not mid-episode).
            self._stale_stacks[self._mid_try & ~self._ending] = True
        elif self._cuts_tries():
            under_way = ~self._ending
            self._mixed_try[under_way] = True
            self._stale_stacks[under_way] = True  # dropped when popped (as with restart_learns_episode=False)
        if not self.episode_control.restart_learns_episode:
            # Every env's stack: the ending env's last step is stored after this call, into it.
            self._stale_stacks[:] = True

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: np.ndarray,  # type: ignore[override]
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store the step; widen the largest reward magnitude seen (``reward_scale="auto"``) and, for the
        episode control, the largest reward; with ``cut_lost_tries``, also add its raw rewards to the
        episodes' returns; where an episode ended, add its boundary to those :meth:`_carried_over_dims` reads.

        Once a reward > 0 has been seen no try can be cut again (``cut_try``), so the bookkeeping stops:
        on CartPole after the first step, which then costs one comparison.
        """
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if dones.any():
            self._observe_boundaries(new_obs, dones, infos)
        raw = reward if self._vec_normalize_env is None else self._vec_normalize_env.get_original_reward()
        if is_auto(self.reward_scale):
            largest = max(map(abs, raw.tolist()))  # a sixth of np.abs(raw).max()'s cost on one env's reward
            if largest > self._largest_reward:
                self._largest_reward = largest
        if self._max_reward > 0.0 or not self._watches_rewards():
            return
        raw = np.asarray(raw, dtype=np.float64).reshape(-1)
        self._max_reward = max(self._max_reward, float(raw.max()))
        if self._max_reward > 0.0 or not self._cuts_tries():
            return
        self._episode_return += raw
        self._episode_steps += 1
        self._try_steps += 1
        ended = np.asarray(dones, dtype=bool).reshape(-1)
        self._episode_return[ended], self._episode_steps[ended], self._try_steps[ended] = 0.0, 0, 0

    def _on_step(self) -> None:
        """A new model at once when the present one's try has lost (``cut_lost_tries``), then SB3's step."""
        # Cheap tests first: on a task that pays rewards > 0 (CartPole) no try is ever cut.
        if self._cuts_tries() and self._max_reward <= 0.0:
            self._cut_tries()
        super()._on_step()

    def _cut_tries(self) -> None:
        """On a task that pays costs, end the present model's tries under way when they have lost.

        Without a time limit a try ends, kept or not, once it has played ``buffer_size`` steps, the
        stack's depth (the paper's episode length): its episode may never end, and a model is judged
        only at the end of its try (:meth:`EpisodeControl.cut_endless_try`). Else an unfrozen try is cut
        once its return has fallen below a published threshold (:meth:`EpisodeControl.cut_try`).
        """
        control = self.episode_control
        assert isinstance(control, EpisodeControl)
        if self._time_limit is None and (steps := int(self._try_steps.max())) >= self.buffer_size:
            self._set_ending([int(np.argmax(self._try_steps))])
            self._on_event(control.cut_endless_try(self._worst_try_return(), steps))
            if self.prior is not None:  # it says as little as a flat episode: it counts toward the map's flip
                self.prior.episodes_ended(1, control.has_span)
        elif not control.frozen:
            event = control.cut_try(self._worst_try_return(), self._max_reward)
            if event is not None:
                self._set_ending([int(np.argmin(self._episode_return - self._try_start))])
                self._on_event(event)

    def _set_ending(self, envs: list[int]) -> None:
        """Mark ``envs`` as the ones whose tries end at this step (read by :meth:`_restart`)."""
        self._ending[:] = False
        self._ending[envs] = True

    def _worst_try_return(self) -> float:
        """The lowest return so far of the present model's tries under way (one per env)."""
        return float(np.min(self._episode_return - self._try_start))

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        last_obs = self._last_obs
        result = super()._setup_learn(*args, **kwargs)
        self._time_limit = self._read_time_limit()  # here: a loaded model gets its env only now
        if self._last_obs is not last_obs or len(self._episode_return) != self.n_envs:
            self._reset_tries()  # SB3 reset the env (or a new env was set): no episode is under way
        self._warn_if_observation_units_move()
        return result

    def _warn_if_observation_units_move(self) -> None:
        """UserWarning when the env rescales the observations by running statistics (``VecNormalize(norm_obs=
        True)``, gymnasium's ``NormalizeObservation``). A warning, not an error: it trains, but poorly.

        Why: each model is built, tried and kept in the units the observations have while it plays; running
        statistics move those units under it. CartPole-v1 under ``VecNormalize(norm_obs=True)`` solved 1 of 6
        seeds, against 10 of 10 raw (docs/research/tuning.md, "Observations in other units, continued").
        """
        vec_normalized = self._vec_normalize_env is not None and self._vec_normalize_env.norm_obs
        wrapped = self.env is not None and any(self.env.env_is_wrapped(NormalizeObservation))
        if vec_normalized or wrapped:
            source = "VecNormalize(norm_obs=True)" if vec_normalized else "gymnasium's NormalizeObservation"
            warnings.warn(
                f"{source} rescales the observations by running statistics, which move under each QIGMN "
                "model while it trains and make it learn poorly: use VecNormalize(norm_obs=False) or raw "
                "observations (obs_range sets the units of unbounded dims)",
                UserWarning,
                stacklevel=3,
            )

    # --------------------------------------------------------------- learning
    def train(self, gradient_steps: int, batch_size: int) -> None:
        super().train(gradient_steps, batch_size)
        if self.episode_control is not None:
            self.logger.record("train/frozen", int(self.episode_control.frozen))
            if self.episode_control.restart_episodes is not None:
                self.logger.record("train/n_restarts", self.episode_control.n_restarts)

    def _learn_stack(self, env_idx: int, stack: StackContents) -> None:
        """One single pass over a popped stack (Algorithm 4's replay, section 5).

        Targets are computed with the model as updated by the newer transitions of the same pass, so
        a reward propagates back through the whole episode in one pass. ``train/td_error`` is
        ``|target - Q(s, a)|`` with ``Q(s, a)`` from the model before the pass.
        """
        if self._stale_stacks[env_idx]:  # the old model's steps (restart_learns_episode=False, or under way)
            self._stale_stacks[env_idx] = False
            self._n_dropped += len(stack.rewards)
            return
        if self.frozen_:
            return
        assert self.igmn is not None
        state_dim = self.policy.state_dim
        states, next_states, actions = self._stack_arrays(stack)
        rewards = stack.rewards
        if self._vec_normalize_env is not None:  # the stack holds raw data, the policy sees normalized
            states = self._vec_normalize_env.normalize_obs(states)
            next_states = self._vec_normalize_env.normalize_obs(next_states)
            rewards = self._vec_normalize_env.normalize_reward(rewards)
        self._observe_rewards(stack.rewards)  # raw: _learned_reward_factor puts them in the learned units
        self._observe_states(states, next_states)  # the states' units, as the model reads them
        self._observe_transitions(states, actions, next_states)
        if self.separate_q_rate:
            self._set_q_rate()
        n = len(actions)
        discount = self.gamma * (~stack.terminated)
        q_before = self.policy.q_values(states)[np.arange(n), actions]
        # With a prior the bootstrap uses the full Q (IGMN + prior) and the IGMN learns the residual.
        prior_now = prior_next = None
        if self.prior_weights_ is not None:
            prior_now, prior_next = self.policy.prior_values(states), self.policy.prior_values(next_states)
        x = np.full((n, state_dim + self.policy.n_actions), np.nan)
        x[:, :state_dim] = states
        if self._unlearned_dims is not None:  # missing entries: the model learns nothing from them (_new_model)
            x[:, np.flatnonzero(self._unlearned_dims)] = np.nan
        targets = np.empty(n)
        recall, learn = self.igmn.recall, self.igmn.learn
        for i in range(n):
            # States were checked finite when stored; only the target can still go bad (diverging Q).
            q_next = recall(next_states[i], state_dim, check_input=False)
            if prior_next is not None:
                q_next = q_next + prior_next[i]
            target = self._q_target(rewards[i], discount[i], q_next)
            targets[i] = target
            x[i, state_dim + actions[i]] = target if prior_now is None else target - prior_now[i, actions[i]]
            learn(x[i], check_input=False)
        self._n_updates += n
        self._last_td_error = float(np.mean(np.abs(targets - q_before)))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/td_error", self._last_td_error)
        self.logger.record("igmn/n_components", self.igmn.n_components_)
        self.logger.record("igmn/components_created", self.igmn.n_created_)

    def _q_target(self, reward: float, discount: float, q_next: np.ndarray) -> float:
        """The Q-learning target ``r + gamma max_a' Q(s', a')``, clipped to ``q_clip``.

        Override it to try another target (an experiment subclasses QIGMN instead of copying the pass).

        :param reward: the transition's reward
        :param discount: ``gamma``, or 0 when the episode terminated (no bootstrap)
        :param q_next: Q-values of the next state, shape (n_actions,), prior included
        """
        target = float(reward + discount * q_next.max())
        bounds = self._return_bounds() if is_auto(self.q_clip) else self.q_clip
        if bounds is not None:
            target = min(max(target, bounds[0]), bounds[1])
        if not math.isfinite(target):
            raise ValueError(f"non-finite Q-learning target {target} at step {self.num_timesteps}: Q diverged")
        return target

    def _set_q_rate(self) -> None:
        """The paper's separate alpha of the Q dims, from ``learning_rate`` (a schedule of the progress)."""
        assert self.igmn is not None
        alpha = float(self.lr_schedule(self._current_progress_remaining))
        IGMN._check_alpha(alpha)  # before any update: a bad schedule leaves the model as it was
        self.igmn.alpha = alpha
        self.logger.record("train/learning_rate", alpha)
