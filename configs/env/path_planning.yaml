# Risk-aware path planning (Section 6.3): a MILP view (obstacles as polytopes, big-M faces) and a
# QCQP view (obstacles in their circumscribed circles), both learning SCIP node selection.
# The env group picks the experiment family; its learners are the milp_learner and qcqp_learner groups.
defaults:
  - /schema/env@_here_: path_planning          # typed by copier_run/config.py PathEnvConfig
  - /milp_learner@_global_.milp_learner: ranknet
  - /qcqp_learner@_global_.qcqp_learner: ranknet
  - _self_

maps: code              # code: the authors' 18 squares of 0.075; appendix: the paper's 10 of 0.01-0.02
waypoints: 20
milp_node_budget: 500   # the original code's budgets
qcqp_node_budget: 5000
rounds: 4
