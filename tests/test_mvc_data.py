"""MVC data: instance sets (generic cache and seeds), graphs, cover checks, the ILP, baselines,
labels and solution files. Expected optima come from hand derivations or a brute force over
all subsets, never from the code under test."""

import itertools
import json
import math

import networkx as nx
import numpy as np
import pytest

from copier_run.combinatorial import instances as ins
from copier_run.combinatorial import mvc
from copier_run.combinatorial.instances import InstanceSetMismatch, SplitSizes
from copier_run.combinatorial.mvc import InvalidSolution

SMALL = SplitSizes(labelled=2, unlabelled=3, validation=1, test=2)


def _bytes(paths):
    return {p.name: p.read_bytes() for split in paths.values() for p in split}


def _brute_force_mvc(G):
    """Minimum cover size by trying every subset, smallest first (independent of check_cover)."""
    nodes = sorted(G.nodes())
    edges = list(G.edges())
    for k in range(len(nodes) + 1):
        for subset in itertools.combinations(nodes, k):
            s = set(subset)
            if all(u in s or v in s for u, v in edges):
                return k
    raise AssertionError("unreachable: all vertices form a cover")


def _named(G, name):
    G.graph["name"] = name
    return G


# ---------------------------------------------------------------- generation and seeds


def test_same_seed_gives_byte_identical_files_and_another_seed_other_graphs(tmp_path):
    a = mvc.make_mvc_instances(tmp_path / "a", "100-200", seed=7, sizes=SMALL)
    b = mvc.make_mvc_instances(tmp_path / "b", "100-200", seed=7, sizes=SMALL)
    c = mvc.make_mvc_instances(tmp_path / "c", "100-200", seed=8, sizes=SMALL)
    assert _bytes(a) == _bytes(b)
    ca = _bytes(a)
    # every graph differs under another seed (two G(n, 0.15) with n >= 100 coinciding is impossible in practice)
    assert all(ca[name] != data for name, data in _bytes(c).items())
    # and the graphs within one set differ from each other (each instance has its own seed)
    assert len(set(ca.values())) == len(ca)


def test_names_and_layout(tmp_path):
    paths = mvc.make_mvc_instances(tmp_path, "100-200", seed=0, sizes=SMALL)
    rel = {s: [str(p.relative_to(tmp_path)) for p in ps] for s, ps in paths.items()}
    assert rel == {
        "labelled": ["labelled/labelled_000.edgelist", "labelled/labelled_001.edgelist"],
        "unlabelled": [f"unlabelled/unlabelled_00{i}.edgelist" for i in range(3)],
        "validation": ["validation/val_000.edgelist"],
        "test": ["test/test_000.edgelist", "test/test_001.edgelist"],
    }
    assert (tmp_path / "instances.json").exists()
    assert not [p for p in tmp_path.rglob(".*")]  # no temporary file left behind
    with pytest.raises(ValueError, match="scale"):
        mvc.make_mvc_instances(tmp_path / "x", "100-300", seed=0, sizes=SMALL)


def test_instance_unchanged_when_a_split_grows(tmp_path):
    small = mvc.make_mvc_instances(tmp_path / "s", "100-200", seed=3, sizes=SMALL)
    big = mvc.make_mvc_instances(tmp_path / "b", "100-200", seed=3,
                                 sizes=SplitSizes(labelled=4, unlabelled=3, validation=3, test=5))
    sb, bb = _bytes(small), _bytes(big)
    assert set(sb) < set(bb)
    assert all(bb[name] == data for name, data in sb.items())


def test_n_within_scale_range_and_hi_inclusive():
    for scale, (lo, hi) in mvc.SCALES.items():
        for i in range(5):
            G = mvc.make_graph(ins.instance_seed(0, "test", i), lo, hi)
            assert lo <= G.number_of_nodes() <= hi, scale
    # [3, 5]: 300 draws hit every value, so hi is drawn too (P(missing one) <= 3 * (2/3)^300)
    seen = {mvc.make_graph(s, 3, 5, p=0.5).number_of_nodes() for s in range(300)}
    assert seen == {3, 4, 5}


def test_edge_density_near_0_15_on_200_vertices():
    # Each of the 200*199/2 = 19900 pairs is an edge with probability 0.15, so the edge count is
    # Binomial(19900, 0.15): mean 2985, sd sqrt(19900*0.15*0.85) = 50.4. Allow 4 sd (+-202) per
    # graph: a wrong p (0.1 -> 1990 edges, 0.2 -> 3980) is 10+ sd away, a correct one almost
    # never 4 sd away (and the seeds are fixed, so the test cannot flake).
    for s in range(5):
        G = mvc.make_graph(ins.instance_seed(11, "labelled", s), 200, 200)
        assert G.number_of_nodes() == 200
        assert abs(G.number_of_edges() - 2985) <= 202


def test_edgelist_round_trip_drops_only_isolated_vertices(tmp_path):
    G = nx.Graph([(0, 1), (1, 2), (5, 7)])
    G.add_node(9)  # isolated: the edgelist format cannot keep it
    mvc.write_graph(G, tmp_path / "g.edgelist")
    H = mvc.read_graph(tmp_path / "g.edgelist")
    assert H.graph["name"] == "g"
    assert set(H.nodes()) == {0, 1, 2, 5, 7}
    assert {frozenset(e) for e in H.edges()} == {frozenset(e) for e in G.edges()}
    assert all(isinstance(v, int) for v in H.nodes())


# ---------------------------------------------------------------- the cache


def test_cache_keeps_files_and_regenerates_a_missing_one(tmp_path):
    calls = []

    def make(s):
        calls.append(s)
        return mvc.make_graph(s, 20, 30)

    def build():
        return ins.make_instance_set(tmp_path, SMALL, make, mvc.write_graph, ".edgelist", seed=5, tag="t")

    first = build()
    n = sum(SMALL.of(s) for s in ins.SPLITS)
    assert len(calls) == n
    files = [p for ps in first.values() for p in ps]
    mtimes = {p: p.stat().st_mtime_ns for p in files}
    content = {p: p.read_bytes() for p in files}

    assert build() == first
    assert len(calls) == n  # nothing regenerated
    assert {p: p.stat().st_mtime_ns for p in files} == mtimes

    gone = first["validation"][0]
    gone.unlink()
    assert build() == first
    assert len(calls) == n + 1  # exactly the missing file was made again
    assert gone.read_bytes() == content[gone]
    assert {p: p.stat().st_mtime_ns for p in files if p != gone} == {p: t for p, t in mtimes.items() if p != gone}


def test_cache_refuses_other_settings_and_unexpected_files(tmp_path):
    def build(seed=5, sizes=SMALL, tag="t"):
        return ins.make_instance_set(tmp_path, sizes, lambda s: mvc.make_graph(s, 5, 8),
                                     mvc.write_graph, ".edgelist", seed=seed, tag=tag)

    build()
    with pytest.raises(InstanceSetMismatch, match="seed"):
        build(seed=6)
    with pytest.raises(InstanceSetMismatch, match="sizes"):
        build(sizes=SplitSizes(2, 3, 1, 3))
    with pytest.raises(InstanceSetMismatch, match="tag"):
        build(tag="other generator")
    (tmp_path / "test" / "test_002.edgelist").write_text("0 1\n")
    with pytest.raises(InstanceSetMismatch, match="test_002"):
        build()
    (tmp_path / "test" / "test_002.edgelist").unlink()
    (tmp_path / "test" / "test_000.label.json").write_text("{}")  # other files are not instances
    build()


def test_split_sizes_validated():
    with pytest.raises(ValueError, match="test"):
        SplitSizes(1, 1, 1, -1)
    with pytest.raises(ValueError, match="labelled"):
        SplitSizes(1.5, 1, 1, 1)


def test_unlabelled_schedule_four_batches_of_fifteen():
    paths = [f"u{i}" for i in range(60)]
    batches = ins.unlabelled_batches(paths)
    assert [len(b) for b in batches] == [15, 15, 15, 15]
    assert batches[2] == [f"u{i}" for i in range(30, 45)]
    assert ins.unlabelled_for_round(paths, 1) == [f"u{i}" for i in range(15, 30)]
    assert ins.unlabelled_for_round(paths, 1, cumulative=True) == [f"u{i}" for i in range(30)]
    with pytest.raises(ValueError):
        ins.unlabelled_batches(paths[:59])
    with pytest.raises(ValueError):
        ins.unlabelled_for_round(paths, 4)


# ---------------------------------------------------------------- check_cover


def _diamond():
    # 0-1, 1-2, 2-3, 3-0 (a 4-cycle) plus the chord 1-3
    return _named(nx.Graph([(0, 1), (1, 2), (2, 3), (3, 0), (1, 3)]), "diamond")


def test_check_cover_accepts_a_cover():
    # {1, 3}: 0-1 by 1, 1-2 by 1, 2-3 by 3, 3-0 by 3, 1-3 by both
    assert mvc.check_cover(_diamond(), [1, 3]) == frozenset({1, 3})
    assert mvc.check_cover(_diamond(), {0, 1, 2, 3}) == frozenset({0, 1, 2, 3})


def test_check_cover_rejects_a_missing_endpoint():
    # {1, 2} covers all but 3-0
    with pytest.raises(InvalidSolution, match=r"diamond.*edge \((0, 3|3, 0)\) is not covered"):
        mvc.check_cover(_diamond(), {1, 2})


def test_check_cover_rejects_foreign_duplicate_and_non_vertices():
    with pytest.raises(InvalidSolution, match="vertex 99 is not in the graph"):
        mvc.check_cover(_diamond(), [1, 3, 99])
    with pytest.raises(InvalidSolution, match="not in the graph"):
        mvc.check_cover(_diamond(), ["1", 3])
    with pytest.raises(InvalidSolution, match="listed twice"):
        mvc.check_cover(_diamond(), [1, 3, 3])
    with pytest.raises(InvalidSolution):
        mvc.check_cover(_diamond(), None)


# ---------------------------------------------------------------- ILP and assignments


def test_cover_assignment_round_trip():
    G = nx.gnp_random_graph(12, 0.3, seed=1)
    cover = set(G.nodes()) - {0}  # all but one vertex is always a cover
    a = mvc.cover_to_assignment(G, cover)
    assert a == {f"x_{v}": (0.0 if v == 0 else 1.0) for v in G.nodes()}
    assert mvc.assignment_to_cover(a) == cover
    assert mvc.assignment_to_cover({"x_3": 0.9999, "x_4": 1e-7, "x_10": 0.51}) == {3, 10}
    with pytest.raises(InvalidSolution):
        mvc.cover_to_assignment(_diamond(), {1, 2})
    with pytest.raises(ValueError, match="y_1"):
        mvc.assignment_to_cover({"y_1": 1.0})


def test_build_ilp_structure():
    G = _diamond()
    m, x = mvc.build_ilp(G, seed=4)
    assert sorted(x) == [0, 1, 2, 3]
    assert {v.name for v in m.getVars()} == {"x_0", "x_1", "x_2", "x_3"}
    assert all(v.vtype() == "BINARY" for v in m.getVars())
    assert len(m.getConss()) == 5
    assert m.getParam("randomization/randomseedshift") == 4
    assert m.getParam("display/verblevel") == 0


@pytest.mark.parametrize("G,opt", [
    # triangle: one vertex leaves the opposite edge open, two cover all three edges -> 2
    (nx.cycle_graph(3), 2),
    # star K1,5: the centre touches every edge -> 1 (and 0 vertices cover nothing)
    (nx.star_graph(5), 1),
    # path 0-1-2-3-4: {1, 3} covers its 4 edges; one vertex covers at most 2 of them -> 2
    (nx.path_graph(5), 2),
    # 5-cycle: each vertex covers 2 of the 5 edges, so 2 vertices cover at most 4 -> 3
    (nx.cycle_graph(5), 3),
])
def test_scip_on_hand_solved_graphs(G, opt, capfd):
    s = mvc.solve_scip(G, seed=0)
    assert s.status == "optimal" and s.objective == opt and len(s.cover) == opt
    mvc.check_cover(G, s.cover)
    assert s.gap == 0
    assert capfd.readouterr().out == ""  # SCIP is silent


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_scip_and_two_approx_against_brute_force(seed):
    G = nx.gnp_random_graph(10, 0.35, seed=seed)
    opt = _brute_force_mvc(G)
    s = mvc.solve_scip(G, seed=seed)
    assert s.status == "optimal" and s.objective == opt
    mvc.check_cover(G, s.cover)
    a = mvc.two_approx(G)
    mvc.check_cover(G, a)
    assert opt <= len(a) <= 2 * opt


def test_two_approx_by_hand():
    # path 0-1-2-3-4, edges in sorted order: take (0,1), skip (1,2), take (2,3), skip (3,4)
    assert mvc.two_approx(nx.path_graph(5)) == {0, 1, 2, 3}
    # star K1,5: take (0,1); every other edge touches 0
    assert mvc.two_approx(nx.star_graph(5)) == {0, 1}
    # on any graph the cover is the vertex set of a matching: it induces a perfect matching
    G = nx.gnp_random_graph(40, 0.15, seed=9)
    a = mvc.two_approx(G)
    assert 2 * len(nx.max_weight_matching(G.subgraph(a), maxcardinality=True)) == len(a)


def test_two_approx_deterministic_and_tight_on_a_matching():
    # a perfect matching of 4 edges: optimum 4 (one per edge), the 2-approx takes all 8
    G = nx.Graph([(0, 1), (2, 3), (4, 5), (6, 7)])
    assert len(mvc.two_approx(G)) == 8
    H = nx.gnp_random_graph(30, 0.2, seed=5)
    R = nx.Graph()
    R.add_edges_from(reversed(list(H.edges())))
    assert mvc.two_approx(H) == mvc.two_approx(R)


def test_solve_scip_node_limit_one():
    G = mvc.make_graph(ins.instance_seed(0, "test", 0), 100, 200)
    s = mvc.solve_scip(G, node_limit=1, seed=0)
    assert s.nodes <= 1
    assert s.status in ("nodelimit", "optimal")
    if s.cover is None:
        assert s.objective is None and math.isinf(s.gap)
    else:
        mvc.check_cover(G, s.cover)
        assert s.objective == len(s.cover)
        assert s.status == "optimal" or s.gap > 0
    with pytest.raises(ValueError):
        mvc.solve_scip(G, node_limit=0)


# ---------------------------------------------------------------- labels and solutions


def _tiny_set(tmp_path):
    return ins.make_instance_set(tmp_path, SplitSizes(3, 0, 0, 1), lambda s: mvc.make_graph(s, 9, 11, p=0.3),
                                 mvc.write_graph, ".edgelist", seed=2, tag="tiny")


def test_labels_written_cached_and_rechecked(tmp_path):
    paths = _tiny_set(tmp_path)["labelled"]
    labels = mvc.label_graphs(paths, time_limit=10, seed=0)
    assert [p.name for p in labels] == ["labelled_000.label.json", "labelled_001.label.json",
                                        "labelled_002.label.json"]
    for gp, lp in zip(paths, labels):
        rec = json.loads(lp.read_text())
        G = mvc.read_graph(gp)
        assert rec["graph"] == gp.name.removesuffix(".edgelist")
        assert rec["objective"] == _brute_force_mvc(G) == len(rec["cover"])
        assert rec["cover"] == sorted(rec["cover"])
        assert rec["status"] == "optimal" and rec["gap"] == 0 and rec["seconds"] >= 0
        assert mvc.read_label(lp)["objective"] == rec["objective"]

    mtimes = [p.stat().st_mtime_ns for p in labels]
    labels[1].unlink()  # a killed labelling: only this one is redone
    assert mvc.label_graphs(paths, time_limit=10) == labels
    assert [p.stat().st_mtime_ns for p in (labels[0], labels[2])] == [mtimes[0], mtimes[2]]
    assert labels[1].exists()
    # another time limit is another label: only then is a cached label solved again
    mvc.label_graphs(paths[:1], time_limit=7)
    assert labels[0].stat().st_mtime_ns != mtimes[0] and json.loads(labels[0].read_text())["time_limit"] == 7
    assert labels[2].stat().st_mtime_ns == mtimes[2]

    # tamper: drop the first vertex of a cover (a minimum cover minus a vertex is never a cover)
    rec = json.loads(labels[0].read_text())
    rec["cover"] = rec["cover"][1:]
    rec["objective"] -= 1
    labels[0].write_text(json.dumps(rec))
    with pytest.raises(InvalidSolution, match="labelled_000"):
        mvc.read_label(labels[0])
    with pytest.raises(InvalidSolution):
        mvc.label_graphs(paths[:1], time_limit=7)  # the cache re-checks what it skips

    # tamper: a valid cover with a wrong objective
    rec = json.loads(labels[2].read_text())
    rec["objective"] -= 1
    labels[2].write_text(json.dumps(rec))
    with pytest.raises(InvalidSolution, match="objective"):
        mvc.read_label(labels[2])


def test_write_solution_refuses_invalid_and_writes_nothing(tmp_path):
    G = _named(nx.cycle_graph(5), "c5")
    out = tmp_path / "c5.two_approx.json"
    with pytest.raises(InvalidSolution, match="c5"):
        mvc.write_solution(out, "c5", "test", G, {0, 2})  # edge 3-4 uncovered
    with pytest.raises(InvalidSolution):
        mvc.write_solution(out, "c6", "test", G, {0, 2, 4})  # wrong graph
    assert list(tmp_path.iterdir()) == []

    mvc.write_solution(out, "c5", "two_approx", G, [4, 0, 2])
    assert json.loads(out.read_text()) == {"graph": "c5", "method": "two_approx", "cover": [0, 2, 4], "objective": 3}
    assert mvc.read_solution(out, G)["cover"] == [0, 2, 4]
    assert list(tmp_path.iterdir()) == [out]

    rec = json.loads(out.read_text())
    rec["cover"] = [0, 2]
    rec["objective"] = 2
    out.write_text(json.dumps(rec))
    with pytest.raises(InvalidSolution, match="not covered"):
        mvc.read_solution(out, G)
