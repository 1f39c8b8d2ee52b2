"""Reading and checking the control experiment's run CSVs (Section 6.1, Figure 4, Appendix table).

Shared by ``scripts/control_table.py`` and ``scripts/control_figure.py``. ``scripts/`` is not a
package: each of those scripts puts its own directory first on ``sys.path`` and then does a plain
``import control_data`` (tests load the scripts by file path, which runs that same line).

The layout read is the runner's (``copier_run.records``)::

    <results>/<env>/<views>/<method>/seed_<seed>.csv   long format, columns copier_run.records.COLUMNS
    <results>/<env>/<views>/<method>/seed_<seed>.json  metadata: "status", "iterations"

with ``<views>`` the paper's split of each env. A run is used only when it is complete: its JSON
says ``"status": "complete"``, and its CSV holds every iteration 1..N (N = the JSON's
``"iterations"``) exactly once for every view of the method, with a finite ``return_mean`` at the
last iteration (and a finite ``kl`` there for CoPiEr). Anything else raises :class:`DataError`
naming the file: a table must never be built silently from fewer or shorter runs than it claims.
A seed whose CSV does not exist is *missing* (reported, not an error unless ``--strict``).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from copier_run.records import COLUMNS

#: (folder name, column title, the paper's split) in the paper's column order
ENVS = [("acrobot", "Acrobot", "first_second"), ("swimmer", "Swimmer", "odd_even"), ("hopper", "Hopper", "odd_even")]
#: (row label, method, view) in the paper's row order
ROWS = [
    ("A (CoPiEr)", "copier", "A"),
    ("A (PG)", "single", "A"),
    ("A (All)", "union", "A"),
    ("B (CoPiEr)", "copier", "B"),
    ("B (PG)", "single", "B"),
    ("B (All)", "union", "B"),
    ("A + B", "full", "full"),
]
METHODS = ["copier", "single", "union", "full"]
#: the views each method's CSV must hold
METHOD_VIEWS = {"copier": ("A", "B"), "single": ("A", "B"), "union": ("A", "B"), "full": ("full",)}
#: x axis of Figure 4: the env steps the compared method used (CoPiEr: both views' samples)
X_COLUMN = {"copier": "total_timesteps", "single": "timesteps", "union": "timesteps", "full": "timesteps"}
DEFAULT_SEEDS = list(range(10))
#: metric -> (column, what it is). "train" is the one closest to garage's AverageReturn, which the
#: paper reports: the mean return of the episodes sampled for training in the iteration.
METRICS = {
    "greedy": ("return_mean", "greedy evaluation return (the policy's mean action, 10 fixed episode seeds)"),
    "stochastic": ("stoch_return_mean", "sampled-action evaluation return (the same 10 episode seeds)"),
    "train": ("train_return_mean", "mean return of the training episodes completed in the last iteration "
              "(the closest to garage's AverageReturn, the paper's metric)"),
}

INT_COLUMNS = ["iteration", "timesteps", "total_timesteps"]
TEXT_COLUMNS = ["view", "teacher"]
FLOAT_COLUMNS = [c for c in COLUMNS if c not in INT_COLUMNS + TEXT_COLUMNS]


def parse_args(argv: list[str] | None, prog: str, description: str, out: str, outputs: str, figure: bool = False) -> argparse.Namespace:
    """The command line both scripts share: where the runs are, where ``outputs`` go, the seeds."""
    ap = argparse.ArgumentParser(prog=prog, description=description)
    ap.add_argument("--results", type=Path, default=Path("results/control"), help="the control runs (default results/control)")
    ap.add_argument("--out", type=Path, default=Path(out), help=f"where {outputs} go (default {out})")
    ap.add_argument("--seeds", type=int, nargs="+", default=DEFAULT_SEEDS, help="seeds expected per cell (default 0..9)")
    ap.add_argument("--strict", action="store_true", help="missing cells or seeds are errors (exit 2)")
    if figure:
        ap.add_argument("--metric", choices=list(METRICS), default="greedy", help="the return plotted (default greedy)")
        ap.add_argument("--band", choices=["iqm", "std"], default="iqm",
                        help="iqm: IQM and its 95%% bootstrap interval (default); std: the paper's mean +- 1 std")
    return ap.parse_args(argv)


class DataError(Exception):
    """A run file that must not be used; ``str()`` is one line naming the file."""

    def __init__(self, path: Path, reason: str):
        self.path, self.reason = path, " ".join(str(reason).split())
        super().__init__(f"{path}: {self.reason}")


def read_run(csv_path: Path, method: str) -> pd.DataFrame:
    """One complete run's CSV, checked against its JSON; rows sorted by (iteration, view)."""
    meta_path = csv_path.with_suffix(".json")
    if not meta_path.exists():
        raise DataError(csv_path, f"partial run: no metadata file {meta_path.name} beside it")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DataError(meta_path, f"unreadable metadata: {e}") from None
    if not isinstance(meta, dict):
        raise DataError(meta_path, "unreadable metadata: not a JSON object")
    status = meta.get("status")
    if status != "complete":
        raise DataError(csv_path, f"partial run: {meta_path.name} has status {status!r}, not 'complete'")
    n_iter = meta.get("iterations")
    if not isinstance(n_iter, int) or isinstance(n_iter, bool) or n_iter < 1:
        raise DataError(meta_path, f"malformed metadata: 'iterations' is {n_iter!r}, not a positive integer")

    try:
        text = csv_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(csv_path, f"unreadable: {e}") from None
    if not text:
        raise DataError(csv_path, "malformed: empty file (no header)")
    if not text.endswith("\n"):
        raise DataError(csv_path, "malformed: the last line is unterminated (a write was cut off)")
    lines = list(csv.reader(io.StringIO(text)))
    header = lines[0]
    if header != COLUMNS:
        raise DataError(csv_path, f"malformed: header {','.join(header)!r} is not copier_run.records.COLUMNS")
    body = lines[1:]
    if not body:
        raise DataError(csv_path, "malformed: no rows")

    records = []
    for lineno, fields in enumerate(body, start=2):
        if len(fields) != len(COLUMNS):
            raise DataError(csv_path, f"malformed: line {lineno} has {len(fields)} fields, expected {len(COLUMNS)}")
        r = dict(zip(COLUMNS, fields))
        for col in COLUMNS:
            conv = int if col in INT_COLUMNS else float if col in FLOAT_COLUMNS else None  # float("nan") parses; "", "abc" raise
            if conv is None:
                continue
            try:
                r[col] = conv(r[col])
            except ValueError:
                raise DataError(csv_path, f"malformed: line {lineno}: {col}={r[col]!r} is not a number") from None
        records.append(r)
    views = METHOD_VIEWS[method]
    found = sorted({r["view"] for r in records})
    if found != sorted(views):
        raise DataError(csv_path, f"malformed: views {found} in the rows, expected {list(views)} for method {method}")
    last = max(r["iteration"] for r in records)
    if last < n_iter:
        raise DataError(csv_path, f"partial run: last iteration {last} < the {n_iter} iterations of {meta_path.name}")
    if last > n_iter:
        raise DataError(csv_path, f"malformed: iteration {last} beyond the {n_iter} iterations of {meta_path.name}")
    want = list(range(1, n_iter + 1))
    for v in views:
        its = sorted(r["iteration"] for r in records if r["view"] == v)
        if its != want:
            gaps = sorted(set(want) - set(its))
            dups = sorted({i for i in its if its.count(i) > 1})
            what = f"iterations {gaps[:5]} missing" if gaps else f"iterations {dups[:5]} repeated"
            raise DataError(csv_path, f"malformed: view {v}: {what}")
    records.sort(key=lambda r: (r["iteration"], r["view"]))
    # Every iteration trains each policy on the same batch, so the step counts are the iteration
    # times their value at iteration 1: an edited count is damage (the runner checks them exactly).
    first = {r["view"]: r for r in records if r["iteration"] == 1}
    for r in records:
        for col in ("timesteps", "total_timesteps"):
            if r[col] != r["iteration"] * first[r["view"]][col]:
                raise DataError(csv_path, f"malformed: view {r['view']}: {col}={r[col]} at iteration {r['iteration']}, "
                                          f"expected {r['iteration']} x {first[r['view']][col]} (its value at iteration 1)")
    for r in records:
        if r["iteration"] != n_iter:
            continue
        for col in ("return_mean", "stoch_return_mean"):
            if not math.isfinite(r[col]):
                raise DataError(csv_path, f"malformed: view {r['view']}: {col} at the last iteration {n_iter} is {r[col]}")
        if method == "copier" and not math.isfinite(r["kl"]):
            raise DataError(csv_path, f"malformed: view {r['view']}: kl at the last iteration {n_iter} is {r['kl']}")
    return pd.DataFrame.from_records(records, columns=COLUMNS)


@dataclass
class Cell:
    """The runs of one (env, method): one checked frame per seed found, and the seeds missing."""

    env: str
    views: str
    method: str
    folder: Path
    runs: dict[int, pd.DataFrame] = field(default_factory=dict)
    missing: list[int] = field(default_factory=list)

    @property
    def name(self) -> str:
        return f"{self.env}/{self.views}/{self.method}"


@dataclass
class Results:
    seeds: list[int]
    cells: dict[tuple[str, str], Cell]  # (env, method) -> Cell
    errors: list[DataError] = field(default_factory=list)  # files that must not be used

    def problems(self) -> list[str]:
        """One line per missing cell or cell with missing seeds (for stderr)."""
        seeds = " ".join(map(str, self.seeds))
        out = []
        for (env, method), c in self.cells.items():
            if not c.runs:
                out.append(f"missing: {c.name}: no CSVs for seeds {seeds} in {c.folder}")
            elif c.missing:
                out.append(
                    f"missing: {c.name}: seeds {' '.join(map(str, c.missing))} have no CSV "
                    f"(n={len(c.runs)} of {len(self.seeds)})"
                )
        return out


def load(results: Path, seeds: list[int]) -> Results:
    """Every (env, method) cell of the control experiment, for the given seeds (other seeds' files
    are not read). Every file that must not be used is collected in ``Results.errors``; callers
    refuse to write anything when it is not empty."""
    if not results.is_dir():
        return Results(list(seeds), {}, [DataError(results, "no such results folder")])
    cells, errors = {}, []
    for env, _, views in ENVS:
        for method in METHODS:
            folder = results / env / views / method
            c = Cell(env, views, method, folder)
            for s in seeds:
                p = folder / f"seed_{s}.csv"
                if not p.exists():
                    c.missing.append(s)
                    continue
                try:
                    c.runs[s] = read_run(p, method)
                except DataError as e:
                    errors.append(e)
            cells[(env, method)] = c
    return Results(list(seeds), cells, errors)


def finals(cell: Cell, view: str, column: str = "return_mean") -> list[float]:
    """``column`` at the last iteration of ``view``, one value per seed found, in seed order.

    ``train_return_mean`` is NaN in an iteration that completed no training episode; for it the
    last iteration that completed one counts (NaN only if none did).
    """
    out = []
    for s in sorted(cell.runs):
        d = cell.runs[s]
        d = d[d["view"] == view].sort_values("iteration")
        if column == "train_return_mean":
            d = d[d[column].notna()]
            out.append(float(d[column].iloc[-1]) if len(d) else float("nan"))
        else:
            out.append(float(d[column].iloc[-1]))
    return out


def final_kl(cell: Cell) -> list[float]:
    """Per seed: the final KL of the CoPiEr views, averaged over the views (A and B)."""
    out = []
    for s in sorted(cell.runs):
        d = cell.runs[s]
        last = d[d["iteration"] == d["iteration"].max()]
        out.append(float(last["kl"].mean()))
    return out


def report(prog: str, res: Results, strict: bool, file) -> int:
    """Print bad files (errors) and missing cells/seeds (errors with ``strict``, else notes) to
    ``file``, one line each; returns the exit code: 2 if nothing may be written, else 0."""
    for e in res.errors:
        print(f"{prog}: error: {e}", file=file)
    kind = "error" if strict else "warning"
    problems = res.problems()
    for line in problems:
        print(f"{prog}: {kind}: {line}", file=file)
    return 2 if res.errors or (strict and problems) else 0


def load_reported(prog: str, args: argparse.Namespace) -> tuple[Results, int]:
    """The runs of ``args.seeds`` under ``args.results``, their problems printed to stderr (see
    :func:`report`), and the exit code: non-zero means nothing may be written."""
    res = load(args.results, sorted(set(args.seeds)))
    return res, report(prog, res, args.strict, sys.stderr)
