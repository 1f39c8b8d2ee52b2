"""The two views of risk-aware path planning (Section 6.3): a MILP and a QCQP, both PySCIPOpt models.

Both views plan the same waypoints for a map (``path.py``) and a ``PlanSpec``:

    variables  x_k, y_k in [LO, HI] (k = 0..N; x_0 = start and x_N = goal fixed by their bounds),
               d_k >= 0 (k = 0..N-1, the linearised length of segment k)
    dynamics   |x_{k+1} - x_k| <= spec.max_move and |y_{k+1} - y_k| <= spec.max_move
    cost       min sum_k d_k,  d_k >= cos(t_s) dx_k + sin(t_s) dy_k for each of spec.directions
               angles t_s, so at an optimum the objective is path.linear_length(waypoints).

Every free waypoint lives in the box [LO, HI]^2 = [-0.25, 1.25]^2: finite bounds for the QCQP's
spatial branch-and-bound (and the node features' normalisation), and bounded face activities, so
SCIP's presolve can tighten the MILP's big-M coefficients. Not the unit square: the maps' obstacles
reach past its edges (centres are uniform on it), and a path must be able to go round an obstacle
at an edge with its margin. On the unit square, 3 of the first 5 blocked "code" maps (seed 0, N =
20) had no MILP path at all (SCIP proved infeasibility in presolve) and all had one with the pad;
0.25 covers an obstacle's reach past an edge (half a diagonal, 0.053) plus the largest margin
(0.187 at N = 20 with 18 obstacles; the QCQP's inflated circle reaches 0.252, see below). The
authors' code leaves the waypoints unbounded.

MILP view (``build_milp``): each rectangle is the intersection of its 4 faces' half-planes
h_f . p <= b_f (h_f the outward unit normal). Segment k avoids obstacle i when both its endpoints
lie beyond the same face by the segment's margin: binaries ``z_{k}_{i}_{f}`` with sum_f z >= 1 and

    h_f . x_k     >= b_f + m_k - M (1 - z_{k,i,f})
    h_f . x_{k+1} >= b_f + m_k - M (1 - z_{k,i,f})        (m_k = spec.margin(k, n_obstacles))

Sound for the checker's definition (path_check): the half-plane h_f . p >= b_f + m_k is convex, so
the whole segment lies in it, and a point beyond a face by m_k is at least m_k from the rectangle
(the rectangle lies in h_f . p <= b_f). A MILP path has N * n_obstacles * 4 binaries. Each row's
M is the least that makes it vacuous at z = 0 over the waypoints' box (``_tight_m``, a few units),
so SCIP's feasibility tolerance, relative to a row's size, stays about 1e-6 of a distance.

QCQP view (``build_qcqp``): each rectangle is enclosed by its circumscribed circle (centre c =
mean of the corners, radius r = largest corner distance), and every waypoint k keeps

    (x_k - cx)^2 + (y_k - cy)^2 >= (r + m_k)^2 + L^2 / 4        (L = sqrt(2) spec.max_move)

a non-convex (reverse-convex) constraint that SCIP handles by spatial branching on x_k and y_k.
Sound for the segments, not only the waypoints (the chord bound): a segment no longer than L whose
two ends are at least R' = sqrt(R^2 + L^2 / 4) from c stays at least R from c, since if its
closest point to c is inside it, at distance h, one end is within L / 2 of that point along the
segment, so R'^2 <= h^2 + L^2 / 4, i.e. h >= R. With R = r + m_k for the segments k - 1 and k
that meet at x_k (m_k >= m_{k-1}), every point of both is at least m_k from the circle, hence
from the rectangle inside it. Every move is at most spec.max_move per axis, so at most L long.
The start and the goal are fixed and keep segment 0's and segment N-1's radius (the map generator
clears obstacles near both; where it does not, the QCQP has no path).

Variable names are stable (``x_k``, ``y_k``, ``d_k``, ``z_k_i_f``), so an oracle target is a
{name: value} dict (nodesel.RankedNodesel) and the views exchange solutions (Algorithm 2):

* MILP -> QCQP, ``qcqp_target(waypoints, spec)``: the waypoints' x_k, y_k values. A MILP path is
  QCQP-feasible only where its waypoints also clear the inflated circles (a circle is larger than
  its rectangle); the QCQP oracle uses the values as a target, not as a solution.
* QCQP -> MILP, ``milp_target(m, waypoints, spec)``: the x_k, y_k values plus, for each (segment k,
  obstacle i), z = 1 on the face with the largest min(slack at x_k, slack at x_{k+1}),
  slack = h_f . x - b_f - m_k, and 0 on the others. For a MILP path the chosen face is satisfied at
  both ends (the MILP's own face is a candidate), so the target is a feasible MILP assignment. A
  QCQP path may have no such face for a pair (a segment that rounds a corner, clear of the circle
  but beyond no single face); ``complete_milp`` runs
  the MILP with the oracle selector on the target, so SCIP follows the target's face choices where
  it can and finds a feasible MILP path (the demonstration) near it within a node budget.

Costs: every solve reports cost = path.linear_length(waypoints), the models' objective. That
equals the objective whenever each d_k is tight (at any LP optimum); an incumbent found by a
heuristic may leave slack in some d_k, and tightening it gives a feasible solution with exactly
that cost, never a higher one. The runs count a path's Euclidean length, measured by the checker.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple, Sequence

import numpy as np
from pyscipopt import Model, quicksum

from .experiment import DoesNotFit
from .nodesel import RankedNodesel, solve_with_selector
from .path import PlanSpec, linear_length

#: None: each face row's own tight big-M (``build_milp``); the authors' code uses 1e4 for all
#: (PuLPpSulu.py: self.__M = 10000), under which SCIP's relative feasibility tolerance (1e-6 of a
#: row's size, about 1e4) lets a waypoint sit up to 0.01 inside its margin: measured 3.5e-4 inside
#: on a committed map (test_012), which the checker refuses
BIG_M = None
#: free waypoints' coordinates live in [LO, HI] (see the module docstring)
LO, HI = -0.25, 1.25
_XY_NAME = re.compile(r"^(?:t_)?([xy])_(\d+)$")  # SCIP names transformed variables t_<name>

__all__ = [
    "BIG_M", "DoesNotFit", "PathSolution", "QcqpFeatures", "assignment_to_waypoints", "branched_names", "build_milp",
    "build_qcqp", "best_faces", "qcqp_radius2", "circle", "complete_milp", "faces", "gurobi_milp", "milp_target", "qcqp_target",
    "solve_milp_scip", "solve_qcqp_scip", "waypoints_of",
]


class PathSolution(NamedTuple):
    """One budgeted solve: waypoints None (and cost None) when no feasible path was found."""

    waypoints: list[list[float]] | None
    cost: float | None
    nodes: int
    seconds: float
    status: str = ""  # SCIP's status ("optimal", "timelimit", "infeasible", ...) where known


# ------------------------------------------------------------------------------- geometry


def faces(obstacle) -> list[tuple[np.ndarray, float]]:
    """The 4 faces (h, b) of a convex polygon: h the outward unit normal, the inside is h . p <= b."""
    p = np.asarray(obstacle, float)
    centre = p.mean(axis=0)
    out = []
    for j in range(len(p)):
        a, e = p[j], p[(j + 1) % len(p)] - p[j]
        h = np.array([e[1], -e[0]]) / np.linalg.norm(e)
        if h @ centre > h @ a:  # corners in the other orientation: flip to point outwards
            h = -h
        out.append((h, float(h @ a)))
    return out


def circle(obstacle) -> tuple[np.ndarray, float]:
    """The circumscribed circle used by the QCQP: centre = mean of the corners, radius = max distance."""
    p = np.asarray(obstacle, float)
    c = p.mean(axis=0)
    return c, float(np.linalg.norm(p - c, axis=1).max())


# ------------------------------------------------------------------------------- the models


def _scip_model(name: str, seed: int) -> Model:
    model = Model(name)
    model.setParam("display/verblevel", 0)  # silent: solves run inside training loops
    # Single thread: the machine's cores run other solves, and one thread keeps runs reproducible.
    model.setParam("lp/threads", 1)
    model.setParam("parallel/maxnthreads", 1)
    model.setParam("randomization/randomseedshift", int(seed))  # the run's seed, as in mvc.build_ilp
    return model


def _waypoints_and_cost(model: Model, m: dict, spec: PlanSpec):
    """x_k, y_k (start and goal fixed by bounds), move limits, d_k and the length objective."""
    n = spec.waypoints
    fixed = {0: m["start"], n: m["goal"]}
    x, y = {}, {}
    for k in range(n + 1):
        lo_x, hi_x = (fixed[k][0],) * 2 if k in fixed else (LO, HI)
        lo_y, hi_y = (fixed[k][1],) * 2 if k in fixed else (LO, HI)
        x[k] = model.addVar(f"x_{k}", lb=lo_x, ub=hi_x)
        y[k] = model.addVar(f"y_{k}", lb=lo_y, ub=hi_y)
    d = {k: model.addVar(f"d_{k}", lb=0.0) for k in range(n)}
    a = spec.max_move
    for k in range(n):
        # x_{k+1} = x_k + step * u_k with |u_k| <= u_max, u eliminated: one ranged row per axis
        model.addCons(-a <= (x[k + 1] - x[k] <= a), name=f"mx_{k}")
        model.addCons(-a <= (y[k + 1] - y[k] <= a), name=f"my_{k}")
        for s, t in enumerate(spec.thetas()):
            model.addCons(d[k] >= math.cos(t) * (x[k + 1] - x[k]) + math.sin(t) * (y[k + 1] - y[k]), name=f"len_{k}_{s}")
    model.setObjective(quicksum(d.values()), "minimize")
    return x, y, d


def _info(model: Model, **extra) -> dict:
    return {"rows": model.getNConss(), "columns": model.getNVars(), **extra}


def _tight_m(h, rhs: float, box) -> float:
    """The least M for which h . p >= rhs - M holds over the whole box (x0, x1, y0, y1): rhs minus
    the smallest h . p on it (a corner), so z = 0 leaves the row slack and no looser."""
    x0, x1, y0, y1 = box
    low = min(h[0] * x0, h[0] * x1) + min(h[1] * y0, h[1] * y1)
    return max(rhs - low, 0.0)


def build_milp(m: dict, spec: PlanSpec, seed: int = 0, big_m: float | None = BIG_M) -> tuple[Model, dict]:
    """The MILP view (module docstring); info = {binaries, rows, columns, obstacles, waypoints}.
    ``big_m`` None: each face row's own tight M over the waypoints' box (``_tight_m``)."""
    model = _scip_model(f"milp_{m.get('name', '')}", seed)
    x, y, _ = _waypoints_and_cost(model, m, spec)
    n, n_obs = spec.waypoints, len(m["obstacles"])
    box = {k: (x[k].getLbOriginal(), x[k].getUbOriginal(), y[k].getLbOriginal(), y[k].getUbOriginal()) for k in x}
    binaries = 0
    for i, ob in enumerate(m["obstacles"]):
        fs = faces(ob)
        for k in range(n):
            mk = spec.margin(k, n_obs)
            z = [model.addVar(f"z_{k}_{i}_{f}", vtype="B") for f in range(len(fs))]
            binaries += len(z)
            model.addCons(quicksum(z) >= 1, name=f"side_{k}_{i}")
            for f, (h, b) in enumerate(fs):
                for j in (k, k + 1):
                    M = _tight_m(h, b + mk, box[j]) if big_m is None else big_m
                    model.addCons(h[0] * x[j] + h[1] * y[j] >= b + mk - M * (1 - z[f]),
                                  name=f"face_{k}_{i}_{f}_{j - k}")
    return model, _info(model, binaries=binaries, obstacles=len(m["obstacles"]), waypoints=n)


def qcqp_radius2(r: float, spec: PlanSpec, k: int, n_obstacles: int) -> float:
    """Waypoint k's squared distance to a circle's centre: (r + m_k)^2 + L^2 / 4 (the chord bound of
    the module docstring; m_k is segment k's margin, the larger of the two segments at x_k)."""
    L = math.sqrt(2) * spec.max_move
    return (r + spec.margin(k, n_obstacles)) ** 2 + L * L / 4


def build_qcqp(m: dict, spec: PlanSpec, seed: int = 0) -> tuple[Model, dict]:
    """The QCQP view (module docstring); info = {quadratic, rows, columns, obstacles, waypoints}."""
    model = _scip_model(f"qcqp_{m.get('name', '')}", seed)
    x, y, _ = _waypoints_and_cost(model, m, spec)
    n, n_obs = spec.waypoints, len(m["obstacles"])
    quadratic = 0
    for i, ob in enumerate(m["obstacles"]):
        c, r = circle(ob)
        # the fixed start and goal too (segment 0's and N-1's radius): a goal inside an inflated
        # circle makes the model infeasible, found by SCIP's presolve (no path, not an error)
        for k in range(n + 1):
            model.addCons((x[k] - c[0]) ** 2 + (y[k] - c[1]) ** 2 >= qcqp_radius2(r, spec, min(k, n - 1), n_obs),
                          name=f"circ_{k}_{i}")
            quadratic += 1
    return model, _info(model, quadratic=quadratic, obstacles=len(m["obstacles"]), waypoints=n)


# ------------------------------------------------------------------------------- solutions


def assignment_to_waypoints(assignment: dict[str, float], spec: PlanSpec) -> list[list[float]]:
    """[[x_0, y_0], ..., [x_N, y_N]] from an assignment {name: value} (either view's)."""
    return [[float(assignment[f"x_{k}"]), float(assignment[f"y_{k}"])] for k in range(spec.waypoints + 1)]


def waypoints_of(model: Model) -> list[list[float]] | None:
    """The best solution's waypoints (None without a solution)."""
    if model.getNSols() == 0:
        return None
    sol = model.getBestSol()
    vals = {v.name: model.getSolVal(sol, v) for v in model.getVars()}
    n = max(int(name[2:]) for name in vals if name.startswith("x_"))
    return [[float(vals[f"x_{k}"]), float(vals[f"y_{k}"])] for k in range(n + 1)]


def qcqp_target(waypoints, spec: PlanSpec) -> dict[str, float]:
    """MILP -> QCQP: the waypoints as the QCQP oracle's target {x_k, y_k: value}."""
    w = np.asarray(waypoints, float)
    if w.shape != (spec.waypoints + 1, 2):
        raise ValueError(f"{len(w)} waypoints given, {spec.waypoints + 1} expected")
    return {**{f"x_{k}": float(p[0]) for k, p in enumerate(w)}, **{f"y_{k}": float(p[1]) for k, p in enumerate(w)}}


def best_faces(m: dict, waypoints, spec: PlanSpec) -> dict[tuple[int, int], tuple[int, float]]:
    """{(segment k, obstacle i): (face, slack)}: the face with the largest min(slack at x_k, slack
    at x_{k+1}), slack = h.x - b - m_k; its slack is >= 0 exactly when both ends clear that face."""
    w = np.asarray(waypoints, float)
    out = {}
    n_obs = len(m["obstacles"])
    for i, ob in enumerate(m["obstacles"]):
        fs = faces(ob)
        for k in range(spec.waypoints):
            mk = spec.margin(k, n_obs)
            slack = [min(h @ w[k] - b - mk, h @ w[k + 1] - b - mk) for h, b in fs]
            best = int(np.argmax(slack))
            out[(k, i)] = (best, float(slack[best]))
    return out


def milp_target(m: dict, waypoints, spec: PlanSpec) -> dict[str, float]:
    """QCQP -> MILP: the waypoints plus one face per (segment, obstacle), z = 1 there, 0 elsewhere.

    The face is `best_faces`': satisfied at both ends whenever any face is, the least violated one
    otherwise.
    """
    target = qcqp_target(waypoints, spec)
    for (k, i), (best, _) in best_faces(m, waypoints, spec).items():
        for f in range(len(m["obstacles"][i])):
            target[f"z_{k}_{i}_{f}"] = 1.0 if f == best else 0.0
    return target


def _solution(model: Model, spec: PlanSpec, nodes: int, seconds: float) -> PathSolution:
    w = waypoints_of(model)
    if w is None:
        return PathSolution(None, None, nodes, seconds, str(model.getStatus()))
    return PathSolution(w, linear_length(w, spec), nodes, seconds, str(model.getStatus()))


def complete_milp(m: dict, spec: PlanSpec, target: dict[str, float], node_budget: int,
                  seed: int = 0, big_m: float | None = BIG_M) -> tuple[list[list[float]] | None, float | None, int]:
    """Run the MILP with the oracle selector on `target` (e.g. milp_target of a QCQP path).

    Returns (waypoints, cost, nodes) of SCIP's best MILP path within the budget (None, None, nodes
    without one): a feasible MILP path that follows the target's face choices where they hold.
    """
    model, _ = build_milp(m, spec, seed, big_m)
    sel = RankedNodesel("oracle", target=target, seed=seed, collect=False)
    res = solve_with_selector(model, sel, node_budget, seed)
    s = _solution(model, spec, res.nodes, res.seconds)
    return s.waypoints, s.cost, s.nodes


def solve_milp_scip(m: dict, spec: PlanSpec, node_budget: int | None, seed: int = 0,
                    time_limit: float | None = None, big_m: float | None = BIG_M) -> PathSolution:
    """SCIP's default node selection on the MILP at `node_budget` (the stand-in for the paper's Gurobi)."""
    model, _ = build_milp(m, spec, seed, big_m)
    if time_limit is not None:  # CPU seconds, as MVC's labels: a label depends less on the machine's load
        model.setParam("timing/clocktype", 1)
        model.setParam("limits/time", float(time_limit))
    res = solve_with_selector(model, None, node_budget, seed)
    return _solution(model, spec, res.nodes, res.seconds)


def solve_qcqp_scip(m: dict, spec: PlanSpec, node_budget: int | None, seed: int = 0,
                    time_limit: float | None = None) -> PathSolution:
    """SCIP's default spatial branch-and-bound on the QCQP at `node_budget`."""
    model, _ = build_qcqp(m, spec, seed)
    if time_limit is not None:
        model.setParam("limits/time", float(time_limit))
    res = solve_with_selector(model, None, node_budget, seed)
    return _solution(model, spec, res.nodes, res.seconds)


def gurobi_milp(m: dict, spec: PlanSpec, node_budget: int, seed: int = 0, big_m: float | None = BIG_M) -> PathSolution:
    """Gurobi on the same MILP (single thread, NodeLimit = node_budget); raises DoesNotFit when
    gurobipy's size-limited licence (about 2000 rows and columns) refuses the model."""
    from .gurobi_solve import solve

    res = solve(build_milp(m, spec, seed, big_m)[0], node_budget, seed, m.get("name") or "map")
    if res.assignment is None:
        return PathSolution(None, None, res.nodes, res.seconds)
    w = assignment_to_waypoints(res.assignment, spec)
    return PathSolution(w, linear_length(w, spec), res.nodes, res.seconds)


# ------------------------------------------------------------------------------- QCQP node features


class QcqpFeatures:
    """Node -> the state-variable bounds along its path from the root (the paper's QCQP feature).

    For each free waypoint k = 1..N-1 (in that order): [lower x_k, upper x_k, lower y_k, upper y_k],
    the tightest branching bounds on the path from the root to the node, normalised over the
    waypoints' domain, (bound - LO) / (HI - LO) clipped to [0, 1]; a variable never branched on
    gives 0 (lower) and 1 (upper).
    4 (N - 1) numbers. Only branching bound changes count (getParentBranchings), not propagation.
    """

    def __init__(self, spec: PlanSpec):
        self.n = spec.waypoints
        self.size = 4 * (self.n - 1)

    def __call__(self, node) -> np.ndarray:
        out = np.tile([0.0, 1.0, 0.0, 1.0], self.n - 1)
        cur = node
        while cur is not None:
            b = cur.getParentBranchings()
            if b is None:  # the root
                break
            for var, bound, btype in zip(*b):
                hit = _XY_NAME.match(var.name)
                if hit is None:
                    continue
                k = int(hit.group(2))
                if not 1 <= k < self.n:
                    continue
                v = min(max((bound - LO) / (HI - LO), 0.0), 1.0)
                col = 4 * (k - 1) + (0 if hit.group(1) == "x" else 2)
                if btype == 0:  # lower bound: x >= bound (SCIP_BOUNDTYPE_LOWER)
                    out[col] = max(out[col], v)
                else:
                    out[col + 1] = min(out[col + 1], v)
            cur = cur.getParent()
        return out


def branched_names(node) -> Sequence[str]:
    """Names of the variables branched on from the root to `node` (for checks and diagnostics)."""
    names = []
    cur = node
    while cur is not None and (b := cur.getParentBranchings()) is not None:
        names += [v.name for v in b[0]]
        cur = cur.getParent()
    return names
