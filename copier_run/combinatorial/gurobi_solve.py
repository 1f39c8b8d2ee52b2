"""Gurobi on a pyscipopt model: the optional baseline of both combinatorial families.

The model SCIP solves is written to an LP file and read back by gurobipy, so the two solvers are
given one formulation, never two that could drift apart. Single-threaded, seeded, and stopped at
the same node budget as SCIP. The registry's gurobipy carries a size-limited licence (about 2000
rows and columns): a larger model raises :class:`DoesNotFit`, and the caller skips that instance
with a line.
"""

from __future__ import annotations

import signal
import tempfile
import time
from pathlib import Path

from pyscipopt import Model

from copier_run.combinatorial.experiment import DoesNotFit
from copier_run.combinatorial.nodesel import SolveResult
from copier_run.interrupt import Interrupted


def solve(model: Model, node_budget: int, seed: int, name: str) -> SolveResult:
    """Gurobi on `model` within `node_budget` nodes (assignment keyed by the variables' names)."""
    import gurobipy as gp

    tick = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        lp = str(Path(d) / "model.lp")
        model.writeProblem(lp, verbose=False)
        with gp.Env(params={"OutputFlag": 0}) as env, gp.read(lp, env) as g:
            g.Params.Threads, g.Params.Seed, g.Params.NodeLimit = 1, seed, node_budget
            try:
                g.optimize()
            except gp.GurobiError as exc:
                if exc.errno == getattr(gp.GRB.Error, "SIZE_LIMIT_EXCEEDED", 10010):
                    raise DoesNotFit(f"{name}: {g.NumVars} columns x {g.NumConstrs} rows exceed the gurobipy licence") from None
                raise
            if g.Status == gp.GRB.INTERRUPTED:  # Gurobi caught Ctrl-C: its incumbent is no result
                raise Interrupted(signal.SIGINT)
            found = g.SolCount > 0
            assignment = {v.VarName: v.X for v in g.getVars()} if found else None
            objective = g.ObjVal if found else None
            nodes, status = int(g.NodeCount), str(g.Status)
    return SolveResult(assignment, objective, nodes, time.perf_counter() - tick, status)
