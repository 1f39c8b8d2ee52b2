"""The control experiment's table (Appendix, "Discrete/continuous control results in tabular form").

    python scripts/control_table.py --results results/control --out results/tables [--seeds 0 1 2 3 4] [--strict]

Reads ``<results>/<env>/<views>/<method>/seed_<seed>.csv`` for env acrobot (views first_second),
swimmer and hopper (odd_even), method copier, single, union, full, and writes to ``--out``:

- ``control.md`` and ``control.tex``: first the paper's table (rows A (CoPiEr), A (PG), A (All),
  B (CoPiEr), B (PG), B (All), A + B; columns Acrobot, Swimmer, Hopper; cells "mean ± std" of the
  evaluation return at the last iteration over seeds, sample std with ddof=1, 2 decimals), then the
  interquartile mean (``scipy.stats.trim_mean(x, 0.25)``) with its 95% percentile bootstrap
  confidence interval (``scipy.stats.bootstrap``, 9999 resamples, a fresh ``numpy`` generator
  seeded with 0 for every cell) and a last row with the final KL between the CoPiEr views (per seed
  the mean of views A's and B's ``kl`` at the last iteration, then the mean over seeds).
- ``control.csv``: tidy, one row per (row, env) with columns row, env, mean, std, n, n_expected,
  iqm, ci_low, ci_high; ``env`` is the folder name (acrobot, swimmer, hopper). The rows of the
  return table come first, in table order, then ``row = "final KL (CoPiEr)"`` per env (its mean,
  std, IQM and CI are those of the per-seed KL values). Floats are written ``%.6f`` ("nan" where
  undefined: std and CI need two seeds, every statistic needs one).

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
from scipy import stats

# scripts/ is not a package: make the shared reader next to this file importable however the
# script is started (python scripts/control_table.py, or loaded by path from the tests).
sys.path.insert(0, str(Path(__file__).resolve().parent))
import control_data as cd  # noqa: E402

PROG = "control_table"
BOOTSTRAP_SEED = 0
N_RESAMPLES = 9999
CONFIDENCE = 0.95
KL_ROW = "final KL (CoPiEr)"
CSV_COLUMNS = ["row", "env", "mean", "std", "n", "n_expected", "iqm", "ci_low", "ci_high"]
DASH = "—"
MINUS = "−"  # U+2212, as typeset


def iqm(x, axis=-1):
    """The interquartile mean: the mean of the middle 50% (scipy's 25% trimmed mean)."""
    return stats.trim_mean(x, 0.25, axis=axis)


def summary(values: list[float], n_expected: int) -> dict:
    """mean, sample std, n, IQM and its 95% percentile-bootstrap CI of one cell's values."""
    x = np.asarray(values, dtype=float)
    n = len(x)
    nan = float("nan")
    out = {"mean": nan, "std": nan, "n": n, "n_expected": n_expected, "iqm": nan, "ci_low": nan, "ci_high": nan}
    if n >= 1:
        out["mean"] = float(np.mean(x))
        out["iqm"] = float(iqm(x))
    if n >= 2:
        out["std"] = float(np.std(x, ddof=1))
        ci = stats.bootstrap(
            (x,), iqm, n_resamples=N_RESAMPLES, vectorized=True, confidence_level=CONFIDENCE,
            method="percentile", rng=np.random.default_rng(BOOTSTRAP_SEED),
        ).confidence_interval
        out["ci_low"], out["ci_high"] = float(ci.low), float(ci.high)
    return out


def compute(res: cd.Results) -> list[dict]:
    """The table's statistics: the 7 x 3 return cells in table order, then the KL row per env."""
    out = []
    n_exp = len(res.seeds)
    for label, method, view in cd.ROWS:
        for env, _, _ in cd.ENVS:
            out.append({"row": label, "env": env, **summary(cd.finals(res.cells[(env, method)], view), n_exp)})
    for env, _, _ in cd.ENVS:
        out.append({"row": KL_ROW, "env": env, **summary(cd.final_kl(res.cells[(env, "copier")]), n_exp)})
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


def grid(table: list[dict]) -> dict[tuple[str, str], dict]:
    return {(s["row"], s["env"]): s for s in table}


def markdown(table: list[dict], seeds: list[int]) -> str:
    g = grid(table)
    head = "| | " + " | ".join(t for _, t, _ in cd.ENVS) + " |"
    rule = "|---|" + "---|" * len(cd.ENVS)
    seed_list = " ".join(map(str, seeds))
    lines = [
        "# Control experiment (Section 6.1): final evaluation return",
        "",
        f"Evaluation return at the last iteration, mean ± sample std (ddof=1) over seeds {seed_list} "
        f"(n={len(seeds)} per cell unless noted; {DASH}: no runs).",
        "",
        head,
        rule,
    ]
    for label, _, _ in cd.ROWS:
        lines.append(f"| {label} | " + " | ".join(cell_md(g[(label, env)]) for env, _, _ in cd.ENVS) + " |")
    lines += [
        "",
        "## Interquartile mean and 95% bootstrap confidence interval",
        "",
        f"IQM (scipy.stats.trim_mean(x, 0.25)) [95% CI: scipy.stats.bootstrap, percentile method, "
        f"{N_RESAMPLES} resamples, seed {BOOTSTRAP_SEED}] of the final evaluation return over seeds {seed_list}. "
        f"Last row: the final KL between the CoPiEr views (per seed the mean over views A and B of kl "
        f"at the last iteration; mean over seeds).",
        "",
        head,
        rule,
    ]
    for label, _, _ in cd.ROWS:
        lines.append(f"| {label} | " + " | ".join(iqm_md(g[(label, env)]) for env, _, _ in cd.ENVS) + " |")
    lines.append(f"| {KL_ROW} | " + " | ".join(kl_md(g[(KL_ROW, env)]) for env, _, _ in cd.ENVS) + " |")
    return "\n".join(lines) + "\n"


def latex(table: list[dict], seeds: list[int]) -> str:
    g = grid(table)
    seed_list = " ".join(map(str, seeds))
    cols = "|c|" + "c|" * len(cd.ENVS)
    head = "    & " + " & ".join(t for _, t, _ in cd.ENVS) + " \\\\"

    def tabular(rows: list[str]) -> list[str]:
        out = [f"\\begin{{tabular}}{{{cols}}}", "    \\hline", head, "    \\hline"]
        for r in rows:
            out += [f"    {r} \\\\", "    \\hline"]
        return out + ["\\end{tabular}"]

    first = [f"{label} & " + " & ".join(cell_tex(g[(label, env)]) for env, _, _ in cd.ENVS) for label, _, _ in cd.ROWS]
    second = [f"{label} & " + " & ".join(iqm_tex(g[(label, env)]) for env, _, _ in cd.ENVS) for label, _, _ in cd.ROWS]
    second.append(f"{KL_ROW} & " + " & ".join(kl_tex(g[(KL_ROW, env)]) for env, _, _ in cd.ENVS))
    lines = [
        f"% scripts/control_table.py: final evaluation return over seeds {seed_list}; do not edit.",
        "% Mean $\\pm$ sample std (ddof=1); --- where no runs exist.",
        *tabular(first),
        "",
        f"% IQM [95% percentile bootstrap CI, {N_RESAMPLES} resamples, seed {BOOTSTRAP_SEED}]; "
        "last row: final KL between the CoPiEr views.",
        *tabular(second),
    ]
    return "\n".join(lines) + "\n"


def tidy_csv(table: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for s in table:
        w.writerow([
            s[c] if c in ("row", "env", "n", "n_expected") else ("nan" if math.isnan(s[c]) else num(s[c], ".6f"))
            for c in CSV_COLUMNS
        ])
    return buf.getvalue()


def write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    args = cd.parse_args(argv, PROG, __doc__.splitlines()[0], "results/tables", "control.md/.tex/.csv")
    seeds = sorted(set(args.seeds))
    res = cd.load(args.results, seeds)
    code = cd.report(PROG, res, args.strict, sys.stderr)
    if code:
        return code
    table = compute(res)
    files = {"control.md": markdown(table, seeds), "control.tex": latex(table, seeds), "control.csv": tidy_csv(table)}
    args.out.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        write(args.out / name, text)
        print(f"wrote {args.out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
