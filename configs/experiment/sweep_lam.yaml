# @package _global_
# The held-out sweep that chose each env's lam (env.lam): seeds 100-102, disjoint from the seeds
# 0-9 that experiment=control_table reports, at that experiment's budget and evaluation.
#   copier-run experiment=sweep_lam                                   # copier, 4 lam x 3 envs x 3 seeds
#   copier-run experiment=sweep_lam env=acrobot,hopper method=single 'lam=${env.lam}' results_dir=results/sweeps/lam/single
#   (the reference rows; Swimmer's are experiment=sweep_swimmer's chosen runs)
# The rule, fixed before the sweep ran: per env, the lam whose final greedy evaluation return
# (return_mean at the last iteration), averaged over the 3 seeds and the views A and B, is highest
# (ties: the smaller lam). scripts/sweep_table.py applies it; `make sweep-control` runs it all.
# The baselines get no tuned knob: single, union and full use the same learner and budget.
defaults:
  - override /hydra/launcher: joblib

total_timesteps: 512000
results_dir: results/sweeps/lam/lam${lam}
eval_every: 25
eval_episodes: 10
quiet: true

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      env: acrobot,swimmer,hopper
      method: copier
      lam: 0.003,0.01,0.03,0.1
      seed: 100,101,102
  launcher:
    n_jobs: 2
