"""The path-planning experiment through the CLI: bad values, a tiny end-to-end run, its records."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from copier_run.cli import CONFIGS
from copier_run.precheck import check_command_line
from test_cli import ok, run_cli

#: a run of well under a minute: 2 labelled, 2 unlabelled (one round), 1 validation, 2 test maps
TINY_PATH = ["env=path_planning", "experiment=path_smoke", "env.rounds=1",
             "env.sizes={labelled: 2, unlabelled: 2, validation: 1, test: 2}", "quiet=true"]


@pytest.mark.parametrize("args,start", [
    (["env=path_planning", "env.maps=tiny"], "env.maps=tiny"),
    (["env=path_planning", "env.waypoints=1"], "env.waypoints=1"),
    (["env=path_planning", "env.milp_node_budget=0"], "env.milp_node_budget=0"),
    (["env=path_planning", "env.qcqp_node_budget=-5"], "env.qcqp_node_budget=-5"),
    (["env=path_planning", "env.delta=0.7"], "env.delta=0.7"),
    (["env=path_planning", "env.sigma2=nan"], "env.sigma2=nan"),
    (["env=path_planning", "env.rounds=7"], "env.sizes.unlabelled=64"),
    (["env=path_planning", "method=approx"], "method=approx"),
    (["env=path_planning", "views=odd_even"], "views=odd_even"),
    (["env=path_planning", "graph_learner.margin=1"], "graph_learner.margin=1"),
    (["env=path_planning", "qcqp_learner.beta=2"], "qcqp_learner.beta=2"),
    (["env=path_planning", "milp_learner.passes=0"], "milp_learner.passes=0"),
    (["env=mvc", "milp_learner.beta=0.5"], "milp_learner.beta=0.5"),
    (["env=mvc", "env.waypoints=10"], "env.waypoints=10"),
    (["env=hopper", "env.maps=code"], "env.maps=code"),
])
def test_values_of_another_family_or_out_of_range_are_one_line(tmp_path, args, start):
    line = check_command_line(CONFIGS, [*args, f"results_dir={tmp_path / 'res'}"])
    assert line is not None and line.startswith(start), line
    assert "\n" not in line
    assert not (tmp_path / "res").exists()


def test_exchange_to_belongs_to_both_combinatorial_families(tmp_path):
    for env in ("mvc", "path_planning"):
        assert check_command_line(CONFIGS, [f"env={env}", "exchange.to=both", f"results_dir={tmp_path}", "--cfg", "job"]) is None
