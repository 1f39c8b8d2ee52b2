"""DAgger's solves on disk (copier_run.combinatorial.pair_store): a ranker's training killed part-way
solves, when made again, only what it had not, and learns what an uncut call learns; a solve whose
inputs changed is made afresh. End to end: an MVC run killed outright in round 0's DAgger resumes to
the CSV of an uninterrupted run at the solve it reached, and its store is gone once the run is whole.

The expected solve counts are derived by hand from what each solve depends on (written out below),
and counted by wrapping the SCIP solve itself.
"""

from __future__ import annotations

import numpy as np
import pytest

from copier_run.combinatorial import nodesel
from copier_run.combinatorial.pair_store import PairStore
from copier_run.combinatorial.ranknet import RankNetConfig
from test_comb_signals import MVC_STEM, status, table
from test_nodesel import small_split

BUDGET, PASSES = 10, 2
# small_split: 3 training and 2 validation instances, so an uncut call is 2 validation oracle solves,
# then 3 oracle solves (pass 0) and 3 mixed ones (pass 1): 8 in all
SOLVES = 2 + 3 * PASSES


class Cut(SystemExit):
    """The stand-in for a kill, raised by the wrapped solve: no handler of a run catches SystemExit, as
    none can catch SIGKILL."""


@pytest.fixture
def counted(monkeypatch):
    """Counts SCIP solves; ``counted.cut_at = k`` raises Cut at the k-th solve (1-based)."""
    real = nodesel.solve_with_selector

    class Counter:
        n, cut_at = 0, None

        def __call__(self, *a, **k):
            self.n += 1
            if self.cut_at is not None and self.n == self.cut_at:
                raise Cut
            return real(*a, **k)

    c = Counter()
    monkeypatch.setattr(nodesel, "solve_with_selector", c)
    return c


def call(split, store, config=None, budget=BUDGET, jobs=1):
    train, targets, val, val_targets = split
    return nodesel.dagger(train, targets, budget, passes=PASSES, beta=0.3, val_instances=val, val_targets=val_targets,
                          config=config or RankNetConfig(max_epochs=20, patience=5, seed=0), seed=0, store=store,
                          names=[f"train_{i}" for i in range(len(train))], val_names=[f"val_{i}" for i in range(len(val))],
                          jobs=jobs)


def same(a, b):
    X = np.concatenate([a.examples.good, a.examples.other])
    assert np.array_equal(a.examples.good, b.examples.good) and np.array_equal(a.examples.other, b.examples.other)
    assert np.array_equal(a.examples.pass_id, b.examples.pass_id) and np.array_equal(a.examples.instance, b.examples.instance)
    assert np.array_equal(a.val_examples.good, b.val_examples.good)
    assert [p["objectives"] for p in a.passes] == [p["objectives"] for p in b.passes]
    for m, n in zip(a.models, b.models, strict=True):
        assert np.array_equal(m.score(X), n.score(X))


@pytest.fixture(scope="module")
def split():
    return small_split()


def test_a_cut_call_made_again_solves_only_the_rest_and_learns_what_an_uncut_call_does(split, counted, tmp_path):
    uncut = call(split, None)
    assert counted.n == SOLVES
    store = PairStore(tmp_path / "ilp")
    counted.n, counted.cut_at = 0, 6  # the 2 validation solves and 3 of pass 0 are on disk, the 6th is cut
    with pytest.raises(Cut):
        call(split, store)
    assert len(list(store.folder.glob("*.npz"))) == 5
    counted.n, counted.cut_at = 0, None
    again = call(split, store)
    assert counted.n == SOLVES - 5  # pass 1's three mixed solves, whose ranker is retrained from the stored pairs
    same(uncut, again)
    counted.n = 0
    same(uncut, call(split, store))
    assert counted.n == 0  # every solve on disk, pass 1's under the same ranker's digest


def test_a_call_whose_solves_are_made_in_two_processes_learns_what_one_process_does(split, counted, tmp_path):
    one = call(split, None)
    assert counted.n == SOLVES
    hooks = []
    store = PairStore(tmp_path / "ilp", after_put=lambda: hooks.append(1))
    counted.n = 0
    try:
        two = call(split, store, jobs=2)
    finally:  # no worker processes or their threads left in this process: later tests fork it (forkrun)
        from joblib.externals.loky import get_reusable_executor

        get_reusable_executor().shutdown(wait=True)
    # every batch (the 2 validation solves, then each pass's 3) was made in the worker processes, where
    # this process's counter is not: here each was read back from the store
    assert counted.n == 0
    assert len(list(store.folder.glob("*.npz"))) == SOLVES
    assert len(hooks) == 1 + PASSES  # the run's clock once per batch, from this process
    same(one, two)


def test_a_solve_whose_inputs_changed_is_made_again(split, counted, tmp_path):
    store = PairStore(tmp_path / "ilp")
    call(split, store)
    counted.n = 0
    # another RankNet seed: the oracle solves (2 validation, 3 of pass 0) do not use the ranker and are
    # read back, pass 1's three are guided by a differently trained ranker and are made again
    call(split, store, config=RankNetConfig(max_epochs=20, patience=5, seed=1))
    assert counted.n == 3
    counted.n = 0
    call(split, store, budget=BUDGET + 1)  # another node budget: every solve
    assert counted.n == SOLVES


def test_a_damaged_entry_is_solved_again_to_the_same_pairs(split, counted, tmp_path):
    store = PairStore(tmp_path / "ilp")
    first = call(split, store)
    entry = sorted(store.folder.glob("train_0.*.npz"))[0]
    entry.write_bytes(entry.read_bytes()[:40])
    counted.n = 0
    again = call(split, store)
    assert counted.n == 1  # that solve alone: its pairs come out the same, so the ranker after it has the same digest
    same(first, again)


@pytest.fixture
def trainer(monkeypatch):
    """Counts the rankers trained (``trainer.fits``); with ``trainer.elsewhere`` set, trains as on
    another CPU: the same fit, but its first weight one float32 step away (another vector width sums
    in another order and rounds the last bit otherwise)."""
    import torch

    from copier_run.combinatorial.ranknet import RankNet

    real = RankNet.fit

    class Trainer:
        fits, elsewhere = 0, False

    t = Trainer()

    def fit(self, *a, **k):
        hist = real(self, *a, **k)
        t.fits += 1
        if t.elsewhere:
            with torch.no_grad():
                w = self.net[0].weight
                w[0, 0] = torch.nextafter(w[0, 0], torch.tensor(float("inf")))
            self._sync_numpy()
        return hist

    monkeypatch.setattr(RankNet, "fit", fit)
    return t


def test_a_call_made_again_where_training_rounds_otherwise_reads_its_rankers_and_solves_nothing_again(
        split, counted, tmp_path, trainer):
    import shutil

    first = call(split, PairStore(tmp_path / "a" / "ilp"))
    assert trainer.fits == PASSES  # one ranker trained after each pass
    trainer.elsewhere = True  # resumed from a clone on another machine
    # the hazard the kept rankers remove: the same solves on disk without them, pass 0's ranker is
    # trained again, its digest differs, and pass 1's three mixed solves are made again
    shutil.copytree(tmp_path / "a" / "ilp", tmp_path / "b" / "ilp", ignore=shutil.ignore_patterns("fits"))
    counted.n, trainer.fits = 0, 0
    call(split, PairStore(tmp_path / "b" / "ilp"))
    assert counted.n == 3 and trainer.fits == PASSES
    # with them: both rankers read back, the very ones pass 1 was solved with, so nothing is made again
    counted.n, trainer.fits = 0, 0
    again = call(split, PairStore(tmp_path / "a" / "ilp"))
    assert counted.n == 0 and trainer.fits == 0
    same(first, again)
    # a damaged ranker is trained again: on the machine that made it, to the same weights, so no solve
    trainer.elsewhere = False
    kept = sorted((tmp_path / "a" / "ilp" / "fits").glob("*.pt"))
    assert len(kept) == PASSES
    kept[0].write_bytes(kept[0].read_bytes()[:40])
    counted.n, trainer.fits = 0, 0
    same(first, call(split, PairStore(tmp_path / "a" / "ilp")))
    assert counted.n == 0 and trainer.fits == 1


def test_an_mvc_run_killed_outright_in_round_0s_dagger_resumes_at_the_solve_to_the_uninterrupted_csv(
        shared_runs, tmp_path, counted):
    """Killed (SystemExit, which no handler of the run catches, as SIGKILL) at its third SCIP solve, in
    round 0: the validation graph's oracle solve and pass 0's first are on disk, and the relaunch makes
    every other solve of an uninterrupted run and not those two."""
    from copier_run.combinatorial import experiment, mvc_run
    from copier_run.config import load_saved

    shared = shared_runs.get("mvc-tiny")
    ref = shared.res.joinpath(*MVC_STEM)

    def plan(name):
        cfg = load_saved(ref.with_suffix(".yaml"))
        cfg.results_dir, cfg.quiet = str(tmp_path / name), True
        return mvc_run.make_mvc_plan(cfg)

    whole = plan("whole")
    experiment.run(whole)
    n_whole = counted.n
    assert table(whole.stem) == table(ref)
    kept = sorted(p.name for p in whole.stem.with_suffix(".dagger").glob("ilp/*.npz"))
    assert kept  # a whole run keeps its store, for the runs beside it (reuse.borrow_solves)

    cut = plan("cut")
    counted.n, counted.cut_at = 0, 3

    with pytest.raises(Cut):
        experiment.run(cut)
    store = cut.stem.with_suffix(".dagger") / "ilp"
    assert len(list(store.glob("*.npz"))) == 2
    assert not (cut.stem.with_suffix(".models") / "round_0").exists()  # round 0 had not ended
    counted.n, counted.cut_at = 0, None
    experiment.run(cut)
    assert counted.n == n_whole - 2
    assert status(cut.stem)["status"] == "complete"
    assert table(cut.stem) == table(ref)
    assert sorted(p.name for p in store.glob("*.npz")) == kept  # the same solves, two of them from the cut launch

    again = plan("whole")
    again.cfg.overwrite = True
    counted.n = 0
    experiment.run(again)
    assert counted.n == n_whole  # overwrite=true replaces the run: its kept store too, every solve made again
    assert table(again.stem) == table(ref)
