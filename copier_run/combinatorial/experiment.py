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
import errno
import fcntl
import io
import json
import math
import os
import shutil
import signal
import time
from contextlib import contextmanager, suppress
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Protocol

from omegaconf import OmegaConf

from copier_run import console
from copier_run.combinatorial import instances as instlib
from copier_run.combinatorial.cotrain import Result, cotrain_round
from copier_run.config import RUNTIME_KEYS, saved_config
from copier_run.errors import ConfigError, DamagedError, RunError
from copier_run.interrupt import Interrupted, Signals
from copier_run.records import _atomic_write, diff_configs, metadata_dict, write_json, write_text
from copier_run.lifecycle import run_once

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
    # rounds 0: round 0's pretraining only, then the evaluation (the unlabelled instances unused)
    for key, lo, hi in (("rounds", 0, 1000), ("instance_seed", 0, 2**31 - 1), ("label_jobs", 1, 256)):
        if not lo <= env[key] <= hi:
            raise ConfigError(f"env.{key}", env[key], f"must lie in [{lo}, {hi}]")
    for key in ("labelled", "unlabelled", "validation", "test"):
        if not 0 <= env.sizes[key] <= 10_000:
            raise ConfigError(f"env.sizes.{key}", env.sizes[key], "must lie in [0, 10000]")
    if env.sizes.labelled < 1 or env.sizes.test < 1:
        raise ConfigError("env.sizes", dict(env.sizes), f"needs at least one labelled and one test {noun}")
    if env.rounds and env.sizes.unlabelled % env.rounds:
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
        except (ValueError, KeyError, TypeError, AttributeError, OSError) as exc:
            from copier_run.combinatorial.verify import invalid_solution

            # deleting it lets the rerun solve it again only while its round's views have not learned from it
            raise invalid_solution(path, exc, resolvable=rnd > last_round(plan)) from None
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


def view_files(view, folder: Path) -> list[Path]:
    """What a view's save writes in a models folder: a ranker keeps DAgger's pairs beside its model, and
    later rounds train on them, so a round without them (a committed one: they are not committed) is
    no round to continue from."""
    from copier_run.combinatorial.bnb_view import BnbView, pairs_path

    model = folder / f"{view.name}.pt"
    return [model, pairs_path(model)] if isinstance(view, BnbView) else [model]


def last_round(plan: CombPlan, views=()) -> int:
    """The last round whose models are completely on disk (-1: none); with ``views``, only a round that
    holds every file of each of them (:func:`view_files`) counts."""
    root = plan.stem.with_suffix(".models")
    done = [int(p.name.split("_")[1]) for p in root.glob("round_*")
            if (p / MARKER).exists() and all(f.exists() for v in views for f in view_files(v, p))] if root.exists() else []
    return max(done, default=-1)


def csv_text(columns: list[str], rows: list[dict]) -> str:
    """A run's CSV as text (what write_csv writes, and what verify compares a CSV on disk with)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    _atomic_write(path, csv_text(columns, rows))


def eval_split(env) -> str:
    """The split the final models (or the baseline) solve: ``test`` unless ``env.eval_split`` says
    ``validation`` (a settings sweep, which must never see the test instances)."""
    value = env.get("eval_split")  # an enum in a composed config, a string in a record read back
    return "validation" if getattr(value, "value", value) == "validation" else "test"


def final_of(name: str, per: list[Result]) -> Result | None:
    """The practical "Final" of one instance: the better view's feasible solution, with the nodes
    and seconds of all views (None: no view found one)."""
    top = min((r for r in per if r.feasible), key=lambda r: r.objective, default=None)
    if top is None:
        return None
    return Result(name, "final", top.objective, top.solution, sum(r.nodes for r in per),
                  round(sum(r.seconds for r in per), 4), top.extra)


# ---------------------------------------------------------------------------------------- the run


def comparable(plan: CombPlan, resolved: dict) -> dict:
    """What a rerun compares to tell this run from another in its folder: the resolved config without
    the keys that only change how a run is reported or stored, and without the learner settings of the
    views the method does not train (a baseline is the same run whatever ``milp_learner`` says, so a
    change of a learned view's settings does not make the solver's runs "different")."""
    trained = set(plan.problem.methods[plan.cfg.method.value][0])
    views = {v for names, _ in plan.problem.methods.values() for v in names}
    skip = set(RUNTIME_KEYS) | {"lam"} | {f"{v}_learner" for v in views - trained}  # lam: the control families'
    return {k: v for k, v in resolved.items() if k not in skip}


def record_diffs(plan: CombPlan) -> list[str]:
    """The keys in which the run recorded at ``plan``'s folder differs from ``plan`` (``key (old -> new)``;
    none: a rerun resumes or skips it); the saved config is read over the current schema's defaults."""
    old = saved_config(plan.stem.with_suffix(".yaml"))
    new = OmegaConf.to_container(plan.cfg, resolve=True, enum_to_str=True)
    return diff_configs(comparable(plan, old), comparable(plan, new))


def run(plan: CombPlan, multirun: bool = False) -> str:
    """Train (or resume, or skip) the run of ``plan`` (:func:`copier_run.lifecycle.run_once`: one
    process per run, ``seed_<n>.lock``; refusals before any write)."""
    cfg = plan.cfg
    stem = plan.stem
    meta_path, cfg_path, csv_path = stem.with_suffix(".json"), stem.with_suffix(".yaml"), stem.with_suffix(".csv")
    if plan.problem.methods[cfg.method.value][1] == "labels":  # no run record, so no lock or config to compare
        return label_all(plan)
    resolved = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    resolved.pop("lam", None)  # the control families' weight (refused here): no part of this run's record

    def judge(locked: bool) -> tuple[None, str | None]:
        if not cfg_path.exists() or cfg.overwrite:
            return None, None
        diffs = record_diffs(plan)
        if diffs:
            raise ConfigError("results_dir", cfg.results_dir, f"{csv_path} holds a run of a different config ({'; '.join(diffs)}); use overwrite=true or another results_dir")
        # a run recorded complete is checked (and a damaged CSV repaired) only under the lock
        if locked and _status(meta_path) == "complete" and finished(plan, meta_path):
            return None, f"complete: {csv_path} already holds this run; skipping"
        return None, None

    def start(_) -> str:
        if cfg.overwrite:
            for s in (".csv", ".yaml", ".json"):
                stem.with_suffix(s).unlink(missing_ok=True)
            for s in (".solutions", ".models", ".dagger"):  # the DAgger store too: a complete run keeps it
                shutil.rmtree(stem.with_suffix(s), ignore_errors=True)
        return train(plan, csv_path, cfg_path, meta_path, resolved)

    return run_once(stem, cfg.results_dir, judge, start, multirun=multirun, quiet=cfg.quiet)


def stopped(caught: BaseException, where: str, then: str) -> Interrupted:
    """The Interrupted a signal becomes, saying where the run stopped and what the same command does
    next (a KeyboardInterrupt comes from a labelling worker, which SIGINT reaches first)."""
    exc = caught if isinstance(caught, Interrupted) else Interrupted(signal.SIGINT)
    exc.where, exc.then = where, then
    return exc


LABELLED_SPLITS = ("labelled", "validation", "test")


def label_all(plan: CombPlan) -> str:
    """``method=labels``: the instance set and the labels of every split that has them (labelled and
    validation at ``env.label_time_limit``, test at ``env.best_time_limit``), nothing else. The labels
    are the expensive, reusable part of a scale: made once, committed, then every method's run reads
    them. No run record is written: the label files beside the instances are the record (each one is
    re-checked against its instance whenever it is read). A signal stops it between labels; the same
    command resumes with the labels already written."""
    problem, cfg = plan.problem, plan.cfg
    say = console.teller(cfg.quiet)
    tick = time.perf_counter()
    with Signals():
        try:
            with shared_data(plan.data):
                sets = problem.instances(plan)
                made = {s: problem.labels(plan, s, sets[s]) for s in LABELLED_SPLITS if sets[s]}
        except (Interrupted, KeyboardInterrupt) as caught:
            raise stopped(caught, "while the instances are labelled", "resume (the labels already written are kept)") from None
    counts = ", ".join(f"{s} {len(made[s])} of {len(sets[s])}" for s in made)
    say(f"labels ready in {plan.data} ({counts}; {time.perf_counter() - tick:.0f} s)")
    return "done"


def _read_meta(meta_path: Path) -> dict:
    """The run's metadata as recorded ({}: none, or unreadable: train rewrites it on resume)."""
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def _status(meta_path: Path) -> str | None:
    """The run's recorded status (None: no metadata, or unreadable: train rewrites it on resume)."""
    return _read_meta(meta_path).get("status")


def _earlier_attempts(meta_path: Path) -> list[dict]:
    """The launches before this one of a run being resumed, each ``{"started", "seconds"}``: the
    seconds it had run when it last wrote its metadata (its stop, or for a killed launch the end of
    its last round); none when the metadata is missing or unreadable."""
    attempts = _read_meta(meta_path).get("attempts")
    ok = isinstance(attempts, list) and all(isinstance(a, dict) and isinstance(a.get("seconds"), (int, float))
                                            for a in attempts)
    return list(attempts) if ok else []


def finished(plan: CombPlan, meta_path: Path) -> bool:
    """Whether a run recorded complete still is (under its lock): every solution file passes its
    check and the CSV is the one they give (a damaged CSV is rewritten from them, with a note). A
    missing test solution makes it unfinished (the rerun solves that instance again, with the final
    models or the baseline, and nothing else); anything else that cannot be trusted is refused
    (:class:`DamagedError`, one line naming the file)."""
    from copier_run.combinatorial import verify

    cfg = plan.cfg
    say = console.teller(cfg.quiet)
    verdict = verify.check(plan, json.loads(meta_path.read_text(encoding="utf-8")))
    if verdict.missing:
        names, _ = plan.problem.methods[cfg.method.value]
        first = verdict.missing[0]
        if names and last_round(plan) < cfg.env.rounds:  # the final models are gone too: nothing to solve with
            raise DamagedError(f"{first}: missing, and so are the final models ({models_dir(plan, cfg.env.rounds)}); "
                               "use overwrite=true")
        more = f" (and {len(verdict.missing) - 1} more)" if len(verdict.missing) > 1 else ""
        say(f"{first} is missing{more}; solving that test instance again with "
            f"{'the final models' if names else 'the baseline'}")
        return False
    if verdict.problem:
        say(f"repairing {verdict.csv}: {verdict.problem}; rebuilt from its solution files")
        _atomic_write(verdict.csv, verdict.text)
    return True


class NoSpace(RunError):
    """A full disk while a run writes its records (exit 1): the input was fine; a rerun resumes."""

    exit_code = 1

    def __init__(self, path):
        super().__init__(f"no space left on device writing {path}; free some space and rerun the same command to resume")


class _At:
    """Where a run is, for the one line a signal or a full disk ends it with."""

    def __init__(self, meta_path: Path):
        self.meta_path = meta_path
        self.meta: dict | None = None  # the metadata as last written
        self.where = "while the instances are generated and labelled"
        self.then = "resume (the labels already written are kept)"
        self.writing: Path = meta_path  # the record being written (a write error names it)
        self.t0 = time.perf_counter()  # this launch's start: its entry in the metadata's attempts

    def clock(self) -> None:
        """This launch's seconds so far into its entry of the metadata's ``attempts``."""
        if self.meta is not None and self.meta.get("attempts"):
            self.meta["attempts"][-1]["seconds"] = round(time.perf_counter() - self.t0, 2)

    def __call__(self, where: str, then: str) -> None:
        self.where, self.then = where, then

    def mark(self, **fields) -> None:
        """The metadata with ``fields``, written atomically; on a full disk, the file on disk is
        rewritten in place with them (or with the status alone) as compact JSON, shorter than the
        indented file, so it needs no new blocks: a stopped run is not left at ``running`` if its
        metadata can be written at all."""
        if self.meta is None:
            return
        self.clock()
        self.meta.update(fields)
        try:
            write_json(self.meta_path, self.meta)
        except OSError as exc:
            if exc.errno != errno.ENOSPC:
                raise
            with suppress(OSError, ValueError), open(self.meta_path, "r+", encoding="utf-8") as f:
                old, size = json.load(f), os.fstat(f.fileno()).st_size
                for new in ({**old, **fields}, {**old, "status": fields["status"]}):
                    text = json.dumps(new, sort_keys=True, separators=(",", ":")) + "\n"
                    if len(text.encode()) <= size:
                        f.seek(0)
                        f.write(text)
                        f.truncate()
                        break


def train(plan: CombPlan, csv_path: Path, cfg_path: Path, meta_path: Path, resolved: dict) -> str:
    """The run, stopped cleanly by SIGINT/SIGTERM (between records, never inside one: metadata
    ``interrupted``, with the signal and where) or by a full disk (metadata ``failed``). Either way
    the solutions on disk are the checkpoint: the same command resumes at the instance reached."""
    at = _At(meta_path)
    with Signals() as signals:
        try:
            return _train(plan, csv_path, cfg_path, meta_path, resolved, signals, at)
        except (Interrupted, KeyboardInterrupt) as caught:
            exc = stopped(caught, at.where, at.then)
            with signals.critical():  # a second signal waits: this record is written whole
                at.mark(status="interrupted", interrupted=datetime.now(timezone.utc).isoformat(), signal=exc.name,
                        where=at.where)
                raise exc from None
        except OSError as exc:
            if exc.errno != errno.ENOSPC:
                raise
            with signals.critical():
                at.mark(status="failed", failed=datetime.now(timezone.utc).isoformat(), error="no space left on device")
                raise NoSpace(exc.filename or at.writing) from None


def _train(plan: CombPlan, csv_path: Path, cfg_path: Path, meta_path: Path, resolved: dict, signals: Signals,
           at: _At) -> str:
    import torch as th  # here, not on import: a rerun that only verifies a complete run needs no torch

    cfg, env, problem = plan.cfg, plan.cfg.env, plan.problem
    th.set_num_threads(cfg.torch_threads)
    t0 = at.t0 = time.perf_counter()
    with signals.critical():
        at.writing = cfg_path
        write_text(cfg_path, OmegaConf.to_yaml(resolved))
        at.writing = meta_path
        # a resumed run keeps its earlier launches' seconds: wall_time_s is the sum over every launch
        now = datetime.now(timezone.utc).isoformat()
        attempts = _earlier_attempts(meta_path) + [{"started": now, "seconds": 0.0}]
        adopted = {k: v for k, v in _read_meta(meta_path).items() if k == "round_0_from"}  # kept on resume
        meta = {**metadata_dict(), "started": attempts[0]["started"], "status": "running",
                "instances": str(plan.data), "attempts": attempts, **adopted}
        write_json(meta_path, meta)
        at.meta = meta
    say = console.teller(cfg.quiet)
    say(f"instances in {plan.data}; writing {csv_path}")
    method = cfg.method.value
    names, teach = problem.methods[method]
    split = eval_split(env)
    tick = time.perf_counter()
    views = [problem.view(plan, n) for n in names]

    def clocked() -> None:  # this launch's seconds so far, kept should it be killed in a ranker's training
        with signals.critical():
            at.writing = meta_path
            at.clock()
            write_json(meta_path, meta)

    for v in views:  # a ranker's DAgger solves, kept so that a killed round resumes at the solve (pair_store)
        if hasattr(v, "store"):
            from copier_run.combinatorial.pair_store import PairStore

            v.store = PairStore(plan.stem.with_suffix(".dagger") / v.name, after_put=clocked)
            v.jobs = cfg.solve_jobs
    wants_validation = any(hasattr(v, "set_validation") for v in views)
    at.writing = plan.data
    with shared_data(plan.data):  # the jobs of a sweep share one instance set: one writer at a time
        sets = problem.instances(plan)
        test = problem.labels(plan, split, sets[split])
        labelled = problem.labels(plan, "labelled", sets["labelled"]) if names else []
        validation = problem.labels(plan, "validation", sets["validation"]) if wants_validation and sets["validation"] else []
    best = {inst.name: r.objective for inst, r in test if r.feasible}
    meta["labelling_s"] = round(time.perf_counter() - tick, 2)
    say(f"labels ready ({meta['labelling_s']:.0f} s)")
    unlabelled = sets["unlabelled"]
    batches = instlib.unlabelled_batches(unlabelled, env.rounds) if unlabelled and env.rounds else [[]] * env.rounds
    done, saved = last_round(plan, views), last_round(plan)
    if done < saved:  # e.g. a clone of a committed run in progress: its models, not their pairs
        say(f"the models after round {saved} lack DAgger's pairs (they are not committed): "
            f"learning again from round {done + 1}, the solutions on disk reused")
    if done < 0 and views:  # a sibling run's round 0 and round-1 solves, when it made the same ones
        from copier_run.combinatorial.reuse import adopt_round_0, borrow_solves

        round_0_names = [inst.name for inst in sets["labelled"] + sets["validation"]]
        borrowed = borrow_solves(plan, views, round_0_names)
        if borrowed:
            say(f"{borrowed} of round 0's DAgger solves taken from the runs beside this one (the same config but method)")
        with signals.critical():
            at.writing = models_dir(plan, 0)
            other = adopt_round_0(plan, views, batches[0] if batches else [], meta)
            if other is not None:
                at.writing = meta_path
                write_json(meta_path, meta)
                done = 0
                say(f"round 0 and round 1's solves taken from the {other} run beside this one (the same config but method)")
    rows: list[dict] = [problem.row(replace(r, method="label"), 0, "labelled", {}) for _, r in labelled]
    if done >= 0:
        for v in views:
            v.load(models_dir(plan, done) / f"{v.name}.pt")
        say(f"resuming after round {done}")
    for v in views:
        if hasattr(v, "set_validation") and validation:
            v.set_validation([(inst, r.solution) for inst, r in validation])
    if done < 0 and views:  # round 0: pretraining on the labelled solutions
        at("in round 0 (pretraining on the labelled instances)", "pretrain again (a ranker's solves on disk are kept)")
        for v in views:
            v.pretrain([(inst, r.solution) for inst, r in labelled])
        with signals.critical():
            at.writing = models_dir(plan, 0)
            save_models(plan, 0, views)
            at.writing = meta_path  # round 0's seconds kept too (at the larger scales it is most of an hour)
            at.clock()
            write_json(meta_path, meta)
        done = 0
        say(f"round 0 (pretraining on the labelled instances) done ({time.perf_counter() - t0:.0f} s)")

    def solve(rnd: int, method: str, inst, how, last: bool = False) -> Result:
        at(f"in round {rnd} at instance {inst.name}" if rnd <= env.rounds else f"in the test solves at instance {inst.name}",
           "resume at that instance")
        at.writing = solution_path(plan, rnd, method, inst.name)
        fresh = not at.writing.exists()
        r = solve_or_load(plan, rnd, method, inst, how)
        if fresh:  # this launch's seconds so far: a launch killed outright loses at most one solve of them
            with signals.critical():
                at.writing = meta_path
                at.clock()
                write_json(meta_path, meta)
        if last and rnd <= env.rounds:  # the round's views learn next, from the solutions on disk
            at(f"in round {rnd} while the views learn", f"learn round {rnd} again from its solutions (a ranker's DAgger solves on disk are kept)")
        return r

    for rnd in range(1, env.rounds + 1):
        batch = batches[rnd - 1]
        if rnd <= done:  # rows of finished rounds come back from their solutions on disk
            for inst in batch:
                for v in views:
                    missing = lambda inst=inst, v=v: _missing(rnd, inst, v)  # noqa: E731
                    rows.append(problem.row(solve_or_load(plan, rnd, v.name, inst, missing), rnd, "unlabelled", {}))
            continue
        if views:
            last = (batch[-1].name, views[-1].name) if batch else None
            results = cotrain_round(views, batch, rnd, lambda v, inst, r=rnd: solve(
                r, v.name, inst, lambda: v.solve(inst), (inst.name, v.name) == last), to=cfg.exchange.to.value, teach=teach)
            rows += [problem.row(r, rnd, "unlabelled", {}) for r in results]
            with signals.critical():
                at.writing = models_dir(plan, rnd)
                save_models(plan, rnd, views)
        with signals.critical():
            at.writing = csv_path
            write_csv(csv_path, problem.columns, rows)
            at.writing = meta_path  # the seconds so far, kept should this launch be killed (SIGKILL)
            at.clock()
            write_json(meta_path, meta)
        say(f"round {rnd}/{env.rounds} done ({time.perf_counter() - t0:.0f} s)")
    final_round = env.rounds + 1  # the test evaluation's solutions live in their own round folder
    test_results = []
    for inst, _ in test:
        per = [solve(final_round, v.name, inst, lambda v=v, inst=inst: v.solve(inst)) for v in views]
        if not views:
            try:
                per.append(solve(final_round, method, inst, lambda inst=inst: problem.baseline(plan, inst)))
            except DoesNotFit as exc:
                meta.setdefault("skipped", []).append(str(exc))
                say(f"skipped: {exc}")
        test_results += per
        final = final_of(inst.name, per) if len(per) > 1 else None
        if final is not None:
            test_results.append(final)
    rows += [problem.row(r, final_round, split, best) for r in test_results]
    wall = time.perf_counter() - t0
    with signals.critical():
        at.writing = csv_path
        write_csv(csv_path, problem.columns, rows)
        at.writing = meta_path
        at.clock()
        meta.update(status="complete", finished=datetime.now(timezone.utc).isoformat(),
                    wall_time_s=round(sum(a["seconds"] for a in meta["attempts"]), 2))
        write_json(meta_path, meta)
    resumed = f" ({len(meta['attempts'])} launches, {meta['wall_time_s']:.1f} s in all)" if len(meta["attempts"]) > 1 else ""
    say(f"done in {wall:.1f} s{resumed}; results in {csv_path}")
    return "done"


def _missing(rnd: int, inst, view) -> Result:
    raise DamagedError(f"round {rnd} finished but its solution of {inst.name} by {view.name} is missing; use overwrite=true")
