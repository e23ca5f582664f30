# The README's PPO table ("PPO with the filter") as one sweep: 6 trials, seed 0, the recipes' PPO settings.
#   safe-energy-gym sweep examples/readme_ppo_table.yaml --out sweeps/readme --max-concurrent 2
# Add seeds (seed: [0, 1, 2]) for mean ± std over seeds in sweep.md's aggregated table.
name: readme-ppo-table
grid:                                   # a list of grids: the union of their trials
  - env: [pendulum]
    constraint: [position]
    safety: [sampled, none]
    timesteps: [100000]
    evaluate.episodes: [5]
  - env: [pendulum]
    constraint: [velocity]
    safety: [sampled]
    timesteps: [100000]
    evaluate.episodes: [5]
  - env: [arm]
    constraint: [position]
    safety: [sampled, none]
    timesteps: [60000]
    evaluate.episodes: [3]
  - env: [arm]
    constraint: [velocity]
    safety: [sampled]
    timesteps: [60000]
    evaluate.episodes: [3]
train:
  seed: 0
evaluate:
  masses: [0.1, 0.3, 1, 3, 10]
  filters: [sampled, model-based, none]
  plots: true
resources:
  cpus_per_trial: 1
