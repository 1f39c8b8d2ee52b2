# MuJoCo Swimmer, continuous actions. Paper split: A drops the even indices, B the odd ones.
defaults:
  - /schema/env@_here_: control   # typed by copier_run/config.py EnvConfig
  - _self_

id: Swimmer-v5
default_views: odd_even
lam: 0.003
# Swimmer rewards forward progress over the whole 1000-step episode; rl-baselines3-zoo trains it
# with gamma = 0.9999. The discount and the rollout shape were chosen by the held-out sweep
# experiment=sweep_swimmer (single-view PG, seeds 100-102; results/tables/sweep.md): gamma 0.9999
# with 256 x 8 rollouts scored 208.0, with 1000 x 2 (one whole episode per env per rollout) 196.8,
# gamma 0.99 23.2 and 27.3. With 256 x 8 an episode spans about four rollouts. Every method uses it.
learner:
  gamma: 0.9999
  n_steps: 256
  n_envs: 8
