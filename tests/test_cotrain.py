"""Algorithm 2 on hand-built cases: who teaches whom, ties, infeasible results, the round loop."""

from copier_run.combinatorial.cotrain import Result, best_of, better, cotrain_round, exchange


def r(view, obj, inst="g"):
    return Result(inst, view, obj, solution=None if obj is None else [view, obj])


def test_better_and_best_of_minimise():
    assert better(r("A", 3), r("B", 5)) == -1 and better(r("A", 5), r("B", 3)) == 1
    assert better(r("A", 4), r("B", 4)) == 0
    assert better(r("A", None), r("B", 9)) == 1  # infeasible is worst
    assert better(r("A", 3), r("B", 5), sense="max") == 1
    assert best_of([r("A", 3), r("B", 5), r("C", 4)]).method == "A"
    assert best_of([r("A", 3), r("B", 3)]) is None
    assert best_of([r("A", None), r("B", None)]) is None
    # two solvers' float costs of one path (1.4135157333501 and ...1007, seen in a path run) tie;
    # a difference of one part in a million does not
    assert better(r("A", 1.4135157333501), r("B", 1.4135157333501007)) == 0
    assert best_of([r("A", 1.4135157333501), r("B", 1.4135157333501007)]) is None
    assert better(r("A", 1.4135), r("B", 1.4135 * (1 + 1e-6))) == -1


def test_exchange_goes_from_the_better_view_to_the_worse():
    # the graph view covers with 10 vertices, the ILP view with 12: the ILP view is taught
    results = {"graph": r("graph", 10), "ilp": r("ilp", 12)}
    demos = exchange(results)
    assert list(demos) == ["ilp"] and demos["ilp"].method == "graph" and demos["ilp"].objective == 10
    results = {"graph": r("graph", 13), "ilp": r("ilp", 12)}
    assert {k: v.method for k, v in exchange(results).items()} == {"graph": "ilp"}


def test_exchange_tie_and_infeasible():
    assert exchange({"graph": r("graph", 7), "ilp": r("ilp", 7)}) == {}
    demos = exchange({"graph": r("graph", None), "ilp": r("ilp", 9)})
    assert {k: v.method for k, v in demos.items()} == {"graph": "ilp"}
    assert exchange({"graph": r("graph", None), "ilp": r("ilp", None)}) == {}


def test_exchange_to_both_gives_the_best_to_every_view():
    demos = exchange({"graph": r("graph", 10), "ilp": r("ilp", 12)}, to="both")
    assert {k: v.method for k, v in demos.items()} == {"graph": "graph", "ilp": "graph"}


class FakeView:
    def __init__(self, name, objectives):
        self.name, self.objectives, self.learned = name, objectives, []

    def solve(self, inst):
        return r(self.name, self.objectives[inst], inst)

    def learn(self, demos, k, instances):
        self.learned.append((k, [(inst, d.method, d.objective) for inst, d in demos]))


def test_round_collects_demonstrations_per_view_then_learns_once():
    a = FakeView("graph", {"g1": 10, "g2": 20, "g3": 5})
    b = FakeView("ilp", {"g1": 12, "g2": 18, "g3": 5})
    results = cotrain_round([a, b], ["g1", "g2", "g3"], k=2, solve=lambda v, i: v.solve(i))
    assert len(results) == 6
    assert a.learned == [(2, [("g2", "ilp", 18)])]  # the graph view was worse on g2 only
    assert b.learned == [(2, [("g1", "graph", 10)])]  # g3 is a tie: nothing
    c, d = FakeView("graph", {"g1": 1}), FakeView("ilp", {"g1": 2})
    cotrain_round([c, d], ["g1"], k=0, solve=lambda v, i: v.solve(i), teach="none")
    assert c.learned == [(0, [])] and d.learned == [(0, [])]
    cotrain_round([c, d], ["g1"], k=1, solve=lambda v, i: v.solve(i), teach="self")
    assert c.learned[-1] == (1, [("g1", "graph", 1)]) and d.learned[-1] == (1, [("g1", "ilp", 2)])
