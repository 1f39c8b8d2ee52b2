# @package _global_
# The path-planning figure (Section 6.3) at a scale that fits a few hours on 2 cores beside the
# MVC reproduction: the authors' maps (18 squares of 0.075; the straight line is blocked on 80 % of
# them, against 18 % for the appendix's tiny obstacles: results/path/path_maps.csv), 20 waypoints
# (up to 18 x 20 x 4 = 1440 binaries per MILP; the paper's largest is 1512), the code's node budgets.
#   copier-run -m env=path_planning experiment=path_figure method=copier,scip,scip_qcqp,scip_sum,single,retrospective
# (scip: SCIP's default on the MILP at the MILP's budget; scip_qcqp: on the QCQP at the QCQP's;
# scip_sum: on the MILP at both budgets added, the nodes CoPiEr Final spends)
# Departures from the paper's 100 training + 50 test maps, for time: 10 labelled, 20 unlabelled
# (4 rounds of 5), 5 validation and 20 test maps; labels are SCIP's best MILP path within 10 CPU s.
defaults:
  - override /hydra/launcher: joblib

env:
  maps: code
  waypoints: 20
  milp_node_budget: 500
  qcqp_node_budget: 5000
  rounds: 4
  sizes: {labelled: 10, unlabelled: 20, validation: 5, test: 20}
  label_time_limit: 10
  best_time_limit: 10
  data_dir: results/path_planning
results_dir: results
seed: 0
quiet: false

hydra:
  launcher:
    n_jobs: 2
