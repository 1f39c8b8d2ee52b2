"""The held-out sweeps that chose the control experiment's settings, and the choice each rule makes.

    python scripts/sweep_table.py --results results/sweeps --out results/tables [--seeds 100 101 102]

Reads the runs of ``experiment=sweep_swimmer`` (``<results>/swimmer/<setting>/swimmer/odd_even/single``)
and ``experiment=sweep_lam`` (``<results>/lam/lam<lam>/<env>/<views>/copier``, and the reference
``<results>/lam/single/<env>/<views>/single``; Swimmer's is the chosen row of its learner sweep),
each checked by ``control_data.read_run``, and
writes ``sweep.md`` (the sweep tables docs/control.md copies) and ``sweep.csv`` (tidy: sweep, env, setting,
method, view, mean, std, n, kl, score, chosen). The rules (configs/experiment/sweep_*.yaml):

- Swimmer's learner: the (gamma, n_steps x n_envs) of the single-view PG baseline whose final
  greedy evaluation return, averaged over the seeds and views A and B (the score), is highest;
- lam, per env: the lam of CoPiEr with the highest score (ties: the smaller lam).

The seeds (100-102) are disjoint from the reported ones (0-9). Every expected run must be complete:
a missing or bad run is one line on stderr and exit 2, nothing written.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/ is not a package
import control_data as cd  # noqa: E402
from control_table import num, tidy_csv, write_all  # noqa: E402

PROG = "sweep_table"
SEEDS = [100, 101, 102]
CSV_COLUMNS = ["sweep", "env", "setting", "method", "view", "mean", "std", "n", "kl", "score", "chosen"]
SPLIT = {env: views for env, _, views in cd.ENVS}
TITLE = {env: title for env, title, _ in cd.ENVS}
REFERENCE = "single-view PG (reference)"


def runs(folder: Path, method: str, seeds: list[int]) -> tuple[list, list[str]]:
    """(seed, frame, config) of each run in ``folder``; and one problem line per missing or bad run."""
    out, problems = [], []
    for s in seeds:
        p = folder / f"seed_{s}.csv"
        if not p.exists():
            problems.append(f"missing: {p}")
            continue
        try:
            out.append((s, cd.read_run(p, method), yaml.safe_load(p.with_suffix(".yaml").read_text(encoding="utf-8"))))
        except (cd.DataError, OSError) as e:
            problems.append(str(e))
    return out, problems


def setting_rows(sweep: str, env: str, setting: str, method: str, found: list) -> list[dict]:
    """One row per view: the final greedy return over seeds, the final KL, and the setting's score."""
    rows = []
    for view in ("A", "B"):
        finals, kls = [], []
        for _, d, _ in found:
            last = d[(d["view"] == view) & (d["iteration"] == d["iteration"].max())].iloc[0]
            finals.append(float(last["return_mean"]))
            kls.append(float(last["kl"]))
        x = np.asarray(finals)
        rows.append({"sweep": sweep, "env": env, "setting": setting, "method": method, "view": view,
                     "mean": float(x.mean()), "std": float(x.std(ddof=1)) if len(x) > 1 else math.nan,
                     "n": len(x), "kl": float(np.mean(kls)) if method == "copier" else math.nan})
    score = float(np.mean([r["mean"] for r in rows]))  # = the mean over seeds and views
    for r in rows:
        r["score"] = score
    return rows


def choose(rows: list[dict], key) -> None:
    """Mark the rows of the best-scoring setting (ties: the first in ``key`` order) chosen."""
    settings = sorted({r["setting"] for r in rows}, key=key)
    best = max(settings, key=lambda s: (next(r["score"] for r in rows if r["setting"] == s), -settings.index(s)))
    for r in rows:
        r["chosen"] = r["setting"] == best


def collect(root: Path, seeds: list[int]) -> tuple[list[dict], list[str]]:
    rows, problems = [], []
    swim = []
    for folder in sorted((root / "swimmer").glob("*/swimmer/odd_even/single")):
        found, bad = runs(folder, "single", seeds)
        problems += bad
        if found:
            ln = found[0][2]["env"]["learner"]
            setting = f"gamma={ln['gamma']}, {ln['n_steps']} x {ln['n_envs']}"
            swim += setting_rows("swimmer_learner", "swimmer", setting, "single", found)
    if not swim:
        problems.append(f"missing: no runs of experiment=sweep_swimmer under {root / 'swimmer'}")
    else:
        choose(swim, key=str)
    rows += swim
    for env, views in SPLIT.items():
        lam_rows = []
        for folder in sorted((root / "lam").glob(f"lam*/{env}/{views}/copier")):
            found, bad = runs(folder, "copier", seeds)
            problems += bad
            if found:
                lam_rows += setting_rows("lam", env, f"lam={found[0][2]['lam']}", "copier", found)
        if not lam_rows:
            problems.append(f"missing: no runs of experiment=sweep_lam for {env} under {root / 'lam'}")
            continue
        choose(lam_rows, key=lambda s: float(s.split("=")[1]))
        rows += lam_rows
        if env == "swimmer":  # its reference is the chosen row of the learner sweep: the same runs
            ref = [{**r, "sweep": "lam", "setting": REFERENCE} for r in swim if r.get("chosen")]
        else:
            found, bad = runs(root / "lam" / "single" / env / views / "single", "single", seeds)
            problems += bad
            ref = setting_rows("lam", env, REFERENCE, "single", found) if found else []
        for r in ref:
            r["chosen"] = False
        rows += ref
    return rows, problems


def markdown(rows: list[dict], seeds: list[int]) -> str:
    def ret(r):
        return f"{num(r['mean'], '.1f')} ± {num(r['std'], '.1f')}"

    def pairs(sel):
        out = {}
        for r in sel:
            out.setdefault(r["setting"], {})[r["view"]] = r
        return out

    seed_list = " ".join(map(str, seeds))
    lines = [
        "# Held-out sweeps (scripts/sweep_table.py)",
        "",
        f"Seeds {seed_list}, disjoint from the reported seeds 0-9; 512k env steps per compared policy, as "
        "experiment=control_table. Cells: final greedy evaluation return, mean ± std over seeds; score: "
        "the mean over seeds and views A and B, which each rule maximises (**chosen**).",
        "",
        "## Swimmer's learner (single-view PG, every method uses it)",
        "",
        "| setting | A | B | score | |",
        "|---|---|---|---|---|",
    ]
    for setting, v in pairs([r for r in rows if r["sweep"] == "swimmer_learner"]).items():
        mark = "**chosen**" if v["A"]["chosen"] else ""
        lines.append(f"| {setting} | {ret(v['A'])} | {ret(v['B'])} | {num(v['A']['score'], '.1f')} | {mark} |")
    lines += ["", "## λ per env (CoPiEr; the single-view PG reference has no λ)", "",
              "| env | setting | A | B | score | final KL (mean of A, B) | |", "|---|---|---|---|---|---|---|"]
    for env in SPLIT:
        for setting, v in pairs([r for r in rows if r["sweep"] == "lam" and r["env"] == env]).items():
            kl = (v["A"]["kl"] + v["B"]["kl"]) / 2
            mark = "**chosen**" if v["A"]["chosen"] else ""
            kl_s = "" if math.isnan(kl) else num(kl, ".3g")
            lines.append(f"| {TITLE[env]} | {setting} | {ret(v['A'])} | {ret(v['B'])} | {num(v['A']['score'], '.1f')} | {kl_s} | {mark} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("results/sweeps"))
    ap.add_argument("--out", type=Path, default=Path("results/tables"))
    ap.add_argument("--seeds", type=int, nargs="+", default=SEEDS)
    args = ap.parse_args(argv)
    seeds = sorted(set(args.seeds))
    rows, problems = collect(args.results, seeds)
    for line in problems:
        print(f"{PROG}: error: {line}", file=sys.stderr)
    if problems:
        return 2
    write_all(args.out, {"sweep.md": markdown(rows, seeds), "sweep.csv": tidy_csv(rows, CSV_COLUMNS)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
