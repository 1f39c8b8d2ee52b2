"""scripts/comb_claims.py: wins/ties/losses, the sign test and the verdicts, checked by hand."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import sys
from pathlib import Path

import pandas as pd
import pytest

from test_cli import ok, run_many
from test_mvc_run import TINY_MVC

ROOT = Path(__file__).resolve().parent.parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # a dataclass looks its module up there
    spec.loader.exec_module(mod)
    return mod


cc = _load("comb_claims")


def frame(rows: list[tuple]) -> pd.DataFrame:
    """Test rows as comb_table.load returns them: (run, method, seed, instance, objective[, nodes])."""
    out = [{"scale": "s", "run": r[0], "method": r[1], "seed": r[2], "instance": r[3], "objective": r[4],
            "nodes": r[5] if len(r) > 5 else 100, "gap": math.nan} for r in rows]
    return pd.DataFrame(out)


FINAL_VS_SCIP = cc.Claim("CoPiEr Final beats SCIP", ("copier", "final"), ("scip", "scip"))


def test_ten_wins_a_tie_and_a_loss_hold_with_the_binomial_p_by_hand():
    final = [100.0] * 12
    scip = [101.0] * 10 + [100.0, 99.0]  # X lower on 10 graphs, equal on 1, higher on 1
    d = frame([("copier", "final", 0, f"g{i}", final[i]) for i in range(12)]
              + [("scip", "scip", 0, f"g{i}", scip[i]) for i in range(12)])
    (r,) = cc.compute(d, "mvc", [FINAL_VS_SCIP])
    assert (r["wins"], r["ties"], r["losses"], r["n"]) == (10, 1, 1, 12)
    # two-sided sign test, ties dropped: n = 11, P(K <= 1) + P(K >= 10) = 2 (C(11,0) + C(11,1)) / 2^11
    assert r["p_value"] == pytest.approx(2 * (1 + 11) / 2**11)
    assert r["verdict"] == "holds" and r["seeds"] == "0"
    # the mean relative gap: (100 - 101) / 101 on 10 graphs, 0, (100 - 99) / 99, over 12
    assert r["mean_rel_gap"] == pytest.approx((10 * (-1 / 101) + 0 + 1 / 99) / 12)
    assert r["ci_low"] <= r["mean_rel_gap"] <= r["ci_high"]


def test_the_mirror_is_refuted_and_a_close_call_is_not_shown():
    d = frame([("copier", "final", 0, f"g{i}", 101.0) for i in range(11)]
              + [("scip", "scip", 0, f"g{i}", 100.0) for i in range(11)])
    (r,) = cc.compute(d, "mvc", [FINAL_VS_SCIP])
    assert (r["wins"], r["ties"], r["losses"]) == (0, 0, 11)
    assert r["p_value"] == pytest.approx(2 / 2**11) and r["verdict"] == "refuted"
    # 5 wins, 3 losses: 2 * sum_{k<=3} C(8,k) / 2^8 = 2 * (1 + 8 + 28 + 56) / 256 = 0.7265625
    d = frame([("copier", "final", 0, f"g{i}", 100.0) for i in range(8)]
              + [("scip", "scip", 0, f"g{i}", 101.0 if i < 5 else 99.0) for i in range(8)])
    (r,) = cc.compute(d, "mvc", [FINAL_VS_SCIP])
    assert (r["wins"], r["losses"]) == (5, 3)
    assert r["p_value"] == pytest.approx(2 * (1 + 8 + 28 + 56) / 256) and r["verdict"] == "not shown"


def test_a_solution_beats_none_and_neither_is_a_tie_and_a_missing_row_is_no_data():
    nan = float("nan")
    d = frame([("copier", "final", 0, "a", 10.0), ("copier", "final", 0, "b", nan), ("copier", "final", 0, "c", nan),
               ("scip", "scip", 0, "a", nan), ("scip", "scip", 0, "b", 10.0), ("scip", "scip", 0, "c", nan)])
    (r,) = cc.compute(d, "mvc", [FINAL_VS_SCIP])
    assert (r["wins"], r["ties"], r["losses"]) == (1, 1, 1)
    assert math.isnan(r["mean_rel_gap"])  # no instance where both are feasible
    (r,) = cc.compute(d, "mvc", [cc.Claim("x", ("copier", "final"), ("gurobi", "gurobi"))])
    assert r["verdict"] == "no data"


def test_seeds_are_blocks_and_pooled_by_instance_with_a_seedless_anchor():
    # Two seeds of Graph (RL) against greedy (one run, seed 0, seedless): per instance by hand
    #   g0: seed 0 wins, seed 1 wins -> win; g1: wins, loses -> tie; g2: loses, loses -> loss
    d = frame([("single", "graph", 0, "g0", 9.0), ("single", "graph", 0, "g1", 9.0), ("single", "graph", 0, "g2", 11.0),
               ("single", "graph", 1, "g0", 9.0), ("single", "graph", 1, "g1", 11.0), ("single", "graph", 1, "g2", 12.0),
               ("greedy", "greedy", 0, "g0", 10.0), ("greedy", "greedy", 0, "g1", 10.0), ("greedy", "greedy", 0, "g2", 10.0)])
    rows = cc.compute(d, "mvc", [cc.Claim("RL beats greedy", ("single", "graph"), ("greedy", "greedy"))])
    by = {r["seeds"]: r for r in rows}
    assert set(by) == {"0", "1", "pooled 0 1"}
    assert (by["0"]["wins"], by["0"]["ties"], by["0"]["losses"]) == (2, 0, 1)
    assert (by["1"]["wins"], by["1"]["ties"], by["1"]["losses"]) == (1, 0, 2)
    pooled = by["pooled 0 1"]
    assert (pooled["wins"], pooled["ties"], pooled["losses"], pooled["n"]) == (1, 1, 1, 3)
    # pooled gap: per instance the mean over seeds, then the mean over instances
    g = [(-0.1 - 0.1) / 2, (-0.1 + 0.1) / 2, (0.1 + 0.2) / 2]
    assert pooled["mean_rel_gap"] == pytest.approx(sum(g) / 3)


def test_a_solver_run_at_one_seed_meets_every_training_seed_in_claims_and_table():
    """SCIP trains nothing: its one run (seed 0) is held against CoPiEr Final of seeds 0 and 1. By hand:
    SCIP 10, 10; Final seed 0: 9, 11; seed 1: 9, 9 -> seed 0 1 / 0 / 1, seed 1 2 / 0 / 0, pooled g0 win,
    g1 tie. The table's SCIP cell: (10 - 9) / 9, (10 - 11) / 11, (10 - 9) / 9 twice, n = 4."""
    d = frame([("copier", "final", 0, "g0", 9.0), ("copier", "final", 0, "g1", 11.0),
               ("copier", "final", 1, "g0", 9.0), ("copier", "final", 1, "g1", 9.0),
               ("scip", "scip", 0, "g0", 10.0), ("scip", "scip", 0, "g1", 10.0)])
    by = {r["seeds"]: r for r in cc.compute(d, "mvc", [FINAL_VS_SCIP])}
    assert set(by) == {"0", "1", "pooled 0 1"}
    assert (by["0"]["wins"], by["0"]["ties"], by["0"]["losses"]) == (1, 0, 1)
    assert (by["1"]["wins"], by["1"]["ties"], by["1"]["losses"]) == (2, 0, 0)
    assert (by["pooled 0 1"]["wins"], by["pooled 0 1"]["ties"], by["pooled 0 1"]["losses"]) == (1, 1, 0)
    cell = {r["method"]: r for r in cc.comb_table.compute(d, "mvc")}["SCIP (same node budget)"]
    assert cell["n"] == 4 and cell["mean"] == pytest.approx((1 / 9 - 1 / 11 + 2 / 9) / 4)
    # a learned run is never paired across seeds: ILP (DAgger) of seed 0 only meets Final of seed 0 only
    d2 = pd.concat([d, frame([("single", "ilp", 0, "g0", 10.0), ("single", "ilp", 0, "g1", 10.0)])])
    cell = {r["method"]: r for r in cc.comb_table.compute(d2, "mvc")}["ILP (DAgger)"]
    assert cell["n"] == 2 and cell["mean"] == pytest.approx((1 / 9 - 1 / 11) / 2)


def test_a_verdict_that_changes_with_the_seed_is_listed_with_each_seeds_verdict():
    # 11 graphs; seed 0: Final lower on all 11 (p = 2 / 2^11: holds); seed 1: lower on 6, higher on 5
    # (not shown); pooled per graph: 6 graphs won on both seeds, 5 split (ties) -> 6 / 5 / 0, p = 2 / 2^6: holds
    rows = [("scip", "scip", 0, f"g{i}", 100.0) for i in range(11)]
    rows += [("copier", "final", 0, f"g{i}", 99.0) for i in range(11)]
    rows += [("copier", "final", 1, f"g{i}", 99.0 if i < 6 else 101.0) for i in range(11)]
    rows += [("scip", "scip", 1, f"g{i}", 100.0) for i in range(11)]
    same = cc.Claim("same", ("copier", "final"), ("copier", "final"))  # ties everywhere: not shown on both
    out = cc.compute(frame(rows), "mvc", [FINAL_VS_SCIP, same])
    by = {(r["claim"], r["seeds"]): r["verdict"] for r in out}
    assert by[(FINAL_VS_SCIP.text, "0")] == "holds" and by[(FINAL_VS_SCIP.text, "1")] == "not shown"
    assert by[(FINAL_VS_SCIP.text, "pooled 0 1")] == "holds"
    assert cc.seed_changes(out, "s") == [f"- {FINAL_VS_SCIP.text}: seed 0 holds, seed 1 not shown; pooled holds"]
    md = cc.markdown(out, "mvc")
    assert "## s: verdicts that change with the training seed" in md
    assert f"- {FINAL_VS_SCIP.text}: seed 0 holds, seed 1 not shown; pooled holds" in md and "- same:" not in md
    # one seed: no such section
    assert "change with the training seed" not in cc.markdown(cc.compute(frame(rows[:22]), "mvc", [FINAL_VS_SCIP]), "mvc")


def test_the_oracle_note_says_node_selection_alone_cannot_win_when_the_oracle_does_not_beat_scip():
    d = frame([("oracle", "oracle", 0, f"g{i}", 10.0) for i in range(3)]
              + [("scip", "scip", 0, f"g{i}", 10.0) for i in range(3)])
    md = cc.markdown(cc.compute(d, "mvc"), "mvc")
    assert "node selection alone cannot win the paper's comparison with the solver" in md
    d = frame([("oracle", "oracle", 0, f"g{i}", 9.0) for i in range(8)]
              + [("scip", "scip", 0, f"g{i}", 10.0) for i in range(8)])  # 8 wins: p = 2 / 256
    md = cc.markdown(cc.compute(d, "mvc"), "mvc")
    assert "node selection can win" in md and "cannot win" not in md


# ----------------------------------------------------------- a results folder of real (tiny) runs


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """greedy and scip at TINY_MVC's 3 test graphs, one instance set, checked like any run."""
    base = tmp_path_factory.mktemp("claims")
    data = base / "data"
    runs = run_many({m: (base, [*TINY_MVC, f"method={m}", f"env.data_dir={data}"]) for m in ("scip", "greedy")})
    for r in runs.values():
        ok(r)
    return base / "res"


def objectives(res: Path, method: str) -> dict[str, int]:
    """Each test graph's cover size, read from the run's solution files (not its CSV)."""
    out = {}
    for p in (res / "mvc" / "20-40" / method / "seed_0.solutions").rglob("*.json"):
        d = json.loads(p.read_text())
        out[d["graph"]] = len(set(d["cover"]))
    return out


def test_claims_on_a_folder_of_checked_runs_by_hand(results, tmp_path):
    greedy, scip = objectives(results, "greedy"), objectives(results, "scip")
    assert sorted(greedy) == sorted(scip) and len(greedy) == 3
    w = sum(greedy[g] < scip[g] for g in greedy)
    t = sum(greedy[g] == scip[g] for g in greedy)
    l_ = sum(greedy[g] > scip[g] for g in greedy)
    n = w + l_
    p = min(1.0, 2 * sum(math.comb(n, k) for k in range(min(w, l_) + 1)) / 2**n) if n else 1.0
    d = cc.comb_table.load(results, "mvc")
    (r,) = cc.compute(d, "mvc", [cc.Claim("greedy beats scip", ("greedy", "greedy"), ("scip", "scip"))])
    assert (r["wins"], r["ties"], r["losses"]) == (w, t, l_)
    assert r["p_value"] == pytest.approx(p)
    assert r["verdict"] == "not shown"  # three graphs can never give p < 0.05
    out = tmp_path / "tables"
    assert cc.main(["--family", "mvc", "--results", str(results), "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "mvc_claims.csv")))
    assert [r["claim"] for r in rows] == [c.text for c in cc.CLAIMS["mvc"]]
    assert {r["verdict"] for r in rows} == {"no data"}  # neither greedy nor scip is compared with the other
    assert "| Graph (RL) beats Greedy max-degree | anchor | — | — | no data |" in (out / "mvc_claims.md").read_text()


def test_a_damaged_run_writes_no_claims(results, tmp_path):
    import shutil

    res = tmp_path / "res"
    shutil.copytree(results, res)
    sol = sorted((res / "mvc" / "20-40" / "greedy" / "seed_0.solutions").rglob("*.json"))[0]
    d = json.loads(sol.read_text())
    d["cover"], d["objective"] = d["cover"][1:], d["objective"] - 1
    sol.write_text(json.dumps(d))
    with pytest.raises(SystemExit) as e:
        cc.main(["--family", "mvc", "--results", str(res), "--out", str(tmp_path / "tables")])
    assert e.value.code == 1
    assert not (tmp_path / "tables").exists()


def test_whole_seeds_reports_a_training_seed_only_when_every_learned_run_has_it(capsys):
    # 100-200: copier, single, retrospective at seeds 0 and 1, copier and single alone at seed 2;
    # 200-300: seed 0 only. scip (untrained, seed 0) is never dropped: it stands for every seed.
    rows = ([{"scale": "100-200", "run": r, "seed": s} for s in (0, 1) for r in ("copier", "single", "retrospective")]
            + [{"scale": "100-200", "run": r, "seed": 2} for r in ("copier", "single")]
            + [{"scale": "100-200", "run": "scip", "seed": 0}]
            + [{"scale": "200-300", "run": r, "seed": 0} for r in ("copier", "single", "retrospective", "scip")])
    d = pd.DataFrame(rows)
    kept = cc.comb_table.whole_seeds(d, "mvc")
    # by hand: every row but the two of 100-200's seed 2
    assert sorted(map(tuple, kept[["scale", "run", "seed"]].values.tolist())) == sorted(
        (r["scale"], r["run"], r["seed"]) for r in rows if not (r["scale"] == "100-200" and r["seed"] == 2))
    assert capsys.readouterr().err.strip().splitlines() == [
        "comb_table: scale 100-200 seed 2 left out: no complete run of retrospective yet"]


def test_whole_scales_leaves_out_a_scale_that_some_method_has_not_reached(capsys):
    # 200-300: every reported run but gurobi (an optional licence); 300-400: copier and scip only
    every = ["copier", "single", "retrospective", "scip", "approx", "oracle", "greedy", "greedy_pruned"]
    rows = [{"scale": "200-300", "run": r} for r in every] + [{"scale": "300-400", "run": r} for r in ("copier", "scip")]
    assert cc.comb_table.whole_scales(pd.DataFrame(rows), "mvc") == ["200-300"]
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["comb_table: scale 300-400 left out: no complete run of approx, greedy, greedy_pruned, oracle, "
                   "retrospective, single yet"]
