"""The graph view's learner learns, and a round never leaves it worse on validation (issue 16, section 7).

Expected values come from outside the learner: greedy max-degree is written here, optimal covers come
from SCIP on an ILP written here, and every cover is checked edge by edge here.
"""

import networkx as nx
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from copier_run.combinatorial.cotrain import Result
from copier_run.combinatorial.mvc_views import Graph, GraphView


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def is_cover(G, cover):
    for u, v in G.edges():
        if u not in cover and v not in cover:
            return False
    return True


def optimum(G):
    """Minimum vertex cover size by SCIP on min sum x_v s.t. x_u + x_v >= 1 (x binary), solved to optimality."""
    from pyscipopt import Model, quicksum

    m = Model()
    m.hideOutput()
    x = {v: m.addVar(vtype="B") for v in G.nodes()}
    for u, v in G.edges():
        m.addCons(x[u] + x[v] >= 1)
    m.setObjective(quicksum(x.values()), "minimize")
    m.optimize()
    assert m.getStatus() == "optimal"
    cover = {v for v in G.nodes() if m.getVal(x[v]) > 0.5}
    assert is_cover(G, cover)
    return cover


def greedy_max_degree(G):
    """Repeatedly the vertex with the most uncovered edges (ties: smallest label)."""
    left = {v: set(G.adj[v]) - {v} for v in G.nodes()}
    cover = set()
    while any(left.values()):
        v = max(sorted(left), key=lambda u: len(left[u]))
        cover.add(v)
        for u in left.pop(v):
            left[u].discard(v)
    return cover


def er_graphs(count, seed, lo=20, hi=40):
    rng = np.random.default_rng(seed)
    return [nx.erdos_renyi_graph(int(rng.integers(lo, hi + 1)), 0.15, seed=seed * 1000 + i) for i in range(count)]


def shipped(**small):
    """The shipped graph_learner configuration with only the budgets scaled to small graphs."""
    cfg = OmegaConf.load("configs/graph_learner/s2v.yaml")
    return OmegaConf.merge(cfg, small)


def as_graphs(graphs, tag):
    return [Graph(f"{tag}_{i}", None, G) for i, G in enumerate(graphs)]


def ratio(view, graphs, optima):
    out = []
    for g, opt in zip(graphs, optima):
        cover = set(view.learner.greedy_cover(g.G))
        assert is_cover(g.G, cover)
        out.append(len(cover) / len(opt))
    return float(np.mean(out))


def test_the_shipped_design_beats_greedy_max_degree_on_small_graphs():
    labelled = as_graphs(er_graphs(15, 1), "lab")
    unlabelled = as_graphs(er_graphs(30, 2), "unl")
    val = as_graphs(er_graphs(15, 3), "val")
    test = as_graphs(er_graphs(30, 4), "test")
    lab_opt, val_opt, test_opt = ([optimum(g.G) for g in s] for s in (labelled, val, test))
    cfg = shipped(steps_per_round=300, bc_steps=300, warmup_episodes=100, eps_steps=600, target_every=200,
                  select_every=100)
    view = GraphView(cfg, 0, cfg.steps_per_round, cfg.bc_steps)
    view.set_validation([(g, sorted(c)) for g, c in zip(val, val_opt)])
    view.pretrain([(g, sorted(c)) for g, c in zip(labelled, lab_opt)])
    for k, batch in enumerate((unlabelled[:15], unlabelled[15:]), 1):
        view.learn([], k, batch)  # method=single: no demonstrations after round 0
    greedy = []
    for g, opt in zip(test, test_opt):
        cover = greedy_max_degree(g.G)
        assert is_cover(g.G, cover)
        greedy.append(len(cover) / len(opt))
    learned = ratio(view, test, test_opt)
    # measured on these graphs (ratio of cover size to SCIP's optimum): greedy max-degree 1.046, the learned view
    # 1.024 (behaviour cloning alone 1.024, the untrained network's validation score 1.76); about 40 s of CPU
    assert learned <= float(np.mean(greedy)) - 0.01, (learned, float(np.mean(greedy)))


def test_a_round_that_would_hurt_keeps_the_network_it_started_from():
    labelled = as_graphs(er_graphs(10, 5), "lab")
    val = as_graphs(er_graphs(10, 6), "val")
    lab_opt, val_opt = [optimum(g.G) for g in labelled], [optimum(g.G) for g in val]
    # a learning rate of 1 wrecks Adam's network within a few updates
    cfg = shipped(steps_per_round=60, bc_steps=200, warmup_episodes=20, select_every=20, learning_rate=1.0)
    view = GraphView(cfg, 0, cfg.steps_per_round, cfg.bc_steps)
    view.set_validation([(g, sorted(c)) for g, c in zip(val, val_opt)])
    view.pretrain([(g, sorted(c)) for g, c in zip(labelled, lab_opt)])
    before = ratio(view, val, val_opt)
    start = {k: v.clone() for k, v in view.learner.net.state_dict().items()}
    view.learn([], 1, labelled)
    after = ratio(view, val, val_opt)
    assert after <= before
    # the round's networks were all worse, so the kept one is the one it started from
    assert all(torch.equal(start[k], v) for k, v in view.learner.net.state_dict().items())
    scores = view.learner.last_scores
    assert len(scores) == 4 and min(scores[1:]) > scores[0], scores


@pytest.mark.parametrize("round_bc_steps", [0, 300])
def test_a_received_cover_moves_the_network_only_through_round_cloning(round_bc_steps):
    # No DQN updates and no round-0 cloning: the round's cloning on the received covers is the only
    # way the network can change. The covers are SCIP's optima of the validation graphs themselves,
    # so cloning them must bring the view near 1 (measured: 1.68 untrained, 1.00 after 300 steps).
    graphs = as_graphs(er_graphs(8, 7), "g")
    optima = [optimum(g.G) for g in graphs]
    cfg = shipped(steps_per_round=0, bc_steps=0, select_every=50)
    view = GraphView(cfg, 0, 0, 0, round_bc_steps)
    view.set_validation([(g, sorted(c)) for g, c in zip(graphs, optima)])
    start = {k: v.clone() for k, v in view.learner.net.state_dict().items()}
    before = ratio(view, graphs, optima)
    demos = [(g, Result(g.name, "ilp", float(len(c)), sorted(c))) for g, c in zip(graphs, optima)]
    view.learn(demos, 1, graphs)
    after = ratio(view, graphs, optima)
    unchanged = all(torch.equal(start[k], v) for k, v in view.learner.net.state_dict().items())
    if round_bc_steps:
        assert not unchanged and after < before and after <= 1.05, (before, after)
    else:
        assert unchanged and after == before


def test_every_graph_learner_key_reaches_the_learner():
    from dataclasses import fields

    from copier_run.config import S2VConfig as Schema

    cfg = shipped()
    assert set(cfg) == {f.name for f in fields(Schema)}  # the yaml mirrors the schema
    changed = {}
    for f in fields(Schema):  # a value no default has: each key must arrive as itself
        v = cfg[f.name]
        changed[f.name] = "unit" if f.name == "msg_scale" else (v + 7 if isinstance(v, int) else v / 3 + 0.01)
    view = GraphView(OmegaConf.create(changed), 5, changed["steps_per_round"], changed["bc_steps"],
                     changed["round_bc_steps"])
    got = {**view.learner.config.__dict__, "learning_rate": view.learner.config.lr,
           "steps_per_round": view.steps_per_round, "bc_steps": view.bc_steps,
           "round_bc_steps": view.round_bc_steps}
    for key, value in changed.items():
        assert got[key] == value, key
    assert view.learner.config.seed == 5
