"""Per-run records: the long-format CSV, the resolved config and the metadata beside it.

Layout: ``<results_dir>/<env>/<views>/<method>/seed_<seed>.csv`` with ``.yaml`` (resolved config),
``.json`` (metadata) and ``.ckpt/`` (checkpoints) next to it. Rows are appended and flushed to disk
one iteration at a time, each iteration in a single write, so a crash never leaves a half row that
a reader would take for data; :func:`read_rows` drops an unterminated last line if one exists.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import socket
import subprocess
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Callable

import numpy as np

COLUMNS = [
    "iteration",  # 1-based
    "view",  # A, B, (C, ...) or full
    "timesteps",  # env steps this view's policy has been trained on
    "total_timesteps",  # env steps of the whole run
    "return_mean",  # greedy evaluation return over eval_episodes (NaN where not evaluated)
    "return_std",
    "stoch_return_mean",  # the same episodes with sampled actions (NaN where not evaluated)
    "stoch_return_std",
    "train_return_mean",  # mean return of the training episodes completed this iteration
    "kl",  # mean KL(partner || view) on the view's visited states (NaN without partners)
    "aux_loss",  # mean auxiliary loss C over this iteration's gradient steps (NaN if none)
    "lam",  # weight of the auxiliary loss this iteration
    "teacher",  # trajectory exchange: the view that handed over demonstrations ('' if none)
    "entropy",  # mean policy entropy on the visited states
    "agreement",  # share of visited states where the view's and its partner's greedy actions agree
    "theorem2_bound",  # Theorem 2's bound on the view's error rate (NaN where vacuous: some zeta_i <= 0 or b_i > 1)
    "wall_time_s",  # seconds since the run (or its first launch) started
]


@dataclass(frozen=True)
class RunPaths:
    csv: Path
    config: Path
    meta: Path
    ckpt: Path
    lock: Path

    @classmethod
    def at(cls, results_dir: str, env: str, views: str, method: str, seed: int) -> "RunPaths":
        base = Path(results_dir) / env / views / method / f"seed_{seed}"
        return cls(*(base.with_suffix(s) for s in (".csv", ".yaml", ".json", ".ckpt", ".lock")))


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "nan" if math.isnan(v) else repr(float(v))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)


class CsvLog:
    """Append-only CSV writer; every ``append`` is one write, flushed and fsynced."""

    def __init__(self, path: Path):
        self.path = path
        if not path.exists() or path.stat().st_size == 0:
            _atomic_write(path, ",".join(COLUMNS) + "\n")

    def append(self, rows: list[dict]) -> None:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        for r in rows:
            w.writerow([_fmt(r[c]) for c in COLUMNS])
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())


def read_rows(path: Path) -> list[dict]:
    """The complete rows of a run CSV (an unterminated last line, if a crash left one, is ignored)."""
    text = path.read_text(encoding="utf-8")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


def truncate(path: Path, last_iteration: int, rows_per_iteration: int | None = None) -> None:
    """Keep the rows of iterations <= last_iteration (resuming from that checkpoint).

    Rows are kept up to the first one that is not whole or belongs to a later iteration, and at
    most ``last_iteration * rows_per_iteration`` of them, so a damaged tail (which
    :func:`check_csv` found to lie after that prefix, duplicates included) is dropped whole.
    """
    lines = path.read_text(encoding="utf-8", errors="replace").split("\n")
    kept = [",".join(COLUMNS)]
    body = lines[1:-1]  # lines[-1] is '' or an unterminated last line: never kept
    if rows_per_iteration is not None:
        body = body[: last_iteration * rows_per_iteration]
    for line in body:
        fields = next(csv.reader([line])) if line else []
        try:
            ok = len(fields) == len(COLUMNS) and int(fields[0]) <= last_iteration
        except ValueError:
            ok = False
        if not ok:
            break
        kept.append(line)
    _atomic_write(path, "\n".join(kept) + "\n")


#: columns that must parse as numbers in every whole row (``teacher`` and ``view`` are text)
NUMERIC = [c for c in COLUMNS if c not in ("view", "teacher")]


@dataclass(frozen=True)
class CsvCheck:
    """How much of a run CSV can be trusted.

    ``good``: iterations 1..good are on disk whole, each with exactly one row per view, in order;
    ``problem``: the first thing wrong after them (None if the file is exactly those rows).
    """

    good: int
    problem: str | None


#: what :func:`check_csv` holds a row's derived columns against: ``(iteration, row) -> {column:
#: (allowed value, ...)}``, a value being a float (NaN matches NaN) or, for text columns, a str
Derived = Callable[[int, dict], dict[str, tuple]]


def _matches(text: str, allowed: tuple) -> bool:
    for a in allowed:
        if isinstance(a, str):
            if text == a:
                return True
        else:
            v = float(text)
            if v == a or (math.isnan(v) and math.isnan(a)):
                return True
    return False


def check_csv(path: Path, views: list[str], derived: Derived | None = None) -> CsvCheck:
    """Check a run CSV against the schema: the header, then (iteration, view) rows 1..last once each.

    A row is whole when it has every column, its numeric columns parse and, with ``derived``, the
    columns its iteration and the config fix (``timesteps``, ``total_timesteps``, ``lam``, ...)
    hold those values; anything else (a half-written last line, missing, duplicated or
    out-of-order rows, an edited step count) ends the trusted prefix.
    """
    if not path.exists():
        return CsvCheck(0, "the file is missing")
    text = path.read_text(encoding="utf-8", errors="replace")
    lines = text.split("\n")
    if lines[0].split(",") != COLUMNS:
        return CsvCheck(0, "its header is not the run CSV header")
    body, tail = lines[1:-1], lines[-1]  # tail: text after the last newline ('' if none)
    expected = [(it, v) for it in range(1, len(body) + 2) for v in views]
    good = 0
    for n, line in enumerate(body):
        fields = next(csv.reader([line])) if line else []
        it, view = expected[n]
        where = f"line {n + 2}"
        if len(fields) != len(COLUMNS):
            return CsvCheck(good, f"{where} has {len(fields)} of {len(COLUMNS)} columns")
        row = dict(zip(COLUMNS, fields))
        try:
            for c in NUMERIC:
                float(row[c])
            got = (int(row["iteration"]), row["view"])
        except ValueError:
            return CsvCheck(good, f"{where} has a value that is not a number")
        if got != (it, view):
            seen = set(expected[:n])
            kind = "a duplicate row" if got in seen else "a row out of order (rows are missing before it)"
            return CsvCheck(good, f"{where} is {kind}: iteration {got[0]} view {got[1]}, expected iteration {it} view {view}")
        for c, allowed in (derived(it, row) if derived else {}).items():
            if not _matches(row[c], allowed):
                text = c in ("view", "teacher")
                want = " or ".join(repr(a) if text else _fmt(a) for a in allowed)
                got = repr(row[c]) if text else row[c]
                return CsvCheck(good, f"{where} has {c}={got}, but iteration {it} of view {view} has {c}={want}")
        if view == views[-1]:
            good = it
    if tail:
        return CsvCheck(good, "its last line is half-written")
    if len(body) % len(views):
        it = good + 1
        missing = views[len(body) % len(views):]
        return CsvCheck(good, f"iteration {it} has no row for view {', '.join(missing)}")
    return CsvCheck(good, None)


def last_iteration(path: Path) -> int:
    rows = read_rows(path) if path.exists() else []
    return max((int(r["iteration"]) for r in rows), default=0)


def _atomic_write(path: Path, text: str | bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(text if isinstance(text, bytes) else text.encode("utf-8"))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json(path: Path, data: dict) -> None:
    _atomic_write(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def write_text(path: Path, text: str) -> None:
    _atomic_write(path, text)


def diff_configs(old: dict, new: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested config dicts."""
    keys = sorted(set(old) | set(new))
    out = []
    for k in keys:
        a, b = old.get(k), new.get(k)
        name = f"{prefix}{k}"
        if isinstance(a, dict) and isinstance(b, dict):
            out += diff_configs(a, b, name + ".")
        elif a != b:
            out.append(f"{name} ({a} -> {b})")
    return out


def numerics_id(cpuinfo: str | Path = "/proc/cpuinfo", detail: bool = True) -> str:
    """The machine kind a run's floats depend on beyond the code and the pinned packages: architecture,
    CPU vendor, the widest vector instruction set torch, numpy and MKL dispatch to at run time, and the
    CPU's family and model (``x86_64-AuthenticAMD-avx512-family26-model2``). The same code gives
    bit-identical rows on the same kind; on another kind the last bits of float sums differ, an RL run
    drifts from the first update and SCIP may end at another of equally good nodes (measured:
    docs/records.md). Family and model are there because two avx512 generations of one vendor were
    measured to differ (AMD family 26 against the earlier avx512 kind); ``detail=False`` gives the id
    without them, which is how the kinds measured before that were named."""
    vendor, flags, cpu = "unknown", set(), {}
    try:
        with open(cpuinfo, encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "vendor_id":
                    vendor = value.strip()
                elif key in ("cpu family", "model"):
                    cpu[key] = value.strip()
                elif key == "flags":
                    flags = set(value.split())
                    break  # the first processor's block says it all
    except OSError:
        pass
    isa = ("avx512" if {"avx512f", "avx512bw", "avx512vl", "avx512dq"} <= flags else
           "avx2" if {"avx2", "fma"} <= flags else "baseline")
    kind = f"{platform.machine()}-{vendor}-{isa}"
    if detail and "cpu family" in cpu and "model" in cpu:
        kind += f"-family{cpu['cpu family']}-model{cpu['model']}"
    return kind


def metadata_dict() -> dict:
    """Package versions, git commit, host and machine kind (numerics_id), for the run's JSON."""
    versions = {}
    for pkg in ("copier-run", "torch", "stable-baselines3", "gymnasium", "mujoco", "hydra-core", "numpy", "pandas",
                "PySCIPOpt"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=5
        ).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {
        "versions": versions,
        "git_commit": commit,
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "numerics": numerics_id(),
        "python": platform.python_version(),
    }
