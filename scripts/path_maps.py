"""Path-planning maps and models, measured: how hard the two map generators and the two views are.

Per generator in path.MAP_SPECS (default: appendix, code), over the first --maps test maps of --seed
(path.make_map(instances.instance_seed(seed, "test", i), spec, PlanSpec(waypoints=--waypoints))):

* ``record=size`` rows, one per (map, N in --sizes): whether the straight line is blocked, the
  number of obstacles, the MILP's binaries / rows / columns (SCIP's counts of the built model);
* ``record=solve`` rows, one per (map, view) for the first --solve-maps maps whose straight line is
  blocked: SCIP's default node selection on the MILP (budget --milp-budget) and on the QCQP (budget
  --qcqp-budget) at N = --waypoints, each under --time-limit seconds; nodes, seconds, SCIP status,
  cost (the linearised length of the best path), the objective's slack over that cost, and
  path_check.check_path's verdict (feasible, reason) and the path's Euclidean length.

Writes one tidy CSV (--out) and prints a short summary.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pandas as pd

from copier_run.combinatorial import instances, nodesel, path
from copier_run.combinatorial import path_check
from copier_run.combinatorial import path_models as pm


def solve_row(m: dict, view: str, spec: path.PlanSpec, budget: int, time_limit: float, seed: int) -> dict:
    row = {"record": "solve", "view": view, "N": spec.waypoints, "node_budget": budget}
    try:
        model, info = (pm.build_milp if view == "milp" else pm.build_qcqp)(m, spec, seed)
    except ValueError as exc:  # a QCQP whose goal is inside a circle: no path
        return {**row, "status": "unbuildable", "reason": str(exc)}
    model.setParam("limits/time", float(time_limit))
    res = nodesel.solve_with_selector(model, None, budget, seed)
    row.update(rows=info["rows"], columns=info["columns"], nodes=res.nodes, seconds=res.seconds, status=res.status)
    w = pm.waypoints_of(model)
    if w is None:
        return {**row, "feasible": False, "reason": "no solution"}
    cost = path.linear_length(w, spec)
    check = path_check.check_path(m, w, None, spec)
    return {**row, "cost": cost, "objective_slack": res.objective - cost, "feasible": check.feasible,
            "reason": check.reason, "euclidean_length": check.length}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="path_maps", description=__doc__.splitlines()[0])
    p.add_argument("--generators", nargs="+", default=["appendix", "code"], choices=sorted(path.MAP_SPECS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--maps", type=int, default=50)
    p.add_argument("--sizes", type=int, nargs="+", default=[10, 15, 20, 21], help="N for the MILP sizes")
    p.add_argument("--solve-maps", type=int, default=5, help="blocked maps solved per generator")
    p.add_argument("--waypoints", type=int, default=20, help="N of the solves")
    p.add_argument("--milp-budget", type=int, default=500)
    p.add_argument("--qcqp-budget", type=int, default=5000)
    p.add_argument("--time-limit", type=float, default=120.0, help="seconds per solve (a safety net)")
    p.add_argument("--out", type=Path, default=Path("results/path/path_maps.csv"))
    a = p.parse_args(argv)

    rows: list[dict] = []
    sizes: dict[tuple[int, int], dict] = {}  # the MILP's size depends on (obstacles, N) only
    for gen in a.generators:
        spec_map = path.MAP_SPECS[gen]
        solved = 0
        for i in range(a.maps):
            m = {**path.make_map(instances.instance_seed(a.seed, "test", i), spec_map,
                                  path.PlanSpec(waypoints=a.waypoints)), "name": f"test_{i:03d}"}
            base = {"generator": gen, "map": i, "obstacles": len(m["obstacles"]), "blocked": path.straight_blocked(m)}
            for n in a.sizes:
                key = (len(m["obstacles"]), n)
                if key not in sizes:
                    _, info = pm.build_milp(m, path.PlanSpec(waypoints=n))
                    sizes[key] = {k: info[k] for k in ("binaries", "rows", "columns")}
                rows.append({**base, "record": "size", "view": "milp", "N": n, **sizes[key]})
            if base["blocked"] and solved < a.solve_maps:
                solved += 1
                spec = path.PlanSpec(waypoints=a.waypoints)
                for view, budget in (("milp", a.milp_budget), ("qcqp", a.qcqp_budget)):
                    r = solve_row(m, view, spec, budget, a.time_limit, a.seed)
                    rows.append({**base, **r})
                    print(f"{gen} map {i} {view}: {r.get('status')} nodes={r.get('nodes')} "
                          f"{r.get('seconds', math.nan):.1f}s cost={r.get('cost', math.nan):.4f} "
                          f"feasible={r.get('feasible')} crossings={r.get('crossings')}", flush=True)

    d = pd.DataFrame(rows)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    d.to_csv(a.out, index=False)

    s = d[d.record == "size"]
    print(f"\nwrote {a.out} ({len(d)} rows)")
    per_map = s.drop_duplicates(["generator", "map"])
    print(per_map.groupby("generator").agg(maps=("map", "size"), blocked=("blocked", "mean"),
                                           obstacles_mean=("obstacles", "mean"), obstacles_min=("obstacles", "min"),
                                           obstacles_max=("obstacles", "max")).to_string())
    print(s.groupby(["generator", "N"])[["binaries", "rows", "columns"]].agg(["mean", "max"]).to_string())
    v = d[d.record == "solve"]
    if len(v):
        print(v.groupby(["generator", "view"]).agg(
            solves=("map", "size"), feasible=("feasible", "mean"),
            nodes_mean=("nodes", "mean"), seconds_mean=("seconds", "mean"), seconds_max=("seconds", "max"),
            cost_mean=("cost", "mean"), slack_max=("objective_slack", "max")).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
