"""scripts/bench_mvc.py's reading of SCIP's statistics (where a budgeted solve's seconds go)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import networkx as nx
import pytest

from copier_run.combinatorial import mvc

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("bench_mvc", ROOT / "scripts" / "bench_mvc.py")
bench = importlib.util.module_from_spec(spec)
sys.modules["bench_mvc"] = bench
spec.loader.exec_module(bench)

# the layout of SCIP 10's writeStatistics, cut to the rows read (numbers made up)
STATS = """SCIP Status        : solving was interrupted [node limit reached]
Total Time         :       5.25
  solving          :       5.25
Separators         :   ExecTime  SetupTime      Calls  RootCalls
  cut pool         :       0.02          -        106         88
  aggregation      :       0.07       0.00         54         45
  > cmir           :          -          -          -          -
  gomory           :       0.78       0.00         19         10
Branching Rules    :   ExecTime  SetupTime   BranchLP  BranchExt
  mostinf          :       0.00       0.00          0          0
  relpscost        :       3.38       0.00        121          0
Primal Heuristics  :   ExecTime  SetupTime      Calls      Found       Best
  LP solutions     :       0.00          -          -          0          0
  rounding         :       0.04       0.00        144          0          0
  randrounding     :       0.07       0.00         54         45          0
LP                 :       Time      Calls Iterations  Iter/call   Iter/sec  Time-0-It Calls-0-It
  primal LP        :       0.01          9          0       0.00          -       0.00          9
  dual LP          :       0.56        228      11257      52.85   20226.98       0.00         15
  strong branching :       2.88        698      57120      81.83   19866.90          -          -         47
    (at root node) :          -         39      13830     354.62          -
"""


def test_the_time_shares_are_the_rows_of_scips_statistics_by_hand():
    got = bench.scip_time_shares(STATS)
    assert got == pytest.approx({
        "total": 5.25,
        "branching rule": 3.38,
        "strong branching LPs": 2.88,
        "separators": 0.07 + 0.78,  # the cut pool is no separator; "> cmir" has no time of its own
        "primal heuristics": 0.00 + 0.04 + 0.07,
        "node LPs": 0.01 + 0.56,
    })


def test_a_real_budgeted_solves_statistics_are_read(tmp_path):
    m, _ = mvc.build_ilp(nx.erdos_renyi_graph(60, 0.15, seed=1))
    m.setParam("limits/nodes", 20)
    m.optimize()
    m.writeStatistics(str(tmp_path / "stats.txt"))
    got = bench.scip_time_shares((tmp_path / "stats.txt").read_text())
    assert set(got) == {"total", "branching rule", "strong branching LPs", "separators", "primal heuristics",
                        "node LPs"}
    assert got["total"] == pytest.approx(m.getSolvingTime(), abs=0.02)
    assert all(0.0 <= v <= got["total"] + 0.02 for v in got.values())
