"""The MVC experiment through the CLI: bad values, a tiny end-to-end run, its records, reruns."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from copier_run.cli import CONFIGS
from copier_run.precheck import check_command_line
from test_cli import ok, run_cli

#: a run of a few seconds: 2 labelled, 2 unlabelled (one round), 1 validation, 3 test graphs
TINY_MVC = ["env=mvc", "experiment=mvc_smoke", "env.rounds=1",
            "env.sizes={labelled: 2, unlabelled: 2, validation: 1, test: 3}",
            "graph_learner.steps_per_round=30", "graph_learner.bc_steps=5", "quiet=true"]


@pytest.mark.parametrize("args,start", [
    (["env=mvc", "env.scale=1-2"], "env.scale=1-2"),
    (["env=mvc", "env.node_budget=0"], "env.node_budget=0"),
    (["env=mvc", "env.rounds=7"], "env.sizes.unlabelled=60"),  # 60 graphs are no 7 whole batches
    (["env=mvc", "views=odd_even"], "views=odd_even"),
    (["env=mvc", "learner.gamma=0.9"], "learner.gamma=0.9"),
    (["env=mvc", "method=union"], "method=union"),
    (["env=mvc", "graph_learner.batch_size=0"], "graph_learner.batch_size=0"),
    (["env=mvc", "ilp_learner.beta=2"], "ilp_learner.beta=2"),
    (["env=hopper", "env.node_budget=100"], "env.node_budget=100"),
    (["env=hopper", "method=scip"], "method=scip"),
    (["env=acrobot", "graph_learner.margin=1"], "graph_learner.margin=1"),
    (["env=acrobot", "exchange.to=both"], "exchange.to=both"),
])
def test_values_of_another_family_or_out_of_range_are_one_line(tmp_path, args, start):
    line = check_command_line(CONFIGS, [*args, f"results_dir={tmp_path / 'res'}"])
    assert line is not None and line.startswith(start), line
    assert "\n" not in line
    assert not (tmp_path / "res").exists()


def edges_of(path: Path) -> list[tuple[int, int]]:
    """The edges of an edgelist file, parsed here without networkx (independent of the code)."""
    out = []
    for line in path.read_text().splitlines():
        u, v = line.split()[:2]
        out.append((int(u), int(v)))
    return out


@pytest.fixture(scope="module")
def mvc_run(shared_runs):
    """TINY_MVC complete, made once per session (conftest.py): tests copy it before changing it."""
    r = shared_runs.get("mvc-tiny")
    base = r.cwd
    return r, base / "res" / "mvc" / "20-40" / "copier" / "seed_0", base / "data" / "20-40" / "instances_0"


def test_every_counted_cover_covers_every_edge(mvc_run):
    r, stem, data = mvc_run
    sols = sorted(stem.with_suffix(".solutions").rglob("*.json"))
    assert sols, "no solutions written"
    for p in sols:
        d = json.loads(p.read_text())
        assert set(d) >= {"graph", "method", "cover", "objective"}
        graph = next(data.rglob(f"{d['graph']}.edgelist"))
        cover = set(d["cover"])
        assert d["objective"] == len(cover) == len(d["cover"])
        assert all(u in cover or v in cover for u, v in edges_of(graph)), f"{p} leaves an edge uncovered"


def test_csv_rows_final_is_the_better_view_and_gaps(mvc_run):
    r, stem, data = mvc_run
    with open(stem.with_suffix(".csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["round", "split", "graph", "method", "objective", "nodes", "seconds", "gap"]
    test = [row for row in rows if row["split"] == "test"]
    graphs = sorted({row["graph"] for row in test})
    assert len(graphs) == 3
    for g in graphs:
        by = {row["method"]: float(row["objective"]) for row in test if row["graph"] == g}
        assert set(by) == {"graph", "ilp", "final"}
        assert by["final"] == min(by["graph"], by["ilp"])
        best = json.loads(next(data.rglob(f"{g}.label.json")).read_text())["objective"]
        for row in test:
            if row["graph"] == g:
                assert float(row["gap"]) == pytest.approx((float(row["objective"]) - best) / best)
    unl = [row for row in rows if row["split"] == "unlabelled"]
    assert {row["method"] for row in unl} == {"graph", "ilp"} and len(unl) == 4
    meta = json.loads(stem.with_suffix(".json").read_text())
    assert meta["status"] == "complete"


def test_rerun_skips_and_a_lost_csv_is_rebuilt_from_the_solutions(mvc_run, tmp_path):
    import shutil

    r, shared_stem, data = mvc_run
    shutil.copytree(r.res, tmp_path / "res")  # the shared run stays as it is
    stem = tmp_path / "res" / "mvc" / "20-40" / "copier" / "seed_0"
    again = ok(run_cli(tmp_path, *[a for a in TINY_MVC if a != "quiet=true"], f"env.data_dir={data.parent.parent}"))
    assert "complete:" in again.stdout
    before = stem.with_suffix(".csv").read_text()
    stem.with_suffix(".csv").unlink()
    meta = json.loads(stem.with_suffix(".json").read_text())
    meta["status"] = "running"  # as a kill leaves it
    stem.with_suffix(".json").write_text(json.dumps(meta))
    ok(run_cli(tmp_path, *TINY_MVC, f"env.data_dir={data.parent.parent}"))
    assert stem.with_suffix(".csv").read_text() == before


def test_a_tampered_solution_is_refused_not_counted(mvc_run, tmp_path):
    import shutil

    r, stem, data = mvc_run
    res = tmp_path / "res"
    shutil.copytree(stem.parent.parent.parent.parent, res)
    mine = res / "mvc" / "20-40" / "copier" / "seed_0"
    p = sorted(mine.with_suffix(".solutions").rglob("*.json"))[-1]
    d = json.loads(p.read_text())
    d["cover"] = d["cover"][1:]
    d["objective"] -= 1
    p.write_text(json.dumps(d))
    meta = json.loads(mine.with_suffix(".json").read_text())
    meta["status"] = "running"
    mine.with_suffix(".json").write_text(json.dumps(meta))
    bad = run_cli(tmp_path, *TINY_MVC, f"env.data_dir={data.parent.parent}", res=res)
    assert bad.returncode == 1 and "Traceback" not in bad.output, bad.describe()
    (line,) = bad.stderr.strip().splitlines()
    assert str(p) in line and "never counted" in line


#: the CLI with a kill -9 of itself when the N-th solution file of round 1 is about to be written
KILLER = """
import os, signal, sys
from copier_run.combinatorial import mvc
_write, count = mvc.write_solution, [0]
def write_solution(path, *args, **kwargs):
    if "round_1" in str(path):
        count[0] += 1
        if count[0] == int(os.environ["COPIER_TEST_KILL_AT"]):
            os.kill(os.getpid(), signal.SIGKILL)
    return _write(path, *args, **kwargs)
mvc.write_solution = write_solution
from copier_run.cli import entry
sys.argv[0] = "copier-run"
entry()
"""


def _killed_at_the_third_round_1_solve(mvc_run, tmp_path):
    """The tiny copier run killed (SIGKILL) as its third round-1 solution is about to be written:
    (args to resume it, its stem, the uninterrupted run's stem, a snapshot of its solution files)."""
    import signal
    import subprocess
    import sys

    from test_cli import child_env

    r0, ref_stem, data = mvc_run
    res = tmp_path / "res"
    args = [*TINY_MVC, f"env.data_dir={data.parent.parent}", f"results_dir={res}"]
    p = subprocess.run([sys.executable, "-c", KILLER, *args], cwd=tmp_path, capture_output=True, text=True,
                       env={**child_env(), "COPIER_TEST_KILL_AT": "3"}, timeout=600)
    assert p.returncode == -signal.SIGKILL, p.stderr[-2000:]
    stem = res / "mvc" / "20-40" / "copier" / "seed_0"
    before = {q: q.stat().st_mtime_ns for q in stem.with_suffix(".solutions").rglob("*.json")}
    assert len([q for q in before if "round_1" in str(q)]) == 2  # killed before the third
    return args, stem, ref_stem, before


def _same_table(a: Path, b: Path) -> bool:
    keys = ("round", "split", "graph", "method", "objective", "nodes", "gap")
    with open(a, newline="") as f, open(b, newline="") as g:
        return [tuple(r[k] for k in keys) for r in csv.DictReader(f)] == [tuple(r[k] for k in keys) for r in csv.DictReader(g)]


def test_killed_mid_round_resumes_at_its_instance_and_matches_an_uninterrupted_run(mvc_run, tmp_path):
    args, stem, ref_stem, before = _killed_at_the_third_round_1_solve(mvc_run, tmp_path)
    ok(run_cli(tmp_path, *args))
    after = {q: q.stat().st_mtime_ns for q in stem.with_suffix(".solutions").rglob("*.json")}
    assert all(after[q] == t for q, t in before.items()), "a solution on disk was solved again"
    assert _same_table(stem.with_suffix(".csv"), ref_stem.with_suffix(".csv"))


def test_a_clone_of_a_committed_run_in_progress_learns_round_0_again_and_matches_an_uninterrupted_run(mvc_run, tmp_path):
    """What a fresh clone holds of a run committed part-way: the solutions and round 0's models, not
    the ILP view's DAgger pairs (.gitignore). Resuming after round 0 without them would start DAgger
    afresh and make another run; the run learns round 0 again instead, keeping the solutions on disk."""
    args, stem, ref_stem, before = _killed_at_the_third_round_1_solve(mvc_run, tmp_path)
    pairs = stem.with_suffix(".models") / "round_0" / "ilp.pairs.pt"
    assert pairs.exists() and (stem.with_suffix(".models") / "round_0" / "ilp.pt").exists()
    pairs.unlink()  # as git leaves it
    for lock in stem.parent.rglob("*.lock"):
        lock.unlink()
    r = ok(run_cli(tmp_path, *[a for a in args if a != "quiet=true"]))
    assert "the models after round 0 lack DAgger's pairs" in r.stdout and "learning again from round 0" in r.stdout
    assert pairs.exists()
    after = {q: q.stat().st_mtime_ns for q in stem.with_suffix(".solutions").rglob("*.json")}
    assert all(after[q] == t for q, t in before.items()), "a solution on disk was solved again"
    assert _same_table(stem.with_suffix(".csv"), ref_stem.with_suffix(".csv"))


def test_gurobi_at_the_same_node_budget_gives_checked_covers(tmp_path, mvc_run):
    pytest.importorskip("gurobipy", reason="gurobipy not installed: pip install -c constraints.txt -e '.[gurobi]'")
    r0, _, data = mvc_run
    r = ok(run_cli(tmp_path, *TINY_MVC, "method=gurobi", f"env.data_dir={data.parent.parent}"))
    stem = tmp_path / "res" / "mvc" / "20-40" / "gurobi" / "seed_0"
    with open(stem.with_suffix(".csv"), newline="") as f:
        rows = [row for row in csv.DictReader(f) if row["split"] == "test"]
    assert {row["method"] for row in rows} == {"gurobi"} and len(rows) == 3
    for row in rows:
        sol = json.loads((stem.with_suffix(".solutions") / "round_2" / "gurobi" / f"{row['graph']}.json").read_text())
        cover = set(sol["cover"])
        assert all(u in cover or v in cover for u, v in edges_of(next(data.rglob(f"{row['graph']}.edgelist"))))
        label = json.loads(next(data.rglob(f"{row['graph']}.label.json")).read_text())
        if label["gap"] == 0:  # SCIP proved this optimum: nothing can be smaller
            assert float(row["objective"]) >= label["objective"]


def test_a_baseline_rerun_ignores_learner_settings_a_learned_run_does_not(mvc_run, tmp_path):
    """A baseline reads no learner, so a changed ilp_learner finds its run complete (nothing is
    written); a changed env key, or a learner key of a learned method, is refused in one line
    naming the key, with the files left as they were."""
    import shutil

    r, _, data = mvc_run
    shutil.copytree(r.res, tmp_path / "res")
    args = [*TINY_MVC, f"env.data_dir={data.parent.parent}"]
    ok(run_cli(tmp_path, *args, "method=greedy"))
    res = tmp_path / "res"
    before = {p: p.read_bytes() for p in res.rglob("*") if p.is_file() and p.suffix != ".lock"}
    loud = [a for a in args if a != "quiet=true"]
    again = ok(run_cli(tmp_path, *loud, "method=greedy", "ilp_learner.epochs=7", "graph_learner.learning_rate=0.5"))
    assert "complete:" in again.stdout and "greedy/seed_0.csv already holds this run" in again.stdout, again.describe()
    for extra, method, key in (("env.node_budget=77", "greedy", "env.node_budget"),
                               ("ilp_learner.epochs=7", "copier", "ilp_learner.epochs")):
        bad = run_cli(tmp_path, *args, f"method={method}", extra)
        assert bad.returncode == 2 and "Traceback" not in bad.output, bad.describe()
        line = bad.stderr.strip()
        assert "\n" not in line and "holds a run of a different config" in line and f"{key} (" in line, line
    after = {p: p.read_bytes() for p in res.rglob("*") if p.is_file() and p.suffix != ".lock"}
    assert after == before


def test_comparable_drops_only_the_learners_of_views_the_method_does_not_train():
    """Hand-made family: views a and b; 'both' trains a and b, 'only_b' trains b, 'base' none. The
    expected key sets are written out here."""
    from types import SimpleNamespace

    from copier_run.combinatorial.experiment import comparable

    methods = {"both": (("a", "b"), "cotrain"), "only_b": (("b",), "self"), "base": ((), "none")}
    resolved = {"env": {"x": 1}, "a_learner": {"h": 1}, "b_learner": {"h": 2}, "method": None,
                "overwrite": True, "quiet": False, "results_dir": "r", "seed": 0}
    expected = {"both": {"env", "a_learner", "b_learner", "method", "seed"},
                "only_b": {"env", "b_learner", "method", "seed"},
                "base": {"env", "method", "seed"}}
    for name, keys in expected.items():
        plan = SimpleNamespace(problem=SimpleNamespace(methods=methods),
                               cfg=SimpleNamespace(method=SimpleNamespace(value=name)))
        assert set(comparable(plan, {**resolved, "method": name})) == keys, name
