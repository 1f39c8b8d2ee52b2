"""The held-out MVC sweeps (the graph view's supervised-loss weight; the ILP view's RankNet and DAgger
settings) and the choice each one's rule makes.

    python scripts/comb_sweep.py --results results/sweeps/mvc --out results/tables
    python scripts/comb_sweep.py --sweep ilp --results results/sweeps/ilp --out results/tables

Reads the runs of ``experiment=sweep_mvc`` (``<results>/demo_c<value>/mvc/<scale>/copier/seed_<n>``),
each refused unless complete, its records holding (``copier_run.combinatorial.verify``, through
``comb_table.load``) and its final models scored on the validation graphs (``env.eval_split``), and
writes ``sweep_mvc.md`` and ``sweep_mvc.csv`` (tidy: scale, demo_c, method, primal_gap_mean, n,
chosen). The rule (configs/experiment/sweep_mvc.yaml): the demo_c whose CoPiEr Final has the
smallest mean primal gap to the validation labels (ties: the smaller demo_c). Every setting must
have every validation graph: a missing or bad run is one line on stderr and exit 1, nothing written.

``--sweep ilp`` reads the runs of ``experiment=sweep_ilp`` (``<results>/hidden<w>_passes<p>_beta<b>/
mvc/<scale>/single/seed_<n>``: round 0 only, the ILP view scored on the validation graphs) and the
reference runs beside them (``<results>/reference``: SCIP's default and the oracle selector on the
same graphs), and writes ``sweep_ilp.md`` and ``sweep_ilp.csv`` (tidy: scale, hidden, passes, beta,
method, primal_gap_mean, n, chosen). The rule (configs/experiment/sweep_ilp.yaml): the setting whose
ILP (DAgger) has the smallest mean primal gap to the validation labels; ties: fewer DAgger passes,
then fewer network weights, then the smaller beta.

``--sweep path`` reads the runs of ``experiment=sweep_path`` (``<results>/hidden<w>_passes<p>/
path_planning/<scale>/single/seed_<n>``: round 0 only, both views scored on the validation maps) and
writes ``sweep_path.md`` and ``sweep_path.csv`` (tidy: scale, hidden, passes, method, infeasible,
primal_gap_mean, n, chosen). The rule (configs/experiment/sweep_path.yaml), per view: the fewest
validation maps without a feasible path, then the smallest mean primal gap over the maps every
setting of that view solved; ties: fewer DAgger passes, then fewer network weights.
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
ILP_COLUMNS = ["scale", "hidden", "passes", "beta", "method", "primal_gap_mean", "n", "chosen"]
#: the reference runs of the ILP sweep: (run method, row method) -> label
REFERENCE = [(("scip", "scip"), "SCIP (same node budget)"), (("oracle", "oracle"), "Oracle node selection (same node budget)")]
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


def write(out: Path, name: str, rows: list[dict], columns: list[str], markdown_of) -> int:
    """``<out>/<name>.md`` and the tidy ``<name>.csv`` of a sweep's rows; the markdown also on stdout."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.md").write_text(markdown_of(rows))
    pd.DataFrame(rows, columns=columns).to_csv(out / f"{name}.csv", index=False)
    print(markdown_of(rows), end="")
    return 0


# ------------------------------------------------------------------------------------- the ILP sweep


def ilp_name(hidden, passes: int, beta: float) -> str:
    """A setting's folder (configs/experiment/sweep_ilp.yaml's results_dir)."""
    return f"{path_name(hidden, passes)}_beta{beta}"


def n_weights(hidden, n_features: int) -> int:
    """Weights and biases of a RankNet with these hidden widths (ranknet._mlp: Linear layers, one output)."""
    widths = [n_features, *hidden, 1]
    return sum(a * b + b for a, b in zip(widths, widths[1:]))


def ilp_setting(folder: Path) -> tuple[tuple, pd.DataFrame]:
    """(hidden, passes, beta) of one setting's folder (its runs' config, checked against the folder's
    name) and its validation rows."""
    configs = sorted(folder.glob("mvc/*/single/seed_*.yaml"))
    if not configs:
        fail(f"{folder}: no method=single run of experiment=sweep_ilp")
    keys = set()
    for path in configs:
        cfg = yaml.safe_load(path.read_text(encoding="utf-8"))
        ilp, env = cfg["ilp_learner"], cfg["env"]
        if env["rounds"] != 0:
            fail(f"{path}: env.rounds is {env['rounds']}; the sweep scores round 0's model (env.rounds=0)")
        keys.add((tuple(ilp["hidden"]), int(ilp["passes"]), float(ilp["beta"])))
    if len(keys) != 1 or ilp_name(*next(iter(keys))) != folder.name:
        fail(f"{folder}: its runs have ilp_learner (hidden, passes, beta) {sorted(keys)}, not the folder's name")
    return next(iter(keys)), comb_table.load(folder, "mvc", split="validation")


def ilp_compute(frames: dict[tuple, pd.DataFrame], reference: pd.DataFrame | None, n_features: int) -> list[dict]:
    rows = []
    for (hidden, passes, beta), d in sorted(frames.items()):
        for scale in sorted(d["scale"].unique()):
            g = d[(d["scale"] == scale) & (d["run"] == "single") & (d["method"] == "ilp")]
            rows.append({"scale": scale, "hidden": "x".join(map(str, hidden)), "passes": passes, "beta": beta,
                         "method": "ILP (DAgger), round 0", "primal_gap_mean": float(g["gap"].mean()), "n": len(g),
                         "chosen": False, "_key": (hidden, passes, beta)})
    if len({(r["scale"], r["n"]) for r in rows}) != len({r["scale"] for r in rows}):
        fail(f"the settings scored different numbers of validation graphs: {sorted({(r['scale'], r['n']) for r in rows})}")
    for scale in {r["scale"] for r in rows}:
        mine = [r for r in rows if r["scale"] == scale]
        # ties: fewer DAgger passes, then fewer network weights, then the smaller beta
        best = min(mine, key=lambda r: (r["primal_gap_mean"], r["passes"], n_weights(r["_key"][0], n_features), r["beta"]))
        best["chosen"] = True
    for r in rows:
        del r["_key"]
    if reference is not None:
        for scale in sorted(reference["scale"].unique()):
            for (run, method), label in REFERENCE:
                g = reference[(reference["scale"] == scale) & (reference["run"] == run) & (reference["method"] == method)]
                if len(g):
                    rows.append({"scale": scale, "hidden": "", "passes": "", "beta": "", "method": label,
                                 "primal_gap_mean": float(g["gap"].mean()), "n": len(g), "chosen": False})
    return rows


def ilp_markdown(rows: list[dict]) -> str:
    lines = ["| scale | ilp_learner.hidden | ilp_learner.passes | ilp_learner.beta | method | "
             "mean primal gap to the validation label | n | chosen |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        beta = f"{r['beta']:g}" if r["beta"] != "" else ""
        lines.append(f"| {r['scale']} | {r['hidden']} | {r['passes']} | {beta} | {r['method']} | "
                     f"{r['primal_gap_mean']:.4f} | {r['n']} | {'yes' if r['chosen'] else ''} |")
    return "\n".join(lines) + "\n"


def sweep_folders(results: Path, prefix: str, sweep: str) -> list[Path]:
    """The sweep's setting folders (``<prefix>...``) under ``results``, or the one line saying there are none."""
    folders = sorted(f for f in results.glob(f"{prefix}*") if f.is_dir())
    if not folders:
        fail(f"no experiment=sweep_{sweep} runs under {results} (make sweep-{sweep})")
    return folders


def ilp_main(results: Path, out: Path) -> int:
    from copier_run.combinatorial.nodesel import N_FEATURES

    frames = dict(ilp_setting(f) for f in sweep_folders(results, "hidden", "ilp"))
    ref = results / "reference"
    reference = comb_table.load(ref, "mvc", split="validation") if ref.is_dir() else None
    return write(out, "sweep_ilp", ilp_compute(frames, reference, N_FEATURES), ILP_COLUMNS, ilp_markdown)


# ------------------------------------------------------------------------------------ the path sweep

PATH_COLUMNS = ["scale", "hidden", "passes", "method", "infeasible", "primal_gap_mean", "n", "chosen"]
PATH_VIEWS = [("milp", "MILP (DAgger), round 0", "milp_learner"), ("qcqp", "QCQP (DAgger), round 0", "qcqp_learner")]


def path_name(hidden, passes: int) -> str:
    """A setting's folder (configs/experiment/sweep_path.yaml's results_dir)."""
    return f"hidden{'x'.join(str(h) for h in hidden)}_passes{passes}"


def path_setting(folder: Path) -> tuple[tuple, pd.DataFrame]:
    """(hidden, passes) of one setting's folder (both views' configs, checked against the folder's
    name) and its validation rows (a map without a feasible path: NaN gap)."""
    configs = sorted(folder.glob("path_planning/*/single/seed_*.yaml"))
    if not configs:
        fail(f"{folder}: no method=single run of experiment=sweep_path")
    keys = set()
    for path in configs:
        cfg = yaml.safe_load(path.read_text(encoding="utf-8"))
        if cfg["env"]["rounds"] != 0:
            fail(f"{path}: env.rounds is {cfg['env']['rounds']}; the sweep scores round 0's models (env.rounds=0)")
        keys |= {(tuple(cfg[group]["hidden"]), int(cfg[group]["passes"])) for _, _, group in PATH_VIEWS}
    if len(keys) != 1 or path_name(*next(iter(keys))) != folder.name:
        fail(f"{folder}: its runs have (hidden, passes) {sorted(keys)} for the two views, not the folder's name")
    return next(iter(keys)), comb_table.load(folder, "path_planning", split="validation")


def path_compute(frames: dict[tuple, pd.DataFrame], n_features: int) -> list[dict]:
    rows = []
    for method, label, _ in PATH_VIEWS:
        mine = {k: d[(d["run"] == "single") & (d["method"] == method)] for k, d in frames.items()}
        if len({len(g) for g in mine.values()}) != 1:
            fail(f"the settings scored different numbers of validation maps for {label}")
        for scale in sorted({s for g in mine.values() for s in g["scale"].unique()}):
            at = {k: g[g["scale"] == scale] for k, g in mine.items()}
            # the maps every setting of this view solved: the mean gap is over one set of maps
            solved = set.intersection(*(set(g.loc[g["gap"].notna(), "instance"]) for g in at.values()))
            block = []
            for (hidden, passes), g in sorted(at.items()):
                block.append({"scale": scale, "hidden": "x".join(map(str, hidden)), "passes": passes, "method": label,
                              "infeasible": int(g["gap"].isna().sum()),
                              "primal_gap_mean": float(g.loc[g["instance"].isin(solved), "gap"].mean()),
                              "n": len(g), "chosen": False, "_w": n_weights(hidden, n_features)})
            best = min(block, key=lambda r: (r["infeasible"], r["primal_gap_mean"], r["passes"], r["_w"]))
            best["chosen"] = True
            rows += block
    for r in rows:
        del r["_w"]
    return rows


def path_markdown(rows: list[dict]) -> str:
    lines = ["| scale | hidden | passes | method | validation maps without a feasible path | "
             "mean primal gap to the validation label (maps every setting solved) | n | chosen |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scale']} | {r['hidden']} | {r['passes']} | {r['method']} | {r['infeasible']} | "
                     f"{r['primal_gap_mean']:.4f} | {r['n']} | {'yes' if r['chosen'] else ''} |")
    return "\n".join(lines) + "\n"


def path_main(results: Path, out: Path) -> int:
    from copier_run.combinatorial.nodesel import N_FEATURES

    frames = dict(path_setting(f) for f in sweep_folders(results, "hidden", "path"))
    return write(out, "sweep_path", path_compute(frames, N_FEATURES), PATH_COLUMNS, path_markdown)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--sweep", choices=("mvc", "ilp", "path"), default="mvc",
                   help="mvc: graph_learner.demo_c (experiment=sweep_mvc); ilp: the ILP view's settings "
                        "(experiment=sweep_ilp); path: the path views' settings (experiment=sweep_path)")
    p.add_argument("--results", type=Path, default=None, help="default: results/sweeps/<sweep>")
    p.add_argument("--out", type=Path, default=Path("results/tables"))
    a = p.parse_args(argv)
    a.results = a.results or Path("results/sweeps") / a.sweep
    if a.sweep == "ilp":
        return ilp_main(a.results, a.out)
    if a.sweep == "path":
        return path_main(a.results, a.out)
    frames = dict(setting(f) for f in sweep_folders(a.results, "demo_c", "mvc"))
    return write(a.out, "sweep_mvc", compute(frames), COLUMNS, markdown)


if __name__ == "__main__":
    sys.exit(main())
