"""One path-planning problem, one judge: the checker's definition of a feasible path (path_check.py)
on hand-made paths with hand-computed distances, both views' paths passing it, and an infeasible
path never winning an exchange or Final."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from copier_run.combinatorial import cotrain, path, path_check
from copier_run.combinatorial import path_models as pm
from copier_run.combinatorial import path_run
from copier_run.combinatorial.experiment import final_of

# One axis-aligned square obstacle [0.4, 0.6]^2 across the diagonal from (0, 0) to (1, 1).
SQUARE = [[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]
MAP = {"name": "hand", "start": [0.0, 0.0], "goal": [1.0, 1.0], "obstacles": [SQUARE]}
# Phi^-1(0.95) = 1.644854 (a normal table). With 3 segments, 1 obstacle and a total risk of 0.15,
# Boole's allocation gives each (segment, obstacle) pair 0.15 / 3 = 0.05, so segment k keeps
# 1.644854 sqrt((k + 1) 1e-3): 0.052016, 0.073560, 0.090094. Moves up to 0.5 * 3 sqrt2 / 3 = 0.7071.
SPEC3 = path.PlanSpec(waypoints=3, sigma2=1e-3, risk_bound=0.15)
Z95 = 1.644854


def corner_path(e: float) -> list[list[float]]:
    """(0, 0) -> A -> B -> (1, 1), the middle segment on the line x - y = 0.2 + e.

    The square's corner (0.6, 0.4) is its only point with x - y = 0.2 (the largest over the square),
    so the square's nearest point to that line is the corner, at e / sqrt2. Its foot on the line is
    (0.6 + e/2, 0.4 - e/2), the midpoint of A = (0.4 + e/2, 0.2 - e/2) and B = (0.8 + e/2, 0.6 - e/2).
    A is 0.2 + e/2 below the square's bottom and B 0.2 + e/2 right of its right side, so the first
    and last segments are at least 0.25 from it, above their margins: only the corner decides."""
    return [[0.0, 0.0], [0.4 + e / 2, 0.2 - e / 2], [0.8 + e / 2, 0.6 - e / 2], [1.0, 1.0]]


def test_margins_are_the_total_risk_split_by_boole():
    mu = path_check.margins(3, 1, 1e-3, 0.15)
    assert mu == pytest.approx([Z95 * math.sqrt(1e-3), Z95 * math.sqrt(2e-3), Z95 * math.sqrt(3e-3)], rel=1e-6)
    # 20 segments, 18 obstacles, the authors' total 0.005: 0.005 / 360 per pair, Phi^-1(1 - 1.389e-5) =
    # 4.190959 (scipy.stats.norm.isf, another implementation than the checker's statistics.NormalDist)
    mu = path_check.margins(20, 18, 1e-4, 0.005)
    assert mu[19] == pytest.approx(4.190959 * math.sqrt(20e-4), rel=1e-6)
    # the models' copy of the allocation agrees with the judge's
    assert [SPEC3.margin(k, 1) for k in range(3)] == pytest.approx(path_check.margins(3, 1, 1e-3, 0.15), rel=1e-12)


def test_a_segment_crossing_the_obstacle_between_outside_waypoints_is_refused():
    # (0.35, 0.65) and (0.65, 0.35) are both 0.05 * sqrt2 = 0.0707 from the square (beyond its corners
    # (0.4, 0.6) and (0.6, 0.4)); the segment between them runs along x + y = 1 through both corners
    # and the centre: distance 0. Margins are under 0.005 here (1.880794 sqrt((k + 1) 1e-6), risk
    # 0.15 / 5 per pair), so the waypoints clear them by far and only the crossing refuses the path.
    spec = path.PlanSpec(waypoints=5, sigma2=1e-6, risk_bound=0.15)  # moves up to 0.4243 per axis
    w = [[0, 0], [0.1, 0.4], [0.35, 0.65], [0.65, 0.35], [0.85, 0.65], [1, 1]]
    v = path_check.check_path(MAP, w, None, spec)
    assert not v.feasible
    assert v.reason.startswith("segment 2 passes 0.000000 from obstacle 0")
    # the same waypoints with the crossing segment routed round the corner (0.6, 0.6) instead pass
    around = [[0, 0], [0.1, 0.4], [0.35, 0.65], [0.65, 0.7], [0.85, 0.8], [1, 1]]
    assert path_check.check_path(MAP, around, None, spec).feasible


def test_a_segment_rounding_a_corner_inside_its_margin_is_refused_just_outside_it_passes():
    # segment 1's margin is 0.073560 (SPEC3). e = 0.10: the corner is 0.1 / sqrt2 = 0.070711 from it;
    # e = 0.11: 0.11 / sqrt2 = 0.077782. Both paths' waypoints are 0.25 from the square or more.
    near = path_check.check_path(MAP, corner_path(0.10), None, SPEC3)
    assert not near.feasible
    assert near.reason == "segment 1 passes 0.070711 from obstacle 0, under its margin 0.073560"
    far = path_check.check_path(MAP, corner_path(0.11), None, SPEC3)
    assert far.feasible, far.reason
    # the exact distance, either orientation of the corners and a segment given backwards
    assert path_check.segment_polygon(corner_path(0.1)[1], corner_path(0.1)[2], SQUARE) == pytest.approx(0.1 / math.sqrt(2), abs=1e-12)
    assert path_check.segment_polygon(corner_path(0.1)[2], corner_path(0.1)[1], SQUARE[::-1]) == pytest.approx(0.1 / math.sqrt(2), abs=1e-12)


def test_the_cost_is_the_checkers_own_euclidean_length():
    w = corner_path(0.11)  # A = (0.455, 0.145), B = (0.855, 0.545)
    by_hand = math.sqrt(0.455 ** 2 + 0.145 ** 2) + math.sqrt(0.4 ** 2 + 0.4 ** 2) + math.sqrt(0.145 ** 2 + 0.455 ** 2)
    assert by_hand == pytest.approx(1.520777, abs=1e-6)
    v = path_check.check_path(MAP, w, by_hand, SPEC3)
    assert v.feasible and v.length == pytest.approx(by_hand, rel=1e-12)
    # the models' linearised length (shorter by up to cos(pi / 50)) is not the cost
    linear = path.linear_length(w, SPEC3)
    assert linear < by_hand - 1e-4
    assert "cost" in path_check.check_path(MAP, w, linear, SPEC3).reason
    assert "cost" in path_check.check_path(MAP, w, float("nan"), SPEC3).reason


def test_moves_ends_and_shape_are_judged():
    w = corner_path(0.11)
    assert "goal" in path_check.check_path(MAP, w[:-1] + [[1, 0.99]], None, SPEC3).reason
    assert "start" in path_check.check_path(MAP, [[0.01, 0]] + w[1:], None, SPEC3).reason
    far = [[0, 0], [0.72, 0.0], [0.9, 0.5], [1, 1]]  # 0.72 > 0.7071 on x
    assert path_check.check_path(MAP, far, None, SPEC3).reason.startswith("move 0 is 0.720000")
    assert "waypoints" in path_check.check_path(MAP, w[:3], None, SPEC3).reason


# A small map: three boxes, N = 8 (the QCQP view's old, waypoint-only path crossed one of them).
def box(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


THREE = {"name": "three", "start": [0, 0], "goal": [1, 1], "obstacles": [
    box(0.35, 0.3, 0.65, 0.6), box(0.15, 0.45, 0.3, 0.6), box(0.6, 0.7, 0.75, 0.85)]}
SPEC8 = path.PlanSpec(waypoints=8)


def test_both_views_solutions_on_a_small_map_pass_the_checker():
    for solve in (pm.solve_milp_scip, pm.solve_qcqp_scip):
        s = solve(THREE, SPEC8, None)
        assert s.waypoints is not None, solve.__name__
        v = path_check.check_path(THREE, s.waypoints, None, SPEC8)
        assert v.feasible, (solve.__name__, v.reason)
        # the models minimise the linearised length: the judge's length is at most 1 / cos(pi / 50) more
        assert s.cost <= v.length <= s.cost / math.cos(math.pi / 50) + 1e-9


def _inst(m):
    return path_run.Map(m["name"], Path(m["name"] + ".json"), m)


def test_an_infeasible_path_never_wins_an_exchange_nor_final():
    # 3 segments (moves up to 0.7071), margins under 0.006 (1.644854 sqrt((k + 1) 1e-5)).
    # The cheater: waypoints (0.3, 0.3) and (0.7, 0.7) are 0.1 sqrt2 = 0.1414 outside the square's
    # corners, the segment between them runs through its centre; it is the straight line, length
    # sqrt2 = 1.414214. The honest path passes right of the square (x >= 0.65 > 0.6 on its middle
    # segment, y <= 0.3 < 0.4 on its first): sqrt(0.65^2 + 0.3^2) + sqrt(0.05^2 + 0.4^2) + 0.3 sqrt2 = 0.715891 + 0.403113 + 0.424264 = 1.543268.
    spec = path.PlanSpec(waypoints=3, sigma2=1e-5, risk_bound=0.15)
    inst = _inst(MAP)
    cutting = [[0, 0], [0.3, 0.3], [0.7, 0.7], [1, 1]]
    around = [[0, 0], [0.65, 0.3], [0.7, 0.7], [1, 1]]
    bad = path_run.checked(inst, "qcqp", cutting, spec, nodes=10, seconds=0.1)
    good = path_run.checked(inst, "milp", around, spec, nodes=10, seconds=0.1)
    assert not bad.feasible and bad.solution is None and bad.objective is None
    assert bad.extra["reason"].startswith("segment 1 passes 0.000000 from obstacle 0")
    assert good.feasible and good.objective == pytest.approx(1.543268, abs=1e-6)
    for to in ("worse", "both"):
        demos = cotrain.exchange({"milp": good, "qcqp": bad}, to=to)
        assert demos and all(d is good for d in demos.values()), to
    assert final_of("hand", [bad, good]).solution == around
    assert final_of("hand", [bad]) is None
