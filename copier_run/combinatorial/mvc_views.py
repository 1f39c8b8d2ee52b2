"""The two views of minimum vertex cover, as Algorithm 2 sees them (``solve`` and ``learn``).

- ``GraphView``: S2V-DQN on the graph (``s2v.S2VLearner``), pretrained by behaviour cloning on the
  labelled covers; a demonstration cover becomes demonstration transitions (DQfD) in the order
  ``s2v.demonstration_order`` gives (most uncovered edges first), weighted c / (1 + k decay).
- ``IlpView``: SCIP on the ILP min sum x_v, x_u + x_v >= 1, with a learned node selector
  (``nodesel``: RankNet + DAgger); a demonstration cover becomes the oracle's target assignment.

Every solution is checked by ``mvc.check_cover`` (code independent of both solvers) before it
becomes a Result: an invalid cover raises, it is never a number.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path

import networkx as nx

from copier_run.combinatorial import mvc, nodesel
from copier_run.combinatorial.bnb_view import BnbView
from copier_run.combinatorial.cotrain import Result


@dataclass(frozen=True)
class Graph:
    """One instance: its name, file and graph (as read back from the edgelist)."""

    name: str
    path: Path
    G: nx.Graph

    @classmethod
    def read(cls, path: Path) -> "Graph":
        return cls(Path(path).name.split(".")[0], Path(path), mvc.read_graph(path))


def checked(inst: Graph, method: str, cover, nodes: int, seconds: float) -> Result:
    if cover is None:
        return Result(inst.name, method, None, None, nodes, seconds)
    cover = mvc.check_cover(inst.G, cover)
    return Result(inst.name, method, float(len(cover)), sorted(int(v) for v in cover), nodes, seconds)


class GraphView:
    name = "graph"

    def __init__(self, cfg, seed: int, steps_per_round: int, bc_steps: int, round_bc_steps: int = 0):
        from copier_run.combinatorial import s2v

        # every graph_learner key but the three budgets is the learner's, under its name (lr: learning_rate)
        keys = {f.name for f in fields(s2v.S2VConfig)} - {"lr", "gamma", "seed"}
        self.learner = s2v.S2VLearner(s2v.S2VConfig(lr=cfg.learning_rate, seed=seed, **{k: cfg[k] for k in keys}))
        self.steps_per_round, self.bc_steps, self.round_bc_steps = steps_per_round, bc_steps, round_bc_steps
        self.graphs: list[nx.Graph] = []  # every graph seen in training (RL episodes draw from them)

    def set_validation(self, pairs: list[tuple[Graph, list[int]]]) -> None:
        """The run's validation graphs and their labels: model selection keeps the network with the
        smallest mean cover / label on them (the one a round starts from included)."""
        self.learner.set_validation([inst.G for inst, _ in pairs], [len(cover) for _, cover in pairs])

    def pretrain(self, labelled: list[tuple[Graph, list[int]]]) -> None:
        for inst, cover in labelled:
            self.learner.add_demonstrations(inst.G, cover)
            self.graphs.append(inst.G)
        if labelled and self.bc_steps:
            self.learner.pretrain(self.bc_steps)

    def solve(self, inst: Graph) -> Result:
        tick = time.perf_counter()
        order = self.learner.greedy_cover(inst.G)
        return checked(inst, self.name, set(order), 0, time.perf_counter() - tick)

    def learn(self, demos: list[tuple[Graph, Result]], k: int, instances: list[Graph]) -> None:
        """The round's demonstrations join the buffer; ``round_bc_steps`` of cloning on every demonstration
        so far, then ``steps_per_round`` DQN updates on every graph seen, each step keeping the better
        network on validation.

        Why cloning again: at 100-200, seed 1, every DQN checkpoint of every round scored worse on
        validation than the round-0 clone, so the clone was kept throughout and the received covers,
        which reach the network only through DQfD's margin term, changed nothing. Cloning is how a
        received cover can move the kept policy, as the labelled covers did in round 0."""
        for inst, d in demos:
            self.learner.add_demonstrations(inst.G, d.solution)
        self.graphs += [i.G for i in instances]
        if self.round_bc_steps and self.learner.demos:
            self.learner.pretrain(self.round_bc_steps)
        if self.graphs and self.steps_per_round:
            self.learner.train(self.graphs, self.steps_per_round, k)

    def save(self, path: Path) -> None:
        # The whole learner (networks, optimisers, replay and demonstration buffers, RNG): a
        # resumed run continues exactly where the saved round ended.
        import torch as th

        with open(path, "wb") as f:  # a full disk is an OSError (ENOSPC), as in BnbView.save
            th.save({"learner": self.learner, "graphs": self.graphs}, f)

    def load(self, path: Path) -> None:
        import torch as th

        state = th.load(path, weights_only=False)
        val = self.learner.val  # set by the run before or after loading: the validation set is the run's
        self.learner, self.graphs = state["learner"], state["graphs"]
        self.learner.val = self.learner.val or val


def _decode_cover(inst: Graph, res: nodesel.SolveResult, method: str) -> Result:
    cover = mvc.assignment_to_cover(res.assignment) if res.assignment is not None else None
    return checked(inst, method, cover, res.nodes, res.seconds)


class IlpView(BnbView):
    """The ILP view: a demonstration cover becomes the oracle's target assignment."""

    def __init__(self, cfg, seed: int, node_budget: int):
        super().__init__("ilp", cfg, seed, node_budget, build=lambda inst: mvc.build_ilp(inst.G, seed)[0],
                         to_target=lambda inst, cover: mvc.cover_to_assignment(inst.G, cover), decode=_decode_cover)


def scip_default(inst: Graph, node_budget: int, seed: int) -> Result:
    """SCIP's own node selection at the same node budget (the stand-in for the paper's Gurobi)."""
    sol = mvc.solve_scip(inst.G, node_limit=node_budget, seed=seed)
    return checked(inst, "scip", sol.cover, sol.nodes, sol.seconds)


def two_approx(inst: Graph) -> Result:
    tick = time.perf_counter()
    cover = mvc.two_approx(inst.G)
    return checked(inst, "approx", cover, 0, time.perf_counter() - tick)


def gurobi(inst: Graph, node_budget: int, seed: int) -> Result:
    """Gurobi on the same ILP at the same node budget (optional: ``pip install gurobipy``); raises
    DoesNotFit when the size-limited licence refuses the model (the caller skips that graph)."""
    from copier_run.combinatorial import gurobi_solve

    res = gurobi_solve.solve(mvc.build_ilp(inst.G, seed)[0], node_budget, seed, inst.name)
    return _decode_cover(inst, res, "gurobi")
