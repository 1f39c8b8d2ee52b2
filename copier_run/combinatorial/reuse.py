"""A learned method's round 0, and round 1's solves, taken from a sibling run that already made them.

Round 0 pretrains each view on the labelled solutions alone, whatever the method (``copier``,
``single`` and ``retrospective`` differ only in how the views are taught from round 1 on), and
round 1's solves are those round-0 models solving the first unlabelled batch. So two runs whose
configs differ only in ``method`` make the same round-0 models and the same round-1 solutions
(the committed 100-200 runs: round 1's rows of the three methods, view by view, are identical on every seed).
At the larger scales that is about a quarter of a learned run's budgeted SCIP solves (DAgger on the
labelled instances, the validation oracle pairs and round 1's solves), so a run that finds its
sibling's round 0 complete copies those files instead of making them again, and says so in its
metadata (``round_0_from``). A sibling counts only when its recorded config equals this run's in
every key but ``method`` (as a rerun compares: :func:`experiment.comparable`) and holds every file of
the views this run trains (a ranker's DAgger pairs too); the copy is a checkpoint like any other (the
run then resumes after round 0). Before that, a run copies its siblings' kept DAgger solves of
round 0 into its own store (:func:`borrow_solves`): the pairs files are not committed, so after a
clone a round 0, adopted or not, is learned again from those solves rather than from SCIP.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from omegaconf import OmegaConf

from copier_run.combinatorial.experiment import (MARKER, CombPlan, _read_meta, comparable, models_dir, solution_path,
                                                  view_files)
from copier_run.config import saved_config
from copier_run.records import _atomic_write, diff_configs


def _without_method(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "method"}


def _siblings(plan: CombPlan, views: list):
    """The stems of the learned runs beside this one (same folder and seed) that train every one of
    ``views`` and whose recorded config equals this run's in every key but ``method``."""
    method = plan.cfg.method.value
    ours = {v.name for v in views}
    if not ours:
        return
    mine = _without_method(comparable(plan, OmegaConf.to_container(plan.cfg, resolve=True, enum_to_str=True)))
    for other, (names, teach) in plan.problem.methods.items():
        if other == method or teach == "labels" or not ours <= set(names):
            continue
        stem = plan.stem.parent.parent / other / plan.stem.name
        if stem.with_suffix(".yaml").exists() and not diff_configs(
                _without_method(comparable(plan, saved_config(stem.with_suffix(".yaml")))), mine):
            yield stem


def sibling(plan: CombPlan, views: list) -> Path | None:
    """The stem of a run beside this one (same folder, seed and config but ``method``) whose round-0
    models are complete and hold every file of this run's ``views``; None if there is none."""
    for stem in _siblings(plan, views):
        src = stem.with_suffix(".models") / "round_0"
        if (src / MARKER).exists() and all(f.exists() for v in views for f in view_files(v, src)):
            return stem
    return None


def borrow_solves(plan: CombPlan, views: list, names: list[str]) -> int:
    """Copy into this run's DAgger store (``pair_store``) the siblings' kept solves of the instances
    ``names`` (round 0's: the labelled and validation ones) that it lacks; returns how many.

    DAgger's pairs are not committed, so after a fresh clone a round 0 (adopted or made) has to be
    learned again from its solves: with a sibling's, that is minutes, not round 0's hour and more of
    SCIP at 300-400. The sibling's kept rankers (``fits/``) are copied too, so that this run's mixed
    passes are keyed by the rankers the sibling's were, on any machine (``pair_store``). An entry's
    name is the hash of everything its solve depends on, so a borrowed entry is read only where this
    run would have made the very same solve. Copied with its times
    (``copystat``), so a borrowed entry is told from one made here."""
    copied = 0
    for stem in _siblings(plan, views):
        for v in views:
            if getattr(v, "store", None) is None:
                continue
            src = stem.with_suffix(".dagger") / v.name
            for name in names:
                for f in src.glob(f"{name}.*.npz"):
                    copied += _copy_new(f, v.store.folder / f.name)
            for f in src.glob("fits/*.pt"):  # its rankers too: each is keyed by all it was trained on
                _copy_new(f, v.store.folder / "fits" / f.name)
    return copied


def _copy_new(src: Path, dst: Path) -> int:
    if dst.exists():
        return 0
    _atomic_write(dst, src.read_bytes())  # whole or absent, as the store's own writes
    shutil.copystat(src, dst)
    return 1


def adopt_round_0(plan: CombPlan, views: list, batch: list, meta: dict) -> str | None:
    """Copy a sibling's round-0 files of ``views`` and its round-1 solutions of ``batch`` by them;
    returns the sibling's method (None: no sibling, nothing copied). The models folder's marker is
    written last, so a copy cut short is no round 0."""
    stem = sibling(plan, views)
    if stem is None:
        return None
    src, dst = stem.with_suffix(".models") / "round_0", models_dir(plan, 0)
    shutil.rmtree(dst, ignore_errors=True)
    dst.mkdir(parents=True)
    for v in views:
        for f in view_files(v, src):
            shutil.copyfile(f, dst / f.name)
    other = stem.parent.name
    sib = CombPlan(plan.cfg, stem, plan.data, plan.problem)
    copied = 0
    for inst in batch:
        for v in views:
            a, b = solution_path(sib, 1, v.name, inst.name), solution_path(plan, 1, v.name, inst.name)
            if a.exists() and not b.exists():
                b.parent.mkdir(parents=True, exist_ok=True)
                part = b.with_name(b.name + ".part")  # whole or absent, as every solution file
                shutil.copyfile(a, part)
                os.replace(part, b)  # read back and re-checked like any solution on disk
                copied += 1
    (dst / MARKER).write_text("ok\n")
    commit = _read_meta(stem.with_suffix(".json")).get("git_commit")
    meta["round_0_from"] = {"method": other, "git_commit": commit, "round_1_solutions": copied}
    return other
