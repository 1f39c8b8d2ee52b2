# @package _global_
# The held-out sweep that chose Swimmer's learner settings (configs/env/swimmer.yaml: env.learner),
# which every method of the control table uses: the discount and the rollout shape, on the
# single-view PG baseline (method=single), seeds 100-102, at experiment=control_table's budget.
#   copier-run experiment=sweep_swimmer env.learner.n_steps=256 env.learner.n_envs=8
#   copier-run experiment=sweep_swimmer env.learner.n_steps=1000 env.learner.n_envs=2
# (the shape is two commands: a grid over n_steps x n_envs would change the batch size too).
# The rule, fixed before the sweep ran: the (gamma, n_steps x n_envs) whose final greedy evaluation
# return, averaged over the 3 seeds and views A and B, is highest. scripts/sweep_table.py applies it.
defaults:
  - override /env: swimmer
  - override /hydra/launcher: joblib

method: single
total_timesteps: 512000
results_dir: results/sweeps/swimmer/gamma${env.learner.gamma}_${env.learner.n_steps}x${env.learner.n_envs}
eval_every: 25
eval_episodes: 10
quiet: true

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      env.learner.gamma: 0.99,0.9999
      seed: 100,101,102
  launcher:
    n_jobs: 2
