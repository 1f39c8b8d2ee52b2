"""Learned node selection for SCIP (He, Daume, Eisner 2014, "Learning to search in branch and bound").

Works on any PySCIPOpt model plus a target assignment {original variable name: value}
(e.g. the best known solution).  Pieces:

* node features (FEATURE_NAMES) computed once per node, when it first appears;
* the oracle: a node is good when every branching bound on its root path agrees with the target;
* `RankedNodesel`: a pyscipopt Nodesel in mode "oracle", "policy" (a RankNet) or "mixed";
  in oracle/mixed mode it collects (good node, other open node) feature pairs;
* `solve_with_selector`: one budgeted solve, re-raising exceptions from the callbacks;
* `dagger`: DAgger over a list of model builders (pass 1 oracle, later passes mixed).

Nothing here is problem-specific; an optional `extra_features(node) -> vector` hook appends
problem-specific node features (e.g. the QCQP view's state-variable bounds along the path).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np
from pyscipopt import SCIP_BRANCHDIR, SCIP_LPSOLSTAT, SCIP_NODETYPE, Model, Nodesel

from copier_run.interrupt import Interrupted

from .solving import optimize

if TYPE_CHECKING:  # torch loads with the first RankNet, not with this module (a verifying rerun needs none)
    from .ranknet import RankNet, RankNetConfig

# One line per feature.  "root bound" = |SCIP's root lower bound| (at least 1e-4), the
# transformed (minimisation) space throughout.  Branching features use the first bound
# change that created the node; the node's parent is SCIP's focus node when the node is
# first seen, so "LP value" is the parent's LP solution.
FEATURE_NAMES: tuple[str, ...] = (
    "lower_bound_rel",  # node lower bound / root bound
    "estimate_rel",  # node estimate (SCIP's best-estimate value) / root bound
    "bound_in_gap",  # (node lower bound - global lower bound) / (global upper - global lower); 0 if no finite gap
    "type_child",  # 1 if the node is a child of the focus node
    "type_sibling",  # 1 if the node is a sibling of the focus node
    "type_leaf",  # 1 if the node is a leaf in the queue
    "branch_bound_minus_lp",  # new bound of the branching variable - its LP value at the parent
    "root_lp_minus_lp",  # the branching variable's root LP value - its LP value at the parent
    "pseudocost",  # SCIP pseudocost of the branching variable in the branch direction * |bound - LP value|
    "depth_rel",  # node depth / maximum depth of the nodes seen so far
    "gap",  # SCIP's relative gap between global upper and lower bounds; 0 when infinite
    "gap_infinite",  # 1 if the gap is infinite (no incumbent yet)
    "upper_bound_rel",  # global upper bound (incumbent value) / root bound; 0 when infinite
    "upper_bound_infinite",  # 1 if there is no incumbent
)
N_FEATURES = len(FEATURE_NAMES)

MODES = ("oracle", "policy", "mixed")
# Above every built-in node selector (estimate: 200000 standard, dfs: 100000 memsave),
# within SCIP's allowed range +-536870911.
STD_PRIORITY = 1_000_000
MEMSAVE_PRIORITY = 1_000_000
_BOUNDTYPE_LOWER, _BOUNDTYPE_UPPER = 0, 1  # SCIP_BOUNDTYPE as returned by getParentBranchings
_AGREE_TOL = 1e-6


def bound_agrees(target_value: float, bound: float, boundtype: int) -> bool:
    """Does a branching bound (x >= bound if boundtype is lower, x <= bound if upper) admit target_value?"""
    if boundtype == _BOUNDTYPE_LOWER:
        return target_value >= bound - _AGREE_TOL
    return target_value <= bound + _AGREE_TOL


@dataclass
class PairExamples:
    """Training pairs: row i of `good` should be ranked above row i of `other`.

    `pass_id[i]` is the DAgger pass that produced pair i; `instance[i]` the instance index.
    """

    good: np.ndarray
    other: np.ndarray
    pass_id: np.ndarray
    instance: np.ndarray

    @classmethod
    def empty(cls, n_features: int) -> "PairExamples":
        z = np.zeros((0, n_features), dtype=np.float32)
        return cls(z, z.copy(), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.good)

    @staticmethod
    def concat(parts: Sequence["PairExamples"]) -> "PairExamples":
        return PairExamples(
            np.concatenate([p.good for p in parts]).astype(np.float32),
            np.concatenate([p.other for p in parts]).astype(np.float32),
            np.concatenate([p.pass_id for p in parts]).astype(np.int64),
            np.concatenate([p.instance for p in parts]).astype(np.int64),
        )


class RankedNodesel(Nodesel):
    """Node selector scoring each open node once and expanding the best-scored one.

    mode:     "oracle" (a good node if any, else the lowest lower bound), "policy" (highest
              RankNet score) or "mixed" (oracle's choice with probability beta, else policy's).
    ranknet:  the scorer (needed by policy and mixed).
    target:   {original variable name: value} (needed by oracle and mixed, and to collect pairs).
    beta:     oracle probability in mixed mode, drawn from numpy default_rng(seed).
    extra_features: optional callable node -> fixed-length vector appended to FEATURE_NAMES.
    collect:  collect training pairs (default: in oracle and mixed mode).

    Exceptions raised inside the callbacks are caught, stored in `self.error`, and the solve is
    interrupted; `solve_with_selector` re-raises them.  One instance per solve.
    """

    def __init__(
        self,
        mode: str = "policy",
        ranknet: RankNet | None = None,
        target: dict[str, float] | None = None,
        beta: float = 0.3,
        seed: int = 0,
        extra_features: Callable[[object], Sequence[float]] | None = None,
        collect: bool | None = None,
    ):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if mode in ("policy", "mixed") and ranknet is None:
            raise ValueError(f"mode {mode!r} needs a ranknet")
        collect = (mode != "policy") if collect is None else collect
        if (mode in ("oracle", "mixed") or collect) and target is None:
            raise ValueError(f"mode {mode!r} (or collect=True) needs a target assignment")
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1], got {beta}")
        self.mode, self.ranknet, self.target = mode, ranknet, target
        self.beta, self.extra_features, self.collect = beta, extra_features, collect
        self.rng = np.random.default_rng(seed)
        self.error: BaseException | None = None
        # Collected over the whole solve (row indices stay valid across restarts).
        self.rows: list[np.ndarray] = []  # feature batches, concatenated on demand
        self._n_rows = 0
        self.pairs: set[tuple[int, int]] = set()  # (good row, other row), deduplicated per solve
        self.n_selections = 0
        self.n_oracle_choices = 0
        self.n_featurized = 0  # nodes whose features were computed
        self.n_comparisons = 0  # nodecomp calls
        self.n_cache_misses = 0  # nodecomp calls with an unscored node (compared as equal)
        self._reset_run()

    # ---- per-run state (SCIP restarts renumber nothing, but drop the old tree) --
    def _reset_run(self) -> None:
        self.scores: dict[int, float] = {}  # node number -> score (higher = expand first)
        self.row_of: dict[int, int] = {}  # node number -> row index in the collected features
        self.good: dict[int, bool] = {}  # node number -> oracle label
        self.root_bound: float | None = None
        self.root_lp: dict[str, float] = {}
        self.max_depth = 1
        self._target_t: dict[str, float] = {}

    def nodeinitsol(self):
        try:
            self._reset_run()
            if self.target is not None:
                self._target_t = self._transformed_target()
        except BaseException as exc:  # noqa: BLE001 - stored and re-raised by solve_with_selector
            self._fail(exc)

    def _transformed_target(self) -> dict[str, float]:
        # Branchings name transformed variables; map them to the target by way of the originals.
        model = self.model
        out: dict[str, float] = {}
        for var in model.getVars(transformed=False):
            if var.name in self.target:
                value = float(self.target[var.name])
                out["t_" + var.name] = value  # SCIP's naming of transformed variables
                try:
                    out[model.getTransformedVar(var).name] = value
                except Exception:  # noqa: BLE001 - variable without a transformed counterpart
                    pass
        return out

    # ---- callbacks ---------------------------------------------------------
    def nodeselect(self):
        try:
            return {"selnode": self._select()}
        except BaseException as exc:  # noqa: BLE001
            self._fail(exc)
            return {"selnode": self._any_open_node()}

    def nodecomp(self, node1, node2):
        try:
            return self._compare(node1, node2)
        except BaseException as exc:  # noqa: BLE001
            self._fail(exc)
            return 0

    def _fail(self, exc: BaseException) -> None:
        # Any exception, Interrupted included (a SIGTERM handler that raises when SCIP calls back):
        # it cannot get out through SCIP, so it is kept, the solve stopped, and it is raised after.
        if self.error is None:
            self.error = exc
        try:
            self.model.interruptSolve()
        except BaseException:  # noqa: BLE001 - the first error is the one to report
            pass

    def _any_open_node(self):
        # After a failure SCIP still needs a valid answer until the interrupt is seen.
        try:
            leaves, children, siblings = self.model.getOpenNodes()
            nodes = children + siblings + leaves
            return nodes[0] if nodes else None
        except BaseException:  # noqa: BLE001
            return None

    def _compare(self, node1, node2) -> int:
        # Reads the cache only: every node was scored in nodeselect when it first appeared.
        self.n_comparisons += 1
        s1 = self.scores.get(node1.getNumber())
        s2 = self.scores.get(node2.getNumber())
        if s1 is None or s2 is None:
            self.n_cache_misses += 1
            return 0
        return -1 if s1 > s2 else (1 if s1 < s2 else 0)

    # ---- selection ---------------------------------------------------------
    def _select(self):
        model = self.model
        leaves, children, siblings = model.getOpenNodes()
        nodes = children + siblings + leaves
        if not nodes:
            return None
        self.n_selections += 1
        numbers = [n.getNumber() for n in nodes]
        new = [n for n, k in zip(nodes, numbers) if k not in self.scores]
        if new:
            self._add_nodes(new)
        good_idx = [i for i, k in enumerate(numbers) if self.good.get(k, False)]
        if self.collect and good_idx:
            good_set = set(good_idx)
            for i in good_idx:
                gi = self.row_of[numbers[i]]
                for j, k in enumerate(numbers):
                    if j not in good_set:
                        self.pairs.add((gi, self.row_of[k]))
        if self.mode == "oracle" or (self.mode == "mixed" and self.rng.random() < self.beta):
            self.n_oracle_choices += 1
            return nodes[self._oracle_choice(nodes, good_idx)]
        scores = [self.scores[k] for k in numbers]
        return nodes[int(np.argmax(scores))]

    @staticmethod
    def _oracle_choice(nodes, good_idx: list[int]) -> int:
        # The deepest good node (closest to the target), else best bound; ties: lower bound, number.
        if good_idx:
            return min(good_idx, key=lambda i: (-nodes[i].getDepth(), nodes[i].getLowerbound(), nodes[i].getNumber()))
        return min(range(len(nodes)), key=lambda i: (nodes[i].getLowerbound(), nodes[i].getEstimate(), nodes[i].getNumber()))

    def _add_nodes(self, new) -> None:
        numbers = [n.getNumber() for n in new]
        if self.ranknet is None and not self.collect:  # the bare oracle: nothing reads features (cheaper)
            feats = None
        else:
            feats = self._featurize(new)
        if self.ranknet is not None:
            scores = self.ranknet.score(feats)  # one forward pass for the batch
        else:  # oracle mode without a model: best bound order for nodecomp
            scores = -np.array([n.getLowerbound() for n in new], dtype=np.float64)
        for k, s in zip(numbers, scores):
            self.scores[k] = float(s)
        if self.target is not None:
            for n in new:
                self._is_good(n)
        if self.collect:
            self.rows.append(feats)
            for k in numbers:
                self.row_of[k] = self._n_rows
                self._n_rows += 1

    # ---- oracle --------------------------------------------------------------
    def _is_good(self, node) -> bool:
        # Walk up to the nearest labelled ancestor, then label the path downwards.
        path = []
        cur = node
        while cur is not None and cur.getNumber() not in self.good:
            path.append(cur)
            cur = cur.getParent()
        ok = True if cur is None else self.good[cur.getNumber()]
        for n in reversed(path):
            if ok:
                ok = self._branchings_agree(n)
            self.good[n.getNumber()] = ok
        return self.good[node.getNumber()]

    def _branchings_agree(self, node) -> bool:
        b = node.getParentBranchings()
        if b is None:  # the root
            return True
        for var, bound, btype in zip(*b):
            value = self._target_t.get(var.name)
            # Variables outside the target (e.g. auxiliary variables SCIP adds) cannot be judged.
            if value is not None and not bound_agrees(value, bound, btype):
                return False
        return True

    # ---- features --------------------------------------------------------------
    def _featurize(self, nodes) -> np.ndarray:
        """Feature rows (float32, shape (len(nodes), N_FEATURES + extra)) of freshly seen nodes."""
        model = self.model
        self.n_featurized += len(nodes)
        focus = model.getCurrentNode()
        focus_num = focus.getNumber() if focus is not None else -1
        lp_ok = focus is not None and model.getLPSolstat() == SCIP_LPSOLSTAT.OPTIMAL
        if focus is not None and focus.getDepth() == 0 and lp_ok:
            # The root was just solved: remember its bound and LP solution.
            self.root_bound = model.getLowerboundRoot()
            self.root_lp = {v.name: v.getLPSol() for v in model.getVars(transformed=True)}

        k = len(nodes)
        lb = np.empty(k)
        est = np.empty(k)
        ntype = np.empty(k, dtype=np.int64)
        depth = np.empty(k)
        bound = np.full(k, np.nan)
        lpval = np.full(k, np.nan)
        rootval = np.full(k, np.nan)
        pcost = np.zeros(k)
        for i, n in enumerate(nodes):
            lb[i] = n.getLowerbound()
            est[i] = n.getEstimate()
            ntype[i] = n.getType()
            depth[i] = n.getDepth()
            b = n.getParentBranchings()
            if b is None:
                continue
            var, bound[i], btype = b[0][0], b[1][0], b[2][0]
            parent = n.getParent()
            if lp_ok and parent is not None and parent.getNumber() == focus_num:
                lpval[i] = var.getLPSol()
            rootval[i] = self.root_lp.get(var.name, np.nan)
            direction = SCIP_BRANCHDIR.DOWNWARDS if btype == _BOUNDTYPE_UPPER else SCIP_BRANCHDIR.UPWARDS
            pcost[i] = model.getVarPseudocost(var, direction)

        inf = model.infinity()
        root = self.root_bound
        scale = max(abs(root), 1e-4) if root is not None and abs(root) < inf else 1.0
        glb, gub = model.getLowerbound(), model.getUpperbound()
        ub_inf = abs(gub) >= inf
        gap = model.getGap()
        gap_inf = ub_inf or not math.isfinite(gap) or gap >= inf
        self.max_depth = max(self.max_depth, int(depth.max()))

        def finite(a):
            return np.abs(a) < inf

        F = np.zeros((k, N_FEATURES), dtype=np.float64)
        F[:, 0] = np.where(finite(lb), lb / scale, 0.0)
        F[:, 1] = np.where(finite(est), est / scale, 0.0)
        if not ub_inf and abs(glb) < inf and gub - glb > 1e-9:
            F[:, 2] = np.where(finite(lb), (lb - glb) / (gub - glb), 0.0)
        F[:, 3] = ntype == SCIP_NODETYPE.CHILD
        F[:, 4] = ntype == SCIP_NODETYPE.SIBLING
        F[:, 5] = ntype == SCIP_NODETYPE.LEAF
        has_lp = np.isfinite(lpval)
        delta = np.where(has_lp, bound - np.where(has_lp, lpval, 0.0), 0.0)
        F[:, 6] = delta
        F[:, 7] = np.where(has_lp & np.isfinite(rootval), rootval - np.where(has_lp, lpval, 0.0), 0.0)
        F[:, 8] = pcost * np.abs(delta)
        F[:, 9] = depth / self.max_depth
        F[:, 10] = 0.0 if gap_inf else gap
        F[:, 11] = float(gap_inf)
        F[:, 12] = 0.0 if ub_inf else gub / scale
        F[:, 13] = float(ub_inf)
        if self.extra_features is not None:
            extra = np.asarray([np.asarray(self.extra_features(n), dtype=np.float64) for n in nodes])
            F = np.concatenate([F, extra.reshape(k, -1)], axis=1)
        return F.astype(np.float32)

    # ---- results ----------------------------------------------------------------
    def examples(self, pass_id: int = 0, instance: int = 0) -> PairExamples:
        """The collected pairs as float32 arrays."""
        n_feat = self.rows[0].shape[1] if self.rows else N_FEATURES
        if not self.pairs:
            return PairExamples.empty(n_feat)
        rows = np.concatenate(self.rows)
        idx = np.array(sorted(self.pairs), dtype=np.int64)
        n = len(idx)
        return PairExamples(
            rows[idx[:, 0]], rows[idx[:, 1]], np.full(n, pass_id, dtype=np.int64), np.full(n, instance, dtype=np.int64)
        )


@dataclass
class SolveResult:
    """Outcome of one budgeted solve (objective in the original sense; None without a solution)."""

    assignment: dict[str, float] | None
    objective: float | None
    nodes: int
    seconds: float
    status: str


def solve_with_selector(
    model: Model,
    selector: RankedNodesel | None = None,
    node_budget: int | None = None,
    seed: int = 0,
) -> SolveResult:
    """Solve `model` within `node_budget` nodes (SCIP limits/nodes; None = no limit).

    selector None = SCIP's default node selection (the baseline).  Silences SCIP, sets
    randomization/randomseedshift = seed, registers the selector above all built-in ones, and
    re-raises (with its original traceback) any exception caught inside its callbacks.
    A solve stopped by SIGINT or SIGTERM raises Interrupted: its truncated solution is never a result.
    """
    model.setParam("display/verblevel", 0)
    model.setParam("randomization/randomseedshift", int(seed))
    if node_budget is not None:
        model.setParam("limits/nodes", int(node_budget))
    if selector is not None:
        model.includeNodesel(selector, "ranked", "learned node ranking", STD_PRIORITY, MEMSAVE_PRIORITY)
    start = time.perf_counter()
    signum = optimize(model)
    seconds = time.perf_counter() - start
    if selector is not None and selector.error is not None:  # first: its interruptSolve is no signal
        exc = selector.error
        if not isinstance(exc, Interrupted):  # a stop, not a bug in a callback
            exc.add_note("(raised inside a RankedNodesel callback during SCIP's solve; the solve was interrupted)")
        raise exc
    if signum is not None:
        raise Interrupted(signum)
    assignment, objective = None, None
    if model.getNSols() > 0:
        sol = model.getBestSol()
        assignment = {v.name: model.getSolVal(sol, v) for v in model.getVars()}
        objective = model.getSolObjVal(sol)
    return SolveResult(assignment, objective, int(model.getNNodes()), seconds, str(model.getStatus()))


@dataclass
class DaggerResult:
    """What `dagger` returns: the last RankNet, all aggregated pairs, per-pass statistics, and
    every pass's RankNet (``models[-1] is ranknet``), the candidates of a caller's model selection."""

    ranknet: RankNet
    examples: PairExamples
    val_examples: PairExamples | None
    passes: list[dict] = field(default_factory=list)
    models: list = field(default_factory=list)


def _pairs(store, names, i: int, pass_id: int, solve: Callable[[], tuple[PairExamples, float | None]],
           **inputs) -> tuple[PairExamples, float | None]:
    """``solve()``'s pairs and objective, read from ``store`` (a ``pair_store.PairStore``) when the same
    solve was made before and written there when it is made now; no store, no names: just solved."""
    if store is None or names is None:
        return solve()
    path = store.path(names[i], pass_id=pass_id, index=i, **inputs)
    got = store.get(path, pass_id, i)
    if got is None:
        got = solve()
        store.put(path, *got)
    return got


def _fitted(store, ex: PairExamples, val: PairExamples | None, config) -> "RankNet":
    """A RankNet trained on ``ex`` (early stopping on ``val``'s pairs), read from ``store`` when the
    same pairs were trained on with the same settings before, kept there when trained now: the ranker
    a resumed call reads back is the one its later solves were keyed by, on any machine (pair_store)."""
    from .ranknet import RankNet

    vg, vo = (val.good, val.other) if val is not None else (None, None)
    path = store.fit_path(ex.good, ex.other, vg, vo, config) if store is not None else None
    ranknet = store.get_fit(path) if path is not None else None
    if ranknet is None:
        ranknet = RankNet(ex.good.shape[1], config)
        ranknet.fit(ex.good, ex.other, vg, vo)
        if path is not None:
            store.put_fit(path, ranknet)
    return ranknet


def _solve_into(store, path, solve) -> None:
    store.put(path, *solve())


def _prefill(store, names, jobs: int, tasks) -> None:
    """Make the solves of ``tasks`` ((index, pass id, solve, inputs) as :func:`_pairs` takes them) that
    ``store`` lacks, ``jobs`` processes at once (one single-threaded SCIP each), so that the caller's
    loop over them then reads each from the store. A solve depends on its inputs only, never on the
    others of its pass, so the pairs, the rankers trained on them and every later key are those of
    one process (``tests/test_pair_store.py``). Each process writes its own entries (whole or absent,
    as every store write); the store's hook (the run's metadata clock) runs here once, not in them."""
    if store is None or names is None or jobs <= 1:
        return
    todo = []
    for i, pass_id, solve, inputs in tasks:
        path = store.path(names[i], pass_id=pass_id, index=i, **inputs)
        if store.get(path, pass_id, i) is None:
            todo.append((path, solve))
    if len(todo) < 2:  # one solve is made by the caller's loop, in this process
        return
    from joblib import Parallel, delayed

    bare = type(store)(store.folder)  # no hook: the processes never write the run's metadata
    Parallel(n_jobs=min(jobs, len(todo)))(delayed(_solve_into)(bare, path, solve) for path, solve in todo)
    if store.after_put is not None:
        store.after_put()


def _features_id(extra_features) -> str | None:
    # a function or a callable object (the QCQP view's), named by its module and qualified name
    f = extra_features if extra_features is None or hasattr(extra_features, "__qualname__") else type(extra_features)
    return None if f is None else f"{f.__module__}.{f.__qualname__}"


def collect_oracle_pairs(builders, targets, node_budget, seed=0, extra_features=None, pass_id=0,
                         store=None, names=None, jobs: int = 1) -> PairExamples:
    """Oracle-mode pairs of every instance (used for validation instances); ``store`` and ``names``
    (the instances' names) keep each solve's pairs, and ``jobs`` makes them at once, as in :func:`dagger`."""
    tasks = []
    for i, (build, target) in enumerate(zip(builders, targets)):
        def solve(build=build, target=target, i=i):
            sel = RankedNodesel("oracle", target=target, seed=seed, extra_features=extra_features)
            res = solve_with_selector(build(), sel, node_budget, seed)
            return sel.examples(pass_id, i), res.objective

        tasks.append((i, pass_id, solve, dict(mode="validation oracle", target=target, seed=seed,
                                              node_budget=node_budget, features=_features_id(extra_features))))
    _prefill(store, names, jobs, tasks)
    return PairExamples.concat([_pairs(store, names, i, pid, solve, **inputs)[0] for i, pid, solve, inputs in tasks])


def dagger(
    instances: Sequence[Callable[[], Model]],
    targets: Sequence[dict[str, float]],
    node_budget: int,
    passes: int = 3,
    beta: float = 0.3,
    examples: PairExamples | None = None,
    val_instances: Sequence[Callable[[], Model]] | None = None,
    val_targets: Sequence[dict[str, float]] | None = None,
    config: RankNetConfig | None = None,
    seed: int = 0,
    extra_features: Callable[[object], Sequence[float]] | None = None,
    val_examples: PairExamples | None = None,
    store=None,
    names: Sequence[str] | None = None,
    val_names: Sequence[str] | None = None,
    jobs: int = 1,
) -> DaggerResult | None:
    """DAgger for node selection (None when no pass collected a training pair: every solve
    ended at the root, as on tiny instances, so there is nothing to rank).

    instances: builders returning a fresh pyscipopt Model each call; targets: their target
    assignments.  Pass 1 runs the oracle, later passes `mixed` (oracle with probability beta)
    with the current RankNet; pairs are aggregated over passes (and onto `examples` from
    earlier calls, whose pass ids are kept; new ids continue after them), and a RankNet is
    retrained from scratch on all pairs after each pass.  Early stopping uses the oracle pairs
    of the validation instances when given, else a split of the training pairs.
    Deterministic from `seed` (SCIP seed shift, mixing draws, and config.seed unless given).
    `val_examples`: the validation pairs of an earlier call (the oracle's pairs do not change, so a
    caller that trains every round collects them once instead of re-solving the validation set).
    `store` (a ``pair_store.PairStore``) with `names` and `val_names` (the instances' names) keeps
    every solve's pairs and every pass's ranker, so a call killed part-way and made again solves and
    trains only what it had not; with a store, ``jobs`` > 1 makes a pass's solves (they are
    independent) that many at once (:func:`_prefill`).
    """
    if len(instances) != len(targets):
        raise ValueError(f"{len(instances)} instances but {len(targets)} targets")
    if passes < 1:
        raise ValueError(f"passes must be >= 1, got {passes}")
    from .ranknet import RankNetConfig

    config = config or RankNetConfig(seed=seed)
    val = val_examples
    if val is None and val_instances:
        if val_targets is None or len(val_targets) != len(val_instances):
            raise ValueError("val_instances need one target each")
        val = collect_oracle_pairs(val_instances, val_targets, node_budget, seed, extra_features, store=store,
                                   names=val_names, jobs=jobs)
    first_pass = int(examples.pass_id.max()) + 1 if examples is not None and len(examples) else 0
    parts = [examples] if examples is not None else []
    ranknet, stats, models = None, [], []
    for p in range(passes):
        pid = first_pass + p
        mode = "oracle" if p == 0 else "mixed"
        new_parts, objectives, tasks = [], [], []
        scorer = ranknet if mode == "mixed" else None
        for i, (build, target) in enumerate(zip(instances, targets)):
            sel_seed = seed * 100_003 + pid * 1009 + i

            def solve(build=build, target=target, sel_seed=sel_seed, i=i, pid=pid, mode=mode, scorer=scorer):
                sel = RankedNodesel(mode, ranknet=scorer, target=target, beta=beta,
                                    seed=sel_seed, extra_features=extra_features)
                res = solve_with_selector(build(), sel, node_budget, seed)
                return sel.examples(pid, i), res.objective

            tasks.append((i, pid, solve, dict(mode=mode, target=target, beta=beta, selector_seed=sel_seed, seed=seed,
                                              node_budget=node_budget, features=_features_id(extra_features),
                                              model=scorer.digest() if scorer is not None else None)))
        _prefill(store, names, jobs, tasks)
        for i, pid_, solve, inputs in tasks:
            ex, objective = _pairs(store, names, i, pid_, solve, **inputs)
            new_parts.append(ex)
            objectives.append(objective)
        parts.extend(new_parts)
        all_ex = PairExamples.concat(parts)
        if len(all_ex) == 0:  # only possible in the first pass: the pairs only grow
            return None
        ranknet = _fitted(store, all_ex, val if val is not None and len(val) else None, config)
        hist = ranknet.history
        stats.append(
            {
                "pass": pid,
                "mode": mode,
                "new_pairs": int(sum(len(e) for e in new_parts)),
                "total_pairs": len(all_ex),
                "objectives": objectives,
                "best_epoch": hist.best_epoch,
                "val_pair_accuracy": ranknet.pair_accuracy(val.good, val.other) if val is not None and len(val) else None,
            }
        )
        models.append(ranknet)
    return DaggerResult(ranknet, all_ex, val, stats, models)
