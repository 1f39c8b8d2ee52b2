"""Tests of the path-planning views (copier_run.combinatorial.path_models).

Paths are judged by path_check.check_path (exact geometry, independent of both formulations); expected
costs, sides and feature vectors are derived by hand in the comments, never taken from the code
under test. Small models only (N = 6-8 waypoints, 1-3 axis-aligned obstacles).
"""

import math
import re

import numpy as np
import pytest
from pyscipopt import SCIP_PARAMSETTING

from copier_run.combinatorial import nodesel, path
from copier_run.combinatorial.path_check import check_path
from copier_run.combinatorial import path_models as pm

SPEC = path.PlanSpec(waypoints=8)


def box(x0, y0, x1, y1):
    """An axis-aligned rectangle, corners counter-clockwise from the lower left."""
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def hand_faces(x0, y0, x1, y1):
    """The faces of box() by hand, in its edge order (bottom, right, top, left): (h, b), outside is h.p > b."""
    return [((0, -1), -y0), ((1, 0), x1), ((0, 1), y1), ((-1, 0), -x0)]


# One obstacle across the diagonal, centred at (0.5, 0.45), i.e. below the line y = x. Its corner
# nearest the diagonal above is (0.35, 0.6), |y - x| / sqrt2 = 0.177 from it; below, (0.65, 0.3) is
# 0.247 away, so the short detour passes above (y - x > 0 where the path crosses x + y = 0.95).
# The circle (centre (0.5, 0.45), radius 0.212) reaches 0.212 - 0.035 = 0.177 above the diagonal
# and 0.212 + 0.035 = 0.247 below it: the same side, for the same reason (the QCQP's inflation of
# the radius is the same all round).
ONE = {"name": "one", "start": [0, 0], "goal": [1, 1], "obstacles": [box(0.35, 0.3, 0.65, 0.6)]}
THREE = {"name": "three", "start": [0, 0], "goal": [1, 1], "obstacles": [
    box(0.35, 0.3, 0.65, 0.6), box(0.15, 0.45, 0.3, 0.6), box(0.6, 0.7, 0.75, 0.85)]}
FREE = {"name": "free", "start": [0, 0], "goal": [1, 1], "obstacles": []}


def side_at(waypoints, level):
    """y - x where the path first crosses the anti-diagonal x + y = level (linear interpolation)."""
    w = np.asarray(waypoints)
    s = w.sum(axis=1)
    k = int(np.argmax(s >= level)) - 1
    t = (level - s[k]) / (s[k + 1] - s[k])
    p = w[k] + t * (w[k + 1] - w[k])
    return p[1] - p[0]


def test_one_obstacle_both_views_feasible_and_pass_on_the_same_side():
    milp = pm.solve_milp_scip(ONE, SPEC, None)
    qcqp = pm.solve_qcqp_scip(ONE, SPEC, None)
    for s in (milp, qcqp):
        check = check_path(ONE, s.waypoints, None, SPEC)
        assert check.feasible, check.reason  # every segment clear of the rectangle by its margin
        assert side_at(s.waypoints, 0.95) > 0.0  # above the centre's y - x = -0.05, see ONE
    # the MILP path avoids the rectangle between waypoints too, so it passes above its corner (0.35, 0.6)
    assert side_at(milp.waypoints, 0.95) >= 0.25 - 1e-6
    # both views cost more than the obstacle-free optimum sqrt2 cos(pi/100) (see the FREE test)
    assert min(milp.cost, qcqp.cost) > math.sqrt(2) * math.cos(math.pi / 100) + 1e-3


def test_milp_objective_is_the_linearised_length_of_its_waypoints():
    model, info = pm.build_milp(THREE, SPEC)
    model.optimize()
    w = pm.waypoints_of(model)
    assert model.getObjVal() == pytest.approx(path.linear_length(w, SPEC), abs=1e-6)
    assert w[0] == pytest.approx([0, 0]) and w[-1] == pytest.approx([1, 1])
    # 8 segments x 3 obstacles x 4 faces; columns = 18 x/y + 8 d + 96 z; rows = 8 x (2 moves + 50
    # lengths) + 24 (one face per pair) + 96 x 2 (both endpoints per binary)
    assert info["binaries"] == 96
    assert info["columns"] == 18 + 8 + 96
    assert info["rows"] == 8 * 52 + 24 + 192


def test_obstacle_free_cost_is_the_straight_lines_linearised_length():
    # The 50 directions t_s = 2 pi s / 50 miss 45 degrees: the nearest are 43.2 and 50.4 degrees, so
    # the linearised length of (1, 1) is sqrt2 cos(1.8 deg) = sqrt2 cos(pi / 100). It is a norm (50 is
    # even: opposite directions are included), so by the triangle inequality no path is shorter.
    spec = path.PlanSpec(waypoints=6)
    want = math.sqrt(2) * math.cos(math.pi / 100)
    for solve in (pm.solve_milp_scip, pm.solve_qcqp_scip):
        s = solve(FREE, spec, None)
        assert s.cost == pytest.approx(want, abs=1e-6)
        assert check_path(FREE, s.waypoints, None, spec).feasible


def test_faces_are_outward_unit_normals_for_either_orientation():
    for corners in (box(0.2, 0.3, 0.5, 0.4), box(0.2, 0.3, 0.5, 0.4)[::-1]):
        got = pm.faces(corners)
        want = hand_faces(0.2, 0.3, 0.5, 0.4)
        if corners[0] != [0.2, 0.3]:
            # clockwise corners (0.2,0.4),(0.5,0.4),(0.5,0.3),(0.2,0.3): edges top, right, bottom, left
            want = [want[2], want[1], want[0], want[3]]
        for (h, b), (wh, wb) in zip(got, want):
            assert h == pytest.approx(wh) and b == pytest.approx(wb)
    # a rotated square from the generator: every corner on or inside every face, the centre strictly inside
    ob = path.draw_map(np.random.default_rng(3), path.MAP_SPECS["code"])["obstacles"][0]
    c = np.mean(ob, axis=0)
    for h, b in pm.faces(ob):
        assert np.linalg.norm(h) == pytest.approx(1.0)
        assert max(h @ np.asarray(p) for p in ob) == pytest.approx(b)
        assert h @ c < b - 0.03  # half the side (0.0375) inside each face


def test_milp_target_round_trip_gives_satisfied_faces_and_a_feasible_assignment():
    model, _ = pm.build_milp(THREE, SPEC)
    model.optimize()
    w = pm.waypoints_of(model)
    target = pm.milp_target(THREE, w, SPEC)
    assert pm.assignment_to_waypoints(target, SPEC) == w  # the waypoint values come back unchanged
    for i, ob in enumerate(THREE["obstacles"]):
        hf = hand_faces(*ob[0], *ob[2])
        for k in range(SPEC.waypoints):
            z = [target[f"z_{k}_{i}_{f}"] for f in range(4)]
            assert sorted(z) == [0.0, 0.0, 0.0, 1.0]
            (hx, hy), b = hf[z.index(1.0)]
            for j in (k, k + 1):  # both ends beyond the chosen face by the segment's margin
                assert hx * w[j][0] + hy * w[j][1] >= b + SPEC.margin(k, 3) - 1e-6
    # SCIP itself accepts the assignment (with d_k = each segment's linearised length)
    fresh, _ = pm.build_milp(THREE, SPEC)
    sol = fresh.createSol()
    values = {**target, **{f"d_{k}": path.linear_length(w[k:k + 2], SPEC) for k in range(SPEC.waypoints)}}
    for v in fresh.getVars():
        fresh.setSolVal(sol, v, values[v.name])
    assert fresh.checkSol(sol, original=True)
    assert pm.qcqp_target(w, SPEC) == {n: v for n, v in target.items() if n[0] in "xy"}


def test_complete_milp_turns_a_qcqp_path_beyond_no_single_face_into_a_feasible_milp_path():
    q = pm.solve_qcqp_scip(THREE, SPEC, None)
    assert check_path(THREE, q.waypoints, None, SPEC).feasible
    # some segment of the QCQP path rounds a corner beyond no single face: the exchange has work to do
    assert min(slack for _, slack in pm.best_faces(THREE, q.waypoints, SPEC).values()) < -1e-6
    w, cost, nodes = pm.complete_milp(THREE, SPEC, pm.milp_target(THREE, q.waypoints, SPEC), node_budget=50)
    check = check_path(THREE, w, None, SPEC)
    assert check.feasible, check.reason
    assert min(slack for _, slack in pm.best_faces(THREE, w, SPEC).values()) >= -1e-6  # a MILP path
    assert nodes <= 50


def plain(model):
    """No presolve, heuristics or cuts, and most-infeasible branching instead of strong branching
    (which finds solutions by itself): the tree has to find the path (tests only)."""
    model.setPresolve(SCIP_PARAMSETTING.OFF)
    model.setHeuristics(SCIP_PARAMSETTING.OFF)
    model.setSeparating(SCIP_PARAMSETTING.OFF)
    model.setParam("branching/mostinf/priority", 10**6)
    return model


def test_oracle_reaches_the_targets_objective_within_a_small_budget():
    best = pm.solve_milp_scip(THREE, SPEC, None)
    target = pm.milp_target(THREE, best.waypoints, SPEC)
    model, _ = pm.build_milp(THREE, SPEC)
    sel = nodesel.RankedNodesel("oracle", target=target)
    res = nodesel.solve_with_selector(plain(model), sel, node_budget=20)
    assert res.objective is not None and res.objective <= best.cost + 1e-6
    assert sel.n_oracle_choices > 0
    # SCIP's own node selection at the same budget has not found the optimum yet (so the target
    # steered; measured with the pinned SCIP 10 before the margins became the total risk's share).
    model, _ = pm.build_milp(THREE, SPEC)
    default = nodesel.solve_with_selector(plain(model), None, node_budget=20)
    assert default.objective is None or default.objective > best.cost + 1e-3


class _Var:
    def __init__(self, name):
        self.name = name


class _Node:
    """A mock SCIP node: getParentBranchings gives ([vars], [bounds], [types]) or None at the root."""

    def __init__(self, number, parent=None, branchings=()):
        self.number, self.parent = number, parent
        self.b = None if parent is None else ([_Var(n) for n, _, _ in branchings],
                                              [v for _, v, _ in branchings], [t for _, _, t in branchings])

    def getParentBranchings(self):
        return self.b

    def getParent(self):
        return self.parent

    def getNumber(self):
        return self.number


LOWER, UPPER = 0, 1


def test_qcqp_features_on_a_hand_made_tree():
    # The waypoints' domain is [-0.25, 1.25]: a bound v is reported as (v + 0.25) / 1.5.
    assert (pm.LO, pm.HI) == (-0.25, 1.25)
    feat = pm.QcqpFeatures(path.PlanSpec(waypoints=4))  # free waypoints 1, 2, 3: 12 numbers
    root = _Node(1)
    a = _Node(2, root, [("t_x_1", 0.2, LOWER)])
    b = _Node(3, a, [("t_y_2", 0.65, UPPER), ("t_z_0_0_1", 1.0, LOWER), ("t_d_1", 0.5, UPPER)])
    c = _Node(4, b, [("t_x_1", 0.5, LOWER), ("t_x_3", 0.35, UPPER)])
    d = _Node(5, c, [("t_x_1", 0.05, LOWER), ("t_y_2", 0.8, UPPER), ("t_y_3", -0.4, LOWER), ("t_x_4", 0.9, UPPER)])
    # layout per waypoint: [lower x, upper x, lower y, upper y]
    assert feat(root).tolist() == [0, 1, 0, 1] * 3
    # b: x_1 >= 0.2 -> 0.45 / 1.5 = 0.3; y_2 <= 0.65 -> 0.9 / 1.5 = 0.6; z and d are not state variables
    assert feat(b) == pytest.approx([0.3, 1, 0, 1, 0, 1, 0, 0.6, 0, 1, 0, 1])
    # d: x_1 >= max(0.2, 0.5, 0.05) = 0.5 -> 0.5; y_2 <= min(0.65, 0.8) -> 0.6; x_3 <= 0.35 -> 0.4;
    # y_3 >= -0.4 is below the domain: clipped to 0; x_4 is the goal (fixed, not a feature)
    assert feat(d) == pytest.approx([0.5, 1, 0, 1, 0, 1, 0, 0.6, 0, 0.4, 0, 1])


def test_qcqp_spatial_branching_names_the_state_variables():
    q = pm.solve_qcqp_scip(THREE, SPEC, None)
    feat = pm.QcqpFeatures(SPEC)
    names, vectors = set(), []

    def record(node):
        names.update(pm.branched_names(node))
        vectors.append(feat(node))
        return vectors[-1]

    model, _ = pm.build_qcqp(THREE, SPEC)
    sel = nodesel.RankedNodesel("oracle", target=pm.qcqp_target(q.waypoints, SPEC), extra_features=record)
    res = nodesel.solve_with_selector(model, sel, node_budget=300)
    assert res.nodes > 1 and names  # SCIP branched, and on named variables
    assert all(re.fullmatch(r"t_[xy]_[1-7]", n) for n in names), names  # only on free waypoints' x/y
    v = np.array(vectors)
    assert v.shape[1] == 4 * 7 and (v[:, 0::2] <= v[:, 1::2]).all()  # lower <= upper per variable
    assert (v != np.tile([0, 1, 0, 1], 7)).any()
    assert sel.examples().good.shape[1] == nodesel.N_FEATURES + 28  # the hook's numbers reach the pairs


def test_gurobi_matches_scip_on_a_small_map_and_refuses_a_large_one():
    pytest.importorskip("gurobipy")
    scip = pm.solve_milp_scip(THREE, SPEC, None)
    g = pm.gurobi_milp(THREE, SPEC, node_budget=10_000)
    assert check_path(THREE, g.waypoints, None, SPEC).feasible
    assert g.cost == pytest.approx(scip.cost, abs=1e-5)  # both optimal
    big = {**path.draw_map(np.random.default_rng(0), path.MAP_SPECS["code"]), "name": "big"}
    with pytest.raises(pm.DoesNotFit, match="big: .* exceed the gurobipy licence"):
        pm.gurobi_milp(big, path.PlanSpec(waypoints=20), node_budget=1)


def test_qcqp_has_no_path_when_the_goal_is_inside_an_inflated_circle():
    # the box's circle has radius 0.05 sqrt2 = 0.0707 round (0.9, 0.9), 0.1414 from the goal, which is
    # already under the radius plus the last segment's margin, Phi^-1(1 - 0.005 / 8) sqrt(8e-4) = 0.0913
    m = {"name": "blocked", "start": [0, 0], "goal": [1, 1], "obstacles": [box(0.85, 0.85, 0.95, 0.95)]}
    assert SPEC.margin(7, 1) > 0.1414 - 0.0707
    s = pm.solve_qcqp_scip(m, SPEC, None)
    assert s.waypoints is None and s.cost is None
