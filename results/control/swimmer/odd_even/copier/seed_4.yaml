env:
  id: Swimmer-v5
  default_views: odd_even
  lam: 0.01
  learner:
    algo: null
    n_steps: 1024
    n_envs: 2
    learning_rate: null
    gamma: 0.9999
    gae_lambda: null
    ent_coef: null
    vf_coef: null
    max_grad_norm: null
    batch_size: null
    n_epochs: null
    clip_range: null
    normalize_advantage: null
    net_arch: null
    activation: null
    log_std_init: null
    ortho_init: null
    baseline_reg: null
  kwargs: {}
views:
  split: default
  a: null
  b: null
  c: null
  d: null
learner:
  algo: pg
  n_steps: 1024
  n_envs: 2
  learning_rate: 0.01
  gamma: 0.9999
  gae_lambda: 1.0
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 10.0
  batch_size: 64
  n_epochs: 10
  clip_range: 0.2
  normalize_advantage: true
  net_arch:
  - 64
  - 32
  activation: tanh
  log_std_init: 0.0
  ortho_init: true
  baseline_reg: 1.0e-05
learner_a: null
learner_b: null
exchange:
  mode: interactive
  loss: kl
diagnostics:
  sigma: 0.05
  policy_bits: null
method: copier
seed: 4
total_timesteps: 512000
lam: 0.01
lam_schedule: constant
lam_final: 0.0
eval_episodes: 10
eval_every: 25
eval_deterministic: true
checkpoint_every: 10
torch_threads: 1
results_dir: results/control
overwrite: false
quiet: true
