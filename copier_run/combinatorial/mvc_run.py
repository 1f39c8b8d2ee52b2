"""Minimum vertex cover co-training (Algorithm 2 with a graph view and an ILP view): the MVC family.

The run itself (rounds, records, resume) is :mod:`experiment`; this module says what MVC's
instances (Erdos-Renyi graphs of ``env.scale``), labels (SCIP's best cover within
``env.label_time_limit``; a test graph's best-known objective within ``env.best_time_limit``, each
with the gap SCIP proved), views (``graph``: S2V-DQN, ``ilp``: learned node selection), baselines
(``scip``, ``approx``, ``gurobi``) and solution files (``{"graph", "method", "cover",
"objective"}``, every cover checked by ``mvc.check_cover``) are.
"""

from __future__ import annotations

import math
from pathlib import Path

from copier_run.combinatorial import instances as instlib
from copier_run.combinatorial import mvc
from copier_run.combinatorial.cotrain import Result
from copier_run.combinatorial.experiment import CombPlan, check_common, check_ranknet
from copier_run.combinatorial.mvc_views import Graph, GraphView, IlpView, gurobi, scip_default, two_approx
from copier_run.errors import ConfigError

COLUMNS = ["round", "split", "graph", "method", "objective", "nodes", "seconds", "gap"]
#: what each run method trains, and how its views are taught
METHODS = {
    "copier": (("graph", "ilp"), "cotrain"),
    "single": (("graph", "ilp"), "none"),
    "retrospective": (("ilp",), "self"),
    "scip": ((), "none"),
    "approx": ((), "none"),
    "gurobi": ((), "none"),
}


def make_mvc_plan(cfg) -> CombPlan:
    env = cfg.env
    method = cfg.method.value
    if method not in METHODS:
        raise ConfigError("method", method, f"does not apply to env=mvc; choose one of {', '.join(METHODS)}")
    if env.scale not in mvc.SCALES:
        raise ConfigError("env.scale", env.scale, f"choose one of {', '.join(mvc.SCALES)}")
    if not 1 <= env.node_budget <= 10**7:
        raise ConfigError("env.node_budget", env.node_budget, "must lie in [1, 10000000]")
    check_common(cfg, "graph")
    if not 0 < env.edge_p <= 1:
        raise ConfigError("env.edge_p", env.edge_p, "must lie in (0, 1]")
    if not math.isfinite(cfg.lam) or cfg.lam < 0:
        raise ConfigError("lam", cfg.lam, "must be a finite number >= 0")
    gl, il = cfg.graph_learner, cfg.ilp_learner
    if gl is None or il is None:
        raise ConfigError("graph_learner" if gl is None else "ilp_learner", None, "env=mvc needs both learners")
    for key, lo, hi in (("embed_dim", 1, 4096), ("rounds", 1, 50), ("batch_size", 1, 10**6), ("n_step", 1, 1000),
                        ("target_every", 1, 10**9), ("eps_steps", 1, 10**9), ("steps_per_round", 0, 10**9),
                        ("bc_epochs", 0, 10**6)):
        if not lo <= gl[key] <= hi:
            raise ConfigError(f"graph_learner.{key}", gl[key], f"must lie in [{lo}, {hi}]")
    for key in ("learning_rate", "margin", "demo_c", "demo_decay", "eps_start", "eps_end"):
        if not math.isfinite(gl[key]) or gl[key] < 0 or (key == "learning_rate" and gl[key] == 0):
            raise ConfigError(f"graph_learner.{key}", gl[key], "must be a finite number > 0" if key == "learning_rate" else "must be a finite number >= 0")
    check_ranknet("ilp_learner", il)
    stem = Path(cfg.results_dir) / "mvc" / env.scale / method / f"seed_{cfg.seed}"
    data = Path(env.data_dir) / env.scale / f"instances_{env.instance_seed}"
    return CombPlan(cfg, stem, data, MVC)


# --------------------------------------------------------------------------------------- the family


def labels(graphs: list[Graph], time_limit: float, seed: int, jobs: int = 1) -> list[tuple[Graph, list[int], dict]]:
    """(graph, cover, label) per graph: SCIP's best cover within the limit (cached beside the graph).

    Missing labels are solved in ``jobs`` processes at once (one single-threaded SCIP each); every
    graph has its own label file, so the processes never write the same file.
    """
    missing = [g.path for g in graphs if not mvc.label_is_current(mvc.label_path(g.path), time_limit)]
    if jobs > 1 and len(missing) > 1:
        from joblib import Parallel, delayed

        Parallel(n_jobs=jobs)(delayed(mvc.label_graphs)([p], time_limit, seed) for p in missing)
    mvc.label_graphs([g.path for g in graphs], time_limit, seed)  # re-checks every label, solves none left
    out = []
    for g in graphs:
        lab = mvc.read_label(mvc.label_path(g.path), g.G)
        out.append((g, lab["cover"], lab))
    return out


class MvcProblem:
    family = "mvc"
    columns = COLUMNS
    methods = METHODS

    def instances(self, plan: CombPlan) -> dict[str, list[Graph]]:
        env = plan.cfg.env
        sizes = instlib.SplitSizes(env.sizes.labelled, env.sizes.unlabelled, env.sizes.validation, env.sizes.test)
        paths = mvc.make_mvc_instances(plan.data, env.scale, env.instance_seed, sizes)
        return {split: [Graph.read(p) for p in ps] for split, ps in paths.items()}

    def labels(self, plan: CombPlan, split: str, graphs: list[Graph]) -> list[tuple[Graph, Result]]:
        env = plan.cfg.env
        limit = env.best_time_limit if split == "test" else env.label_time_limit
        return [(g, Result(g.name, "label", float(lab["objective"]), lab["cover"]))
                for g, _, lab in labels(graphs, limit, 0, env.label_jobs)]

    def view(self, plan: CombPlan, name: str):
        cfg = plan.cfg
        if name == "graph":
            gl = cfg.graph_learner
            return GraphView(gl, cfg.seed, gl.steps_per_round, gl.bc_epochs)
        return IlpView(cfg.ilp_learner, cfg.seed, cfg.env.node_budget)

    def baseline(self, plan: CombPlan, g: Graph) -> Result:
        cfg = plan.cfg
        method = cfg.method.value
        if method == "scip":
            return scip_default(g, cfg.env.node_budget, cfg.seed)
        if method == "approx":
            return two_approx(g)
        return gurobi(g, cfg.env.node_budget, cfg.seed)

    def write_solution(self, plan: CombPlan, path: Path, g: Graph, r: Result) -> None:
        if r.feasible:  # an MVC solve without a cover is solved again on resume
            mvc.write_solution(path, g.name, r.method, g.G, r.solution, extra={"nodes": r.nodes, "seconds": r.seconds})

    def read_solution(self, plan: CombPlan, path: Path, g: Graph, method: str) -> Result:
        d = mvc.read_solution(path, g.G)  # InvalidSolution is a ValueError: the run refuses the file
        return Result(g.name, method, float(d["objective"]), d["cover"], d.get("nodes", 0), d.get("seconds", 0.0))

    def row(self, r: Result, rnd: int, split: str, best: dict[str, float]) -> dict:
        b = best.get(r.instance)
        gap = (r.objective - b) / b if r.feasible and b else float("nan")
        return {"round": rnd, "split": split, "graph": r.instance, "method": r.method,
                "objective": r.objective if r.feasible else float("nan"), "nodes": r.nodes,
                "seconds": round(r.seconds, 4), "gap": gap}


MVC = MvcProblem()
