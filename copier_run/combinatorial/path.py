"""Risk-aware path planning (Section 6.3): maps and the planning model's numbers.

A map is a plain dict, cached as ``<name>.json``::

    {"name": "test_003", "start": [0, 0], "goal": [1, 1],
     "obstacles": [[[x, y], [x, y], [x, y], [x, y]], ...]}      # each rectangle's corners, in order

Two generators (``MAP_SPECS``): ``appendix`` (the paper's appendix: 10 obstacles, sides uniform in
[0.01, 0.02]) and ``code`` (the authors' code: 18 obstacles with sides of 0.075). Both draw each
centre uniformly on the unit square and the orientation uniformly, and drop the obstacles centred
within ``clear`` of the goal (the paper) or of the start (a start inside an obstacle has no path).

A map on which no path can exist measures nothing, so ``make_map`` keeps only maps on which one
does (rejection sampling): it draws maps from its seed's one stream until a draw is ``accepted``:

1. its start is at least segment 0's margin and its goal at least segment N-1's margin from every
   obstacle (``ends_clear``: the checker's margins for the map's own obstacle count; plain geometry);
2. SCIP finds a path on the draw's MILP (tight M, SCIP's defaults, seed 0, one thread) within
   ``WITNESS_NODES`` nodes, stopping at its first solution, and that path passes the checker
   (``witness``). A node limit, not a time limit, keeps the verdict a function of the map (and
   SCIP's version), not of the machine's load. A witness is a proof that a path exists under the one
   definition (``path_check``); a map SCIP proves infeasible, or on which it finds nothing within the
   limit, is rejected. Rule 2 implies rule 1 (to the checker's tolerance); rule 1 comes first, as it
   is cheap. The witness lives in the MILP's waypoint box (path_models.LO, HI) and keeps each segment
   beyond one face per obstacle, so a rejected map may still have a path; an accepted one has one.

Every draw consumes the same numbers from the stream, so the accepted map is a function of (seed,
the generator, the planning model) only, and the instance sets keep ``instances``' property: a map
depends on (seed, split, index) only. The set's tag (``map_set_tag``) names the rule and the
planning model's numbers, so a cache made under another rule or model is refused.


The planning model (after Ono and Williams 2008, as in the authors' code), ``PlanSpec``:
waypoints x_0 = start, ..., x_N = goal with x_{k+1} = x_k + 0.5 u_k, |u_k| <= 3 sqrt(2) / N per
axis; the position at step k is uncertain with covariance P_k = k sigma2 I; one total risk bound
Delta (``risk_bound``) for the whole path, allocated uniformly over its N x n_obstacles (segment,
obstacle) constraints by Boole's inequality, so segment k keeps the margin
m_k = Phi^-1(1 - Delta / (N n_obstacles)) sqrt((k + 1) sigma2) from every obstacle (``margin``).
Both views minimise the length linearised by ``directions`` unit vectors,
d_k >= cos(t_s) dx + sin(t_s) dy (``linear_length``).

What a feasible path is, and its cost (its Euclidean length), is defined once, by the checker
``path_check.check_path``, which is independent of this module's margins and of both models.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist

import numpy as np

from . import path_check
from .instances import SplitSizes, atomic_write_text, make_instance_set

SUFFIX = ".json"
START, GOAL = (0.0, 0.0), (1.0, 1.0)
#: the witness solve's node limit (rule 2 of the module docstring)
WITNESS_NODES = 1000
#: draws per map before the generator gives up (a model whose margins no draw can meet)
MAX_DRAWS = 100


@dataclass(frozen=True)
class MapSpec:
    """How a map's obstacles are drawn."""

    n_obstacles: int
    side_min: float
    side_max: float
    # Obstacles centred this close to the goal (or the start) are dropped. The code's cleanDist is
    # 0.1, but the goal ends the last segment, and the QCQP view keeps it sqrt((r + m_{N-1})^2 +
    # L^2 / 4) from each obstacle's centre (path_models: r the circle's radius, L the longest move):
    # 0.252 for the code's squares at N = 20 and 18 obstacles (r = 0.053, m = 0.187, L = 0.150),
    # 0.255 for the smoke maps at N = 8 (r = 0.071, m = 0.102, L = 0.375). At 0.2, 5 of the 20
    # committed code test maps (made with 0.2) have no QCQP path for that reason.
    clear: float = 0.26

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
    risk_bound: float = 0.005  # Delta: the whole path's collision risk [chance_constraint 0.005]

    @property
    def u_max(self) -> float:
        return 3 * math.sqrt(2) / self.waypoints

    @property
    def max_move(self) -> float:
        """The largest move per axis between consecutive waypoints."""
        return self.step * self.u_max

    def delta(self, n_obstacles: int) -> float:
        """The risk of one (segment, obstacle) constraint: Delta / (N n_obstacles) (Boole's inequality)."""
        return self.risk_bound / (self.waypoints * max(n_obstacles, 1))

    def margin(self, k: int, n_obstacles: int) -> float:
        """Segment k's distance to every obstacle, Phi^-1(1 - delta) sqrt((k + 1) sigma2): a point of
        segment k has at most the variance (k + 1) sigma2 of its far end."""
        return NormalDist().inv_cdf(1 - self.delta(n_obstacles)) * math.sqrt((k + 1) * self.sigma2)

    def thetas(self) -> np.ndarray:
        return 2 * math.pi * np.arange(self.directions) / self.directions


# --------------------------------------------------------------------------------------- maps


def draw_map(rng: np.random.Generator, spec: MapSpec) -> dict:
    """One draw from `rng`: centres uniform on [0, 1]^2, orientation uniform in [0, pi); every
    obstacle consumes the same 5 numbers, dropped or not."""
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
    return {"name": "", "start": list(START), "goal": list(GOAL), "obstacles": obstacles}


def ends_clear(m: dict, plan: PlanSpec) -> str:
    """'' when the start is at least segment 0's margin and the goal at least segment N-1's margin
    from every obstacle (the two points every path has); otherwise why not."""
    mu = path_check.margins(plan.waypoints, len(m["obstacles"]), plan.sigma2, plan.risk_bound)
    for end, margin in (("start", mu[0]), ("goal", mu[-1])):
        p = m[end]
        for i, ob in enumerate(m["obstacles"]):
            d = path_check.segment_polygon(p, p, ob)  # a point is a segment of length 0
            if d < margin:
                return f"the {end} is {d:.6f} from obstacle {i}, under its margin {margin:.6f}"
    return ""


def witness(m: dict, plan: PlanSpec) -> list[list[float]] | None:
    """SCIP's first MILP path on `m` within WITNESS_NODES nodes, if it passes the checker; else None."""
    from . import path_models as pm  # here: path_models imports this module
    from .nodesel import solve_with_selector

    model, _ = pm.build_milp(m, plan, seed=0, big_m=None)
    model.setParam("limits/solutions", 1)  # a proof of existence, not an optimum
    solve_with_selector(model, None, WITNESS_NODES, seed=0)
    w = pm.waypoints_of(model)
    return w if w is not None and path_check.check_path(m, w, None, plan).feasible else None


def accepted(m: dict, plan: PlanSpec) -> bool:
    """Whether a path can exist on `m` (the module docstring's rules 1 and 2)."""
    return not ends_clear(m, plan) and witness(m, plan) is not None


def make_map(seed: int, spec: MapSpec, plan: PlanSpec, name: str = "") -> dict:
    """The first accepted draw of the stream `seed` (rejection sampling, module docstring)."""
    rng = np.random.default_rng(seed)
    for _ in range(MAX_DRAWS):
        m = {**draw_map(rng, spec), "name": name}
        if accepted(m, plan):
            return m
    from copier_run.errors import RunError

    raise RunError(f"map {name or seed}: none of {MAX_DRAWS} draws of generator {spec.tag()!r} has a path "
                   f"for the planning model {plan_tag(plan)} (its margins are too wide for the maps)")


def plan_tag(plan: PlanSpec) -> str:
    return (f"N={plan.waypoints} step={plan.step:g} directions={plan.directions} sigma2={plan.sigma2:g} "
            f"risk={plan.risk_bound:g}")


def map_set_tag(maps: str, plan: PlanSpec) -> str:
    """What a map set depends on besides its seed and sizes: the generator, the rule, the model."""
    return (f"{MAP_SPECS[maps].tag()}; accepted: ends clear of their margins and a checked MILP path "
            f"found by SCIP within {WITNESS_NODES} nodes, at most {MAX_DRAWS} draws; {plan_tag(plan)}")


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


def make_path_instances(root: str | os.PathLike, maps: str, seed: int, sizes: SplitSizes,
                        plan: PlanSpec) -> dict[str, list[Path]]:
    """The map set of generator `maps` (a MAP_SPECS key) for planning model `plan` under `root`:
    {split: [.json paths]}; every map accepted (module docstring)."""
    spec = MAP_SPECS[maps]

    def make(s: int) -> dict:
        return make_map(s, spec, plan)

    def write(m: dict, p: Path) -> None:
        write_map({**m, "name": p.name.removesuffix(SUFFIX).lstrip(".").removesuffix(".tmp")}, p)

    return make_instance_set(root, sizes, make, write, SUFFIX, seed, tag=map_set_tag(maps, plan))


# ------------------------------------------------------------------------------------ geometry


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
