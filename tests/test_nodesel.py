"""Tests of the learned node selector (copier_run.combinatorial.nodesel / ranknet).

Models are built here with pyscipopt; expected optima come from brute force over all
assignments (or a hand derivation written out below), never from the code under test.
Presolve, heuristics and cuts are switched off in the test models so that SCIP branches.
"""

import itertools
import traceback

import numpy as np
import pytest
from pyscipopt import SCIP_PARAMSETTING, Model, quicksum

from copier_run.combinatorial.nodesel import (
    FEATURE_NAMES,
    N_FEATURES,
    RankedNodesel,
    dagger,
    solve_with_selector,
)
from copier_run.combinatorial.ranknet import RankNet, RankNetConfig


# ---- instances ---------------------------------------------------------------
def plain(m: Model) -> Model:
    """No presolve, heuristics or cuts, and most-infeasible branching instead of strong
    branching (which finds solutions by itself): the tree must do the work (tests only)."""
    m.hideOutput()
    m.setPresolve(SCIP_PARAMSETTING.OFF)
    m.setHeuristics(SCIP_PARAMSETTING.OFF)
    m.setSeparating(SCIP_PARAMSETTING.OFF)
    m.setParam("branching/mostinf/priority", 10**6)
    return m


def random_edges(n, p, seed):
    rng = np.random.default_rng(seed)
    return [(u, v) for u in range(n) for v in range(u + 1, n) if rng.random() < p]


def no_dual_reductions(m: Model) -> Model:
    """Keep every optimal solution in the tree: no dual, reduced-cost or objective propagation."""
    m.setParam("misc/allowstrongdualreds", False)
    m.setParam("misc/allowweakdualreds", False)
    for prop in ("dualfix", "redcost", "rootredcost", "genvbounds", "pseudoobj"):
        m.setParam(f"propagating/{prop}/freq", -1)
    return m


def vc_builder(n, edges, priorities=None, keep_optima=False):
    """Vertex cover ILP: min sum x_v, x_u + x_v >= 1 per edge, binaries x_<v>."""

    def build():
        m = plain(Model())
        if keep_optima:
            no_dual_reductions(m)
        x = {v: m.addVar(f"x_{v}", vtype="B") for v in range(n)}
        for u, v in edges:
            m.addCons(x[u] + x[v] >= 1)
        m.setObjective(quicksum(x.values()), "minimize")
        for v, prio in (priorities or {}).items():
            m.chgVarBranchPriority(x[v], prio)
        return m

    return build


def knapsack_builder(values, weights, capacity):
    """0/1 knapsack: max sum v_i y_i, sum w_i y_i <= capacity, binaries y_<i>."""

    def build():
        m = plain(Model())
        y = [m.addVar(f"y_{i}", vtype="B") for i in range(len(values))]
        m.addCons(quicksum(w * yi for w, yi in zip(weights, y)) <= capacity)
        m.setObjective(quicksum(v * yi for v, yi in zip(values, y)), "maximize")
        return m

    return build


def brute_force_vc(n, edges):
    """Minimum cover over all 2^n subsets -> (size, assignment {x_v: 0/1})."""
    bits = (np.arange(2**n)[:, None] >> np.arange(n)) & 1  # row r = subset r
    covers = np.ones(2**n, dtype=bool)
    for u, v in edges:
        covers &= (bits[:, u] | bits[:, v]).astype(bool)
    sizes = np.where(covers, bits.sum(axis=1), n + 1)
    best = bits[int(np.argmin(sizes))]
    return int(best.sum()), {f"x_{v}": float(b) for v, b in enumerate(best)}


def brute_force_knapsack(values, weights, capacity):
    best, best_val = None, -1
    for bits in itertools.product((0, 1), repeat=len(values)):
        if sum(w * b for w, b in zip(weights, bits)) <= capacity:
            val = sum(v * b for v, b in zip(values, bits))
            if val > best_val:
                best, best_val = bits, val
    return best_val, {f"y_{i}": float(b) for i, b in enumerate(best)}


def random_knapsack(n, seed):
    rng = np.random.default_rng(seed)
    weights = [int(w) for w in rng.integers(10, 40, n)]
    values = [int(w + rng.integers(0, 15)) for w in weights]
    return values, weights, sum(weights) // 2


# ---- recording subclass ---------------------------------------------------------
class Recording(RankedNodesel):
    """Records what the test needs to check, by wrapping the internals."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.featurized_numbers = []
        self.branching = {}  # node number -> (var name, bound, boundtype) of its first branching
        self.focus_domains = {}  # branched node number -> {var name: (lb, ub)} after processing

    def _featurize(self, nodes):
        self.featurized_numbers += [n.getNumber() for n in nodes]
        return super()._featurize(nodes)

    def _select(self):
        focus = self.model.getCurrentNode()
        leaves, children, siblings = self.model.getOpenNodes()
        if focus is not None and children:  # a branched node (a pruned one's domain means nothing)
            self.focus_domains[focus.getNumber()] = {
                v.name: (v.getLbLocal(), v.getUbLocal()) for v in self.model.getVars(transformed=True)
            }
        for n in leaves + children + siblings:
            b = n.getParentBranchings()
            if b is not None:
                self.branching[n.getNumber()] = (b[0][0].name, b[1][0], b[2][0])
        return super()._select()


# ---- oracle labels ----------------------------------------------------------------
def test_oracle_labels_on_a_triangle_by_hand():
    # Triangle 0-1-2: the LP optimum is x = (1/2, 1/2, 1/2) (value 3/2), every cover of
    # size 2 is optimal; target {x_0: 1, x_1: 1, x_2: 0}.  Branching priority forces SCIP
    # to branch on x_2 at the root: child "x_2 <= 0" contains the target (good), child
    # "x_2 >= 1" does not (x_2 = 0 in the target), whatever happens below it.
    target = {"x_0": 1.0, "x_1": 1.0, "x_2": 0.0}
    build = vc_builder(3, [(0, 1), (1, 2), (0, 2)], priorities={2: 10})
    sel = Recording("oracle", target=target)
    res = solve_with_selector(build(), sel, None, 0)
    assert res.objective == pytest.approx(2.0)
    assert sel.good[1] is True  # the root
    root_children = {k: v for k, v in sel.branching.items() if v[0] == "t_x_2"}
    assert len(root_children) == 2
    for k, (_, bound, btype) in root_children.items():
        is_upper = btype == 1  # "x_2 <= 0"
        assert bound == (0.0 if is_upper else 1.0)
        assert sel.good[k] is is_upper


def test_oracle_labels_match_the_domains_of_processed_nodes():
    # Independent check on random graphs: a processed node's subtree contains the target iff
    # the target lies in the node's local domain.  That needs propagation that only removes
    # infeasible points (the target is feasible): dual and reduced-cost fixing may drop
    # optimal solutions other than the one they keep, so they are off here.  Both kinds of
    # node must occur for the check to bite.
    # An untrained RankNet picks nodes in an arbitrary order, so bad nodes get branched too.
    seen = {True: 0, False: 0}
    for seed in range(3):
        n = 16
        edges = random_edges(n, 0.3, seed)
        _, target = brute_force_vc(n, edges)
        sel = Recording("policy", ranknet=RankNet(N_FEATURES, RankNetConfig(seed=seed)), target=target)
        solve_with_selector(vc_builder(n, edges, keep_optima=True)(), sel, None, 0)
        for k, dom in sel.focus_domains.items():
            inside = all(lb - 1e-9 <= target[name[2:]] <= ub + 1e-9 for name, (lb, ub) in dom.items())
            assert sel.good[k] is inside, (seed, k)
            seen[inside] += 1
    assert seen[True] > 0 and seen[False] > 0


def test_oracle_selector_reaches_the_brute_force_optimum():
    cases = []
    for seed in range(20):
        n = 12
        edges = random_edges(n, 0.35, seed)
        cases.append(("vc", vc_builder(n, edges), *brute_force_vc(n, edges)))
        vals, wts, cap = random_knapsack(10, seed)
        cases.append(("knap", knapsack_builder(vals, wts, cap), *brute_force_knapsack(vals, wts, cap)))
    branching = []
    for kind, build, opt, target in cases:
        sel = RankedNodesel("oracle", target=target)
        res = solve_with_selector(build(), sel, 12, 0)  # depth <= 12 variables: the good path fits
        if res.nodes > 1:
            branching.append(kind)
            assert res.objective == pytest.approx(opt), kind
    assert branching.count("vc") >= 3 and branching.count("knap") >= 3


# ---- exceptions from callbacks ------------------------------------------------------
def branching_vc():
    n = 16
    return vc_builder(n, random_edges(n, 0.3, 1))


class RaisingSelect(RankedNodesel):
    def _select(self):
        if self.n_selections >= 3:
            raise ValueError("select went wrong at 3")
        return super()._select()


class RaisingCompare(RankedNodesel):
    def _compare(self, a, b):
        raise RuntimeError("compare went wrong")


@pytest.mark.parametrize(
    "cls,exc_type,message,frame",
    [(RaisingSelect, ValueError, "select went wrong at 3", "_select"), (RaisingCompare, RuntimeError, "compare went wrong", "_compare")],
)
def test_callback_exceptions_surface_from_the_solve(cls, exc_type, message, frame):
    model = branching_vc()()
    sel = cls("oracle", target={})
    with pytest.raises(exc_type, match=message) as info:
        solve_with_selector(model, sel, 200, 0)
    assert str(info.value) == message
    assert frame in [f.name for f in traceback.extract_tb(info.value.__traceback__)]  # original traceback kept
    assert model.getStatus() == "userinterrupt"


# ---- score cache ----------------------------------------------------------------------
def test_each_node_is_featurized_once_and_nodecomp_reads_the_cache():
    n = 18
    edges = random_edges(n, 0.3, 3)
    net = RankNet(N_FEATURES, RankNetConfig(seed=1))  # untrained: arbitrary but fixed scores
    sel = Recording("policy", ranknet=net)
    res = solve_with_selector(vc_builder(n, edges)(), sel, 300, 0)
    assert res.nodes > 10
    nums = sel.featurized_numbers
    assert len(nums) == len(set(nums))  # nobody twice
    assert set(nums) == set(sel.scores)  # every scored node was featurized
    assert set(sel.branching) <= set(nums) and 1 in nums  # every open node seen was scored
    assert sel.n_comparisons > 0 and sel.n_cache_misses == 0  # nodecomp ran, all from the cache
    assert sel.n_featurized == len(nums)


def test_extra_feature_hook_appends_columns_once_per_node():
    calls = []

    def hook(node):
        calls.append(node.getNumber())
        return [float(node.getDepth()), 7.0]

    n = 14
    edges = random_edges(n, 0.35, 0)
    _, target = brute_force_vc(n, edges)
    sel = RankedNodesel("oracle", target=target, extra_features=hook)
    solve_with_selector(vc_builder(n, edges)(), sel, None, 0)
    ex = sel.examples()
    assert len(ex) > 0 and ex.good.shape[1] == N_FEATURES + 2
    assert np.all(ex.good[:, -1] == 7.0) and np.all(ex.other[:, -1] == 7.0)
    assert np.all(ex.good[:, -2] >= 1)  # pairs are never about the root (depth 0)
    assert len(calls) == len(set(calls)) == sel.n_featurized


def test_feature_names_are_documented_once():
    assert len(FEATURE_NAMES) == len(set(FEATURE_NAMES)) == N_FEATURES


# ---- RankNet --------------------------------------------------------------------------------
def synthetic_pairs(n, d, seed, noise=0.0):
    """Pairs of Gaussian rows; the 'good' one has the larger first feature (flipped w.p. noise)."""
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(n, d)).astype(np.float32), rng.normal(size=(n, d)).astype(np.float32)
    a_better = a[:, 0] > b[:, 0]
    flip = rng.random(n) < noise
    a_better ^= flip
    good = np.where(a_better[:, None], a, b)
    other = np.where(a_better[:, None], b, a)
    return good, other


def test_ranknet_learns_a_ranking_on_synthetic_pairs():
    g, o = synthetic_pairs(2000, 6, 0)
    net = RankNet(6, RankNetConfig(seed=0, max_epochs=60, patience=8))
    net.fit(g, o)
    tg, to = synthetic_pairs(1000, 6, 1)
    acc = np.mean(net.score(tg) > net.score(to))
    assert acc > 0.95


def bce_loss(net, g, o):
    """BCE of sigmoid(s_g - s_o) against 1, written out: mean log(1 + exp(-(s_g - s_o)))."""
    d = net.score(g).astype(np.float64) - net.score(o).astype(np.float64)
    return float(np.mean(np.log1p(np.exp(-d))))


def test_early_stopping_keeps_the_best_epoch():
    # 60 training pairs with 35% flipped labels and a wide net: it overfits, the validation
    # loss turns up, training stops `patience` epochs after the best one, whose weights stay.
    g, o = synthetic_pairs(60, 6, 2, noise=0.35)
    vg, vo = synthetic_pairs(400, 6, 3, noise=0.35)
    cfg = RankNetConfig(hidden=(128, 128), lr=3e-3, batch_size=16, max_epochs=300, patience=5, seed=0)
    net = RankNet(6, cfg)
    hist = net.fit(g, o, vg, vo)
    assert hist.stopped_early
    assert len(hist.val_loss) == hist.best_epoch + cfg.patience + 1
    assert hist.best_epoch == int(np.argmin(hist.val_loss))
    assert hist.val_loss[-1] > min(hist.val_loss) + 1e-4
    assert bce_loss(net, vg, vo) == pytest.approx(min(hist.val_loss), abs=1e-5)


def test_ranknet_save_load_round_trip(tmp_path):
    g, o = synthetic_pairs(300, 5, 4)
    net = RankNet(5, RankNetConfig(hidden=(32, 16), seed=3, max_epochs=5))
    net.fit(g, o)
    path = tmp_path / "rn.pt"
    net.save(path)
    back = RankNet.load(path)
    x = np.random.default_rng(5).normal(size=(50, 5)).astype(np.float32) * 3
    assert np.array_equal(net.score(x), back.score(x))
    assert back.config == net.config
    assert not np.allclose(net.score(x), RankNet(5, RankNetConfig(hidden=(32, 16), seed=3)).score(x))  # training mattered


def test_ranknet_is_deterministic_from_its_seed():
    g, o = synthetic_pairs(200, 4, 6)
    a = RankNet(4, RankNetConfig(seed=11, max_epochs=5))
    b = RankNet(4, RankNetConfig(seed=11, max_epochs=5))
    a.fit(g, o)
    b.fit(g, o)
    x = g[:20]
    assert np.array_equal(a.score(x), b.score(x))


# ---- DAgger ---------------------------------------------------------------------------------
def test_dagger_collects_from_every_pass_and_policy_vs_default():
    n, p, budget = 30, 0.2, 15
    train = [vc_builder(n, random_edges(n, p, 100 + s)) for s in range(6)]
    test = [vc_builder(n, random_edges(n, p, 200 + s)) for s in range(6)]

    def optimum(build):  # SCIP's own full solve gives the target (n = 30 is too big to enumerate)
        m = build()
        m.optimize()
        sol = m.getBestSol()
        return {v.name: m.getSolVal(sol, v) for v in m.getVars()}

    targets = [optimum(b) for b in train]
    cfg = RankNetConfig(max_epochs=60, patience=8, seed=0)
    out = dagger(train, targets, budget, passes=3, beta=0.3, config=cfg, seed=0)
    assert sorted(set(out.examples.pass_id.tolist())) == [0, 1, 2]
    assert all(s["new_pairs"] > 0 for s in out.passes)
    assert [s["mode"] for s in out.passes] == ["oracle", "mixed", "mixed"]

    # Aggregation across calls: earlier examples are kept and pass ids continue.
    more = dagger(train[:2], targets[:2], budget, passes=1, examples=out.examples, config=cfg, seed=0)
    assert len(more.examples) > len(out.examples) and more.examples.pass_id.max() == 3

    def value(res):  # no cover found within the budget counts as the trivial cover (all n vertices)
        return res.objective if res.objective is not None else float(n)

    learned = [value(solve_with_selector(b(), RankedNodesel("policy", ranknet=out.ranknet), budget, 0)) for b in test]
    default = [value(solve_with_selector(b(), None, budget, 0)) for b in test]
    print("policy", learned, "default", default)
    assert np.mean(learned) <= np.mean(default)


def small_split():
    """3 training and 2 validation vertex-cover ILPs of 16 vertices, with brute-force optimal covers."""
    n, p = 16, 0.35
    train_edges = [random_edges(n, p, 300 + s) for s in range(3)]
    val_edges = [random_edges(n, p, 400 + s) for s in range(2)]
    train = [vc_builder(n, e) for e in train_edges]
    val = [vc_builder(n, e) for e in val_edges]
    return train, [brute_force_vc(n, e)[1] for e in train_edges], val, [brute_force_vc(n, e)[1] for e in val_edges]


def test_dagger_early_stops_on_the_validation_instances():
    budget = 10
    train, targets, val, val_targets = small_split()
    cfg = RankNetConfig(max_epochs=40, patience=5, seed=0)
    out = dagger(train, targets, budget, passes=2, config=cfg, val_instances=val, val_targets=val_targets, seed=0)
    assert out.val_examples is not None and len(out.val_examples) > 0
    hist = out.ranknet.history
    # The kept weights are the best epoch's on the validation instances' pairs.
    assert bce_loss(out.ranknet, out.val_examples.good, out.val_examples.other) == pytest.approx(min(hist.val_loss), abs=1e-5)


def test_dagger_with_the_validation_pairs_of_an_earlier_call_learns_the_same_ranker():
    """Collected once or again, the validation set's oracle pairs are the same, so is the model."""
    budget = 10
    train, targets, val, val_targets = small_split()
    cfg = RankNetConfig(max_epochs=20, patience=5, seed=0)
    first = dagger(train[:2], targets[:2], budget, passes=1, config=cfg, val_instances=val, val_targets=val_targets, seed=0)
    again = dagger(train[2:], targets[2:], budget, passes=1, examples=first.examples, config=cfg,
                   val_instances=val, val_targets=val_targets, seed=0)
    # no validation instances given: only the cached pairs can make it early-stop as `again` did
    # (without them DAgger would hold out a split of the training pairs instead)
    cached = dagger(train[2:], targets[2:], budget, passes=1, examples=first.examples, config=cfg,
                    seed=0, val_examples=first.val_examples)
    split = dagger(train[2:], targets[2:], budget, passes=1, examples=first.examples, config=cfg, seed=0)
    X = again.examples.good
    assert np.array_equal(again.val_examples.good, cached.val_examples.good)
    assert np.array_equal(again.ranknet.score(X), cached.ranknet.score(X))
    assert not np.array_equal(split.ranknet.score(X), cached.ranknet.score(X))
