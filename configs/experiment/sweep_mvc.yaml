# @package _global_
# The held-out sweep that chose the graph view's supervised-loss weight (graph_learner.demo_c, the
# DQfD demonstration losses' weight; the paper: "the regularizer for the supervised losses ...
# through cross-validation on the smallest scale (100-200 vertices)"): experiment=mvc_figure5's
# instances, budgets and settings, CoPiEr's final models scored on the 30 validation graphs
# (env.eval_split=validation: the test graphs are never labelled or solved by it).
#   copier-run experiment=sweep_mvc          # `make sweep-mvc`, then `make table-sweep-mvc`
# The rule, fixed before the sweep ran: the demo_c whose CoPiEr Final (the better view per graph)
# has the smallest mean primal gap to the validation labels over the 30 graphs (ties: the smaller
# demo_c). scripts/comb_sweep.py applies it; configs/graph_learner/s2v.yaml holds the winner
# (tests/test_comb_sweep.py checks that it does). The same 30 graphs also pick each round's graph
# network and stop the ranker's training early, in both settings alike: the score is optimistic
# for both, and the test graphs stay unseen, which is what the rule needs.
defaults:
  - mvc_figure5
  - override /env: mvc
  - _self_

env:
  eval_split: validation
results_dir: results/sweeps/mvc/demo_c${graph_learner.demo_c}
quiet: true

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      method: copier
      graph_learner.demo_c: 1.0,5.0
