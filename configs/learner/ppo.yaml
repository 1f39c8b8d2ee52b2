# SB3's PPO with its usual defaults, at the same batch as pg (views train in lockstep).
algo: ppo
n_steps: 256
n_envs: 8
learning_rate: 0.0003
gamma: 0.99
gae_lambda: 0.95
batch_size: 64
n_epochs: 10
clip_range: 0.2
max_grad_norm: 0.5
