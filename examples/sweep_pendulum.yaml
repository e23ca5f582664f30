# A small sweep: the pendulum's position limit, PPO with and without the default (sampled-data energy) filter, two seeds.
# 4 trials of 10k PPO steps; about 1 min per trial on one core (2 at once on a 2-core machine).
#   safe-energy-gym sweep examples/sweep_pendulum.yaml --out sweeps/pendulum
name: pendulum-sampled-vs-none
grid:                              # every combination is one trial
  env: [pendulum]                  # pendulum | arm (or the full ids)
  constraint: [position]           # position | velocity
  safety: [sampled, none]           # sampled | paper | model-based | none (the filter during training)
  mass_range: [[0.1, 10.0]]        # kg; a list of [min, max] ranges
  seed: [0, 1]
train:                             # the same for every trial; unset keys take the env's recipe
  timesteps: 10000
  n_envs: 2
  checkpoint_every: 0
  # ppo: {learning_rate: 1.0e-3, n_steps: 256}   # or sweep one: grid: {ppo.learning_rate: [1.0e-3, 3.0e-4]}
evaluate:                          # like `safe-energy-gym evaluate`, in each trial's run folder
  masses: [0.1, 1, 10]
  episodes: 2
  filters: [sampled, model-based, none]
  plots: true
resources:
  cpus_per_trial: 1                # PPO runs on one torch thread
