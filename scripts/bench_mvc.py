"""MVC benchmark (``make bench-mvc``): the learned node selector's cost, and S2V-DQN's cover time.

1. ``results/bench/nodesel.csv`` (selector, instance, nodes, seconds): SCIP's default node selection
   and the RankNet selector (policy mode, trained by DAgger on separate graphs) on the same
   100-200-vertex ER(0.15) vertex-cover ILPs at the same node budget; their nodes per second.
   ``results/bench/scip_profile.csv`` (instance, part, seconds): where SCIP's default solve spends those
   seconds, from SCIP's own statistics: the branching rule (reliability pseudo-costs, its strong
   branching LPs included), the strong-branching LPs alone, the separators, the primal heuristics, the
   node LPs (primal and dual simplex), and the total.
2. ``results/bench/s2v.csv`` (measure, value, unit): S2V-DQN's training throughput at 100-200
   vertices with the shipped graph_learner settings (configs/graph_learner/s2v.yaml): gradient
   updates per second (each a batch of agent and demonstration transitions and its n-step targets),
   episodes per second of batched epsilon-greedy play and of random warm-up play, and one greedy
   cover's seconds at 100, 200 and 500 vertices (an untrained network: the cost of acting does not
   depend on the weights).
3. ``results/bench/s2v_large.csv`` (graph, vertices, edges, p, method, cover, seconds, gap): a trained
   100-200 graph view (``--graph-model``, the view's saved learner) on ER graphs of 1000 and 2000
   vertices with the training scale's mean degree (p = 0.15 x 149 / (n - 1)) and on one of 1000 vertices
   at p = 0.15, against greedy max-degree and a time-limited SCIP (``--scip-seconds`` CPU s; gap = SCIP's
   proved gap); also the faster variant that adds the best ``TOP_FRACTIONS`` share of the candidates per
   forward (not the trained policy: s2v.greedy_order). Every cover is checked; the graph view's and greedy's
   seconds are the median of three runs after a warm-up cover (SCIP's: one run).
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from dataclasses import fields
from pathlib import Path

import networkx as nx
import torch as th

from copier_run.combinatorial import mvc, mvc_run, nodesel, s2v

# the committed reproduction's graph view after round 0 (the only round whose models are committed)
GRAPH_MODEL = Path("results/mvc/100-200/copier/seed_0.models/round_0/graph.pt")
TRAIN_MEAN_DEGREE = mvc.EDGE_PROB * (150 - 1)  # 100-200 vertices, uniform: mean order 150


def graph(n: int, seed: int) -> nx.Graph:
    return nx.erdos_renyi_graph(n, mvc.EDGE_PROB, seed=seed)


def scip_time_shares(stats: str) -> dict[str, float]:
    """Seconds per part of a solve, read from the text of SCIP's ``writeStatistics``: sections begin
    at the left margin ("Separators         :   ExecTime ..."), their rows are indented ("  gomory  :  0.78 ...");
    a row's first number is its time (ExecTime or Time)."""
    section, table = None, {}
    for line in stats.splitlines():
        name, _, rest = line.partition(":")
        if not line.startswith(" "):
            section = name.strip()
            if section == "Total Time":
                table[("Total Time", "")] = float(rest.split()[0])
            continue
        first = rest.split()[0] if rest.split() else ""
        try:
            table[(section, name.strip())] = float(first)
        except ValueError:  # "-" or a sub-row such as "(at root node)"
            pass

    def total(section):
        return sum(v for (s, r), v in table.items() if s == section and r != "cut pool")

    return {"total": table[("Total Time", "")],
            "branching rule": table.get(("Branching Rules", "relpscost"), 0.0),
            "strong branching LPs": table.get(("LP", "strong branching"), 0.0),
            "separators": total("Separators"),
            "primal heuristics": total("Primal Heuristics"),
            "node LPs": table.get(("LP", "primal LP"), 0.0) + table.get(("LP", "dual LP"), 0.0)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_mvc", description=__doc__.splitlines()[0])
    p.add_argument("--graphs", type=int, default=10, help="benchmark graphs (100-200 vertices)")
    p.add_argument("--train", type=int, default=4, help="DAgger training graphs")
    p.add_argument("--budget", type=int, default=100, help="node budget per solve")
    p.add_argument("--updates", type=int, default=100, help="S2V-DQN gradient updates timed")
    p.add_argument("--s2v-only", action="store_true", help="only the S2V-DQN parts (2 and 3)")
    p.add_argument("--large-only", action="store_true", help="only part 3, the large graphs")
    p.add_argument("--graph-model", type=Path, default=GRAPH_MODEL, help="a saved graph view (part 3)")
    p.add_argument("--scip-seconds", type=float, default=60.0, help="SCIP's CPU-second limit (part 3)")
    p.add_argument("--out", type=Path, default=Path("results/bench"))
    a = p.parse_args(argv)
    th.set_num_threads(1)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.large_only:
        return large_graphs(a)
    if not a.s2v_only:  # the node selector part
        rows, profile = [], []
        train = [graph(100 + 25 * i, 10_000 + i) for i in range(a.train)]
        targets = [mvc.cover_to_assignment(G, mvc.solve_scip(G, node_limit=2000).cover) for G in train]
        net = nodesel.dagger([lambda G=G: mvc.build_ilp(G)[0] for G in train], targets, a.budget, passes=2).ranknet
        for i in range(a.graphs):
            G = graph(100 + (i * 100) // max(a.graphs - 1, 1), i)
            for name in ("scip_default", "ranknet"):
                sel = nodesel.RankedNodesel("policy", ranknet=net) if name == "ranknet" else None
                model = mvc.build_ilp(G)[0]
                res = nodesel.solve_with_selector(model, sel, a.budget, 0)
                if sel is None:
                    with tempfile.TemporaryDirectory() as tmp:
                        model.writeStatistics(f"{tmp}/stats.txt")
                        shares = scip_time_shares(Path(f"{tmp}/stats.txt").read_text())
                    profile += [{"instance": f"er_{G.number_of_nodes()}_{i}", "part": k, "seconds": v}
                                for k, v in shares.items()]
                mvc.check_cover(G, mvc.assignment_to_cover(res.assignment))
                rows.append({"selector": name, "instance": f"er_{G.number_of_nodes()}_{i}", "nodes": res.nodes,
                             "seconds": round(res.seconds, 4), "objective": res.objective})
        write(a.out / "nodesel.csv", rows)
        write(a.out / "scip_profile.csv", profile)
        tot = {k: sum(r["seconds"] for r in profile if r["part"] == k) for k in dict.fromkeys(r["part"] for r in profile)}
        print("SCIP default, share of its solve time: " + ", ".join(
            f"{k} {v / tot['total']:.0%}" for k, v in tot.items() if k != "total"))
        rate = {s: sum(r["nodes"] for r in rows if r["selector"] == s) / sum(r["seconds"] for r in rows if r["selector"] == s)
                for s in ("scip_default", "ranknet")}
        print(f"nodes/s: scip_default {rate['scip_default']:.1f}, ranknet {rate['ranknet']:.1f} "
              f"(ratio {rate['ranknet'] / rate['scip_default']:.2f})")
    from omegaconf import OmegaConf

    gl = OmegaConf.load(Path(__file__).resolve().parents[1] / "configs/graph_learner/s2v.yaml")
    keys = {f.name for f in fields(s2v.S2VConfig)} - {"lr", "gamma", "seed"}
    learner = s2v.S2VLearner(s2v.S2VConfig(lr=gl.learning_rate, **{k: gl[k] for k in keys}))
    train = [graph(100 + (i * 100) // 14, 20_000 + i) for i in range(15)]
    for G in train[:5]:
        learner.add_demonstrations(G, mvc.solve_scip(G, node_limit=200).cover)
    insts = [s2v.prepare(G, learner.config.msg_scale) for G in train]
    srows = []

    def row(measure, value, unit):
        srows.append({"measure": measure, "value": round(value, 4), "unit": unit})
        print(f"s2v {measure}: {value:.3f} {unit}")

    tick = time.perf_counter()
    learner._play(insts, 20, 1.0)
    row("random play (warm-up), 100-200 vertices", 20 / (time.perf_counter() - tick), "episodes/s")
    tick = time.perf_counter()
    learner._play(insts, learner.config.play_episodes, 0.5)
    row(f"epsilon-greedy play ({learner.config.play_episodes} at once), 100-200 vertices",
        learner.config.play_episodes / (time.perf_counter() - tick), "episodes/s")
    tick = time.perf_counter()
    for _ in range(a.updates):
        learner._update(0)
    row("gradient updates, 100-200 vertices", a.updates / (time.perf_counter() - tick), "updates/s")
    tick = time.perf_counter()
    learner.warmed_up = True
    learner.train(train, a.updates)  # updates with the shipped play schedule, no model selection
    row("training (updates with play), 100-200 vertices", a.updates / (time.perf_counter() - tick), "updates/s")
    for n in (100, 200, 500):
        G = graph(n, n)
        tick = time.perf_counter()
        order = learner.greedy_cover(G)
        mvc.check_cover(G, set(order))
        row(f"one greedy cover, {n} vertices / {G.number_of_edges()} edges", time.perf_counter() - tick, "s")
    write(a.out / "s2v.csv", srows)
    return large_graphs(a)


def write(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


#: the shares of the candidates the fast variant adds per forward (fixed here, not tuned: all are reported)
TOP_FRACTIONS = (0.005, 0.01, 0.02, 0.05)


REPEATS = 3  # each cover timed this often (deterministic methods: the same cover); the median is reported


def timed(make_cover) -> tuple[list[int], float]:
    """The cover and the median of REPEATS wall times of ``make_cover()``; a cover that changes is an error."""
    covers, seconds = [], []
    for _ in range(REPEATS):
        tick = time.perf_counter()
        covers.append(make_cover())
        seconds.append(time.perf_counter() - tick)
    if any(c != covers[0] for c in covers):
        raise RuntimeError("a deterministic cover changed between repeats")
    return covers[0], sorted(seconds)[REPEATS // 2]


def large_graphs(a) -> int:
    """Part 3: the trained graph view on graphs 5 to 20 times its training size."""
    learner = th.load(a.graph_model, weights_only=False)["learner"]  # GraphView.save's file
    # a process's first covers pay one-off costs (dispatch set-up, the allocator growing): after a 100-vertex
    # cover, the first 1000-vertex one took 1.42-1.48 s and the next two 0.83-0.87 s (2026-12-21), so a warm-up
    # cover here and each method's median of REPEATS below
    learner.greedy_cover(graph(150, 0))
    rows = []
    for n, p in ((1000, TRAIN_MEAN_DEGREE / 999), (2000, TRAIN_MEAN_DEGREE / 1999), (1000, mvc.EDGE_PROB)):
        G = nx.erdos_renyi_graph(n, p, seed=n)
        name = f"er_{n}_p{p:.4f}"

        def row(method, cover, seconds, gap=float("nan")):
            size = len(mvc.check_cover(G, cover))
            rows.append({"graph": name, "vertices": n, "edges": G.number_of_edges(), "p": round(p, 6),
                         "method": method, "cover": size, "seconds": round(seconds, 4), "gap": gap})
            print(f"{name}: {method} {size} vertices in {seconds:.2f} s")

        row("graph view (S2V-DQN)", *timed(lambda: learner.greedy_cover(G)))
        for f in TOP_FRACTIONS:  # not the trained policy: several vertices per forward (s2v.greedy_order)
            row(f"graph view, top {100 * f:g} % per forward", *timed(lambda: learner.greedy_cover(G, top_fraction=f)))
        row("greedy max-degree", *timed(lambda: mvc_run.greedy_max_degree(G)))
        sol = mvc.solve_scip(G, time_limit=a.scip_seconds)
        row(f"SCIP ({a.scip_seconds:g} CPU s)", sol.cover, sol.seconds, round(sol.gap, 6))
    write(a.out / "s2v_large.csv", rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
