"""Final-iteration summary of every run under one or more results folders, as a markdown table.

    python scripts/summarize.py results/runs [more folders...]

One row per (folder, env, views, method, view): the final evaluation return over seeds as
mean +- std with n, and the final KL to the partner views. A pure function of the CSVs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/ is not a package
from control_data import DataError, read_run  # noqa: E402  (checks completeness, names bad files)


def final_rows(root: Path) -> pd.DataFrame:
    frames = []
    for csv in sorted(root.glob("*/*/*/seed_*.csv")):
        env, views, method = csv.parts[-4:-1]
        d = read_run(csv, method)
        last = d[d["iteration"] == d["iteration"].max()].copy()
        last["folder"], last["env"], last["views"], last["method"] = str(root), env, views, method
        last["seed"] = int(csv.stem.split("_")[1])
        frames.append(last)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def summarize(roots: list[Path]) -> pd.DataFrame:
    d = pd.concat([final_rows(r) for r in roots], ignore_index=True)
    if d.empty:
        return d
    g = d.groupby(["folder", "env", "views", "method", "view"], sort=True)
    out = g.agg(
        return_mean=("return_mean", "mean"), return_std=("return_mean", "std"), n=("return_mean", "count"),
        kl=("kl", "mean"),
    ).reset_index()
    return out


def markdown(s: pd.DataFrame) -> str:
    lines = ["| folder | env | views | method | view | final return (mean ± std) | n | final KL |", "|---|---|---|---|---|---|---|---|"]
    for r in s.itertuples():
        kl = "" if pd.isna(r.kl) else f"{r.kl:.3f}"
        cell = f"{r.return_mean:.1f}" if pd.isna(r.return_std) else f"{r.return_mean:.1f} ± {r.return_std:.1f}"
        lines.append(f"| {r.folder} | {r.env} | {r.views} | {r.method} | {r.view} | {cell} | {r.n} | {kl} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    args = ap.parse_args(argv)
    missing = [str(f) for f in args.folders if not f.is_dir()]
    if missing:
        print(f"summarize: error: no such folder: {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        s = summarize(args.folders)
    except DataError as exc:
        print(f"summarize: error: {exc}", file=sys.stderr)
        return 2
    if s.empty:
        print("summarize: error: no run CSVs (<env>/<views>/<method>/seed_<n>.csv) found", file=sys.stderr)
        return 2
    print(markdown(s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
