"""Damaged combinatorial records are never reported complete nor tabled (issue 15, section 1).

One tiny complete run per family (MVC, path planning) is built once; every case damages a copy of
it, then (a) reruns the same command and (b) runs the table script on it. A damaged CSV is rebuilt
from the solution files (the run says so in one line and is complete; the table refuses it until
then); a solution file that fails its check, or a co-training round's that is gone, is refused in
one line naming the file (exit 1, nothing overwritten); a test solution that is gone is solved again
by the rerun, and nothing else is. Expected values come from the damage the test made and from
the records parsed here (an uncovered edge found by reading the edgelist, a waypoint put inside an
obstacle), never from the code under test.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from copier_run.cli import CONFIGS
from test_cli import ok, run_cli
from test_mvc_run import TINY_MVC
from test_path_run import TINY_PATH

SCRIPT = Path(CONFIGS).parent / "scripts" / "comb_table.py"
#: family -> (the tiny command, the run's stem under results_dir, the table's --family)
FAMILIES = {
    "mvc": (TINY_MVC, "mvc/20-40/copier/seed_0", "mvc"),
    "path": (TINY_PATH, "path_planning/smoke_n8/copier/seed_0", "path_planning"),
}
NEVER = "an invalid solution is never counted"
RESOLVE = "delete it to solve it again, or use overwrite=true"
NOT_ALONE = "use overwrite=true (its round's solutions taught the views, so it cannot be solved again alone)"
@pytest.fixture(scope="module")
def built(shared_runs):
    """family -> the folder holding its one complete tiny run (res/) and instances (data/): the
    session's shared TINY_MVC / TINY_PATH run (conftest.py), which the cases copy before damaging."""
    return lambda family: shared_runs.get(f"{family}-tiny").cwd


class Case:
    """A copy of the family's run, the original records to compare with, and the two commands."""

    def __init__(self, family: str, base: Path, tmp: Path):
        self.family, self.base, self.tmp = family, base, tmp
        self.res = tmp / "res"
        shutil.copytree(base / "res", self.res, ignore=shutil.ignore_patterns("*.lock"))
        self.stem = self.res / FAMILIES[family][1]
        self.csv = self.stem.with_suffix(".csv")
        self.original = self.csv.read_text()
        self.lines = self.original.splitlines()
        self.args = [a for a in FAMILIES[family][0] if a != "quiet=true"] + [f"env.data_dir={base / 'data'}"]

    def solution(self, rnd: int, view: str, name: str) -> Path:
        return self.stem.with_suffix(".solutions") / f"round_{rnd}" / view / f"{name}.json"

    def views(self) -> tuple[str, str]:
        return ("graph", "ilp") if self.family == "mvc" else ("milp", "qcqp")

    def files(self) -> dict[Path, bytes]:
        return {p: p.read_bytes() for p in self.res.rglob("*") if p.is_file() and p.suffix != ".lock"}

    def rerun(self):
        return run_cli(self.tmp, *self.args, res=self.res)

    def table(self, capsys, *extra: str) -> tuple[int, list[str], Path]:
        spec = importlib.util.spec_from_file_location("comb_table_under_test", SCRIPT)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        out = self.tmp / "tables"
        capsys.readouterr()
        try:
            code = mod.main(["--family", FAMILIES[self.family][2], "--results", str(self.res), "--out", str(out), *extra])
        except SystemExit as e:
            code = e.code
        return code, capsys.readouterr().err.strip().splitlines(), out


def key(line: str) -> str:
    """How a message names a row: 'round 1, unlabelled, unlabelled_000, graph'."""
    f = next(csv.reader([line]))
    return f"round {f[0]}, {f[1]}, {f[2]}, {f[3]}"


def first_test_line(c: Case) -> int:
    """The 0-based index of the first test row (a view's, not final)."""
    return next(i for i, line in enumerate(c.lines) if ",test," in line)


# ------------------------------------------------------------------- a CSV the solutions rebuild


def truncate(c: Case) -> str:
    c.csv.write_text(c.original[:-7])  # the last row cut mid-way, as a killed write leaves it
    return f"its last line ({len(c.lines)}) is cut off"


def delete_row(c: Case) -> str:
    i = next(i for i, line in enumerate(c.lines) if line.startswith("1,unlabelled,"))
    c.csv.write_text("\n".join(c.lines[:i] + c.lines[i + 1:]) + "\n")
    return f"the row of {key(c.lines[i])} is missing"


def edit_objective(c: Case) -> str:
    i = first_test_line(c)
    f = next(csv.reader([c.lines[i]]))
    was, f[4] = f[4], "3.0"
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(f)
    c.csv.write_text("\n".join(c.lines[:i]) + "\n" + buf.getvalue() + "\n".join(c.lines[i + 1:]) + "\n")
    return f"line {i + 1} ({key(c.lines[i])}): objective is 3.0, its solution file {c.solution(2, f[3], f[2])} says {was}"


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("damage", [truncate, delete_row, edit_objective], ids=lambda d: d.__name__)
def test_a_damaged_csv_is_rebuilt_by_the_rerun_and_refused_by_the_table(built, tmp_path, capsys, family, damage):
    c = Case(family, built(family), tmp_path)
    what = damage(c)
    code, lines, out = c.table(capsys)
    assert code == 1 and lines == [f"comb_table: error: {c.csv}: {what}; rerun the run to rebuild it from its solution files"]
    assert not out.exists(), "a table was written from a damaged run"
    solutions = {p: b for p, b in c.files().items() if ".solutions" in str(p)}
    r = ok(c.rerun())
    assert r.stdout.splitlines() == [f"copier-run: repairing {c.csv}: {what}; rebuilt from its solution files",
                                     f"complete: {c.csv} already holds this run; skipping"], r.describe()
    assert c.csv.read_text() == c.original
    assert {p: b for p, b in c.files().items() if ".solutions" in str(p)} == solutions
    assert json.loads(c.stem.with_suffix(".json").read_text())["status"] == "complete"
    code, lines, out = c.table(capsys)
    assert code == 0, lines
    assert (out / ("mvc.csv" if family == "mvc" else "path.csv")).exists()


# ------------------------------------------------------------- a solution file that fails its check


def edges_of(path: Path) -> list[tuple[int, int]]:
    return [tuple(int(x) for x in line.split()[:2]) for line in path.read_text().splitlines()]


def break_cover_or_path(c: Case) -> tuple[Path, str]:
    """MVC: drop a vertex whose removal uncovers an edge (objective kept equal to the cover's size).
    Path: move a waypoint to the centre of an obstacle."""
    name = "test_000"
    p = c.solution(2, c.views()[0], name)
    d = json.loads(p.read_text())
    if c.family == "mvc":
        edges = edges_of(c.base / "data" / "20-40" / "instances_0" / "test" / f"{name}.edgelist")
        cover = set(d["cover"])
        v = next(v for v in d["cover"] if any((a == v and b not in cover) or (b == v and a not in cover) for a, b in edges))
        d["cover"].remove(v)
        d["objective"] = len(d["cover"])
        p.write_text(json.dumps(d))
        return p, "is not covered"
    m = json.loads((c.base / "data" / "smoke" / "instances_0" / "test" / f"{name}.json").read_text())
    d["waypoints"][3] = np.mean(m["obstacles"][0], axis=0).tolist()
    p.write_text(json.dumps(d))
    return p, "the path fails the check: "  # a move bound or the obstacle: whichever the checker meets first


def mismatch_objective(c: Case) -> tuple[Path, str]:
    """A round-1 solution whose objective (MVC) or cost (path) is edited."""
    p = c.solution(1, c.views()[0], "unlabelled_000")
    d = json.loads(p.read_text())
    if c.family == "mvc":
        d["objective"] += 1
        p.write_text(json.dumps(d))
        return p, f"objective {d['objective']} but the cover has {len(d['cover'])} vertices"
    d["cost"] += 0.5
    p.write_text(json.dumps(d))
    return p, f"the path fails the check: cost {d['cost']!r} but the path's length is"


def not_json(c: Case) -> tuple[Path, str]:
    p = c.solution(2, c.views()[1], "test_001")
    p.write_text("{{{")
    return p, "not JSON ("


def delete_round_1(c: Case) -> tuple[Path, str]:
    p = c.solution(1, c.views()[1], "unlabelled_001")
    p.unlink()
    return p, None


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("damage", [break_cover_or_path, mismatch_objective, not_json, delete_round_1],
                         ids=lambda d: d.__name__)
def test_a_solution_that_fails_its_check_or_a_lost_round_is_refused_in_one_line(built, tmp_path, capsys, family, damage):
    c = Case(family, built(family), tmp_path)
    p, reason = damage(c)
    before = c.files()
    if reason is None:  # a lost round-1 solution: its views already learned from it
        want = re.escape(f"{p}: missing, though round 1 finished; its round's solutions taught the views, "
                         "so it cannot be solved again alone: use overwrite=true")
    else:
        todo = RESOLVE if "round_2" in str(p) else NOT_ALONE
        want = f"{re.escape(str(p))}: .*{re.escape(reason)}.*; {re.escape(NEVER)}: {re.escape(todo)}"
    r = c.rerun()
    assert r.returncode == 1 and "Traceback" not in r.output, r.describe()
    (line,) = r.stderr.strip().splitlines()
    assert re.fullmatch(f"copier-run: error: {want}", line), line
    assert "complete" not in r.stdout
    assert c.files() == before, "a refused run changed its records"
    if c.family == "mvc" and damage is break_cover_or_path:  # the edge named is uncovered, by this file's parse
        u, v = map(int, re.search(r"edge \((\d+), (\d+)\) is not covered", line).groups())
        cover = set(json.loads(p.read_text())["cover"])
        assert (u, v) in edges_of(c.base / "data" / "20-40" / "instances_0" / "test" / "test_000.edgelist")
        assert u not in cover and v not in cover
    code, lines, out = c.table(capsys)
    assert code == 1 and len(lines) == 1 and re.fullmatch(f"comb_table: error: {want}", lines[0]), lines
    assert not out.exists()
    assert c.files() == before


# ------------------------------------------------------------------------ a test solution that is gone


@pytest.mark.parametrize("family", FAMILIES)
def test_a_lost_test_solution_is_refused_by_the_table_and_solved_again_alone_by_the_rerun(built, tmp_path, capsys, family):
    c = Case(family, built(family), tmp_path)
    p = c.solution(2, c.views()[1], "test_000")
    solved = p.read_bytes()
    p.unlink()
    code, lines, out = c.table(capsys)
    assert code == 1 and lines == [f"comb_table: error: {p}: missing; rerun the run to solve that test instance again"]
    assert not out.exists()
    others = {q: q.stat().st_mtime_ns for q in c.stem.with_suffix(".solutions").rglob("*.json")}
    r = ok(c.rerun())
    assert f"copier-run: {p} is missing; solving that test instance again with the final models" in r.stdout.splitlines()
    assert "complete:" not in r.stdout
    assert {q: q.stat().st_mtime_ns for q in others} == others, "a solution on disk was solved again"
    # the same models solve it the same way: the path or cover, and every column but the seconds
    fresh, old = json.loads(p.read_text()), json.loads(solved)
    assert {k: v for k, v in fresh.items() if k != "seconds"} == {k: v for k, v in old.items() if k != "seconds"}

    def without_seconds(text):
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(io.StringIO(text))]

    assert without_seconds(c.csv.read_text()) == without_seconds(c.original)
    assert json.loads(c.stem.with_suffix(".json").read_text())["status"] == "complete"
    code, lines, out = c.table(capsys)
    assert code == 0, lines


def test_the_committed_mvc_run_with_a_row_cut_is_refused_by_the_table(tmp_path, capsys):
    """The issue's case: one test row cut from the committed CoPiEr run moved a table cell, exit 0."""
    committed = Path(CONFIGS).parent / "results" / "mvc" / "100-200"
    mine = tmp_path / "results" / "mvc" / "100-200"
    for part in ("copier", "instances_0"):
        shutil.copytree(committed / part, mine / part, ignore=shutil.ignore_patterns("*.lock", "*.models"))
    c = Case.__new__(Case)
    c.family, c.tmp, c.res = "mvc", tmp_path, tmp_path / "results"
    csv_path = mine / "copier" / "seed_0.csv"
    lines = csv_path.read_text().splitlines()
    i = next(i for i, line in enumerate(lines) if ",test," in line and ",final," in line)
    csv_path.write_text("\n".join(lines[:i] + lines[i + 1:]) + "\n")
    code, out_lines, out = c.table(capsys)
    assert code == 1 and out_lines == [f"comb_table: error: {csv_path}: the row of {key(lines[i])} is missing; "
                                       "rerun the run to rebuild it from its solution files"]
    assert not out.exists()


def test_the_table_refuses_a_partial_run_and_records_without_their_config(built, tmp_path, capsys):
    """A run that did not finish, or a CSV whose yaml/json is gone, is one line and no table: the
    table cannot tell which run it is, nor that it is whole."""
    c = Case("mvc", built("mvc"), tmp_path)
    meta_path, cfg_path = c.stem.with_suffix(".json"), c.stem.with_suffix(".yaml")
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "status": "interrupted"}))
    code, lines, out = c.table(capsys)
    assert code == 1 and lines == [f"comb_table: error: {c.csv}: partial run: seed_0.json has status 'interrupted', not 'complete'"]
    assert not out.exists()
    # the reported figure (make table-mvc: --whole-scales) leaves a run in progress out, saying so;
    # here it is the only run, so there is nothing to table
    code, lines, out = c.table(capsys, "--whole-scales")
    assert lines == [f"comb_table: {c.csv} left out: a run in progress (status 'interrupted')"]
    assert code == f"comb_table: no complete mvc runs under {c.res / 'mvc'}"  # SystemExit's message: exit 1
    assert not out.exists()
    meta_path.write_text(json.dumps(meta))
    cfg_path.unlink()
    code, lines, out = c.table(capsys)
    assert code == 1 and lines == [f"comb_table: error: {cfg_path}: missing beside seed_0.csv; these are not a run's records"]
    assert not out.exists()
