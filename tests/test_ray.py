"""The Hydra Ray launcher end to end: a two-seed multirun on a local Ray instance through the CLI.

Needs the optional launcher (``make install-ray``); skipped where it is not installed.
"""

from __future__ import annotations

import json

import pytest
import yaml

from test_cli import TINY, assert_complete, ok, read_rows, run_base, run_cli, without_wall

REASON = "hydra-ray-launcher not installed: make install-ray"
pytest.importorskip("ray", reason=REASON)
pytest.importorskip("hydra_plugins.hydra_ray_launcher", reason=REASON)

ITERS = 4096 // 2 // 256  # TINY: copier's iterations (two views, 256 steps per batch)

#: a small local Ray: both cores, no dashboard (the launcher passes hydra.launcher.ray.init to ray.init)
RAY_LOCAL = ["+hydra.launcher.ray.init.num_cpus=2", "+hydra.launcher.ray.init.include_dashboard=false"]


def test_ray_multirun_on_a_local_instance(tmp_path, monkeypatch):
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")  # no usage-stats prompt or upload
    r = ok(run_cli(tmp_path, "-m", "hydra/launcher=ray", *RAY_LOCAL, "seed=0,1", *TINY, timeout=300, fork=False))
    assert "Ray Launcher is launching 2 jobs" in r.output, r.describe()
    rows = {}
    for seed in (0, 1):
        stem = run_base(r.res, "acrobot", "copier", seed)
        assert json.loads(stem.with_suffix(".json").read_text())["status"] == "complete", r.describe()
        rows[seed] = read_rows(stem.with_suffix(".csv"))
        assert_complete(rows[seed], ["A", "B"], ITERS)
        assert yaml.safe_load(stem.with_suffix(".yaml").read_text())["seed"] == seed
    assert without_wall(rows[0]) != without_wall(rows[1])  # the seeds really differ
