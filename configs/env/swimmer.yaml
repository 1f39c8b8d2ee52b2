# MuJoCo Swimmer, continuous actions. Paper split: A drops the even indices, B the odd ones.
defaults:
  - /schema/env@_here_: control   # typed by copier_run/config.py EnvConfig
  - _self_

id: Swimmer-v5
default_views: odd_even
lam: 0.01
# Swimmer rewards forward progress over the whole 1000-step episode. rl-baselines3-zoo trains it
# with gamma = 0.9999; rollouts of 1024 steps in 2 envs (the same 2048-step batch) hold one whole
# episode per env, as garage samples whole paths. Full state, 512k steps, final evaluation return
# (one seed): gamma 0.99 with 256 x 8 rollouts -20.3; 0.9999 with 256 x 8 346.7; 0.99 with
# 1024 x 2 305.4; 0.995 with 1024 x 2 241.6 (the paper reports ~100-109). See README, "Learners".
learner:
  gamma: 0.9999
  n_steps: 1024
  n_envs: 2
