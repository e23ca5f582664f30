# rl-zoo3 hyperparameters for the filtered ids (PPO; the same values as `safe-energy-gym train`'s recipes).
#   pip install rl_zoo3
#   python -m rl_zoo3.train --algo ppo --env safe_energy_gym/SafePendulum-v0 --gym-packages safe_energy_gym \
#       --conf-file rlzoo/ppo.yml -f logs
#   python -m rl_zoo3.enjoy --algo ppo --env safe_energy_gym/SafePendulum-v0 --gym-packages safe_energy_gym \
#       -f logs --no-render -n 400
# monitor_kwargs puts the episode cost, violating ticks and interventions (the keys of
# safe_energy_gym.episode_cost.EPISODE_INFO_KEYS) into every monitor.csv.
safe_energy_gym/SafePendulum-v0:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
  monitor_kwargs: "dict(info_keywords=('episode_cost', 'episode_violation_ticks', 'episode_interventions'))"

safe_energy_gym/SafeArmReach-v0:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
  monitor_kwargs: "dict(info_keywords=('episode_cost', 'episode_violation_ticks', 'episode_interventions'))"
