# @package _global_
# A few minutes on 2 cores: a few maps of 4 large obstacles, 8 waypoints, small node budgets,
# every record a path-planning run writes.
#   copier-run env=path_planning experiment=path_smoke
env:
  maps: smoke
  waypoints: 8
  milp_node_budget: 50
  qcqp_node_budget: 200
  rounds: 2
  sizes: {labelled: 4, unlabelled: 4, validation: 2, test: 4}
  label_time_limit: 5
  best_time_limit: 5
milp_learner:
  epochs: 20
  passes: 1
qcqp_learner:
  epochs: 20
  passes: 1
results_dir: results/runs
