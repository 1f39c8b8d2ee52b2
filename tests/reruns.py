"""Which rows a committed run's re-run is compared with on this machine.

The committed runs' rows are bit-for-bit what the code makes on the machine kind that ran them. On
another kind (``copier_run.records.numerics_id``: CPU vendor, vector instruction set, family and model), the same
code and packages give other last bits of float sums: measured on x86_64-AuthenticAMD-avx2 against
the committed control runs, KL and auxiliary loss differ from the first iteration at about 2e-7 of
their value, and SCIP ends the MILP path baseline at another path (1.85584 against 1.85622 on
test_000, at the same 500 nodes). A tolerance would also pass a small change of the code, so the
comparison stays exact, against the rows that kind makes: ``results/reruns/<numerics id>/<the run's
path under results>.csv`` when that kind's re-run is recorded there, else the same path under the id
without family and model (the kinds recorded before the id had them: ``x86_64-AuthenticAMD-avx2``
and the avx512 kind before AMD family 26), else the run's own CSV.

Recording (``COPIER_RECORD_RERUNS=1 make test`` or pytest on the committed-run tests) writes this
kind's file (under the full id) from the re-run the test makes. It is only right with code that still makes the
committed rows on their own kind (the tests passing there), and it is committed with a note of the
commit it was recorded at.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

RESULTS = Path(__file__).resolve().parent.parent / "results"
RERUNS = RESULTS / "reruns"


def recording() -> bool:
    return os.environ.get("COPIER_RECORD_RERUNS") == "1"


def _relative(stem: Path) -> Path:
    stem = Path(stem).resolve()
    rel = stem.relative_to(RESULTS) if stem.is_relative_to(RESULTS) else Path("outside", stem.name)  # another reproduction's
    return rel.with_suffix(".csv")


def record_path(stem: Path) -> Path:
    """Where this machine kind's re-run rows of the run at ``stem`` are recorded (the full id)."""
    from copier_run.records import numerics_id

    return RERUNS / numerics_id() / _relative(stem)


def reference_path(stem: Path) -> Path:
    """This kind's recorded rows of the run at ``stem``: under the full id, else under the id without
    family and model; the full id's path (absent) when neither is recorded."""
    from copier_run.records import numerics_id

    full = record_path(stem)
    coarse = RERUNS / numerics_id(detail=False) / _relative(stem)
    return full if full.exists() or not coarse.exists() else coarse


def expected(stem: Path, committed: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """The run's committed rows, those this machine kind has recorded (same ``keys``) in their place."""
    path = reference_path(stem)
    if not path.exists():
        return committed
    mine = pd.read_csv(path)
    out = committed.set_index(keys)
    out.update(mine.set_index(keys)[[c for c in mine.columns if c not in keys]])
    return out.reset_index()[committed.columns]


def record(stem: Path, rows: pd.DataFrame, keys: list[str]) -> None:
    """Write (merge into) this machine kind's recorded re-run rows of the run at ``stem``."""
    path = record_path(stem)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        old = pd.read_csv(path).set_index(keys)
        rows = pd.concat([old[~old.index.isin(rows.set_index(keys).index)], rows.set_index(keys)]).reset_index()
    rows.sort_values(keys).to_csv(path, index=False)
