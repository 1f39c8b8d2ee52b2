"""Figure 4 of the paper: learning curves of the control experiment (Section 6.1).

    python scripts/control_figure.py --results results/control --out results/figures \
        [--metric greedy|stochastic|train] [--band iqm|std] [--seeds 0 .. 9] [--strict]

One panel per env (Acrobot, Swimmer, Hopper). x: the environment steps the compared method has used
(CoPiEr: ``total_timesteps``, both views' samples; single, union, full: ``timesteps``, the policy's
own samples, which is the whole run's for union and full); y: the metric's column
(``control_data.METRICS``) at the iterations with an evaluation. One line per row of the table
(A (CoPiEr), A (PG), A (All), B (CoPiEr), B (PG), B (All), A + B). ``--band iqm`` (default): the
interquartile mean over seeds at each x, shaded with its 95% percentile bootstrap interval
(``control_stats.py``); ``--band std``: the paper's mean ± 1 sample std (ddof=1). No shade where
a single seed has that x. Writes ``control.png`` and ``control.pdf`` for the defaults, else
``control_<metric>[_std].{png,pdf}``. The runs are read and checked by ``control_data.py`` exactly
as for the table (malformed or partial file: one line per file on stderr, exit 2, nothing written;
missing cells or seeds: reported on stderr, errors with ``--strict``). The output is deterministic
(Agg backend, fixed dpi and size, no timestamps in the PDF, fixed SVG hash salt): the same runs
give identical bytes.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

# scripts/ is not a package: make the shared reader next to this file importable (see control_data.py).
sys.path.insert(0, str(Path(__file__).resolve().parent))
import control_data as cd  # noqa: E402
import control_stats as st  # noqa: E402

PROG = "control_figure"
DPI = 150
SIZE = (13.0, 4.2)
COLOR = {"copier": "tab:blue", "single": "tab:orange", "union": "tab:green", "full": "black"}
STYLE = {"A": "-", "B": "--", "full": "-"}


def curve(cell: cd.Cell, view: str, metric: str = "greedy") -> pd.DataFrame:
    """x, mean, std, iqm, ci_low, ci_high, n over the seeds of one row, at the evaluated iterations."""
    xcol, ycol = cd.X_COLUMN[cell.method], cd.METRICS[metric][0]
    parts = []
    for s in sorted(cell.runs):
        d = cell.runs[s]
        d = d[(d["view"] == view) & np.isfinite(d["return_mean"]) & np.isfinite(d[ycol])]
        parts.append(pd.DataFrame({"seed": s, "x": d[xcol].to_numpy(), "y": d[ycol].to_numpy()}))
    d = pd.concat(parts, ignore_index=True)
    rows = []
    for x, g in d.groupby("x", sort=True)["y"]:
        y = g.to_numpy()
        m, lo, hi = st.iqm_ci(y)
        rows.append({"x": x, "mean": float(np.mean(y)), "std": float(np.std(y, ddof=1)) if len(y) > 1 else 0.0,
                     "iqm": m, "ci_low": lo if len(y) > 1 else m, "ci_high": hi if len(y) > 1 else m, "n": len(y)})
    return pd.DataFrame(rows, columns=["x", "mean", "std", "iqm", "ci_low", "ci_high", "n"])


def figure(res: cd.Results, metric: str = "greedy", band: str = "iqm"):
    plt.rcParams["svg.hashsalt"] = "copier-control"
    fig, axes = plt.subplots(1, len(cd.ENVS), figsize=SIZE, dpi=DPI)
    n_exp = len(res.seeds)
    for ax, (env, title, _) in zip(axes, cd.ENVS):
        short = []
        for label, method, view in cd.ROWS:
            cell = res.cells[(env, method)]
            if not cell.runs:
                continue
            c = curve(cell, view, metric)
            marker = "o" if len(c) == 1 else None  # a lone evaluation would draw nothing
            if band == "iqm":
                y, lo, hi = c["iqm"], c["ci_low"], c["ci_high"]
            else:
                y, lo, hi = c["mean"], c["mean"] - c["std"], c["mean"] + c["std"]
            ax.plot(c["x"], y, color=COLOR[method], linestyle=STYLE[view], linewidth=1.4, marker=marker, markersize=4, label=label)
            ax.fill_between(c["x"], lo, hi, color=COLOR[method], alpha=0.15, linewidth=0)
            if len(cell.runs) < n_exp:
                short.append(f"{label} n={len(cell.runs)}")
        missing = [label for label, method, _ in cd.ROWS if not res.cells[(env, method)].runs]
        sub = []
        if short:
            sub.append(f"of {n_exp} seeds: " + ", ".join(short))
        if missing:
            sub.append("no runs: " + ", ".join(missing))
        ax.set_title(title + ("\n" + "; ".join(sub) if sub else ""), fontsize=11 if not sub else 8)
        ax.set_xlabel("environment steps")
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    axes[0].set_ylabel({"greedy": "greedy evaluation return", "stochastic": "sampled-action evaluation return",
                        "train": "training-episode return"}[metric])
    handles = [
        Line2D([], [], color=COLOR[method], linestyle=STYLE[view], linewidth=1.4, label=label)
        for label, method, view in cd.ROWS
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False, fontsize=9)
    what = "IQM, shaded: 95% bootstrap CI" if band == "iqm" else "mean, shaded: ± 1 std"
    fig.suptitle(f"Control tasks, {metric} return: {what}; n = {n_exp} seeds ({' '.join(map(str, res.seeds))})", fontsize=11)
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    return fig


def save(fig, path: Path, fmt: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    metadata = {"CreationDate": None} if fmt == "pdf" else None
    fig.savefig(tmp, format=fmt, dpi=DPI, metadata=metadata)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    args = cd.parse_args(argv, PROG, __doc__.splitlines()[0], "results/figures", "control.png/.pdf", figure=True)
    res, code = cd.load_reported(PROG, args)
    if code:
        return code
    stem = "control" if (args.metric, args.band) == ("greedy", "iqm") else f"control_{args.metric}" + ("_std" if args.band == "std" else "")
    fig = figure(res, args.metric, args.band)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        for fmt in ("png", "pdf"):
            save(fig, args.out / f"{stem}.{fmt}", fmt)
            print(f"wrote {args.out / f'{stem}.{fmt}'}")
    finally:
        plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main())
