"""The committed reproduction: results/control holds every run of the control table and
results/sweeps every run of the held-out sweeps that chose its settings; the committed tables and
figures are exactly what the scripts make from those CSVs, the claims, sweep and control tables of
docs/control.md are those files' tables, the env configs hold what the sweeps chose, and the code still makes those
CSVs (the first 25 iterations of one run per env and of two sweep runs, re-run in-process, row for
row, against the rows of this machine kind where they are recorded: tests/reruns.py).

COPIER_COMMITTED_RESULTS=<folder> checks another reproduction's results/control instead."""

from __future__ import annotations

import importlib.util

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import reruns

ROOT = Path(__file__).resolve().parent.parent
RESULTS, TABLES, FIGURES = ROOT / "results" / "control", ROOT / "results" / "tables", ROOT / "results" / "figures"
SWEEPS = ROOT / "results" / "sweeps"
SEEDS = 10


def regenerate(script: str, out: Path, *extra: str, results: Path = RESULTS) -> None:
    strict = ["--strict"] if script != "sweep_table.py" else []
    p = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / script), "--results", str(results), "--out", str(out), *strict, *extra],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr


def test_committed_results_cover_every_row_env_and_seed():
    d = pd.read_csv(TABLES / "control.csv")
    returns = d[d["metric"] != "kl"]
    assert len(returns) == 3 * 7 * 3  # three metrics
    assert (returns["n"] == SEEDS).all() and (returns["n_expected"] == SEEDS).all()
    for method in ("copier", "single", "union", "full"):
        csvs = sorted(RESULTS.glob(f"*/*/{method}/seed_*.csv"))
        assert sorted(int(p.stem.split("_")[1]) for p in csvs) == sorted(list(range(SEEDS)) * 3), method
        assert all(p.with_suffix(".json").exists() and p.with_suffix(".yaml").exists() for p in csvs)


def test_committed_tables_regenerate_byte_for_byte(tmp_path):
    regenerate("control_table.py", tmp_path)
    regenerate("control_claims.py", tmp_path)
    regenerate("sweep_table.py", tmp_path, results=SWEEPS)
    for name in ("control.md", "control.tex", "control.csv", "control_poi.csv", "control_claims.md",
                 "control_claims.csv", "sweep.md", "sweep.csv"):
        assert (tmp_path / name).read_bytes() == (TABLES / name).read_bytes(), name


def test_committed_figures_regenerate_byte_for_byte(tmp_path):
    regenerate("control_figure.py", tmp_path)
    regenerate("control_figure.py", tmp_path, "--metric", "train")
    for name in ("control.png", "control.pdf", "control_train.png", "control_train.pdf"):
        assert (tmp_path / name).read_bytes() == (FIGURES / name).read_bytes(), name


def tables(md: str) -> list[str]:
    """Each markdown table of ``md`` (a run of lines starting with "|"), as one string."""
    out, cur = [], []
    for line in md.splitlines() + [""]:
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            out.append("\n".join(cur))
            cur = []
    return out


#: the one documentation page that copies the tables of each generated file in results/tables/
TABLE_PAGES = {
    "control.md": "docs/control.md", "control_claims.md": "docs/control.md", "sweep.md": "docs/control.md",
    "mvc.md": "docs/mvc.md", "mvc_claims.md": "docs/mvc.md", "mvc_labels.md": "docs/mvc.md",
    "sweep_mvc.md": "docs/mvc.md", "sweep_ilp.md": "docs/mvc.md",
    "path.md": "docs/path.md", "path_claims.md": "docs/path.md", "sweep_path.md": "docs/path.md",
}


def page_text(name: str) -> tuple[str, str]:
    """(the page that copies results/tables/<name>, its text)"""
    page = TABLE_PAGES[name]
    return page, (ROOT / page).read_text(encoding="utf-8")


def assert_docs_copy(names, make: str) -> None:
    """Every markdown table of each generated file in results/tables/ stands as it is in its page (TABLE_PAGES)."""
    for name in names:
        page, text = page_text(name)
        found = tables((TABLES / name).read_text(encoding="utf-8"))
        assert found, name
        for t in found:
            assert t in text, f"{page}'s copy of a table of {name} differs: run {make}"


def test_docs_control_page_copies_the_claims_sweep_and_control_tables():
    for name, n in (("control_claims.md", 1), ("sweep.md", 2)):
        page, text = page_text(name)
        found = tables((TABLES / name).read_text(encoding="utf-8"))
        assert len(found) == n, name
        for t in found:
            assert t in text, f"{page}'s copy of a table of {name} differs: run make table-control table-sweep"
    # control.md: per metric (greedy, stochastic, train) mean ± std, IQM, P(CoPiEr > PG); then the KL.
    # Its page shows greedy's and train's mean ± std and P, and the KL.
    page, text = page_text("control.md")
    found = tables((TABLES / "control.md").read_text(encoding="utf-8"))
    assert len(found) == 3 * 3 + 1
    for i in (0, 2, 6, 8, 9):
        assert found[i] in text, f"{page}'s copy of table {i} of control.md differs"


def test_env_configs_hold_what_the_sweeps_chose():
    import yaml

    d = pd.read_csv(TABLES / "sweep.csv")
    chosen = d[d["chosen"]]
    for env in ("acrobot", "swimmer", "hopper"):
        cfg = yaml.safe_load((ROOT / "configs" / "env" / f"{env}.yaml").read_text())
        lam = chosen[(chosen["sweep"] == "lam") & (chosen["env"] == env)]["setting"].unique()
        assert list(lam) == [f"lam={cfg['lam']}"], env
    learner = yaml.safe_load((ROOT / "configs" / "env" / "swimmer.yaml").read_text())["learner"]
    setting = chosen[chosen["sweep"] == "swimmer_learner"]["setting"].unique()
    assert list(setting) == [f"gamma={learner['gamma']}, {learner['n_steps']} x {learner['n_envs']}"]


# ------------------------------------------------------------- the committed runs still reproduce

#: where the committed runs are read from (an override, e.g. a fresh reproduction elsewhere)
COMMITTED = Path(os.environ.get("COPIER_COMMITTED_RESULTS", str(RESULTS)))
#: the runs whose first iterations are re-run: 25 is the first evaluation (eval_every=25 in
#: experiment=control_table and the sweeps), so training, diagnostics AND evaluation columns of
#: rows 1..25 are compared
RERUN = {
    "acrobot": COMMITTED / "acrobot" / "first_second" / "copier" / "seed_0",
    "swimmer": COMMITTED / "swimmer" / "odd_even" / "copier" / "seed_0",
    "hopper": COMMITTED / "hopper" / "odd_even" / "copier" / "seed_0",
    "sweep-swimmer": SWEEPS / "swimmer" / "gamma0.99_1000x2" / "swimmer" / "odd_even" / "single" / "seed_100",
    "sweep-lam": SWEEPS / "lam" / "lam0.03" / "acrobot" / "first_second" / "copier" / "seed_101",
}
N_RERUN = 25


class _Stop(Exception):
    """Raised in place of the checkpoint at the last re-run iteration: rows 1..N are on disk then."""


@pytest.mark.parametrize("name", sorted(RERUN))
def test_committed_run_reproduces_its_first_iterations(name, tmp_path, monkeypatch):
    from copier_run.control import checkpoint, runner
    from copier_run.config import load_saved
    from copier_run.families import make_plan
    from copier_run.records import read_rows

    stem, n = RERUN[name], N_RERUN
    assert json.loads(stem.with_suffix(".json").read_text())["status"] == "complete"
    cfg = load_saved(stem.with_suffix(".yaml"))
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
    if reruns.recording():
        reruns.record_path(stem).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(plan.paths.csv, reruns.record_path(stem))
    reference = reruns.reference_path(stem)  # this machine kind's rows where they differ (tests/reruns.py)
    source = reference if reference.exists() else stem.with_suffix(".csv")
    old = [r for r in read_rows(source) if int(r["iteration"]) <= n]
    assert len(new) == len(old) == 2 * n
    evaluated = [r for r in old if r["return_mean"] != "nan"]
    assert [int(r["iteration"]) for r in evaluated] == [n, n], "no evaluated row among those compared"
    for a, b in zip(strip(new), strip(old)):
        assert a == b, {k: (a[k], b[k]) for k in a if a[k] != b[k]}


#: the committed combinatorial runs and the command line that makes each (with method=<folder>)
COMMITTED_COMB = {"results/mvc/100-200": ["env=mvc", "experiment=mvc_figure5"],
                  "results/path_planning/code_n20": ["env=path_planning", "experiment=path_figure"]}


@pytest.mark.parametrize("folder,args", COMMITTED_COMB.items(), ids=["mvc", "path_planning"])
def test_every_committed_combinatorial_run_is_what_its_make_target_composes_now(folder, args, monkeypatch):
    """`make reproduce-mvc` / `reproduce-path` find each committed run complete, not "a different config"
    (the runner's own comparison, experiment.record_diffs): a changed shipped setting that the committed
    run did not use fails here, until the run is made again with it."""
    from copier_run.cli import CONFIGS
    from copier_run.combinatorial.experiment import record_diffs
    from copier_run.precheck import plan_job

    monkeypatch.chdir(ROOT)  # the configs' results_dir and data_dir are relative to the clone
    runs = sorted((p.parent.name, int(p.stem.split("_")[1])) for p in (ROOT / folder).glob("*/seed_*.yaml"))
    assert len({m for m, s in runs if s == 0}) >= 6, runs
    for method, seed in runs:  # the training seeds too (make reproduce-mvc's MVC_SEEDS)
        if method == "gurobi" and importlib.util.find_spec("gurobipy") is None:
            continue  # the make targets add gurobi only where gurobipy is installed (Makefile: PATH_ALL, MVC_ALL)
        problem, plan = plan_job(CONFIGS, [*args, f"method={method}", f"seed={seed}"])
        assert problem is None, problem
        assert record_diffs(plan) == [], (folder, method, seed)
