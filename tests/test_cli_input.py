"""The command line: sweep jobs that would share a run, sweeps with a failed job, deleted keys, a
signal before the run starts, ``env.kwargs.<k>=`` without ``+``, ``--cfg job`` showing what the run
records, and an unquoted non-ASCII value (issue 15).

Most cases are refused by the pre-check and run in-process (``entry()``, no interpreter start); the
sweeps that must run a job use a one-iteration budget.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from test_cli import Result, assert_wrote_nothing, child_env, cli, run_base, run_entry, run_many

ROOT = Path(__file__).resolve().parent.parent
#: one iteration per view: 512 steps, copier's two views each get one batch of 64 x 4
ONE = ["total_timesteps=512", "learner.n_steps=64", "learner.n_envs=4", "eval_episodes=1", "eval_every=1", "quiet=true"]


def only_line(r: Result) -> str:
    """The one stderr line of a refused command (and nothing else: no traceback, no usage)."""
    assert "Traceback" not in r.output, r.describe()
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.describe()
    return lines[0]


def entry_output(cwd: Path, args: list[str], capsys, monkeypatch) -> str:
    """stdout of ``copier-run args`` run in-process, for commands that succeed (--cfg job)."""
    from copier_run import cli as cli_module

    cwd.mkdir(parents=True, exist_ok=True)
    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", ["copier-run", *args])
    capsys.readouterr()
    try:
        cli_module.entry()
    except SystemExit as exc:
        assert not exc.code, capsys.readouterr().err
    out = capsys.readouterr()
    assert "Traceback" not in out.err and "error" not in out.err, out.err
    return out.out


# ------------------------------------------------------------ 1. sweep jobs that share one run


@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_sweep_jobs_that_would_write_one_run_are_refused_before_anything_runs(tmp_path, capsys, monkeypatch, launcher):
    # lam is not part of a run's folder name (<env>/<views>/<method>/seed_<n>): both jobs are one run
    r = run_entry(tmp_path / "cwd", ["-m", f"hydra/launcher={launcher}", *ONE, "lam=0.1,0.2"], capsys, monkeypatch)
    assert r.returncode == 2, r.describe()
    line = only_line(r)
    stem = run_base(r.res, "acrobot", "copier")
    assert line == (f"copier-run: error: the sweep jobs lam=0.1 and lam=0.2 would both write {stem}: lam is not part "
                    "of a run's folder name, so give each job its own results_dir (e.g. 'results_dir=<dir>/lam${lam}')")
    assert_wrote_nothing(r)


def test_the_suggested_results_dir_or_the_same_run_twice_passes(tmp_path):
    from copier_run.cli import CONFIGS
    from copier_run.precheck import check_command_line

    args = ["-m", *ONE, "lam=0.1,0.2", f"results_dir={tmp_path}/lam${{lam}}"]
    assert check_command_line(CONFIGS, args) is None
    # the same run twice loses nothing (one job runs it, the other finds it complete or in use):
    # the Makefile's reference rows sweep method=single 'lam=${env.lam}' over the preset's lam values,
    # and a baseline never reads lam
    assert check_command_line(CONFIGS, ["-m", *ONE, "seed=3,3", f"results_dir={tmp_path}"]) is None
    assert check_command_line(CONFIGS, ["-m", *ONE, "method=single", "lam=0.1,0.2", f"results_dir={tmp_path}"]) is None
    line = check_command_line(CONFIGS, ["-m", *ONE, "method=copier", "exchange.loss=kl,bc", f"results_dir={tmp_path}"])
    assert line.startswith("the sweep jobs exchange.loss=kl and exchange.loss=bc would both write "), line


# ---------------------------------------------------------------- 2. a sweep with a failed job


#: a Swimmer run with one gymnasium.make keyword in the form --help shows (no +)
KWARGS = ["env=swimmer", *ONE, "env.kwargs.ctrl_cost_weight=0.0002"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Result]:
    """The file's real runs, launched together: ``-m seed=0,1`` with each launcher, where seed 0's
    folder holds a CSV without its config (refused at run time, exit 2, after the pre-check
    passed) and seed 1 runs; and the Swimmer run of KWARGS."""
    base = tmp_path_factory.mktemp("runs")
    jobs = {"kwargs": (base / "kwargs", KWARGS)}
    for launcher in ("basic", "joblib"):
        cwd = base / launcher
        stem = run_base(cwd / "res", "acrobot", "copier", 0)
        stem.parent.mkdir(parents=True)
        stem.with_suffix(".csv").write_text("not a run\n")
        extra = ["hydra.launcher.n_jobs=2"] if launcher == "joblib" else []
        jobs[launcher] = (cwd, ["-m", f"hydra/launcher={launcher}", *extra, *ONE, "seed=0,1"])
    return run_many(jobs)


@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_a_sweep_with_a_failed_job_exits_non_zero_and_the_others_run(runs, launcher):
    r = runs[launcher]
    assert r.returncode == 2, r.describe()  # the failed job's own code (a refused config)
    assert "Traceback" not in r.output, r.describe()
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("copier-run:")]
    bad = run_base(r.res, "acrobot", "copier", 0)
    assert len(errors) == 2 and f"{bad}.csv" in errors[0], r.describe()  # the job's own line, then the sweep's
    assert errors[1] == "copier-run: error: 1 of 2 sweep jobs failed (seed=0); the others ran", r.describe()
    assert r.stderr.strip().splitlines()[-1] == errors[1], r.describe()
    assert bad.with_suffix(".csv").read_text() == "not a run\n"  # the refused job touched nothing
    good = run_base(r.res, "acrobot", "copier", 1)
    assert json.loads(good.with_suffix(".json").read_text())["status"] == "complete", r.describe()
    assert len(good.with_suffix(".csv").read_text().splitlines()) == 1 + 2  # header, one row per view


# ------------------------------------------------------------------- 3. deleting a required key


@pytest.mark.parametrize("override", ["~seed", "~method", "~seed=0", "~env", "~env.lam", "~learner.gamma"])
def test_deleting_a_required_key_is_one_line(tmp_path, capsys, monkeypatch, override):
    r = run_entry(tmp_path / "cwd", [*ONE, override], capsys, monkeypatch)
    assert r.returncode == 2, r.describe()
    assert only_line(r) == f"copier-run: error: {override}: a required key cannot be deleted (set it instead)"
    assert_wrote_nothing(r)


# ----------------------------------------------------------- 4. a signal before the run starts


def mapped(pid: int, library: str) -> bool:
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except FileNotFoundError:  # the process has ended
        return False


#: (signal, a shared library whose mapping marks the moment): yaml's C extension loads while
#: copier_run.cli imports Hydra and OmegaConf; libtorch while the CLI imports the family's runner (families.runner)
EARLY = [(signal.SIGINT, "yaml/_yaml."), (signal.SIGINT, "libtorch_cpu"), (signal.SIGTERM, "libtorch_cpu")]


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="reads /proc/<pid>/maps")
@pytest.mark.parametrize("signum,library", EARLY, ids=[f"{s.name}-{lib.split('/')[0]}" for s, lib in EARLY])
def test_a_signal_before_the_run_starts_is_one_line(tmp_path, signum, library):
    res = tmp_path / "res"
    # the default SIGINT handler, as a terminal gives it (Python installs KeyboardInterrupt only then)
    p = subprocess.Popen([*cli(), *ONE, f"results_dir={res}"], cwd=tmp_path, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=child_env(),
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while not mapped(p.pid, library):
            assert p.poll() is None and time.monotonic() < deadline, f"{library} never loaded (rc={p.poll()})"
            time.sleep(0.005)
        p.send_signal(signum)
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 128 + signum, err
    assert err.splitlines() == [f"copier-run: interrupted ({signum.name}) before the run started; nothing was written"], err
    assert out == "" and not res.exists() and not list(tmp_path.iterdir()), list(tmp_path.rglob("*"))


# ------------------------------------- 5 and 6. env.kwargs.<k>= without +, and --cfg job's values


def config_file(path: str) -> dict:
    return yaml.safe_load((ROOT / "configs" / path).read_text())


def test_cfg_job_shows_the_env_learner_values_the_run_uses(tmp_path, capsys, monkeypatch):
    # configs/env/swimmer.yaml's env.learner overrides learner/pg.yaml's discount in every view
    want, group = config_file("env/swimmer.yaml")["learner"]["gamma"], config_file("learner/pg.yaml")["gamma"]
    assert want != group
    shown = yaml.safe_load(entry_output(tmp_path, ["--cfg", "job", "env=swimmer"], capsys, monkeypatch))
    assert shown["learner"]["gamma"] == want and shown["lam"] == config_file("env/swimmer.yaml")["lam"]
    out = entry_output(tmp_path, ["--cfg", "job", "-p", "learner", "env=swimmer"], capsys, monkeypatch)
    assert out.startswith("# @package learner\n") and yaml.safe_load(out)["gamma"] == want
    # a learner key on the command line still wins over env.learner
    shown = yaml.safe_load(entry_output(tmp_path, ["--cfg", "job", "env=swimmer", "learner.gamma=0.95"], capsys, monkeypatch))
    assert shown["learner"]["gamma"] == 0.95


def test_env_kwargs_without_plus_is_recorded_and_rerun_like_with_plus(runs, capsys, monkeypatch):
    r = runs["kwargs"]
    assert r.returncode == 0 and "Traceback" not in r.output, r.describe()
    stem = r.res / "swimmer" / "odd_even" / "copier" / "seed_0"
    saved = yaml.safe_load(stem.with_suffix(".yaml").read_text())
    assert saved["env"]["kwargs"] == {"ctrl_cost_weight": 0.0002}
    assert saved["learner"]["gamma"] == config_file("env/swimmer.yaml")["learner"]["gamma"]
    # with + it is the same run: found complete, not "a different config"
    plus = [a.replace("env.kwargs.", "+env.kwargs.") for a in KWARGS]
    out = entry_output(r.cwd, [*plus, "quiet=false", f"results_dir={r.res}"], capsys, monkeypatch)
    assert out.startswith(f"complete: {stem}.csv already has all"), out


def test_cfg_job_prints_what_the_run_records(runs, capsys, monkeypatch):
    r = runs["kwargs"]
    stem = r.res / "swimmer" / "odd_even" / "copier" / "seed_0"
    shown = entry_output(r.cwd, ["--cfg", "job", *KWARGS, f"results_dir={r.res}"], capsys, monkeypatch)
    assert yaml.safe_load(shown) == yaml.safe_load(stem.with_suffix(".yaml").read_text())


# --------------------------------------------------------------------- 7. a non-ASCII value


def test_an_unquoted_non_ascii_value_gets_the_hint_to_quote_it(tmp_path, capsys, monkeypatch):
    from copier_run.cli import CONFIGS
    from copier_run.precheck import check_command_line

    r = run_entry(tmp_path / "cwd", [*ONE, "results_dir=résultats"], capsys, monkeypatch)
    assert r.returncode == 2, r.describe()
    assert only_line(r) == ("copier-run: error: results_dir=résultats: a value with a non-ASCII character ('é') must be "
                            "quoted for Hydra, e.g. \"results_dir='résultats'\" (the double quotes are for the shell)")
    assert not (r.cwd / "résultats").exists()
    assert check_command_line(CONFIGS, [*ONE, f"results_dir='{tmp_path}/résultats'"]) is None  # the hint works
