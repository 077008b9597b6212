"""Q-IGMN: Q-learning with an Incremental Gaussian Mixture Network as function approximator.

Paper: Pinto, "Fast Reinforcement Learning with Incremental Gaussian Mixture
Models" (``shared/paper``), Algorithm 4 and section 5.
"""

from __future__ import annotations

import inspect
import math
from collections import deque
from collections.abc import Sequence
from typing import Any, ClassVar, Literal, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv

from sb3_qigmn.buffers import LIFOReplayBuffer, ReplayOrder, StackContents
from sb3_qigmn.igmn import IGMN, all_finite, is_finite_real
from sb3_qigmn.planning import GridPlanner
from sb3_qigmn.policies import IGMNPolicy, check_spaces

__all__ = ["QIGMN"]

SelfQIGMN = TypeVar("SelfQIGMN", bound="QIGMN")

# A bound at or beyond this magnitude is treated as "unbounded" (some envs use
# float32 max instead of inf).
_UNBOUNDED = 1e30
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
    "v_min": "use QIGMN(v_min=...)",
    "sp_min": "use QIGMN(sp_min=...)",
}
# GridPlanner arguments that QIGMN sets from the env and its own gamma.
_PLANNER_KWARGS_SET_BY_QIGMN = dict.fromkeys(
    ("low", "high", "n_actions", "gamma"),
    "QIGMN sets it from the observation space, the action space or QIGMN(gamma=...)",
)
# Levers of the Q-learning path that planner_kwargs replaces, each with the value that means "off".
_OFF_WITH_PLANNER = {
    "prior_scale": 0.0,
    "prior_features": None,
    "exploration": "epsilon",
    "freeze_threshold": None,
    "restart_episodes": None,
    "exploration_hold_mu": None,
}


def _check_option_keys(name: str, options: dict[str, Any], target: type, label: str, set_here: dict[str, str]) -> None:
    """ValueError for a key of the ``name`` dict that ``target.__init__`` does not take or that QIGMN sets.

    :param label: the target as the message names it ("an IGMN")
    :param set_here: keys QIGMN sets itself, each with the hint the message gives
    """
    accepted = set(inspect.signature(target.__init__).parameters) - {"self"}
    for key in options:
        if key in set_here:
            raise ValueError(f"{name} key {key!r} is set by QIGMN itself: {set_here[key]}")
        if key not in accepted:
            allowed = sorted(accepted - set_here.keys())
            raise ValueError(f"{name} key {key!r} is not {label} argument; {name} takes {allowed}")


def _bounded_dims(space: spaces.Box) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flattened ``low`` and ``high`` (float64) and a mask of the dims with both bounds finite and below 1e30."""
    low = space.low.astype(np.float64).reshape(-1)
    high = space.high.astype(np.float64).reshape(-1)
    bounded = np.isfinite(low) & np.isfinite(high) & (np.abs(low) < _UNBOUNDED) & (np.abs(high) < _UNBOUNDED)
    return low, high, bounded


def _resolve_policy_and_env(
    policy: str | type[BasePolicy] | GymEnv, env: GymEnv | str | None, aliases: dict[str, type[BasePolicy]]
) -> tuple[str | type[BasePolicy], GymEnv | str | None]:
    """Accept ``QIGMN(env)``, ``QIGMN("IGMNPolicy", env)`` and ``QIGMN(env=..., policy=...)``.

    A first argument that is an environment, or a string that is not a policy
    alias, is the environment (with the default policy).  A policy *class*
    (as ``load()`` passes) is always a policy, and ``env=None`` is allowed.
    """
    if isinstance(policy, (gym.Env, VecEnv)):
        if env is not None:
            raise TypeError("QIGMN got an environment as `policy` and another as `env`")
        return "IGMNPolicy", policy
    if isinstance(policy, str) and policy not in aliases:
        if env is not None:
            raise ValueError(f"Policy {policy!r} unknown: QIGMN's policy is 'IGMNPolicy'")
        return "IGMNPolicy", policy
    return policy, env


class QIGMN(OffPolicyAlgorithm):
    """Q-IGMN: Q-learning on a joint IGMN of [state, Q_1..Q_|A|].

    Acting: Q-values are recalled from the state (Gaussian-mixture regression),
    epsilon-greedy.  Learning: transitions are pushed on a per-env stack; when
    the stack is full or the episode ends it is popped newest-first and each
    transition is learned exactly once, as the vector
    ``[s, NaN.., r + gamma max_a' Q(s', a'), NaN..]`` with the target in the
    slot of the *taken* action (the paper's pseudo-code uses the next greedy
    action's slot; this is standard Q-learning).  No bootstrap on termination,
    bootstrap on time-limit truncation.

    :param policy: ``"IGMNPolicy"`` (the default), or the environment itself:
        ``QIGMN("CartPole-v1")``.
    :param env: the environment (gymnasium env, VecEnv or registered id);
        ``None`` only for loading.
    :param learning_rate: the paper's alpha: rate ``w = p(j|x) * alpha`` of the
        Q dimensions, in [0, 1); a float or a schedule of the progress
        remaining (1 -> 0), like every SB3 learning rate.
    :param buffer_size: depth of each env's stack (the paper: the episode length).
    :param gamma: discount factor.
    :param exploration_fraction: fraction of training over which epsilon
        goes linearly from ``exploration_initial_eps`` to ``exploration_final_eps``.
    :param exploration_initial_eps: initial probability of a random action.
    :param exploration_final_eps: final probability of a random action.
    :param beta: IGMN novelty level in (0, 1]: a component is created when the
        point lies outside the ``1 - beta`` chi-squared region of every component.
    :param delta: initial std of a component along each observation dim, as a
        fraction of that dim's range (``sigma_ini_i = delta * range_i``).
    :param obs_range: per-dim ranges to use instead of the observation space's
        ``high - low``.
    :param unbounded_range: range used for dims whose bounds are infinite
        (|bound| >= 1e30) when ``obs_range`` is not given.
    :param q_init: initial Q-value: the Q entries of the empty model and of a
        first component; > 0 is optimistic.
    :param q_std_ini: initial std of a component along each Q dim.
    :param separate_q_rate: use ``learning_rate`` for the Q dims (paper's
        mountain-car variant); if False every dim uses the IGMN rate p/sp.
    :param novelty: ``"all"`` observed dims (paper) or ``"state"`` dims only
        enter the component-creation test.
    :param posterior: the posteriors of an update come from ``"all"`` observed
        dims (paper) or from the ``"state"`` only, as in recall (then a target
        never picks which component learns it).
    :param max_components: cap on the number of components (None: no cap).
    :param v_min: pruning age (with ``sp_min``); None disables pruning (paper: no pruning in RL).
    :param sp_min: pruning posterior-sum threshold.
    :param freeze_threshold: paper's early-stopping trick: once the mean of the
        last ``freeze_window`` training returns reaches it, exploration stops
        and the IGMN is no longer updated (alpha and creation at 0). None: off.
    :param freeze_window: number of training episodes in that mean.
    :param unfreeze_threshold: beyond the paper: once frozen, learning (and the exploration
        schedule) resume when the mean of the last ``freeze_window`` training returns falls below
        it; it must lie below ``freeze_threshold``. None (default): a freeze is final, as in the paper.
    :param unfreeze_margin: beyond the paper: once frozen, learning also resumes when the mean of the
        ``n`` training returns played since the freeze falls below ``freeze_threshold -
        unfreeze_margin / sqrt(n)``. The bar starts low, so a few bad episodes do not thaw a policy
        that holds on average, and rises towards ``freeze_threshold``, so a policy frozen on one lucky
        episode that averages below it is caught in the end (docs/tuning.md, Acrobot). The episode
        that froze the model is not in the mean: it was chosen for being good. Needs
        ``freeze_threshold``. None (default): off.
    :param restart_episodes: beyond the paper: when this many training episodes in a row end with the
        model not frozen, the estimator is discarded and a new one is built (exploration keeps its
        schedule; the episode just ended is learned into the new one, unless ``restart_learns_episode``
        is False). A frozen episode resets the count. Needs ``freeze_threshold``. None (default):
        never restart.
    :param restart_learns_episode: beyond the paper: whether the model built at a restart learns
        the stacks under way (the episode that ended the old model) before it acts. True (default,
        the CartPole configs): it does. False: they are dropped, so a new model plays its prior
        alone and is frozen, if it is, on the policy that scored. On Acrobot, after a goal-reaching
        episode learned into it, a new model's first episode reached the goal 11% of the time,
        against 50% after a failed one (docs/tuning.md, the sixteenth sweep).
    :param replay_order: order of the single pass: ``"lifo"`` (paper), ``"fifo"``, ``"random"``.
    :param q_clip: ``(low, high)`` bounds for the Q-learning targets, e.g.
        ``(r_min / (1 - gamma), r_max / (1 - gamma))``: guards against the
        divergence of Q-learning with function approximation (extrapolated
        Q-values feeding back into their own targets). None: no clipping.
    :param exploration: ``"epsilon"``: epsilon-greedy on the recalled Q-values.
        ``"thompson"``: act greedily on a sample from the conditional Gaussian of
        the Q-values given the state (mean and covariance from recall, mixture
        covariance included), with epsilon-greedy on top; the spread shrinks as
        the components learn, so exploration fades where the model is sure.
    :param thompson_scale: temperature of ``"thompson"``: the sample is
        ``mean + thompson_scale * L z`` with ``cov = L L^T``, i.e. drawn from
        ``N(mean, thompson_scale**2 cov)``; 1 is plain Thompson sampling, 0 is greedy.
    :param exploration_hold_mu: beyond the paper: temporally-extended epsilon-greedy
        ("ez-greedy", Dabney et al. 2021). When epsilon fires, the random action is held
        for ``n ~ Zeta(exploration_hold_mu)`` steps (``n >= 1``, heavy-tailed; smaller mu holds
        longer) or until the episode ends. Must be > 1. None (default): plain epsilon-greedy,
        a new draw every step.
    :param prior_scale: beyond the paper: a randomized prior function (Osband et al. 2018). The
        agent acts on and bootstraps from ``Q(s, a) = Q_igmn(s, a) + W_a . s`` over the raw
        observation, with ``W`` (n_actions, state_dim) drawn from ``N(0, prior_scale**2)`` when the
        model is built and at every restart, and the IGMN learns the residual ``target - W_a . s``.
        A fresh IGMN recalls the same Q for every action (so its greedy policy repeats one action);
        with the prior every new model starts as a different random linear policy. 0 (default): off.
    :param prior_features: beyond the paper: indices into the flattened observation that the
        prior reads; ``W``'s other columns are zero (drawn, then zeroed, so the chosen columns get
        the same draws as the full prior). A hand choice of features: on Acrobot, the first joint's
        velocity (dim 4) makes every new model a bang-bang policy on the sign of the swing, with a
        random order of the three torques (docs/tuning.md, the sixteenth sweep). Needs
        ``prior_scale > 0``. None (default): every dim.
    :param igmn_kwargs: further :class:`~sb3_qigmn.IGMN` options (``covariance_update``,
        ``min_shrink``, ``variance_floor``, ``merge_threshold`` (applied after every stack), and
        ``missing_covariance`` / ``covariance_rate``, which default here to ``"impute"`` /
        ``"min"``: see docs/design.md). Keys that QIGMN derives from its own arguments
        (``max_components``, ``mean_ini``, ``sigma_ini``, ...) raise a ValueError.
    :param planner_kwargs: beyond the paper: model-based Q-values. When given (a dict, ``{}`` for the
        defaults), no Q-IGMN is built; instead one IGMN per action learns the dynamics (the state's
        change given the state), and the Q-values the agent acts on are planned by value iteration on
        a grid over that model, with R-max exploration (:class:`~sb3_qigmn.planning.GridPlanner`, whose
        options the dict holds; QIGMN sets its bounds from the observation space and its ``gamma``).
        For low-dimensional bounded states (MountainCar-v0). The Q-learning options (``delta``, ``beta``,
        ``learning_rate``, ``q_*``, ``igmn_kwargs``...) are then unused; the levers built on the Q-IGMN
        (prior, Thompson, freeze, restart, held exploration) raise a ValueError. None (default): Q-IGMN.
    :param stats_window_size: window of the rollout/* logging means.
    :param tensorboard_log: the log location for tensorboard (if None, no logging).
    :param policy_kwargs: extra arguments for the policy (it takes none of its own).
    :param verbose: 0 silent, 1 info, 2 debug.
    :param seed: seed of the pseudo-random generators (two runs with the same seed are identical).
    :param device: torch device; the policy has no torch parameters, so "cpu".
    :param _init_setup_model: whether to build the model at construction.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"IGMNPolicy": IGMNPolicy}
    policy: IGMNPolicy
    replay_buffer: LIFOReplayBuffer
    exploration_schedule: Schedule

    def __init__(
        self,
        policy: str | type[IGMNPolicy] | GymEnv = "IGMNPolicy",
        env: GymEnv | str | None = None,
        learning_rate: float | Schedule = 0.5,
        buffer_size: int = 500,
        gamma: float = 0.99,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 0.1,
        exploration_final_eps: float = 0.0,
        beta: float = 0.3,
        delta: float = 0.05,
        obs_range: Sequence[float] | None = None,
        unbounded_range: float = 2.0,
        q_init: float = 0.0,
        q_std_ini: float = 10.0,
        separate_q_rate: bool = True,
        novelty: Literal["all", "state"] = "state",
        posterior: Literal["all", "state"] = "state",
        max_components: int | None = None,
        v_min: float | None = None,
        sp_min: float | None = None,
        freeze_threshold: float | None = None,
        freeze_window: int = 100,
        unfreeze_threshold: float | None = None,
        unfreeze_margin: float | None = None,
        restart_episodes: int | None = None,
        restart_learns_episode: bool = True,
        replay_order: ReplayOrder = "lifo",
        q_clip: Sequence[float] | None = None,
        exploration: Literal["epsilon", "thompson"] = "epsilon",
        thompson_scale: float = 1.0,
        exploration_hold_mu: float | None = None,
        prior_scale: float = 0.0,
        prior_features: Sequence[int] | None = None,
        igmn_kwargs: dict[str, Any] | None = None,
        planner_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        policy, env = _resolve_policy_and_env(policy, env, self.policy_aliases)
        self._check_hyperparameters(locals())
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=0,  # the stack is learned as soon as it is ready
            batch_size=1,  # unused: every transition is learned once
            tau=1.0,
            gamma=gamma,
            train_freq=(1, "step"),  # check the stacks after every env step
            gradient_steps=1,
            action_noise=None,
            replay_buffer_class=LIFOReplayBuffer,
            replay_buffer_kwargs={"order": replay_order},
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=None,  # checked below, with a TypeError that names the space
            support_multi_env=True,
        )
        if self.env is not None:
            try:
                check_spaces(self.observation_space, self.action_space)
            except TypeError:
                self.env.close()
                raise
            self._check_prior_features(prior_features)
        self.exploration_fraction = exploration_fraction
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.beta = beta
        self.delta = delta
        self.obs_range = obs_range
        self.unbounded_range = unbounded_range
        self.q_init = q_init
        self.q_std_ini = q_std_ini
        self.separate_q_rate = separate_q_rate
        self.novelty = novelty
        self.posterior = posterior
        self.max_components = max_components
        self.v_min = v_min
        self.sp_min = sp_min
        self.freeze_threshold = freeze_threshold
        self.freeze_window = freeze_window
        self.unfreeze_threshold = unfreeze_threshold
        self.unfreeze_margin = unfreeze_margin
        # Training returns played frozen since the last freeze (kept only with unfreeze_margin).
        self._spell_returns: list[float] = []
        self.restart_episodes = restart_episodes
        self.restart_learns_episode = restart_learns_episode
        # Per env: the stack under way holds the old model's steps and is dropped (restart_learns_episode).
        self._stale_stacks = np.zeros(0, dtype=bool)
        self.n_restarts_ = 0
        self._episodes_unfrozen = 0  # training episodes in a row that ended not frozen (restart_episodes)
        self.replay_order = replay_order
        self.q_clip = q_clip  # made a float tuple in _setup_model, which load() runs too
        self.exploration = exploration
        self.thompson_scale = thompson_scale
        self.exploration_hold_mu = exploration_hold_mu
        # Per-env state of ez-greedy: the held random action and the steps it has left (0: none held).
        self._held_action: np.ndarray | None = None
        self._held_steps: np.ndarray | None = None
        self.prior_scale = float(prior_scale)
        self.prior_features = prior_features  # made an int tuple in _setup_model, as q_clip
        self.prior_weights_: np.ndarray | None = None  # W of prior_scale, (n_actions, state_dim); None: off
        self.igmn_kwargs = dict(igmn_kwargs or {})
        self.planner_kwargs = None if planner_kwargs is None else dict(planner_kwargs)
        self.planner: GridPlanner | None = None
        self.exploration_rate = 0.0
        self.frozen_ = False
        self.igmn: IGMN | None = None
        self._train_returns: deque[float] = deque(maxlen=freeze_window)
        self._last_td_error = float("nan")
        if _init_setup_model:
            self._setup_model()

    @staticmethod
    def _check_hyperparameters(params: dict[str, Any]) -> None:
        """ValueError naming the first bad hyperparameter (before any env is built)."""
        checks = {
            "gamma": 0.0 <= params["gamma"] <= 1.0,
            "exploration_fraction": 0.0 <= params["exploration_fraction"] <= 1.0,
            "exploration_initial_eps": 0.0 <= params["exploration_initial_eps"] <= 1.0,
            "exploration_final_eps": 0.0 <= params["exploration_final_eps"] <= 1.0,
            "beta": 0.0 < params["beta"] <= 1.0,
            "delta": params["delta"] > 0.0 and np.isfinite(params["delta"]),
            "unbounded_range": params["unbounded_range"] > 0.0 and np.isfinite(params["unbounded_range"]),
            "q_std_ini": params["q_std_ini"] > 0.0 and np.isfinite(params["q_std_ini"]),
            "q_init": bool(np.isfinite(params["q_init"])),
            "buffer_size": isinstance(params["buffer_size"], (int, np.integer)) and params["buffer_size"] >= 1,
            "freeze_window": isinstance(params["freeze_window"], (int, np.integer)) and params["freeze_window"] >= 1,
            "novelty": params["novelty"] in ("all", "state"),
            "posterior": params["posterior"] in ("all", "state"),
            "replay_order": params["replay_order"] in ("lifo", "fifo", "random"),
            "exploration": params["exploration"] in ("epsilon", "thompson"),
            "thompson_scale": params["thompson_scale"] >= 0.0 and np.isfinite(params["thompson_scale"]),
            "restart_learns_episode": isinstance(params["restart_learns_episode"], (bool, np.bool_)),
            "prior_scale": is_finite_real(params["prior_scale"]) and params["prior_scale"] >= 0.0,
        }
        unfreeze = params["unfreeze_threshold"]
        if unfreeze is not None:
            # Below the freeze threshold, or the model would freeze and unfreeze on the same mean.
            freeze = params["freeze_threshold"]
            checks["unfreeze_threshold"] = bool(np.isfinite(unfreeze)) and freeze is not None and unfreeze < freeze
        margin = params["unfreeze_margin"]
        if margin is not None:
            # The bar is freeze_threshold - margin / sqrt(n): without a freeze rule there is no bar.
            checks["unfreeze_margin"] = (
                is_finite_real(margin) and margin >= 0.0 and params["freeze_threshold"] is not None
            )
        features = params["prior_features"]
        if features is not None:
            # Distinct non-negative ints; the upper bound needs the env (_check_prior_features).
            checks["prior_features"] = (
                isinstance(features, (Sequence, np.ndarray))
                and len(features) > 0
                and all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) and i >= 0 for i in features)
                and len(set(features)) == len(features)
            )
        restart = params["restart_episodes"]
        if restart is not None:
            # Without a freeze rule nothing ever resets the count: the model would restart every N episodes.
            checks["restart_episodes"] = (
                isinstance(restart, (int, np.integer)) and restart >= 1 and params["freeze_threshold"] is not None
            )
        hold = params["exploration_hold_mu"]
        if hold is not None:
            # numpy's zeta sampler needs an exponent above 1 (the distribution is not normalisable at 1).
            checks["exploration_hold_mu"] = isinstance(hold, (int, float)) and bool(np.isfinite(hold)) and hold > 1.0
        q_clip = params["q_clip"]
        if q_clip is not None:
            checks["q_clip"] = len(q_clip) == 2 and bool(np.all(np.isfinite(q_clip))) and q_clip[0] < q_clip[1]
        lr = params["learning_rate"]
        if not callable(lr):
            checks["learning_rate"] = 0.0 <= lr < 1.0
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"invalid QIGMN hyperparameter {name}={params[name]!r}")
        if features is not None and params["prior_scale"] == 0.0:
            raise ValueError(
                f"invalid QIGMN hyperparameter prior_features={features!r}: it selects the dims the prior "
                "reads, and the prior is off (prior_scale=0); set prior_scale > 0"
            )
        QIGMN._check_igmn_kwargs(params["igmn_kwargs"] or {})
        if params["planner_kwargs"] is not None:
            QIGMN._check_planner_kwargs(params)

    @staticmethod
    def _check_planner_kwargs(params: dict[str, Any]) -> None:
        """ValueError for a ``planner_kwargs`` key GridPlanner does not take, or a Q-IGMN lever set beside it."""
        planner_kwargs = params["planner_kwargs"]
        if not isinstance(planner_kwargs, dict):
            raise ValueError(f"planner_kwargs must be a dict of GridPlanner options, got {planner_kwargs!r}")
        _check_option_keys("planner_kwargs", planner_kwargs, GridPlanner, "a GridPlanner", _PLANNER_KWARGS_SET_BY_QIGMN)
        for name, off in _OFF_WITH_PLANNER.items():
            if params[name] != off:
                raise ValueError(
                    f"QIGMN hyperparameter {name}={params[name]!r} acts on the Q-IGMN, which planner_kwargs "
                    f"replaces: leave it at {off!r} or drop planner_kwargs (rl_zoo3's -optimize draws the "
                    "Q-learning search space, which a planner_kwargs config cannot take)"
                )
        if params["igmn_kwargs"]:
            raise ValueError(
                "igmn_kwargs configure the Q-IGMN, which planner_kwargs replaces: put the dynamics models' "
                "IGMN options in planner_kwargs['igmn_kwargs']"
            )

    def _check_prior_features(self, features: Sequence[int] | None) -> None:
        """ValueError (env closed) when a ``prior_features`` index is past the observation's last dim."""
        if features is None or self.env is None:
            return
        state_dim = int(np.prod(self.observation_space.shape))  # type: ignore[arg-type]
        if max(features) >= state_dim:
            self.env.close()
            raise ValueError(
                f"invalid QIGMN hyperparameter prior_features={list(features)!r}: the observation has "
                f"{state_dim} dims (indices 0 to {state_dim - 1})"
            )

    @staticmethod
    def _check_igmn_kwargs(igmn_kwargs: dict[str, Any]) -> None:
        """ValueError for an ``igmn_kwargs`` key that IGMN does not take or that QIGMN sets itself.

        Without it the mistake surfaces as a TypeError from inside ``_setup_model`` (or, for a
        misspelt key, only when the estimator is built), which names neither the cause nor the fix.
        """
        _check_option_keys("igmn_kwargs", igmn_kwargs, IGMN, "an IGMN", _IGMN_KWARGS_SET_BY_QIGMN)

    # ------------------------------------------------------------------ setup
    def _setup_model(self) -> None:
        super()._setup_model()
        if self.planner_kwargs is None and self.igmn is None:  # load() restores the estimator: keep it
            self.igmn = self._build_estimator()
        if self.planner_kwargs is not None and self.planner is None:  # likewise the planner
            self.planner = self._build_planner()
        self.replay_buffer.seed(self.seed)
        self._stale_stacks = np.zeros(self.n_envs, dtype=bool)  # a new (or loaded) buffer holds no stacks
        # Tuples, here rather than in __init__: load() skips __init__ and hands back SB3's JSON lists.
        if self.prior_features is not None:
            self.prior_features = tuple(int(i) for i in self.prior_features)
        if self.q_clip is not None:
            self.q_clip = (float(self.q_clip[0]), float(self.q_clip[1]))
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        if self.planner is not None:
            self.policy.set_planner(self.planner)
            return
        assert self.igmn is not None
        if self.prior_weights_ is None:  # load() restores it too
            self.prior_weights_ = self._draw_prior()
        self.policy.set_estimator(self.igmn, self.prior_weights_)

    def _build_planner(self) -> GridPlanner:
        """The GridPlanner of ``planner_kwargs`` over the observation box (ValueError if it is unbounded)."""
        assert isinstance(self.observation_space, spaces.Box) and self.planner_kwargs is not None
        low, high, bounded = _bounded_dims(self.observation_space)
        unbounded = np.flatnonzero(~bounded)
        if unbounded.size:
            raise ValueError(
                f"planner_kwargs needs a bounded observation space: dims {unbounded.tolist()} of "
                f"{self.observation_space} are unbounded (wrap the env to clip them, or drop planner_kwargs)"
            )
        return GridPlanner(low, high, self.policy.n_actions, self.gamma, **self.planner_kwargs)

    def _draw_prior(self) -> np.ndarray | None:
        """``W`` of ``prior_scale``, shape (n_actions, state_dim), from the seeded global numpy RNG."""
        if self.prior_scale == 0.0:
            return None
        weights = np.random.standard_normal((self.policy.n_actions, self.policy.state_dim)) * self.prior_scale
        if self.prior_features is not None:
            # Zeroed after the draw, so the RNG stream (and later draws) match the full prior's.
            unread = np.ones(self.policy.state_dim, dtype=bool)
            unread[list(self.prior_features)] = False  # a tuple would index dims, not entries
            weights[:, unread] = 0.0
        return weights

    def _observation_ranges(self) -> np.ndarray:
        """Per-dim range of the state: ``obs_range``, else ``high - low``, else ``unbounded_range``."""
        assert isinstance(self.observation_space, spaces.Box)
        state_dim = int(np.prod(self.observation_space.shape))
        if self.obs_range is not None:
            ranges = np.asarray(self.obs_range, dtype=np.float64).reshape(-1)
            if ranges.shape != (state_dim,) or not np.all(np.isfinite(ranges) & (ranges > 0)):
                raise ValueError(f"obs_range must be {state_dim} positive finite numbers, got {self.obs_range!r}")
            return ranges
        low, high, bounded = _bounded_dims(self.observation_space)
        return np.where(bounded & (high > low), high - low, self.unbounded_range)

    def _build_estimator(self) -> IGMN:
        """The joint IGMN over x = [state (S), Q (A)]."""
        state_dim, n_actions = self.policy.state_dim, self.policy.n_actions
        sigma_ini = np.concatenate([self.delta * self._observation_ranges(), np.full(n_actions, self.q_std_ini)])
        q_dims = np.arange(state_dim, state_dim + n_actions)
        return IGMN(
            state_dim + n_actions,
            sigma_ini,
            self.beta,
            novelty_dims=np.arange(state_dim) if self.novelty == "state" else None,
            posterior_dims=np.arange(state_dim) if self.posterior == "state" else None,
            alpha_dims=q_dims if self.separate_q_rate else None,
            alpha=float(self.lr_schedule(1.0)) if self.separate_q_rate else 0.1,
            mean_ini=np.concatenate([np.zeros(state_dim), np.full(n_actions, self.q_init)]),
            max_components=self.max_components,
            v_min=self.v_min,
            sp_min=self.sp_min,
            # Q-learning defaults (docs/design.md): online-EM imputation of the untaken actions' Q, and the
            # covariance at the smaller rate so alpha moves only the Q means; igmn_kwargs overrides them.
            **{"missing_covariance": "impute", "covariance_rate": "min", **self.igmn_kwargs},
        )

    @property
    def n_components_(self) -> int:
        """Gaussian components: the Q-IGMN's, or with ``planner_kwargs`` the dynamics models' together."""
        if self.planner is not None:
            return self.planner.n_components_
        return 0 if self.igmn is None else self.igmn.n_components_

    # ----------------------------------------------------------------- acting
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy action (``deterministic=True``), else Thompson and/or epsilon-greedy, one draw per env."""
        if not deterministic and self.exploration == "thompson" and not self.frozen_:
            actions, state = self._thompson_actions(observation), state
        else:
            actions, state = self.policy.predict(observation, state, episode_start, deterministic)
        if deterministic or self.exploration_rate <= 0.0:
            # A hold in progress is left alone: a greedy call (an EvalCallback's, say) must not end the
            # training episode's hold, and a hold always ends with its episode (_store_transition).
            return actions, state
        flat = np.atleast_1d(actions).copy()
        if self.exploration_hold_mu is None:
            explore = np.random.rand(len(flat)) < self.exploration_rate
            if explore.any():
                flat[explore] = np.random.randint(self.policy.n_actions, size=int(explore.sum()))
        else:
            flat = self._held_random_actions(flat)
        return (flat if np.ndim(actions) else flat[0]), state

    def _held_random_actions(self, actions: np.ndarray) -> np.ndarray:
        """ez-greedy: replace ``actions`` (n_envs,) by each env's held random action, if it holds one.

        An env that holds none starts one with probability epsilon: a uniform action and a
        duration from Zeta(mu), counted down one per call (one call per env step in training).
        """
        n = len(actions)
        if self._held_steps is None or self._held_steps.shape != (n,):
            self._held_action = np.zeros(n, dtype=actions.dtype)
            self._held_steps = np.zeros(n, dtype=np.int64)
        assert self._held_action is not None
        start = (self._held_steps <= 0) & (np.random.rand(n) < self.exploration_rate)
        if start.any():
            k = int(start.sum())
            self._held_action[start] = np.random.randint(self.policy.n_actions, size=k)
            self._held_steps[start] = np.random.zipf(self.exploration_hold_mu, size=k)
        holding = self._held_steps > 0
        out = actions.copy()
        out[holding] = self._held_action[holding]
        self._held_steps[holding] -= 1
        return out

    def _thompson_actions(self, observation: np.ndarray) -> np.ndarray:
        """argmax of one sample of the Q-values from their conditional Gaussian given the state."""
        assert self.igmn is not None
        obs = np.asarray(observation)
        vectorized = obs.ndim > len(self.observation_space.shape)
        states = obs.reshape(-1, self.policy.state_dim).astype(np.float64)
        if not np.isfinite(states).all():
            raise ValueError("observation contains NaN or inf")
        mean, cov = self.igmn.recall(states, self.policy.state_dim, return_cov=True, check_input=False)
        if self.prior_weights_ is not None:  # the prior shifts the Q means, not their spread
            mean = mean + self.policy.prior_values(states)
        # A sample N(mean, cov) per state, through the Cholesky factor (cov is PD; jitter guards rounding).
        jitter = (
            1e-9 * np.eye(self.policy.n_actions) * np.maximum(np.trace(cov, axis1=1, axis2=2), 1e-12)[:, None, None]
        )
        chol = np.linalg.cholesky(cov + jitter)
        noise = np.einsum("nij,nj->ni", chol, np.random.standard_normal(mean.shape))
        sample = mean + self.thompson_scale * noise
        actions = np.argmax(sample, axis=1)
        return actions if vectorized else actions[0]

    def _on_step(self) -> None:
        """Update epsilon from its schedule (0 once frozen), as DQN does."""
        self.exploration_rate = 0.0 if self.frozen_ else self.exploration_schedule(self._current_progress_remaining)
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    # ------------------------------------------------------ storing, checking
    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        result = super()._setup_learn(*args, **kwargs)
        if self._last_obs is not None and not np.all(np.isfinite(self._last_obs)):
            raise ValueError("env.reset() returned a non-finite observation (NaN or inf)")
        if self.planner is not None and self._vec_normalize_env is not None and self._vec_normalize_env.norm_obs:
            # The planner's grid spans the observation space's bounds, which normalized observations ignore.
            raise ValueError(
                "planner_kwargs needs raw observations: use VecNormalize(norm_obs=False) or no VecNormalize"
            )
        return result

    def _store_transition(
        self,
        replay_buffer: LIFOReplayBuffer,  # type: ignore[override]
        buffer_action: np.ndarray,
        new_obs: np.ndarray,  # type: ignore[override]
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Refuse non-finite data before it reaches the stack, naming the step and env."""
        # The per-env test only when an episode ended (its terminal observation is in infos) or the
        # step's arrays are not all finite: all_finite is one reduction per array in the common case.
        if dones.any() or not all_finite(new_obs, reward):
            self._check_finite_transition(new_obs, reward, dones, infos)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if self._held_steps is not None and self._held_steps.shape == dones.shape:
            self._held_steps[dones.astype(bool)] = 0  # a held action ends with its episode

    def _check_finite_transition(
        self, new_obs: np.ndarray, reward: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]
    ) -> None:
        """Raise a ValueError naming the env whose next (or terminal) observation or reward is not finite."""
        for i in range(len(dones)):
            obs_i = infos[i].get("terminal_observation") if dones[i] else None
            obs_i = new_obs[i] if obs_i is None else obs_i
            if not (np.all(np.isfinite(obs_i)) and np.isfinite(reward[i])):
                what = "reward" if np.all(np.isfinite(obs_i)) else "observation"
                raise ValueError(
                    f"env {i} returned a non-finite {what} (NaN or inf) at step {self.num_timesteps}: "
                    f"observation={np.asarray(obs_i).tolist()}, reward={float(reward[i])}. The transition was "
                    "not stored; the model is unchanged (wrap the env in VecCheckNan to find the cause)."
                )

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        """Keep the training returns of the freeze rule (paper: early stopping at a reward threshold)."""
        super()._update_info_buffer(infos, dones)
        n_ended = 0
        for info in infos:
            episode = info.get("episode")
            if episode is not None:
                self._train_returns.append(float(episode["r"]))
                if self.frozen_ and self.unfreeze_margin is not None:  # the spell unfreeze_margin judges
                    self._spell_returns.append(float(episode["r"]))
                n_ended += 1
        if n_ended:  # the rule reads only the returns, which change only when an episode ends
            self._update_freeze()
        self._count_for_restart(n_ended)

    def _update_freeze(self) -> None:
        """Freeze on the mean of the last ``freeze_window`` training returns; thaw on the last
        ``_thaw_window`` (``unfreeze_threshold``) or on the spell's mean (``unfreeze_margin``)."""
        if self.freeze_threshold is None:
            return
        if not self.frozen_:
            mean_return = self._mean_of_last(self.freeze_window)
            if mean_return is not None and mean_return >= self.freeze_threshold:
                self.frozen_ = True
                self.exploration_rate = 0.0  # (the spell is empty: only the thaw below ends one)
                if self.verbose >= 1:
                    print(f"QIGMN: frozen at step {self.num_timesteps} (mean return {mean_return:.1f})")
            return
        reason = None
        if self.unfreeze_threshold is not None:
            mean_return = self._mean_of_last(self._thaw_window)
            if mean_return is not None and mean_return < self.unfreeze_threshold:
                reason = f"mean return {mean_return:.1f} of the last {self._thaw_window}"
        if reason is None and self.unfreeze_margin is not None and self._spell_returns:
            n = len(self._spell_returns)
            spell_mean = float(np.mean(self._spell_returns))
            if spell_mean < self.freeze_threshold - self.unfreeze_margin / np.sqrt(n):
                reason = f"mean return {spell_mean:.1f} of the {n} played frozen"
        if reason is not None:
            self.frozen_ = False  # the frozen policy stopped holding up: learn again
            self._spell_returns = []
            if self.verbose >= 1:
                print(f"QIGMN: unfrozen at step {self.num_timesteps} ({reason})")

    @property
    def _thaw_window(self) -> int:
        """Training returns in the thaw's mean: ``freeze_window`` (benchmarks/thaw_levers.py overrides it)."""
        return self.freeze_window

    def _mean_of_last(self, window: int) -> float | None:
        """Mean of the last ``window`` training returns; None while fewer episodes have ended."""
        if len(self._train_returns) < window:
            return None
        return float(np.mean(list(self._train_returns)[-window:]))

    def _count_for_restart(self, n_episodes: int) -> None:
        """Restart the estimator after ``restart_episodes`` episodes in a row that ended not frozen.

        Why: on CartPole a run either reaches a policy that holds (and freezes) early, or it keeps
        learning with hundreds of components and rarely recovers; a fresh model has the early
        chance again (docs/tuning.md).
        """
        if self.restart_episodes is None:
            return
        for _ in range(n_episodes):
            self._episodes_unfrozen = 0 if self.frozen_ else self._episodes_unfrozen + 1
            if self._episodes_unfrozen >= self.restart_episodes:
                self.igmn = self._build_estimator()
                self.prior_weights_ = self._draw_prior()  # a new model is a new random linear policy
                self.policy.set_estimator(self.igmn, self.prior_weights_)
                self._train_returns.clear()  # the freeze rule judges the new model on its own returns
                self._episodes_unfrozen = 0
                self.n_restarts_ += 1
                if not self.restart_learns_episode:
                    # Every env's stack: the ending env's last step is stored after this call, into it.
                    self._stale_stacks[:] = True
                if self.verbose >= 1:
                    print(f"QIGMN: restarted at step {self.num_timesteps} ({self.restart_episodes} episodes unfrozen)")

    # --------------------------------------------------------------- learning
    def train(self, gradient_steps: int, batch_size: int) -> None:
        """Learn every stack that is ready (full, or its episode ended), once, then empty it."""
        for env_idx in self.replay_buffer.ready_envs():
            stack = self.replay_buffer.pop(int(env_idx))
            if self._stale_stacks[env_idx]:  # the old model's steps (restart_learns_episode=False)
                self._stale_stacks[env_idx] = False
                continue
            if self.planner is not None:
                self._learn_transitions(stack)
            elif not self.frozen_:
                self._learn_stack(stack)
        self.logger.record("train/frozen", int(self.frozen_))
        if self.restart_episodes is not None:
            self.logger.record("train/n_restarts", self.n_restarts_)

    def _stack_arrays(self, stack: StackContents) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A popped stack's raw states and next states, (n, state_dim) float64, and actions, (n,) int64."""
        n = len(stack.rewards)
        states = stack.observations.reshape(n, self.policy.state_dim).astype(np.float64)
        next_states = stack.next_observations.reshape(n, self.policy.state_dim).astype(np.float64)
        return states, next_states, stack.actions.reshape(n).astype(np.int64)

    def _learn_transitions(self, stack: StackContents) -> None:
        """``planner_kwargs``: the stack's transitions into the planner's models, each once (order is moot)."""
        assert self.planner is not None
        states, next_states, actions = self._stack_arrays(stack)
        for i in range(len(actions)):
            self.planner.learn(
                states[i], int(actions[i]), float(stack.rewards[i]), next_states[i], bool(stack.terminated[i])
            )
        self._n_updates += len(actions)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("planner/n_plans", self.planner.n_plans_)
        self.logger.record("igmn/n_components", self.planner.n_components_)

    def _learn_stack(self, stack: StackContents) -> None:
        """One single pass over a popped stack (Algorithm 4's replay, section 5).

        Targets are computed with the model as updated by the newer transitions of
        the same pass, so a reward propagates back through the whole episode in
        one pass.  ``train/td_error`` is ``|target - Q(s, a)|`` with ``Q(s, a)``
        from the model before the pass.
        """
        assert self.igmn is not None
        state_dim, n_actions = self.policy.state_dim, self.policy.n_actions
        states, next_states, actions = self._stack_arrays(stack)
        n = len(actions)
        rewards = stack.rewards
        if self._vec_normalize_env is not None:  # the stack holds raw data, the policy sees normalized
            states = self._vec_normalize_env.normalize_obs(states)
            next_states = self._vec_normalize_env.normalize_obs(next_states)
            rewards = self._vec_normalize_env.normalize_reward(rewards)
        if self.separate_q_rate:
            alpha = float(self.lr_schedule(self._current_progress_remaining))
            IGMN._check_alpha(alpha)  # before any update: a bad schedule leaves the model as it was
            self.igmn.alpha = alpha
            self.logger.record("train/learning_rate", alpha)
        discount = self.gamma * (~stack.terminated)
        q_before = self.policy.q_values(states)[np.arange(n), actions]
        # prior_scale: the bootstrap uses the full Q (IGMN + prior); the IGMN learns the residual.
        prior_now = prior_next = None
        if self.prior_weights_ is not None:
            prior_now, prior_next = self.policy.prior_values(states), self.policy.prior_values(next_states)
        x = np.full((n, state_dim + n_actions), np.nan)
        x[:, :state_dim] = states
        targets = np.empty(n)
        recall, learn = self.igmn.recall, self.igmn.learn
        for i in range(n):
            # States were checked finite when stored; only the target can still go bad (diverging Q).
            q_next = recall(next_states[i], state_dim, check_input=False)
            if prior_next is not None:
                q_next = q_next + prior_next[i]
            target = float(rewards[i] + discount[i] * q_next.max())
            if self.q_clip is not None:
                target = min(max(target, self.q_clip[0]), self.q_clip[1])
            if not math.isfinite(target):
                raise ValueError(f"non-finite Q-learning target {target} at step {self.num_timesteps}: Q diverged")
            targets[i] = target
            x[i, state_dim + actions[i]] = target if prior_now is None else target - prior_now[i, actions[i]]
            learn(x[i], check_input=False)
        self._n_updates += n
        # igmn_kwargs merge_threshold (beyond the paper): overlaps the pass made are merged once per stack,
        # not per row, as the check is O(K^2) and a stack is where the model is used again for acting.
        if self.igmn.merge_threshold is not None:
            self.igmn.merge_overlapping()
            self.logger.record("igmn/components_merged", self.igmn.n_merged_)
        self._last_td_error = float(np.mean(np.abs(targets - q_before)))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/td_error", self._last_td_error)
        self.logger.record("igmn/n_components", self.igmn.n_components_)
        self.logger.record("igmn/components_created", self.igmn.n_created_)

    def learn(
        self: SelfQIGMN,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "QIGMN",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfQIGMN:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    # ----------------------------------------------------------- persistence
    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        # The policy has no parameters and no optimizer; the IGMN is pickled with the
        # other attributes (numpy arrays must stay out of the weights_only state_dict).
        return ["policy"], []
