# Q-IGMN hyperparameters, rl-baselines3-zoo format: `sb3-qigmn train --algo qigmn --env <id>`.
# Each entry lists only what differs from QIGMN's constructor defaults (docs/qigmn.md), tuned on seeds
# disjoint from the reported ones; docs/research/tuning.md has every sweep.
CartPole-v1:
  # Differs from the defaults: Q bounds [0, 100] set from the start and a thaw below a return of 400 (tuning.md, CartPole sweeps: 40/40 solved at median 3 on seeds 1319-1358); blind prior draws (tuning.md, "The search over priors": median episodes before solve 2.5 against 4.5 with antithetic pairs on seeds 2129-2144)
  n_timesteps: !!float 1.5e5
  policy: IGMNPolicy
  q_init: 100.0
  q_clip: [0.0, 100.0]
  episode_control:
    freeze_threshold: 475.0
    freeze_window: 1
    unfreeze_threshold: 400.0
    restart_episodes: 1
  prior:
    scale: 10.0
    antithetic: false
    flat_episodes: 10

CartPole-v0:
  # Differs from the defaults: the CartPole-v1 entry (blind prior draws included) at CartPole-v0's threshold, with a stack of its episode length (200)
  n_timesteps: !!float 6e4
  policy: IGMNPolicy
  buffer_size: 200
  q_init: 100.0
  q_clip: [0.0, 100.0]
  episode_control:
    freeze_threshold: 195.0
    freeze_window: 1
    unfreeze_threshold: 170.0
    restart_episodes: 1
  prior:
    scale: 10.0
    antithetic: false
    flat_episodes: 10

Acrobot-v1:
  # Differs from the defaults: a prior on the first joint's velocity alone (features [4], scale 30), the paper's separate Q rate and LIFO pass, imputation and its own thaw (tuning.md, Acrobot-v1 sweeps: 60/60 solved, median 0, on seeds 1959-2018); it cuts lost tries as the defaults do (tuning.md, "Lost tries": first-100 -91.6 against -99.4 on seeds 2209-2224)
  n_timesteps: !!float 1.5e5
  policy: IGMNPolicy
  separate_q_rate: true
  replay_order: lifo
  q_clip: [-100.0, 0.0]
  episode_control:
    freeze_threshold: -100.0
    freeze_window: 1
    unfreeze_threshold: -300.0
    unfreeze_margin: 30.0
    restart_episodes: 1
    restart_learns_episode: false
    cut_lost_tries: true
  prior:
    scale: 30.0
    features: [4]
    flat_episodes: 10
  igmn_kwargs:
    missing_covariance: impute
