"""The one definition of a feasible path, and its cost: the judge of both path-planning views.

A path for a map (``path.py``) is N + 1 waypoints x_0 .. x_N. It is feasible when

1. x_0 is the map's start and x_N its goal;
2. every move x_{k+1} - x_k is within the dynamics' bound per axis (``spec.max_move``);
3. every point of every segment [x_k, x_{k+1}] (k = 0 .. N-1) is at least the segment's margin
   mu_k from every true obstacle (the rectangles, not the circles or faces of the models).

The margin is the chance constraint's: the position at step k is Gaussian with covariance
k sigma2 I, so a point with distance d to a convex obstacle collides with probability at most
Phi(-d / sqrt(k sigma2)) (the supporting line at the nearest point separates it from the
obstacle). One total risk bound Delta (``spec.risk_bound``) for the whole path is allocated
uniformly over its N x n_obstacles (segment, obstacle) constraints: by Boole's inequality the
probability that any constraint fails is at most the sum of their risks, N n delta = Delta, so
delta = Delta / (N n) (Ono and Williams 2008, pSulu's uniform allocation). A point of segment k
has at most the variance of its far end (k + 1) sigma2 (the error grows along the segment), so
segment k keeps mu_k = Phi^-1(1 - delta) sqrt((k + 1) sigma2) everywhere.

The cost is the path's Euclidean length, measured here. Distances are exact (no sampling): the
distance between a segment and a convex polygon is 0 when they meet, else the least distance
between the segment and one of the polygon's edges, and that between two segments that do not
cross is the least of their endpoints' distances to the other segment.

This module is independent of both formulations: it imports nothing from ``path_models`` and
reads from the plan only the problem's stated numbers (N, the move bound, sigma2, Delta).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

#: geometry tolerance (distance units) below a margin: SCIP's feasibility tolerance is 1e-6 per row
TOL = 1e-5
#: the cost a path file states must equal the checker's length to this relative precision
COST_TOL = 1e-9


@dataclass(frozen=True)
class PathCheck:
    """The verdict on a path: ``feasible`` or the ``reason`` it is not; ``length`` its Euclidean length."""

    feasible: bool
    reason: str = ""
    length: float = math.nan


def margins(n_segments: int, n_obstacles: int, sigma2: float, risk_bound: float) -> list[float]:
    """mu_k for k = 0 .. N-1: Phi^-1(1 - Delta / (N n)) sqrt((k + 1) sigma2) (module docstring)."""
    if n_obstacles == 0:
        return [0.0] * n_segments
    z = NormalDist().inv_cdf(1 - risk_bound / (n_segments * n_obstacles))
    return [z * math.sqrt((k + 1) * sigma2) for k in range(n_segments)]


def _point_segment(p, a, b) -> float:
    """Distance from point p to segment a-b."""
    ab = (b[0] - a[0], b[1] - a[1])
    L2 = ab[0] ** 2 + ab[1] ** 2
    t = 0.0 if L2 == 0 else min(max(((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / L2, 0.0), 1.0)
    return math.hypot(p[0] - (a[0] + t * ab[0]), p[1] - (a[1] + t * ab[1]))


def _orient(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _segments_cross(a, b, c, d) -> bool:
    """Whether segments a-b and c-d share a point (touching counts)."""
    d1, d2, d3, d4 = _orient(c, d, a), _orient(c, d, b), _orient(a, b, c), _orient(a, b, d)
    if ((d1 > 0 and d2 < 0) or (d1 < 0 and d2 > 0)) and ((d3 > 0 and d4 < 0) or (d3 < 0 and d4 > 0)):
        return True
    # a collinear or touching configuration: some endpoint lies on the other segment
    return min(_point_segment(a, c, d), _point_segment(b, c, d), _point_segment(c, a, b), _point_segment(d, a, b)) == 0.0


def segment_segment(a, b, c, d) -> float:
    """Distance between segments a-b and c-d (0 when they meet)."""
    if _segments_cross(a, b, c, d):
        return 0.0
    return min(_point_segment(a, c, d), _point_segment(b, c, d), _point_segment(c, a, b), _point_segment(d, a, b))


def inside(p, poly) -> bool:
    """Whether point p lies in the convex polygon (corners in order, either orientation; boundary counts)."""
    signs = [_orient(poly[i], poly[(i + 1) % len(poly)], p) for i in range(len(poly))]
    return all(s >= 0 for s in signs) or all(s <= 0 for s in signs)


def segment_polygon(a, b, poly) -> float:
    """Distance between segment a-b and a convex polygon (0 when they meet)."""
    if inside(a, poly):
        return 0.0  # if a is outside and the segment enters the polygon, it crosses an edge: 0 below
    return min(segment_segment(a, b, poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly)))


def check_path(m: dict, waypoints, cost, spec) -> PathCheck:
    """Judge a path for map ``m`` (module docstring) and the ``cost`` it states (its Euclidean length;
    None for a path fresh from a solver, whose cost is then the verdict's ``length``).

    ``spec`` gives the problem's numbers only: ``waypoints`` (N), ``max_move``, ``sigma2``, ``risk_bound``.
    """
    n = spec.waypoints
    try:
        w = np.asarray(waypoints, float)
    except (TypeError, ValueError):
        return PathCheck(False, "waypoints are not a list of [x, y] pairs")
    if w.ndim != 2 or w.shape != (n + 1, 2):
        return PathCheck(False, f"{w.shape[0] if w.ndim else 0} waypoints given, {n + 1} expected")
    if not np.isfinite(w).all():
        return PathCheck(False, "a waypoint is not finite")
    pts = [(float(x), float(y)) for x, y in w]
    length = math.fsum(math.dist(pts[k], pts[k + 1]) for k in range(n))
    for k, end, want in ((0, "start", m["start"]), (n, "goal", m["goal"])):
        if max(abs(pts[k][0] - want[0]), abs(pts[k][1] - want[1])) > TOL:
            return PathCheck(False, f"does not {end} at {want}: {list(pts[k])}", length)
    for k in range(n):
        move = max(abs(pts[k + 1][0] - pts[k][0]), abs(pts[k + 1][1] - pts[k][1]))
        if move > spec.max_move + TOL:
            return PathCheck(False, f"move {k} is {move:.6f} per axis, above the bound {spec.max_move:.6f}", length)
    obstacles = [[(float(x), float(y)) for x, y in ob] for ob in m["obstacles"]]
    mu = margins(n, len(obstacles), spec.sigma2, spec.risk_bound)
    for k in range(n):
        for i, ob in enumerate(obstacles):
            d = segment_polygon(pts[k], pts[k + 1], ob)
            if d < mu[k] - TOL or d == 0.0:  # a segment that meets an obstacle fails at any margin
                return PathCheck(False, f"segment {k} passes {d:.6f} from obstacle {i}, under its margin {mu[k]:.6f}", length)
    if cost is not None:
        number = isinstance(cost, (int, float)) and not isinstance(cost, bool) and math.isfinite(cost)
        if not number or abs(cost - length) > COST_TOL * max(1.0, length):
            return PathCheck(False, f"cost {cost!r} but the path's length is {length:.9f}", length)
    return PathCheck(True, "", length)
