"""The paper's claims on the control experiment (Section 6.1), one row each, judged on the runs.

    python scripts/control_claims.py --results results/control --out results/tables [--seeds 0 .. 9] [--strict]

Writes ``control_claims.md`` (the claims table docs/control.md copies) and ``control_claims.csv`` (tidy: claim,
metric, statistic, value, ci_low, ci_high, verdict). Each claim is judged twice: on the greedy
evaluation return (ours) and on the training-episode return (the closest to garage's metric, which
the paper reports); the KL claims do not depend on the metric. Statistics and intervals are those
of ``control_stats.py`` (95% percentile bootstrap, 9999 resamples, seed 0). The rules, fixed
before the 10-seed runs were made:

- "better" (X better than Y): P(X > Y)'s interval above 1/2: confirmed; below 1/2: refuted; else
  inconclusive. "worse" is the mirror image.
- "comparable": the interval of P(X > Y) inside [1/3, 2/3] (at most a small effect either way,
  even if it excludes 1/2): confirmed; else excluding 1/2: refuted; else inconclusive.
- "about v" (a final KL): the interval of the mean over seeds inside [v/2, 2v]: confirmed; disjoint
  from it: refuted; else inconclusive.
- "best" (A + B better than every other row): P(A + B > R) for each other row R; any interval
  below 1/2: refuted; all above 1/2: confirmed; else inconclusive. The statistic shown is the
  smallest P, against the row named.

Runs are read and checked by ``control_data.py`` as for the table (a bad file: exit 2, nothing
written). The output is a pure function of the CSVs.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/ is not a package
import control_data as cd  # noqa: E402
import control_stats as st  # noqa: E402
from control_table import DASH, num, tidy_csv, write_all  # noqa: E402

PROG = "control_claims"
METRICS = ("greedy", "train")  # ours, and the closest to the paper's
CSV_COLUMNS = ["claim", "metric", "statistic", "value", "ci_low", "ci_high", "verdict"]
CONFIRMED, REFUTED, INCONCLUSIVE = "confirmed", "refuted", "inconclusive"
ROW = {label: (method, view) for label, method, view in cd.ROWS}


@dataclass(frozen=True)
class Claim:
    text: str
    paper: str  # what the paper shows, in its numbers
    kind: str  # better, worse, comparable, about, best
    env: str
    x: str = ""  # row label (better/worse/comparable/best)
    y: str = ""  # row label compared with
    value: float = float("nan")  # about: the paper's value


CLAIMS = [
    Claim("Acrobot, view A: CoPiEr better than PG", "−86.44 vs −169.57", "better", "acrobot", "A (CoPiEr)", "A (PG)"),
    Claim("Acrobot, view B: CoPiEr better than PG", "−88.48 vs −257.16", "better", "acrobot", "B (CoPiEr)", "B (PG)"),
    Claim("Swimmer, view A: CoPiEr comparable to PG", "106.35 vs 109.09", "comparable", "swimmer", "A (CoPiEr)", "A (PG)"),
    Claim("Swimmer, view B: CoPiEr comparable to PG", "104.16 vs 103.48", "comparable", "swimmer", "B (CoPiEr)", "B (PG)"),
    Claim("Hopper, view A: CoPiEr worse than PG", "217.83 vs 278.66", "worse", "hopper", "A (CoPiEr)", "A (PG)"),
    Claim("Hopper, view B: CoPiEr better than PG", "168.88 vs 89.34", "better", "hopper", "B (CoPiEr)", "B (PG)"),
    Claim("Hopper: view A easier than B for PG", "278.66 vs 89.34 (about 190 apart)", "better", "hopper", "A (PG)", "B (PG)"),
    Claim("Hopper: final KL about 2", "about 2", "about", "hopper", value=2.0),
    Claim("Swimmer: final KL about 0.23", "0.23", "about", "swimmer", value=0.23),
    Claim("Acrobot: final KL about 0.008", "0.008", "about", "acrobot", value=0.008),
    Claim("Acrobot: A + B the best policy", "−86.42 (best: −86.44)", "best", "acrobot", "A + B"),
    Claim("Swimmer: A + B the best policy", "108.71 (best)", "best", "swimmer", "A + B"),
    Claim("Hopper: A + B the best policy", "346.53 (best)", "best", "hopper", "A + B"),
]


def values(res: cd.Results, env: str, label: str, metric: str) -> list[float]:
    method, view = ROW[label]
    return cd.finals(res.cells[(env, method)], view, cd.METRICS[metric][0])


def verdict(kind: str, lo: float, hi: float, ref: tuple[float, float] = (0.5, 0.5)) -> str:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return INCONCLUSIVE
    a, b = ref
    if kind == "better":
        return CONFIRMED if lo > 0.5 else REFUTED if hi < 0.5 else INCONCLUSIVE
    if kind == "worse":
        return CONFIRMED if hi < 0.5 else REFUTED if lo > 0.5 else INCONCLUSIVE
    if kind == "comparable":
        return CONFIRMED if 1 / 3 <= lo and hi <= 2 / 3 else REFUTED if lo > 0.5 or hi < 0.5 else INCONCLUSIVE
    if kind == "about":
        return CONFIRMED if a <= lo and hi <= b else REFUTED if hi < a or lo > b else INCONCLUSIVE
    raise ValueError(kind)


def judge(res: cd.Results, c: Claim, metric: str) -> dict:
    """One claim on one metric: the statistic, its value and interval, and the verdict."""
    if c.kind == "about":
        m, lo, hi = st.mean_ci(cd.final_kl(res.cells[(c.env, "copier")]))
        return {"statistic": "mean final KL", "value": m, "ci_low": lo, "ci_high": hi,
                "verdict": verdict("about", lo, hi, (c.value / 2, 2 * c.value))}
    if c.kind == "best":
        x = values(res, c.env, c.x, metric)
        worst = None
        judged = []
        for label, _, _ in cd.ROWS:
            if label == c.x:
                continue
            p, lo, hi = st.poi_ci(x, values(res, c.env, label, metric))
            judged.append(verdict("better", lo, hi))
            if worst is None or p < worst[1]:
                worst = (label, p, lo, hi)
        v = REFUTED if REFUTED in judged else CONFIRMED if all(j == CONFIRMED for j in judged) else INCONCLUSIVE
        label, p, lo, hi = worst
        return {"statistic": f"min P(A + B > R): R = {label}", "value": p, "ci_low": lo, "ci_high": hi, "verdict": v}
    p, lo, hi = st.poi_ci(values(res, c.env, c.x, metric), values(res, c.env, c.y, metric))
    return {"statistic": f"P({c.x} > {c.y})", "value": p, "ci_low": lo, "ci_high": hi, "verdict": verdict(c.kind, lo, hi)}


def compute(res: cd.Results) -> list[dict]:
    return [{"claim": c.text, "metric": "kl" if c.kind == "about" else m, "paper": c.paper, **judge(res, c, m)}
            for c in CLAIMS for m in (METRICS[:1] if c.kind == "about" else METRICS)]


def stat_md(r: dict) -> str:
    if not math.isfinite(r["value"]):
        return DASH
    spec = ".3g" if r["metric"] == "kl" else ".2f"
    body = num(r["value"], spec)
    if math.isfinite(r["ci_low"]):
        body += f" [{num(r['ci_low'], spec)}, {num(r['ci_high'], spec)}]"
    return f"{r['statistic']} = {body}"


def markdown(rows: list[dict], seeds: list[int]) -> str:
    by = {(r["claim"], r["metric"]): r for r in rows}
    lines = [
        "| claim | paper | ours, greedy evaluation | verdict | ours, training episodes (garage's metric) | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for c in CLAIMS:
        if c.kind == "about":
            r = by[(c.text, "kl")]
            lines.append(f"| {c.text} | {c.paper} | {stat_md(r)} | {r['verdict']} | (the same) | {r['verdict']} |")
            continue
        g, t = by[(c.text, "greedy")], by[(c.text, "train")]
        lines.append(f"| {c.text} | {c.paper} | {stat_md(g)} | {g['verdict']} | {stat_md(t)} | {t['verdict']} |")
    head = [
        "# The paper's control claims, judged",
        "",
        f"Seeds {' '.join(map(str, seeds))}. P(X > Y) [95% CI]: the probability that a run of X ends above a "
        "run of Y (ties 1/2), with rliable's stratified bootstrap interval; KL: mean over seeds [95% CI]. "
        "Rules in scripts/control_claims.py.",
        "",
    ]
    return "\n".join(head + lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = cd.parse_args(argv, PROG, __doc__.splitlines()[0], "results/tables", "control_claims.md/.csv")
    res, code = cd.load_reported(PROG, args)
    seeds = res.seeds
    if code:
        return code
    rows = compute(res)
    write_all(args.out, {"control_claims.md": markdown(rows, seeds), "control_claims.csv": tidy_csv(rows, CSV_COLUMNS)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
