# SB3's A2C (RMSprop), at the same batch as pg (views train in lockstep).
algo: a2c
n_steps: 256
n_envs: 8
learning_rate: 0.0007
gamma: 0.99
gae_lambda: 1.0
normalize_advantage: false
max_grad_norm: 0.5
