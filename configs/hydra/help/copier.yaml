# `copier-run --help`: the program, its config groups (listed by Hydra), the main keys, examples.
app_name: copier-run
header: |
  copier-run: co-training for policy learning (CoPiEr, Song, Lanka, Yue, Ono, UAI 2019).
  One policy per view of the state; the views teach each other through an auxiliary loss.

  Usage: copier-run [group=option ...] [key=value ...]        one run
         copier-run -m key=v1,v2 ...                          a sweep (Hydra multirun)
         copier-run --cfg job [overrides]                     print the config the run records
footer: |
  Examples:
    copier-run env=hopper views=odd_even                      # CoPiEr on Hopper, the paper's split
    copier-run -m seed=0,1,2 hydra/launcher=joblib            # three seeds on the local cores
    copier-run experiment=control_table                       # the paper's control table, seeds 0-9
    copier-run experiment=sweep_lam                           # the held-out lam sweep (seeds 100-102)
    copier-run env=mvc experiment=mvc_smoke                   # MVC co-training, a few minutes
    copier-run env=path_planning experiment=path_smoke        # path planning, a few minutes

  Sweeps: each job must write its own run; a key that is not in a run's folder name (Records, below:
  lam, learner.*, exchange.*, env.kwargs.* are not) needs its own results_dir per value, e.g.
  'results_dir=results/lam$\${lam}'. A sweep in which a job failed exits non-zero, naming how many.
  Precedence: a value on the command line wins over every preset (env, experiment); the env's
  env.learner settings win over the learner groups' files unless the command line sets that
  learner key; of two values for one key on the command line, the last wins.
  Records: <results_dir>/<env>/<views>/<method>/seed_<n>.{csv,yaml,json}; combinatorial runs:
  <results_dir>/<family>/<scale>/<method>/seed_<n>.* and one checked solution file per solve.
  README.md is the way in; docs/ has the rest.
  Hydra's own flags: --hydra-help.
template: |
  ${hydra.help.header}
  == Config groups (group=option) ==
  $APP_CONFIG_GROUPS
  hydra/launcher: basic, joblib, submitit_local, submitit_slurm, ray (after make install-ray)
  (schema/env types the env files; graph_learner and ilp_learner belong to env=mvc,
   milp_learner and qcqp_learner to env=path_planning)

  == Main keys (key=value) ==
  method=copier|single|union|full    CoPiEr, or a baseline of the paper
  seed=INT                           seeds model init, env resets and action sampling (>= 0)
  total_timesteps=INT                env steps of one compared policy (CoPiEr splits it over views)
  lam=FLOAT                          weight of the auxiliary loss (default: the env's env.lam; control envs)
  lam_schedule=constant|linear       linear goes from lam to lam_final over the run
  exchange.loss=kl|bc                the auxiliary loss: KL to the partners or behaviour cloning
  views.a=[..] views.b=[..]          custom views: the state coordinates each view keeps
  learner.<key>=...                  learner settings (learner_a./learner_b. for one view)
  env.id=ID env.kwargs.<k>=...       any gymnasium id (env=gym) and its gymnasium.make keywords
  eval_episodes=INT eval_every=INT   evaluation episodes, every how many iterations
  checkpoint_every=INT               iterations between checkpoints (what a kill can lose)
  results_dir=PATH overwrite=BOOL    where records go; replace a finished run
  quiet=BOOL torch_threads=INT       silence output; torch threads per run
  logger=csv|tensorboard             also write TensorBoard events beside the CSV

  env=mvc (minimum vertex cover, Figure 5):
  method=copier|single|retrospective|scip|approx|gurobi|oracle|greedy|greedy_pruned
  env.scale=100-200|200-300|300-400|400-500 env.node_budget=INT env.rounds=INT
  env.label_time_limit=S env.best_time_limit=S env.sizes.<split>=INT exchange.to=worse|both
  graph_learner.demo_c=FLOAT (the demonstrations' weight) graph_learner.bc_steps=INT (round-0 BC steps)
  solve_jobs=INT (a DAgger pass's SCIP solves at once; env=path_planning too; results do not change)
  env=path_planning (risk-aware path planning, Section 6.3):
  method=copier|single|retrospective|scip|scip_qcqp|scip_sum|gurobi
  env.maps=code|appendix|smoke env.waypoints=INT env.milp_node_budget=INT env.qcqp_node_budget=INT
  env.risk_bound=FLOAT env.sigma2=FLOAT env.label_time_limit=S env.sizes.<split>=INT

  ${hydra.help.footer}
