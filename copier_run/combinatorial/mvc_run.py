"""Minimum vertex cover co-training (Algorithm 2 with a graph view and an ILP view), with records.

A run (``copier-run env=mvc method=...``):

1. the instance set of ``env.scale`` is generated from ``env.instance_seed`` (or read from its
   cache under ``env.data_dir``); the labelled graphs get SCIP labels (``env.label_time_limit``),
   the validation graphs too (RankNet's early stopping), the test graphs a best-known objective
   (``env.best_time_limit``); each label records the gap SCIP proved;
2. round 0 pretrains each view on the labelled covers (behaviour cloning / DAgger);
3. rounds 1..``env.rounds`` each take the next batch of unlabelled graphs through
   :func:`cotrain.cotrain_round`: every view solves every graph; ``copier`` exchanges (the better
   view teaches the worse), ``single`` does not, ``retrospective`` lets the ILP view imitate its own
   solutions;
4. the final models solve the test graphs; ``final`` is the better of the views per graph.

Records, beside each other under ``<results_dir>/mvc/<scale>/<method>/``: ``seed_<n>.csv`` (round,
split, graph, method, objective, nodes, seconds, gap), ``.yaml``, ``.json``, ``.lock``, and
``seed_<n>.solutions/round_<r>/<method>/<graph>.json``, one checked cover per solve. The solutions
on disk are the checkpoint of a round (a resumed round reads them instead of solving again) and the
models are saved after every round (``seed_<n>.models/round_<r>/``), so a killed run resumes at the
instance it had reached; the CSV is rewritten whole (atomically) from the solutions after each round.
"""

from __future__ import annotations

import csv
import fcntl
import io
import os
import json
import math
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path

import torch as th
from omegaconf import OmegaConf

from copier_run.combinatorial import instances as instlib
from copier_run.combinatorial import mvc
from copier_run.combinatorial.cotrain import Result, cotrain_round
from copier_run.combinatorial.mvc_views import DoesNotFit, Graph, GraphView, IlpView, gurobi, scip_default, two_approx
from copier_run.errors import ConfigError, RunError
from copier_run.config import RUNTIME_KEYS
from copier_run.records import _atomic_write, diff_configs, metadata_dict, write_json, write_text
from copier_run.runlock import RunLock, RunLocked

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
MARKER = "COMPLETE"


@dataclass
class MvcPlan:
    cfg: object
    stem: Path  # <results_dir>/mvc/<scale>/<method>/seed_<n>
    data: Path  # the instance set's folder

    @property
    def family(self) -> str:
        return "mvc"


def make_mvc_plan(cfg) -> MvcPlan:
    env = cfg.env
    method = cfg.method.value
    if method not in METHODS:
        raise ConfigError("method", method, f"does not apply to env=mvc; choose one of {', '.join(METHODS)}")
    if env.scale not in mvc.SCALES:
        raise ConfigError("env.scale", env.scale, f"choose one of {', '.join(mvc.SCALES)}")
    for key, lo, hi in (("node_budget", 1, 10**7), ("rounds", 1, 1000), ("instance_seed", 0, 2**31 - 1), ("label_jobs", 1, 256)):
        if not lo <= env[key] <= hi:
            raise ConfigError(f"env.{key}", env[key], f"must lie in [{lo}, {hi}]")
    for key in ("labelled", "unlabelled", "validation", "test"):
        if not 0 <= env.sizes[key] <= 10_000:
            raise ConfigError(f"env.sizes.{key}", env.sizes[key], "must lie in [0, 10000]")
    if env.sizes.labelled < 1 or env.sizes.test < 1:
        raise ConfigError("env.sizes", dict(env.sizes), "needs at least one labelled and one test graph")
    if env.sizes.unlabelled % env.rounds:
        raise ConfigError("env.sizes.unlabelled", env.sizes.unlabelled,
                          f"must split into env.rounds={env.rounds} equal batches (one per round)")
    for key in ("label_time_limit", "best_time_limit"):
        if not (math.isfinite(env[key]) and 0 < env[key] <= 86_400):
            raise ConfigError(f"env.{key}", env[key], "must lie in (0, 86400] seconds")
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
    for key, lo, hi in (("epochs", 1, 10**6), ("patience", 1, 10**6), ("passes", 1, 1000)):
        if not lo <= il[key] <= hi:
            raise ConfigError(f"ilp_learner.{key}", il[key], f"must lie in [{lo}, {hi}]")
    if not 0 <= il.beta <= 1:
        raise ConfigError("ilp_learner.beta", il.beta, "must lie in [0, 1]")
    if not math.isfinite(il.learning_rate) or il.learning_rate <= 0:
        raise ConfigError("ilp_learner.learning_rate", il.learning_rate, "must be a finite number > 0")
    if not il.hidden or any(not 1 <= w <= 65536 for w in il.hidden):
        raise ConfigError("ilp_learner.hidden", list(il.hidden), "needs 1 or more layers of 1 to 65536 units")
    if method == "gurobi":
        try:
            import gurobipy  # noqa: F401
        except ImportError:
            raise ConfigError("method", method, "gurobipy is not installed (pip install -c constraints.txt gurobipy==14.0.0)") from None
    stem = Path(cfg.results_dir) / "mvc" / env.scale / method / f"seed_{cfg.seed}"
    data = Path(env.data_dir) / env.scale / f"instances_{env.instance_seed}"
    return MvcPlan(cfg, stem, data)


# ------------------------------------------------------------------------------------- instances


def instance_set(plan: MvcPlan) -> dict[str, list[Graph]]:
    env = plan.cfg.env
    sizes = instlib.SplitSizes(env.sizes.labelled, env.sizes.unlabelled, env.sizes.validation, env.sizes.test)
    paths = mvc.make_mvc_instances(plan.data, env.scale, env.instance_seed, sizes)
    return {split: [Graph.read(p) for p in ps] for split, ps in paths.items()}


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


@contextmanager
def shared_data(folder: Path):
    """An exclusive, blocking OS lock on an instance set while it is generated or labelled."""
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


# ------------------------------------------------------------------------------- solutions on disk


def solution_path(plan: MvcPlan, rnd: int, method: str, graph: str) -> Path:
    return plan.stem.with_suffix(".solutions") / f"round_{rnd}" / method / f"{graph}.json"


def solve_or_load(plan: MvcPlan, rnd: int, method: str, inst: Graph, solve) -> Result:
    """The round's solution of ``inst`` by ``method``: read (and re-checked) if on disk, else solved and written."""
    path = solution_path(plan, rnd, method, inst.name)
    if path.exists():
        try:
            d = mvc.read_solution(path, inst.G)
        except (mvc.InvalidSolution, ValueError, KeyError) as exc:
            raise RunError(f"{path}: {exc}; an invalid solution is never counted: delete it or use overwrite=true") from None
        return Result(inst.name, method, float(d["objective"]), d["cover"], d.get("nodes", 0), d.get("seconds", 0.0))
    r = solve()
    r = replace(r, seconds=round(r.seconds, 4))  # as the file keeps it: rebuilt rows come out the same
    if r.feasible:
        path.parent.mkdir(parents=True, exist_ok=True)
        mvc.write_solution(path, inst.name, method, inst.G, r.solution, extra={"nodes": r.nodes, "seconds": r.seconds})
    return r


# ---------------------------------------------------------------------------------------- the run


def build_views(plan: MvcPlan) -> list:
    cfg = plan.cfg
    names, _ = METHODS[cfg.method.value]
    views = []
    for name in names:
        if name == "graph":
            gl = cfg.graph_learner
            views.append(GraphView(gl, cfg.seed, gl.steps_per_round, gl.bc_epochs))
        else:
            views.append(IlpView(cfg.ilp_learner, cfg.seed, cfg.env.node_budget))
    return views


def models_dir(plan: MvcPlan, rnd: int) -> Path:
    return plan.stem.with_suffix(".models") / f"round_{rnd}"


def save_models(plan: MvcPlan, rnd: int, views) -> None:
    d = models_dir(plan, rnd)
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    for v in views:
        v.save(d / f"{v.name}.pt")
    (d / MARKER).write_text("ok\n")


def last_round(plan: MvcPlan) -> int:
    """The last round whose models are completely on disk (-1: none)."""
    root = plan.stem.with_suffix(".models")
    done = [int(p.name.split("_")[1]) for p in root.glob("round_*") if (p / MARKER).exists()] if root.exists() else []
    return max(done, default=-1)


def rows_of(results: list[Result], rnd: int, split: str, best: dict[str, float]) -> list[dict]:
    out = []
    for r in results:
        b = best.get(r.instance)
        gap = (r.objective - b) / b if r.feasible and b else float("nan")
        out.append({"round": rnd, "split": split, "graph": r.instance, "method": r.method,
                    "objective": r.objective if r.feasible else float("nan"), "nodes": r.nodes,
                    "seconds": round(r.seconds, 4), "gap": gap})
    return out


def write_csv(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    _atomic_write(path, buf.getvalue())


def run(plan: MvcPlan, multirun: bool = False) -> str:
    cfg = plan.cfg
    stem = plan.stem
    meta_path, cfg_path, csv_path = stem.with_suffix(".json"), stem.with_suffix(".yaml"), stem.with_suffix(".csv")
    resolved = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    comparable = {k: v for k, v in resolved.items() if k not in RUNTIME_KEYS}
    lock = RunLock(stem.with_suffix(".lock"))
    holder = lock.held_elsewhere()
    if holder:
        if multirun:
            print(f"in use: {stem} is held by {holder}; skipping")
            return "busy"
        raise RunError(f"{stem.parent} is in use: {stem.name} is held by {holder}; wait for it or stop it")
    if cfg_path.exists() and not cfg.overwrite:
        old = OmegaConf.to_container(OmegaConf.load(cfg_path))
        diffs = diff_configs({k: v for k, v in old.items() if k not in RUNTIME_KEYS}, comparable)
        if diffs:
            raise ConfigError("results_dir", cfg.results_dir, f"{csv_path} holds a run of a different config ({'; '.join(diffs)}); use overwrite=true or another results_dir")
        if meta_path.exists() and json.loads(meta_path.read_text()).get("status") == "complete":
            if not cfg.quiet:
                print(f"complete: {csv_path} already holds this run; skipping")
            return "complete"
    try:
        lock.acquire()
    except RunLocked as exc:
        raise RunError(f"{stem.parent} is in use: {stem.name} is held by {exc.holder}") from None
    except OSError as exc:
        raise ConfigError("results_dir", cfg.results_dir, f"cannot write {stem.parent}: {exc.strerror}") from None
    try:
        if cfg.overwrite:
            for s in (".csv", ".yaml", ".json"):
                stem.with_suffix(s).unlink(missing_ok=True)
            for s in (".solutions", ".models"):
                shutil.rmtree(stem.with_suffix(s), ignore_errors=True)
        return train(plan, csv_path, cfg_path, meta_path, resolved)
    finally:
        lock.release()


def train(plan: MvcPlan, csv_path: Path, cfg_path: Path, meta_path: Path, resolved: dict) -> str:
    cfg, env = plan.cfg, plan.cfg.env
    th.set_num_threads(cfg.torch_threads)
    t0 = time.perf_counter()
    write_text(cfg_path, OmegaConf.to_yaml(resolved))
    meta = {**metadata_dict(), "started": datetime.now(timezone.utc).isoformat(), "status": "running",
            "instances": str(plan.data)}
    write_json(meta_path, meta)
    say = (lambda *a: None) if cfg.quiet else (lambda *a: print("copier-run:", *a, flush=True))
    say(f"instances in {plan.data}; writing {csv_path}")
    method = cfg.method.value
    names, teach = METHODS[method]
    tick = time.perf_counter()
    with shared_data(plan.data):  # the jobs of a sweep share one instance set: one writer at a time
        graphs = instance_set(plan)
        jobs = env.label_jobs
        test = labels(graphs["test"], env.best_time_limit, 0, jobs)
        labelled = labels(graphs["labelled"], env.label_time_limit, 0, jobs) if names else []
        validation = labels(graphs["validation"], env.label_time_limit, 0, jobs) if "ilp" in names and graphs["validation"] else []
    best = {g.name: float(lab["objective"]) for g, _, lab in test}
    meta["labelling_s"] = round(time.perf_counter() - tick, 2)
    say(f"labels ready ({meta['labelling_s']:.0f} s)")
    views = build_views(plan)
    done = last_round(plan)
    rows: list[dict] = []
    rows += rows_of([Result(g.name, "label", float(lab["objective"]), lab["cover"]) for g, _, lab in labelled], 0, "labelled", {})
    if done >= 0:
        for v in views:
            v.load(models_dir(plan, done) / f"{v.name}.pt")
        say(f"resuming after round {done}")
    for v in views:
        if isinstance(v, IlpView) and validation:
            v.set_validation([(g, c) for g, c, _ in validation])
    if done < 0 and views:  # round 0: pretraining on the labelled covers
        for v in views:
            v.pretrain([(g, c) for g, c, _ in labelled])
        save_models(plan, 0, views)
        done = 0
        say(f"round 0 (pretraining on the labelled graphs) done ({time.perf_counter() - t0:.0f} s)")
    batches = instlib.unlabelled_batches(graphs["unlabelled"], env.rounds) if graphs["unlabelled"] else [[]] * env.rounds
    for rnd in range(1, env.rounds + 1):
        batch = batches[rnd - 1]
        solve = lambda v, inst, r=rnd: solve_or_load(plan, r, v.name, inst, lambda: v.solve(inst))
        if rnd <= done:  # rows of finished rounds come back from their solutions on disk
            if views:
                results = [solve_or_load(plan, rnd, v.name, inst, lambda: (_ for _ in ()).throw(RunError(f"round {rnd} finished but its solution of {inst.name} by {v.name} is missing; use overwrite=true"))) for inst in batch for v in views]
                rows += rows_of(results, rnd, "unlabelled", {})
            continue
        if views:
            results = cotrain_round(views, batch, rnd, solve, to=cfg.exchange.to.value, teach=teach)
            rows += rows_of(results, rnd, "unlabelled", {})
            save_models(plan, rnd, views)
        write_csv(csv_path, rows)
        say(f"round {rnd}/{env.rounds} done ({time.perf_counter() - t0:.0f} s)")
    final_round = env.rounds + 1  # the test evaluation's solutions live in their own round folder
    test_results = []
    for g, _, _ in test:
        per = []
        for v in views:
            per.append(solve_or_load(plan, final_round, v.name, g, lambda v=v, g=g: v.solve(g)))
        if method == "scip":
            per.append(solve_or_load(plan, final_round, "scip", g, lambda g=g: scip_default(g, env.node_budget, cfg.seed)))
        if method == "approx":
            per.append(solve_or_load(plan, final_round, "approx", g, lambda g=g: two_approx(g)))
        if method == "gurobi":
            try:
                per.append(solve_or_load(plan, final_round, "gurobi", g, lambda g=g: gurobi(g, env.node_budget, cfg.seed)))
            except DoesNotFit as exc:
                meta.setdefault("skipped", []).append(str(exc))
                say(f"skipped: {exc}")
        test_results += per
        if len(per) > 1:  # the practical "Final": the better view on each graph
            top = min((r for r in per if r.feasible), key=lambda r: r.objective, default=None)
            if top is not None:
                test_results.append(Result(g.name, "final", top.objective, top.solution, sum(r.nodes for r in per),
                                           round(sum(r.seconds for r in per), 4)))
    rows += rows_of(test_results, final_round, "test", best)
    write_csv(csv_path, rows)
    wall = time.perf_counter() - t0
    meta.update(status="complete", finished=datetime.now(timezone.utc).isoformat(), wall_time_s=round(wall, 2))
    write_json(meta_path, meta)
    say(f"done in {wall:.1f} s; results in {csv_path}")
    return "done"
