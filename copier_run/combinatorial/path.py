"""Risk-aware path planning (Section 6.3): maps, the planning model's numbers, and the path checker.

A map is a plain dict, cached as ``<name>.json``::

    {"name": "test_003", "start": [0, 0], "goal": [1, 1],
     "obstacles": [[[x, y], [x, y], [x, y], [x, y]], ...]}      # each rectangle's corners, in order

Two generators (``MAP_SPECS``): ``appendix`` (the paper's appendix: 10 obstacles, sides uniform in
[0.01, 0.02]) and ``code`` (the authors' code: 18 obstacles with sides of 0.075). Both draw each
centre uniformly on the unit square and the orientation uniformly, and drop the obstacles centred
within ``clear`` of the goal (the paper) or of the start (a start inside an obstacle has no path).


The planning model (after Ono and Williams 2008, as in the authors' code), ``PlanSpec``:
waypoints x_0 = start, ..., x_N = goal with x_{k+1} = x_k + 0.5 u_k, |u_k| <= 3 sqrt(2) / N per
axis; the cost is the path length linearised by ``directions`` unit vectors,
d_k >= cos(t_s) dx + sin(t_s) dy; the position at step k is uncertain with covariance
P_k = k sigma2 I, and each (waypoint, obstacle) pair may fail with probability ``delta``: a
waypoint is safe from a convex obstacle when its distance to it is at least the margin
m_k = Phi^-1(1 - delta) sqrt(k sigma2) (the supporting line at the nearest point separates them,
and the Gaussian error crosses it with probability Phi(-dist / sqrt(k sigma2)) <= delta).

Risk allocation: by Boole's inequality the probability that any waypoint hits any obstacle is at
most the sum of the per-pair risks, N' * n_obstacles * delta (N' = waypoints with a margin), so a
total risk bound Delta of the paper holds with delta = Delta / (N' * n_obstacles); the code's
uniform delta = 0.005 is that allocation for its own Delta.

`check_path` is independent of both formulations (the MILP's faces and big-M, the QCQP's circles):
it measures distances to the true rectangles with plain geometry.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist

import numpy as np

from .instances import SplitSizes, atomic_write_text, make_instance_set

SUFFIX = ".json"
START, GOAL = (0.0, 0.0), (1.0, 1.0)
#: cost and geometry tolerance of the checker: SCIP's feasibility tolerance is 1e-6 per row
TOL = 1e-5


@dataclass(frozen=True)
class MapSpec:
    """How a map's obstacles are drawn."""

    n_obstacles: int
    side_min: float
    side_max: float
    # Obstacles centred this close to the goal (or the start) are dropped. The code's cleanDist is
    # 0.1, but the goal is the last waypoint and must keep the largest margin m_N (0.115 at N = 20)
    # from every rectangle: 0.2 leaves 0.2 - 0.053 (half a diagonal of the code's squares).
    clear: float = 0.2

    def tag(self) -> str:
        return f"path rectangles n={self.n_obstacles} side=[{self.side_min},{self.side_max}] clear={self.clear}"


MAP_SPECS = {
    "appendix": MapSpec(10, 0.01, 0.02),  # the paper's appendix
    "code": MapSpec(18, 0.075, 0.075),  # the authors' generator (createObst.py defaults)
    "smoke": MapSpec(4, 0.1, 0.1),  # experiment=path_smoke: a few large obstacles
}


@dataclass(frozen=True)
class PlanSpec:
    """The planning model's numbers (the authors' code in brackets)."""

    waypoints: int = 20  # N: segments from start to goal [code: up to 21 for the largest MILP]
    step: float = 0.5  # x_{k+1} = x_k + step * u_k
    directions: int = 50  # linearisation of the length [50]
    sigma2: float = 1e-4  # P_k = k * sigma2 * I [coVarX = coVarY = 1e-4]
    delta: float = 0.005  # risk per (waypoint, obstacle) [chance_constraint 0.005]

    @property
    def u_max(self) -> float:
        return 3 * math.sqrt(2) / self.waypoints

    @property
    def max_move(self) -> float:
        """The largest move per axis between consecutive waypoints."""
        return self.step * self.u_max

    def margin(self, k: int) -> float:
        """m_k = Phi^-1(1 - delta) * sqrt(k * sigma2): waypoint k's distance to every obstacle."""
        return NormalDist().inv_cdf(1 - self.delta) * math.sqrt(k * self.sigma2)

    def thetas(self) -> np.ndarray:
        return 2 * math.pi * np.arange(self.directions) / self.directions


# --------------------------------------------------------------------------------------- maps


def make_map(seed: int, spec: MapSpec, name: str = "") -> dict:
    """A map drawn from `seed`: centres uniform on [0, 1]^2, orientation uniform in [0, pi)."""
    rng = np.random.default_rng(seed)
    obstacles = []
    for _ in range(spec.n_obstacles):
        c = rng.uniform(0, 1, 2)
        w, h = rng.uniform(spec.side_min, spec.side_max, 2)
        a = rng.uniform(0, math.pi)
        if min(math.dist(c, GOAL), math.dist(c, START)) < spec.clear:
            continue
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        local = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
        obstacles.append((local @ R.T + c).round(12).tolist())
    return {"name": name, "start": list(START), "goal": list(GOAL), "obstacles": obstacles}


def write_map(m: dict, path: Path) -> None:
    atomic_write_text(path, json.dumps(m) + "\n")


def _is_point(p) -> bool:
    return (isinstance(p, list) and len(p) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in p))


def read_map(path: str | os.PathLike) -> dict:
    """Read a map and check its shape: the object `write_map` writes, named for its file, with
    finite [x, y] points (raises ValueError naming the file and the defect)."""
    path = Path(path)
    text = path.read_bytes().decode("utf-8", errors="replace")
    if not text.strip():
        raise ValueError(f"{path}: is empty")
    try:
        m = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"{path}: is not JSON ({exc})") from None
    if not isinstance(m, dict):
        raise ValueError(f"{path}: is not a JSON object (found {type(m).__name__})")
    for key in ("name", "start", "goal", "obstacles"):
        if key not in m:
            raise ValueError(f"{path}: no {key!r} key")
    if m["name"] != path.name.removesuffix(SUFFIX):
        raise ValueError(f"{path}: is named {m['name']!r}, not for its file")
    for key in ("start", "goal"):
        if not _is_point(m[key]):
            raise ValueError(f"{path}: {key} {m[key]!r} is not a point [x, y]")
    if not isinstance(m["obstacles"], list):
        raise ValueError(f"{path}: obstacles is not a list")
    for i, ob in enumerate(m["obstacles"]):
        if not (isinstance(ob, list) and len(ob) == 4):
            found = f"{len(ob)} corners" if isinstance(ob, list) else f"a {type(ob).__name__}"
            raise ValueError(f"{path}: obstacle {i} is not a rectangle's 4 corners (found {found})")
        for j, corner in enumerate(ob):
            if not _is_point(corner):
                raise ValueError(f"{path}: obstacle {i} corner {j} is not a point [x, y]: {json.dumps(corner)[:40]}")
    return m


def make_path_instances(root: str | os.PathLike, maps: str, seed: int, sizes: SplitSizes) -> dict[str, list[Path]]:
    """The map set of generator `maps` (a MAP_SPECS key) under `root`: {split: [.json paths]}."""
    spec = MAP_SPECS[maps]

    def make(s: int) -> dict:
        return make_map(s, spec)

    def write(m: dict, p: Path) -> None:
        write_map({**m, "name": p.name.removesuffix(SUFFIX).lstrip(".").removesuffix(".tmp")}, p)

    return make_instance_set(root, sizes, make, write, SUFFIX, seed, tag=spec.tag())


# ------------------------------------------------------------------------------------ geometry


def _seg_point_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = 0.0 if not ab.any() else float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0, 1))
    return float(np.linalg.norm(p - (a + t * ab)))


def _cross(a, b) -> float:
    """The z component of the cross product of two plane vectors."""
    return float(a[0] * b[1] - a[1] * b[0])


def inside(p, poly) -> bool:
    """Whether point p lies in the convex polygon (corners in order, either orientation)."""
    poly = np.asarray(poly, float)
    p = np.asarray(p, float)
    cross = [_cross(poly[(i + 1) % len(poly)] - poly[i], p - poly[i]) for i in range(len(poly))]
    return all(c >= 0 for c in cross) or all(c <= 0 for c in cross)


def distance(p, poly) -> float:
    """Euclidean distance from point p to the convex polygon (0 inside)."""
    if inside(p, poly):
        return 0.0
    poly = np.asarray(poly, float)
    p = np.asarray(p, float)
    return min(_seg_point_dist(p, poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly)))


def segment_hits(a, b, poly) -> bool:
    """Whether the segment a-b meets the convex polygon (interior or boundary).

    Clips the segment's parameter interval [0, 1] by each edge's inner half-plane (Cyrus-Beck):
    the segment meets the polygon when some t survives every edge. Exact for segments through a
    corner, where tests of proper edge crossings miss.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    poly = np.asarray(poly, float)
    centre = poly.mean(axis=0)
    lo, hi = 0.0, 1.0
    d = b - a
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        n = np.array([q[1] - p[1], p[0] - q[0]])  # a normal of the edge
        if n @ (centre - p) > 0:
            n = -n  # outward: the inside is n . (x - p) <= 0
        num, den = float(n @ (a - p)), float(n @ d)
        if abs(den) < 1e-15:
            if num > 0:
                return False  # parallel to the edge and outside it
            continue
        t = -num / den
        if den > 0:
            hi = min(hi, t)
        else:
            lo = max(lo, t)
        if lo > hi:
            return False
    return True


def linear_length(waypoints, spec: PlanSpec) -> float:
    """The objective's length: sum over segments of max_s (cos t_s dx + sin t_s dy)."""
    w = np.asarray(waypoints, float)
    d = np.diff(w, axis=0)
    t = spec.thetas()
    return float((d @ np.stack([np.cos(t), np.sin(t)])).max(axis=1).sum())


def straight_blocked(m: dict) -> bool:
    """Whether the straight line from start to goal meets an obstacle (a trivial map if not)."""
    return any(segment_hits(m["start"], m["goal"], ob) for ob in m["obstacles"])


# ------------------------------------------------------------------------------------- checking


@dataclass(frozen=True)
class PathCheck:
    """The verdict on a path: ``feasible`` (counted) or the ``reason`` it is not."""

    feasible: bool
    reason: str = ""
    length: float = math.nan  # Euclidean length
    crossings: int = 0  # segments that meet an obstacle (the QCQP view constrains only waypoints)


def check_path(m: dict, waypoints, cost: float, spec: PlanSpec) -> PathCheck:
    """Check a path against the true rectangles, independently of both formulations.

    Feasible when: N + 1 finite waypoints, the first at the start and the last at the goal, every
    move within the dynamics' bound, waypoint k at least m_k from every rectangle, and ``cost``
    equal to the objective's linearised length. Crossing segments are counted, not refused.
    """
    try:
        w = np.asarray(waypoints, float)
    except (TypeError, ValueError):
        return PathCheck(False, "waypoints are not a list of [x, y] pairs")
    if w.shape != (spec.waypoints + 1, 2):
        return PathCheck(False, f"{w.shape[0] if w.ndim else 0} waypoints given, {spec.waypoints + 1} expected")
    if not np.isfinite(w).all():
        return PathCheck(False, "a waypoint is not finite")
    length = float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())
    for end, want in (("start", m["start"]), ("goal", m["goal"])):
        got = w[0] if end == "start" else w[-1]
        if np.abs(got - np.asarray(want)).max() > TOL:
            return PathCheck(False, f"does not {end} at {want}: {got.tolist()}", length)
    moves = np.abs(np.diff(w, axis=0)).max(axis=1)
    k = int(moves.argmax())
    if moves[k] > spec.max_move + TOL:
        return PathCheck(False, f"move {k} is {moves[k]:.6f} per axis, above the bound {spec.max_move:.6f}", length)
    # Each rectangle's bounding box: a point farther than its margin from the box (a lower bound on
    # its distance to the rectangle) cannot fail, a segment whose box misses it cannot meet it, so
    # the exact tests run only where they can matter (the verdicts are the same, many times faster).
    boxes = [(min(p[0] for p in ob), min(p[1] for p in ob), max(p[0] for p in ob), max(p[1] for p in ob))
             for ob in m["obstacles"]]
    for k in range(1, len(w)):
        mk = spec.margin(k)
        x, y = float(w[k][0]), float(w[k][1])
        for i, ob in enumerate(m["obstacles"]):
            x0, y0, x1, y1 = boxes[i]
            if math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)) > mk:
                continue
            d = distance(w[k], ob)
            if d < mk - TOL:
                return PathCheck(False, f"waypoint {k} is {d:.6f} from obstacle {i}, under its margin {mk:.6f}", length)
    true_cost = linear_length(w, spec)
    if not (isinstance(cost, (int, float)) and math.isfinite(cost)) or abs(cost - true_cost) > TOL * max(1.0, true_cost):
        return PathCheck(False, f"cost {cost!r} but the path's linearised length is {true_cost:.6f}", length)
    def near(k: int, i: int) -> bool:
        x0, y0, x1, y1 = boxes[i]
        (ax, ay), (bx, by) = w[k], w[k + 1]
        return not (max(ax, bx) < x0 or min(ax, bx) > x1 or max(ay, by) < y0 or min(ay, by) > y1)

    crossings = sum(any(near(k, i) and segment_hits(w[k], w[k + 1], ob) for i, ob in enumerate(m["obstacles"]))
                    for k in range(len(w) - 1))
    return PathCheck(True, "", length, crossings)
