env:
  family: path_planning
  maps: code
  waypoints: 20
  directions: 50
  sigma2: 0.0001
  risk_bound: 0.005
  big_m: null
  milp_node_budget: 500
  qcqp_node_budget: 5000
  instance_seed: 0
  sizes:
    labelled: 15
    unlabelled: 60
    validation: 25
    test: 50
  rounds: 4
  label_time_limit: 10.0
  best_time_limit: 10.0
  label_jobs: 2
  data_dir: results/path_planning/maps150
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
graph_learner: null
ilp_learner: null
milp_learner:
  hidden:
  - 32
  - 32
  learning_rate: 0.001
  epochs: 50
  patience: 5
  beta: 0.3
  passes: 2
  keep_start: true
qcqp_learner:
  hidden:
  - 32
  - 32
  learning_rate: 0.001
  epochs: 50
  patience: 5
  beta: 0.3
  passes: 2
  keep_start: true
exchange:
  mode: interactive
  loss: kl
  to: worse
diagnostics:
  sigma: 0.05
  policy_bits: null
method: retrospective
seed: 2
total_timesteps: 200000
lam_schedule: constant
lam_final: 0.0
eval_episodes: 10
eval_every: 10
checkpoint_every: 10
torch_threads: 1
results_dir: results
overwrite: false
quiet: false
logger: csv
