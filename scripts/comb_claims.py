"""The paper's combinatorial claims (Sections 6.2, 6.3), one row each, judged on the test instances.

    python scripts/comb_claims.py --family mvc|path_planning --results results --out results/tables

Writes ``mvc_claims.{md,csv}`` or ``path_claims.{md,csv}``. The runs are read and checked exactly as
for ``comb_table.py`` (``comb_table.load``: every run complete, every solution file re-checked by the
family's independent checker, every CSV the one its solution files give; anything else: one line per
run, exit 1, nothing written). Both families minimise (a cover's size, a path's length).

A claim is "X beats Y" for two rows of the table (a run method and a row method each). The rules,
fixed before the runs they judge:

- Per instance (same scale, same seed, same test instance): X wins if its objective is lower, loses
  if higher, ties if equal. A feasible solution beats no solution; neither having one is a tie.
- Test: the two-sided sign test on the wins and losses (ties dropped), ``scipy.stats.binomtest(wins,
  wins + losses, 0.5)``. Verdict: **holds** if p < 0.05 and wins > losses; **refuted** if p < 0.05 and
  losses > wins; **not shown** otherwise; **no data** if either row is missing.
- Beside it, the mean relative gap (obj X - obj Y) / obj Y over the instances where both are
  feasible (negative: X better) with its 95% percentile bootstrap interval (``control_stats.mean_ci``:
  scipy.stats.bootstrap, 9999 resamples, seed 0), and each row's mean node count (the budgets
  compared, as recorded).
- Seeds: one block per seed present in both rows, and, when two or more are, a pooled block whose
  unit is still the test instance (the seeds share the test set, so pooling (seed, instance) pairs
  would count one instance several times): an instance is a win when more of its seeds win than
  lose, a loss when more lose, else a tie; its gap is the mean over its seeds where both are
  feasible. The pooled block is judged by the same rules. Runs that train nothing
  (``comb_table.UNTRAINED``: greedy, its pruned variant, the 2-approximation, the solvers), run at one
  seed, pair that run with every training seed.

The anchors (MVC): the learned graph views against greedy max-degree and its pruned variant; the
ILP views against the oracle node selector (the label as its target, same node budget) and SCIP's
default. If the oracle does not beat SCIP's default, node selection alone cannot win the paper's
comparison with the solver at that budget, and the table says so under the claims. The anchors (path
planning): each learned view against SCIP's default node selection on the same view at that view's
budget; and beside "CoPiEr Final beats SCIP on the MILP" at the MILP's budget, the fair one at both
views' budgets added (the nodes CoPiEr Final spends), and CoPiEr Final against SCIP on the QCQP.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/ is not a package
import comb_table  # noqa: E402
import control_stats as st  # noqa: E402
from control_table import DASH, num, tidy_csv, write_all  # noqa: E402

ALPHA = 0.05
HOLDS, REFUTED, NOT_SHOWN, NO_DATA = "holds", "refuted", "not shown", "no data"
CSV_COLUMNS = ["scale", "seeds", "claim", "kind", "x", "y", "n", "wins", "ties", "losses", "p_value", "mean_rel_gap",
               "ci_low", "ci_high", "x_nodes", "y_nodes", "verdict"]


@dataclass(frozen=True)
class Claim:
    text: str
    x: tuple[str, str]  # (run method, row method)
    y: tuple[str, str]
    kind: str = "paper"  # paper: a claim of the paper; anchor: a measure of a view against its limits


def _label(family: str) -> dict[tuple[str, str], str]:
    return dict(comb_table.LABELS[family])


def _claims(family: str, pairs: list[tuple[str, tuple, tuple]]) -> list[Claim]:
    lab = _label(family)
    return [Claim(f"{lab[x]} beats {lab[y]}", x, y, kind) for kind, x, y in pairs]


FINAL = ("copier", "final")
CLAIMS = {
    "mvc": _claims("mvc", [
        ("paper", FINAL, ("single", "graph")),
        ("paper", FINAL, ("single", "ilp")),
        ("paper", FINAL, ("single", "final")),
        ("paper", ("copier", "graph"), ("single", "graph")),
        ("paper", ("copier", "ilp"), ("single", "ilp")),
        ("paper", FINAL, ("retrospective", "ilp")),
        ("paper", FINAL, ("scip", "scip")),
        ("paper", FINAL, ("gurobi", "gurobi")),
        ("anchor", ("single", "graph"), ("greedy", "greedy")),
        ("anchor", ("copier", "graph"), ("greedy", "greedy")),
        ("anchor", ("single", "graph"), ("greedy_pruned", "greedy_pruned")),
        ("anchor", ("copier", "graph"), ("greedy_pruned", "greedy_pruned")),
        ("anchor", ("oracle", "oracle"), ("scip", "scip")),
        ("anchor", ("oracle", "oracle"), ("single", "ilp")),
        ("anchor", ("oracle", "oracle"), ("copier", "ilp")),
        ("anchor", ("single", "ilp"), ("scip", "scip")),
        ("anchor", ("copier", "ilp"), ("scip", "scip")),
    ]),
    "path_planning": _claims("path_planning", [
        ("paper", FINAL, ("single", "milp")),
        ("paper", FINAL, ("single", "qcqp")),
        ("paper", FINAL, ("single", "final")),
        ("paper", ("copier", "milp"), ("single", "milp")),
        ("paper", ("copier", "qcqp"), ("single", "qcqp")),
        ("paper", FINAL, ("retrospective", "final")),
        ("paper", ("copier", "milp"), ("retrospective", "milp")),
        ("paper", ("copier", "qcqp"), ("retrospective", "qcqp")),
        ("paper", FINAL, ("scip", "scip")),
        ("paper", FINAL, ("scip_sum", "scip_sum")),  # the fair budget: the nodes CoPiEr Final spends
        ("paper", FINAL, ("gurobi", "gurobi")),
        ("anchor", ("single", "milp"), ("scip", "scip")),
        ("anchor", ("copier", "milp"), ("scip", "scip")),
        ("anchor", ("single", "qcqp"), ("scip_qcqp", "scip_qcqp")),
        ("anchor", ("copier", "qcqp"), ("scip_qcqp", "scip_qcqp")),
        ("anchor", FINAL, ("scip_qcqp", "scip_qcqp")),  # the solver on the view whose paths win here
    ]),
}
#: the claim whose failure means node selection alone cannot beat the solver (family -> claim index)
ORACLE_CLAIM = {"mvc": (("oracle", "oracle"), ("scip", "scip"))}
OUTNAME = {"mvc": "mvc_claims", "path_planning": "path_claims"}


def outcome(x: float, y: float) -> int:
    """+1: X wins (lower, or feasible against none), -1: X loses, 0: a tie (equal, or neither feasible)."""
    fx, fy = math.isfinite(x), math.isfinite(y)
    if fx and fy:
        return int(np.sign(y - x))
    return 0 if fx == fy else (1 if fx else -1)


def sign_test(wins: int, losses: int) -> float:
    """The two-sided sign test's p-value (1.0 without a decided instance)."""
    n = wins + losses
    return float(stats.binomtest(wins, n, 0.5).pvalue) if n else 1.0


def verdict(wins: int, losses: int, p: float) -> str:
    if p < ALPHA and wins > losses:
        return HOLDS
    if p < ALPHA and losses > wins:
        return REFUTED
    return NOT_SHOWN


def _rows(d: pd.DataFrame, scale: str, row: tuple[str, str]) -> pd.DataFrame:
    run, method = row
    return d[(d["scale"] == scale) & (d["run"] == run) & (d["method"] == method)]


def judge_block(out: list[int], gaps: list[float], xn: list[float], yn: list[float]) -> dict:
    wins, losses = out.count(1), out.count(-1)
    p = sign_test(wins, losses)
    m, lo, hi = st.mean_ci([g for g in gaps if math.isfinite(g)])
    return {"n": len(out), "wins": wins, "ties": out.count(0), "losses": losses, "p_value": p, "mean_rel_gap": m,
            "ci_low": lo, "ci_high": hi, "x_nodes": float(np.mean(xn)) if xn else math.nan,
            "y_nodes": float(np.mean(yn)) if yn else math.nan, "verdict": verdict(wins, losses, p)}


def judge(d: pd.DataFrame, scale: str, c: Claim) -> list[dict]:
    """The claim's blocks at one scale: one per shared seed, then the pooled one (two or more seeds)."""
    xr, yr = _rows(d, scale, c.x), _rows(d, scale, c.y)
    base = {"scale": scale, "claim": c.text, "kind": c.kind, "x": "/".join(c.x), "y": "/".join(c.y)}
    if xr.empty or yr.empty:
        return [{**base, "seeds": "-", "n": 0, "wins": 0, "ties": 0, "losses": 0, "p_value": math.nan,
                 "mean_rel_gap": math.nan, "ci_low": math.nan, "ci_high": math.nan, "x_nodes": math.nan,
                 "y_nodes": math.nan, "verdict": NO_DATA}]
    all_seeds = sorted(set(xr["seed"]) | set(yr["seed"]))
    xs, ys = comb_table.seeds_of(xr, all_seeds), comb_table.seeds_of(yr, all_seeds)
    seeds = sorted(set(xs) & set(ys))
    blocks, per_instance = [], {}
    for s in seeds:
        a, b = xs[s], ys[s]
        names = sorted(set(a.index) & set(b.index))
        out, gaps, xn, yn = [], [], [], []
        for i in names:
            ox, oy = float(a.at[i, "objective"]), float(b.at[i, "objective"])
            out.append(outcome(ox, oy))
            gaps.append((ox - oy) / oy if math.isfinite(ox) and math.isfinite(oy) else math.nan)
            xn.append(float(a.at[i, "nodes"]))
            yn.append(float(b.at[i, "nodes"]))
            per_instance.setdefault(i, []).append((out[-1], gaps[-1], xn[-1], yn[-1]))
        blocks.append({**base, "seeds": str(s), **judge_block(out, gaps, xn, yn)})
    if len(seeds) > 1:
        out, gaps, xn, yn = [], [], [], []
        for i in sorted(per_instance):
            o = [t[0] for t in per_instance[i]]
            out.append(int(np.sign(o.count(1) - o.count(-1))))
            g = [t[1] for t in per_instance[i] if math.isfinite(t[1])]
            gaps.append(float(np.mean(g)) if g else math.nan)
            xn.append(float(np.mean([t[2] for t in per_instance[i]])))
            yn.append(float(np.mean([t[3] for t in per_instance[i]])))
        blocks.append({**base, "seeds": "pooled " + " ".join(map(str, seeds)), **judge_block(out, gaps, xn, yn)})
    return blocks


def compute(d: pd.DataFrame, family: str, claims: list[Claim] | None = None) -> list[dict]:
    claims = CLAIMS[family] if claims is None else claims
    return [b for scale in sorted(d["scale"].unique()) for c in claims for b in judge(d, scale, c)]


def _pct(v: float) -> str:
    return DASH if not math.isfinite(v) else num(100 * v, "+.2f") + " %"


def _gap(r: dict) -> str:
    if not math.isfinite(r["mean_rel_gap"]):
        return DASH
    ci = f" [{_pct(r['ci_low'])}, {_pct(r['ci_high'])}]" if math.isfinite(r["ci_low"]) else ""
    return _pct(r["mean_rel_gap"]) + ci


def _nodes(v: float) -> str:
    return DASH if not math.isfinite(v) else f"{v:.0f}"


def oracle_note(rows: list[dict], family: str, scale: str, seeds: str) -> str | None:
    """The issue's consequence, in words, when the oracle does not beat SCIP's default."""
    if family not in ORACLE_CLAIM:
        return None
    x, y = ORACLE_CLAIM[family]
    r = next((r for r in rows if r["scale"] == scale and r["seeds"] == seeds and r["x"] == "/".join(x)
              and r["y"] == "/".join(y)), None)
    if r is None or r["verdict"] == NO_DATA:
        return None
    if r["verdict"] == HOLDS:
        return ("The oracle node selector beats SCIP's default at this node budget: node selection can win the "
                "comparison with the solver; the learned ILP views' distance to the oracle is what learning leaves.")
    return ("The oracle node selector does not beat SCIP's default at this node budget (verdict: "
            f"{r['verdict']}): node selection alone cannot win the paper's comparison with the solver here.")


def seed_changes(rows: list[dict], scale: str) -> list[str]:
    """One line per claim whose verdict is not the same on every seed (two or more seeds), with each seed's
    verdict and the pooled one; empty with one seed."""
    out = []
    for claim in dict.fromkeys(r["claim"] for r in rows if r["scale"] == scale):
        mine = [r for r in rows if r["scale"] == scale and r["claim"] == claim]
        per_seed = [r for r in mine if r["seeds"] not in ("-",) and not r["seeds"].startswith("pooled")]
        pooled = [r for r in mine if r["seeds"].startswith("pooled")]
        if len(per_seed) > 1 and len({r["verdict"] for r in per_seed}) > 1:
            each = ", ".join(f"seed {r['seeds']} {r['verdict']}" for r in per_seed)
            out.append(f"- {claim}: {each}; pooled {pooled[0]['verdict'] if pooled else NO_DATA}")
    return out


def markdown(rows: list[dict], family: str) -> str:
    title = {"mvc": "minimum vertex cover (Figure 5)", "path_planning": "risk-aware path planning (Section 6.3)"}[family]
    lines = [f"# The paper's claims on {title}, judged", "",
             "Per test instance, X against Y: wins / ties / losses (lower objective wins; a solution beats none). "
             f"p: the two-sided sign test (scipy.stats.binomtest, ties dropped). Verdict: holds if p < {ALPHA} and X "
             f"wins more, refuted if p < {ALPHA} and X loses more, else not shown; no data if a row is missing. "
             "Gap: mean (obj X - obj Y) / obj Y where both are feasible, negative = X better, [95% bootstrap CI]. "
             "Nodes: mean B&B nodes per instance of X / Y. Rules in scripts/comb_claims.py.", ""]
    for scale in sorted({r["scale"] for r in rows}):
        blocks = sorted({r["seeds"] for r in rows if r["scale"] == scale and r["seeds"] != "-"},
                        key=lambda s: (s.startswith("pooled"), s))
        for seeds in blocks or ["-"]:
            lines += [f"## {scale}, seed{'s' if seeds.startswith('pooled') else ''} {seeds}", "",
                      "| claim | kind | W / T / L | p | verdict | gap [95% CI] | nodes X / Y |", "|---|---|---|---|---|---|---|"]
            shown = set()
            for r in rows:
                if r["scale"] != scale or (r["seeds"] != seeds and r["seeds"] != "-"):
                    continue
                if r["seeds"] == "-" and r["claim"] in shown:
                    continue
                shown.add(r["claim"])
                if r["verdict"] == NO_DATA:
                    lines.append(f"| {r['claim']} | {r['kind']} | {DASH} | {DASH} | {NO_DATA} | {DASH} | {DASH} |")
                    continue
                lines.append(f"| {r['claim']} | {r['kind']} | {r['wins']} / {r['ties']} / {r['losses']} | "
                             f"{r['p_value']:.3g} | {r['verdict']} | {_gap(r)} | {_nodes(r['x_nodes'])} / {_nodes(r['y_nodes'])} |")
            note = oracle_note(rows, family, scale, seeds)
            lines += ["", note, ""] if note else [""]
        if len(blocks) > 1:
            changes = seed_changes(rows, scale)
            lines += [f"## {scale}: verdicts that change with the training seed", "",
                      *(changes or ["None: every claim has the same verdict on every seed."]), ""]
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="comb_claims", description=__doc__.splitlines()[0])
    p.add_argument("--family", choices=sorted(CLAIMS), default="mvc")
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument("--out", type=Path, default=Path("results/tables"))
    p.add_argument("--whole-scales", action="store_true",
                   help="the reported figure: a scale only when every method's run there is complete, a "
                        "training seed only when every learned method's is; runs in progress left out")
    a = p.parse_args(argv)
    d = comb_table.reported(a.results, a.family) if a.whole_scales else comb_table.load(a.results, a.family)
    rows = compute(d, a.family)
    write_all(a.out, {f"{OUTNAME[a.family]}.md": markdown(rows, a.family),
                      f"{OUTNAME[a.family]}.csv": tidy_csv(rows, CSV_COLUMNS)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
