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
# One total risk bound for the whole path (pSulu, Ono and Williams 2008), allocated uniformly over
# its waypoints x obstacles constraints by Boole's inequality: delta = risk_bound / (N n_obstacles).
# 0.005 is the authors' value: chance_constraint: 0.005 in ravi-lanka-4/CoPiEr
# joint-pyscripts/data-generator/psulu/config/param.yaml; their PuLPpSulu.py (IRA.__initDelta) has
# this allocation, chance_constraint / (num * nObst), commented out and applies 0.005 to every
# constraint instead (a vacuous total of 1.8 at 20 waypoints and 18 obstacles). The paper gives no value.
risk_bound: 0.005
milp_node_budget: 500   # the original code's budgets
qcqp_node_budget: 5000
rounds: 4
