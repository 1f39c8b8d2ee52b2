"""One path-planning problem, one judge: the checker's definition of a feasible path (path_check.py)
on hand-made paths with hand-computed distances, both views' paths passing it, and an infeasible
path never winning an exchange or Final; the map generator keeping only maps on which a path
exists (start and goal clear of their margins, a checked witness path), deterministically per
(seed, split, index)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm  # another implementation of Phi^-1 than the checker's

from copier_run.combinatorial import cotrain, path, path_check
from copier_run.combinatorial import instances as ins
from copier_run.combinatorial import path_models as pm
from copier_run.combinatorial import path_run
from copier_run.combinatorial.experiment import final_of
from copier_run.errors import RunError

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


# ------------------------------------------------------------------ the map generator's rejection rule



def rect_distance(p, rect) -> float:
    """Distance from point p to a rectangle (corners in order), in the rectangle's own frame: the
    offsets beyond its half-sides along its two axes (another method than path_check's edges)."""
    c0, c1, _, c3 = (tuple(map(float, q)) for q in rect)
    centre = [sum(float(q[j]) for q in rect) / 4 for j in (0, 1)]
    out = []
    for e in (c1, c3):
        axis = (e[0] - c0[0], e[1] - c0[1])
        length = math.hypot(*axis)
        along = ((p[0] - centre[0]) * axis[0] + (p[1] - centre[1]) * axis[1]) / length
        out.append(max(abs(along) - length / 2, 0.0))
    return math.hypot(*out)


def end_margins(plan, n_obstacles) -> tuple[float, float]:
    """(start's, goal's) margin: segment 0's and segment N-1's, Phi^-1(1 - Delta / (N n)) sqrt((k + 1) sigma2)."""
    z = norm.isf(plan.risk_bound / (plan.waypoints * n_obstacles))
    return z * math.sqrt(plan.sigma2), z * math.sqrt(plan.waypoints * plan.sigma2)


def hand_ends_clear(m, plan) -> bool:
    mu0, mu_last = end_margins(plan, len(m["obstacles"]))
    return all(rect_distance(m["start"], ob) >= mu0 and rect_distance(m["goal"], ob) >= mu_last for ob in m["obstacles"])


def test_ends_clear_by_hand():
    # One box whose left side x = 1.05 is 0.05 from the goal (1, 1). N = 8, one obstacle, total risk
    # 0.4: 0.05 per segment, Phi^-1(0.95) = 1.644854. Goal's margin (segment 7): 1.644854 sqrt(8 sigma2)
    # = 0.046524 at sigma2 = 1e-4 (clear), 0.050964 at 1.2e-4 (not clear).
    m = {"name": "g", "start": [0, 0], "goal": [1, 1], "obstacles": [box(1.05, 0.9, 1.2, 1.1)]}
    assert path.ends_clear(m, path.PlanSpec(waypoints=8, sigma2=1e-4, risk_bound=0.4)) == ""
    why = path.ends_clear(m, path.PlanSpec(waypoints=8, sigma2=1.2e-4, risk_bound=0.4))
    assert why == "the goal is 0.050000 from obstacle 0, under its margin 0.050964"
    # the start's margin is segment 0's, 1.644854 sqrt(1e-4) = 0.016449: a box whose left side faces
    # the start 0.015 away is too close, 0.017 away it is not
    near = {**m, "obstacles": [box(0.015, -0.1, 0.2, 0.1)]}
    far = {**m, "obstacles": [box(0.017, -0.1, 0.2, 0.1)]}
    plan = path.PlanSpec(waypoints=8, sigma2=1e-4, risk_bound=0.4)
    assert path.ends_clear(near, plan) == "the start is 0.015000 from obstacle 0, under its margin 0.016449"
    assert path.ends_clear(far, plan) == ""


def test_a_map_without_a_path_is_rejected_and_one_with_a_path_has_a_checked_witness():
    # A wall y in [0.45, 0.55] across x in [-3, 4]: 8 moves of at most 0.5 * 3 sqrt2 / 8 = 0.2652 per
    # axis keep |x| <= 2.12, so every path from y = 0 to y = 1 crosses the wall: no path exists. Its
    # ends are 0.45 from it, above their margins (at most 3.227 sqrt(8e-4) = 0.0913): only the
    # witness rule can reject it.
    wall = {"name": "wall", "start": [0, 0], "goal": [1, 1], "obstacles": [box(-3, 0.45, 4, 0.55)]}
    assert path.ends_clear(wall, SPEC8) == ""
    assert path.witness(wall, SPEC8) is None and not path.accepted(wall, SPEC8)
    w = path.witness(THREE, SPEC8)
    assert w is not None and path_check.check_path(THREE, w, None, SPEC8).feasible
    assert path.accepted(THREE, SPEC8)


# Large obstacles that may cover the start or the goal (no clearing): about half the draws fail rule 1.
CROWDED = path.MapSpec(6, 0.3, 0.3, clear=0.0)


def test_generated_maps_have_start_and_goal_clear_of_their_margins(monkeypatch, tmp_path):
    monkeypatch.setitem(path.MAP_SPECS, "crowded", CROWDED)
    sizes = ins.SplitSizes(2, 2, 1, 4)
    sets = path.make_path_instances(tmp_path / "a", "crowded", 5, sizes, SPEC8)
    rejected_first = 0
    for split, paths in sets.items():
        for i, p in enumerate(paths):
            m = path.read_map(p)
            assert m["obstacles"] and hand_ends_clear(m, SPEC8), p.name
            first = path.draw_map(np.random.default_rng(ins.instance_seed(5, split, i)), CROWDED)
            if not hand_ends_clear(first, SPEC8):  # the stream's first draw fails: a later one was kept
                rejected_first += 1
                assert m["obstacles"] != first["obstacles"], p.name
    assert rejected_first >= 2  # the rule was exercised (a generator that kept every draw fails above)


def test_maps_are_a_function_of_seed_split_and_index_and_a_grown_split_keeps_its_first_maps(monkeypatch, tmp_path):
    monkeypatch.setitem(path.MAP_SPECS, "crowded", CROWDED)
    small = path.make_path_instances(tmp_path / "small", "crowded", 7, ins.SplitSizes(1, 1, 0, 2), SPEC8)
    grown = path.make_path_instances(tmp_path / "grown", "crowded", 7, ins.SplitSizes(2, 2, 1, 4), SPEC8)
    for split in ins.SPLITS:
        for p, q in zip(small[split], grown[split]):
            assert p.read_bytes() == q.read_bytes(), p.name
    # each map is make_map of its own (seed, split, index) stream, whatever else the set holds
    for split, i in (("test", 3), ("labelled", 1)):
        m = path.make_map(ins.instance_seed(7, split, i), CROWDED, SPEC8, ins.instance_name(split, i))
        assert path.read_map(grown[split][i]) == m
    # another seed gives other maps
    other = path.make_path_instances(tmp_path / "other", "crowded", 8, ins.SplitSizes(0, 0, 0, 1), SPEC8)
    assert other["test"][0].read_bytes() != small["test"][0].read_bytes()


def test_a_cache_of_the_old_generator_or_another_planning_model_is_refused(tmp_path):
    sizes = ins.SplitSizes(1, 0, 0, 1)
    spec = path.MAP_SPECS["smoke"]
    # the old generator: every draw kept, tagged with the obstacles' numbers only
    ins.make_instance_set(tmp_path / "old", sizes, lambda s: path.draw_map(np.random.default_rng(s), spec),
                          path.write_map, path.SUFFIX, 0, tag=spec.tag())
    with pytest.raises(ins.InstanceSetMismatch, match="tag"):
        path.make_path_instances(tmp_path / "old", "smoke", 0, sizes, SPEC8)
    path.make_path_instances(tmp_path / "new", "smoke", 0, sizes, SPEC8)
    with pytest.raises(ins.InstanceSetMismatch, match="N=10"):
        path.make_path_instances(tmp_path / "new", "smoke", 0, sizes, path.PlanSpec(waypoints=10))


def test_the_generator_gives_up_with_one_line_when_no_draw_can_be_accepted(monkeypatch):
    # a 3 x 3 square centred in the unit square covers both the start and the goal on every draw
    monkeypatch.setattr(path, "MAX_DRAWS", 5)
    with pytest.raises(RunError, match="map test_000: none of 5 draws"):
        path.make_map(1, path.MapSpec(1, 3.0, 3.0, clear=0.0), SPEC8, "test_000")
