"""Minimum vertex cover data: graphs, the ILP, solutions and their checks, solver baselines.

Graphs follow the original code (joint-pyscripts/data-generator/mvc/probgen.py):
Erdos-Renyi G(n, 0.15) with n drawn uniformly from the scale's [lo, hi], both ends
inclusive. Each instance draws n and then networkx's seed from its own integer seed
(`instances.instance_seed`), so a graph is a function of (set seed, split, index) only.

Files: ``<name>.edgelist`` written by ``nx.write_edgelist(G, path, data=False)`` and read by
``nx.read_edgelist(path, nodetype=int)``. The edgelist format drops isolated vertices (at
p=0.15 and n>=100 they are rare: the expected number is n*0.85^(n-1), 1e-5 at n=100). That is harmless
for vertex cover -- an isolated vertex is never in a minimum cover, and no edge needs it --
so every function here takes the graph as read back (`read_graph`) and the two views see
the same vertex set. Beside each graph may be ``<name>.label.json`` (`label_graphs`).

Every solution counted anywhere passes through `check_cover`, a plain loop over the edges
that does not depend on any solver.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import networkx as nx
import numpy as np
from pyscipopt import Model, quicksum

from copier_run.interrupt import Interrupted

from .instances import SplitSizes, atomic_write_text, make_instance_set
from .solving import optimize

# Vertex-count ranges per scale, [lo, hi] inclusive (the paper's four scales).
#: the paper's four scales, and a small one for experiment=mvc_smoke (not a scale of the paper)
SCALES = {"20-40": (20, 40), "100-200": (100, 200), "200-300": (200, 300), "300-400": (300, 400), "400-500": (400, 500)}
EDGE_PROB = 0.15
# The paper, Section 6.2: 150 graphs per scale; 75 training = 15 labelled + 60 unlabelled,
# 30 validation, 45 test.
PAPER_SIZES = SplitSizes(labelled=15, unlabelled=60, validation=30, test=45)
SUFFIX = ".edgelist"
LABEL_SUFFIX = ".label.json"


class InvalidSolution(ValueError):
    """A claimed vertex cover that is not one: names the graph and the first fault."""


# ---------------------------------------------------------------- graphs and files


def _draws(rng_seed: int, lo: int, hi: int) -> tuple[int, int]:
    """(n, networkx's seed) of the graph of `rng_seed`, in the order make_graph draws them."""
    rng = np.random.default_rng(rng_seed)
    n = int(rng.integers(lo, hi + 1))
    return n, int(rng.integers(2**63))


def make_graph(rng_seed: int, lo: int, hi: int, p: float = EDGE_PROB) -> nx.Graph:
    """G(n, p) with n uniform in [lo, hi] (inclusive); n and the graph's seed come from rng_seed."""
    n, nx_seed = _draws(rng_seed, lo, hi)
    return nx.erdos_renyi_graph(n, p, seed=nx_seed)


def graph_order(rng_seed: int, lo: int, hi: int) -> int:
    """The number of vertices make_graph draws for `rng_seed`: a graph file's vertices are below it."""
    return _draws(rng_seed, lo, hi)[0]


def write_graph(G: nx.Graph, path: str | os.PathLike) -> None:
    """Write G's edges (integer vertices) as an edgelist; isolated vertices are not kept."""
    nx.write_edgelist(G, path, data=False)


#: one line of what write_graph writes: two vertex numbers (9 digits at most: they fit any integer type)
_EDGE = r"[ \t]*\d{1,9}[ \t]+\d{1,9}[ \t]*"
#: a whole file of them, checked in C; the loop that names a bad line runs only on a damaged file
_EDGELIST = re.compile(rf"(?:{_EDGE}\n)*(?:{_EDGE})?")


def read_graph(path: str | os.PathLike, n: int | None = None) -> nx.Graph:
    """Read an edgelist written by `write_graph`; G.graph['name'] is the file name without suffix.

    Every line must be two vertex numbers of two different vertices, below `n` when it is given
    (the count the graph was drawn with: `graph_order`); otherwise ValueError naming the file and
    the line. The graph is built as ``nx.read_edgelist(path, nodetype=int)`` builds it (edges in
    file order), so its vertex order is the one the views have always seen.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"{path}: is not an edgelist (not text)") from None
    if not _EDGELIST.fullmatch(text):
        k, line = next((k, ln) for k, ln in enumerate(text.split("\n"), 1) if not re.fullmatch(_EDGE, ln))
        raise ValueError(f"{path}: line {k} is not two vertex numbers: {line[:60]!r}")
    edges = np.array(text.split(), dtype=np.int64).reshape(-1, 2)  # row k is line k + 1
    loops = np.flatnonzero(edges[:, 0] == edges[:, 1])
    if loops.size:
        k = int(loops[0])
        raise ValueError(f"{path}: line {k + 1} joins vertex {edges[k, 0]} to itself")
    if n is not None and edges.size and edges.max() >= n:
        k = int(np.flatnonzero((edges >= n).any(axis=1))[0])
        raise ValueError(f"{path}: line {k + 1} ({edges[k, 0]} {edges[k, 1]}) names a vertex the graph does not "
                         f"have (it was drawn with {n} vertices, 0 to {n - 1})")
    G = nx.Graph()
    G.add_edges_from(map(tuple, edges.tolist()))
    G.graph["name"] = _graph_name(path)
    return G


def _graph_name(path: Path) -> str:
    name = path.name
    return name[: -len(SUFFIX)] if name.endswith(SUFFIX) else path.stem


def make_mvc_instances(root: str | os.PathLike, scale: str, seed: int,
                       sizes: SplitSizes = PAPER_SIZES) -> dict[str, list[Path]]:
    """The MVC instance set of `scale` (a SCALES key) under `root`: {split: [.edgelist paths]}.
    Cached as described in `instances.make_instance_set`."""
    if scale not in SCALES:
        raise ValueError(f"scale={scale!r}: must be one of {', '.join(SCALES)}")
    lo, hi = SCALES[scale]
    return make_instance_set(root, sizes, lambda s: make_graph(s, lo, hi), write_graph, SUFFIX, seed,
                             tag=instance_tag(scale))


def instance_tag(scale: str) -> str:
    """The generator of a scale's graphs, as the instance set's manifest records it."""
    # networkx's version is not in the tag: files once written are the instances, and an
    # upgrade should not orphan their labels (only a regenerated missing file could differ).
    lo, hi = SCALES[scale]
    return f"mvc erdos_renyi p={EDGE_PROB} n=[{lo},{hi}]"


# ---------------------------------------------------------------- checking


def _name(G: nx.Graph) -> str:
    return G.graph.get("name") or "<unnamed graph>"


def check_cover(G: nx.Graph, cover: Iterable[int]) -> frozenset:
    """Raise InvalidSolution unless `cover` is a vertex cover of G; return it as a frozenset.

    Faults reported: not a collection, a vertex that is not in G (or a bool), a vertex listed
    twice, an edge with neither endpoint in the cover (the first in G.edges() order).
    """
    if cover is None or isinstance(cover, (str, bytes)) or not isinstance(cover, Iterable):
        raise InvalidSolution(f"graph {_name(G)}: cover {cover!r} is not a collection of vertices")
    chosen = set()
    for v in cover:
        if isinstance(v, bool) or not G.has_node(v):
            raise InvalidSolution(f"graph {_name(G)}: vertex {v!r} is not in the graph")
        if v in chosen:
            raise InvalidSolution(f"graph {_name(G)}: vertex {v!r} listed twice")
        chosen.add(v)
    for u, v in G.edges():
        if u not in chosen and v not in chosen:
            raise InvalidSolution(f"graph {_name(G)}: edge ({u}, {v}) is not covered")
    return frozenset(chosen)


# ---------------------------------------------------------------- the ILP view


def var_name(v: int) -> str:
    return f"x_{v}"


def build_ilp(G: nx.Graph, seed: int = 0) -> tuple[Model, dict[int, object]]:
    """min sum_v x_v s.t. x_u + x_v >= 1 for every edge (u, v), x binary named ``x_<v>``.

    Returns (model, {vertex: variable}). Silent (display/verblevel 0), single-threaded LP,
    `seed` sets randomization/randomseedshift. Variables are added in sorted vertex order so
    the model does not depend on the order the edgelist was read in.
    """
    m = Model(f"mvc_{_name(G)}")
    m.setParam("display/verblevel", 0)
    m.setParam("lp/threads", 1)
    m.setParam("parallel/maxnthreads", 1)
    m.setParam("randomization/randomseedshift", int(seed))
    x = {v: m.addVar(name=var_name(v), vtype="B", obj=1.0) for v in sorted(G.nodes())}
    for u, v in sorted((min(e), max(e)) for e in G.edges()):
        m.addCons(x[u] + x[v] >= 1, name=f"e_{u}_{v}")
    m.setObjective(quicksum(x.values()), "minimize")
    return m, x


def cover_to_assignment(G: nx.Graph, cover: Iterable[int]) -> dict[str, float]:
    """The ILP assignment of a (checked) cover: {``x_<v>``: 1.0 if v in cover else 0.0} over G's vertices."""
    chosen = check_cover(G, cover)
    return {var_name(v): 1.0 if v in chosen else 0.0 for v in G.nodes()}


def assignment_to_cover(assignment: dict[str, float]) -> set[int]:
    """The vertices whose variable ``x_<v>`` is > 0.5 (not checked: pass it to check_cover)."""
    cover = set()
    for name, value in assignment.items():
        if not name.startswith("x_"):
            raise ValueError(f"variable {name!r} is not an MVC vertex variable x_<v>")
        if value > 0.5:
            cover.add(int(name[2:]))
    return cover


# ---------------------------------------------------------------- baselines


def two_approx(G: nx.Graph) -> frozenset:
    """Both endpoints of a greedy maximal matching (edges in sorted order): a cover of size at
    most 2 * optimum, since any cover holds one endpoint of each matched edge."""
    chosen: set[int] = set()
    for u, v in sorted((min(e), max(e)) for e in G.edges()):
        if u not in chosen and v not in chosen:
            chosen.update((u, v))
    return check_cover(G, chosen)


@dataclass(frozen=True)
class Solution:
    """One solver run: cover None (and objective None) when no feasible solution was found."""

    cover: frozenset | None
    objective: int | None
    nodes: int
    seconds: float
    gap: float  # SCIP's proved relative gap; inf without a solution; 0 when proved optimal
    status: str  # SCIP's status: optimal, nodelimit, timelimit, ...
    bound: float = -math.inf  # SCIP's dual bound: no cover has fewer vertices


def solve_scip(G: nx.Graph, node_limit: int | None = None, time_limit: float | None = None,
               seed: int = 0, start: Iterable[int] | None = None) -> Solution:
    """Solve the ILP with SCIP's default settings (default node selection) under an optional
    node budget (limits/nodes) and time limit (limits/time, seconds), from an optional starting
    cover (``start``: SCIP's first incumbent, so the result is never larger). Raises Interrupted
    when SIGINT or SIGTERM stopped the solve."""
    m, x = build_ilp(G, seed=seed)
    if start is not None:
        chosen = set(check_cover(G, start))  # a start that is no cover would be refused by SCIP unseen
        sol = m.createSol()
        for v, var in x.items():
            m.setSolVal(sol, var, 1.0 if v in chosen else 0.0)
        if not m.addSol(sol, free=True):
            raise RuntimeError(f"graph {_name(G)}: SCIP refused the starting cover of {len(chosen)} vertices")
    if node_limit is not None:
        if isinstance(node_limit, bool) or not isinstance(node_limit, int) or node_limit < 1:
            raise ValueError(f"node_limit={node_limit!r}: must be a positive integer")
        m.setParam("limits/nodes", node_limit)
    if time_limit is not None:
        if (isinstance(time_limit, bool) or not isinstance(time_limit, (int, float))
                or not math.isfinite(time_limit) or time_limit <= 0):
            raise ValueError(f"time_limit={time_limit!r}: must be a positive number of seconds")
        m.setParam("limits/time", float(time_limit))
        # CPU seconds, not wall seconds: a label then depends less on what else the machine runs
        m.setParam("timing/clocktype", 1)
    signum = optimize(m)
    if signum is not None:  # stopped by SIGINT/SIGTERM: a truncated cover is never a label or a result
        raise Interrupted(signum)
    status, nodes, seconds, bound = m.getStatus(), m.getNNodes(), m.getSolvingTime(), float(m.getDualbound())
    bound = -math.inf if m.isInfinity(-bound) else bound  # SCIP's -1e20: no bound yet
    if m.getNSols() == 0:
        return Solution(None, None, nodes, seconds, math.inf, status, bound)
    sol = m.getBestSol()
    cover = check_cover(G, {v for v, var in x.items() if m.getSolVal(sol, var) > 0.5})
    return Solution(cover, len(cover), nodes, seconds, float(m.getGap()), status, bound)


# ---------------------------------------------------------------- labels and solution files


def label_path(graph_path: str | os.PathLike) -> Path:
    """``<dir>/<name>.label.json`` beside ``<dir>/<name>.edgelist``."""
    graph_path = Path(graph_path)
    return graph_path.with_name(_graph_name(graph_path) + LABEL_SUFFIX)


@dataclass(frozen=True)
class LabelRule:
    """How a label is made. ``name`` is recorded in the label (its "start"); ``start`` gives a cover
    SCIP starts from (its first incumbent, so the label is never larger), ``floor`` a cover that
    replaces SCIP's when it is smaller (SCIP searches unsteered; the label is the better of the two).
    Both are functions of the graph, module-level so that labelling processes can pickle them."""

    name: str = "none"
    start: Callable[[nx.Graph], list[int]] | None = None
    floor: Callable[[nx.Graph], list[int]] | None = None


def proved_gap(objective: int, bound: float) -> float | None:
    """SCIP's relative gap |primal - dual| / min(|primal|, |dual|) of a cover against a dual bound;
    None (unbounded) when the bound is not positive."""
    return (objective - bound) / min(objective, bound) if bound > 0 else None


def _label_record(G: nx.Graph, time_limit: float, seed: int, rule: LabelRule) -> dict:
    s = solve_scip(G, time_limit=time_limit, seed=seed, start=rule.start(G) if rule.start else None)
    if s.cover is None:
        raise RuntimeError(f"graph {_name(G)}: SCIP found no cover within {time_limit} s")
    cover, source = s.cover, "scip"
    if rule.floor is not None:
        other = check_cover(G, rule.floor(G))
        if len(other) < len(cover):
            cover, source = other, rule.floor.__name__
    # SCIP's own gap for its cover; for the floor's, the same measure against SCIP's dual bound
    gap = (s.gap if math.isfinite(s.gap) else None) if source == "scip" else proved_gap(len(cover), s.bound)
    return {"graph": _name(G), "cover": sorted(cover), "objective": len(cover), "gap": gap, "seconds": s.seconds,
            "status": s.status, "nodes": s.nodes, "time_limit": time_limit,
            **({"start": rule.name} if rule.name != "none" else {}),
            **({"source": source, "bound": s.bound if math.isfinite(s.bound) else None} if rule.floor is not None else {})}


def label_graphs(paths: Sequence[str | os.PathLike], time_limit: float, seed: int = 0,
                 rule: LabelRule = LabelRule()) -> list[Path]:
    """Label each graph with SCIP's best cover within `time_limit` seconds, made by `rule`; return
    the label paths.

    Writes ``<name>.label.json`` = {graph, cover (sorted), objective, gap, seconds, status, nodes,
    time_limit, start (the rule's name, absent for "none"), and with a floor: source (whose cover,
    "scip" or the floor's name) and bound (SCIP's dual bound)} atomically. A graph whose label
    exists is skipped after re-checking that label (`read_label`), so a killed labelling resumes
    where it stopped; a label made with another time limit or rule is solved again (a label is a
    function of its graph, limit and rule). Used for the labelled split (the paper's expert: Gurobi,
    1 h) and for the test set's best-known objectives with a longer limit. Raises RuntimeError if
    SCIP finds no cover in time.
    """
    out = []
    for gp in map(Path, paths):
        lp = label_path(gp)
        G = read_graph(gp)
        if label_is_current(lp, time_limit, rule.name):
            read_label(lp, G)
        else:
            atomic_write_text(lp, json.dumps(_label_record(G, time_limit, seed, rule)) + "\n")
        out.append(lp)
    return out


def _checked_record(path: Path, record: dict, G: nx.Graph) -> dict:
    """Shared checks of a label or solution file: its graph, its cover, its objective."""
    for key in ("graph", "cover", "objective"):
        if key not in record:
            raise InvalidSolution(f"{path}: no {key!r} key")
    if G.graph.get("name") is not None and record["graph"] != G.graph["name"]:
        raise InvalidSolution(f"{path}: is for graph {record['graph']!r}, not {G.graph['name']!r}")
    if not isinstance(record["cover"], list):
        raise InvalidSolution(f"{path}: cover is not a list")
    cover = check_cover(G, record["cover"])
    if record["objective"] != len(cover):
        raise InvalidSolution(f"{path}: objective {record['objective']!r} but the cover has {len(cover)} vertices")
    return record


def label_is_current(path: str | os.PathLike, time_limit: float, start: str = "none") -> bool:
    """Whether a label file exists and was made with `time_limit` seconds from `start` (a label
    without the key started from nothing: every label made before starts existed)."""
    path = Path(path)
    if not path.exists():
        return False
    try:
        record = json.loads(path.read_text())
        return float(record.get("time_limit")) == float(time_limit) and record.get("start", "none") == start
    except (ValueError, TypeError, AttributeError):  # unreadable: read_label names the defect when it is read
        return True


def read_label(path: str | os.PathLike, G: nx.Graph | None = None) -> dict:
    """Read a label file and re-check its cover against its graph (read from beside the label
    unless G is given). Raises InvalidSolution if the cover or objective is wrong."""
    path = Path(path)
    try:
        record = json.loads(path.read_bytes().decode("utf-8", errors="replace"))
    except ValueError as exc:
        raise InvalidSolution(f"{path}: is not JSON ({exc})") from None
    if not isinstance(record, dict):
        raise InvalidSolution(f"{path}: is not a JSON object (found {type(record).__name__})")
    if G is None:
        G = read_graph(path.with_name(str(record.get("graph")) + SUFFIX))
    return _checked_record(path, record, G)


def write_solution(path: str | os.PathLike, graph_name: str, method: str, G: nx.Graph,
                   cover: Iterable[int], extra: dict | None = None) -> None:
    """Check `cover` on G, then write {graph, method, cover (sorted), objective} atomically,
    with `extra` fields (e.g. the solve's nodes and seconds) beside them.
    Nothing is written if the check fails."""
    if G.graph.get("name") is not None and graph_name != G.graph["name"]:
        raise InvalidSolution(f"solution named for graph {graph_name!r} but given graph {G.graph['name']!r}")
    chosen = check_cover(G, cover)
    record = {**(extra or {}), "graph": graph_name, "method": method, "cover": sorted(chosen), "objective": len(chosen)}
    atomic_write_text(path, json.dumps(record) + "\n")


def read_solution(path: str | os.PathLike, G: nx.Graph) -> dict:
    """Read a solution file written by `write_solution` and re-check it against G."""
    path = Path(path)
    return _checked_record(path, json.loads(path.read_text()), G)
