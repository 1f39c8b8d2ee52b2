"""The control experiment's table and figure scripts (scripts/control_table.py, control_figure.py).

Synthetic run folders with known final returns are written under pytest's temporary folders with
the runner's own writer (``copier_run.records.CsvLog``, the exact ``COLUMNS``) and a matching
``.json`` (status complete, iterations). The scripts are run in-process through ``main(argv)``
(loaded by file path) and, for the CLI and byte-for-byte checks, as subprocesses.
"""

from __future__ import annotations

import importlib.util
import math
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from copier_run.records import COLUMNS, CsvLog, truncate, write_json

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts"
SEEDS = [0, 1, 2, 3, 4]
ENVS = {"acrobot": "first_second", "swimmer": "odd_even", "hopper": "odd_even"}
ENV_TITLES = {"acrobot": "Acrobot", "swimmer": "Swimmer", "hopper": "Hopper"}
ROWS = [
    ("A (CoPiEr)", "copier", "A"), ("A (PG)", "single", "A"), ("A (All)", "union", "A"),
    ("B (CoPiEr)", "copier", "B"), ("B (PG)", "single", "B"), ("B (All)", "union", "B"),
    ("A + B", "full", "full"),
]
VIEWS = {"copier": ["A", "B"], "single": ["A", "B"], "union": ["A", "B"], "full": ["full"]}
#: CoPiEr spends the budget on two views, so it runs half the iterations of the baselines
ITERATIONS = {"copier": 4, "single": 8, "union": 8, "full": 8}
BATCH = 100
EVAL_EVERY = 3  # and the last iteration, always
CSV_COLUMNS = ["metric", "row", "env", "mean", "std", "n", "n_expected", "iqm", "ci_low", "ci_high"]
METRICS = ["greedy", "stochastic", "train"]
#: the sampled-action and training-episode returns sit this far below the greedy one
OFFSET = {"greedy": 0.0, "stochastic": 5.0, "train": 1.0}
KL_ROW = "final KL (CoPiEr)"

BASE = {"acrobot": -150.0, "swimmer": 100.0, "hopper": 200.0}
METHOD_OFF = {"copier": 40.0, "single": 35.0, "union": -20.0, "full": 60.0}
VIEW_OFF = {"A": 5.0, "B": -7.5, "full": 0.0}
SPREAD = [3.0, -1.5, 7.25, -4.0, 12.5]  # skewed, so the IQM differs from the mean
KL_SCALE = {"acrobot": 0.01, "swimmer": 0.2, "hopper": 1 / 3}
#: one cell given by hand: Acrobot, A (CoPiEr)
HAND = [-80.0, -90.0, -85.0, -95.0, -82.0]


def final_return(env: str, method: str, view: str, seed: int) -> float:
    if (env, method, view) == ("acrobot", "copier", "A"):
        return HAND[seed]
    return BASE[env] + METHOD_OFF[method] + VIEW_OFF[view] + SPREAD[seed] * (1.0 + 0.5 * len(view))


def final_kl(env: str, view: str, seed: int) -> float:
    return KL_SCALE[env] * (seed + 1) * (1.0 if view == "A" else 3.0)


def write_run(root: Path, env: str, method: str, seed: int) -> Path:
    """One complete run's CSV (with CsvLog, the runner's writer) and JSON; evaluated every
    EVAL_EVERY iterations and at the last one."""
    n = ITERATIONS[method]
    path = root / env / ENVS[env] / method / f"seed_{seed}.csv"
    log = CsvLog(path)
    for it in range(1, n + 1):
        rows = []
        evaluated = it % EVAL_EVERY == 0 or it == n
        for v in VIEWS[method]:
            final = final_return(env, method, v, seed)
            ret = (final if it == n else final - 20.0 * (n - it)) if evaluated else float("nan")
            kl = final_kl(env, v, seed) * (1.0 + (n - it)) if method == "copier" else float("nan")
            total = (2 if method in ("copier", "single") else 1) * BATCH * it
            rows.append({
                "iteration": it, "view": v, "timesteps": BATCH * it, "total_timesteps": total,
                "return_mean": ret, "return_std": 1.0 if evaluated else float("nan"),
                "stoch_return_mean": ret - OFFSET["stochastic"], "stoch_return_std": 2.0 if evaluated else float("nan"),
                # training episodes end in every iteration but the second-to-last (NaN there)
                # (full: in none of the last iteration, so its last finite value, iteration n - 1's, counts)
                "train_return_mean": float("nan") if it == n - (0 if method == "full" else 1)
                else (final if it == n else final - 20.0 * (n - it)) - OFFSET["train"],
                "kl": kl, "aux_loss": kl / 2 if method == "copier" else float("nan"),
                "lam": 0.01 if method == "copier" else 0.0, "teacher": "", "entropy": 0.5,
                "agreement": 0.75, "theorem2_bound": float("nan"), "wall_time_s": 0.5 * it,
            })
        log.append(rows)
    write_json(path.with_suffix(".json"), {"status": "complete", "iterations": n, "started": "x"})
    return path


@pytest.fixture(scope="module")
def complete(tmp_path_factory) -> Path:
    """Every cell, every seed; shared by the module, so tests must not modify it."""
    root = tmp_path_factory.mktemp("control")
    for env in ENVS:
        for method in VIEWS:
            for s in SEEDS:
                write_run(root, env, method, s)
    return root


@pytest.fixture
def results(complete, tmp_path) -> Path:
    """A private, modifiable copy of the complete run folders."""
    dst = tmp_path / "control"
    shutil.copytree(complete, dst)
    return dst


@pytest.fixture
def one_cell(tmp_path) -> Path:
    """Only swimmer/odd_even/union, every seed (the other cells are missing), modifiable. (Small on
    purpose: deleting files is slow on some disks and pytest deletes old temporary folders.)"""
    root = tmp_path / "control"
    for s in SEEDS:
        write_run(root, "swimmer", "union", s)
    return root


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def table():
    return load_script("control_table")


@pytest.fixture(scope="module")
def figure():
    return load_script("control_figure")


def run_table(table, results: Path, out: Path, *extra: str) -> int:
    return table.main(["--results", str(results), "--out", str(out), "--seeds", *map(str, SEEDS), *extra])


def read_csv(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "control.csv")


def cell(d: pd.DataFrame, row: str, env: str, metric: str = "greedy") -> pd.Series:
    if row == KL_ROW:
        metric = "kl"
    r = d[(d["metric"] == metric) & (d["row"] == row) & (d["env"] == env)]
    assert len(r) == 1, (row, env)
    return r.iloc[0]


def md_row(md: str, label: str, table_index: int = 0) -> list[str]:
    """The cells of the row ``label`` in markdown table ``table_index`` (per metric: mean ± std, IQM)."""
    hits = [line for line in md.splitlines() if line.startswith(f"| {label} |")]
    return [c.strip() for c in hits[table_index].strip("|").split("|")][1:]


def iqm5(x) -> float:
    """Interquartile mean of 5 values by hand: a quarter of 5 trims one value from each end."""
    assert len(x) == 5
    return statistics.mean(sorted(x)[1:4])


def exact_bootstrap_iqms(x: list[float]) -> np.ndarray:
    """The IQM of every one of the 5^5 = 3125 equally likely resamples of x (brute force)."""
    idx = np.array(np.meshgrid(*[range(5)] * 5, indexing="ij")).reshape(5, -1).T
    return np.sort(np.sort(np.asarray(x)[idx], axis=1)[:, 1:4].mean(axis=1))


# ----------------------------------------------------------------------------------------- table


def test_cells_mean_std_n(table, complete, tmp_path, capsys):
    out = tmp_path / "tables"
    assert run_table(table, complete, out) == 0
    assert capsys.readouterr().err == ""  # nothing missing, nothing to report
    d = read_csv(out)
    # the hand-computed cell: mean -86.4, deviations 6.4 -3.6 1.4 -8.6 4.4 -> sum of squares 149.2
    hand = cell(d, "A (CoPiEr)", "acrobot")
    assert hand["mean"] == pytest.approx(-86.4, abs=1e-6)
    assert hand["std"] == pytest.approx(math.sqrt(149.2 / 4), abs=1e-6)
    assert hand["n"] == 5 and hand["n_expected"] == 5
    md = (out / "control.md").read_text(encoding="utf-8")
    assert md_row(md, "A (CoPiEr)")[0] == "−86.40 ± 6.11"
    for label, method, view in ROWS:
        for env in ENVS:
            x = [final_return(env, method, view, s) for s in SEEDS]
            c = cell(d, label, env)
            assert c["mean"] == pytest.approx(statistics.mean(x), abs=1e-6)
            assert c["std"] == pytest.approx(statistics.stdev(x), abs=1e-6)  # sample std, ddof=1
            assert c["n"] == 5
    # the table's layout is the paper's, once per metric
    for metric in METRICS:
        block = md.split(f"## Metric `{metric}`")[1].split("IQM [95% CI]:")[0]
        labels = [line.split("|")[1].strip() for line in block.splitlines() if line.startswith("| ") and "---" not in line]
        assert labels == ["", *[r[0] for r in ROWS]]
    # the other metrics: the stochastic return sits 5 below the greedy one; the training-episode
    # return 1 below, except A + B, whose last iteration completed no episode: iteration n - 1's counts
    for label, method, view in ROWS:
        for env in ENVS:
            greedy = statistics.mean(final_return(env, method, view, s) for s in SEEDS)
            assert cell(d, label, env, "stochastic")["mean"] == pytest.approx(greedy - 5.0, abs=1e-6)
            train = greedy - 1.0 - (20.0 if method == "full" else 0.0)
            assert cell(d, label, env, "train")["mean"] == pytest.approx(train, abs=1e-6)
    assert "| | Acrobot | Swimmer | Hopper |" in md
    swimmer_b_pg = [final_return("swimmer", "single", "B", s) for s in SEEDS]
    assert md_row(md, "B (PG)")[1] == f"{statistics.mean(swimmer_b_pg):.2f} ± {statistics.stdev(swimmer_b_pg):.2f}"
    tex = (out / "control.tex").read_text(encoding="utf-8")
    assert "A (CoPiEr) & $-86.40 \\pm 6.11$ &" in tex
    assert tex.count("\\begin{tabular}") == 7  # 2 per metric, and the KL


def test_iqm_and_bootstrap_ci(table, complete, tmp_path):
    out = tmp_path / "tables"
    assert run_table(table, complete, out) == 0
    d = read_csv(out)
    # by hand: sorted -95 -90 -85 -82 -80, a quarter of 5 trims one from each end
    assert cell(d, "A (CoPiEr)", "acrobot")["iqm"] == pytest.approx((-90 - 85 - 82) / 3, abs=1e-6)
    for label, method, view in ROWS:
        for env in ENVS:
            x = [final_return(env, method, view, s) for s in SEEDS]
            c = cell(d, label, env)
            assert c["iqm"] == pytest.approx(iqm5(x), abs=1e-6)
            assert c["iqm"] != pytest.approx(c["mean"], abs=1e-3)  # the skewed spread: not the mean
            # the percentile interval of 9999 random resamples against the exact bootstrap
            # distribution (all 3125 resamples): its 2.5% / 97.5% points must fall between the exact
            # 1.5% and 3.5% (96.5% and 98.5%) quantiles; the Monte Carlo error of a 2.5% point's
            # probability is sqrt(0.025 * 0.975 / 9999) = 0.0016, so +-1% is ~6 standard errors
            exact = exact_bootstrap_iqms(x)
            assert np.quantile(exact, 0.015) - 1e-9 <= c["ci_low"] <= np.quantile(exact, 0.035) + 1e-9, (label, env)
            assert np.quantile(exact, 0.965) - 1e-9 <= c["ci_high"] <= np.quantile(exact, 0.985) + 1e-9, (label, env)
            assert c["ci_low"] < c["iqm"] < c["ci_high"]
    md = (out / "control.md").read_text(encoding="utf-8")
    c = cell(d, "A (CoPiEr)", "acrobot")
    assert md_row(md, "A (CoPiEr)", 1)[0] == f"−85.67 [{c['ci_low']:.2f}, {c['ci_high']:.2f}]".replace("-", "−")


def test_final_kl_row(table, complete, tmp_path):
    out = tmp_path / "tables"
    assert run_table(table, complete, out) == 0
    d = read_csv(out)
    for env in ENVS:
        per_seed = [(final_kl(env, "A", s) + final_kl(env, "B", s)) / 2 for s in SEEDS]
        assert cell(d, KL_ROW, env)["mean"] == pytest.approx(statistics.mean(per_seed), abs=1e-6)
        assert cell(d, KL_ROW, env)["n"] == 5
    # (1 + 3) / 2 * scale * mean(seed + 1) = 2 * scale * 3
    # (1 + 3) / 2 * scale * mean(seed + 1) = 2 * scale * 3: 0.06, 1.2, 2
    md = (out / "control.md").read_text(encoding="utf-8")
    assert md_row(md, "mean") == ["0.06", "1.2", "2"]
    assert "final KL (CoPiEr) & $0.06$ & $1.2$ & $2$" in (out / "control.tex").read_text(encoding="utf-8")


def test_csv_reads_back_tidy(table, complete, tmp_path):
    out = tmp_path / "tables"
    assert run_table(table, complete, out) == 0
    d = read_csv(out)
    assert list(d.columns) == CSV_COLUMNS
    expected = [(m, label, env) for m in METRICS for label, _, _ in ROWS for env in ENVS] + [("kl", KL_ROW, env) for env in ENVS]
    assert list(zip(d["metric"], d["row"], d["env"])) == expected
    for c in ["mean", "std", "iqm", "ci_low", "ci_high"]:
        assert d[c].dtype == float and d[c].notna().all()
    assert d["n"].dtype.kind == "i" and (d["n_expected"] == 5).all()
    # fixed float format
    lines = (out / "control.csv").read_text().splitlines()
    assert lines[0] == ",".join(CSV_COLUMNS)
    assert lines[1].startswith("greedy,A (CoPiEr),acrobot,-86.400000,")


def test_missing_seeds_are_reported_in_the_cell(table, results, tmp_path, capsys):
    folder = results / "hopper" / "odd_even" / "single"
    for s in (3, 4):
        for ext in (".csv", ".json"):
            (folder / f"seed_{s}{ext}").unlink()
    out = tmp_path / "tables"
    assert run_table(table, results, out) == 0
    err = capsys.readouterr().err
    assert "hopper/odd_even/single" in err and "seeds 3 4" in err and "n=3 of 5" in err
    d = read_csv(out)
    for label, view in (("A (PG)", "A"), ("B (PG)", "B")):
        x = [final_return("hopper", "single", view, s) for s in (0, 1, 2)]
        c = cell(d, label, "hopper")
        assert c["n"] == 3 and c["n_expected"] == 5
        assert c["mean"] == pytest.approx(statistics.mean(x), abs=1e-6)
        assert c["std"] == pytest.approx(statistics.stdev(x), abs=1e-6)
    md = (out / "control.md").read_text(encoding="utf-8")
    assert md_row(md, "A (PG)")[2].endswith("(n=3 of 5)")
    assert md_row(md, "B (PG)", 1)[2].endswith("(n=3 of 5)")
    assert not md_row(md, "A (PG)")[1].endswith(")")  # full cells carry no note
    assert "($n=3$ of 5)" in (out / "control.tex").read_text(encoding="utf-8")


def test_seeds_not_asked_for_are_ignored(table, complete, tmp_path):
    out = tmp_path / "tables"
    assert table.main(["--results", str(complete), "--out", str(out), "--seeds", "0", "1", "2"]) == 0
    c = cell(read_csv(out), "A (CoPiEr)", "acrobot")
    assert c["n"] == 3 and c["n_expected"] == 3
    assert c["mean"] == pytest.approx(statistics.mean(HAND[:3]), abs=1e-6)
    assert " of 3)" not in (out / "control.md").read_text(encoding="utf-8")


def test_one_seed_has_no_std_or_ci(table, complete, tmp_path):
    out = tmp_path / "tables"
    assert table.main(["--results", str(complete), "--out", str(out), "--seeds", "2"]) == 0  # bootstrap needs 2
    c = cell(read_csv(out), "A (CoPiEr)", "acrobot")
    assert c["n"] == 1 and c["mean"] == HAND[2] and c["iqm"] == HAND[2]
    assert math.isnan(c["std"]) and math.isnan(c["ci_low"]) and math.isnan(c["ci_high"])
    md = (out / "control.md").read_text(encoding="utf-8")
    assert md_row(md, "A (CoPiEr)")[0] == "−85.00" and md_row(md, "A (CoPiEr)", 1)[0] == "−85.00"


def test_missing_cell_shows_dash_and_strict_fails(table, results, tmp_path, capsys):
    shutil.rmtree(results / "hopper" / "odd_even" / "full")
    out = tmp_path / "tables"
    assert run_table(table, results, out) == 0
    err = capsys.readouterr().err
    assert "missing: hopper/odd_even/full" in err
    md = (out / "control.md").read_text(encoding="utf-8")
    assert md_row(md, "A + B") [2] == "—" and md_row(md, "A + B", 1)[2] == "—"
    assert md_row(md, "A + B")[0] != "—"
    assert "A + B & " in (out / "control.tex").read_text(encoding="utf-8")
    c = cell(read_csv(out), "A + B", "hopper")
    assert c["n"] == 0 and math.isnan(c["mean"])

    strict_out = tmp_path / "strict"
    assert run_table(table, results, strict_out, "--strict") == 2
    assert "error: missing: hopper/odd_even/full" in capsys.readouterr().err
    assert not strict_out.exists()


def test_strict_fails_on_missing_seed_and_passes_when_complete(table, results, tmp_path, capsys):
    assert run_table(table, results, tmp_path / "ok", "--strict") == 0
    assert (tmp_path / "ok" / "control.md").exists()
    (results / "swimmer" / "odd_even" / "copier" / "seed_2.csv").unlink()
    assert run_table(table, results, tmp_path / "strict", "--strict") == 2
    err = capsys.readouterr().err
    assert "error: missing: swimmer/odd_even/copier: seeds 2" in err
    assert not (tmp_path / "strict").exists()


def _bad_header(p: Path):
    lines = p.read_text().splitlines(keepends=True)
    lines[0] = lines[0].replace("return_mean", "return")
    p.write_text("".join(lines))


def _unparsable(p: Path):
    lines = p.read_text().splitlines(keepends=True)
    fields = lines[-1].split(",")
    fields[COLUMNS.index("return_mean")] = "-8O.5"
    lines[-1] = ",".join(fields)
    p.write_text("".join(lines))


def _no_rows(p: Path):
    p.write_text(",".join(COLUMNS) + "\n")


def _running(p: Path):
    write_json(p.with_suffix(".json"), {"status": "running", "iterations": ITERATIONS["union"]})


def _fewer_iterations(p: Path):
    truncate(p, ITERATIONS["union"] - 1)  # the JSON still says complete, 8 iterations


def _no_json(p: Path):
    p.with_suffix(".json").unlink()


BAD = {
    "bad_header": (_bad_header, "header"),
    "unparsable": (_unparsable, "'-8O.5' is not a number"),
    "no_rows": (_no_rows, "no rows"),
    "status_running": (_running, "status 'running'"),
    "fewer_iterations": (_fewer_iterations, "last iteration 7 < the 8 iterations"),
    "no_json": (_no_json, "no metadata"),
}


@pytest.mark.parametrize("script", ["table", "figure"])
@pytest.mark.parametrize("case", list(BAD))
def test_bad_run_file_exits_2_naming_it_and_writes_nothing(request, script, case, one_cell, tmp_path, capsys):
    mod = request.getfixturevalue(script)
    spoil, reason = BAD[case]
    bad = one_cell / "swimmer" / "odd_even" / "union" / "seed_3.csv"
    spoil(bad)
    out = tmp_path / "out"
    assert mod.main(["--results", str(one_cell), "--out", str(out)]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if ": error: " in line]
    assert len(err) == 1, err  # one line, for the one bad file (the other cells are only missing)
    assert str(bad) in err[0] and reason in err[0]
    assert not out.exists()


def test_bad_file_does_not_touch_existing_outputs(table, one_cell, tmp_path):
    out = tmp_path / "tables"
    assert run_table(table, one_cell, out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    _unparsable(one_cell / "swimmer" / "odd_even" / "union" / "seed_0.csv")
    assert run_table(table, one_cell, out) == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_rerun_is_byte_identical(table, complete, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run_table(table, complete, a) == 0
    first = {n: (a / n).read_bytes() for n in ("control.md", "control.tex", "control.csv", "control_poi.csv")}
    assert run_table(table, complete, a) == 0  # again, into the same folder
    # and as the documented CLI, from another working directory (the sys.path trick)
    cmd = [sys.executable, str(SCRIPTS / "control_table.py"), "--results", str(complete), "--out", str(b), "--seeds", *map(str, SEEDS)]
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    for n, data in first.items():
        assert (a / n).read_bytes() == data
        assert (b / n).read_bytes() == data
    assert sorted(x.name for x in b.iterdir()) == ["control.csv", "control.md", "control.tex", "control_poi.csv"]  # no temp files left


# ---------------------------------------------------------------------------------------- figure


def test_figure_lines_and_x_axis(figure, complete):
    res = figure.cd.load(complete, SEEDS)
    assert res.errors == []
    fig = figure.figure(res)
    try:
        axes = fig.axes
        assert [ax.get_title() for ax in axes] == [ENV_TITLES[e] for e in ENVS]
        for ax, env in zip(axes, ENVS):
            lines = {ln.get_label(): ln for ln in ax.get_lines()}
            assert sorted(lines) == sorted(r[0] for r in ROWS)
            for label, method, view in ROWS:
                x, y = lines[label].get_data()
                n = ITERATIONS[method]
                evaluated = [it for it in range(1, n + 1) if it % EVAL_EVERY == 0 or it == n]
                # CoPiEr: both views' samples (total_timesteps); the others: the policy's own
                per_it = 2 * BATCH if method == "copier" else BATCH
                assert list(x) == [per_it * it for it in evaluated]
                finals = [final_return(env, method, view, s) for s in SEEDS]
                assert y[-1] == pytest.approx(iqm5(finals))  # the line is the IQM
            assert len(ax.collections) == 7  # one shaded band per line
        legend = fig.legends[0]
        assert [t.get_text() for t in legend.get_texts()] == [r[0] for r in ROWS]
    finally:
        figure.plt.close(fig)


def test_figure_line_is_the_iqm_with_a_bootstrap_band_or_the_mean_with_one_std(figure, complete):
    res = figure.cd.load(complete, SEEDS)
    c = figure.curve(res.cells[("hopper", "union")], "B")
    finals = [final_return("hopper", "union", "B", s) for s in SEEDS]
    assert list(c["x"]) == [300, 600, 800]  # the evaluated iterations 3, 6 and the last, 8
    assert c["iqm"].iloc[-1] == pytest.approx(iqm5(finals))
    exact = exact_bootstrap_iqms(finals)  # the band: the 95% interval, as for the table's cells
    assert np.quantile(exact, 0.015) - 1e-9 <= c["ci_low"].iloc[-1] <= np.quantile(exact, 0.035) + 1e-9
    assert np.quantile(exact, 0.965) - 1e-9 <= c["ci_high"].iloc[-1] <= np.quantile(exact, 0.985) + 1e-9
    assert c["mean"].iloc[-1] == pytest.approx(statistics.mean(finals))
    assert c["std"].iloc[-1] == pytest.approx(statistics.stdev(finals))
    assert c["mean"].iloc[0] == pytest.approx(statistics.mean(finals) - 20.0 * 5)
    assert list(c["n"]) == [5, 5, 5]
    # the drawn lines: IQM by default, the paper's mean with --band std; the training metric
    for band, metric, want in (("iqm", "greedy", iqm5(finals)), ("std", "greedy", statistics.mean(finals)),
                               ("iqm", "train", iqm5(finals) - 1.0)):
        fig = figure.figure(res, metric, band)
        try:
            line = {ln.get_label(): ln for ln in fig.axes[2].get_lines()}["B (All)"]
            assert line.get_data()[1][-1] == pytest.approx(want), (band, metric)
            assert "n = 5 seeds" in fig._suptitle.get_text()
        finally:
            figure.plt.close(fig)


def test_figure_writes_png_and_pdf_identically(figure, complete, tmp_path):
    outs = [tmp_path / "f1", tmp_path / "f2"]
    assert figure.main(["--results", str(complete), "--out", str(outs[0])]) == 0
    # the second time as the documented CLI, in a fresh process and another working directory
    cmd = [sys.executable, str(SCRIPTS / "control_figure.py"), "--results", str(complete), "--out", str(outs[1])]
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    png, pdf = (outs[0] / "control.png").read_bytes(), (outs[0] / "control.pdf").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
    assert pdf.startswith(b"%PDF-") and b"CreationDate" not in pdf
    assert (outs[1] / "control.png").read_bytes() == png
    assert (outs[1] / "control.pdf").read_bytes() == pdf
    assert sorted(x.name for x in outs[1].iterdir()) == ["control.pdf", "control.png"]


def test_figure_missing_cell_and_strict(figure, one_cell, tmp_path, capsys):
    out = tmp_path / "fig"
    assert figure.main(["--results", str(one_cell), "--out", str(out), "--seeds", *map(str, SEEDS)]) == 0
    err = capsys.readouterr().err
    assert "missing: acrobot/first_second/union" in err and "missing: swimmer/odd_even/union" not in err
    assert (out / "control.png").exists() and (out / "control.pdf").exists()
    fig = figure.figure(figure.cd.load(one_cell, SEEDS))
    try:
        drawn = [sorted(ln.get_label() for ln in ax.get_lines()) for ax in fig.axes]
        assert drawn == [[], ["A (All)", "B (All)"], []]  # only the cell with runs
        assert "no runs: A (CoPiEr)" in fig.axes[1].get_title()
    finally:
        figure.plt.close(fig)
    assert figure.main(["--results", str(one_cell), "--out", str(tmp_path / "strict"), "--seeds", *map(str, SEEDS), "--strict"]) == 2
    assert not (tmp_path / "strict").exists()


# ------------------------------------------------------------------- probability of improvement


def poi_by_hand(x, y) -> float:
    """P(X > Y) with ties 1/2, counted over every pair."""
    return sum(1.0 if a > b else 0.5 if a == b else 0.0 for a in x for b in y) / (len(x) * len(y))


def exact_bootstrap_pois(x, y) -> np.ndarray:
    """P(X* > Y*) for every pair of the 5^5 resamples of x and of y (3125^2, brute force): a
    resample is a vector of multiplicities, so P = c_x M c_y / 25 with M the pairwise win matrix."""
    idx = np.array(np.meshgrid(*[range(5)] * 5, indexing="ij")).reshape(5, -1).T
    counts = np.stack([np.bincount(r, minlength=5) for r in idx]).astype(float)
    m = np.array([[1.0 if a > b else 0.5 if a == b else 0.0 for b in y] for a in x])
    return np.sort((counts @ m @ counts.T).ravel() / 25.0)


def test_probability_of_improvement_and_its_interval(table, complete, tmp_path):
    out = tmp_path / "tables"
    assert run_table(table, complete, out) == 0
    d = pd.read_csv(out / "control_poi.csv")
    assert list(d.columns) == ["metric", "env", "view", "poi", "ci_low", "ci_high", "n_copier", "n_pg"]
    assert len(d) == len(METRICS) * 3 * 2
    # Acrobot A by hand: CoPiEr's -80 -90 -85 -95 -82 against PG's -110 + 1.5 x spread =
    # -105.5 -112.25 -99.125 -116 -91.25: only -95 < -91.25 loses, so P = 24 / 25
    r = d[(d["metric"] == "greedy") & (d["env"] == "acrobot") & (d["view"] == "A")].iloc[0]
    assert r["poi"] == pytest.approx(0.96, abs=1e-9) and r["ci_high"] == 1.0
    acrobot_a_low = r["ci_low"]
    checked = 0
    for env in ENVS:
        for view in ("A", "B"):
            x = [final_return(env, "copier", view, s) for s in SEEDS]
            y = [final_return(env, "single", view, s) for s in SEEDS]
            r = d[(d["metric"] == "greedy") & (d["env"] == env) & (d["view"] == view)].iloc[0]
            assert r["poi"] == pytest.approx(poi_by_hand(x, y), abs=1e-6)
            assert r["n_copier"] == 5 and r["n_pg"] == 5
            if 0 < r["poi"] < 1:
                exact = exact_bootstrap_pois(x, y)
                assert np.quantile(exact, 0.015) - 1e-9 <= r["ci_low"] <= np.quantile(exact, 0.035) + 1e-9, (env, view)
                assert np.quantile(exact, 0.965) - 1e-9 <= r["ci_high"] <= np.quantile(exact, 0.985) + 1e-9, (env, view)
                checked += 1
    assert checked >= 2  # the synthetic data has cells that are not a sweep
    md = (out / "control.md").read_text(encoding="utf-8")
    assert md_row(md, "view A")[0] == f"0.96 [{acrobot_a_low:.2f}, 1.00]"


# ---------------------------------------------------------------------------------------- claims


@pytest.fixture(scope="module")
def claims():
    return load_script("control_claims")


@pytest.mark.parametrize("kind, lo, hi, ref, want", [
    ("better", 0.55, 0.9, None, "confirmed"), ("better", 0.3, 0.7, None, "inconclusive"), ("better", 0.1, 0.45, None, "refuted"),
    ("worse", 0.1, 0.45, None, "confirmed"), ("worse", 0.55, 0.9, None, "refuted"), ("worse", 0.4, 0.6, None, "inconclusive"),
    ("comparable", 0.35, 0.65, None, "confirmed"), ("comparable", 0.2, 0.65, None, "inconclusive"),
    ("comparable", 0.52, 0.6, None, "confirmed"), ("comparable", 0.52, 0.7, None, "refuted"), ("about", 1.1, 3.9, (1.0, 4.0), "confirmed"),
    ("about", 0.5, 1.5, (1.0, 4.0), "inconclusive"), ("about", 4.5, 9.0, (1.0, 4.0), "refuted"),
    ("better", float("nan"), float("nan"), None, "inconclusive"),
])
def test_claim_verdict_rules(claims, kind, lo, hi, ref, want):
    assert claims.verdict(kind, lo, hi, *([ref] if ref else [])) == want


def test_claims_table(claims, complete, tmp_path):
    out = tmp_path / "tables"
    assert claims.main(["--results", str(complete), "--out", str(out), "--seeds", *map(str, SEEDS)]) == 0
    d = pd.read_csv(out / "control_claims.csv")
    assert list(d.columns) == ["claim", "metric", "statistic", "value", "ci_low", "ci_high", "verdict"]
    assert len(d) == 10 * 2 + 3  # ten return claims on two metrics, three KL claims
    row = d[(d["claim"] == "Acrobot, view A: CoPiEr better than PG") & (d["metric"] == "greedy")].iloc[0]
    assert row["value"] == pytest.approx(0.96, abs=1e-9)  # by hand, see above
    hand = [final_return("acrobot", "single", "A", s) for s in SEEDS]
    assert np.quantile(exact_bootstrap_pois(HAND, hand), 0.035) > 0.5  # the interval is above 1/2
    assert row["verdict"] == "confirmed"
    # Hopper KL: (2/3) (seed + 1), mean 2 exactly; its interval inside [1, 4] by the exact bootstrap
    kl = d[d["claim"] == "Hopper: final KL about 2"].iloc[0]
    assert kl["value"] == pytest.approx(2.0, abs=1e-6)
    per_seed = [2 / 3 * (s + 1) for s in SEEDS]
    idx = np.array(np.meshgrid(*[range(5)] * 5, indexing="ij")).reshape(5, -1).T
    means = np.sort(np.asarray(per_seed)[idx].mean(axis=1))
    assert 1.0 < np.quantile(means, 0.015) and np.quantile(means, 0.985) < 4.0
    assert kl["verdict"] == "confirmed"
    # Acrobot KL: 0.06 against the paper's 0.008: every resample mean is above 2 x 0.008
    assert d[d["claim"] == "Acrobot: final KL about 0.008"].iloc[0]["verdict"] == "refuted"
    # A + B on Swimmer: the smallest P(A + B > R) over the six other rows, by hand
    others = [r for r in ROWS if r[0] != "A + B"]
    full = [final_return("swimmer", "full", "full", s) for s in SEEDS]
    ps = {label: poi_by_hand(full, [final_return("swimmer", m, v, s) for s in SEEDS]) for label, m, v in others}
    best = d[(d["claim"] == "Swimmer: A + B the best policy") & (d["metric"] == "greedy")].iloc[0]
    worst = min(ps, key=ps.get)
    assert best["statistic"] == f"min P(A + B > R): R = {worst}"
    assert best["value"] == pytest.approx(ps[worst], abs=1e-6)
    md = (out / "control_claims.md").read_text(encoding="utf-8")
    assert md.count("\n| ") == 1 + 13  # the header and one row per claim
