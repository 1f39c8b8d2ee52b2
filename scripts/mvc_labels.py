"""How good the MVC labels are: per scale and split, SCIP's proved gaps at the label time limit.

A label is SCIP's best cover within its CPU-second limit (``env.label_time_limit`` for the labelled
and validation graphs, ``env.best_time_limit`` for the test graphs' best-known objective). It is
"optimal" only where SCIP proved it (status ``optimal``); elsewhere it is best known, and SCIP's
final gap, |primal - dual| / min(|primal|, |dual|), bounds how far from optimal it can be.

Every label is read through ``mvc.read_label`` (its cover re-checked against the graph beside it);
a label that fails is one line and exit 1, and nothing is written. Each label is also held against
the simplest method that does its job, greedy max-degree with its redundant vertices removed
(``method=greedy_pruned``'s cover: ``mvc_run.greedy_max_degree``, then ``prune_redundant``; checked):
how many labels it beats, and the mean ratio of the label's size to its cover's (below 1: the label
is the better). ``start`` is the label's rule (``env.label_start``: ``none``, SCIP from nothing;
``pruned_greedy``, SCIP from that cover; ``best_of``, the better of SCIP's unstarted cover and
pruned greedy's; under the last two no label can lose to it), and ``pruned_greedy_kept`` counts
the best_of labels that are pruned greedy's cover (SCIP's own was larger).

    python scripts/mvc_labels.py --results results --out results/tables   # part of `make table-mvc`
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pandas as pd

COLUMNS = ["scale", "split", "time_limit", "start", "labels", "pruned_greedy_kept", "proved_optimal", "gap_mean", "gap_max", "seconds_mean",
           "pruned_greedy_smaller", "label_over_pruned_greedy"]
SPLITS = ("labelled", "validation", "test")


def collect(results: Path) -> list[dict]:
    """One row per (scale, split, time limit, start) of every instance set under ``results/mvc``."""
    from copier_run.combinatorial import mvc, mvc_run
    from copier_run.errors import RunError

    rows = []
    for data in sorted((results / "mvc").glob("*/instances_*")):
        for split in SPLITS:
            labels = []
            for path in sorted((data / split).glob("*" + mvc.LABEL_SUFFIX)):
                try:  # a label without its graph is an error too (read_graph: one line naming the file)
                    G = mvc.read_graph(path.with_name(path.name.removesuffix(mvc.LABEL_SUFFIX) + mvc.SUFFIX))
                    lab = mvc.read_label(path, G)  # the graph read once: the label's check and the anchor share it
                    anchor = len(mvc.check_cover(G, mvc_run.pruned_greedy(G)))
                    labels.append({**lab, "anchor": anchor})
                except (RunError, ValueError, OSError) as exc:
                    why = str(exc) if str(path) in str(exc) else f"{path}: {exc}"
                    raise SystemExit(f"mvc_labels: error: {why}") from None
            for limit, start in sorted({(float(lab["time_limit"]), lab.get("start", "none")) for lab in labels}):
                at = [lab for lab in labels if (float(lab["time_limit"]), lab.get("start", "none")) == (limit, start)]
                # a label SCIP proved optimal has gap 0; an unknown gap (no dual bound) counts as unbounded
                gaps = [0.0 if lab["status"] == "optimal" else (math.inf if lab.get("gap") is None else float(lab["gap"]))
                        for lab in at]
                rows.append({"scale": data.parent.name, "split": split, "time_limit": limit, "start": start, "labels": len(at),
                             "pruned_greedy_kept": sum(lab.get("source", "scip") != "scip" for lab in at),
                             "proved_optimal": sum(lab["status"] == "optimal" for lab in at),
                             "gap_mean": sum(gaps) / len(gaps), "gap_max": max(gaps),
                             "seconds_mean": sum(float(lab["seconds"]) for lab in at) / len(at),
                             "pruned_greedy_smaller": sum(lab["anchor"] < lab["objective"] for lab in at),
                             "label_over_pruned_greedy": sum(lab["objective"] / lab["anchor"] for lab in at) / len(at)})
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| scale | split | SCIP time limit (CPU s) | rule | labels | pruned greedy's kept | proved optimal | proved gap, mean | proved gap, max | "
             "seconds per label | pruned greedy smaller | label / pruned greedy, mean |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scale']} | {r['split']} | {r['time_limit']:g} | {r['start']} | {r['labels']} | {r['pruned_greedy_kept']} | {r['proved_optimal']} | "
                     f"{r['gap_mean']:.4f} | {r['gap_max']:.4f} | {r['seconds_mean']:.1f} | {r['pruned_greedy_smaller']} | "
                     f"{r['label_over_pruned_greedy']:.4f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mvc_labels", description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument("--out", type=Path, default=Path("results/tables"))
    a = p.parse_args(argv)
    rows = collect(a.results)
    if not rows:
        raise SystemExit(f"mvc_labels: error: no labels under {a.results / 'mvc'}")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "mvc_labels.md").write_text(markdown(rows))
    pd.DataFrame(rows, columns=COLUMNS).to_csv(a.out / "mvc_labels.csv", index=False)
    print(markdown(rows), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
