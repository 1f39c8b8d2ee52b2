"""A combinatorial co-training run (Algorithm 2) with its records, for any problem family.

A family (``mvc_run.MVC``, ``path_run.PATH``) says what its instances, labels, views, baselines
and solution files are (the :class:`Problem` protocol); this module runs them the same way:

1. the instance set is generated from ``env.instance_seed`` (or read from its cache under
   ``env.data_dir``) and labelled, under an OS lock shared by the jobs of a sweep;
2. round 0 pretrains each view on the labelled solutions;
3. rounds 1..``env.rounds`` each take the next batch of unlabelled instances through
   :func:`cotrain.cotrain_round` (``copier`` exchanges, ``single`` does not, ``retrospective`` lets
   each view imitate its own solutions);
4. the final models (or a baseline) solve the test instances; ``final`` is the better of the
   views per instance.

Records, beside each other under ``<results_dir>/<family>/<scale>/<method>/``: ``seed_<n>.csv``
(round, split, instance, method, objective, nodes, seconds, gap and the family's extra columns),
``.yaml``, ``.json``, ``.lock``, and ``seed_<n>.solutions/round_<r>/<method>/<instance>.json``, one
checked solution per solve. The solutions on disk are the checkpoint of a round (a resumed round
reads them instead of solving again) and the models are saved after every round
(``seed_<n>.models/round_<r>/``), so a killed run resumes at the instance it had reached; the CSV
is rewritten whole (atomically) from the solutions after each round.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Protocol

import torch as th
from omegaconf import OmegaConf

from copier_run.combinatorial import instances as instlib
from copier_run.combinatorial.cotrain import Result, cotrain_round
from copier_run.config import RUNTIME_KEYS
from copier_run.errors import ConfigError, RunError
from copier_run.records import _atomic_write, diff_configs, metadata_dict, write_json, write_text
from copier_run.runlock import RunLock, RunLocked

MARKER = "COMPLETE"


class DoesNotFit(Exception):
    """The solver's licence does not allow a model this size (the instance is skipped, with a line)."""


class Problem(Protocol):
    family: str
    #: the CSV's columns (the first two are always round and split)
    columns: list[str]
    #: method -> (the views it trains, how they are taught: cotrain | self | none)
    methods: dict[str, tuple[tuple[str, ...], str]]

    def instances(self, plan) -> dict[str, list]: ...

    def labels(self, plan, split: str, insts: list) -> list[tuple[Any, Result]]: ...

    def view(self, plan, name: str): ...

    def baseline(self, plan, inst) -> Result: ...

    def write_solution(self, plan, path: Path, inst, r: Result) -> None: ...

    def read_solution(self, plan, path: Path, inst, method: str) -> Result: ...

    def row(self, r: Result, rnd: int, split: str, best: dict[str, float]) -> dict: ...


@dataclass
class CombPlan:
    cfg: Any
    stem: Path  # <results_dir>/<family>/<scale>/<method>/seed_<n>
    data: Path  # the instance set's folder
    problem: Problem

    @property
    def family(self) -> str:
        return self.problem.family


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


# ------------------------------------------------------------------------------ shared config checks


def check_common(cfg, noun: str) -> None:
    """Checks every combinatorial family needs: split sizes, rounds, time limits, gurobipy."""
    env = cfg.env
    for key, lo, hi in (("rounds", 1, 1000), ("instance_seed", 0, 2**31 - 1), ("label_jobs", 1, 256)):
        if not lo <= env[key] <= hi:
            raise ConfigError(f"env.{key}", env[key], f"must lie in [{lo}, {hi}]")
    for key in ("labelled", "unlabelled", "validation", "test"):
        if not 0 <= env.sizes[key] <= 10_000:
            raise ConfigError(f"env.sizes.{key}", env.sizes[key], "must lie in [0, 10000]")
    if env.sizes.labelled < 1 or env.sizes.test < 1:
        raise ConfigError("env.sizes", dict(env.sizes), f"needs at least one labelled and one test {noun}")
    if env.sizes.unlabelled % env.rounds:
        raise ConfigError("env.sizes.unlabelled", env.sizes.unlabelled,
                          f"must split into env.rounds={env.rounds} equal batches (one per round)")
    for key in ("label_time_limit", "best_time_limit"):
        if not (math.isfinite(env[key]) and 0 < env[key] <= 86_400):
            raise ConfigError(f"env.{key}", env[key], "must lie in (0, 86400] seconds")
    if cfg.method.value == "gurobi":
        try:
            import gurobipy  # noqa: F401
        except ImportError:
            raise ConfigError("method", "gurobi", "gurobipy is not installed (pip install -c constraints.txt gurobipy==14.0.0)") from None


def check_ranknet(name: str, lc) -> None:
    """A learned-node-selection view's learner (configs/{ilp,milp,qcqp}_learner)."""
    if lc is None:
        raise ConfigError(name, None, "this env needs it: choose ranknet")
    for key, lo, hi in (("epochs", 1, 10**6), ("patience", 1, 10**6), ("passes", 1, 1000)):
        if not lo <= lc[key] <= hi:
            raise ConfigError(f"{name}.{key}", lc[key], f"must lie in [{lo}, {hi}]")
    if not 0 <= lc.beta <= 1:
        raise ConfigError(f"{name}.beta", lc.beta, "must lie in [0, 1]")
    if not math.isfinite(lc.learning_rate) or lc.learning_rate <= 0:
        raise ConfigError(f"{name}.learning_rate", lc.learning_rate, "must be a finite number > 0")
    if not lc.hidden or any(not 1 <= w <= 65536 for w in lc.hidden):
        raise ConfigError(f"{name}.hidden", list(lc.hidden), "needs 1 or more layers of 1 to 65536 units")


# ------------------------------------------------------------------------------- solutions on disk


def solution_path(plan: CombPlan, rnd: int, method: str, name: str) -> Path:
    return plan.stem.with_suffix(".solutions") / f"round_{rnd}" / method / f"{name}.json"


def solve_or_load(plan: CombPlan, rnd: int, method: str, inst, solve) -> Result:
    """The round's solution of ``inst`` by ``method``: read (and re-checked) if on disk, else solved and written."""
    path = solution_path(plan, rnd, method, inst.name)
    if path.exists():
        try:
            return plan.problem.read_solution(plan, path, inst, method)
        except (ValueError, KeyError, TypeError) as exc:
            raise RunError(f"{path}: {exc}; an invalid solution is never counted: delete it or use overwrite=true") from None
    r = solve()
    r = replace(r, seconds=round(r.seconds, 4))  # as the file keeps it: rebuilt rows come out the same
    path.parent.mkdir(parents=True, exist_ok=True)
    plan.problem.write_solution(plan, path, inst, r)
    return r


def models_dir(plan: CombPlan, rnd: int) -> Path:
    return plan.stem.with_suffix(".models") / f"round_{rnd}"


def save_models(plan: CombPlan, rnd: int, views) -> None:
    d = models_dir(plan, rnd)
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    for v in views:
        v.save(d / f"{v.name}.pt")
    (d / MARKER).write_text("ok\n")


def last_round(plan: CombPlan) -> int:
    """The last round whose models are completely on disk (-1: none)."""
    root = plan.stem.with_suffix(".models")
    done = [int(p.name.split("_")[1]) for p in root.glob("round_*") if (p / MARKER).exists()] if root.exists() else []
    return max(done, default=-1)


def write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    _atomic_write(path, buf.getvalue())


# ---------------------------------------------------------------------------------------- the run


def run(plan: CombPlan, multirun: bool = False) -> str:
    """Train (or resume, or skip) the run of ``plan``: one process per run (``seed_<n>.lock``)."""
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


def train(plan: CombPlan, csv_path: Path, cfg_path: Path, meta_path: Path, resolved: dict) -> str:
    cfg, env, problem = plan.cfg, plan.cfg.env, plan.problem
    th.set_num_threads(cfg.torch_threads)
    t0 = time.perf_counter()
    write_text(cfg_path, OmegaConf.to_yaml(resolved))
    meta = {**metadata_dict(), "started": datetime.now(timezone.utc).isoformat(), "status": "running",
            "instances": str(plan.data)}
    write_json(meta_path, meta)
    say = (lambda *a: None) if cfg.quiet else (lambda *a: print("copier-run:", *a, flush=True))
    say(f"instances in {plan.data}; writing {csv_path}")
    method = cfg.method.value
    names, teach = problem.methods[method]
    tick = time.perf_counter()
    views = [problem.view(plan, n) for n in names]
    wants_validation = any(hasattr(v, "set_validation") for v in views)
    with shared_data(plan.data):  # the jobs of a sweep share one instance set: one writer at a time
        sets = problem.instances(plan)
        test = problem.labels(plan, "test", sets["test"])
        labelled = problem.labels(plan, "labelled", sets["labelled"]) if names else []
        validation = problem.labels(plan, "validation", sets["validation"]) if wants_validation and sets["validation"] else []
    best = {inst.name: r.objective for inst, r in test if r.feasible}
    meta["labelling_s"] = round(time.perf_counter() - tick, 2)
    say(f"labels ready ({meta['labelling_s']:.0f} s)")
    done = last_round(plan)
    rows: list[dict] = [problem.row(replace(r, method="label"), 0, "labelled", {}) for _, r in labelled]
    if done >= 0:
        for v in views:
            v.load(models_dir(plan, done) / f"{v.name}.pt")
        say(f"resuming after round {done}")
    for v in views:
        if hasattr(v, "set_validation") and validation:
            v.set_validation([(inst, r.solution) for inst, r in validation])
    if done < 0 and views:  # round 0: pretraining on the labelled solutions
        for v in views:
            v.pretrain([(inst, r.solution) for inst, r in labelled])
        save_models(plan, 0, views)
        done = 0
        say(f"round 0 (pretraining on the labelled instances) done ({time.perf_counter() - t0:.0f} s)")
    unlabelled = sets["unlabelled"]
    batches = instlib.unlabelled_batches(unlabelled, env.rounds) if unlabelled else [[]] * env.rounds
    for rnd in range(1, env.rounds + 1):
        batch = batches[rnd - 1]
        if rnd <= done:  # rows of finished rounds come back from their solutions on disk
            for inst in batch:
                for v in views:
                    missing = lambda inst=inst, v=v: _missing(rnd, inst, v)  # noqa: E731
                    rows.append(problem.row(solve_or_load(plan, rnd, v.name, inst, missing), rnd, "unlabelled", {}))
            continue
        if views:
            solve = lambda v, inst, r=rnd: solve_or_load(plan, r, v.name, inst, lambda: v.solve(inst))  # noqa: E731
            results = cotrain_round(views, batch, rnd, solve, to=cfg.exchange.to.value, teach=teach)
            rows += [problem.row(r, rnd, "unlabelled", {}) for r in results]
            save_models(plan, rnd, views)
        write_csv(csv_path, problem.columns, rows)
        say(f"round {rnd}/{env.rounds} done ({time.perf_counter() - t0:.0f} s)")
    final_round = env.rounds + 1  # the test evaluation's solutions live in their own round folder
    test_results = []
    for inst, _ in test:
        per = [solve_or_load(plan, final_round, v.name, inst, lambda v=v, inst=inst: v.solve(inst)) for v in views]
        if not views:
            try:
                per.append(solve_or_load(plan, final_round, method, inst, lambda inst=inst: problem.baseline(plan, inst)))
            except DoesNotFit as exc:
                meta.setdefault("skipped", []).append(str(exc))
                say(f"skipped: {exc}")
        test_results += per
        if len(per) > 1:  # the practical "Final": the better view on each instance
            top = min((r for r in per if r.feasible), key=lambda r: r.objective, default=None)
            if top is not None:
                test_results.append(Result(inst.name, "final", top.objective, top.solution, sum(r.nodes for r in per),
                                           round(sum(r.seconds for r in per), 4), top.extra))
    rows += [problem.row(r, final_round, "test", best) for r in test_results]
    write_csv(csv_path, problem.columns, rows)
    wall = time.perf_counter() - t0
    meta.update(status="complete", finished=datetime.now(timezone.utc).isoformat(), wall_time_s=round(wall, 2))
    write_json(meta_path, meta)
    say(f"done in {wall:.1f} s; results in {csv_path}")
    return "done"


def _missing(rnd: int, inst, view) -> Result:
    raise RunError(f"round {rnd} finished but its solution of {inst.name} by {view.name} is missing; use overwrite=true")
