"""The path-planning experiment through the CLI: bad values, a tiny end-to-end run, its records."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from copier_run.cli import CONFIGS
from copier_run.precheck import check_command_line
from test_cli import ok, run_cli

#: a run of well under a minute: 2 labelled, 2 unlabelled (one round), 1 validation, 2 test maps
TINY_PATH = ["env=path_planning", "experiment=path_smoke", "env.rounds=1",
             "env.sizes={labelled: 2, unlabelled: 2, validation: 1, test: 2}", "quiet=true"]


@pytest.mark.parametrize("args,start", [
    (["env=path_planning", "env.maps=tiny"], "env.maps=tiny"),
    (["env=path_planning", "env.waypoints=1"], "env.waypoints=1"),
    (["env=path_planning", "env.milp_node_budget=0"], "env.milp_node_budget=0"),
    (["env=path_planning", "env.qcqp_node_budget=-5"], "env.qcqp_node_budget=-5"),
    (["env=path_planning", "env.risk_bound=0.7"], "env.risk_bound=0.7"),
    (["env=path_planning", "env.sigma2=nan"], "env.sigma2=nan"),
    (["env=path_planning", "env.rounds=7"], "env.sizes.unlabelled=64"),
    (["env=path_planning", "method=approx"], "method=approx"),
    (["env=path_planning", "views=odd_even"], "views=odd_even"),
    (["env=path_planning", "graph_learner.margin=1"], "graph_learner.margin=1"),
    (["env=path_planning", "qcqp_learner.beta=2"], "qcqp_learner.beta=2"),
    (["env=path_planning", "milp_learner.passes=0"], "milp_learner.passes=0"),
    (["env=mvc", "milp_learner.beta=0.5"], "milp_learner.beta=0.5"),
    (["env=mvc", "env.waypoints=10"], "env.waypoints=10"),
    (["env=hopper", "env.maps=code"], "env.maps=code"),
])
def test_values_of_another_family_or_out_of_range_are_one_line(tmp_path, args, start):
    line = check_command_line(CONFIGS, [*args, f"results_dir={tmp_path / 'res'}"])
    assert line is not None and line.startswith(start), line
    assert "\n" not in line
    assert not (tmp_path / "res").exists()


def test_exchange_to_belongs_to_both_combinatorial_families(tmp_path):
    for env in ("mvc", "path_planning"):
        assert check_command_line(CONFIGS, [f"env={env}", "exchange.to=both", f"results_dir={tmp_path}", "--cfg", "job"]) is None


def clearance(p, rect) -> float:
    """Distance from p to a rectangle, in the rectangle's own frame (independent of path.distance):
    centre c, unit axes u, v along two sides, half sides a, b; outside excess per axis, then norm."""
    c = np.mean(rect, axis=0)
    u = np.subtract(rect[1], rect[0])
    v = np.subtract(rect[3], rect[0])
    a, b = np.linalg.norm(u) / 2, np.linalg.norm(v) / 2
    q = np.subtract(p, c)
    du = max(abs(q @ (u / (2 * a))) - a, 0.0)
    dv = max(abs(q @ (v / (2 * b))) - b, 0.0)
    return math.hypot(du, dv)


@pytest.fixture(scope="module")
def path_run(shared_runs):
    """TINY_PATH complete, made once per session (conftest.py): tests copy it before changing it."""
    r = shared_runs.get("path-tiny")
    base = r.cwd
    return r, base / "res" / "path_planning" / "smoke_n8" / "copier" / "seed_0", base / "data" / "smoke" / "instances_0"


def test_every_counted_path_is_clear_of_every_rectangle_and_costs_its_length(path_run):
    r, stem, data = path_run
    sols = sorted(stem.with_suffix(".solutions").rglob("*.json"))
    assert sols, "no solutions written"
    from scipy.stats import norm  # not the checker's statistics.NormalDist
    for p in sols:
        d = json.loads(p.read_text())
        assert set(d) >= {"map", "method", "waypoints", "cost"}
        if d["cost"] is None:
            continue  # recorded as infeasible (counted as such by the table)
        m = json.loads(next(data.rglob(f"{d['map']}.json")).read_text())
        w = d["waypoints"]
        assert len(w) == 9 and w[0] == pytest.approx([0, 0], abs=1e-5) and w[-1] == pytest.approx([1, 1], abs=1e-5)
        # one total risk 0.005 over 8 segments x the map's obstacles; waypoint k ends segment k - 1,
        # whose margin is Phi^-1(1 - delta) sqrt(k 1e-4)
        z = norm.isf(0.005 / (8 * len(m["obstacles"])))
        for k, pt in enumerate(w[1:], start=1):
            for rect in m["obstacles"]:
                assert clearance(pt, rect) >= z * math.sqrt(k * 1e-4) - 1e-5, (p, k)
        # the cost is the path's Euclidean length
        assert d["cost"] == pytest.approx(sum(math.dist(a, b) for a, b in zip(w, w[1:])), rel=1e-9)


def test_csv_rows_final_is_the_better_view(path_run):
    r, stem, data = path_run
    with open(stem.with_suffix(".csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["round", "split", "map", "method", "objective", "nodes", "seconds", "gap"]
    test = [row for row in rows if row["split"] == "test"]
    for name in {row["map"] for row in test}:
        by = {row["method"]: float(row["objective"]) for row in test if row["map"] == name}
        assert set(by) == {"milp", "qcqp", "final"}
        assert by["final"] == min(v for k, v in by.items() if k != "final" and math.isfinite(v))
    assert {row["method"] for row in rows if row["split"] == "unlabelled"} == {"milp", "qcqp"}


def test_lost_csv_is_rebuilt_from_the_solutions_and_a_tampered_path_is_refused(path_run, tmp_path):
    import shutil

    r, stem, data = path_run
    res = tmp_path / "res"
    shutil.copytree(stem.parent.parent.parent.parent, res)
    mine = res / "path_planning" / "smoke_n8" / "copier" / "seed_0"
    before = mine.with_suffix(".csv").read_text()
    mine.with_suffix(".csv").unlink()
    meta = json.loads(mine.with_suffix(".json").read_text())
    meta["status"] = "running"  # as a kill leaves it
    mine.with_suffix(".json").write_text(json.dumps(meta))
    args = [*TINY_PATH, f"env.data_dir={data.parent.parent}"]
    ok(run_cli(tmp_path, *args, res=res))
    assert mine.with_suffix(".csv").read_text() == before
    # move a waypoint of a counted path onto an obstacle's centre
    p = next(q for q in sorted(mine.with_suffix(".solutions").rglob("*.json")) if json.loads(q.read_text())["cost"])
    d = json.loads(p.read_text())
    m = json.loads(next(data.rglob(f"{d['map']}.json")).read_text())
    d["waypoints"][3] = np.mean(m["obstacles"][0], axis=0).tolist()
    p.write_text(json.dumps(d))
    mine.with_suffix(".json").write_text(json.dumps(meta))
    bad = run_cli(tmp_path, *args, res=res)
    assert bad.returncode == 1 and "Traceback" not in bad.output, bad.describe()
    (line,) = bad.stderr.strip().splitlines()
    assert str(p) in line and "never counted" in line


def test_table_counts_maps_without_a_feasible_path_beside_the_mean(tmp_path):
    """comb_table's arithmetic on hand-made rows: a NaN objective is counted, never averaged. The
    script itself refuses hand-made CSVs (no solution files or config beside them: no run's records)."""
    import importlib.util
    import io
    import subprocess
    import sys

    import pandas as pd

    root = tmp_path / "res" / "path_planning" / "code_n20"
    cols = "round,split,map,method,objective,nodes,seconds,gap,crossings\n"
    runs = {"copier": ["3,test,m0,final,2.0,1,0,0,0", "3,test,m1,final,4.0,1,0,0,0"],
            "scip": ["3,test,m0,scip,3.0,1,0,0,0", "3,test,m1,scip,,1,0,,"]}
    for run, lines in runs.items():
        (root / run).mkdir(parents=True)
        (root / run / "seed_0.csv").write_text(cols + "\n".join(lines) + "\n")
        (root / run / "seed_0.json").write_text(json.dumps({"status": "complete"}))
    script = Path(CONFIGS).parent / "scripts" / "comb_table.py"
    out = tmp_path / "tables"
    p = subprocess.run([sys.executable, str(script), "--family", "path_planning", "--results", str(tmp_path / "res"),
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and not out.exists(), p.stderr
    assert p.stderr.splitlines()[0] == (f"comb_table: error: {root / 'copier' / 'seed_0.yaml'}: missing beside seed_0.csv; "
                                        "these are not a run's records")
    spec = importlib.util.spec_from_file_location("comb_table_hand_made", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    frames = []
    for run, lines in runs.items():
        d = pd.read_csv(io.StringIO(cols + "\n".join(lines) + "\n")).rename(columns={"map": "instance"})
        d["scale"], d["run"], d["seed"] = "code_n20", run, 0
        frames.append(d)
    t = pd.DataFrame(mod.compute(pd.concat(frames, ignore_index=True), "path_planning")).set_index("method")
    # SCIP: (3 - 2) / 2 = 0.5 on m0, no path on m1
    assert t.loc["SCIP on the MILP (same node budget)", "mean"] == pytest.approx(0.5)
    assert t.loc["SCIP on the MILP (same node budget)", "n"] == 1
    assert t.loc["SCIP on the MILP (same node budget)", "infeasible"] == 1
    assert t.loc["CoPiEr Final", "mean"] == 0 and t.loc["CoPiEr Final", "infeasible"] == 0