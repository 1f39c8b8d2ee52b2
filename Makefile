# Quickstart: `make run` (the default experiment) and `make test`.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: install run test bench table-control fig-control reproduce-control clean

install: $(STAMP)

# constraints.txt pins every dependency (torch==2.13.0, the CPU build on this machine's disk).
$(STAMP): pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

run: install
	$(VENV)/bin/copier-run

test: install
	$(PY) -m pytest -q

# Throughput of the runner against the raw simulator and SB3 PPO (writes results/bench/bench.csv).
bench: install
	$(PY) scripts/bench.py --steps 200000 --memory

# The control experiment's Appendix table (control.md/.tex/.csv) and Figure 4 (control.png/.pdf)
# from the runs under results/control (see scripts/control_table.py, scripts/control_figure.py).
table-control: install
	$(PY) scripts/control_table.py --results results/control --out results/tables

fig-control: install
	$(PY) scripts/control_figure.py --results results/control --out results/figures

# The paper's control experiment: the sweep (skips complete runs, resumes killed ones), then the
# table and the figure from its per-seed CSVs.
reproduce-control: install
	$(VENV)/bin/copier-run experiment=control_table
	$(MAKE) table-control fig-control

clean:
	rm -rf $(VENV) *.egg-info
