"""A learned method's round 0 and round-1 solves taken from a sibling run (combinatorial/reuse.py), and the
ranker's validation pairs kept with its model: each must change no record, only save solves.

The reference for "no record changed" is the same method run alone (no sibling in its results folder),
which pretrains and solves everything itself. MVC's tiny runs end every ILP solve at the root (no
ranking pairs), so the path family's, whose MILPs branch, are what exercise the ranker's pairs."""

import csv
import json
import shutil

import pytest

from test_cli import ok, run_cli
from test_mvc_run import TINY_MVC
from test_path_run import TINY_PATH

#: family -> (its shared copier run, its CLI arguments, the run folder under results_dir, each method's views)
FAMILIES = {
    "mvc": ("mvc-tiny", TINY_MVC, "mvc/20-40", {"single": {"graph", "ilp"}, "retrospective": {"ilp"}}),
    "path": ("path-tiny", TINY_PATH, "path_planning/smoke_n8",
             {"single": {"milp", "qcqp"}, "retrospective": {"milp", "qcqp"}}),
}
CASES = [(f, m) for f in FAMILIES for m in ("single", "retrospective")]


def _rows(stem):
    """The CSV's rows without the seconds (a solve's time is the one thing two runs never share)."""
    with open(stem.with_suffix(".csv"), newline="") as f:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]


def _load_plan(stem):
    from copier_run.combinatorial import path_run
    from copier_run.combinatorial.mvc_run import make_mvc_plan
    from copier_run.config import family_of, load_saved

    cfg = load_saved(stem.with_suffix(".yaml"))
    return (make_mvc_plan if family_of(cfg) == "mvc" else path_run.make_path_plan)(cfg)


@pytest.fixture(scope="module")
def reuse_runs(shared_runs, tmp_path_factory):
    """Each family's shared copier run copied, then single and retrospective beside it (they adopt its
    round 0), and each alone in its own empty results folder (beside each other, retrospective would
    adopt single's)."""
    base = tmp_path_factory.mktemp("reuse")
    for family, (shared, args, _, _) in FAMILIES.items():
        r = shared_runs.get(shared)
        shutil.copytree(r.res, base / family / "beside")
        for method in ("single", "retrospective"):
            for res in (base / family / "beside", base / family / f"alone-{method}"):
                ok(run_cli(base, *args, f"env.data_dir={r.cwd / 'data'}", f"method={method}", res=res))
    return base


def _stem(base, family, where, method):
    return base / family / where / FAMILIES[family][2] / method / "seed_0"


@pytest.mark.parametrize("family,method", CASES)
def test_a_run_beside_a_sibling_adopts_its_round_0_and_makes_the_same_records_as_alone(reuse_runs, family, method):
    beside, alone = (_stem(reuse_runs, family, w, method) for w in ("beside", f"alone-{method}"))
    views = FAMILIES[family][3][method]
    meta = json.loads(beside.with_suffix(".json").read_text())
    # the tiny runs' one round has 2 unlabelled instances: each of the method's views' solves of them is copied
    assert meta["round_0_from"]["method"] == "copier", meta
    assert meta["round_0_from"]["round_1_solutions"] == 2 * len(views), meta
    assert "round_0_from" not in json.loads(alone.with_suffix(".json").read_text())
    assert {p.name for p in (beside.with_suffix(".models") / "round_0").glob("*.pt")} <= \
        {f"{v}.pt" for v in views} | {f"{v}.pairs.pt" for v in views}
    assert _rows(beside) == _rows(alone)
    copier = _stem(reuse_runs, family, "beside", "copier")
    for v in views:  # round 1's solutions are the sibling's files (their rows carry its seconds)
        for p in (copier.with_suffix(".solutions") / "round_1" / v).glob("*.json"):
            assert (beside.with_suffix(".solutions") / "round_1" / v / p.name).read_bytes() == p.read_bytes()


def test_a_sibling_with_another_config_or_no_round_0_is_not_adopted(reuse_runs):
    from copier_run.combinatorial import reuse

    stem = _stem(reuse_runs, "mvc", "beside", "single")

    def sibling(**changes):
        p = _load_plan(stem)
        for key, value in changes.items():
            section, name = key.split("__")
            p.cfg[section][name] = value
        return reuse.sibling(p, [p.problem.view(p, n) for n in ("graph", "ilp")])

    copier = _stem(reuse_runs, "mvc", "beside", "copier")
    assert sibling() == copier
    assert sibling(graph_learner__bc_steps=6) is None  # round 0 would differ
    assert sibling(env__node_budget=21) is None
    round_0 = copier.with_suffix(".models") / "round_0"
    # retrospective's round 0 is complete, but single trains a view (graph) it lacks: copier's or none
    for gone in ("COMPLETE", "ilp.pairs.pt"):  # a round 0 still being made; one without DAgger's pairs
        (round_0 / gone).rename(round_0 / "gone")
        try:
            assert sibling() is None, gone
        finally:
            (round_0 / "gone").rename(round_0 / gone)


def test_a_run_whose_sibling_lost_its_pairs_reads_the_siblings_dagger_solves_and_makes_the_same_records(
        reuse_runs, shared_runs, tmp_path):
    """After a clone the pairs files are gone (not committed): no sibling is adopted, but its kept round-0
    DAgger solves are copied into this run's store and read there, not solved again (a solve made here
    would be written afresh, with this launch's time), and the records are those of the run alone."""
    shared, args, folder, _ = FAMILIES["path"]
    r = shared_runs.get(shared)
    shutil.copytree(r.res, tmp_path / "res")
    copier = tmp_path / "res" / folder / "copier" / "seed_0"
    for p in copier.with_suffix(".models").glob("round_0/*.pairs.pt"):
        p.unlink()
    theirs = {p.relative_to(copier.with_suffix(".dagger")): p.stat().st_mtime_ns
              for p in copier.with_suffix(".dagger").glob("*/*.npz")
              if p.name.startswith(("labelled_", "val_"))}
    assert theirs  # the complete copier run kept its store, round 0's solves in it
    rankers = {p.relative_to(copier.with_suffix(".dagger")): p.stat().st_mtime_ns
               for p in copier.with_suffix(".dagger").glob("*/fits/*.pt")}
    assert rankers  # and the rankers DAgger trained, round 0's among them
    ok(run_cli(tmp_path, *args, f"env.data_dir={r.cwd / 'data'}", "method=single", res=tmp_path / "res"))
    single = tmp_path / "res" / folder / "single" / "seed_0"
    assert "round_0_from" not in json.loads(single.with_suffix(".json").read_text())
    for rel, mtime in theirs.items():
        mine = single.with_suffix(".dagger") / rel
        assert mine.read_bytes() == (copier.with_suffix(".dagger") / rel).read_bytes(), rel
        assert mine.stat().st_mtime_ns == mtime, rel  # borrowed and read, never made again here
    for rel, mtime in rankers.items():  # every ranker borrowed, with the sibling's bytes and times
        mine = single.with_suffix(".dagger") / rel
        assert mine.read_bytes() == (copier.with_suffix(".dagger") / rel).read_bytes(), rel
        assert mine.stat().st_mtime_ns == mtime, rel
    assert _rows(single) == _rows(_stem(reuse_runs, "path", "alone-single", "single"))


@pytest.fixture(scope="module")
def three_validation_maps(tmp_path_factory):
    """A tiny path single run with three validation maps. Whether the oracle's search of a map branches,
    and so gives ranking pairs, turns on the last bits of its LPs: TINY_PATH's one validation map gave
    pairs on x86_64-AuthenticAMD-avx512 (this test passed there) and gives none on avx2 (measured
    2026-12-22; of three maps, avx2's MILP oracle gave 21 pairs on the second, none on the first)."""
    base = tmp_path_factory.mktemp("val3")
    args = [a if not a.startswith("env.sizes=") else "env.sizes={labelled: 2, unlabelled: 2, validation: 3, test: 2}"
            for a in TINY_PATH]
    ok(run_cli(base, *args, f"env.data_dir={base / 'data'}", "method=single", res=base / "res"))
    return base / "res" / FAMILIES["path"][2] / "single" / "seed_0"


@pytest.mark.parametrize("order", ["validation first", "model first"])
def test_a_loaded_ranker_reuses_its_runs_validation_pairs_instead_of_solving_them_again(three_validation_maps, monkeypatch,
                                                                                        order):
    from copier_run.combinatorial import experiment, nodesel

    stem = three_validation_maps
    plan = _load_plan(stem)
    sets = plan.problem.instances(plan)
    val = [(inst, r.solution) for inst, r in plan.problem.labels(plan, "validation", sets["validation"])]
    labelled = plan.problem.labels(plan, "labelled", sets["labelled"])
    solved = []

    class Collected(Exception):
        pass

    def collect(*args, **kwargs):
        solved.append(args)
        raise Collected

    monkeypatch.setattr(nodesel, "collect_oracle_pairs", collect)
    view = plan.problem.view(plan, "milp")
    if order == "validation first":
        view.set_validation(val)
    view.load(experiment.models_dir(plan, 1) / "milp.pt")
    if order == "model first":
        view.set_validation(val)
    assert view.val_examples is not None and len(view.val_examples) > 0
    view.train([(inst, r.solution) for inst, r in labelled[:1]])
    assert solved == []  # the saved pairs were used: no oracle solve of a validation map
    fresh = plan.problem.view(plan, "milp")
    fresh.set_validation(val)
    with pytest.raises(Collected):  # and a view without them does collect them
        fresh.train([(inst, r.solution) for inst, r in labelled[:1]])
    assert len(solved) == 1
