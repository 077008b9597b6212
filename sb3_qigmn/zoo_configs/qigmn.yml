# Q-IGMN hyperparameters, rl-baselines3-zoo format (one entry per env id).
# Used by `python -m sb3_qigmn.zoo train --algo qigmn --env <id>` when no -conf is given.
# Keys other than n_timesteps / policy / n_envs / env_kwargs are QIGMN constructor arguments.
CartPole-v1:
  n_timesteps: !!float 1e5
  policy: IGMNPolicy
  buffer_size: 500
  gamma: 0.99
  learning_rate: 0.1
  beta: 0.1
  delta: 0.5
  q_std_ini: 10.0
  exploration_initial_eps: 0.3
  exploration_final_eps: 0.0
  exploration_fraction: 0.1

CartPole-v0:
  n_timesteps: !!float 5e4
  policy: IGMNPolicy
  buffer_size: 200
  gamma: 0.99
  learning_rate: 0.1
  beta: 0.1
  delta: 0.5
  q_std_ini: 10.0
  exploration_initial_eps: 0.3
  exploration_final_eps: 0.0
  exploration_fraction: 0.1

MountainCar-v0:
  n_timesteps: !!float 1e5
  policy: IGMNPolicy
  buffer_size: 200
  gamma: 0.99
  learning_rate: 0.1
  beta: 0.1
  delta: 0.2
  q_std_ini: 10.0
  exploration_initial_eps: 0.3
  exploration_final_eps: 0.0
  exploration_fraction: 0.1

Acrobot-v1:
  n_timesteps: !!float 1e5
  policy: IGMNPolicy
  buffer_size: 500
  gamma: 0.99
  learning_rate: 0.1
  beta: 0.1
  delta: 0.5
  q_std_ini: 10.0
  exploration_initial_eps: 0.3
  exploration_final_eps: 0.0
  exploration_fraction: 0.1
