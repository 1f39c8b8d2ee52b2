# MuJoCo Swimmer, continuous actions. Paper split: A drops the even indices, B the odd ones.
id: Swimmer-v5
default_views: odd_even
lam: 0.01
# Swimmer rewards forward progress over the whole 1000-step episode, so a short horizon hides it:
# rl-baselines3-zoo trains it with gamma = 0.9999. With gamma = 0.99 our VPG stayed near 20-30
# (the paper reports ~100-109). Rollouts of 1024 steps in 2 envs (the same 2048-step batch) hold
# one whole episode per env, as garage samples whole paths, so the linear baseline is fitted on
# complete returns every iteration. Measured on the full state at 512k steps (one seed, evaluation
# every 25 iterations) with 1024 x 2 rollouts: gamma 0.99 -> 6 to 27, 0.995 -> -20 to 27, 0.9999 -> 7 to 210;
# with 256 x 8 rollouts gamma 0.9999 ended at 1.1 (see README).
learner:
  gamma: 0.9999
  n_steps: 1024
  n_envs: 2
