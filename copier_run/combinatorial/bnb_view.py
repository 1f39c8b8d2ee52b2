"""A view that solves its program with SCIP and learns SCIP's node selection (RankNet + DAgger).

The MVC ILP view and both path-planning views (MILP, QCQP) are this class with three problem
functions: ``build(instance) -> pyscipopt.Model`` (a fresh model per solve), ``to_target(instance,
solution) -> {variable name: value}`` (a demonstration mapped to the oracle's target) and
``decode(instance, SolveResult, method) -> Result`` (SCIP's best solution mapped back and checked
by code independent of the solver). ``extra_features`` is the node-feature hook of
``nodesel.RankedNodesel`` (the QCQP view's state-variable bounds along the node's path).

Model selection: each ``train`` (round 0's pretraining and every round's DAgger) ends by keeping,
of the model the call started from and each DAgger pass's RankNet, the one that ranks the
validation instances' oracle pairs best (:func:`select_model`: the share of pairs whose good node
scores above the other; ties go to the later candidate). Those pairs are collected once per run,
so this costs one forward pass per candidate; budgeted solves of the validation instances would be
the real objective but cost about 5 s each at 100-200 nodes (150 s per candidate for 30 graphs).
The starting model is a candidate (``keep_start``, the default), so a round never makes the view
worse on validation by this measure; ``keep_start=false`` leaves only the round's passes, each
trained on every demonstration so far (as the authors' code retrained its ranker each round).
Without validation pairs (``env.sizes.validation=0``) the last pass's model is kept.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any, Callable

from copier_run.combinatorial import nodesel
from copier_run.combinatorial.cotrain import Result


class BnbView:
    def __init__(self, name: str, cfg, seed: int, node_budget: int, build: Callable[[Any], Any],
                 to_target: Callable[[Any, Any], dict], decode: Callable[[Any, nodesel.SolveResult, str], Result],
                 extra_features: Callable | None = None):
        self.name, self.cfg, self.seed, self.node_budget = name, cfg, seed, node_budget
        self.build, self.to_target, self.decode, self.extra_features = build, to_target, decode, extra_features
        from copier_run.combinatorial import ranknet  # torch loads with the first view, not on import

        self.config = ranknet.RankNetConfig(hidden=tuple(cfg.hidden), lr=cfg.learning_rate, max_epochs=cfg.epochs,
                                            patience=cfg.patience, seed=seed)
        self.model: "ranknet.RankNet | None" = None
        self.examples = None  # DAgger's aggregated pairs, over passes and rounds
        self.val: tuple[list, list] = ([], [])
        self.val_insts: list = []
        self.val_examples = None  # the validation set's oracle pairs, collected once
        self.saved_val_examples = None  # those of the loaded model's run (a resumed run collects none again)
        self.selection: list[dict] = []  # per train call: the candidates' validation pair accuracy, which was kept
        self.store = None  # a pair_store.PairStore: DAgger's solves on disk, so a killed training resumes at the solve
        self.jobs = 1  # DAgger's solves of a pass made at once, in processes (the run's solve_jobs; needs the store)

    def _builders(self, insts: list):
        # partials, not lambdas over the view: a solve made in another process (``jobs``) pickles its
        # builder, which then holds the build function and the instance only
        return [partial(self.build, i) for i in insts]

    def train(self, pairs: list[tuple[Any, Any]]) -> None:
        """DAgger on these (instance, demonstration solution) pairs, aggregating onto earlier examples."""
        if not pairs:
            return
        insts = [i for i, _ in pairs]
        targets = [self.to_target(i, s) for i, s in pairs]
        vb, vt = self.val
        out = nodesel.dagger(self._builders(insts), targets, self.node_budget, passes=self.cfg.passes,
                             beta=self.cfg.beta, examples=self.examples, val_instances=vb or None,
                             val_targets=vt or None, config=self.config, seed=self.seed,
                             extra_features=self.extra_features, val_examples=self.val_examples,
                             store=self.store, names=[i.name for i in insts] if self.store else None,
                             val_names=[i.name for i in self.val_insts] if self.store else None, jobs=self.jobs)
        if out is None:  # every solve ended at the root (tiny instances): nothing to rank, keep the model
            return
        start = [self.model] if self.model is not None and self.cfg.keep_start else []
        kept, accuracy = select_model(start + list(out.models), out.val_examples)
        self.selection.append({"accuracy": accuracy, "kept": kept, "start_kept": bool(start) and kept == 0})
        self.model = (start + list(out.models))[kept]
        self.examples, self.val_examples = out.examples, out.val_examples

    def set_validation(self, pairs: list[tuple[Any, Any]]) -> None:
        self.val = (self._builders([i for i, _ in pairs]), [self.to_target(i, s) for i, s in pairs])
        self.val_insts = [i for i, _ in pairs]
        # The oracle's pairs depend on the instances, targets, budget and seed only, all fixed by the run's
        # config, so a resumed run (the same config, or it is refused) reuses its saved ones: 30 budgeted
        # solves saved per launch at the MVC scales (about 2.7 CPU-h per launch of a learned run at 400-500).
        self.val_examples = self.saved_val_examples

    def pretrain(self, labelled: list[tuple[Any, Any]]) -> None:
        self.train(labelled)

    def solve(self, inst) -> Result:
        sel = None
        if self.model is not None:
            sel = nodesel.RankedNodesel("policy", ranknet=self.model, seed=self.seed, extra_features=self.extra_features)
        res = nodesel.solve_with_selector(self.build(inst), sel, self.node_budget, self.seed)
        return self.decode(inst, res, self.name)

    def learn(self, demos: list[tuple[Any, Result]], k: int, instances: list) -> None:
        self.train([(inst, d.solution) for inst, d in demos])

    def save(self, path: Path) -> None:
        # The ranking model, and beside it DAgger's aggregated pairs (a resumed run keeps
        # aggregating them): the model is small enough to commit, the pairs are not (19 MB for a
        # path-planning run's round 0).
        # Through Python file objects: a full disk is then an OSError (ENOSPC) the run reports with
        # one line, where torch's own file writer raises a RuntimeError that names no cause.
        import torch as th

        with open(path, "wb") as f:
            th.save({"model": self.model, "selection": self.selection}, f)
        with open(pairs_path(path), "wb") as f:
            th.save({"examples": self.examples, "val_examples": self.val_examples}, f)

    def load(self, path: Path) -> None:
        import torch as th

        state = th.load(path, weights_only=False)
        self.model = state["model"]
        self.selection = state.get("selection", [])
        if "examples" in state:  # one file holding both (models saved before the split)
            self.examples = state["examples"]
        elif pairs_path(path).exists():
            pairs = th.load(pairs_path(path), weights_only=False)
            self.examples = pairs["examples"]
            self.saved_val_examples = pairs.get("val_examples")  # None in files saved before they were kept
        else:  # only the model (e.g. committed for a test): solving works, DAgger starts afresh
            self.examples = None
        if self.val[0]:  # validation set before loading: the saved pairs are its pairs
            self.val_examples = self.saved_val_examples


def select_model(candidates: list, val) -> tuple[int, list[float] | None]:
    """(index of the candidate kept, each candidate's validation pair accuracy): the highest
    accuracy on ``val``'s pairs, ties to the later candidate; no validation pairs: the last, (None)."""
    if val is None or not len(val):
        return len(candidates) - 1, None
    accuracy = [float(m.pair_accuracy(val.good, val.other)) for m in candidates]
    return max(range(len(candidates)), key=lambda i: (accuracy[i], i)), accuracy


def oracle_solve(model, target: dict, node_budget: int, seed: int) -> nodesel.SolveResult:
    """SCIP on ``model`` with the oracle node selector (``nodesel`` mode "oracle": a node is good when
    every branching on its path admits ``target``, the deepest good node is expanded first, else the
    best bound) at ``node_budget`` nodes: what node selection can do at that budget when it knows
    the target (method=oracle). No pairs are collected and no model is used; the solve is otherwise
    the learned views' (same model, seed, budget and SCIP settings)."""
    sel = nodesel.RankedNodesel("oracle", target=target, seed=seed, collect=False)
    return nodesel.solve_with_selector(model, sel, node_budget, seed)


def pairs_path(path: Path) -> Path:
    """Where a view's DAgger pairs are saved beside its model (``ilp.pt`` -> ``ilp.pairs.pt``)."""
    path = Path(path)
    return path.with_name(path.stem + ".pairs.pt")
