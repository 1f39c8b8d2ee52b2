# @package _global_
# Figure 5: the paper's split sizes (15 labelled, 60 unlabelled in 4 rounds of 15, 30 validation, 45
# test) at one scale, 100-200 unless env.scale says another; the node budget follows the scale (the
# original code's 100/200/300/400 nodes: configs/env/mvc.yaml) and every learner setting is the one
# chosen on 100-200's validation graphs (the paper tuned on the smallest scale only).
#   copier-run -m env=mvc experiment=mvc_figure5 env.scale=200-300 method=labels     # labels first
#   copier-run -m env=mvc experiment=mvc_figure5 env.scale=200-300 method=copier,scip,approx,oracle,greedy,greedy_pruned,single,retrospective
# (single and retrospective last: they copy copier's round 0 once it is complete, docs/mvc.md;
# `make reproduce-mvc` runs the four scales, labels first, adds gurobi when gurobipy is installed, then
# 100-200's training seeds 1 and 2 of the learned methods.)
# Departures from the defaults, for time (the wall times measured: docs/mvc.md, "The committed reproduction"):
# - labels at 100-200: SCIP 10 CPU s per labelled and validation graph, 20 s per test graph (defaults
#   60 / 120; their proved gaps and the pruned-greedy anchor: results/tables/mvc_labels.md); too short
#   for the larger scales, whose labels then lose to pruned greedy, so those keep 60 / 120 s with
#   env.label_start=best_of (config.MVC_FIGURE5_LABELS, docs/mvc.md);
# - S2V-DQN: 300 DQN updates per round (default 2000), epsilon annealed over the run's 1200 updates
#   (default 10000); with model selection every 50 updates on the 30 validation graphs (s2v.yaml).
#   Measured (method=single's training, one core): round 0 (800 cloning steps) 80-140 s, a DQN round
#   70-100 s; validation 1.0113 after round 0, 1.0105 after round 1 (committed seed 0, demo_c 5).
# The graphs and their labels live beside the records (results/mvc/<scale>/instances_0) and are
# committed with them, so the committed run can be re-checked without relabelling.
defaults:
  - override /hydra/launcher: joblib

env:
  scale: 100-200
  rounds: 4
  # per scale (config.MVC_FIGURE5_LABELS): 10 / 20 CPU s from nothing at 100-200; 60 / 120 s, best_of, above
  label_time_limit: ${mvc_figure5_labels:${.scale},label_time_limit}
  best_time_limit: ${mvc_figure5_labels:${.scale},best_time_limit}
  label_start: ${mvc_figure5_labels:${.scale},label_start}
  data_dir: results/mvc
graph_learner:
  steps_per_round: 300
  eps_steps: 1200
results_dir: results
seed: 0
quiet: false

hydra:
  launcher:
    n_jobs: 2   # one method per core; SCIP single-threaded, one torch thread per job
