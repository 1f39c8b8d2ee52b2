# Minimum vertex cover (Section 6.2): Erdos-Renyi graphs, p = 0.15, a graph view and an ILP view.
# The env group picks the experiment family; its learners are the graph_learner and ilp_learner groups.
defaults:
  - /schema/env@_here_: mvc                   # typed by copier_run/config.py MvcEnvConfig
  - /graph_learner@_global_.graph_learner: s2v
  - /ilp_learner@_global_.ilp_learner: ranknet
  - _self_

scale: 100-200
node_budget: ${mvc_node_budget:${.scale}}  # the original code's: 100, 200, 300, 400 nodes for the four scales
rounds: 4
label_time_limit: 60    # SCIP seconds per labelled graph (the paper: Gurobi for an hour)
best_time_limit: 120    # SCIP seconds per test graph: the best-known objective of the primal gap
label_start: none       # or pruned_greedy: SCIP starts each label from the pruned greedy cover (never larger)
