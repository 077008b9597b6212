# Q-IGMN hyperparameters, rl-baselines3-zoo format: `sb3-qigmn train --algo qigmn --env <id>`.
# Tuned on seeds disjoint from the reported ones; docs/research/tuning.md has every sweep.
CartPole-v1:
  # Tuned: one linear component, a random linear prior per model, a new model after every unfrozen episode
  n_timesteps: !!float 1.5e5
  policy: IGMNPolicy
  buffer_size: 500
  gamma: 0.99
  separate_q_rate: false
  beta: 0.3
  delta: 0.1
  q_init: 100.0
  q_std_ini: 30.0
  q_clip: [0.0, 100.0]
  novelty: state
  posterior: state
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  max_components: 1
  replay_order: random
  episode_control:
    freeze_threshold: 475.0
    freeze_window: 1
    unfreeze_threshold: 400.0
    restart_episodes: 1
  prior:
    scale: 10.0
  igmn_kwargs:
    missing_covariance: keep

CartPole-v0:
  # Tuned: the CartPole-v1 recipe at CartPole-v0's threshold and episode length
  n_timesteps: !!float 6e4
  policy: IGMNPolicy
  buffer_size: 200
  gamma: 0.99
  separate_q_rate: false
  beta: 0.3
  delta: 0.1
  q_init: 100.0
  q_std_ini: 30.0
  q_clip: [0.0, 100.0]
  novelty: state
  posterior: state
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  max_components: 1
  replay_order: random
  episode_control:
    freeze_threshold: 195.0
    freeze_window: 1
    unfreeze_threshold: 170.0
    restart_episodes: 1
  prior:
    scale: 10.0
  igmn_kwargs:
    missing_covariance: keep

Acrobot-v1:
  # Tuned: a random search over bang-bang priors on the first joint's velocity (the IGMN does not learn here)
  n_timesteps: !!float 1.5e5
  policy: IGMNPolicy
  buffer_size: 500
  gamma: 0.99
  learning_rate: 0.5
  beta: 0.3
  delta: 0.1
  q_init: 0.0
  q_std_ini: 30.0
  q_clip: [-100.0, 0.0]
  novelty: state
  posterior: state
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  max_components: 1
  episode_control:
    freeze_threshold: -100.0
    freeze_window: 1
    unfreeze_threshold: -300.0
    unfreeze_margin: 30.0
    restart_episodes: 1
    restart_learns_episode: false
  prior:
    scale: 30.0
    features: [4]
  igmn_kwargs:
    missing_covariance: impute
