# @package _global_
# The held-out sweep that chooses the ILP view's RankNet and DAgger settings (issue 16, sections 2 and 4:
# "close as much of the gap as validation tuning allows"; the paper: "other parameters through
# cross-validation on the smallest scale"): experiment=mvc_figure5's instances, labels, budget and
# settings, but round 0 only (env.rounds=0: DAgger on the 15 labelled graphs, the oracle aimed at their
# labels, model selection on the validation graphs' oracle pairs, as round 0 of every run does), then
# the ILP view's budgeted solves (100 nodes) of the 30 validation graphs (env.eval_split=validation:
# the test graphs are never labelled or solved by it). The graph view is not trained (bc_steps 0: its
# rows are an untrained network's, not read by the rule).
#   copier-run experiment=sweep_ilp          # `make sweep-ilp` (also SCIP's default and the oracle on
#                                            # the same graphs, for reference), then `make table-sweep-ilp`
# The rule, fixed before the sweep ran: the setting whose ILP (DAgger) has the smallest mean primal gap
# to the validation labels over the 30 graphs; ties: fewer DAgger passes, then fewer network weights,
# then the smaller beta. scripts/comb_sweep.py --sweep ilp applies it; configs/ilp_learner/ranknet.yaml
# holds the winner (tests/test_comb_sweep.py checks that it does). Node features are not swept: one
# feature set ships (nodesel.FEATURE_NAMES); MVC-specific features were measured and not adopted
# (docs/mvc.md, "Node selection against its limits").
defaults:
  - mvc_figure5
  - override /env: mvc
  - _self_

env:
  eval_split: validation
  rounds: 0
graph_learner:
  bc_steps: 0
ilp_learner:
  keep_start: true  # no effect at rounds 0 (round 0 starts from no model); the committed records' value
method: single
results_dir: results/sweeps/ilp/hidden${join:${ilp_learner.hidden}}_passes${ilp_learner.passes}_beta${ilp_learner.beta}
quiet: true

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      ilp_learner.hidden: "[64,64,64],[32,32]"
      ilp_learner.passes: 2,4
      ilp_learner.beta: 0.3,0.7
