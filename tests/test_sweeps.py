"""Sweeps: a re-launched multirun skips complete runs and resumes interrupted ones; the submitit
launcher runs end to end; the experiment=control_table preset composes the paper's grid."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from test_cli import TINY, by_iteration, ok, read_rows, run_base, run_cli, run_killed_at, without_wall

ROOT = Path(__file__).resolve().parent.parent
ITERS = 4096 // 2 // 256  # TINY: copier's iterations


def files(stem: Path) -> dict[str, bytes]:
    return {s: stem.with_suffix(s).read_bytes() for s in (".csv", ".yaml", ".json")}


def test_relaunched_sweep_skips_complete_runs_and_resumes_interrupted_ones(shared_runs, tmp_path):
    sweep = ["-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "seed=0,1", *TINY, "checkpoint_every=2", "quiet=false"]
    # seed 1 finished; seed 0 was killed -9 just before its checkpoint at iteration 6: copies of the
    # session's shared runs (conftest.py; checkpoint_every is a runtime key)
    for name in ("killed-at-6", "tiny-seed1", "tiny"):  # two at a time, if not made yet
        shared_runs.start(name)
    res = tmp_path / "res"
    shutil.copytree(shared_runs.get("killed-at-6"), res)
    shutil.copytree(shared_runs.get("tiny-seed1").res, res, dirs_exist_ok=True)
    done, killed = run_base(res, "acrobot", "copier", 1), run_base(res, "acrobot", "copier", 0)
    before = files(done)
    assert json.loads(killed.with_suffix(".json").read_text())["status"] == "running"
    assert max(by_iteration(read_rows(killed.with_suffix(".csv")))) == 6

    r = ok(run_cli(tmp_path, *sweep))  # the same sweep, launched again
    assert "complete:" in r.output and "already has all" in r.output  # seed 1 is skipped...
    assert files(done) == before  # ...and left byte for byte as it was
    rows = read_rows(killed.with_suffix(".csv"))  # seed 0 resumed from its checkpoint at 4
    assert sorted(by_iteration(rows)) == list(range(1, ITERS + 1))
    assert len(rows) == 2 * ITERS
    assert json.loads(killed.with_suffix(".json").read_text())["status"] == "complete"
    ref = shared_runs.get("tiny")  # seed 0 uninterrupted
    assert without_wall(rows) == without_wall(read_rows(run_base(ref.res, "acrobot", "copier", 0).with_suffix(".csv")))


def test_submitit_local_multirun_end_to_end(tmp_path):
    r = ok(run_cli(tmp_path, "-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10", "seed=0,1", *TINY))
    assert "Submitit" in r.output
    for seed in (0, 1):
        stem = run_base(r.res, "acrobot", "copier", seed)
        assert json.loads(stem.with_suffix(".json").read_text())["status"] == "complete"
        assert sorted(by_iteration(read_rows(stem.with_suffix(".csv")))) == list(range(1, ITERS + 1))


def test_control_table_preset_composes_the_papers_grid():
    from hydra import compose, initialize_config_dir

    from copier_run.cli import CONFIGS

    with initialize_config_dir(CONFIGS, version_base="1.3"):
        cfg = compose("config", overrides=["experiment=control_table"], return_hydra_config=True)
    params = dict(cfg.hydra.sweeper.params)
    assert params == {"env": "acrobot,swimmer,hopper", "method": "copier,single,union,full", "seed": "0,1,2,3,4,5,6,7,8,9"}
    assert cfg.hydra.mode.name == "MULTIRUN"
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")
    assert cfg.total_timesteps == 512000 and cfg.results_dir == "results/control"


def test_the_sweeps_that_tune_it_use_other_seeds_and_its_budget():
    from hydra import compose, initialize_config_dir

    from copier_run.cli import CONFIGS

    def preset(name):
        with initialize_config_dir(CONFIGS, version_base="1.3"):
            return compose("config", overrides=[f"experiment={name}"], return_hydra_config=True)

    table = preset("control_table")
    reported = {int(s) for s in table.hydra.sweeper.params["seed"].split(",")}
    for name in ("sweep_lam", "sweep_swimmer"):
        cfg = preset(name)
        tuned = {int(s) for s in cfg.hydra.sweeper.params["seed"].split(",")}
        assert tuned == {100, 101, 102} and not tuned & reported, name
        assert cfg.total_timesteps == table.total_timesteps and cfg.eval_every == table.eval_every, name
        assert cfg.eval_episodes == table.eval_episodes, name
    lam = preset("sweep_lam").hydra.sweeper.params
    assert lam["lam"] == "0.003,0.01,0.03,0.1" and lam["method"] == "copier"
