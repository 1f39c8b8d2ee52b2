"""The held-out MVC sweep that chose the graph view's supervised-loss weight, and the choice its rule makes.

    python scripts/comb_sweep.py --results results/sweeps/mvc --out results/tables

Reads the runs of ``experiment=sweep_mvc`` (``<results>/demo_c<value>/mvc/<scale>/copier/seed_<n>``),
each refused unless complete, its records holding (``copier_run.combinatorial.verify``, through
``comb_table.load``) and its final models scored on the validation graphs (``env.eval_split``), and
writes ``sweep_mvc.md`` and ``sweep_mvc.csv`` (tidy: scale, demo_c, method, primal_gap_mean, n,
chosen). The rule (configs/experiment/sweep_mvc.yaml): the demo_c whose CoPiEr Final has the
smallest mean primal gap to the validation labels (ties: the smaller demo_c). Every setting must
have every validation graph: a missing or bad run is one line on stderr and exit 1, nothing written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import comb_table  # noqa: E402

PROG = "comb_sweep"
COLUMNS = ["scale", "demo_c", "method", "primal_gap_mean", "n", "chosen"]
METHODS = [("final", "CoPiEr Final"), ("graph", "Graph (CoPiEr)"), ("ilp", "ILP (CoPiEr)")]


def fail(line: str) -> None:
    print(f"{PROG}: error: {line}", file=sys.stderr)
    raise SystemExit(1)


def setting(folder: Path) -> tuple[float, pd.DataFrame]:
    """The demo_c of one setting's folder (its runs' config, checked against the folder's name) and
    its validation rows."""
    configs = sorted(folder.glob("mvc/*/copier/seed_*.yaml"))
    if not configs:
        fail(f"{folder}: no copier run of experiment=sweep_mvc")
    values = {float(yaml.safe_load(p.read_text(encoding="utf-8"))["graph_learner"]["demo_c"]) for p in configs}
    named = float(folder.name.removeprefix("demo_c"))
    if values != {named}:
        fail(f"{folder}: its runs have graph_learner.demo_c {sorted(values)}, not the folder's {named}")
    return named, comb_table.load(folder, "mvc", split="validation")


def compute(frames: dict[float, pd.DataFrame]) -> list[dict]:
    rows = []
    for demo_c, d in sorted(frames.items()):
        for scale in sorted(d["scale"].unique()):
            for method, label in METHODS:
                g = d[(d["scale"] == scale) & (d["run"] == "copier") & (d["method"] == method)]
                rows.append({"scale": scale, "demo_c": demo_c, "method": label,
                             "primal_gap_mean": float(g["gap"].mean()), "n": len(g), "chosen": False})
    counts = {(r["scale"], r["method"]): set() for r in rows}
    for r in rows:
        counts[(r["scale"], r["method"])].add(r["n"])
    if any(len(c) != 1 for c in counts.values()):
        fail(f"the settings scored different numbers of validation graphs: {counts}")
    for scale in {r["scale"] for r in rows}:
        finals = [r for r in rows if r["scale"] == scale and r["method"] == "CoPiEr Final"]
        best = min(finals, key=lambda r: (r["primal_gap_mean"], r["demo_c"]))  # ties: the smaller demo_c
        for r in rows:
            r["chosen"] = r["chosen"] or (r["scale"] == scale and r["demo_c"] == best["demo_c"])
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| scale | graph_learner.demo_c | method | mean primal gap to the validation label | n | chosen |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scale']} | {r['demo_c']:g} | {r['method']} | {r['primal_gap_mean']:.4f} | {r['n']} | "
                     f"{'yes' if r['chosen'] else ''} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, default=Path("results/sweeps/mvc"))
    p.add_argument("--out", type=Path, default=Path("results/tables"))
    a = p.parse_args(argv)
    folders = sorted(f for f in a.results.glob("demo_c*") if f.is_dir())
    if not folders:
        fail(f"no experiment=sweep_mvc runs under {a.results} (make sweep-mvc)")
    rows = compute(dict(setting(f) for f in folders))
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "sweep_mvc.md").write_text(markdown(rows))
    pd.DataFrame(rows, columns=COLUMNS).to_csv(a.out / "sweep_mvc.csv", index=False)
    print(markdown(rows), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
