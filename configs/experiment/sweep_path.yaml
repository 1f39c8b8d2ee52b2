# @package _global_
# The held-out sweep that chooses the path-planning views' RankNet and DAgger settings (issue 16,
# section 4: settings chosen "on the validation graphs and maps"): experiment=path_figure's maps,
# labels, node budgets and settings, but round 0 only (env.rounds=0: DAgger on the labelled maps, the
# oracle aimed at their labels, model selection on the validation maps' oracle pairs, as round 0 of
# every run does), then both views' budgeted solves of the validation maps (env.eval_split=validation:
# the test maps are never labelled or solved by it). Both views take each job's settings (the QCQP
# view's keys follow the MILP view's); each view's setting is then chosen on its own rows.
#   copier-run experiment=sweep_path         # `make sweep-path`, then `make table-sweep-path`
# The rule, fixed before the sweep ran, per view (MILP (DAgger), QCQP (DAgger)): the fewest validation
# maps without a feasible path, then the smallest mean primal gap to the validation labels over the
# maps every setting of that view solved; ties: fewer DAgger passes, then the smaller network.
# scripts/comb_sweep.py --sweep path applies it; configs/{milp,qcqp}_learner/ranknet.yaml hold the
# winners (tests/test_comb_sweep.py checks that they do, once the sweep is committed).
defaults:
  - path_figure
  - override /env: path_planning
  - _self_

env:
  eval_split: validation
  rounds: 0
  # The maps the sweep ran on (its committed records), experiment=path_figure's until it grew to 150
  # maps: their first 10 labelled and 5 validation maps are that set's first (same seeds), but the
  # views' settings were chosen on these 5 validation maps, not re-swept on its 25.
  sizes: {labelled: 10, unlabelled: 20, validation: 5, test: 20}
  data_dir: results/path_planning
method: single
qcqp_learner:
  hidden: ${milp_learner.hidden}
  passes: ${milp_learner.passes}
results_dir: results/sweeps/path/hidden${join:${milp_learner.hidden}}_passes${milp_learner.passes}
quiet: true

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      milp_learner.hidden: "[64,64,64],[32,32]"
      milp_learner.passes: 2,4
