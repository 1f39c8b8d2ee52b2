env:
  family: mvc
  scale: 400-500
  edge_p: 0.15
  node_budget: 400
  instance_seed: 0
  sizes:
    labelled: 15
    unlabelled: 60
    validation: 30
    test: 45
  rounds: 4
  label_time_limit: 60.0
  best_time_limit: 120.0
  label_jobs: 2
  label_start: best_of
  data_dir: results/mvc
  eval_split: null
views:
  split: default
  a: null
  b: null
  c: null
  d: null
learner:
  algo: pg
  n_steps: 256
  n_envs: 8
  learning_rate: 0.01
  gamma: 0.99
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
graph_learner:
  embed_dim: 64
  rounds: 5
  reg_hidden: 32
  msg_scale: mean_degree
  learning_rate: 0.0001
  batch_size: 48
  demo_batch_size: 16
  n_step: 2
  target_every: 1000
  eps_start: 0.1
  eps_end: 0.01
  eps_steps: 1200
  buffer_size: 50000
  warmup_episodes: 100
  play_every: 10
  play_episodes: 2
  select_every: 50
  margin: 0.8
  demo_c: 5.0
  demo_decay: 0.05
  bc_lr: 0.001
  grad_clip: 10.0
  steps_per_round: 300
  bc_steps: 800
  round_bc_steps: 800
ilp_learner:
  hidden:
  - 32
  - 32
  learning_rate: 0.001
  epochs: 50
  patience: 5
  beta: 0.3
  passes: 2
  keep_start: false
milp_learner: null
qcqp_learner: null
exchange:
  mode: interactive
  loss: kl
  to: worse
diagnostics:
  sigma: 0.05
  policy_bits: null
method: retrospective
seed: 0
total_timesteps: 200000
lam_schedule: constant
lam_final: 0.0
eval_episodes: 10
eval_every: 10
checkpoint_every: 10
torch_threads: 1
solve_jobs: 2
results_dir: results
overwrite: false
quiet: false
logger: csv
