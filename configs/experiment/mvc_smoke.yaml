# @package _global_
# A few minutes on 2 cores: small graphs, a small node budget, every record an MVC run writes.
#   copier-run env=mvc experiment=mvc_smoke
env:
  scale: 20-40
  node_budget: 20
  rounds: 2
  sizes: {labelled: 4, unlabelled: 4, validation: 2, test: 4}
  label_time_limit: 5
  best_time_limit: 10
graph_learner:
  steps_per_round: 200
  bc_steps: 20
  eps_steps: 400
  target_every: 100
ilp_learner:
  epochs: 20
  passes: 1
results_dir: results/runs
