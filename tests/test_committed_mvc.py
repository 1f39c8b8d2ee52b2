"""The committed MVC reproduction (experiment=mvc_figure5, Figure 5, every scale whose runs are
committed): its table and figure are what comb_table.py makes from the committed CSVs, and the code
still makes those CSVs: at each scale the baselines' test rows re-solved, and the co-trained views'
first round-1 solves re-run from the committed round-0 models (the pretraining itself takes minutes,
its output is committed)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
RUNS = RESULTS / "mvc" / "100-200"
METHODS = ("copier", "single", "retrospective", "oracle", "scip", "approx", "greedy", "greedy_pruned")
#: the original code's node budgets per scale (Song et al.'s MVC scripts; the issue asks for these), written
#: out here rather than read from config.MVC_NODE_BUDGETS so a changed budget fails the test
BUDGETS = {"100-200": 100, "200-300": 200, "300-400": 300, "400-500": 400}
#: the scales with committed runs (any method's records; the labels alone are tests/test_mvc_labels.py's)
SCALES = sorted({p.parent.parent.name for p in (RESULTS / "mvc").glob("*/*/seed_0.json")})


def _complete(scale: str, method: str, seed: int = 0) -> bool:
    meta = RESULTS / "mvc" / scale / method / f"seed_{seed}.json"
    return meta.exists() and json.loads(meta.read_text())["status"] == "complete"


#: the scales every method of Figure 5 has completed at seed 0 (the table's); a larger scale takes several
#: sessions, so its runs are committed one by one as they complete (or part-way, to be resumed)
WHOLE = [s for s in SCALES if all(_complete(s, m) for m in METHODS)]
#: (scale, method) of every complete committed run of an untrained baseline
BASELINES = [(s, m) for s in SCALES for m in ("approx", "greedy", "greedy_pruned", "scip", "oracle") if _complete(s, m)]


def _has_round_1(scale: str, seed: int) -> bool:
    csv = RESULTS / "mvc" / scale / "copier" / f"seed_{seed}.csv"
    return csv.exists() and bool((pd.read_csv(csv)["round"] == 1).any())


#: (scale, training seed) whose copier round-0 models are committed, with round 1's rows: each seed's round 1
#: is re-run from them, a run in progress's too (its CSV holds the rounds it finished)
MODEL_SEEDS = sorted((scale, seed) for p in (RESULTS / "mvc").glob("*/copier/seed_*.models/round_0/COMPLETE")
                     for scale, seed in [(p.parents[3].name, int(p.parents[1].stem.removeprefix("seed_")))]
                     if _has_round_1(scale, seed))


def _plan(method: str, seed: int = 0, scale: str = "100-200", complete: bool = True):
    from copier_run.combinatorial.mvc_run import make_mvc_plan
    from copier_run.config import load_saved

    stem = RESULTS / "mvc" / scale / method / f"seed_{seed}"
    assert not complete or json.loads(stem.with_suffix(".json").read_text())["status"] == "complete"
    cfg = load_saved(stem.with_suffix(".yaml"))
    cfg.env.data_dir = str(RESULTS / "mvc")  # the committed instances, wherever the clone is
    return make_mvc_plan(cfg), (pd.read_csv(stem.with_suffix(".csv")) if complete else None)


def test_the_smallest_scale_is_committed():
    assert "100-200" in WHOLE and "200-300" in WHOLE and set(SCALES) <= set(BUDGETS), SCALES


@pytest.mark.parametrize("scale", SCALES)
def test_every_method_of_figure_5_is_committed_with_the_paper_split_sizes(scale):
    for method in METHODS:
        seeds = sorted(int(p.stem.removeprefix("seed_")) for p in (RESULTS / "mvc" / scale / method).glob("seed_*.json"))
        assert 0 in seeds or scale not in WHOLE, (scale, method)
        for seed in seeds:  # every committed training seed of a learned method, on the same graphs
            if not _complete(scale, method, seed):  # in progress: its settings only (the table leaves it out)
                env = _plan(method, seed, scale, complete=False)[0].cfg.env
                assert env.scale == scale and env.node_budget == BUDGETS[scale] and env.rounds == 4, (scale, method)
                continue
            plan, rows = _plan(method, seed, scale)
            env = plan.cfg.env
            assert env.scale == scale
            assert (env.sizes.labelled, env.sizes.unlabelled, env.sizes.validation, env.sizes.test) == (15, 60, 30, 45)
            assert env.rounds == 4 and env.node_budget == BUDGETS[scale]
            assert env.instance_seed == 0 and plan.cfg.seed == seed
            test = rows[rows["split"] == "test"]
            assert test["graph"].nunique() == 45, (method, seed)
            assert test["objective"].notna().all(), (method, seed)


#: every committed run of any scale, method and seed, complete or in progress (their solution files)
RUNS_ON_DISK = sorted((p.parents[1].name, p.parent.name, int(p.stem.removeprefix("seed_")))
                      for p in (RESULTS / "mvc").glob("*/*/seed_*.json"))


@pytest.mark.parametrize("scale", SCALES)
def test_every_committed_cover_covers_every_edge_of_its_graph(scale):
    # Independent of the solver, the learners and the project's own checker (mvc.read_solution): the
    # graph read here from its edgelist line by line, each edge looked up in the cover as a set, and the
    # file's objective the number of distinct vertices. A run in progress is checked too (the table
    # leaves it out, so nothing else reads its files).
    edges = {}
    for f in (RESULTS / "mvc" / scale / "instances_0").glob("*/*.edgelist"):
        edges[f.stem] = [tuple(int(x) for x in line.split()[:2]) for line in f.read_text().splitlines() if line.strip()]
    n = 0
    for _, method, seed in [r for r in RUNS_ON_DISK if r[0] == scale]:
        for sol in (RESULTS / "mvc" / scale / method / f"seed_{seed}.solutions").rglob("*.json"):
            d = json.loads(sol.read_text())
            cover = set(d["cover"])
            assert d["objective"] == len(cover), sol
            assert all(u in cover or v in cover for u, v in edges[d["graph"]]), sol
            n += 1
    # at least every test graph of every complete run (45 each; a learned run's views and Final more)
    assert n >= 45 * len([r for r in RUNS_ON_DISK if r[0] == scale and _complete(*r)]), (scale, n)


def test_committed_mvc_tables_and_figure_regenerate_byte_for_byte(tmp_path):
    for script, extra in (("comb_table.py", ["--figure", str(tmp_path / "mvc.png"), "--whole-scales"]),
                          ("comb_claims.py", ["--whole-scales"])):  # as make table-mvc and fig-mvc run them
        p = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--family", "mvc", "--results",
                            str(RESULTS), "--out", str(tmp_path), *extra], capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "mvc_labels.py"), "--results", str(RESULTS), "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    for name in ("mvc.md", "mvc.csv", "mvc_claims.md", "mvc_claims.csv", "mvc_labels.md", "mvc_labels.csv"):
        assert (tmp_path / name).read_bytes() == (RESULTS / "tables" / name).read_bytes(), name
    assert (tmp_path / "mvc.png").read_bytes() == (RESULTS / "figures" / "mvc.png").read_bytes()


def test_docs_mvc_page_copies_the_generated_mvc_tables():
    from test_committed_results import assert_docs_copy

    assert_docs_copy(("mvc.md", "mvc_claims.md", "mvc_labels.md"), "make table-mvc")


@pytest.mark.parametrize("scale,method", BASELINES)
def test_committed_baseline_rows_are_what_the_code_solves(scale, method):
    from copier_run.combinatorial.mvc_run import MVC

    # a budgeted solve is slow (at 100-200 three of scip's, one oracle's; one each above); greedy's all 45
    n = {"scip": 3 if scale == "100-200" else 1, "oracle": 1}.get(method, 45)
    plan, rows = _plan(method, 0, scale)
    graphs = MVC.instances(plan)["test"][:n]
    test = rows[(rows["split"] == "test") & (rows["method"] == method)].set_index("graph")
    for g in graphs:
        r = MVC.baseline(plan, g)
        assert (r.objective, r.nodes) == (test.loc[g.name, "objective"], test.loc[g.name, "nodes"]), g.name


def test_every_committed_scale_has_its_copier_round_0_models():
    assert {scale for scale, _ in MODEL_SEEDS} >= set(WHOLE), (MODEL_SEEDS, WHOLE)


@pytest.mark.parametrize("scale,seed", MODEL_SEEDS)
def test_committed_copier_round_1_starts_as_the_round_0_models_solve(scale, seed):
    from copier_run.combinatorial import instances as instlib
    from copier_run.combinatorial.experiment import models_dir
    from copier_run.combinatorial.mvc_run import MVC

    plan, _ = _plan("copier", seed, scale, complete=False)
    rows = pd.read_csv(plan.stem.with_suffix(".csv"))
    views = [MVC.view(plan, name) for name in ("graph", "ilp")]
    for v in views:
        v.load(models_dir(plan, 0) / f"{v.name}.pt")
    n = {"300-400": 1, "400-500": 1}.get(scale, 2)  # a ranker's solve there is minutes long (2 graphs below)
    batch = instlib.unlabelled_batches(MVC.instances(plan)["unlabelled"], plan.cfg.env.rounds)[0][:n]
    first = rows[(rows["round"] == 1)].set_index(["graph", "method"])
    for g in batch:
        for v in views:
            r = v.solve(g)
            assert (r.objective, r.nodes) == (first.loc[(g.name, v.name), "objective"],
                                              first.loc[(g.name, v.name), "nodes"]), (g.name, v.name)


def test_the_graph_views_validation_score_is_its_solves_on_the_validation_graphs():
    # Model selection keeps the network with the best validation score; that score must be the
    # policy that then solves graphs (GraphView.solve, one graph at a time), not another rollout's.
    # On the committed seed-0 round-0 network a batched rollout (s2v.rollout) over the 30 graphs builds a
    # cover of another size on 1 of them (3735 vertices in all against 3734 one at a time; measured
    # 2026-12-21), so this fails if scoring batches again.
    from copier_run.combinatorial.experiment import models_dir
    from copier_run.combinatorial.mvc_run import MVC

    plan, _ = _plan("copier")
    view = MVC.view(plan, "graph")
    view.load(models_dir(plan, 0) / "graph.pt")
    labelled = MVC.labels(plan, "validation", MVC.instances(plan)["validation"])
    view.set_validation([(inst, r.solution) for inst, r in labelled])
    ratios = []
    for inst, label in labelled:
        cover = view.solve(inst).solution  # checked edge by edge (mvc_views.checked)
        ratios.append(len(cover) / label.objective)
    assert len(ratios) == 30
    assert view.learner.validation_ratio() == pytest.approx(sum(ratios) / 30, abs=1e-12)


def test_co_training_changes_some_views_covers_on_every_committed_seed():
    # CoPiEr's point: each view learns from the other's better covers. Where a seed's co-trained views
    # build exactly the covers the views trained alone build (non-CoPiEr's), the exchange changed nothing:
    # so it was under the earlier learners at seed 1 (docs/mvc.md, "The exchange, made to move the views").
    seeds = sorted(int(p.stem.removeprefix("seed_")) for p in (RUNS / "copier").glob("seed_*.json"))
    assert len(seeds) == 3, seeds
    changed = {}
    for seed in seeds:
        (_, co), (_, alone) = _plan("copier", seed), _plan("single", seed)
        pick = lambda d: d[(d["split"] == "test") & d["method"].isin(["graph", "ilp"])].set_index(["graph", "method"])
        a, b = pick(co)["objective"], pick(alone)["objective"]
        assert len(a) == len(b) == 90
        changed[seed] = int((a != b.reindex(a.index)).sum())
    assert all(changed.values()), changed
