# @package _global_
# The path-planning figure (Section 6.3) at the paper's size, 150 maps of which 50 are test: the
# authors' maps (18 squares of 0.075; the straight line is blocked on 80 % of them, against 18 % for
# the appendix's tiny obstacles: results/path/path_maps.csv), 20 waypoints
# (up to 18 x 20 x 4 = 1440 binaries per MILP; the paper's largest is 1512), the code's node budgets.
#   copier-run -m env=path_planning experiment=path_figure method=copier,scip,scip_qcqp,scip_sum,single,retrospective
#   copier-run -m env=path_planning experiment=path_figure method=copier,single,retrospective seed=1,2
# (scip: SCIP's default on the MILP at the MILP's budget; scip_qcqp: on the QCQP at the QCQP's;
# scip_sum: on the MILP at both budgets added, the nodes CoPiEr Final spends)
# The paper's 100 training maps split as ours (the paper gives no split): 15 labelled, 60 unlabelled
# (4 rounds of 15, as MVC's), 25 validation; labels are SCIP's best MILP path within 10 CPU s.
# Map i of a split depends on (seed, split, i) only (combinatorial/instances.py), so the first 10
# labelled, 5 validation and 20 test maps are the earlier 20-map set's, which experiment=sweep_path
# keeps (its own data_dir); this set has its own folder so that neither cache is rewritten.
defaults:
  - override /hydra/launcher: joblib

env:
  maps: code
  waypoints: 20
  milp_node_budget: 500
  qcqp_node_budget: 5000
  rounds: 4
  sizes: {labelled: 15, unlabelled: 60, validation: 25, test: 50}
  label_time_limit: 10
  best_time_limit: 10
  data_dir: results/path_planning/maps150
results_dir: results
seed: 0
quiet: false

hydra:
  launcher:
    n_jobs: 2
