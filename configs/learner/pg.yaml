# The paper's learner: vanilla policy gradient with garage's linear feature baseline,
# centred advantages, one Adam step per batch of n_steps x n_envs = 2048 env steps.
algo: pg
n_steps: 256
n_envs: 8
learning_rate: 0.01
gamma: 0.99
normalize_advantage: true
max_grad_norm: 10.0
