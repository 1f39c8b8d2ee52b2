"""The held-out MVC settings sweep (experiment=sweep_mvc): its runs never see a test graph, its rule
picks what a hand computation picks, and it runs the reported figure's settings but the swept key."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from copier_run.cli import CONFIGS
from test_cli import ok, run_cli
from test_mvc_run import TINY_MVC, edges_of

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
import comb_sweep  # noqa: E402
import comb_table  # noqa: E402

#: TINY_MVC scored on its 2 validation graphs instead of its 3 test graphs
ON_VALIDATION = [*[a for a in TINY_MVC if not a.startswith("env.sizes")],
                 "env.sizes={labelled: 2, unlabelled: 2, validation: 2, test: 3}", "env.eval_split=validation"]


def preset(name: str, *extra: str):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(CONFIGS, version_base="1.3"):
        return compose("config", overrides=[f"experiment={name}", *extra], return_hydra_config=True)


@pytest.fixture(scope="module")
def validation_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("sweep")
    r = ok(run_cli(cwd, *ON_VALIDATION, f"env.data_dir={cwd / 'data'}"))
    return r, r.res / "mvc" / "20-40" / "copier" / "seed_0", cwd / "data" / "20-40" / "instances_0"


def test_a_run_scored_on_validation_never_labels_or_solves_a_test_graph(validation_run):
    r, stem, data = validation_run
    tests = sorted((data / "test").glob("*.edgelist"))
    assert len(tests) == 3  # the set is generated whole (its files are cheap) ...
    assert not list((data / "test").glob("*.label.json"))  # ... but no test graph is labelled
    sols = sorted(stem.with_suffix(".solutions").rglob("*.json"))
    assert sols and not [p for p in sols if p.stem.startswith("test_")]
    rows = pd.read_csv(stem.with_suffix(".csv"))
    assert set(rows["split"]) == {"labelled", "unlabelled", "validation"}
    final = rows[rows["split"] == "validation"]
    assert sorted(final["graph"].unique()) == ["val_000", "val_001"]
    assert sorted(final["method"]) == ["final", "final", "graph", "graph", "ilp", "ilp"]
    for g, by in final.groupby("graph"):
        label = json.loads((data / "validation" / f"{g}.label.json").read_text())["objective"]
        edges = edges_of(data / "validation" / f"{g}.edgelist")
        for method in ("graph", "ilp"):
            sol = json.loads((stem.with_suffix(".solutions") / "round_2" / method / f"{g}.json").read_text())
            cover = set(sol["cover"])
            assert all(u in cover or v in cover for u, v in edges), f"{g} {method}: an edge is uncovered"
            row = by[by["method"] == method].iloc[0]
            assert row["objective"] == len(cover)
            assert row["gap"] == pytest.approx((len(cover) - label) / label)
        objs = dict(zip(by["method"], by["objective"]))
        assert objs["final"] == min(objs["graph"], objs["ilp"])


def test_the_rerun_holds_the_validation_records_and_the_tables_keep_the_splits_apart(validation_run, tmp_path):
    r, stem, data = validation_run
    again = ok(run_cli(r.cwd, *[a for a in ON_VALIDATION if a != "quiet=true"], f"env.data_dir={data.parent.parent}"))
    assert "complete:" in again.stdout  # verify.check rebuilt the validation rows and found the CSV equal
    table = subprocess.run([sys.executable, str(ROOT / "scripts" / "comb_table.py"), "--family", "mvc",
                            "--results", str(r.res), "--out", str(tmp_path / "t")],
                           capture_output=True, text=True, cwd=r.cwd)
    assert table.returncode == 1 and "solved the validation instances, not the test ones" in table.stderr
    assert not (tmp_path / "t").exists()
    d = comb_table.load(r.res, "mvc", split="validation")
    assert set(d["instance"]) == {"val_000", "val_001"}


def _frame(gaps: dict[str, list[float]]) -> pd.DataFrame:
    rows = [{"scale": "100-200", "run": "copier", "method": m, "instance": f"val_{i:03d}", "gap": g}
            for m, gs in gaps.items() for i, g in enumerate(gs)]
    return pd.DataFrame(rows)


def test_the_rule_takes_the_smallest_final_gap_and_the_smaller_demo_c_on_a_tie():
    # demo_c 1: Final gaps 0.02 and 0.00, mean 0.01; demo_c 5: 0.00 and 0.01, mean 0.005 -> 5, even
    # though demo_c 1's graph view alone is better (the rule reads CoPiEr Final only)
    frames = {1.0: _frame({"final": [0.02, 0.0], "graph": [0.0, 0.0], "ilp": [0.02, 0.0]}),
              5.0: _frame({"final": [0.0, 0.01], "graph": [0.03, 0.01], "ilp": [0.0, 0.01]})}
    rows = comb_sweep.compute(frames)
    chosen = {r["demo_c"] for r in rows if r["chosen"]}
    assert chosen == {5.0}
    assert [r["primal_gap_mean"] for r in rows if r["method"] == "CoPiEr Final"] == pytest.approx([0.01, 0.005])
    tie = {1.0: _frame({"final": [0.01, 0.0], "graph": [0.0, 0.0], "ilp": [0.0, 0.0]}),
           5.0: _frame({"final": [0.0, 0.01], "graph": [0.0, 0.0], "ilp": [0.0, 0.0]})}
    assert {r["demo_c"] for r in comb_sweep.compute(tie) if r["chosen"]} == {1.0}


def test_the_sweep_runs_the_figures_settings_but_the_swept_key_on_validation():
    sweep, figure = preset("sweep_mvc"), preset("mvc_figure5", "env=mvc")
    assert dict(sweep.hydra.sweeper.params) == {"method": "copier", "graph_learner.demo_c": "1.0,5.0"}
    assert sweep.hydra.mode.name == "MULTIRUN"
    assert sweep.env.eval_split.value == "validation" and figure.env.eval_split is None
    assert sweep.seed == figure.seed
    for key in ("env", "graph_learner", "ilp_learner"):
        a, b = dict(sweep[key]), dict(figure[key])
        a.pop("eval_split", None), b.pop("eval_split", None)
        assert a == b, key
    assert figure.env.data_dir == sweep.env.data_dir == "results/mvc"  # the same graphs and labels


def test_the_shipped_demo_c_is_the_committed_sweeps_choice():
    folder = ROOT / "results" / "sweeps" / "mvc"
    if not folder.exists():
        pytest.skip("the sweep's records are not committed yet (make sweep-mvc)")
    # the rule, written out again here over the committed CSVs: CoPiEr Final's mean validation gap
    scores = {}
    for csv in sorted(folder.glob("demo_c*/mvc/100-200/copier/seed_0.csv")):
        d = pd.read_csv(csv)
        assert "test" not in set(d["split"])
        final = d[(d["split"] == "validation") & (d["method"] == "final")]
        assert len(final) == 30
        scores[float(csv.parts[-5].removeprefix("demo_c"))] = final["gap"].mean()
    assert len(scores) == 2
    best = min(scores, key=lambda c: (scores[c], c))
    shipped = yaml.safe_load((ROOT / "configs" / "graph_learner" / "s2v.yaml").read_text())["demo_c"]
    assert shipped == best, scores


@pytest.mark.parametrize("sweep", ["mvc", "ilp", "path"])
def test_a_combinatorial_sweeps_table_regenerates_and_its_docs_page_copies_it(tmp_path, sweep):
    from test_committed_results import assert_docs_copy

    if not (ROOT / "results" / "sweeps" / sweep).exists():
        pytest.skip(f"the sweep's records are not committed yet (make sweep-{sweep})")
    assert comb_sweep.main(["--sweep", sweep, "--results", str(ROOT / "results" / "sweeps" / sweep),
                            "--out", str(tmp_path)]) == 0
    for name in (f"sweep_{sweep}.md", f"sweep_{sweep}.csv"):
        assert (tmp_path / name).read_bytes() == (ROOT / "results" / "tables" / name).read_bytes(), name
    assert_docs_copy((f"sweep_{sweep}.md",), f"make table-sweep-{sweep}")


# ---------------------------------------------------------------- the ILP view's sweep (experiment=sweep_ilp)

#: TINY_MVC's validation scoring at round 0 only, as experiment=sweep_ilp runs it
ROUND_0 = [*ON_VALIDATION, "env.rounds=0", "method=single", "graph_learner.bc_steps=0"]


def test_a_round_0_run_pretrains_then_scores_and_its_rerun_holds(tmp_path):
    r = ok(run_cli(tmp_path, *ROUND_0, f"env.data_dir={tmp_path / 'data'}"))
    stem = r.res / "mvc" / "20-40" / "single" / "seed_0"
    rows = pd.read_csv(stem.with_suffix(".csv"))
    # no co-training round: the labels, then the round-0 models' solves of the 2 validation graphs
    assert set(rows["split"]) == {"labelled", "validation"}
    assert set(rows.loc[rows["split"] == "validation", "round"]) == {1}
    assert sorted(p.name for p in stem.with_suffix(".models").iterdir()) == ["round_0"]
    assert sorted(p.name for p in stem.with_suffix(".solutions").iterdir()) == ["round_1"]
    unlabelled = tmp_path / "data" / "20-40" / "instances_0" / "unlabelled"
    assert not list(unlabelled.glob("*.label.json"))  # the unlabelled graphs are not used
    again = ok(run_cli(tmp_path, *[a for a in ROUND_0 if a != "quiet=true"], f"env.data_dir={tmp_path / 'data'}"))
    assert "complete:" in again.stdout


def _ilp_frame(gaps: list[float]) -> pd.DataFrame:
    return pd.DataFrame([{"scale": "100-200", "run": "single", "method": "ilp", "instance": f"val_{i:03d}", "gap": g}
                         for i, g in enumerate(gaps)])


def test_the_ilp_rule_takes_the_smallest_gap_then_fewer_passes_weights_and_beta():
    # by hand: means 0.02 (64x64x64, 2, 0.3), 0.01 (32x32, 4, 0.7), 0.01 (32x32, 2, 0.7), 0.03 (32x32, 2, 0.3)
    frames = {((64, 64, 64), 2, 0.3): _ilp_frame([0.02, 0.02]), ((32, 32), 4, 0.7): _ilp_frame([0.0, 0.02]),
              ((32, 32), 2, 0.7): _ilp_frame([0.02, 0.0]), ((32, 32), 2, 0.3): _ilp_frame([0.03, 0.03])}
    rows = comb_sweep.ilp_compute(frames, None, n_features=14)
    chosen = [(r["hidden"], r["passes"], r["beta"]) for r in rows if r["chosen"]]
    assert chosen == [("32x32", 2, 0.7)]  # tied with passes 4 at 0.01: the fewer passes
    # weights: 14 features -> 32 -> 32 -> 1 is 14*32+32 + 32*32+32 + 32+1 = 1569 against
    # 14*64+64 + 2*(64*64+64) + 64+1 = 9345 for 64x64x64: on a tie of gap and passes, the smaller net
    assert comb_sweep.n_weights((32, 32), 14) == 1569 and comb_sweep.n_weights((64, 64, 64), 14) == 9345
    tie = {((64, 64, 64), 2, 0.3): _ilp_frame([0.01]), ((32, 32), 2, 0.7): _ilp_frame([0.01])}
    assert [r["hidden"] for r in comb_sweep.ilp_compute(tie, None, 14) if r["chosen"]] == ["32x32"]
    beta_tie = {((32, 32), 2, 0.7): _ilp_frame([0.01]), ((32, 32), 2, 0.3): _ilp_frame([0.01])}
    assert [r["beta"] for r in comb_sweep.ilp_compute(beta_tie, None, 14) if r["chosen"]] == [0.3]


def test_the_ilp_sweep_runs_the_figures_settings_but_the_swept_keys_at_round_0_on_validation():
    sweep, figure = preset("sweep_ilp"), preset("mvc_figure5", "env=mvc")
    assert dict(sweep.hydra.sweeper.params) == {"ilp_learner.hidden": "[64,64,64],[32,32]",
                                                 "ilp_learner.passes": "2,4", "ilp_learner.beta": "0.3,0.7"}
    assert sweep.hydra.mode.name == "MULTIRUN"
    assert sweep.env.eval_split.value == "validation" and sweep.env.rounds == 0 and sweep.method.value == "single"
    assert sweep.seed == figure.seed
    a, b = dict(sweep.env), dict(figure.env)
    for key in ("eval_split", "rounds"):
        a.pop(key), b.pop(key)
    assert a == b
    a, b = dict(sweep.ilp_learner), dict(figure.ilp_learner)  # but the swept keys, set per job
    # keep_start acts only when a round starts from a model, never at rounds 0: the sweep keeps its records' value
    assert a.pop("keep_start") is True and sweep.env.rounds == 0
    b.pop("keep_start")
    assert a == b
    assert figure.env.data_dir == sweep.env.data_dir == "results/mvc"  # the same graphs and labels


def test_the_shipped_ranknet_settings_are_the_committed_sweeps_choice():
    folder = ROOT / "results" / "sweeps" / "ilp"
    if not folder.exists():
        pytest.skip("the sweep's records are not committed yet (make sweep-ilp)")
    # the rule, written out again here over the committed CSVs and configs: ILP (DAgger)'s mean
    # validation gap; ties: fewer passes, then fewer weights (14 features, one output), then smaller beta
    scores = {}
    for csv in sorted(folder.glob("hidden*/mvc/100-200/single/seed_0.csv")):
        d = pd.read_csv(csv)
        assert "test" not in set(d["split"]) and "unlabelled" not in set(d["split"])
        ilp = d[(d["split"] == "validation") & (d["method"] == "ilp")]
        assert len(ilp) == 30
        cfg = yaml.safe_load(csv.with_suffix(".yaml").read_text())["ilp_learner"]
        widths = [14, *cfg["hidden"], 1]
        weights = sum(a * b + b for a, b in zip(widths, widths[1:]))
        scores[(tuple(cfg["hidden"]), cfg["passes"], cfg["beta"])] = (ilp["gap"].mean(), cfg["passes"], weights, cfg["beta"])
    assert len(scores) == 8
    hidden, passes, beta = min(scores, key=scores.get)
    shipped = yaml.safe_load((ROOT / "configs" / "ilp_learner" / "ranknet.yaml").read_text())
    assert (tuple(shipped["hidden"]), shipped["passes"], shipped["beta"]) == (hidden, passes, beta), scores


# ------------------------------------------------------------ the path views' sweep (experiment=sweep_path)


def _path_frame(milp: list[float], qcqp: list[float]) -> pd.DataFrame:
    rows = [{"scale": "code_n20", "run": "single", "method": m, "instance": f"val_{i:03d}", "gap": g}
            for m, gs in (("milp", milp), ("qcqp", qcqp)) for i, g in enumerate(gs)]
    return pd.DataFrame(rows)


def test_the_path_rule_counts_infeasible_maps_first_then_the_gap_on_maps_all_solved_per_view():
    nan = float("nan")
    # MILP: (64x64x64, 2) misses map 2 (1 infeasible); the others solve all three. Over the maps every
    # setting solved (0, 1): (32x32, 2) 0.02, (32x32, 4) 0.01 -> (32x32, 4), though (64x64x64, 2)'s
    # mean there, 0.0, is the smallest: a missed map counts first.
    # QCQP: all solve every map; means 0.03, 0.02, 0.02 -> tie of (32x32, 2) and (64x64x64, 2) at
    # 2 passes, broken by the smaller network: (32x32, 2).
    frames = {((64, 64, 64), 2): _path_frame([0.0, 0.0, nan], [0.01, 0.03, 0.02]),
              ((32, 32), 2): _path_frame([0.02, 0.02, 0.5], [0.02, 0.02, 0.02]),
              ((32, 32), 4): _path_frame([0.01, 0.01, 0.5], [0.03, 0.03, 0.03])}
    rows = comb_sweep.path_compute(frames, n_features=14)
    chosen = {r["method"]: (r["hidden"], r["passes"]) for r in rows if r["chosen"]}
    assert chosen == {"MILP (DAgger), round 0": ("32x32", 4), "QCQP (DAgger), round 0": ("32x32", 2)}
    milp = {(r["hidden"], r["passes"]): r for r in rows if r["method"].startswith("MILP")}
    assert milp[("64x64x64", 2)]["infeasible"] == 1
    assert milp[("32x32", 2)]["primal_gap_mean"] == pytest.approx(0.02)  # map 2 left out of every mean


def test_the_path_sweep_runs_the_figures_settings_but_the_swept_keys_at_round_0_on_validation():
    sweep, figure = preset("sweep_path"), preset("path_figure", "env=path_planning")
    assert dict(sweep.hydra.sweeper.params) == {"milp_learner.hidden": "[64,64,64],[32,32]",
                                                 "milp_learner.passes": "2,4"}
    assert sweep.hydra.mode.name == "MULTIRUN"
    assert sweep.env.eval_split.value == "validation" and sweep.env.rounds == 0 and sweep.method.value == "single"
    a, b = dict(sweep.env), dict(figure.env)
    for key in ("eval_split", "rounds", "sizes", "data_dir"):
        a.pop(key), b.pop(key)
    assert a == b and sweep.seed == figure.seed
    # the sweep keeps the 20-map set it ran on, in its own folder, apart from the figure's 150 maps
    assert dict(sweep.env.sizes) == {"labelled": 10, "unlabelled": 20, "validation": 5, "test": 20}
    assert sum(dict(figure.env.sizes).values()) == 150 and figure.env.sizes.test == 50
    assert sweep.env.data_dir != figure.env.data_dir
    assert dict(sweep.milp_learner) == dict(figure.milp_learner)
    # the QCQP view takes the MILP view's swept keys, its other keys its own
    q, f = dict(sweep.qcqp_learner), dict(figure.qcqp_learner)
    assert (q.pop("hidden"), q.pop("passes")) == (sweep.milp_learner.hidden, sweep.milp_learner.passes)
    f.pop("hidden"), f.pop("passes")
    assert q == f


def test_the_shipped_path_view_settings_are_the_committed_sweeps_choice(tmp_path):
    folder = ROOT / "results" / "sweeps" / "path"
    if not folder.exists():
        pytest.skip("the sweep's records are not committed yet (make sweep-path)")
    table = pd.read_csv(ROOT / "results" / "tables" / "sweep_path.csv")
    for label, group in (("MILP (DAgger), round 0", "milp_learner"), ("QCQP (DAgger), round 0", "qcqp_learner")):
        best = table[(table["method"] == label) & table["chosen"]]
        assert len(best) == 1
        shipped = yaml.safe_load((ROOT / "configs" / group / "ranknet.yaml").read_text())
        assert ("x".join(map(str, shipped["hidden"])), shipped["passes"]) == (best["hidden"].iloc[0], best["passes"].iloc[0])
    assert comb_sweep.main(["--sweep", "path", "--results", str(folder), "--out", str(tmp_path)]) == 0
    for name in ("sweep_path.md", "sweep_path.csv"):  # the table is the rule applied to the committed records
        assert (tmp_path / name).read_bytes() == (ROOT / "results" / "tables" / name).read_bytes(), name


@pytest.mark.parametrize("method", ["scip", "oracle"])
def test_the_ilp_sweeps_committed_reference_rows_are_what_the_code_solves(method):
    # The reference rows beside the sweep (SCIP's default, the oracle) re-solved from the committed
    # validation graphs and labels: the first two validation graphs, objective and nodes.
    from copier_run.combinatorial.mvc_run import MVC, make_mvc_plan
    from copier_run.config import load_saved

    stem = ROOT / "results" / "sweeps" / "ilp" / "reference" / "mvc" / "100-200" / method / "seed_0"
    if not stem.with_suffix(".csv").exists():
        pytest.skip("the sweep's records are not committed yet (make sweep-ilp)")
    cfg = load_saved(stem.with_suffix(".yaml"))
    cfg.env.data_dir = str(ROOT / "results" / "mvc")  # the committed graphs and labels
    plan = make_mvc_plan(cfg)
    rows = pd.read_csv(stem.with_suffix(".csv"))
    rows = rows[rows["split"] == "validation"].set_index("graph")
    for g in MVC.instances(plan)["validation"][:2]:
        r = MVC.baseline(plan, g)
        assert (r.objective, r.nodes) == (rows.loc[g.name, "objective"], rows.loc[g.name, "nodes"]), g.name
