"""The control experiment's table (Appendix, "Discrete/continuous control results in tabular form").

    python scripts/control_table.py --results results/control --out results/tables [--seeds 0 .. 9] [--strict]

Reads ``<results>/<env>/<views>/<method>/seed_<seed>.csv`` for env acrobot (views first_second),
swimmer and hopper (odd_even), method copier, single, union, full, and writes to ``--out``:

- ``control.md`` and ``control.tex``: for each metric of ``control_data.METRICS`` (greedy
  evaluation, sampled-action evaluation, training episodes: the last is the closest to the paper's
  garage metric) the paper's table (rows A (CoPiEr), A (PG), A (All), B (CoPiEr), B (PG), B (All),
  A + B; columns Acrobot, Swimmer, Hopper; cells "mean ± std" of the metric at the last iteration
  over seeds, sample std with ddof=1, 2 decimals), then the interquartile mean with its 95%
  bootstrap interval, then P(CoPiEr > PG) per view with its stratified bootstrap interval
  (``control_stats.py``); last, the final KL between the CoPiEr views (per seed the mean of views
  A's and B's ``kl`` at the last iteration; mean, and the IQM with its interval, over seeds).
- ``control.csv``: tidy, one row per (metric, row, env) with columns metric, row, env, mean, std,
  n, n_expected, iqm, ci_low, ci_high; ``env`` is the folder name (acrobot, swimmer, hopper). The
  rows of each metric come in table order, then ``metric = "kl"``, ``row = "final KL (CoPiEr)"``
  per env. Floats are written ``%.6f`` ("nan" where undefined: std and CI need two seeds, every
  statistic needs one).
- ``control_poi.csv``: tidy, one row per (metric, env, view): poi, ci_low, ci_high, n_copier, n_pg.

A cell built from fewer seeds than asked says so ("−86.44 ± 10.80 (n=3 of 5)"); a cell without
any run shows "—". Both are reported on stderr; with ``--strict`` they are errors (exit 2, nothing
written). A malformed or partial run file (see ``control_data.py``) is always an error: one line
per file on stderr, exit 2, nothing written. The output is a pure function of the CSVs: the same
runs give byte-identical files.
"""

from __future__ import annotations

import csv
import io
import math
import os
import sys
from pathlib import Path

import numpy as np

# scripts/ is not a package: make the shared reader next to this file importable however the
# script is started (python scripts/control_table.py, or loaded by path from the tests).
sys.path.insert(0, str(Path(__file__).resolve().parent))
import control_data as cd  # noqa: E402
import control_stats as st  # noqa: E402

PROG = "control_table"
KL_ROW = "final KL (CoPiEr)"
CSV_COLUMNS = ["metric", "row", "env", "mean", "std", "n", "n_expected", "iqm", "ci_low", "ci_high"]
POI_COLUMNS = ["metric", "env", "view", "poi", "ci_low", "ci_high", "n_copier", "n_pg"]
DASH = "—"
MINUS = "−"  # U+2212, as typeset


def summary(values: list[float], n_expected: int) -> dict:
    """mean, sample std, n, IQM and its 95% percentile-bootstrap CI of one cell's values."""
    x = np.asarray(values, dtype=float)
    n = len(x)
    nan = float("nan")
    out = {"mean": nan, "std": nan, "n": n, "n_expected": n_expected, "iqm": nan, "ci_low": nan, "ci_high": nan}
    if n >= 1:
        out["mean"] = float(np.mean(x))
        out["iqm"], out["ci_low"], out["ci_high"] = st.iqm_ci(x)
    if n >= 2:
        out["std"] = float(np.std(x, ddof=1))
    return out


def compute(res: cd.Results) -> list[dict]:
    """The table's statistics: per metric the 7 x 3 return cells in table order, then the KL row per env."""
    out = []
    n_exp = len(res.seeds)
    for metric, (column, _) in cd.METRICS.items():
        for label, method, view in cd.ROWS:
            for env, _, _ in cd.ENVS:
                values = cd.finals(res.cells[(env, method)], view, column)
                out.append({"metric": metric, "row": label, "env": env, **summary(values, n_exp)})
    for env, _, _ in cd.ENVS:
        out.append({"metric": "kl", "row": KL_ROW, "env": env, **summary(cd.final_kl(res.cells[(env, "copier")]), n_exp)})
    return out


def compute_poi(res: cd.Results) -> list[dict]:
    """P(CoPiEr > PG) on each view, per metric and env."""
    out = []
    for metric, (column, _) in cd.METRICS.items():
        for env, _, _ in cd.ENVS:
            for view in ("A", "B"):
                x = cd.finals(res.cells[(env, "copier")], view, column)
                y = cd.finals(res.cells[(env, "single")], view, column)
                p, lo, hi = st.poi_ci(x, y)
                out.append({"metric": metric, "env": env, "view": view, "poi": p, "ci_low": lo, "ci_high": hi,
                            "n_copier": len(x), "n_pg": len(y)})
    return out


# ------------------------------------------------------------------------------------ formatting


def num(v: float, spec: str = ".2f", minus: str = "-") -> str:
    s = format(v, spec)
    if s.startswith("-") and float(s) == 0.0:
        s = s[1:]  # never "-0.00"
    return s.replace("-", minus)


def note(s: dict, tex: bool = False) -> str:
    if s["n"] >= s["n_expected"]:
        return ""
    return f" ($n={s['n']}$ of {s['n_expected']})" if tex else f" (n={s['n']} of {s['n_expected']})"


def cell_md(s: dict) -> str:
    if s["n"] == 0:
        return DASH
    body = num(s["mean"], minus=MINUS) if s["n"] < 2 else f"{num(s['mean'], minus=MINUS)} ± {num(s['std'], minus=MINUS)}"
    return body + note(s)


def cell_tex(s: dict) -> str:
    if s["n"] == 0:
        return "---"
    body = f"${num(s['mean'])}$" if s["n"] < 2 else f"${num(s['mean'])} \\pm {num(s['std'])}$"
    return body + note(s, tex=True)


def iqm_md(s: dict, spec: str = ".2f") -> str:
    if s["n"] == 0:
        return DASH
    body = num(s["iqm"], spec, MINUS)
    if s["n"] >= 2:
        body += f" [{num(s['ci_low'], spec, MINUS)}, {num(s['ci_high'], spec, MINUS)}]"
    return body + note(s)


def iqm_tex(s: dict, spec: str = ".2f") -> str:
    if s["n"] == 0:
        return "---"
    body = f"${num(s['iqm'], spec)}"
    if s["n"] >= 2:
        body += f"\\ [{num(s['ci_low'], spec)}, {num(s['ci_high'], spec)}]"
    return body + "$" + note(s, tex=True)


def kl_md(s: dict) -> str:
    return DASH if s["n"] == 0 else num(s["mean"], ".4g", MINUS) + note(s)


def kl_tex(s: dict) -> str:
    return "---" if s["n"] == 0 else f"${num(s['mean'], '.4g')}$" + note(s, tex=True)


def grid(table: list[dict], metric: str) -> dict[tuple[str, str], dict]:
    return {(s["row"], s["env"]): s for s in table if s["metric"] == metric}


def poi_md(p: dict) -> str:
    if p["n_copier"] == 0 or p["n_pg"] == 0:
        return DASH
    body = num(p["poi"])
    if math.isfinite(p["ci_low"]):
        body += f" [{num(p['ci_low'])}, {num(p['ci_high'])}]"
    return body


def poi_tex(p: dict) -> str:
    if p["n_copier"] == 0 or p["n_pg"] == 0:
        return "---"
    body = f"${num(p['poi'])}"
    if math.isfinite(p["ci_low"]):
        body += f"\\ [{num(p['ci_low'])}, {num(p['ci_high'])}]"
    return body + "$"


def markdown(table: list[dict], pois: list[dict], seeds: list[int]) -> str:
    head = "| | " + " | ".join(t for _, t, _ in cd.ENVS) + " |"
    rule = "|---|" + "---|" * len(cd.ENVS)
    seed_list = " ".join(map(str, seeds))
    lines = [
        "# Control experiment (Section 6.1): final returns",
        "",
        f"Seeds {seed_list} (n={len(seeds)} per cell unless noted; {DASH}: no runs). IQM: "
        f"scipy.stats.trim_mean(x, 0.25); [95% CI]: scipy.stats.bootstrap, percentile method, "
        f"{st.N_RESAMPLES} resamples, seed {st.BOOTSTRAP_SEED}. P(CoPiEr > PG): the probability that a "
        f"CoPiEr run beats a single-view PG run on the same view (ties count 1/2; Mann-Whitney U / "
        f"(n m)), its interval by resampling each method's seeds independently (rliable's stratified bootstrap).",
    ]
    for metric, (_, what) in cd.METRICS.items():
        g = grid(table, metric)
        lines += ["", f"## Metric `{metric}`: {what}", "", "Mean ± sample std (ddof=1):", "", head, rule]
        for label, _, _ in cd.ROWS:
            lines.append(f"| {label} | " + " | ".join(cell_md(g[(label, env)]) for env, _, _ in cd.ENVS) + " |")
        lines += ["", "IQM [95% CI]:", "", head, rule]
        for label, _, _ in cd.ROWS:
            lines.append(f"| {label} | " + " | ".join(iqm_md(g[(label, env)]) for env, _, _ in cd.ENVS) + " |")
        lines += ["", "P(CoPiEr > PG) [95% CI]:", "", head, rule]
        for view in ("A", "B"):
            cells = {p["env"]: p for p in pois if p["metric"] == metric and p["view"] == view}
            lines.append(f"| view {view} | " + " | ".join(poi_md(cells[env]) for env, _, _ in cd.ENVS) + " |")
    g = grid(table, "kl")
    lines += [
        "",
        "## Final KL between the CoPiEr views",
        "",
        "Per seed the mean over views A and B of kl at the last iteration; mean and IQM [95% CI] over seeds.",
        "",
        head,
        rule,
        "| mean | " + " | ".join(kl_md(g[(KL_ROW, env)]) for env, _, _ in cd.ENVS) + " |",
        "| IQM | " + " | ".join(iqm_md(g[(KL_ROW, env)], ".4g") for env, _, _ in cd.ENVS) + " |",
    ]
    return "\n".join(lines) + "\n"


def latex(table: list[dict], pois: list[dict], seeds: list[int]) -> str:
    seed_list = " ".join(map(str, seeds))
    cols = "|c|" + "c|" * len(cd.ENVS)
    head = "    & " + " & ".join(t for _, t, _ in cd.ENVS) + " \\\\"

    def tabular(rows: list[str]) -> list[str]:
        out = [f"\\begin{{tabular}}{{{cols}}}", "    \\hline", head, "    \\hline"]
        for r in rows:
            out += [f"    {r} \\\\", "    \\hline"]
        return out + ["\\end{tabular}"]

    lines = [f"% scripts/control_table.py: final returns over seeds {seed_list}; do not edit."]
    for metric, (_, what) in cd.METRICS.items():
        g = grid(table, metric)
        first = [f"{label} & " + " & ".join(cell_tex(g[(label, env)]) for env, _, _ in cd.ENVS) for label, _, _ in cd.ROWS]
        second = [f"{label} & " + " & ".join(iqm_tex(g[(label, env)]) for env, _, _ in cd.ENVS) for label, _, _ in cd.ROWS]
        for view in ("A", "B"):
            cells = {p["env"]: p for p in pois if p["metric"] == metric and p["view"] == view}
            second.append(f"P(CoPiEr $>$ PG), {view} & " + " & ".join(poi_tex(cells[env]) for env, _, _ in cd.ENVS))
        lines += [
            "",
            f"% metric {metric}: {what}. Mean $\\pm$ sample std (ddof=1); --- where no runs exist.",
            *tabular(first),
            "",
            f"% metric {metric}: IQM [95% percentile bootstrap CI, {st.N_RESAMPLES} resamples, seed {st.BOOTSTRAP_SEED}]; "
            "P(CoPiEr > PG) [95% stratified bootstrap CI].",
            *tabular(second),
        ]
    g = grid(table, "kl")
    lines += ["", "% final KL between the CoPiEr views (mean over seeds).",
              *tabular([f"{KL_ROW} & " + " & ".join(kl_tex(g[(KL_ROW, env)]) for env, _, _ in cd.ENVS)])]
    return "\n".join(lines) + "\n"


def fmt(v) -> str:
    if isinstance(v, str) or isinstance(v, int):
        return str(v)
    return "nan" if math.isnan(v) else num(v, ".6f")


def tidy_csv(rows: list[dict], columns: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for s in rows:
        w.writerow([fmt(s[c]) for c in columns])
    return buf.getvalue()


def write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)
    os.replace(tmp, path)


def write_all(out: Path, files: dict[str, str]) -> None:
    """Each text to ``out / name`` (atomically), naming each file written on stdout."""
    out.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        write(out / name, text)
        print(f"wrote {out / name}")


def main(argv: list[str] | None = None) -> int:
    args = cd.parse_args(argv, PROG, __doc__.splitlines()[0], "results/tables", "control.md/.tex/.csv, control_poi.csv")
    res, code = cd.load_reported(PROG, args)
    seeds = res.seeds
    if code:
        return code
    table, pois = compute(res), compute_poi(res)
    files = {
        "control.md": markdown(table, pois, seeds), "control.tex": latex(table, pois, seeds),
        "control.csv": tidy_csv(table, CSV_COLUMNS), "control_poi.csv": tidy_csv(pois, POI_COLUMNS),
    }
    write_all(args.out, files)
    return 0


if __name__ == "__main__":
    sys.exit(main())
