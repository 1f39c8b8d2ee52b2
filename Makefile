# Quickstart: `make run` (the default experiment) and `make test`.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: install install-ray run test bench table-control fig-control reproduce-control sweep-control table-sweep smoke-mvc labels-mvc reproduce-mvc sweep-mvc table-sweep-mvc sweep-ilp table-sweep-ilp sweep-path table-sweep-path \
	bench-mvc table-mvc fig-mvc smoke-path reproduce-path maps-path bench-path table-path fig-path clean

install: $(STAMP)

# constraints.txt pins every dependency (torch==2.13.0, the CPU build on this machine's disk).
$(STAMP): pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

# The optional Hydra Ray launcher (hydra/launcher=ray), pinned by constraints-ray.txt. Not a pip
# extra: hydra-ray-launcher 1.2.2 declares cloudpickle<3 against our cloudpickle 3.1.3, so ray (core)
# is installed with its own dependencies and the launcher with --no-deps (it imports only ray and hydra).
install-ray: install
	$(PY) -m pip install --quiet -c constraints.txt -c constraints-ray.txt ray
	$(PY) -m pip install --quiet --no-deps -c constraints.txt -c constraints-ray.txt hydra-ray-launcher

run: install
	$(VENV)/bin/copier-run

# Both cores (pytest-xdist): a file's tests stay on one worker, so its module fixtures are made once;
# the 25 slowest tests are listed at the end, so where the time goes is in every CI log.
test: install
	$(PY) -m pytest -q -n 2 --dist loadfile --durations=25

# Throughput of the runner against the raw simulator and SB3 PPO (writes results/bench/bench.csv).
bench: install
	$(PY) scripts/bench.py --steps 200000 --memory

# The control experiment's Appendix table in three metrics, with IQM, P(CoPiEr > PG) and the
# claims table (results/tables/control*.{md,tex,csv}), and Figure 4 (control.png/.pdf: greedy
# return; control_train.png/.pdf: the training-episode return, the closest to the paper's metric).
table-control: install
	$(PY) scripts/control_table.py --results results/control --out results/tables
	$(PY) scripts/control_claims.py --results results/control --out results/tables

fig-control: install
	$(PY) scripts/control_figure.py --results results/control --out results/figures
	$(PY) scripts/control_figure.py --results results/control --out results/figures --metric train

# The held-out sweeps (seeds 100-102) that chose Swimmer's learner and each env's lam, then their
# table (results/tables/sweep.{md,csv}). Swimmer's lam runs use the learner configs/env/swimmer.yaml
# holds, which the first two commands chose; its single-view reference is the chosen one of those.
sweep-control: install
	$(VENV)/bin/copier-run experiment=sweep_swimmer env.learner.n_steps=256 env.learner.n_envs=8
	$(VENV)/bin/copier-run experiment=sweep_swimmer env.learner.n_steps=1000 env.learner.n_envs=2
	$(VENV)/bin/copier-run experiment=sweep_lam
	$(VENV)/bin/copier-run experiment=sweep_lam env=acrobot,hopper method=single 'lam=$${env.lam}' results_dir=results/sweeps/lam/single
	$(MAKE) table-sweep

table-sweep: install
	$(PY) scripts/sweep_table.py --results results/sweeps --out results/tables

# The paper's control experiment: the sweep (skips complete runs, resumes killed ones), then the
# table and the figure from its per-seed CSVs.
reproduce-control: install
	$(VENV)/bin/copier-run experiment=control_table
	$(MAKE) table-control fig-control

# Minimum vertex cover (Section 6.2, Figure 5). The smoke run takes a few minutes on 2 cores.
# copier first and the other learned methods last: they copy its round 0 once it is made (docs/mvc.md)
MVC_METHODS := copier,scip,approx,oracle,greedy,greedy_pruned,single,retrospective
smoke-mvc: install
	$(VENV)/bin/copier-run -m hydra/launcher=joblib env=mvc experiment=mvc_smoke method=$(MVC_METHODS) \
	    results_dir=results/runs/mvc-smoke
	$(PY) scripts/comb_table.py --family mvc --results results/runs/mvc-smoke --out results/runs/mvc-smoke/tables

# Figure 5 (configs/experiment/mvc_figure5.yaml); gurobi joins when installed. Each scale's labels come
# first (method=labels: the expensive, reusable part, committed on their own; each scale's label
# settings: docs/mvc.md), then every method at every scale (or some: MVC_SCALES=300-400), two jobs at a
# time, then at 100-200 the learned methods' other training seeds (MVC_SEEDS; the instances fixed, the
# untrained methods' one run stands for every seed).
MVC_ALL := $(MVC_METHODS)$(shell $(PY) -c 'import gurobipy' 2>/dev/null && echo ,gurobi)
MVC_SCALES := 100-200,200-300,300-400,400-500
MVC_SEEDS := 1,2
MVC_LEARNED := copier,single,retrospective
labels-mvc: install
	$(VENV)/bin/copier-run -m env=mvc experiment=mvc_figure5 env.scale=$(MVC_SCALES) method=labels env.label_jobs=2 \
	    hydra.launcher.n_jobs=1
	$(PY) scripts/mvc_labels.py --results results --out results/tables

reproduce-mvc: labels-mvc
	$(VENV)/bin/copier-run -m env=mvc experiment=mvc_figure5 env.scale=$(MVC_SCALES) method=$(MVC_ALL)
	$(if $(findstring 100-200,$(MVC_SCALES)),$(VENV)/bin/copier-run -m env=mvc experiment=mvc_figure5 env.scale=100-200 \
	    method=$(MVC_LEARNED) seed=$(MVC_SEEDS))
	$(MAKE) table-mvc fig-mvc

# The held-out sweep that chose graph_learner.demo_c (validation graphs only; rule in the config),
# then its table (results/tables/sweep_mvc.{md,csv}).
sweep-mvc: install
	$(VENV)/bin/copier-run experiment=sweep_mvc
	$(MAKE) table-sweep-mvc

table-sweep-mvc: install
	$(PY) scripts/comb_sweep.py --results results/sweeps/mvc --out results/tables

# The held-out sweep that chose the ILP view's RankNet and DAgger settings (validation graphs only; rule
# in the config), SCIP's default and the oracle on the same graphs for reference, then its table
# (results/tables/sweep_ilp.{md,csv}).
sweep-ilp: install
	$(VENV)/bin/copier-run experiment=sweep_ilp
	$(VENV)/bin/copier-run experiment=sweep_ilp hydra.mode=RUN method=scip results_dir=results/sweeps/ilp/reference
	$(VENV)/bin/copier-run experiment=sweep_ilp hydra.mode=RUN method=oracle results_dir=results/sweeps/ilp/reference
	$(MAKE) table-sweep-ilp

table-sweep-ilp: install
	$(PY) scripts/comb_sweep.py --sweep ilp --results results/sweeps/ilp --out results/tables

# The held-out sweep that chooses the path views' RankNet and DAgger settings (validation maps only;
# rule in the config), then its table (results/tables/sweep_path.{md,csv}).
sweep-path: install
	$(VENV)/bin/copier-run experiment=sweep_path
	$(MAKE) table-sweep-path

table-sweep-path: install
	$(PY) scripts/comb_sweep.py --sweep path --results results/sweeps/path --out results/tables

# The learned node selector against SCIP's default (results/bench/nodesel.csv) and S2V-DQN's cover time.
bench-mvc: install
	$(PY) scripts/bench_mvc.py --out results/bench

# Figure 5's table and the claims table (results/tables/mvc.{md,csv}, mvc_claims.{md,csv}).
table-mvc: install
	$(PY) scripts/comb_table.py --family mvc --results results --out results/tables --whole-scales
	$(PY) scripts/comb_claims.py --family mvc --results results --out results/tables --whole-scales
	$(PY) scripts/mvc_labels.py --results results --out results/tables

fig-mvc: install
	$(PY) scripts/comb_table.py --family mvc --results results --out results/tables --figure results/figures/mvc.png --whole-scales

# Risk-aware path planning (Section 6.3). The smoke run takes a few minutes on 2 cores.
# the learned methods last but copier: they copy its round 0 (docs/mvc.md)
PATH_METHODS := copier,scip,scip_qcqp,scip_sum,single,retrospective
smoke-path: install
	$(VENV)/bin/copier-run -m hydra/launcher=joblib env=path_planning experiment=path_smoke method=$(PATH_METHODS) \
	    results_dir=results/runs/path-smoke
	$(PY) scripts/comb_table.py --family path_planning --results results/runs/path-smoke --out results/runs/path-smoke/tables

# The path figure (configs/experiment/path_figure.yaml, 150 maps): the labels first (method=labels,
# committed on their own), every method, then the learned methods' other training seeds (PATH_SEEDS;
# the maps fixed, the untrained methods' one run stands for every seed).
PATH_ALL := $(PATH_METHODS)$(shell $(PY) -c 'import gurobipy' 2>/dev/null && echo ,gurobi)
PATH_SEEDS := 1,2
PATH_LEARNED := copier,single,retrospective
reproduce-path: install
	$(VENV)/bin/copier-run env=path_planning experiment=path_figure method=labels
	$(VENV)/bin/copier-run -m env=path_planning experiment=path_figure method=$(PATH_ALL)
	$(VENV)/bin/copier-run -m env=path_planning experiment=path_figure method=$(PATH_LEARNED) seed=$(PATH_SEEDS)
	$(MAKE) table-path fig-path

# The two map generators measured: blocked straight lines, MILP sizes, solves (results/path/path_maps.csv).
maps-path: install
	$(PY) scripts/path_maps.py --out results/path/path_maps.csv

# The learned node selector against SCIP's default on both views (results/bench/nodesel_path.csv).
bench-path: install
	$(PY) scripts/bench_path.py --out results/bench

table-path: install
	$(PY) scripts/comb_table.py --family path_planning --results results --out results/tables --whole-scales
	$(PY) scripts/comb_claims.py --family path_planning --results results --out results/tables --whole-scales

fig-path: install
	$(PY) scripts/comb_table.py --family path_planning --results results --out results/tables --figure results/figures/path.png --whole-scales

clean:
	rm -rf $(VENV) *.egg-info
