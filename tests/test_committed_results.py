"""The committed reproduction: results/control holds every run of the control table, the
committed tables and figures are exactly what the scripts make from those CSVs, and the code still
makes those CSVs (the first 25 iterations of one run per env, re-run in-process, row for row).

COPIER_COMMITTED_RESULTS=<folder> checks another reproduction's results/control instead."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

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


# ------------------------------------------------------------- the committed runs still reproduce

#: where the committed runs are read from (an override, e.g. a fresh reproduction elsewhere)
COMMITTED = Path(os.environ.get("COPIER_COMMITTED_RESULTS", str(RESULTS)))
#: iterations re-run per env: 25 is the first evaluation (eval_every=25 in experiment=control_table),
#: so training, diagnostics AND evaluation columns of rows 1..25 are compared
RERUN = {"acrobot": ("first_second", 25), "swimmer": ("odd_even", 25), "hopper": ("odd_even", 25)}


class _Stop(Exception):
    """Raised in place of the checkpoint at the last re-run iteration: rows 1..N are on disk then."""


@pytest.mark.parametrize("env", sorted(RERUN))
def test_committed_run_reproduces_its_first_iterations(env, tmp_path, monkeypatch):
    from omegaconf import OmegaConf

    from copier_run import checkpoint, runner
    from copier_run.config import RunConfig
    from copier_run.plan import make_plan
    from copier_run.records import read_rows

    views, n = RERUN[env]
    stem = COMMITTED / env / views / "copier" / "seed_0"
    assert json.loads(stem.with_suffix(".json").read_text())["status"] == "complete"
    cfg = OmegaConf.merge(OmegaConf.structured(RunConfig), OmegaConf.load(stem.with_suffix(".yaml")))
    assert cfg.eval_every == 25 and n % cfg.eval_every == 0
    # runtime keys only: where the rows go, silence, and a checkpoint (never written) at iteration n
    cfg.results_dir, cfg.quiet, cfg.checkpoint_every, cfg.overwrite = str(tmp_path), True, n, False
    plan = make_plan(cfg)
    assert plan.iterations > n

    def save(root, iteration, *args, **kwargs):
        if iteration == n:
            raise _Stop
        raise AssertionError(f"checkpoint at iteration {iteration}, expected only {n}")

    monkeypatch.setattr(checkpoint, "save", save)
    with pytest.raises(_Stop):
        runner.run(plan)

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]

    new = read_rows(plan.paths.csv)
    old = [r for r in read_rows(stem.with_suffix(".csv")) if int(r["iteration"]) <= n]
    assert len(new) == len(old) == 2 * n
    evaluated = [r for r in old if r["return_mean"] != "nan"]
    assert [int(r["iteration"]) for r in evaluated] == [n, n], "no evaluated row among those compared"
    for a, b in zip(strip(new), strip(old)):
        assert a == b, {k: (a[k], b[k]) for k in a if a[k] != b[k]}
