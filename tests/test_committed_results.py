"""The committed reproduction: results/control holds every run of the control table, and the
committed tables and figures are exactly what the scripts make from those CSVs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
RESULTS, TABLES, FIGURES = ROOT / "results" / "control", ROOT / "results" / "tables", ROOT / "results" / "figures"


def regenerate(script: str, out: Path) -> None:
    p = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / script), "--results", str(RESULTS), "--out", str(out), "--strict"],
        capture_output=True, text=True, timeout=300,
    )
    assert p.returncode == 0, p.stderr


def test_committed_results_cover_every_row_env_and_seed():
    d = pd.read_csv(TABLES / "control.csv")
    returns = d[~d["row"].str.startswith("final KL")]
    assert len(returns) == 7 * 3
    assert (returns["n"] == 5).all() and (returns["n_expected"] == 5).all()
    for method, n_views in (("copier", 2), ("single", 2), ("union", 2), ("full", 1)):
        csvs = sorted(RESULTS.glob(f"*/*/{method}/seed_*.csv"))
        assert len(csvs) == 3 * 5, method
        assert all(p.with_suffix(".json").exists() and p.with_suffix(".yaml").exists() for p in csvs)


def test_committed_tables_regenerate_byte_for_byte(tmp_path):
    regenerate("control_table.py", tmp_path)
    for name in ("control.md", "control.tex", "control.csv"):
        assert (tmp_path / name).read_bytes() == (TABLES / name).read_bytes(), name


def test_committed_figures_regenerate_byte_for_byte(tmp_path):
    regenerate("control_figure.py", tmp_path)
    for name in ("control.png", "control.pdf"):
        assert (tmp_path / name).read_bytes() == (FIGURES / name).read_bytes(), name
