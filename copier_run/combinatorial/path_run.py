"""Risk-aware path planning co-training (Algorithm 2, IL + IL): the path-planning family.

The run itself (rounds, records, resume) is :mod:`experiment`; this module says what the family's
instances (maps of ``env.maps``), labels (SCIP's best MILP path within ``env.label_time_limit``
CPU seconds), views (``milp`` and ``qcqp``, both learning SCIP node selection), baselines
(SCIP's own node selection: ``scip`` on the MILP at the MILP's budget, ``scip_qcqp`` on the QCQP
at the QCQP's budget, ``scip_sum`` on the MILP at both views' budgets added, the nodes CoPiEr
Final spends; ``gurobi`` on the MILP at the MILP's budget) and solution files are. A solution file
is ``{"map", "method", "waypoints", "cost", ...}``; every path is judged by
``path_check.check_path`` (the one definition of a feasible path, exact geometry on the true
rectangles, independent of both formulations) before it is written or read back, and its cost is
the checker's length. A path that fails is recorded as infeasible with the reason (its waypoints
are not written): it cannot win an exchange (``cotrain.better`` ranks an infeasible result
last), teach a view or be part of Final.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from copier_run.combinatorial import instances as instlib
from copier_run.combinatorial import path as pathlib_
from copier_run.combinatorial import path_check
from copier_run.combinatorial.bnb_view import BnbView
from copier_run.combinatorial.cotrain import Result
from copier_run.combinatorial.experiment import CombPlan, check_common, check_ranknet
from copier_run.errors import ConfigError, RunError

COLUMNS = ["round", "split", "map", "method", "objective", "nodes", "seconds", "gap"]
#: what each run method trains, and how its views are taught
METHODS = {
    "copier": (("milp", "qcqp"), "cotrain"),
    "single": (("milp", "qcqp"), "none"),  # MILP (DAgger), QCQP (DAgger)
    "retrospective": (("milp", "qcqp"), "self"),  # each view imitating its own best paths
    "scip": ((), "none"),  # the solver on the MILP at the MILP's budget
    "scip_qcqp": ((), "none"),  # the solver on the QCQP at the QCQP's budget
    "scip_sum": ((), "none"),  # the solver on the MILP at both budgets added (CoPiEr Final's nodes)
    "gurobi": ((), "none"),
    "labels": ((), "labels"),  # the maps and their labels only (experiment.label_all)
}


@dataclass(frozen=True)
class Map:
    name: str
    path: Path
    m: dict

    @classmethod
    def read(cls, path: Path) -> "Map":
        m = pathlib_.read_map(path)
        return cls(Path(path).name.removesuffix(pathlib_.SUFFIX), Path(path), m)


def plan_spec(env) -> pathlib_.PlanSpec:
    return pathlib_.PlanSpec(waypoints=env.waypoints, directions=env.directions, sigma2=env.sigma2,
                             risk_bound=env.risk_bound)


def scale_name(env) -> str:
    """The records' scale folder: the generator and the number of waypoints, e.g. ``code_n20``."""
    return f"{env.maps}_n{env.waypoints}"


def make_path_plan(cfg) -> CombPlan:
    env = cfg.env
    method = cfg.method.value
    if method not in METHODS:
        raise ConfigError("method", method, f"does not apply to env=path_planning; choose one of {', '.join(METHODS)}")
    if env.maps not in pathlib_.MAP_SPECS:
        raise ConfigError("env.maps", env.maps, f"choose one of {', '.join(pathlib_.MAP_SPECS)}")
    for key, lo, hi in (("waypoints", 2, 200), ("directions", 4, 720), ("milp_node_budget", 1, 10**7),
                        ("qcqp_node_budget", 1, 10**7)):
        if not lo <= env[key] <= hi:
            raise ConfigError(f"env.{key}", env[key], f"must lie in [{lo}, {hi}]")
    check_common(cfg, "map")
    if not (math.isfinite(env.risk_bound) and 0 < env.risk_bound < 0.5):
        raise ConfigError("env.risk_bound", env.risk_bound, "must lie in (0, 0.5): the whole path's collision risk")
    for key, hi in (("sigma2", 1.0), ("big_m", 1e9)):
        if key == "big_m" and env[key] is None:  # each row's own tight M (path_models.build_milp)
            continue
        if not (math.isfinite(env[key]) and 0 < env[key] <= hi):
            raise ConfigError(f"env.{key}", env[key], f"must lie in (0, {hi:g}]")
    for name in ("milp_learner", "qcqp_learner"):
        check_ranknet(name, cfg[name])
    stem = Path(cfg.results_dir) / "path_planning" / scale_name(env) / method / f"seed_{cfg.seed}"
    data = Path(env.data_dir) / env.maps / f"instances_{env.instance_seed}"
    plan = CombPlan(cfg, stem, data, PATH)
    check_cache(plan)
    return plan


# -------------------------------------------------------------------------- the map and label cache


def split_sizes(env) -> instlib.SplitSizes:
    return instlib.SplitSizes(env.sizes.labelled, env.sizes.unlabelled, env.sizes.validation, env.sizes.test)


def read_map(path: Path) -> Map:
    """A cached map, its shape checked; a damaged file is a DamagedError naming it (deleted, it is generated again)."""
    try:
        return Map.read(path)
    except ValueError as exc:  # read_map names the file
        raise instlib.damaged(exc) from None


#: caches already checked in this process, by their files' stamps (the CLI plans each job twice)
_CHECKED: set = set()


def check_cache(plan: CombPlan) -> None:
    """The maps and this model's labels under ``plan.data``, as far as they exist, read and checked
    before a run writes anything: a damaged file is one line naming it (exit 1), not a traceback."""
    env = plan.cfg.env
    with instlib.as_run_errors(env.data_dir):
        cached = instlib.cached_instances(plan.data, split_sizes(env), pathlib_.SUFFIX, env.instance_seed,
                                          pathlib_.map_set_tag(env.maps, plan_spec(env)))
    maps = [p for found in cached.values() for _, p in found]
    label_of = {p: label_folder(plan) / (p.name.removesuffix(pathlib_.SUFFIX) + ".label.json") for p in maps}
    key = (label_folder(plan), instlib.stamp([q for p in maps for q in (p, label_of[p])]))
    if key in _CHECKED:
        return
    for p in maps:
        m = read_map(p)
        if label_of[p].exists():
            try:
                PATH.read_solution(plan, label_of[p], m, "label")
            except (ValueError, KeyError, TypeError, AttributeError) as exc:
                why = f"is not JSON ({exc})" if isinstance(exc, json.JSONDecodeError) else exc
                raise instlib.damaged(f"{label_of[p]}: {why}", "labelled again") from None
    _CHECKED.add(key)


# ------------------------------------------------------------------------------ paths, checked


def checked(inst: Map, method: str, waypoints, spec: pathlib_.PlanSpec, nodes: int, seconds: float,
            reason: str = "") -> Result:
    """A Result whose path passed `path_check.check_path`, its cost the checker's length; otherwise
    an infeasible one (no path, no cost) with the reason."""
    if waypoints is None:
        return Result(inst.name, method, None, None, nodes, seconds, {"reason": reason or "no feasible path found"})
    w = [[float(x), float(y)] for x, y in waypoints]
    verdict = path_check.check_path(inst.m, w, None, spec)
    if not verdict.feasible:
        return Result(inst.name, method, None, None, nodes, seconds, {"reason": verdict.reason})
    return Result(inst.name, method, verdict.length, w, nodes, seconds)


def _decoder(spec: pathlib_.PlanSpec):
    from copier_run.combinatorial import path_models as pm

    def decode(inst: Map, res, method: str) -> Result:
        if res.assignment is None:
            return checked(inst, method, None, spec, res.nodes, res.seconds)
        return checked(inst, method, pm.assignment_to_waypoints(res.assignment, spec), spec, res.nodes, res.seconds)

    return decode


def faces_hold(m: dict, waypoints, spec: pathlib_.PlanSpec, tol: float = 1e-6) -> bool:
    """Whether every segment has, for every obstacle, one face both its ends clear by their margins
    (the MILP's disjunction): true for any MILP path, false for a QCQP path that needs completing."""
    from copier_run.combinatorial import path_models as pm

    return all(slack >= -tol for _, slack in pm.best_faces(m, waypoints, spec).values())


# ------------------------------------------------------------------------------------- labels


def label_folder(plan: CombPlan) -> Path:
    """Labels depend on the planning model as well as the map: one folder per model."""
    env = plan.cfg.env
    big_m = "tight" if env.big_m is None else f"{env.big_m:g}"
    return plan.data / f"labels_n{env.waypoints}_d{env.directions}_s{env.sigma2:g}_risk{env.risk_bound:g}_m{big_m}"


def _label_one(map_path: str, out: str, spec_kwargs: dict, big_m: float | None, time_limit: float) -> None:
    """Solve one map's MILP with SCIP within `time_limit` CPU seconds and write its label (a worker)."""
    from copier_run.combinatorial import path_models as pm

    inst = Map.read(Path(map_path))
    spec = pathlib_.PlanSpec(**spec_kwargs)
    sol = pm.solve_milp_scip(inst.m, spec, node_budget=None, seed=0, time_limit=time_limit, big_m=big_m)
    r = checked(inst, "label", sol.waypoints, spec, sol.nodes, sol.seconds)
    record = {"map": inst.name, "method": "label", "waypoints": r.solution, "cost": r.objective,
              "reason": r.extra.get("reason", ""), "status": sol.status, "nodes": sol.nodes,
              "seconds": round(sol.seconds, 4),
              "time_limit": time_limit}
    instlib.atomic_write_text(Path(out), json.dumps(record) + "\n")


class PathProblem:
    family = "path_planning"
    columns = COLUMNS
    methods = METHODS

    def instances(self, plan: CombPlan) -> dict[str, list[Map]]:
        env = plan.cfg.env
        with instlib.as_run_errors(env.data_dir):  # the plan checked the cache; as it says, if it changed since
            paths = pathlib_.make_path_instances(plan.data, env.maps, env.instance_seed, split_sizes(env),
                                                 plan_spec(env))
        return {split: [read_map(p) for p in ps] for split, ps in paths.items()}

    def labels(self, plan: CombPlan, split: str, maps: list[Map]) -> list[tuple[Map, Result]]:
        """(map, label) of every map whose label found a feasible path (the others cannot teach)."""
        env = plan.cfg.env
        limit = env.best_time_limit if split == "test" else env.label_time_limit
        spec = plan_spec(env)
        folder = label_folder(plan)
        folder.mkdir(parents=True, exist_ok=True)
        out_of = {m.name: folder / f"{m.name}.label.json" for m in maps}

        def current(p: Path) -> bool:
            return p.exists() and json.loads(p.read_text()).get("time_limit") == limit

        todo = [m for m in maps if not current(out_of[m.name])]
        kwargs = {"waypoints": spec.waypoints, "directions": spec.directions, "sigma2": spec.sigma2,
                  "risk_bound": spec.risk_bound}
        if todo:
            from joblib import Parallel, delayed

            Parallel(n_jobs=min(env.label_jobs, len(todo)))(
                delayed(_label_one)(str(m.path), str(out_of[m.name]), kwargs, env.big_m, limit) for m in todo)
        out = []
        for m in maps:
            try:
                r = self.read_solution(plan, out_of[m.name], m, "label")
            except (ValueError, KeyError) as exc:
                raise RunError(f"{out_of[m.name]}: {exc}; delete the label to solve it again") from None
            if r.feasible:
                out.append((m, r))
        return out

    def view(self, plan: CombPlan, name: str):
        from copier_run.combinatorial import path_models as pm

        cfg, env = plan.cfg, plan.cfg.env
        spec, seed, big_m = plan_spec(env), cfg.seed, env.big_m
        if name == "milp":
            def milp_target(inst: Map, w) -> dict:
                # QCQP -> MILP: a face per (segment, obstacle); where no face holds at both ends (a
                # QCQP segment through an obstacle, or round a corner), SCIP completes the binaries
                # in a short solve guided by the oracle on that face choice, and the completed MILP
                # path is the target (path_models.complete_milp). A MILP path needs no completion.
                target = pm.milp_target(inst.m, w, spec)
                if not faces_hold(inst.m, w, spec):
                    done, _, _ = pm.complete_milp(inst.m, spec, target, env.milp_node_budget, seed, big_m=big_m)
                    if done is not None:
                        target = pm.milp_target(inst.m, done, spec)
                return target

            return BnbView("milp", cfg.milp_learner, seed, env.milp_node_budget,
                           build=lambda inst: pm.build_milp(inst.m, spec, seed, big_m=big_m)[0],
                           to_target=milp_target, decode=_decoder(spec))
        return BnbView("qcqp", cfg.qcqp_learner, seed, env.qcqp_node_budget,
                       build=lambda inst: pm.build_qcqp(inst.m, spec, seed)[0],
                       to_target=lambda inst, w: pm.qcqp_target(w, spec),
                       decode=_decoder(spec), extra_features=pm.QcqpFeatures(spec))

    def baseline(self, plan: CombPlan, inst: Map) -> Result:
        from copier_run.combinatorial import path_models as pm

        cfg, env = plan.cfg, plan.cfg.env
        spec, method = plan_spec(env), cfg.method.value
        if method == "scip_qcqp":
            sol = pm.solve_qcqp_scip(inst.m, spec, node_budget=env.qcqp_node_budget, seed=cfg.seed)
        else:
            solve = pm.gurobi_milp if method == "gurobi" else pm.solve_milp_scip
            budget = env.milp_node_budget + (env.qcqp_node_budget if method == "scip_sum" else 0)
            sol = solve(inst.m, spec, node_budget=budget, seed=cfg.seed, big_m=env.big_m)
        return checked(inst, method, sol.waypoints, spec, sol.nodes, sol.seconds)

    def write_solution(self, plan: CombPlan, path: Path, inst: Map, r: Result) -> None:
        record = {"map": inst.name, "method": r.method, "waypoints": r.solution, "cost": r.objective,
                  "nodes": r.nodes, "seconds": r.seconds, **r.extra}
        instlib.atomic_write_text(path, json.dumps(record) + "\n")

    def read_solution(self, plan: CombPlan, path: Path, inst: Map, method: str) -> Result:
        d = json.loads(Path(path).read_text())
        for key in ("map", "waypoints", "cost"):
            if key not in d:
                raise ValueError(f"no {key!r} key")
        if d["map"] != inst.name:
            raise ValueError(f"is for map {d['map']!r}, not {inst.name!r}")
        nodes, seconds = d.get("nodes", 0), d.get("seconds", 0.0)
        if d["cost"] is None:  # a recorded failure stays one
            return Result(inst.name, method, None, None, nodes, seconds, {"reason": d.get("reason", "")})
        spec = plan_spec(plan.cfg.env)
        verdict = path_check.check_path(inst.m, d["waypoints"], d["cost"], spec)
        if not verdict.feasible:
            raise ValueError(f"the path fails the check: {verdict.reason}")
        return Result(inst.name, method, float(d["cost"]), d["waypoints"], nodes, seconds)

    def row(self, r: Result, rnd: int, split: str, best: dict[str, float]) -> dict:
        b = best.get(r.instance)
        gap = (r.objective - b) / b if r.feasible and b else float("nan")
        return {"round": rnd, "split": split, "map": r.instance, "method": r.method,
                "objective": r.objective if r.feasible else float("nan"), "nodes": r.nodes,
                "seconds": round(r.seconds, 4), "gap": gap}


PATH = PathProblem()
