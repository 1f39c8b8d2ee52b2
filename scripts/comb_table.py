"""Figures 5 and 6's numbers: relative gap to CoPiEr Final per instance, per scale and method.

``--family mvc`` (Figure 5, test graphs) or ``--family path_planning`` (the path-planning figure,
test maps). Reads ``<results>/<family>/<scale>/<method>/seed_<n>.csv``
(``copier_run.combinatorial.experiment``), refuses any run whose records do not hold
(``copier_run.combinatorial.verify``: one line per run naming the file, exit 1) or that is not complete
(with ``--whole-scales``, the reported figure, a run still in progress is left out instead, one line
saying so: :func:`reported`), and for every test
instance i of seed n computes (obj(method, i) - obj(CoPiEr Final, i)) / obj(CoPiEr Final, i)
against the copier run of the same seed; a method's cell pools its (seed, instance) values: mean,
sample std, n, IQM with a 95% percentile bootstrap interval (the control table's ``summary``), the
mean primal gap to the best-known objective (the ``gap`` column), and the number of instances
where the method found no feasible solution (never folded into a mean). Writes ``mvc.{md,csv}``
or ``path.{md,csv}`` (tidy) into ``--out``; with ``--figure`` also the bar chart.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from control_table import summary  # noqa: E402  (mean, std, IQM and its bootstrap CI)

#: per family: (run method, row method) -> the paper's label, in the figure's order
LABELS = {
    "mvc": [
        (("copier", "final"), "CoPiEr Final"),
        (("copier", "graph"), "Graph (CoPiEr)"),
        (("copier", "ilp"), "ILP (CoPiEr)"),
        (("single", "final"), "non-CoPiEr Final"),
        (("single", "graph"), "Graph (RL)"),
        (("single", "ilp"), "ILP (DAgger)"),
        (("retrospective", "ilp"), "ILP (Retrospective Imitation)"),
        (("scip", "scip"), "SCIP (same node budget)"),
        (("gurobi", "gurobi"), "Gurobi (same node budget)"),
        (("approx", "approx"), "2-approximation"),
        (("oracle", "oracle"), "Oracle node selection (same node budget)"),
        (("greedy", "greedy"), "Greedy max-degree"),
        (("greedy_pruned", "greedy_pruned"), "Greedy max-degree, redundant vertices removed"),
    ],
    "path_planning": [
        (("copier", "final"), "CoPiEr Final"),
        (("scip_sum", "scip_sum"), "SCIP on the MILP (both views' budgets, as CoPiEr Final)"),
        (("copier", "milp"), "MILP (CoPiEr)"),
        (("copier", "qcqp"), "QCQP (CoPiEr)"),
        (("single", "final"), "non-CoPiEr Final (DAgger)"),
        (("single", "milp"), "MILP (DAgger)"),
        (("single", "qcqp"), "QCQP (DAgger)"),
        (("retrospective", "final"), "non-CoPiEr Final (Retrospective)"),
        (("retrospective", "milp"), "MILP (Retrospective Imitation)"),
        (("retrospective", "qcqp"), "QCQP (Retrospective Imitation)"),
        (("scip", "scip"), "SCIP on the MILP (same node budget)"),
        (("scip_qcqp", "scip_qcqp"), "SCIP on the QCQP (same node budget)"),
        (("gurobi", "gurobi"), "Gurobi on the MILP (same node budget)"),
    ],
}
#: the column naming the instance, and the tables' file name
INSTANCE = {"mvc": "graph", "path_planning": "map"}
OUTNAME = {"mvc": "mvc", "path_planning": "path"}
COLUMNS = ["scale", "method", "mean", "std", "n", "iqm", "ci_low", "ci_high", "primal_gap_mean", "infeasible"]


def load(results: Path, family: str = "mvc", split: str = "test", partial: str = "error") -> pd.DataFrame:
    """Final rows (``split``: test, or validation for a settings sweep) of every run: scale, run,
    seed, instance, method, objective, gap.

    Every run must be complete and its records must hold (``copier_run.combinatorial.verify``, the
    check a rerun of the run makes): every solution file passes its checker and the CSV is the one
    its solution files give. Anything else is printed, one line per run naming the file and what is
    wrong, and nothing is tabled (exit 1): a table is never built from damage, nor from fewer runs
    than there are. ``partial="skip"`` leaves a run that is not complete out with one line instead (its
    records are checked by tests/test_committed_*.py, and by the run when it resumes): the reported
    figure, where runs in progress are committed so that a later session can finish them."""
    from copier_run.combinatorial import verify
    from copier_run.combinatorial.experiment import eval_split
    from copier_run.errors import DamagedError, RunError

    frames, errors, cache = [], [], {}
    stems = sorted({p.with_suffix("") for pattern in ("*/*/seed_*.csv", "*/*/seed_*.json") for p in (results / family).glob(pattern)})
    for stem in stems:
        csv_path, meta_path = stem.with_suffix(".csv"), stem.with_suffix(".json")
        try:
            plan, meta = verify.load_plan(stem, root=results.parent)
            if meta.get("status") != "complete" and partial == "skip":
                print(f"comb_table: {csv_path} left out: a run in progress (status {meta.get('status')!r})", file=sys.stderr)
                continue
            if meta.get("status") != "complete":
                raise DamagedError(f"{csv_path}: partial run: {meta_path.name} has status {meta.get('status')!r}, not 'complete'")
            if eval_split(plan.cfg.env) != split:  # a sweep's run among reported ones, or the reverse
                raise DamagedError(f"{csv_path}: its final models solved the {eval_split(plan.cfg.env)} instances, "
                                   f"not the {split} ones this table reports")
            v = verify.check(plan, meta, cache)
        except RunError as exc:  # DamagedError, or an instance set the code no longer generates (ConfigError)
            errors.append(f"{stem}: {exc}" if not isinstance(exc, DamagedError) else str(exc))
            continue
        if v.missing:
            errors.append(f"{v.missing[0]}: missing; rerun the run to solve that {split} instance again")
            continue
        if v.problem:
            errors.append(f"{csv_path}: {v.problem}; rerun the run to rebuild it from its solution files")
            continue
        d = pd.read_csv(io.StringIO(v.text))  # the CSV's own text: checked equal to it
        d = d[d["split"] == split].rename(columns={INSTANCE[family]: "instance"})
        d["scale"], d["run"] = csv_path.parent.parent.name, csv_path.parent.name
        d["seed"] = int(csv_path.stem.split("_")[1])
        frames.append(d)
    if errors:
        for line in errors:
            print(f"comb_table: error: {line}", file=sys.stderr)
        raise SystemExit(1)
    if not frames:
        raise SystemExit(f"comb_table: no complete {family} runs under {results / family}")
    return pd.concat(frames, ignore_index=True)


#: runs a scale may lack and still be tabled (the solver's licence is an optional extra)
OPTIONAL_RUNS = {"gurobi"}
#: runs that train nothing: run at one seed, that run stands for every training seed (it is compared
#: with each seed's CoPiEr Final). Greedy, its pruned variant and the 2-approximation use no seed;
#: the solvers' seed is their own search's, not a learner's (the training seeds vary the learners only)
UNTRAINED = frozenset({"greedy", "greedy_pruned", "approx", "scip", "oracle", "gurobi", "scip_qcqp", "scip_sum"})


def seeds_of(rows: pd.DataFrame, seeds: list[int]) -> dict[int, pd.DataFrame]:
    """One run's rows per training seed, indexed by instance: an untrained run's one seed stands for
    every seed in ``seeds``; any other run has its own seeds only."""
    have = sorted(rows["seed"].unique())
    if len(have) == 1 and rows["run"].iloc[0] in UNTRAINED:
        one = rows.set_index("instance")
        return {s: one for s in seeds}
    return {s: rows[rows["seed"] == s].set_index("instance") for s in have}


def whole_scales(d: pd.DataFrame, family: str = "mvc") -> list[str]:
    """The scales that every reported run has reached (nothing is extrapolated: a scale whose runs
    are not all there yet is left out, with a line saying which are missing)."""
    wanted = {run for (run, _), _ in LABELS[family]} - OPTIONAL_RUNS
    out = []
    for scale in sorted(d["scale"].unique()):
        missing = sorted(wanted - set(d.loc[d["scale"] == scale, "run"]))
        if missing:
            print(f"comb_table: scale {scale} left out: no complete run of {', '.join(missing)} yet", file=sys.stderr)
        else:
            out.append(scale)
    return out


def whole_seeds(d: pd.DataFrame, family: str = "mvc") -> pd.DataFrame:
    """``d`` without the trained runs' rows of any (scale, seed) that not every reported trained run has
    completed (a seed's verdicts compare the learned methods of that seed, so a seed is reported
    whole or not at all), with a line saying which runs it waits for."""
    trained = {run for (run, _), _ in LABELS[family]} - OPTIONAL_RUNS - UNTRAINED
    keep = pd.Series(True, index=d.index)
    for scale in sorted(d["scale"].unique()):
        at = d[(d["scale"] == scale) & d["run"].isin(trained)]
        for seed in sorted(at["seed"].unique()):
            missing = sorted(trained - set(at.loc[at["seed"] == seed, "run"]))
            if missing:
                print(f"comb_table: scale {scale} seed {seed} left out: no complete run of {', '.join(missing)} yet",
                      file=sys.stderr)
                keep &= ~((d["scale"] == scale) & d["run"].isin(trained) & (d["seed"] == seed))
    return d[keep]


def reported(results: Path, family: str = "mvc") -> pd.DataFrame:
    """The reported figure's rows (``--whole-scales``): runs in progress left out, then every seed that
    is not whole, then every scale that some reported run has not reached."""
    d = whole_seeds(load(results, family, partial="skip"), family)
    return d[d["scale"].isin(whole_scales(d, family))]


def compute(d: pd.DataFrame, family: str = "mvc") -> list[dict]:
    final = d[(d["run"] == "copier") & (d["method"] == "final")]
    out = []
    for scale in sorted(d["scale"].unique()):
        ref = final[final["scale"] == scale]
        ref_seeds = sorted(ref["seed"].unique())
        ref = ref.set_index(["seed", "instance"])["objective"]
        for (run, method), label in LABELS[family]:
            rows = d[(d["scale"] == scale) & (d["run"] == run) & (d["method"] == method)]
            vals, gaps, infeasible = [], [], 0
            # a cell pools (seed, instance) pairs; an untrained run's one seed meets every seed's Final
            for seed, by_instance in (seeds_of(rows, ref_seeds).items() if len(rows) else ()):
                for instance, r in by_instance.iterrows():
                    key = (seed, instance)
                    if not math.isfinite(r.objective):
                        infeasible += 1
                    elif key in ref.index and math.isfinite(ref[key]):
                        vals.append((r.objective - ref[key]) / ref[key])
                        gaps.append(r.gap)
            if not vals and not infeasible:
                continue
            s = summary(vals, len(vals)) if vals else dict.fromkeys(("mean", "std", "iqm", "ci_low", "ci_high"), math.nan) | {"n": 0}
            out.append({"scale": scale, "method": label, **{k: s[k] for k in ("mean", "std", "n", "iqm", "ci_low", "ci_high")},
                        "primal_gap_mean": float(pd.Series(gaps, dtype=float).mean()), "infeasible": infeasible})
    return out


def markdown(table: list[dict]) -> str:
    lines = ["| scale | method | relative gap to CoPiEr Final (mean ± std) | IQM [95% CI] | n | primal gap to best known | no feasible solution |",
             "|---|---|---|---|---|---|---|"]
    for t in table:
        ci = f"[{t['ci_low']:.4f}, {t['ci_high']:.4f}]" if math.isfinite(t["ci_low"]) else ""
        std = f" ± {t['std']:.4f}" if math.isfinite(t["std"]) else ""
        lines.append(f"| {t['scale']} | {t['method']} | {t['mean']:.4f}{std} | {t['iqm']:.4f} {ci} | {t['n']} | {t['primal_gap_mean']:.4f} | {t['infeasible']} |")
    return "\n".join(lines) + "\n"


def figure(table: list[dict], path: Path, family: str = "mvc") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scales = sorted({t["scale"] for t in table})
    fig, axes = plt.subplots(1, len(scales), figsize=(5 * len(scales), 5.5), squeeze=False)
    for ax, scale in zip(axes[0], scales):
        cells = [t for t in table if t["scale"] == scale]
        ax.bar(range(len(cells)), [c["mean"] for c in cells], yerr=[c["std"] if math.isfinite(c["std"]) else 0 for c in cells])
        ax.set_xticks(range(len(cells)), [c["method"] for c in cells], rotation=60, ha="right", fontsize=8)
        ax.set_title(f"{'MVC' if family == 'mvc' else 'path planning'} {scale}")
        ax.set_ylabel("relative gap to CoPiEr Final")
    fig.tight_layout()
    fig.savefig(path, dpi=120, metadata={"Software": None})
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="comb_table", description=__doc__.splitlines()[0])
    p.add_argument("--family", choices=sorted(LABELS), default="mvc")
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument("--out", type=Path, default=Path("results/tables"))
    p.add_argument("--figure", type=Path, default=None, help="also write the bar chart (a .png path)")
    p.add_argument("--whole-scales", action="store_true",
                   help="the reported figure: a scale only when every method's run there is complete, a "
                        "training seed only when every learned method's is; runs in progress left out")
    a = p.parse_args(argv)
    table = compute(reported(a.results, a.family) if a.whole_scales else load(a.results, a.family), a.family)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / f"{OUTNAME[a.family]}.md").write_text(markdown(table))
    pd.DataFrame(table, columns=COLUMNS).to_csv(a.out / f"{OUTNAME[a.family]}.csv", index=False)
    if a.figure:
        a.figure.parent.mkdir(parents=True, exist_ok=True)
        figure(table, a.figure, a.family)
    print(markdown(table), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
