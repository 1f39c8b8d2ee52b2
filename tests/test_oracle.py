"""The MVC anchors (method=oracle, greedy, greedy_pruned) and the node-selection views' model selection."""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import networkx as nx
import numpy as np
import pytest

from copier_run.combinatorial import mvc, nodesel
from copier_run.combinatorial.bnb_view import BnbView, oracle_solve, select_model
from copier_run.combinatorial.mvc_run import greedy_max_degree, prune_redundant
from test_cli import ok, run_cli
from test_mvc_run import TINY_MVC, edges_of


def covers(G: nx.Graph, cover) -> bool:
    return all(u in cover or v in cover for u, v in G.edges())


def brute_force_mvc(G: nx.Graph) -> int:
    nodes = sorted(G.nodes())
    for k in range(len(nodes) + 1):
        if any(covers(G, set(c)) for c in itertools.combinations(nodes, k)):
            return k
    raise AssertionError("unreachable")


# ------------------------------------------------------------------------------- greedy, by hand


def test_greedy_takes_the_highest_residual_degree_and_pruning_drops_the_redundant_hub():
    # Hub 0 joined to 1, 2, 3; each of those has two leaves of its own. Every non-leaf has degree 3:
    # greedy takes 0 (the smallest of the tie), then 1, 2, 3 (residual degree 2 each): 4 vertices.
    # 0's neighbours are then all in the cover, so pruning drops it: {1, 2, 3}, the optimum (3).
    G = nx.Graph([(0, 1), (0, 2), (0, 3), (1, 4), (1, 5), (2, 6), (2, 7), (3, 8), (3, 9)])
    order = greedy_max_degree(G)
    assert order == [0, 1, 2, 3]
    assert prune_redundant(G, order) == [1, 2, 3]
    assert brute_force_mvc(G) == 3


def test_greedy_on_a_path_and_a_star_by_hand():
    # Path 0-1-2-3-4: degrees 1,2,2,2,1 -> 1 (smallest of the tie); residual: 2 has 1 (2-3), 3 has 2 -> 3.
    assert greedy_max_degree(nx.path_graph(5)) == [1, 3]
    assert greedy_max_degree(nx.star_graph(6)) == [0]
    assert greedy_max_degree(nx.empty_graph(3)) == []


@pytest.mark.parametrize("seed", range(5))
def test_greedy_and_pruned_are_covers_no_smaller_than_the_optimum(seed):
    G = nx.gnp_random_graph(12, 0.3, seed=seed)
    order = greedy_max_degree(G)
    pruned = prune_redundant(G, order)
    opt = brute_force_mvc(G)
    assert covers(G, set(order)) and covers(G, set(pruned))
    assert len(set(order)) == len(order)
    assert set(pruned) <= set(order)
    assert opt <= len(pruned) <= len(order)
    # pruned leaves no vertex whose neighbours are all in the cover (each covers an edge alone)
    assert all(any(u not in pruned for u in G.adj[v]) for v in pruned)


# ------------------------------------------------------------------------------------ the oracle


def test_oracle_reaches_the_optimum_where_scips_default_does_not_at_the_same_budget():
    # Measured: on this 60-vertex graph at 5 nodes SCIP's default node selection ends at 46, the
    # oracle aimed at an optimal cover reaches the optimum (42) in those 5 nodes.
    G = mvc.make_graph(0, 60, 60)
    opt = mvc.solve_scip(G, seed=0)  # unlimited: the optimum, proved (gap 0)
    assert opt.gap == 0
    default = mvc.solve_scip(G, node_limit=5, seed=0)
    res = oracle_solve(mvc.build_ilp(G, 0)[0], mvc.cover_to_assignment(G, opt.cover), 5, 0)
    cover = mvc.assignment_to_cover(res.assignment)
    assert covers(G, cover) and res.nodes <= 5
    assert len(cover) == opt.objective < default.objective


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("oracle")
    r = ok(run_cli(cwd, *TINY_MVC, "method=oracle", f"env.data_dir={cwd / 'data'}"))
    return r, cwd / "res" / "mvc" / "20-40" / "oracle" / "seed_0", cwd / "data" / "20-40" / "instances_0"


def test_oracle_run_writes_checked_covers_no_larger_than_the_label(oracle_run):
    r, stem, data = oracle_run
    rows = [line.split(",") for line in stem.with_suffix(".csv").read_text().splitlines()[1:]]
    assert [row[3] for row in rows] == ["oracle"] * 3 and {row[1] for row in rows} == {"test"}
    for p in sorted(stem.with_suffix(".solutions").rglob("*.json")):
        d = json.loads(p.read_text())
        assert d["method"] == "oracle" and d["nodes"] <= 20  # experiment=mvc_smoke: node_budget 20
        graph = data / "test" / f"{d['graph']}.edgelist"
        cover = set(d["cover"])
        assert all(u in cover or v in cover for u, v in edges_of(graph)), f"{p} leaves an edge uncovered"
        label = json.loads((data / "test" / f"{d['graph']}.label.json").read_text())
        assert d["objective"] == len(cover) <= label["objective"]


def test_a_tampered_oracle_solution_is_refused_on_rerun(oracle_run, tmp_path):
    # The run is recorded complete: the rerun re-checks every solution file before it says so.
    r, stem, data = oracle_run
    res = tmp_path / "res"
    shutil.copytree(r.res, res)
    sol = sorted((res / stem.relative_to(r.res)).with_suffix(".solutions").rglob("*.json"))[0]
    d = json.loads(sol.read_text())
    d["cover"], d["objective"] = d["cover"][1:], d["objective"] - 1  # one vertex fewer: an edge uncovered
    sol.write_text(json.dumps(d))
    bad = run_cli(tmp_path, *TINY_MVC, "method=oracle", f"env.data_dir={data.parent.parent}", res=res)
    assert bad.returncode == 1 and "Traceback" not in bad.output, bad.describe()
    (line,) = bad.stderr.strip().splitlines()
    assert str(sol) in line and "never counted" in line


# ------------------------------------------------------------------------------ model selection


class Scorer:
    """A fixed linear scorer: what a RankNet exposes to model selection (score, pair_accuracy)."""

    def __init__(self, w):
        self.w = np.asarray(w, dtype=np.float32)

    def score(self, X):
        return np.asarray(X, dtype=np.float32) @ self.w

    def pair_accuracy(self, good, other):
        return float(np.mean(self.score(good) > self.score(other)))


def _val_pairs() -> nodesel.PairExamples:
    # 3 features; the good node of each pair has the larger feature 0 in 8 of 10 pairs and the
    # larger feature 1 in 3 of 10 (set by hand below).
    good = np.zeros((10, 3), np.float32)
    other = np.zeros((10, 3), np.float32)
    good[:8, 0], other[8:, 0] = 1.0, 1.0
    good[:3, 1], other[3:, 1] = 1.0, 1.0
    return nodesel.PairExamples(good, other, np.zeros(10, np.int64), np.zeros(10, np.int64))


def _view(keep_start: bool = True) -> BnbView:
    cfg = SimpleNamespace(hidden=[4], learning_rate=1e-3, epochs=1, patience=1, beta=0.3, passes=2, keep_start=keep_start)
    return BnbView("ilp", cfg, 0, 10, build=lambda inst: None, to_target=lambda inst, s: {}, decode=None)


def _fake_dagger(models, val):
    def dagger(*args, **kwargs):
        return nodesel.DaggerResult(models[-1], nodesel.PairExamples.empty(3), val, [], list(models))

    return dagger


def test_a_round_whose_training_hurts_keeps_the_model_it_started_from(monkeypatch):
    val = _val_pairs()
    on_f0, on_f1, against_f0 = Scorer([1, 0, 0]), Scorer([0, 1, 0]), Scorer([-1, 0, 0])
    # by hand: ranking by feature 0 gets 8 of 10 pairs right, by feature 1 3 of 10, against feature 0 2
    assert [m.pair_accuracy(val.good, val.other) for m in (on_f0, on_f1, against_f0)] == [0.8, 0.3, 0.2]
    view = _view()
    view.model, view.val_examples = on_f0, val
    monkeypatch.setattr(nodesel, "dagger", _fake_dagger([on_f1, against_f0], val))
    view.train([("g", None)])
    assert view.model is on_f0
    assert view.selection[-1] == {"accuracy": [0.8, 0.3, 0.2], "kept": 0, "start_kept": True}


def test_without_keep_start_a_round_keeps_its_best_pass_even_when_the_start_was_better(monkeypatch):
    val = _val_pairs()
    on_f0, on_f1, against_f0 = Scorer([1, 0, 0]), Scorer([0, 1, 0]), Scorer([-1, 0, 0])
    view = _view(keep_start=False)
    view.model, view.val_examples = on_f0, val  # 8 of 10 pairs; the passes get 3 and 2 (by hand, above)
    monkeypatch.setattr(nodesel, "dagger", _fake_dagger([on_f1, against_f0], val))
    view.train([("g", None)])
    assert view.model is on_f1
    assert view.selection[-1] == {"accuracy": [0.3, 0.2], "kept": 0, "start_kept": False}


def test_a_round_that_helps_keeps_its_best_pass_not_merely_its_last(monkeypatch):
    val = _val_pairs()
    on_f0, on_f1, against_f0 = Scorer([1, 0, 0]), Scorer([0, 1, 0]), Scorer([-1, 0, 0])
    view = _view()
    view.model, view.val_examples = against_f0, val
    monkeypatch.setattr(nodesel, "dagger", _fake_dagger([on_f0, on_f1], val))
    view.train([("g", None)])
    assert view.model is on_f0 and view.selection[-1]["kept"] == 1


def test_without_a_start_model_or_validation_pairs_the_last_pass_is_kept(monkeypatch):
    view = _view()
    first, last = Scorer([1, 0, 0]), Scorer([0, 1, 0])
    monkeypatch.setattr(nodesel, "dagger", _fake_dagger([first, last], None))
    view.train([("g", None)])
    assert view.model is last
    assert select_model([first, last], None) == (1, None)


def test_selection_on_real_dagger_never_leaves_the_view_worse_on_its_validation_pairs():
    # The production view (IlpView) on small graphs: two trainings; after the second, the kept
    # model ranks the validation pairs at least as well as the first's model did (counted here).
    from copier_run.combinatorial.mvc_views import Graph, IlpView

    # graphs 0 and 4 need 14 and 17 nodes, 2 needs 5 (measured): each solve branches, so each has pairs
    graphs = [Graph(f"g{i}", Path(f"g{i}"), mvc.make_graph(i, 60, 60)) for i in (0, 4, 2)]
    cfg = SimpleNamespace(hidden=[16], learning_rate=1e-3, epochs=5, patience=2, beta=0.3, passes=2, keep_start=True)
    view = IlpView(cfg, 0, 10)
    labels = [(g, greedy_max_degree(g.G)) for g in graphs]  # any cover is a target the oracle can aim at
    view.set_validation(labels[2:])
    view.train(labels[:1])
    first, val = view.model, view.val_examples
    assert first is not None and len(val) > 0

    def accuracy(m):
        return float(np.mean(m.score(val.good) > m.score(val.other)))

    view.train(labels[1:2])
    assert accuracy(view.model) >= accuracy(first)
    assert view.selection[-1]["accuracy"][0] == pytest.approx(accuracy(first))


@pytest.mark.parametrize("args", [["env=path_planning", "method=oracle"], ["env=hopper", "method=greedy"],
                                  ["env=path_planning", "method=greedy_pruned"]])
def test_the_mvc_anchors_are_refused_elsewhere_in_one_line(tmp_path, args):
    from copier_run.cli import CONFIGS
    from copier_run.precheck import check_command_line

    line = check_command_line(CONFIGS, [*args, f"results_dir={tmp_path / 'res'}"])
    assert line is not None and line.startswith(args[1]), line
    assert "\n" not in line and not (tmp_path / "res").exists()
