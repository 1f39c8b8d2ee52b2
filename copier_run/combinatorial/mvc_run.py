"""Minimum vertex cover co-training (Algorithm 2 with a graph view and an ILP view): the MVC family.

The run itself (rounds, records, resume) is :mod:`experiment`; this module says what MVC's
instances (Erdos-Renyi graphs of ``env.scale``), labels (SCIP's best cover within
``env.label_time_limit``; a test graph's best-known objective within ``env.best_time_limit``, each
with the gap SCIP proved), views (``graph``: S2V-DQN, ``ilp``: learned node selection), baselines
(``scip``, ``approx``, ``gurobi``) and anchors (``oracle``: SCIP with the oracle node selector aimed at
the test graph's label, the best node selection can do at the same node budget; ``greedy``: greedy
max-degree, the simplest method that does the graph view's job; ``greedy_pruned``: the same, then
its redundant vertices removed) and solution files (``{"graph", "method", "cover",
"objective"}``, every cover checked by ``mvc.check_cover``) are.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import networkx as nx

from copier_run.combinatorial import instances as instlib
from copier_run.combinatorial import mvc
from copier_run.combinatorial.cotrain import Result
from copier_run.combinatorial.experiment import CombPlan, check_common, check_ranknet
from copier_run.combinatorial.mvc_views import Graph, GraphView, IlpView, checked, gurobi, scip_default, two_approx
from copier_run.errors import ConfigError

COLUMNS = ["round", "split", "graph", "method", "objective", "nodes", "seconds", "gap"]
#: what each run method trains, and how its views are taught
METHODS = {
    "copier": (("graph", "ilp"), "cotrain"),
    "single": (("graph", "ilp"), "none"),
    "retrospective": (("ilp",), "self"),
    "scip": ((), "none"),
    "approx": ((), "none"),
    "gurobi": ((), "none"),
    "oracle": ((), "none"),
    "greedy": ((), "none"),
    "greedy_pruned": ((), "none"),
    "labels": ((), "labels"),  # the graphs and their labels only (experiment.label_all)
}


def make_mvc_plan(cfg) -> CombPlan:
    env = cfg.env
    method = cfg.method.value
    if method not in METHODS:
        raise ConfigError("method", method, f"does not apply to env=mvc; choose one of {', '.join(METHODS)}")
    if env.scale not in mvc.SCALES:
        raise ConfigError("env.scale", env.scale, f"choose one of {', '.join(mvc.SCALES)}")
    if not 1 <= env.node_budget <= 10**7:
        raise ConfigError("env.node_budget", env.node_budget, "must lie in [1, 10000000]")
    check_common(cfg, "graph")
    if env.edge_p != mvc.EDGE_PROB:  # the generator draws at the paper's p; another value would be ignored
        raise ConfigError("env.edge_p", env.edge_p, f"the graphs are drawn at p = {mvc.EDGE_PROB} (the paper's); "
                                                    "no other edge probability is implemented")
    gl, il = cfg.graph_learner, cfg.ilp_learner
    if gl is None or il is None:
        raise ConfigError("graph_learner" if gl is None else "ilp_learner", None, "env=mvc needs both learners")
    for key, lo, hi in S2V_INT_RANGES:
        if not lo <= gl[key] <= hi:
            raise ConfigError(f"graph_learner.{key}", gl[key], f"must lie in [{lo}, {hi}]")
    for key, lo, hi in S2V_FLOAT_RANGES:
        rate = key in ("learning_rate", "bc_lr")  # a step size must be > 0
        if not (math.isfinite(gl[key]) and lo <= gl[key] <= hi) or (rate and gl[key] == 0):
            raise ConfigError(f"graph_learner.{key}", gl[key], f"must lie in {'(' if rate else '['}{lo:g}, {hi:g}]")
    if gl.msg_scale not in S2V_MSG_SCALES:
        raise ConfigError("graph_learner.msg_scale", gl.msg_scale, f"choose one of {', '.join(S2V_MSG_SCALES)}")
    check_ranknet("ilp_learner", il)
    stem = Path(cfg.results_dir) / "mvc" / env.scale / method / f"seed_{cfg.seed}"
    data = Path(env.data_dir) / env.scale / f"instances_{env.instance_seed}"
    check_cache(env, data)
    return CombPlan(cfg, stem, data, MVC)


#: graph_learner (S2V-DQN) integers: (key, lo, hi); beyond these a value is a typo
S2V_INT_RANGES = (("embed_dim", 1, 4096), ("rounds", 1, 50), ("reg_hidden", 1, 4096), ("batch_size", 1, 10**6),
                  ("demo_batch_size", 0, 10**6), ("n_step", 1, 1000), ("target_every", 1, 10**9),
                  ("eps_steps", 1, 10**9), ("buffer_size", 1, 10**9), ("warmup_episodes", 0, 10**7),
                  ("play_every", 1, 10**9), ("play_episodes", 0, 10**6), ("select_every", 0, 10**9),
                  ("steps_per_round", 0, 10**9), ("bc_steps", 0, 10**6), ("round_bc_steps", 0, 10**6))
#: graph_learner floats: epsilon is a probability; the learning rate must be > 0 (checked beside)
S2V_FLOAT_RANGES = (("eps_start", 0.0, 1.0), ("eps_end", 0.0, 1.0), ("learning_rate", 0.0, 1.0),
                    ("margin", 0.0, 1e6), ("demo_c", 0.0, 1e6), ("demo_decay", 0.0, 1e6), ("bc_lr", 0.0, 1.0),
                    ("grad_clip", 0.0, 1e9))
#: graph_learner.msg_scale's choices (s2v.prepare)
S2V_MSG_SCALES = ("mean_degree", "unit")


# ------------------------------------------------------------------------ the graph and label cache


def split_sizes(env) -> instlib.SplitSizes:
    return instlib.SplitSizes(env.sizes.labelled, env.sizes.unlabelled, env.sizes.validation, env.sizes.test)


def read_graph(env, split: str, index: int, path: Path) -> Graph:
    """Graph `index` of `split`, its file checked against the vertex count its seed draws;
    a damaged file is a DamagedError naming it (deleted, it is generated again)."""
    lo, hi = mvc.SCALES[env.scale]
    n = mvc.graph_order(instlib.instance_seed(env.instance_seed, split, index), lo, hi)
    try:
        G = mvc.read_graph(path, n)
        if G.number_of_edges() == 0:  # P(G(n >= 20, 0.15) has no edge) < 1e-13: the file lost them
            raise ValueError(f"{path}: is empty (no edge; the graph was drawn with {n} vertices)")
    except ValueError as exc:
        raise instlib.damaged(exc) from None
    return Graph(path.name.removesuffix(mvc.SUFFIX), path, G)


def check_label(path: Path, g: Graph) -> None:
    """A label beside its graph: JSON, for this graph, a cover that checks, its objective the cover's size."""
    try:
        mvc.read_label(path, g.G)
    except (ValueError, TypeError, KeyError) as exc:
        why = str(exc)  # check_cover's faults name the graph, the others the file
        raise instlib.damaged(why if why.startswith(str(path)) else f"{path}: {why}", "labelled again") from None


#: caches already checked in this process, by their files' stamps (the CLI plans each job twice)
_CHECKED: set = set()


def check_cache(env, data: Path) -> None:
    """The graph and label cache under `data`, as far as it exists, read and checked before a run
    writes anything: a damaged file is one line naming it (exit 1), never a traceback mid-run."""
    with instlib.as_run_errors(env.data_dir):
        cached = instlib.cached_instances(data, split_sizes(env), mvc.SUFFIX, env.instance_seed,
                                          mvc.instance_tag(env.scale))
    files = [(split, i, p) for split, found in cached.items() for i, p in found]
    key = (env.scale, env.instance_seed, instlib.stamp([q for _, _, p in files for q in (p, mvc.label_path(p))]))
    if key in _CHECKED:
        return
    for split, i, p in files:
        g = read_graph(env, split, i, p)
        if mvc.label_path(p).exists():
            check_label(mvc.label_path(p), g)
    _CHECKED.add(key)


# ------------------------------------------------------------------------------------------ anchors


def greedy_max_degree(G: nx.Graph) -> list[int]:
    """Greedy max-degree: take the vertex with the most uncovered edges (ties: the smallest
    vertex) until every edge is covered; the vertices in the order taken. Written here on purpose,
    apart from the graph view's code, so the anchor cannot share its faults."""
    left = {v: set(G.adj[v]) for v in G.nodes()}  # each vertex's uncovered edges, by their other end
    order = []
    while True:
        v = max(left, key=lambda u: (len(left[u]), -u), default=None)
        if v is None or not left[v]:
            return order
        order.append(v)
        for u in left.pop(v):
            left[u].discard(v)


def prune_redundant(G: nx.Graph, order: list[int]) -> list[int]:
    """The classic post-step: drop each vertex of a cover whose neighbours are all in the cover
    (then it covers no edge alone), latest taken first (a late greedy pick covered the fewest
    new edges). Off in every learned view; only ``method=greedy_pruned`` uses it."""
    cover = set(order)
    for v in reversed(order):
        if all(u in cover for u in G.adj[v]):
            cover.discard(v)
    return [v for v in order if v in cover]


def oracle(g: Graph, node_budget: int, seed: int) -> Result:
    """SCIP with the oracle node selector aimed at the graph's label (for a test graph the
    best-known cover, ``env.best_time_limit``), at the learned views' node budget, model and seed."""
    from copier_run.combinatorial.bnb_view import oracle_solve

    label = mvc.read_label(mvc.label_path(g.path), g.G)  # re-checked against the graph
    res = oracle_solve(mvc.build_ilp(g.G, seed)[0], mvc.cover_to_assignment(g.G, label["cover"]), node_budget, seed)
    cover = mvc.assignment_to_cover(res.assignment) if res.assignment is not None else None
    return checked(g, "oracle", cover, res.nodes, res.seconds)


# --------------------------------------------------------------------------------------- the family


def pruned_greedy(G: nx.Graph) -> list[int]:
    """Greedy max-degree, then its redundant vertices removed: the anchor a label must not lose to."""
    return prune_redundant(G, greedy_max_degree(G))


#: env.label_start -> how a label is made (mvc.label_graphs): SCIP from nothing, from the pruned
#: greedy cover, or from nothing and then the better of its cover and the pruned greedy one
LABEL_RULES = {"none": mvc.LabelRule(), "pruned_greedy": mvc.LabelRule("pruned_greedy", start=pruned_greedy),
               "best_of": mvc.LabelRule("best_of", floor=pruned_greedy)}


def labels(graphs: list[Graph], time_limit: float, seed: int, jobs: int = 1,
           start: str = "none") -> list[tuple[Graph, list[int], dict]]:
    """(graph, cover, label) per graph: the label within the limit made by ``start`` (a LABEL_RULES
    name), cached beside the graph.

    Missing labels are solved in ``jobs`` processes at once (one single-threaded SCIP each); every
    graph has its own label file, so the processes never write the same file.
    """
    rule = LABEL_RULES[start]
    missing = [g.path for g in graphs if not mvc.label_is_current(mvc.label_path(g.path), time_limit, start)]
    if jobs > 1 and len(missing) > 1:
        from joblib import Parallel, delayed

        Parallel(n_jobs=jobs)(delayed(mvc.label_graphs)([p], time_limit, seed, rule) for p in missing)
    mvc.label_graphs([g.path for g in graphs], time_limit, seed, rule)  # re-checks every label, solves none left
    out = []
    for g in graphs:
        lab = mvc.read_label(mvc.label_path(g.path), g.G)
        out.append((g, lab["cover"], lab))
    return out


class MvcProblem:
    family = "mvc"
    columns = COLUMNS
    methods = METHODS

    def instances(self, plan: CombPlan) -> dict[str, list[Graph]]:
        env = plan.cfg.env
        with instlib.as_run_errors(env.data_dir):  # the plan checked the cache; as it says, if it changed since
            paths = mvc.make_mvc_instances(plan.data, env.scale, env.instance_seed, split_sizes(env))
        return {split: [read_graph(env, split, i, p) for i, p in enumerate(ps)] for split, ps in paths.items()}

    def labels(self, plan: CombPlan, split: str, graphs: list[Graph]) -> list[tuple[Graph, Result]]:
        env = plan.cfg.env
        limit = env.best_time_limit if split == "test" else env.label_time_limit
        return [(g, Result(g.name, "label", float(lab["objective"]), lab["cover"]))
                for g, _, lab in labels(graphs, limit, 0, env.label_jobs, env.label_start.value)]

    def view(self, plan: CombPlan, name: str):
        cfg = plan.cfg
        if name == "graph":
            gl = cfg.graph_learner
            return GraphView(gl, cfg.seed, gl.steps_per_round, gl.bc_steps, gl.round_bc_steps)
        return IlpView(cfg.ilp_learner, cfg.seed, cfg.env.node_budget)

    def baseline(self, plan: CombPlan, g: Graph) -> Result:
        cfg = plan.cfg
        method = cfg.method.value
        if method == "scip":
            return scip_default(g, cfg.env.node_budget, cfg.seed)
        if method == "approx":
            return two_approx(g)
        if method == "oracle":
            return oracle(g, cfg.env.node_budget, cfg.seed)
        if method in ("greedy", "greedy_pruned"):
            tick = time.perf_counter()
            cover = greedy_max_degree(g.G)
            if method == "greedy_pruned":
                cover = prune_redundant(g.G, cover)
            return checked(g, method, set(cover), 0, time.perf_counter() - tick)
        return gurobi(g, cfg.env.node_budget, cfg.seed)

    def write_solution(self, plan: CombPlan, path: Path, g: Graph, r: Result) -> None:
        if r.feasible:  # an MVC solve without a cover is solved again on resume
            mvc.write_solution(path, g.name, r.method, g.G, r.solution, extra={"nodes": r.nodes, "seconds": r.seconds})

    def read_solution(self, plan: CombPlan, path: Path, g: Graph, method: str) -> Result:
        d = mvc.read_solution(path, g.G)  # InvalidSolution is a ValueError: the run refuses the file
        return Result(g.name, method, float(d["objective"]), d["cover"], d.get("nodes", 0), d.get("seconds", 0.0))

    def row(self, r: Result, rnd: int, split: str, best: dict[str, float]) -> dict:
        b = best.get(r.instance)
        gap = (r.objective - b) / b if r.feasible and b else float("nan")
        return {"round": rnd, "split": split, "graph": r.instance, "method": r.method,
                "objective": r.objective if r.feasible else float("nan"), "nodes": r.nodes,
                "seconds": round(r.seconds, 4), "gap": gap}


MVC = MvcProblem()
