"""Checks of single config values that every family makes: each refusal is a :class:`ConfigError`
naming the key and the value, raised before anything is built or written."""

from __future__ import annotations

import math
import os
from pathlib import Path

from copier_run.errors import ConfigError


#: the sane range of the integer keys every family has: beyond it a value is a typo, or overflows
SHARED_INT_RANGES = {"seed": (0, 2**31 - 1), "torch_threads": (1, 1024), "solve_jobs": (1, 256)}


def check_range(key: str, value, lo, hi) -> None:
    if not lo <= value <= hi:
        raise ConfigError(key, value, f"must lie in [{lo}, {hi}]")


def check_finite(key: str, value, lo: float | None = None, hi: float | None = None, open_lo: bool = False) -> None:
    """A finite float, optionally in [lo, hi] (or (lo, hi] with ``open_lo``)."""
    if not math.isfinite(value):
        raise ConfigError(key, value, "must be a finite number")
    if lo is not None and (value < lo or (open_lo and value == lo)):
        raise ConfigError(key, value, f"must be {'>' if open_lo else '>='} {lo}")
    if hi is not None and value > hi:
        raise ConfigError(key, value, f"must be <= {hi}")


def check_results_dir(results_dir: str) -> None:
    """The results folder must be a folder we can create and write, found before anything is written."""
    if not str(results_dir).strip():
        raise ConfigError("results_dir", repr(results_dir), "is empty: name a folder, e.g. results_dir=results/runs")
    path = Path(results_dir).absolute()
    for parent in (path, *path.parents):
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError("results_dir", results_dir, f"{parent} exists and is not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ConfigError("results_dir", results_dir, f"{parent} is not writable")
            break
