"""Runs that collide, damaged records, signals, precedence and help, end to end through the CLI."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from copier_run.records import COLUMNS
from test_cli import (
    TINY, assert_complete, by_iteration, child_env, cli, complete_rows, ok, read_rows, run_base, run_cli,
    run_killed_at, run_many, snapshot, without_wall,
)

N = 4096 // 2 // 256  # TINY: copier's iterations per view
#: long enough to be still running while a second process tries the same run (killed early)
LONG = ["total_timesteps=2000000", "learner.n_steps=64", "learner.n_envs=4", "eval_episodes=2", "eval_every=1",
        "checkpoint_every=2", "quiet=true"]


def start(cwd: Path, args: list[str]) -> tuple[subprocess.Popen, Path]:
    cwd.mkdir(parents=True, exist_ok=True)
    res = cwd / "res"
    out, err = open(cwd / "out", "w"), open(cwd / "err", "w")
    p = subprocess.Popen([*cli(), *args, f"results_dir={res}"], cwd=cwd, stdout=out, stderr=err, env=child_env())
    return p, res


def wait_rows(proc: subprocess.Popen, csv: Path, iterations: int, timeout: float = 300) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended early (rc={proc.returncode})")
        if len([i for i, vs in by_iteration(complete_rows(csv)).items() if len(vs) == 2]) >= iterations:
            return
        time.sleep(0.05)
    raise AssertionError("the run did not reach the iteration in time")


# ---------------------------------------------------------------- 1. two processes on one run


def test_second_process_is_refused_a_sweep_skips_and_sigint_stops_cleanly(tmp_path):
    proc, res = start(tmp_path, LONG)
    stem = run_base(res, "acrobot", "copier")
    try:
        wait_rows(proc, stem.with_suffix(".csv"), 3)
        # the same run from another process: one line naming the folder and the holder, exit 2
        second = run_cli(tmp_path / "second", *LONG, res=res)
        assert second.returncode == 2 and "Traceback" not in second.output, second.describe()
        (line,) = second.stderr.strip().splitlines()
        assert str(stem.parent) in line and f"pid {proc.pid}" in line and "in use" in line, line
        # a sweep relaunched meanwhile skips the run in progress instead of doubling it
        sweep = run_cli(tmp_path / "sweep", "-m", *LONG, "quiet=false", "seed=0", res=res)
        assert sweep.returncode == 0 and "Traceback" not in sweep.output, sweep.describe()
        assert "in use" in sweep.stdout and "skipping" in sweep.stdout, sweep.describe()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = (tmp_path / "err").read_text()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    (line,) = err.strip().splitlines()
    m = re.fullmatch(r"copier-run: interrupted \(SIGINT\) at iteration (\d+); rerun the same command to resume "
                     r"from the checkpoint at iteration (\d+)", line)
    assert m, line
    at, resume = int(m.group(1)), int(m.group(2))
    (ckpt,) = stem.with_suffix(".ckpt").glob("iter_*")
    assert int(ckpt.name.split("_")[1]) == resume and resume % 2 == 0 and resume <= at
    meta = json.loads(stem.with_suffix(".json").read_text())
    assert meta["status"] == "interrupted" and meta["signal"] == "SIGINT"
    assert meta["interrupted_at_iteration"] == at and meta["resume_from_iteration"] == resume
    rows = read_rows(stem.with_suffix(".csv"))  # never doubled: each iteration once, each view once
    assert_complete(rows, ["A", "B"], max(int(r["iteration"]) for r in rows))


def test_lock_dies_with_its_holder(killed_at_6, tmp_path):
    # kill -9 leaves seed_0.lock on disk; it must not block the rerun (the OS lock died with the process)
    args = [*TINY, "checkpoint_every=2"]
    res = copy_run(killed_at_6, tmp_path)  # killed -9 at iteration 6, checkpoint 4
    stem = run_base(res, "acrobot", "copier")
    assert stem.with_suffix(".lock").exists()
    r = ok(run_cli(tmp_path, *args, "quiet=false", res=res))
    assert "resuming at iteration 5" in r.stdout, r.describe()


# ---------------------------------------------------------------------- 2. SIGTERM and resume

RESUME = ["total_timesteps=24576", "learner.n_steps=128", "learner.n_envs=8", "eval_episodes=2", "eval_every=1",
          "checkpoint_every=2", "quiet=false"]  # 12 iterations per view


def test_sigterm_marks_interrupted_and_the_rerun_matches_an_uninterrupted_run(shared_runs, tmp_path):
    proc, res = start(tmp_path / "killed", RESUME)
    stem = run_base(res, "acrobot", "copier")
    try:
        wait_rows(proc, stem.with_suffix(".csv"), 5)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = (tmp_path / "killed" / "err").read_text()
    assert proc.returncode == 143, err
    (line,) = err.strip().splitlines()
    assert line.startswith("copier-run: interrupted (SIGTERM) at iteration "), line
    meta = json.loads(stem.with_suffix(".json").read_text())
    assert meta["status"] == "interrupted"
    resume = meta["resume_from_iteration"]
    assert resume >= 4

    # the uninterrupted run is test_cli.RESUME's, made once per session (quiet is a runtime key)
    shared_runs.start("resume-ref")
    r, ref = ok(run_cli(tmp_path / "killed", *RESUME)), shared_runs.get("resume-ref")
    assert f"resuming at iteration {resume + 1}" in r.stdout, r.describe()
    rows = read_rows(stem.with_suffix(".csv"))
    assert_complete(rows, ["A", "B"], 12)
    ref_rows = read_rows(run_base(ref.res, "acrobot", "copier").with_suffix(".csv"))
    assert without_wall(rows) == without_wall(ref_rows)
    assert json.loads(stem.with_suffix(".json").read_text())["status"] == "complete"


# ---------------------------------------------------------------------- 3. damaged CSV files


@pytest.fixture(scope="module")
def killed_at_6(shared_runs) -> Path:
    """TINY with checkpoints every 2 iterations, killed -9 at iteration 6: rows 1..6, checkpoint 4
    (made once per session, conftest.py; copied before use)."""
    return shared_runs.get("killed-at-6")


@pytest.fixture(scope="module")
def reference(shared_runs) -> list[dict]:
    """The rows of the uninterrupted TINY run (test_cli's base_run; checkpoint_every is a runtime key)."""
    return read_rows(run_base(shared_runs.get("tiny").res, "acrobot", "copier").with_suffix(".csv"))


def copy_run(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst / "res")
    return dst / "res"


def lines_of(path: Path) -> list[str]:
    return path.read_text().split("\n")


def damage(csv: Path, how: str) -> None:
    lines = lines_of(csv)  # header, rows..., ''
    header, body = lines[0], lines[1:-1]
    if how == "half-line":  # a kill in the middle of a write
        csv.write_text("\n".join([header, *body]) + "\n" + body[-1][:25])
    elif how == "duplicate-after-checkpoint":  # iteration 5 twice (the checkpoint is at 4)
        csv.write_text("\n".join([header, *body[:10], *body[8:10], *body[10:]]) + "\n")
    elif how == "duplicate-before-checkpoint":  # iteration 2 twice
        csv.write_text("\n".join([header, *body[:4], *body[2:4], *body[4:]]) + "\n")
    elif how == "missing-before-checkpoint":  # iteration 3's row of view B lost
        csv.write_text("\n".join([header, *body[:5], *body[6:]]) + "\n")
    else:
        raise ValueError(how)


@pytest.mark.parametrize("how", ["half-line", "duplicate-after-checkpoint"])
def test_damage_after_the_checkpoint_is_repaired(killed_at_6, reference, tmp_path, how):
    res = copy_run(killed_at_6, tmp_path)
    csv = run_base(res, "acrobot", "copier").with_suffix(".csv")
    damage(csv, how)
    r = ok(run_cli(tmp_path, *TINY, "checkpoint_every=2", "quiet=false", res=res))
    assert "repairing" in r.stdout and str(csv) in r.stdout and "checkpoint at iteration 4" in r.stdout, r.describe()
    assert without_wall(read_rows(csv)) == without_wall(reference)


@pytest.mark.parametrize("how,words", [("duplicate-before-checkpoint", "duplicate"),
                                       ("missing-before-checkpoint", "out of order")])
def test_damage_before_the_checkpoint_is_refused(killed_at_6, tmp_path, how, words):
    res = copy_run(killed_at_6, tmp_path)
    csv = run_base(res, "acrobot", "copier").with_suffix(".csv")
    damage(csv, how)
    before = snapshot(res)
    r = run_cli(tmp_path, *TINY, "checkpoint_every=2", "quiet=false", res=res)
    assert r.returncode == 1 and "Traceback" not in r.output, r.describe()  # damaged state: exit 1
    (line,) = r.stderr.strip().splitlines()
    assert str(csv) in line and words in line and "overwrite=true" in line, line
    assert snapshot(res) == before, "a refused run changed files"


def test_damaged_complete_run_is_never_reported_complete(reference, shared_runs, tmp_path):
    res = copy_run(shared_runs.get("tiny").res, tmp_path / "done")  # a complete run (final checkpoint only)
    csv = run_base(res, "acrobot", "copier").with_suffix(".csv")
    lines = lines_of(csv)
    csv.write_text("\n".join([lines[0], *lines[1:5], *lines[7:-1]]) + "\n")  # iteration 3 lost
    r = run_cli(tmp_path / "done", *TINY, "checkpoint_every=2", "quiet=false")
    assert r.returncode == 1 and "complete" not in r.stdout, r.describe()  # damaged state: exit 1
    assert str(csv) in r.stderr and "overwrite=true" in r.stderr
    # a duplicated last row after the final checkpoint is repaired, then the run is complete
    csv.write_text("\n".join(lines[:-1] + lines[-3:-1]) + "\n")
    r = ok(run_cli(tmp_path / "done", *TINY, "checkpoint_every=2", "quiet=false"))
    assert "repairing" in r.stdout, r.describe()
    assert without_wall(read_rows(csv)) == without_wall(reference)
    r = ok(run_cli(tmp_path / "done", *TINY, "checkpoint_every=2", "quiet=false"))
    assert "complete:" in r.stdout, r.describe()


# ------------------------------------------------------------------------------ 4. precedence


def test_command_line_wins_over_the_env_preset_and_the_yaml_records_it(tmp_path):
    # configs/env/swimmer.yaml sets env.learner gamma 0.9999 (over the pg group's 0.99); the
    # env's rollout shape is set here too, 1024 x 2 over the group's 256 x 8
    sw = ["env=swimmer", "total_timesteps=1024", "eval_episodes=1", "quiet=true", "env.learner.n_steps=1024", "env.learner.n_envs=2"]
    runs = run_many({
        "cli": (tmp_path / "cli", [*sw, "learner.gamma=0.95", "learner.n_steps=64", "learner.n_envs=4"]),
        "preset": (tmp_path / "preset", [*sw, "total_timesteps=4096"]),
    })
    got = yaml.safe_load(next(ok(runs["cli"]).res.rglob("seed_0.yaml")).read_text())["learner"]
    assert (got["gamma"], got["n_steps"], got["n_envs"]) == (0.95, 64, 4)
    got = yaml.safe_load(next(ok(runs["preset"]).res.rglob("seed_0.yaml")).read_text())["learner"]
    assert (got["gamma"], got["n_steps"], got["n_envs"]) == (0.9999, 1024, 2)


def test_last_of_two_values_on_the_command_line_wins(tmp_path):
    r = ok(run_cli(tmp_path, "--cfg", "job", "seed=1", "seed=2"))
    assert yaml.safe_load(r.stdout)["seed"] == 2
    assert not (tmp_path / "res").exists()


# ------------------------------------------------------------------------------------ 5. help


def test_help_lists_groups_keys_and_examples(tmp_path):
    r = ok(run_cli(tmp_path, "--help"))
    text = r.stdout
    assert text.startswith("copier-run: co-training for policy learning"), text[:200]
    for line in ("env: acrobot, gym, hopper, mvc, path_planning, swimmer", "exchange: interactive, none, trajectory",
                 "learner: a2c, pg, ppo", "views: default, first_second, full, odd_even, thirds",
                 "experiment: control_table, mvc_figure5, mvc_smoke, path_figure, path_smoke",
                 "graph_learner: s2v", "ilp_learner: ranknet", "milp_learner: ranknet", "qcqp_learner: ranknet"):
        assert line in text, line
    for key in ("method=", "seed=", "total_timesteps=", "lam=", "exchange.loss=", "views.a=", "results_dir=",
                "overwrite=", "checkpoint_every=", "logger=", "env.scale=", "env.maps=", "env.waypoints="):
        assert re.search(rf"(^| ){re.escape(key)}", text, re.M), key
    assert "copier-run env=hopper views=odd_even" in text and "copier-run -m seed=0,1,2" in text
    assert "Powered by Hydra" not in text
    assert not (tmp_path / "res").exists()
