"""DAgger's solves on disk, so that a ranker's training killed part-way resumes at the solve.

A ranking view's DAgger call is one budgeted SCIP solve per instance and pass, plus one oracle solve
per validation instance the first time: 60 solves in round 0 at the MVC scales, which at 300-400
vertices is about an hour and a half of one core and at 400-500 over five hours, longer than a
session. A run's checkpoint is otherwise the round (its solutions and models), so each solve's
training pairs and objective are written here, keyed by everything the solve depends on: the
instance's name and target, the selector's mode, seed and beta, the node budget, SCIP's seed, the
features and, in DAgger's mixed passes, the scoring model's weights (:meth:`RankNet.digest`). A
resumed call reads the solves it had made, so it retrains the same rankers from the same pairs and
its later passes find their keys too; a solve whose inputs differ (another target, budget, or a
ranker trained on other pairs) has another key and is made afresh. Each run has its own store
(``seed_<n>.dagger/<view>/`` beside its records): a sibling's round 0 is shared by ``reuse.py``,
which also copies the sibling's round-0 entries into this store. Compressed, a solve is a few KB
(1540 pairs of a 327-vertex graph at 300 nodes: 4.2 KB), so a store is small enough to commit, with
a run in progress and with a complete one (it stays, for the runs beside it).

The rankers DAgger trains between passes are kept here too (``fits/``), keyed by a hash of their
training pairs, validation pairs and settings. Training on the same pairs is deterministic on one
machine but not across CPUs (another vector width rounds the sums differently), and a mixed pass's
key holds its ranker's weights: a clone resumed on another machine would retrain a ranker that
differs in the last bits, miss every later mixed solve and make them all again (at 400-500, every
round's mixed pass, minutes of SCIP a solve). Read back, the ranker is the one the solves were made
with, so its digest, and every key after it, is the same on any machine.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import pickle
import zipfile
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from copier_run.combinatorial.nodesel import PairExamples
from copier_run.records import _atomic_write

if TYPE_CHECKING:  # torch loads with the first ranker read, not with this module
    from copier_run.combinatorial.ranknet import RankNet, RankNetConfig


class PairStore:
    def __init__(self, folder: Path, after_put: Callable[[], None] | None = None):
        self.folder = Path(folder)
        self.after_put = after_put  # e.g. the run's metadata clocked: a launch killed next keeps these seconds

    def path(self, name: str, **inputs) -> Path:
        """Where the solve of instance ``name`` with these inputs keeps its pairs (a target dict is
        keyed by its sorted items; every other input by its JSON text)."""
        text = json.dumps({k: sorted(v.items()) if isinstance(v, dict) else v for k, v in inputs.items()},
                          sort_keys=True, default=repr)
        return self.folder / f"{name}.{hashlib.sha256(text.encode()).hexdigest()[:20]}.npz"

    def get(self, path: Path, pass_id: int, instance: int) -> tuple[PairExamples, float | None] | None:
        """The stored pairs and objective, or None when this solve was not made (or its file is
        unreadable: a write cut short never reaches this name, but a damaged disk could)."""
        try:
            with np.load(path) as z:
                good, other, objective = z["good"], z["other"], float(z["objective"])
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
            return None
        n = len(good)
        ex = PairExamples(good, other, np.full(n, pass_id, dtype=np.int64), np.full(n, instance, dtype=np.int64))
        return ex, None if math.isnan(objective) else objective

    def put(self, path: Path, ex: PairExamples, objective: float | None) -> None:
        buf = io.BytesIO()
        np.savez_compressed(buf, good=ex.good, other=ex.other, objective=np.float64("nan" if objective is None else objective))
        _write(path, buf.getvalue())
        if self.after_put is not None:
            self.after_put()

    def fit_path(self, good: np.ndarray, other: np.ndarray, val_good: np.ndarray | None,
                 val_other: np.ndarray | None, config: RankNetConfig) -> Path:
        """Where the ranker trained on these pairs with ``config`` is kept: the arrays' bytes (their
        order too: it fixes the minibatches) and the settings, hashed."""
        h = hashlib.sha256(json.dumps(asdict(config), sort_keys=True, default=list).encode())
        for a in (good, other, val_good, val_other):
            a = np.ascontiguousarray(np.zeros((0, 0)) if a is None else a, dtype=np.float32)
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
        return self.folder / "fits" / f"{h.hexdigest()[:20]}.pt"

    def get_fit(self, path: Path) -> RankNet | None:
        """The kept ranker, or None when that fit was not made (or its file is unreadable)."""
        from copier_run.combinatorial.ranknet import RankNet

        try:
            return RankNet.load(path)
        except (OSError, RuntimeError, EOFError, KeyError, ValueError, TypeError, pickle.UnpicklingError):
            return None

    def put_fit(self, path: Path, ranker: RankNet) -> None:
        buf = io.BytesIO()
        ranker.save(buf)
        _write(path, buf.getvalue())


def _write(path: Path, data: bytes) -> None:
    try:  # written beside and renamed: a kill mid-write leaves a stray temporary file, never a bad entry
        _atomic_write(path, data)
    except OSError as exc:  # a write's error names no file: the run's one line (a full disk) names this one
        exc.filename = exc.filename or str(path)
        raise
