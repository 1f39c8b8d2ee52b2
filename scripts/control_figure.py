"""Figure 4 of the paper: learning curves of the control experiment (Section 6.1).

    python scripts/control_figure.py --results results/control --out results/figures [--seeds 0 1 2 3 4] [--strict]

One panel per env (Acrobot, Swimmer, Hopper). x: the environment steps the compared method has used
(CoPiEr: ``total_timesteps``, both views' samples; single, union, full: ``timesteps``, the policy's
own samples, which is the whole run's for union and full); y: the evaluation return
(``return_mean``, the iterations with an evaluation). One line per row of the table (A (CoPiEr),
A (PG), A (All), B (CoPiEr), B (PG), B (All), A + B): the mean over seeds at each x, shaded
± 1 sample std (ddof=1; no shade where a single seed has that x). Writes control.png and
control.pdf. The runs are read and checked by ``control_data.py`` exactly as for the table
(malformed or partial file: one line per file on stderr, exit 2, nothing written; missing cells or
seeds: reported on stderr, errors with ``--strict``). The output is deterministic (Agg backend,
fixed dpi and size, no timestamps in the PDF, fixed SVG hash salt): the same runs give identical
bytes.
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

PROG = "control_figure"
DPI = 150
SIZE = (13.0, 4.2)
COLOR = {"copier": "tab:blue", "single": "tab:orange", "union": "tab:green", "full": "black"}
STYLE = {"A": "-", "B": "--", "full": "-"}


def curve(cell: cd.Cell, view: str) -> pd.DataFrame:
    """x, mean, std, n over the seeds of one row: the evaluated iterations of ``view``."""
    xcol = cd.X_COLUMN[cell.method]
    parts = []
    for s in sorted(cell.runs):
        d = cell.runs[s]
        d = d[(d["view"] == view) & np.isfinite(d["return_mean"])]
        parts.append(pd.DataFrame({"seed": s, "x": d[xcol].to_numpy(), "y": d["return_mean"].to_numpy()}))
    d = pd.concat(parts, ignore_index=True)
    g = d.groupby("x", sort=True)["y"]
    out = pd.DataFrame({"mean": g.mean(), "std": g.std(ddof=1), "n": g.count()}).reset_index()
    out["std"] = out["std"].fillna(0.0)
    return out


def figure(res: cd.Results):
    plt.rcParams["svg.hashsalt"] = "copier-control"
    fig, axes = plt.subplots(1, len(cd.ENVS), figsize=SIZE, dpi=DPI)
    n_exp = len(res.seeds)
    for ax, (env, title, _) in zip(axes, cd.ENVS):
        short = []
        for label, method, view in cd.ROWS:
            cell = res.cells[(env, method)]
            if not cell.runs:
                continue
            c = curve(cell, view)
            marker = "o" if len(c) == 1 else None  # a lone evaluation would draw nothing
            ax.plot(c["x"], c["mean"], color=COLOR[method], linestyle=STYLE[view], linewidth=1.4, marker=marker, markersize=4, label=label)
            ax.fill_between(c["x"], c["mean"] - c["std"], c["mean"] + c["std"], color=COLOR[method], alpha=0.15, linewidth=0)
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
    axes[0].set_ylabel("evaluation return")
    handles = [
        Line2D([], [], color=COLOR[method], linestyle=STYLE[view], linewidth=1.4, label=label)
        for label, method, view in cd.ROWS
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False, fontsize=9)
    fig.suptitle(f"Control tasks: mean ± 1 std over seeds {' '.join(map(str, res.seeds))}", fontsize=11)
    fig.tight_layout(rect=(0, 0.08, 1, 0.95))
    return fig


def save(fig, path: Path, fmt: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    metadata = {"CreationDate": None} if fmt == "pdf" else None
    fig.savefig(tmp, format=fmt, dpi=DPI, metadata=metadata)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    args = cd.parse_args(argv, PROG, __doc__.splitlines()[0], "results/figures", "control.png/.pdf")
    res = cd.load(args.results, sorted(set(args.seeds)))
    code = cd.report(PROG, res, args.strict, sys.stderr)
    if code:
        return code
    fig = figure(res)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        for fmt in ("png", "pdf"):
            save(fig, args.out / f"control.{fmt}", fmt)
            print(f"wrote {args.out / f'control.{fmt}'}")
    finally:
        plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main())
