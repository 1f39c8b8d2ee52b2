"""Path-planning benchmark (``make bench-path``): the learned node selector's cost on both views.

``results/bench/nodesel_path.csv`` (view, selector, instance, nodes, seconds, cost): SCIP's default
node selection and the RankNet selector (policy mode, trained by DAgger on separate maps) on the
same "code" maps (18 squares, 20 waypoints) at each view's node budget (MILP 500, QCQP 5000), and
their nodes per second. Every path is checked by ``path_check.check_path`` before it is written.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import torch as th

from copier_run.combinatorial import instances as ins
from copier_run.combinatorial import nodesel, path, path_check, path_models as pm


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_path", description=__doc__.splitlines()[0])
    p.add_argument("--maps", type=int, default=5, help="benchmark maps")
    p.add_argument("--train", type=int, default=3, help="DAgger training maps")
    p.add_argument("--waypoints", type=int, default=20)
    p.add_argument("--out", type=Path, default=Path("results/bench"))
    a = p.parse_args(argv)
    th.set_num_threads(1)
    spec = path.PlanSpec(waypoints=a.waypoints)
    gen = path.MAP_SPECS["code"]
    # benchmark and training maps from the generator's test and labelled streams of seed 1000
    # (not the reproduction's instance set): maps whose straight line is blocked
    def maps(split, n):
        out, i = [], 0
        while len(out) < n:
            m = path.make_map(ins.instance_seed(1000, split, i), gen, spec, f"{split}_{i:03d}")
            if path.straight_blocked(m):
                out.append(m)
            i += 1
        return out

    train, bench = maps("labelled", a.train), maps("test", a.maps)
    views = {
        "milp": (500, lambda m: pm.build_milp(m, spec)[0], None),
        "qcqp": (5000, lambda m: pm.build_qcqp(m, spec)[0], pm.QcqpFeatures(spec)),
    }
    rows = []
    for view, (budget, build, extra) in views.items():
        targets = []
        for m in train:
            s = pm.solve_milp_scip(m, spec, node_budget=2000)
            targets.append(pm.milp_target(m, s.waypoints, spec) if view == "milp" else pm.qcqp_target(s.waypoints, spec))
        out = nodesel.dagger([lambda m=m: build(m) for m in train], targets, budget, passes=2, extra_features=extra)
        if out is None:
            raise SystemExit(f"bench_path: every {view} training solve ended at the root; use more or harder maps")
        for m in bench:
            for name in ("scip_default", "ranknet"):
                sel = nodesel.RankedNodesel("policy", ranknet=out.ranknet, extra_features=extra) if name == "ranknet" else None
                res = nodesel.solve_with_selector(build(m), sel, budget, 0)
                cost = None
                if res.assignment is not None:
                    w = pm.assignment_to_waypoints(res.assignment, spec)
                    cost = path.linear_length(w, spec)
                    verdict = path_check.check_path(m, w, None, spec)
                    assert verdict.feasible, f"{view} {name} {m['name']}: {verdict.reason}"
                rows.append({"view": view, "selector": name, "instance": m["name"], "nodes": res.nodes,
                             "seconds": round(res.seconds, 4), "cost": cost})
        rate = {s: sum(r["nodes"] for r in rows if r["selector"] == s and r["view"] == view)
                / sum(r["seconds"] for r in rows if r["selector"] == s and r["view"] == view)
                for s in ("scip_default", "ranknet")}
        print(f"{view}: nodes/s scip_default {rate['scip_default']:.1f}, ranknet {rate['ranknet']:.1f} "
              f"(ratio {rate['ranknet'] / rate['scip_default']:.2f})")
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "nodesel_path.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
