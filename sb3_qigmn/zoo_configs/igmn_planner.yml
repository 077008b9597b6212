# IGMNPlanner hyperparameters, rl-baselines3-zoo format: `sb3-qigmn train --algo igmn_planner --env <id>`.
# Tuned on seeds disjoint from the reported ones; docs/research/tuning.md has every sweep.
MountainCar-v0:
  # Tuned: gamma 1 (a finite horizon of max_iterations sweeps), no epsilon (R-max explores)
  n_timesteps: !!float 1e5
  policy: PlannerPolicy
  gamma: 1.0
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  delta: 0.05
  beta: 0.1
  target_std: 0.03
  grid_size: 81
  cells: 6
  min_visits: 1
  optimistic_value: 0.0
  max_iterations: 300
  replan_every: 50
  lookahead: true
