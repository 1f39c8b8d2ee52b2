"""Algorithm 2 of the paper (the general case) for combinatorial views, instance by instance.

Each view is a solver with its own representation of the same instance (MVC: a graph and an ILP;
path planning: a MILP and a QCQP) and its own learner. On each unlabelled instance every view
solves; the view with the better objective hands its solution, mapped to the other views'
representation by the views themselves, to the worse view as a demonstration (``to="both"``: to
every view, as the authors' code did). Then every view learns from the demonstrations it got.

The functions here know nothing of graphs or programs: a view is any object with ``name``,
``solve(instance) -> Result`` and ``learn(demos, k)``; ``solve_or_load`` makes solutions on disk
the checkpoint of a round, so a killed round resumes at the instance it had reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol


@dataclass(frozen=True)
class Result:
    """One method's checked solution of one instance (``solution`` None: nothing feasible found)."""

    instance: str
    method: str
    objective: float | None
    solution: Any = None
    nodes: int = 0
    seconds: float = 0.0
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def feasible(self) -> bool:
        return self.solution is not None and self.objective is not None and math.isfinite(self.objective)


class View(Protocol):
    name: str

    def solve(self, instance) -> Result: ...

    def learn(self, demos: list[tuple[Any, Result]], k: int, instances: list) -> None: ...


#: objectives this close (relative) are a tie: two solvers' float costs of one path differ by ~1e-15
TIE = 1e-9


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= TIE * max(1.0, abs(a), abs(b))


def better(a: Result, b: Result, sense: str = "min") -> int:
    """-1 if ``a`` is strictly better, 1 if ``b`` is, 0 on a tie (an infeasible result is worst)."""
    if not a.feasible and not b.feasible:
        return 0
    if not b.feasible:
        return -1
    if not a.feasible:
        return 1
    if _same(a.objective, b.objective):
        return 0
    return -1 if (a.objective < b.objective) == (sense == "min") else 1


def best_of(results: list[Result], sense: str = "min") -> Result | None:
    """The strictly best result, or None on a tie for the best or when none is feasible."""
    feasible = [r for r in results if r.feasible]
    if not feasible:
        return None
    key = (lambda r: r.objective) if sense == "min" else (lambda r: -r.objective)
    top = min(feasible, key=key)
    if sum(1 for r in feasible if _same(key(r), key(top))) > 1:
        return None
    return top


def exchange(results: dict[str, Result], to: str = "worse", sense: str = "min") -> dict[str, Result]:
    """Algorithm 2 on one instance: {view name: the demonstration it receives}.

    ``worse`` (the paper): the strictly better view's solution goes to every other view; a tie
    exchanges nothing. ``both`` (the authors' code): the best solution goes to every view, the
    best one included, so each also reinforces its own wins.
    """
    top = best_of(list(results.values()), sense)
    if top is None:
        if to == "both":  # a tie: the common objective still teaches both
            feasible = [r for r in results.values() if r.feasible]
            if feasible:
                return {name: feasible[0] for name in results}
        return {}
    winner = next(name for name, r in results.items() if r is top)
    return {name: top for name in results if to == "both" or name != winner}


def cotrain_round(
    views: list[View],
    instances: list,
    k: int,
    solve: Callable[[View, Any], Result],
    to: str = "worse",
    sense: str = "min",
    teach: str = "cotrain",
) -> list[Result]:
    """One round on ``instances``; returns every view's result on each instance.

    ``solve(view, instance)`` is how a view's solution is obtained (the runner reads it from disk
    when this round already solved it). ``teach``: ``cotrain`` (Algorithm 2: demonstrations from
    the better view), ``self`` (each view imitates its own solutions: retrospective imitation) or
    ``none`` (the single-view baselines). Every view then learns once, from its demonstrations and
    the round's instances (an RL view trains on them).
    """
    demos: dict[str, list] = {v.name: [] for v in views}
    out = []
    for inst in instances:
        results = {v.name: solve(v, inst) for v in views}
        out += results.values()
        if teach == "cotrain":
            pairs = exchange(results, to, sense).items()
        elif teach == "self":
            pairs = [(name, r) for name, r in results.items() if r.feasible]
        else:
            pairs = []
        for name, demo in pairs:
            demos[name].append((inst, demo))
    for v in views:
        v.learn(demos[v.name], k, list(instances))
    return out
