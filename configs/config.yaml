# The default experiment: CoPiEr on Acrobot, the paper's split, interactive exchange, PG learners.
# Every key is typed by copier_run/config.py (RunConfig); `copier-run --cfg job` prints the result.
defaults:
  - run_schema
  - env: acrobot
  - views: default      # the env's own split (env.default_views)
  - learner: pg         # the learner of every view...
  - learner_a: null     # ...unless learner_a= / learner_b= pick another for view A / B
  - learner_b: null
  - exchange: interactive
  - _self_
  - experiment: null    # presets that compose the groups: experiment=control_table
  - override hydra/job_logging: none
  - override hydra/help: copier   # copier-run --help (configs/hydra/help/copier.yaml)

method: copier
seed: 0
# The budget of one compared policy (CoPiEr splits it across its views). 200k steps on Acrobot
# runs in a few minutes on 2 cores; the paper-scale budget is in experiment=control_table.
total_timesteps: 200000
lam: ${oc.select:env.lam,0.0}  # per-env default (the lambda sweep: docs/control.md); control only: the combinatorial envs have none
lam_schedule: constant
eval_episodes: 10
eval_every: 10
checkpoint_every: 10
results_dir: results/runs
logger: csv             # csv, or tensorboard: also TensorBoard events in <stem>.tb/ beside the CSV

hydra:
  output_subdir: null   # the run's own .yaml/.json beside its CSV are the record
  run:
    dir: .
  sweep:               # Hydra's per-sweep folder (launcher logs); results go to results_dir
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  callbacks:
    sweep_outcome:     # a sweep in which a job failed exits non-zero, naming how many (copier_run/cli.py)
      _target_: copier_run.cli.SweepOutcome
