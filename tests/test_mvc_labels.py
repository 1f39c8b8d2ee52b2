"""The MVC labels table (scripts/mvc_labels.py) and method=labels: what it counts, by hand."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from test_cli import ok, run_cli
from test_mvc_run import TINY_MVC

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "mvc_labels.py"


def _label(folder: Path, name: str, edges: list[tuple[int, int]], cover: list[int], status: str, gap, seconds: float,
           limit: float, **extra) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.edgelist").write_text("".join(f"{u} {v}\n" for u, v in edges))
    (folder / f"{name}.label.json").write_text(json.dumps(
        {"graph": name, "cover": cover, "objective": len(cover), "gap": gap, "seconds": seconds, "status": status,
         "nodes": 1, "time_limit": limit, **extra}) + "\n")


def _table(results: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), "--results", str(results), "--out", str(out)],
                          capture_output=True, text=True)


def test_labels_table_counts_proved_optima_and_gaps_by_hand(tmp_path):
    data = tmp_path / "results" / "mvc" / "20-40" / "instances_0"
    # test: a path 0-1-2 proved optimal with {1}; a triangle stopped at the limit, SCIP's gap 0.5
    _label(data / "test", "test_000", [(0, 1), (1, 2)], [1], "optimal", 0.0, 0.1, 20)
    _label(data / "test", "test_001", [(0, 1), (1, 2), (0, 2)], [0, 1], "timelimit", 0.5, 20.0, 20)
    # labelled: one label with no dual bound (gap null): unbounded, never optimal
    _label(data / "labelled", "labelled_000", [(0, 1)], [0], "timelimit", None, 10.0, 10)
    # validation: a star 0-{1,2,3} labelled with its three leaves, where greedy max-degree takes the centre alone
    _label(data / "validation", "val_000", [(0, 1), (0, 2), (0, 3)], [1, 2, 3], "timelimit", 0.2, 10.0, 10)
    got = _table(tmp_path / "results", tmp_path / "out")
    assert got.returncode == 0, got.stderr
    t = pd.read_csv(tmp_path / "out" / "mvc_labels.csv").set_index("split")
    # by hand: test 2 labels, 1 proved; gaps 0 and 0.5 -> mean 0.25, max 0.5; seconds (0.1 + 20) / 2
    assert t.loc["test", "labels"] == 2 and t.loc["test", "proved_optimal"] == 1
    assert t.loc["test", "gap_mean"] == pytest.approx(0.25) and t.loc["test", "gap_max"] == pytest.approx(0.5)
    assert t.loc["test", "seconds_mean"] == pytest.approx(10.05)
    assert t.loc["test", "time_limit"] == 20
    assert t.loc["labelled", "proved_optimal"] == 0 and t.loc["labelled", "gap_max"] == float("inf")
    # the anchor: on the path and the triangle greedy's pruned cover has the label's size (1 and 2 vertices)
    assert t.loc["test", "pruned_greedy_smaller"] == 0 and t.loc["test", "label_over_pruned_greedy"] == 1.0
    # on the star it is {0}: smaller than the label's 3 leaves, ratio 3 / 1
    assert t.loc["validation", "pruned_greedy_smaller"] == 1 and t.loc["validation", "label_over_pruned_greedy"] == 3.0
    assert t.loc["test", "start"] == "none"  # no start key: a label made before starts existed
    assert t.loc["test", "pruned_greedy_kept"] == 0  # no source key: SCIP's cover
    assert ("| 20-40 | test | 20 | none | 2 | 0 | 1 | 0.2500 | 0.5000 | 10.1 | 0 | 1.0000 |"
            in (tmp_path / "out" / "mvc_labels.md").read_text())


def test_labels_table_counts_best_of_labels_that_kept_pruned_greedys_cover(tmp_path):
    data = tmp_path / "results" / "mvc" / "200-300" / "instances_0"
    star = [(0, 1), (0, 2), (0, 3)]
    _label(data / "test", "test_000", star, [0], "timelimit", 1.0, 60.0, 120, start="best_of", source="pruned_greedy",
           bound=0.5)
    _label(data / "test", "test_001", star, [0], "optimal", 0.0, 0.2, 120, start="best_of", source="scip", bound=1.0)
    _label(data / "test", "test_002", star, [0], "optimal", 0.0, 0.2, 20)  # another rule: its own row
    got = _table(tmp_path / "results", tmp_path / "out")
    assert got.returncode == 0, got.stderr
    t = pd.read_csv(tmp_path / "out" / "mvc_labels.csv").set_index("start")
    assert t.loc["best_of", "labels"] == 2 and t.loc["best_of", "pruned_greedy_kept"] == 1
    assert t.loc["best_of", "proved_optimal"] == 1 and t.loc["best_of", "gap_max"] == pytest.approx(1.0)
    assert t.loc["none", "labels"] == 1 and t.loc["none", "pruned_greedy_kept"] == 0


def test_labels_table_refuses_a_label_whose_cover_misses_an_edge(tmp_path):
    data = tmp_path / "results" / "mvc" / "20-40" / "instances_0"
    _label(data / "test", "test_000", [(0, 1), (1, 2)], [0], "optimal", 0.0, 0.1, 20)  # edge 1-2 uncovered
    got = _table(tmp_path / "results", tmp_path / "out")
    assert got.returncode != 0 and "Traceback" not in got.stderr
    assert "test_000.label.json" in got.stderr and len(got.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_method_labels_labels_every_split_and_writes_no_run_record(tmp_path):
    data, results = tmp_path / "data", tmp_path / "runs"
    args = [a for a in TINY_MVC if a != "quiet=true"]
    got = run_cli(tmp_path, *args, "method=labels", f"env.data_dir={data}", res=results)
    ok(got)
    assert not results.exists()  # the labels beside the instances are the record
    sizes = {"labelled": 2, "validation": 1, "test": 3}  # TINY_MVC's env.sizes
    assert f"env.sizes={{labelled: 2, unlabelled: 2, validation: 1, test: 3}}" in TINY_MVC
    for split in ("labelled", "validation", "test"):
        found = sorted(data.glob(f"*/instances_0/{split}/*.label.json"))
        assert len(found) == sizes[split], split
    assert not list(data.glob("*/instances_0/unlabelled/*.label.json"))  # the unlabelled graphs stay unlabelled
    again = run_cli(tmp_path, *args, "method=labels", f"env.data_dir={data}", res=results)
    ok(again)
    assert "labels ready" in again.stdout


def _greedy_then_pruned(G) -> list[int]:
    """Greedy max-degree then redundant vertices dropped, written here apart from mvc_run's."""
    left = {v: set(G.adj[v]) - {v} for v in G}
    cover = []
    while any(left.values()):
        v = max(sorted(left), key=lambda u: len(left[u]))
        cover.append(v)
        for u in left.pop(v):
            left[u].discard(v)
    chosen = set(cover)
    for v in reversed(cover):
        if all(u in chosen for u in G.adj[v]):
            chosen.discard(v)
    return sorted(chosen)


def test_scip_starts_from_the_cover_it_is_given():
    """With a time limit too short for SCIP to search (its only cover then is every vertex, from its
    trivial heuristic), a starting cover is what it returns or better; a start that is no cover is refused."""
    import networkx as nx

    from copier_run.combinatorial import mvc

    G = nx.erdos_renyi_graph(60, 0.15, seed=0)
    start = _greedy_then_pruned(G)
    assert len(start) < 60
    got = mvc.solve_scip(G, time_limit=1e-4, start=start)
    assert got.objective <= len(start) and all(u in got.cover or v in got.cover for u, v in G.edges())
    with pytest.raises(ValueError):
        mvc.solve_scip(G, time_limit=1e-4, start=start[1:] if start else [])


@pytest.mark.parametrize("rule", ["pruned_greedy", "best_of"])
def test_labels_made_with_pruned_greedy_never_lose_to_it_and_a_changed_rule_relabels(tmp_path, rule):
    data, results = tmp_path / "data", tmp_path / "runs"
    args = [a for a in TINY_MVC if a != "quiet=true"] + [f"env.data_dir={data}"]
    ok(run_cli(tmp_path, *args, "method=labels", f"env.label_start={rule}", res=results))
    import networkx as nx

    files = sorted(data.glob("*/instances_0/*/*.label.json"))
    assert len(files) == 6
    for f in files:
        lab = json.loads(f.read_text())
        assert lab["start"] == rule, f
        assert ("source" in lab) == (rule == "best_of"), f  # best_of says whose cover the label is
        G = nx.read_edgelist(f.with_name(f.name.removesuffix(".label.json") + ".edgelist"), nodetype=int)
        assert all(u in lab["cover"] or v in lab["cover"] for u, v in G.edges())
        assert lab["objective"] <= len(_greedy_then_pruned(G)), f
    ok(run_cli(tmp_path, *args, "method=labels", res=results))  # env.label_start=none: made again, no start
    assert all("start" not in json.loads(f.read_text()) for f in files)


def test_best_of_keeps_the_smaller_cover_and_bounds_it_with_scips_dual_bound(monkeypatch):
    """SCIP stood in by a fake: on the star 0-{1,2,3} (pruned greedy takes the centre alone), a SCIP
    stopped at the leaves with dual bound 0.5 loses to pruned greedy's {0}, whose gap against that
    bound is (1 - 0.5) / 0.5 = 1.0; a SCIP that proved {0} optimal keeps its own cover and gap 0."""
    import math

    import networkx as nx

    from copier_run.combinatorial import mvc, mvc_run

    G = nx.star_graph(3)
    G.graph["name"] = "star"
    stopped = mvc.Solution(frozenset({1, 2, 3}), 3, 7, 1.0, 5.0, "timelimit", 0.5)
    monkeypatch.setattr(mvc, "solve_scip", lambda *a, **k: stopped)
    lab = mvc._label_record(G, 1.0, 0, mvc_run.LABEL_RULES["best_of"])
    assert (lab["cover"], lab["objective"], lab["source"], lab["start"]) == ([0], 1, "pruned_greedy", "best_of")
    assert lab["gap"] == pytest.approx(1.0) and lab["bound"] == 0.5 and lab["status"] == "timelimit"
    # no dual bound yet: the floor's cover has no proved gap
    monkeypatch.setattr(mvc, "solve_scip", lambda *a, **k: mvc.Solution(frozenset({1, 2, 3}), 3, 0, 1.0, math.inf,
                                                                     "timelimit", -math.inf))
    lab = mvc._label_record(G, 1.0, 0, mvc_run.LABEL_RULES["best_of"])
    assert lab["cover"] == [0] and lab["gap"] is None and lab["bound"] is None
    proved = mvc.Solution(frozenset({0}), 1, 1, 0.1, 0.0, "optimal", 1.0)
    monkeypatch.setattr(mvc, "solve_scip", lambda *a, **k: proved)
    lab = mvc._label_record(G, 1.0, 0, mvc_run.LABEL_RULES["best_of"])
    assert (lab["cover"], lab["source"], lab["gap"]) == ([0], "scip", 0.0)
    # a rule without a floor keeps SCIP's cover even where pruned greedy is smaller
    monkeypatch.setattr(mvc, "solve_scip", lambda *a, **k: stopped)
    lab = mvc._label_record(G, 1.0, 0, mvc_run.LABEL_RULES["none"])
    assert lab["cover"] == [1, 2, 3] and "source" not in lab and "start" not in lab


#: the committed label folders (results/mvc/<scale>/instances_0) with any label: a scale's labelling can be
#: committed part-way (method=labels resumes at the first graph without one)
COMMITTED = sorted(p for p in (ROOT / "results" / "mvc").glob("*/instances_0") if any(p.glob("*/*.label.json")))


@pytest.mark.parametrize("folder", COMMITTED, ids=lambda p: p.parent.name)
def test_committed_labels_are_covers_made_by_their_scales_rule_and_limits(folder):
    # Each committed scale's labels: each label a cover of its graph (edges read here), made with the limits
    # and rule experiment=mvc_figure5 gives the scale, and under best_of never larger than pruned greedy
    # (written above, apart from the code's); every split fully labelled once any method has run there.
    import networkx as nx

    from copier_run.config import MVC_FIGURE5_LABELS

    label_s, best_s, rule = MVC_FIGURE5_LABELS[folder.parent.name]
    ran = [d.name for d in folder.parent.iterdir() if d.is_dir() and not d.name.startswith("instances")]
    for split, count in (("labelled", 15), ("validation", 30), ("test", 45)):
        files = sorted((folder / split).glob("*.label.json"))
        assert len(list((folder / split).glob("*.edgelist"))) == count, split
        assert len(files) == count if ran else len(files) <= count, (split, ran)
        for f in files:
            lab = json.loads(f.read_text())
            G = nx.read_edgelist(f.with_name(f.name.removesuffix(".label.json") + ".edgelist"), nodetype=int)
            assert all(u in lab["cover"] or v in lab["cover"] for u, v in G.edges()), f
            assert lab["objective"] == len(set(lab["cover"])), f
            assert lab["time_limit"] == (best_s if split == "test" else label_s), f
            assert lab.get("start", "none") == rule, f
            if rule == "best_of":
                assert lab["objective"] <= len(_greedy_then_pruned(G)), f
