"""Maps (copier_run/combinatorial/path.py) and the independent path checker (path_check.py), on hand-made cases."""

from __future__ import annotations

import json
import math
from statistics import NormalDist

import pytest

from copier_run.combinatorial import instances as ins
from copier_run.combinatorial import path as P
from copier_run.combinatorial.path_check import check_path

# One axis-aligned square obstacle [0.4, 0.6]^2 across the diagonal from (0, 0) to (1, 1).
SQUARE = [[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]
MAP = {"name": "hand", "start": [0.0, 0.0], "goal": [1.0, 1.0], "obstacles": [SQUARE]}
# 4 segments with moves of at most 0.5 * 3 sqrt(2) / 4 = 0.53 per axis; tiny risk margins (under 0.001)
SPEC = P.PlanSpec(waypoints=4, sigma2=1e-8)


def test_margin_and_move_bound_by_hand():
    # one total risk 0.005 over 20 segments x 18 obstacles: 0.005 / 360 per pair, Phi^-1(1 - 0.005 / 360)
    # = 4.190959 (scipy.stats.norm.isf); segment 3 ends at waypoint 4: sqrt(4 * 1e-4) = 0.02
    spec = P.PlanSpec(waypoints=20)
    assert spec.delta(18) == pytest.approx(0.005 / 360)
    assert spec.margin(3, 18) == pytest.approx(4.190959 * 0.02, rel=1e-6)
    assert spec.margin(0, 18) == pytest.approx(4.190959 * 0.01, rel=1e-6)
    assert spec.max_move == pytest.approx(0.5 * 3 * math.sqrt(2) / 20)
    # the margin's Gaussian tail is the pair's share of the total: 20 * 18 of them add up to 0.005
    assert 360 * NormalDist().cdf(-spec.margin(0, 18) / math.sqrt(1e-4)) == pytest.approx(0.005)


def test_a_path_around_the_obstacle_is_accepted():
    # below and right of the square: (0.5, 0.1) is 0.3 below it, (0.9, 0.5) is 0.3 right of it, and
    # the segment between them (y = x - 0.4) passes the corner (0.6, 0.4) at 0.2 / sqrt2
    w = [[0, 0], [0.5, 0.1], [0.9, 0.5], [1.0, 0.9], [1, 1]]
    v = check_path(MAP, w, None, SPEC)
    assert v.feasible, v.reason
    # Euclidean length by hand: sqrt(.26) + sqrt(.32) + sqrt(.17) + 0.1
    assert v.length == pytest.approx(math.sqrt(0.26) + math.sqrt(0.32) + math.sqrt(0.17) + 0.1)
    assert check_path(MAP, w, v.length, SPEC).feasible


def test_a_waypoint_inside_the_obstacle_is_rejected():
    w = [[0, 0], [0.25, 0.25], [0.5, 0.5], [0.75, 0.75], [1, 1]]
    v = check_path(MAP, w, None, SPEC)
    assert not v.feasible and "segment 1" in v.reason and "obstacle 0" in v.reason  # it enters at (0.4, 0.4)


def test_a_segment_through_the_obstacle_is_refused():
    # waypoints (0.35, 0.65) and (0.65, 0.35) both lie outside the square, the segment between
    # them passes its corners (0.4, 0.6) and (0.6, 0.4) and its centre
    w = [[0, 0], [0.1, 0.4], [0.35, 0.65], [0.65, 0.35], [0.85, 0.65], [1, 1]]
    spec = P.PlanSpec(waypoints=5, sigma2=1e-8)  # moves up to 0.42 per axis
    v = check_path(MAP, w, None, spec)
    assert not v.feasible and v.reason.startswith("segment 2 passes 0.000000 from obstacle 0")


def test_a_wrong_cost_a_wrong_end_and_a_too_long_move_are_rejected():
    w = [[0, 0], [0.5, 0.1], [0.9, 0.5], [1.0, 0.9], [1, 1]]
    length = math.sqrt(0.26) + math.sqrt(0.32) + math.sqrt(0.17) + 0.1
    assert "cost" in check_path(MAP, w, length - 0.01, SPEC).reason
    assert "goal" in check_path(MAP, w[:-1] + [[1, 0.99]], None, SPEC).reason
    assert "start" in check_path(MAP, [[0.01, 0]] + w[1:], None, SPEC).reason
    far = [[0, 0], [0.6, 0.0], [0.9, 0.5], [1.0, 0.9], [1, 1]]  # 0.6 > 0.53 on x
    assert "move 0" in check_path(MAP, far, None, SPEC).reason
    assert "waypoints" in check_path(MAP, w[:3], 1.0, SPEC).reason


def test_a_segment_within_its_margin_is_rejected():
    # (0.65, 0.5) is 0.05 right of the square, and segment 1 from (0.52, 0.1) passes the corner
    # (0.6, 0.4) at |0.08 * 0.4 - 0.3 * 0.13| / |(0.13, 0.4)| = 0.007 / 0.420595 = 0.016643: fine with
    # margins under 0.001, refused once segment 1's margin is Phi^-1(1 - 0.005 / 4) sqrt(2e-3) = 0.135
    w = [[0, 0], [0.52, 0.1], [0.65, 0.5], [0.9, 0.8], [1, 1]]
    assert check_path(MAP, w, None, SPEC).feasible
    wide = P.PlanSpec(waypoints=4, sigma2=1e-3)
    v = check_path(MAP, w, None, wide)
    assert not v.feasible and v.reason.startswith("segment 1 passes 0.016643 from obstacle 0, under its margin 0.135")


def test_linear_length_by_hand():
    # a move along 0 degrees is one of the 50 directions: exact; a 45-degree move of length L is
    # measured by the nearest direction (7.2 * 6 = 43.2 degrees): L cos(1.8 degrees)
    spec = P.PlanSpec(waypoints=2)
    assert P.linear_length([[0, 0], [0.3, 0], [0.3, 0]], spec) == pytest.approx(0.3)
    assert P.linear_length([[0, 0], [0.5, 0.5], [1, 1]], spec) == pytest.approx(math.sqrt(2) * math.cos(math.radians(1.8)))


def test_maps_are_deterministic_cached_and_obstacles_are_rectangles(tmp_path):
    sizes = ins.SplitSizes(0, 0, 0, 2)  # each map costs a witness solve (path.make_map)
    paths = P.make_path_instances(tmp_path / "a", "code", 3, sizes, P.PlanSpec(waypoints=8))
    again = P.make_path_instances(tmp_path / "b", "code", 3, sizes, P.PlanSpec(waypoints=8))
    for p, q in zip(paths["test"], again["test"]):
        assert p.read_text() == q.read_text()
    m = json.loads(paths["test"][1].read_text())
    assert m["name"] == "test_001" and m["start"] == [0, 0] and m["goal"] == [1, 1]
    for ob in m["obstacles"]:
        sides = [math.dist(ob[i], ob[(i + 1) % 4]) for i in range(4)]
        assert sides == pytest.approx([0.075] * 4)  # the code's squares
        assert math.dist(ob[0], ob[2]) == pytest.approx(0.075 * math.sqrt(2))  # right angles
        centre = [sum(c[0] for c in ob) / 4, sum(c[1] for c in ob) / 4]
        assert math.dist(centre, (1, 1)) >= 0.2 and math.dist(centre, (0, 0)) >= 0.2
    other = P.make_path_instances(tmp_path / "c", "code", 4, ins.SplitSizes(0, 0, 0, 1), P.PlanSpec(waypoints=8))
    assert other["test"][0].read_text() != paths["test"][0].read_text()


def test_straight_line_blocked_by_hand():
    assert P.straight_blocked(MAP)  # the diagonal enters and leaves the square through its corners
    assert P.segment_hits([0.5, 0.0], [0.5, 1.0], SQUARE) and not P.segment_hits([0.3, 0.0], [0.3, 1.0], SQUARE)
    assert P.segment_hits([0.4, 0.0], [0.4, 1.0], SQUARE)  # along an edge: touching counts
    off = {**MAP, "obstacles": [[[0.6, 0.1], [0.7, 0.1], [0.7, 0.2], [0.6, 0.2]]]}
    assert not P.straight_blocked(off)
