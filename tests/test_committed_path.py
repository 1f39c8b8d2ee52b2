"""The committed path-planning reproduction (experiment=path_figure): every committed path passes the
independent checker (path_check.py) at the cost its row reports, the table and figure are what comb_table.py
makes from the committed CSVs, and the code still makes those CSVs (the SCIP baseline's test rows
re-solved, and the co-trained views' first round-1 solves re-run from the committed round-0 ranking
models; DAgger's aggregated pairs beside them, 19 MB, are not committed and solving needs none)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import reruns

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
RUNS = RESULTS / "path_planning" / "code_n20"
METHODS = ("copier", "single", "retrospective", "scip", "scip_qcqp", "scip_sum")
LEARNED = ("copier", "single", "retrospective")
#: the learned methods' training seeds (the maps fixed): issue 17 asks for 0, 1 and 2. A seed's runs are
#: committed one by one as they complete (or part-way, to be resumed); the tables take a seed once all
#: three learned runs have it complete (comb_table.whole_seeds)
TRAINING_SEEDS = (0, 1, 2)
#: every committed run with solutions, found on disk, so that none lands unchecked (gurobi's rows are
#: all skipped by the licence: no path to check)
RUN_SEEDS = sorted((p.parent.name, int(p.stem.split("_")[1])) for p in RUNS.glob("*/seed_*.json") if p.parent.name != "gurobi")


def _plan(method: str, seed: int = 0, complete: bool = True):
    from copier_run.combinatorial.path_run import make_path_plan

    stem = RUNS / method / f"seed_{seed}"
    status = json.loads(stem.with_suffix(".json").read_text())["status"]
    assert status == "complete" or (not complete and status in ("interrupted", "running")), (stem, status)
    if status != "complete" and not stem.with_suffix(".csv").exists():  # stopped before its first round's end
        return make_path_plan(_saved(stem)), pd.DataFrame(columns=["round", "map", "method", "objective"])
    return make_path_plan(_saved(stem)), pd.read_csv(stem.with_suffix(".csv"))


def _saved(stem: Path):
    from copier_run.config import load_saved

    cfg = load_saved(stem.with_suffix(".yaml"))
    cfg.env.data_dir = str(RESULTS / "path_planning" / "maps150")  # the committed maps, wherever the clone is
    return cfg


def test_every_method_is_committed_at_the_documented_scale():
    for method in METHODS:
        plan, rows = _plan(method)
        env = plan.cfg.env
        assert (env.maps, env.waypoints, env.milp_node_budget, env.qcqp_node_budget) == ("code", 20, 500, 5000)
        # the paper's 150 maps, 50 of them test; the other 100 split as configs/experiment/path_figure.yaml says
        assert (env.sizes.labelled, env.sizes.unlabelled, env.sizes.validation, env.sizes.test) == (15, 60, 25, 50)
        test = rows[rows["split"] == "test"]
        assert test["map"].nunique() == 50, method
        # the untrained methods run once (their seed is no learner's); the learned ones at the training seeds
        seeds = {s for m, s in RUN_SEEDS if m == method}
        assert seeds <= set(TRAINING_SEEDS) if method in LEARNED else seeds == {0}, (method, seeds)


@pytest.mark.parametrize("method,seed", RUN_SEEDS)
def test_every_committed_path_passes_the_checker_and_costs_its_length(method, seed):
    # path_check.check_path: the one definition of feasible (start, goal, moves, every point of every
    # segment at its margin from every true rectangle); given the file's cost it also refuses a cost that
    # is not the checker's own Euclidean length, so the CSV's objective must be that cost.
    from copier_run.combinatorial import path_check
    from copier_run.combinatorial.path_run import PATH, plan_spec

    plan, rows = _plan(method, seed, complete=False)  # a run in progress too: its paths so far
    complete = json.loads(plan.stem.with_suffix(".json").read_text())["status"] == "complete"
    spec = plan_spec(plan.cfg.env)
    maps = {m.name: m for split in PATH.instances(plan).values() for m in split}
    rows = rows.set_index(["round", "map", "method"])
    n = 0
    for p in sorted(plan.stem.with_suffix(".solutions").rglob("*.json")):
        d = json.loads(p.read_text())
        rnd = int(p.parent.parent.name.split("_")[1])
        key = (rnd, d["map"], d["method"])
        # a run in progress writes its CSV at each round's end: the round it is in has no rows yet
        row = rows.loc[key] if complete or key in rows.index else None
        if d["cost"] is None:
            assert row is None or math.isnan(row["objective"])
            continue
        v = path_check.check_path(maps[d["map"]].m, d["waypoints"], d["cost"], spec)
        assert v.feasible, (p, v.reason)
        assert row is None or row["objective"] == d["cost"], p
        n += 1
    assert n > 0


def test_committed_path_tables_and_figure_regenerate_byte_for_byte(tmp_path):
    for script, extra in (("comb_table.py", ["--figure", str(tmp_path / "path.png"), "--whole-scales"]),
                          ("comb_claims.py", ["--whole-scales"])):  # as make table-path and fig-path run them
        p = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--family", "path_planning",
                            "--results", str(RESULTS), "--out", str(tmp_path), *extra],
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
    for name in ("path.md", "path.csv", "path_claims.md", "path_claims.csv"):
        assert (tmp_path / name).read_bytes() == (RESULTS / "tables" / name).read_bytes(), name
    assert (tmp_path / "path.png").read_bytes() == (RESULTS / "figures" / "path.png").read_bytes()


def test_docs_path_page_copies_the_generated_path_tables():
    from test_committed_results import assert_docs_copy

    assert_docs_copy(("path.md", "path_claims.md"), "make table-path")


@pytest.mark.parametrize("method,n", [("scip", 2), ("scip_qcqp", 1)])
def test_committed_scip_rows_are_what_the_code_solves(method, n):
    from copier_run.combinatorial.path_run import PATH

    plan, rows = _plan(method)
    keys = ["round", "split", "map", "method"]
    solved = []
    for m in PATH.instances(plan)["test"][:n]:
        r = PATH.baseline(plan, m)
        solved.append({"round": plan.cfg.env.rounds + 1, "split": "test", "map": m.name, "method": method,
                       "objective": r.objective, "nodes": r.nodes})
    if reruns.recording():
        reruns.record(RUNS / method / "seed_0", pd.DataFrame(solved), keys)
    test = reruns.expected(RUNS / method / "seed_0", rows, keys)  # this machine kind's rows where recorded (tests/reruns.py)
    test = test[test["split"] == "test"].set_index("map")
    for s in solved:
        assert (s["objective"], s["nodes"]) == (test.loc[s["map"], "objective"], test.loc[s["map"], "nodes"]), s["map"]


def test_committed_copier_round_1_starts_as_the_round_0_models_solve():
    from copier_run.combinatorial import instances as instlib
    from copier_run.combinatorial.experiment import models_dir
    from copier_run.combinatorial.path_run import PATH

    plan, rows = _plan("copier")
    views = [PATH.view(plan, name) for name in ("milp", "qcqp")]
    for v in views:
        v.load(models_dir(plan, 0) / f"{v.name}.pt")
    batch = instlib.unlabelled_batches(PATH.instances(plan)["unlabelled"], plan.cfg.env.rounds)[0][:2]
    keys = ["round", "split", "map", "method"]
    solved = {(m.name, v.name): v.solve(m) for m in batch for v in views}
    if reruns.recording():
        reruns.record(RUNS / "copier" / "seed_0", pd.DataFrame([{"round": 1, "split": "unlabelled", "map": k[0], "method": k[1],
                                                "objective": r.objective if r.feasible else math.nan, "nodes": r.nodes}
                                               for k, r in solved.items()]), keys)
    expected = reruns.expected(RUNS / "copier" / "seed_0", rows, keys)  # this machine kind's rows where recorded (tests/reruns.py)
    first = expected[(expected["round"] == 1)].set_index(["map", "method"])
    assert first.loc[[(m.name, v.name) for m in batch for v in views], "objective"].notna().sum() >= 3
    for (name, view), r in solved.items():
        v = next(x for x in views if x.name == view)
        row = first.loc[(name, view)]
        assert r.nodes == row["nodes"], v.name
        if r.feasible:
            assert r.objective == row["objective"], v.name
        else:  # no feasible path within the budget: NaN in the committed row
            assert math.isnan(row["objective"]), v.name
