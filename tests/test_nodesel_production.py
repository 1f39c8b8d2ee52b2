"""The learned node selector on the production MVC model, against SCIP's default and an untrained
RankNet (issue 16, section 7: "the learned selector against SCIP's defaults and an untrained RankNet
on the production model").

Unlike tests/test_nodesel.py (presolve, heuristics and cuts off so that the tree does the work),
everything here is what the ILP view ships: the model of ``mvc.build_ilp`` with SCIP's default
settings (presolve, heuristics and cuts on), the view's node budget (``limits/nodes``), the
``IlpView`` trained as ``BnbView.pretrain`` trains it (DAgger with the oracle aimed at labelled
covers, model selection on validation pairs) with the shipped RankNet settings
(``configs/ilp_learner/ranknet.yaml``), and ``method=scip`` (``mvc_views.scip_default``).

Expected values come from outside the learner: optimal covers from SCIP on an ILP written here
without a node limit (proved optimal), and every cover is checked edge by edge here before it counts.

Small settings (the whole file: 87 s of CPU, measured with a sixth evaluation graph, seed 301):
Erdos-Renyi graphs with n in [80, 95] and p = 0.15 (the project's generator, ``mvc.make_graph``), a
budget of 50 nodes (the shipped 100 is for 100-200 vertices), 4 training graphs and 1 validation
graph labelled with their optima, 5 evaluation graphs, all disjoint (different generator seeds).

What is true (measured, see the numbers at each assertion) is not what the issue hoped: on the
production model the trained selector is not better than an untrained RankNet, and loses to SCIP's
default by about one percentage point of primal gap, as the 100-200 reproduction does (ILP (DAgger)
and ILP (CoPiEr) 1.35 %, SCIP's default 0.92 % at 100 nodes). The tests assert what holds and what a broken
selector would break; the hoped-for "trained beats untrained" is a strict xfail, so that it is
noticed (XPASS fails the run) the day node selection learns something SCIP's heuristics do not find.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from pyscipopt import Model, quicksum

from copier_run.combinatorial import mvc
from copier_run.combinatorial.mvc_views import Graph, IlpView
from copier_run.combinatorial.nodesel import N_FEATURES
from copier_run.combinatorial.ranknet import RankNet, RankNetConfig

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "ilp_learner" / "ranknet.yaml"
N_LO, N_HI = 80, 95  # vertices (uniform, both ends inclusive), p = mvc.EDGE_PROB = 0.15
BUDGET = 50  # SCIP nodes per solve, the same for the three selectors
SEED = 0  # the view's seed: SCIP's random seed shift, DAgger's mixing draws, the RankNet's weights
UNTRAINED_SEED = 1  # the untrained RankNet's weights: same architecture, another seed
TRAIN_SEEDS = (100, 101, 102, 103)
VAL_SEEDS = (200,)
# Evaluation graphs: the graphs this file was measured on (the numbers at the assertions). On each,
# SCIP's default stops at the node limit without a proof of optimality (test_the_budget_binds), so
# node selection can matter; seed 301 was dropped from 300-308 because SCIP proves it at 5 nodes.
EVAL_SEEDS = (300, 302, 304, 307, 308)


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def graph(seed: int) -> Graph:
    G = mvc.make_graph(seed, N_LO, N_HI)
    G.graph["name"] = f"er{seed}"
    return Graph(f"er{seed}", Path(f"er{seed}"), G)


def cover_size(G, cover) -> int:
    """The size of `cover`, after checking here that it is one: vertices of G, none twice, every edge
    with an endpoint in it. Any fault fails the test (an invalid cover is never a number)."""
    assert cover is not None, "no cover within the budget"
    cover = list(cover)
    assert len(set(cover)) == len(cover), "a vertex listed twice"
    chosen = set(cover)
    assert chosen <= set(G.nodes()), f"not vertices of the graph: {sorted(chosen - set(G.nodes()))[:5]}"
    uncovered = [(u, v) for u, v in G.edges() if u not in chosen and v not in chosen]
    assert not uncovered, f"edges not covered: {uncovered[:5]}"
    return len(chosen)


def optimum(G) -> list[int]:
    """A minimum cover: SCIP on the ILP written here (min sum x_v, x_u + x_v >= 1), no node limit."""
    m = Model()
    m.hideOutput()
    m.setParam("lp/threads", 1)
    x = {v: m.addVar(f"y{v}", vtype="B") for v in G.nodes()}
    for u, v in G.edges():
        m.addCons(x[u] + x[v] >= 1)
    m.setObjective(quicksum(x.values()), "minimize")
    m.optimize()
    assert m.getStatus() == "optimal"
    sol = m.getBestSol()
    cover = [v for v in G.nodes() if m.getSolVal(sol, x[v]) > 0.5]
    assert cover_size(G, cover) == round(m.getObjVal())
    return cover


@pytest.fixture(scope="module")
def measured():
    """Train, then solve every evaluation graph with the three selectors at the same budget."""
    tick = time.process_time()
    train, val, evaluation = ([graph(s) for s in seeds] for seeds in (TRAIN_SEEDS, VAL_SEEDS, EVAL_SEEDS))
    best = {g.name: optimum(g.G) for g in train + val + evaluation}

    cfg = OmegaConf.load(CONFIG)  # the shipped RankNet settings: 2 x 32, 50 epochs, 2 DAgger passes, beta 0.3
    trained = IlpView(cfg, SEED, BUDGET)
    trained.set_validation([(g, best[g.name]) for g in val])
    trained.pretrain([(g, best[g.name]) for g in train])  # round 0 of the ILP view: labels as demonstrations
    assert trained.model is not None
    untrained = IlpView(cfg, SEED, BUDGET)
    untrained.model = RankNet(N_FEATURES, RankNetConfig(hidden=tuple(cfg.hidden), seed=UNTRAINED_SEED))

    rows = []
    for g in evaluation:
        opt = cover_size(g.G, best[g.name])
        default = mvc.solve_scip(g.G, node_limit=BUDGET, seed=SEED)  # what method=scip runs (scip_default)
        sizes = {"trained": cover_size(g.G, trained.solve(g).solution),
                 "untrained": cover_size(g.G, untrained.solve(g).solution),
                 "default": cover_size(g.G, default.cover)}
        rows.append({"graph": g.name, "optimum": opt, "default_status": default.status, **sizes})
    gap = {k: float(np.mean([(r[k] - r["optimum"]) / r["optimum"] for r in rows]))
           for k in ("trained", "untrained", "default")}
    print(f"\nmean primal gap at {BUDGET} nodes: {gap}; CPU {time.process_time() - tick:.1f} s")
    for r in rows:
        print(r)
    return rows, gap


def test_the_budget_binds(measured):
    # Otherwise the three selectors tie and nothing is compared: SCIP's default must stop at the node
    # limit without a proof on every evaluation graph, and be above the optimum on at least one.
    rows, _ = measured
    assert all(r["default_status"] == "nodelimit" for r in rows), [r["default_status"] for r in rows]
    assert any(r["default"] > r["optimum"] for r in rows)


def test_no_cover_is_smaller_than_the_optimum(measured):
    # Checked covers (cover_size) and a proved optimum: smaller would mean a broken check or optimum.
    rows, _ = measured
    for r in rows:
        assert min(r["trained"], r["untrained"], r["default"]) >= r["optimum"], r


def test_trained_selector_is_within_tolerance_of_scip_default(measured):
    # Measured (this file's settings, the shipped 2 x 32 RankNet; optima 59 69 69 70 68): mean primal gap
    # trained 2.08 %, untrained 1.73 %, SCIP default 1.20 % (vertices above the optimum per graph: trained
    # 1 2 1 1 2, untrained 0 2 2 2 0, default 1 1 0 2 0; with the earlier 3 x 64 network: trained 2.36 %,
    # untrained 1.74 %). The learned selector loses to the default (by 0.88 points), as in
    # the reproduction (ILP (DAgger) 1.50 % against 0.92 % at 100 nodes on 100-200 vertices); the bound keeps it
    # from losing more: at most 1.5 points of mean primal gap behind SCIP's default, about one vertex
    # on one graph of slack (1/69 over 5 graphs = 0.29 points). What it cannot catch: a selector with
    # random scores, since the untrained RankNet is one and is inside the bound (1.73 % <= 2.70 %), nor a
    # reversed ranking: measured (3 x 64 network) with the trained scores negated (the untrained net and the default
    # untouched), the covers were 59 71 71 70 68, mean primal gap 1.16 %, better than the trained order;
    # the file then fails only through the strict xfail below passing (the reversed order beats the
    # untrained net). Reversing what DAgger learned helps: the defect issue 16 names is in the learning.
    _, gap = measured
    assert gap["trained"] <= gap["default"] + 0.015, gap


@pytest.mark.xfail(strict=True, reason="measured: on the production model (heuristics and cuts on) the DAgger-"
                   "trained RankNet is not better than an untrained one (mean primal gap 2.08 % against 1.73 % "
                   "here, 1.20 % for SCIP's default)")
def test_trained_selector_beats_an_untrained_ranknet(measured):
    # What issue 16 hoped: learning improves on a RankNet of the same architecture with random weights,
    # by at least half a percentage point of mean primal gap (about two vertices over these five graphs).
    _, gap = measured
    assert gap["trained"] <= gap["untrained"] - 0.005, gap
