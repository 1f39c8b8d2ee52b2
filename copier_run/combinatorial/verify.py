"""Whether a finished combinatorial run's records can be trusted: one check for the run and the tables.

A run's CSV is a function of its solution files (``seed_<n>.solutions/round_<r>/<method>/<name>.json``)
and its instance set's labels; each solution file is re-checked by the family's independent checker
when it is read (a cover that misses an edge, an objective that is not the cover's size, a path
segment within its risk margin of an obstacle, a cost that is not the path's length as
``path_check`` measures it, a file that is not JSON). The rows a run
must hold are known from its plan: the labelled rows (round 0), each round's batch x views, and the
test instances x (views + ``final``), or the baseline's test rows (less the instances the solver's
licence skipped, listed in the metadata).

:func:`check` rebuilds those rows exactly as :func:`experiment.train` writes them and compares the
CSV's text with them, byte for byte:

- a CSV that differs (a cut-off line, a deleted or edited row) is repairable: the run rewrites it
  from its solution files (``copier-run: repairing ...``), the tables refuse it until then;
- a solution file that fails its check is never counted: :class:`DamagedError` naming the file;
- a missing solution file of a co-training round (1..rounds) cannot be solved again alone (that
  round's solutions taught the views, and the models on disk are the final ones): refused; a
  missing test solution is solved again by a rerun, with the final models or the baseline.

Nothing here solves or trains; instance sets and labels are read through the family (its own
checks apply), under the instance set's lock.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

from omegaconf import OmegaConf

from copier_run.combinatorial import instances as instlib
from copier_run.combinatorial.cotrain import Result
from copier_run.combinatorial.experiment import CombPlan, csv_text, eval_split, final_of, shared_data, solution_path
from copier_run.errors import DamagedError

NEVER_COUNTED = "an invalid solution is never counted"


def invalid_solution(path: Path, exc: BaseException, resolvable: bool) -> DamagedError:
    """The one line for a solution file that fails its check (``resolvable``: deleting it lets a
    rerun solve that instance again, which is only true before the round's views learned from it)."""
    if isinstance(exc, json.JSONDecodeError):
        reason = f"not JSON ({exc})"
    elif isinstance(exc, KeyError):
        reason = f"no {exc} key"
    elif isinstance(exc, UnicodeDecodeError):
        reason = "not text"
    elif isinstance(exc, OSError):
        reason = f"unreadable ({exc.strerror or exc})"
    else:
        reason = str(exc).removeprefix(f"{path}: ")  # mvc's checker already names the file
    todo = ("delete it to solve it again, or use overwrite=true" if resolvable else
            "use overwrite=true (its round's solutions taught the views, so it cannot be solved again alone)")
    return DamagedError(f"{path}: {reason}; {NEVER_COUNTED}: {todo}")


@dataclass
class Verdict:
    """What a finished run's records are: ``text`` is the CSV its solution files give; ``problem``
    says how the CSV on disk differs from it (None: identical); ``missing`` lists the test solution
    files that are gone (a rerun solves them again)."""

    csv: Path
    text: str
    problem: str | None = None
    missing: list[Path] = field(default_factory=list)


def _read(plan: CombPlan, rnd: int, method: str, inst, resolvable: bool) -> Result | None:
    path = solution_path(plan, rnd, method, inst.name)
    if not path.exists():
        return None
    try:
        return plan.problem.read_solution(plan, path, inst, method)
    except (ValueError, KeyError, TypeError, AttributeError, OSError) as exc:
        raise invalid_solution(path, exc, resolvable) from None


def _instances(plan: CombPlan, labelled: bool, cache: dict | None) -> tuple[dict, list, list]:
    """The instance set, the test labels and (``labelled``) the labelled ones, read as train reads
    them; ``cache`` keeps them across the runs of one table (the runs of a figure share one set)."""
    problem, cache = plan.problem, {} if cache is None else cache
    key = (plan.family, str(plan.data), json.dumps(OmegaConf.to_container(plan.cfg.env, resolve=True), sort_keys=True))
    if key not in cache:
        with shared_data(plan.data):
            sets = problem.instances(plan)
            split = eval_split(plan.cfg.env)
            cache[key] = (sets, problem.labels(plan, split, sets[split]), None)
    sets, test, lab = cache[key]
    if labelled and lab is None:
        with shared_data(plan.data):
            lab = problem.labels(plan, "labelled", sets["labelled"])
        cache[key] = (sets, test, lab)
    return sets, test, (lab if labelled else [])


def rebuild(plan: CombPlan, meta: dict, cache: dict | None = None) -> tuple[list[dict], list[str], list[Path]]:
    """The rows the finished run must hold (in :func:`experiment.train`'s order), what each row
    comes from (for messages), and the test solution files that are missing.

    Raises DamagedError for a solution file that fails its check, or a co-training round's that is
    missing."""
    cfg, env, problem = plan.cfg, plan.cfg.env, plan.problem
    method = cfg.method.value
    names, _ = problem.methods[method]
    sets, test, labelled = _instances(plan, bool(names), cache)
    best = {inst.name: r.objective for inst, r in test if r.feasible}
    rows = [problem.row(replace(r, method="label"), 0, "labelled", {}) for _, r in labelled]
    sources = ["its label"] * len(rows)
    unlabelled = sets["unlabelled"]
    batches = instlib.unlabelled_batches(unlabelled, env.rounds) if unlabelled and env.rounds else [[]] * env.rounds
    for rnd in range(1, env.rounds + 1) if names else ():
        for inst in batches[rnd - 1]:
            for name in names:
                r = _read(plan, rnd, name, inst, resolvable=False)
                path = solution_path(plan, rnd, name, inst.name)
                if r is None:
                    raise DamagedError(f"{path}: missing, though round {rnd} finished; its round's solutions taught "
                                       f"the views, so it cannot be solved again alone: use overwrite=true")
                rows.append(problem.row(r, rnd, "unlabelled", {}))
                sources.append(f"its solution file {path}")
    final_round = env.rounds + 1
    split = eval_split(env)
    skipped = {str(s).split(":")[0] for s in meta.get("skipped", [])}  # "<name>: ... exceed the licence"
    missing = []
    for inst, _ in test:
        per = []
        for name in names or (method,):
            r = _read(plan, final_round, name, inst, resolvable=True)
            path = solution_path(plan, final_round, name, inst.name)
            if r is None:
                if not names and inst.name in skipped:
                    continue
                missing.append(path)
                continue
            per.append(r)
            rows.append(problem.row(r, final_round, split, best))
            sources.append(f"its solution file {path}")
        final = final_of(inst.name, per) if len(names) > 1 and len(per) == len(names) else None
        if final is not None:
            rows.append(problem.row(final, final_round, split, best))
            sources.append("the better of its views' solutions")
    return rows, sources, missing


def _key(fields: list[str]) -> str:
    return ", ".join(f"{k} {v}" if k == "round" else v for k, v in zip(("round", "split", "instance", "method"), fields))


def differ(have: str | None, want: str, columns: list[str], sources: list[str]) -> str | None:
    """How the CSV text ``have`` differs from ``want`` (the first difference, in words), or None."""
    if have == want:
        return None
    if have is None:
        return "the file is missing"
    if not have:
        return "the file is empty"
    if not have.endswith("\n"):
        return f"its last line ({have.count(chr(10)) + 1}) is cut off"
    got = list(csv.reader(io.StringIO(have)))
    exp = list(csv.reader(io.StringIO(want)))
    if got[0] != exp[0]:
        return f"its header is {','.join(got[0])!r}, not {','.join(exp[0])!r}"
    where = {tuple(f[:4]): (i, f) for i, f in enumerate(exp[1:])}
    seen = set()
    for lineno, f in enumerate(got[1:], start=2):
        key = tuple(f[:4])
        if key not in where:
            return f"line {lineno} ({_key(f)}) is not a row of this run"
        if key in seen:
            return f"line {lineno} repeats the row of {_key(f)}"
        seen.add(key)
        i, e = where[key]
        if f != e:
            if len(f) != len(e):
                return f"line {lineno} ({_key(f)}) has {len(f)} fields, not {len(e)}"
            col = next(c for c, a, b in zip(columns, f, e) if a != b)
            return f"line {lineno} ({_key(f)}): {col} is {f[columns.index(col)]}, {sources[i]} says {e[columns.index(col)]}"
    for key, (i, f) in where.items():
        if key not in seen:
            return f"the row of {_key(f)} is missing"
    return "its rows are out of order"


def check(plan: CombPlan, meta: dict, cache: dict | None = None) -> Verdict:
    """Hold the finished run's CSV against its solution files, and each of them against its checker."""
    csv_path = plan.stem.with_suffix(".csv")
    rows, sources, missing = rebuild(plan, meta, cache)
    want = csv_text(plan.problem.columns, rows)
    if missing:  # the run is not finished: nothing to compare yet
        return Verdict(csv_path, want, None, missing)
    try:
        have = csv_path.read_text(encoding="utf-8") if csv_path.exists() else None
    except (OSError, UnicodeDecodeError) as exc:
        return Verdict(csv_path, want, f"the file is unreadable ({getattr(exc, 'strerror', None) or exc})")
    return Verdict(csv_path, want, differ(have, want, plan.problem.columns, sources))


def load_plan(stem: Path, root: Path | None = None) -> tuple[CombPlan, dict]:
    """The plan and metadata of the run recorded at ``stem`` (``seed_<n>``: its .yaml and .json), for
    a table: the instance set is the one the metadata names (relative to the working directory, else
    to ``root``); the config's checks are not repeated (a table needs no solver licence)."""
    from copier_run.config import load_saved

    meta_path, cfg_path = stem.with_suffix(".json"), stem.with_suffix(".yaml")
    for p in (meta_path, cfg_path):
        if not p.exists():
            raise DamagedError(f"{p}: missing beside {stem.with_suffix('.csv').name}; these are not a run's records")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DamagedError(f"{meta_path}: unreadable metadata ({exc})") from None
    if not isinstance(meta, dict):
        raise DamagedError(f"{meta_path}: unreadable metadata (not a JSON object)")
    try:
        cfg = load_saved(cfg_path)
    except Exception as exc:  # a YAML or schema error: the record cannot say what run it is
        raise DamagedError(f"{cfg_path}: unreadable config ({' '.join(str(exc).split())[:200]})") from None
    family = cfg.env.get("family")
    if family == "mvc":
        from copier_run.combinatorial.mvc_run import MVC as problem
    elif family == "path_planning":
        from copier_run.combinatorial.path_run import PATH as problem
    else:
        raise DamagedError(f"{cfg_path}: env.family is {family!r}, not a combinatorial family")
    data = Path(str(meta.get("instances", "")))
    if not meta.get("instances"):
        raise DamagedError(f"{meta_path}: no 'instances' entry naming the run's instance set")
    if not data.is_absolute() and not data.exists() and root is not None and (root / data).exists():
        data = root / data
    if not (data / instlib.MANIFEST).exists():
        raise DamagedError(f"{meta_path}: its instance set {data} is missing ({instlib.MANIFEST} not found)")
    return CombPlan(cfg, stem, data, problem), meta
