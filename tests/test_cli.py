"""End-to-end tests of the ``copier-run`` CLI, each run a process of its own as a user's is (a fork
of the test process that already imported torch, forkrun.py; the console script where a test needs
a fresh interpreter).

Every run uses a tiny budget, its own ``results_dir`` under ``tmp_path`` and ``cwd=tmp_path``, so
nothing is written outside pytest's temporary folders. Independent runs are launched two at a time
(module fixtures) to keep the file at a few minutes on two cores.
"""

from __future__ import annotations

import concurrent.futures
import csv
import io
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

import forkrun
from copier_run.records import COLUMNS

# --------------------------------------------------------------------------------------- helpers

#: the budget every quick run shares: batch = 64 x 4 = 256 env steps per policy and iteration
BATCH = 256
T = 4096
TINY = [f"total_timesteps={T}", "learner.n_steps=64", "learner.n_envs=4", "eval_episodes=2", "eval_every=1", "quiet=true"]
WORKERS = max(2, min(4, os.cpu_count() or 2))
TIMEOUT = 600

#: kept coordinates per view of the paper's splits (Acrobot: 6-dim state, Hopper: 11-dim state)
FULL_DIM = {"acrobot": 6, "hopper": 11}
SPLIT = {"acrobot": "first_second", "hopper": "odd_even"}
VIEW_DIM = {("acrobot", "A"): 5, ("acrobot", "B"): 5, ("hopper", "A"): 5, ("hopper", "B"): 6}


def cli() -> list[str]:
    """The console script next to this interpreter, else the module."""
    script = Path(sys.executable).with_name("copier-run")
    return [str(script)] if script.exists() else [sys.executable, "-m", "copier_run.cli"]


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("HYDRA_FULL_ERROR", None)  # Hydra would print full stack traces
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    return env


@dataclass
class Result:
    args: list[str]
    cwd: Path
    res: Path  # the results_dir passed to the CLI
    returncode: int
    stdout: str
    stderr: str

    @property
    def output(self) -> str:
        return self.stdout + self.stderr

    def describe(self) -> str:
        return f"copier-run {' '.join(self.args)}\n--- rc={self.returncode}\n--- stdout:\n{self.stdout[-3000:]}\n--- stderr:\n{self.stderr[-3000:]}"


def run_cli(cwd: Path, *args: str, res: Path | None = None, timeout: float = TIMEOUT, fork: bool = True) -> Result:
    """Run the CLI in ``cwd`` with results_dir=``res`` (default cwd/res) and ``args``: in a fork of
    this process (forkrun.py: the imports are paid once), or (``fork=False``) as the console script."""
    cwd.mkdir(parents=True, exist_ok=True)
    res = res if res is not None else cwd / "res"
    argv = [*args, f"results_dir={res}"]  # flags such as -m must come first (Hydra's argparse)
    if any(a.startswith("results_dir=") for a in args):  # the test names its own (bad) results_dir
        argv = list(args)
    if forkrun.ENABLED and fork:
        forkrun.preload()
        return Result(list(argv), cwd, res, *forkrun.run(cwd, argv, child_env(), timeout))
    p = subprocess.run([*cli(), *argv], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=child_env())
    return Result(list(argv), cwd, res, p.returncode, p.stdout, p.stderr)


def test_a_forked_run_says_what_the_console_script_says(tmp_path):
    """The fork (forkrun.py) stands in for the console script: on bad input both give the same exit
    code and the same output, byte for byte, and neither writes anything."""
    args = ("env=acrobot", "total_timesteps=-5")
    forked, script = run_cli(tmp_path / "f", *args), run_cli(tmp_path / "s", *args, fork=False)
    assert script.returncode == 2 and script.stderr.startswith("copier-run: error: total_timesteps=-5"), script.describe()
    assert (forked.returncode, forked.stdout, forked.stderr.replace(str(tmp_path / "f"), "<tmp>")) == \
        (script.returncode, script.stdout, script.stderr.replace(str(tmp_path / "s"), "<tmp>"))
    assert not (tmp_path / "f" / "res").exists() and not (tmp_path / "s" / "res").exists()


def run_many(jobs: dict[str, tuple[Path, list[str]]]) -> dict[str, Result]:
    """Run independent CLI invocations concurrently; {name: (cwd, args)} -> {name: Result}."""
    with concurrent.futures.ThreadPoolExecutor(WORKERS) as pool:
        futures = {name: pool.submit(run_cli, cwd, *args) for name, (cwd, args) in jobs.items()}
        return {name: f.result() for name, f in futures.items()}


def ok(r: Result) -> Result:
    assert r.returncode == 0, r.describe()
    assert "Traceback" not in r.output, r.describe()
    return r


def run_base(res: Path, env: str, method: str, seed: int = 0) -> Path:
    return res / env / SPLIT.get(env, env) / method / f"seed_{seed}"


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def complete_rows(path: Path) -> list[dict]:
    """Rows of a CSV that may be being written (an unterminated last line is ignored)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


def without_wall(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def header(path: Path) -> list[str]:
    with open(path, newline="", encoding="utf-8") as f:
        return next(csv.reader(f))


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under root (relative path -> bytes)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def fnum(v: str) -> float:
    return float(v)


def by_iteration(rows: list[dict]) -> dict[int, list[str]]:
    out: dict[int, list[str]] = {}
    for r in rows:
        out.setdefault(int(r["iteration"]), []).append(r["view"])
    return out


def assert_complete(rows: list[dict], views: list[str], n: int) -> None:
    """Iterations 1..n, each with exactly one row per view, in order."""
    got = by_iteration(rows)
    assert sorted(got) == list(range(1, n + 1)), f"iterations {sorted(got)} != 1..{n}"
    for it, vs in got.items():
        assert sorted(vs) == sorted(views), f"iteration {it} has views {vs}, expected each of {views} once"
    assert [int(r["iteration"]) for r in rows] == sorted(int(r["iteration"]) for r in rows), "rows out of order"


# ------------------------------------------------------------------------------- 1. bad inputs


#: (id, overrides, key, value): exit 2, and one stderr line names the key and (unless None) the value
BAD = [
    ("env-group", ["env=nosuch"], "env", "nosuch"),
    ("env-id", ["env=gym", "env.id=NoSuch-v0"], "env.id", "NoSuch-v0"),
    ("env-id-missing", ["env=gym"], "env.id", "???"),
    ("env-kwargs-bad-value", ["+env.kwargs.max_episode_steps=0"], "env.kwargs", "max_episode_steps"),
    ("env-kwargs-unknown", ["+env.kwargs.nosuch=1"], "env.kwargs", "nosuch"),
    ("env-default-views", ["env.default_views=nosuch"], "env.default_views", "nosuch"),
    ("learner-group", ["learner=nosuch"], "learner", "nosuch"),
    ("learner-algo", ["learner.algo=nosuch"], "learner.algo", "nosuch"),
    ("exchange-group", ["exchange=nosuch"], "exchange", "nosuch"),
    ("method", ["method=nosuch"], "method", "nosuch"),
    ("views-split", ["views.split=nosuch"], "views.split", "nosuch"),
    ("view-out-of-range", ["views.a=[0,99]", "views.b=[1]"], "views.a", "99"),
    ("view-negative", ["views.a=[-1]", "views.b=[1]"], "views.a", "-1"),
    ("view-negative-alone", ["views.a=[-1]"], "views.a", "-1"),
    ("view-duplicated", ["views.a=[0,0]", "views.b=[1]"], "views.a", re.compile(r"\[0, ?0\]")),
    ("view-duplicated-alone", ["views.a=[0,0]"], "views.a", re.compile(r"\[0, ?0\]")),
    ("view-empty", ["views.a=[]", "views.b=[1]"], "views.a", "[]"),
    ("view-empty-alone", ["views.a=[]"], "views.a", "[]"),
    ("view-b-missing", ["views.a=[0,1]"], "views.b", None),
    ("total-timesteps-zero", ["total_timesteps=0"], "total_timesteps", "0"),
    ("total-timesteps-negative", ["total_timesteps=-4096"], "total_timesteps", "-4096"),
    ("total-timesteps-below-batch", ["total_timesteps=100"], "total_timesteps", "100"),
    ("total-timesteps-huge", ["total_timesteps=100000000000000000000"], "total_timesteps", "100000000000000000000"),
    ("eval-episodes-huge", ["eval_episodes=100000000000000000000"], "eval_episodes", "100000000000000000000"),
    ("eval-episodes-zero", ["eval_episodes=0"], "eval_episodes", "0"),
    ("eval-every-zero", ["eval_every=0"], "eval_every", "0"),
    ("checkpoint-every-huge", ["checkpoint_every=10000000000"], "checkpoint_every", "10000000000"),
    ("torch-threads-zero", ["torch_threads=0"], "torch_threads", "0"),
    ("seed-huge", ["seed=100000000000000000000"], "seed", "100000000000000000000"),
    ("lam-negative", ["lam=-1"], "lam", "-1"),
    ("lam-nan", ["lam=nan"], "lam", "nan"),
    ("lam-inf", ["lam=inf"], "lam", "inf"),
    ("lam-final-nan", ["lam_final=nan"], "lam_final", "nan"),
    ("seed-float", ["seed=1.5"], "seed", "1.5"),
    ("seed-string", ["seed=abc"], "seed", "abc"),
    ("seed-negative", ["seed=-1"], "seed", "-1"),
    ("policy-bits-negative", ["diagnostics.policy_bits=-100"], "diagnostics.policy_bits", "-100"),
    ("policy-bits-nan", ["diagnostics.policy_bits=nan"], "diagnostics.policy_bits", "nan"),
    ("sigma-one", ["diagnostics.sigma=1"], "diagnostics.sigma", "1"),
    ("ent-coef-nan", ["learner.ent_coef=nan"], "learner.ent_coef", "nan"),
    ("max-grad-norm-zero", ["learner.max_grad_norm=0"], "learner.max_grad_norm", "0"),
    ("max-grad-norm-inf", ["learner.max_grad_norm=inf"], "learner.max_grad_norm", "inf"),
    ("clip-range-negative", ["learner.clip_range=-0.2"], "learner.clip_range", "-0.2"),
    ("gae-lambda-above-one", ["learner.gae_lambda=1.5"], "learner.gae_lambda", "1.5"),
    ("vf-coef-nan", ["learner.vf_coef=nan"], "learner.vf_coef", "nan"),
    ("log-std-init-inf", ["learner.log_std_init=inf"], "learner.log_std_init", "inf"),
    ("gamma-zero", ["learner.gamma=0"], "learner.gamma", "0"),
    ("n-envs-huge", ["learner.n_envs=100000"], "learner.n_envs", "100000"),
    ("env-learner-gamma", ["env.learner.gamma=2"], "env.learner.gamma", "2"),
    ("learner-a-ent-coef", ["learner_a=pg", "learner_a.ent_coef=nan"], "learner_a.ent_coef", "nan"),
    ("unknown-key", ["nosuchkey=1"], "nosuchkey", None),
    ("unknown-key-plus", ["+foo=1"], "foo", "1"),
    ("unknown-key-plus-typo", ["+total_timestep=10"], "total_timestep", "10"),
    ("unknown-nested-key-plus", ["+learner.nosuch=1"], "learner.nosuch", "1"),
    ("overwrite-int", ["overwrite=1"], "overwrite", "1"),
    ("quiet-int", ["quiet=2"], "quiet", "2"),
    ("learner-bool-string", ["learner.ortho_init=yes"], "learner.ortho_init", "yes"),
    ("learner-bool-int", ["learner.ortho_init=0"], "learner.ortho_init", "0"),
    ("results-dir-empty", ["results_dir="], "results_dir", None),
    ("results-dir-unwritable", ["results_dir=/proc/copier-run-test"], "results_dir", "/proc/copier-run-test"),
    ("learner-a-batch", ["learner_a=ppo"], "learner_a.n_steps", "256"),
    ("cfg-job-bad-group", ["--cfg", "job", "env=hoper"], "env", "hoper"),
    ("multirun-bad-group", ["-m", "env=hoper"], "env", "hoper"),
    ("multirun-bad-value-in-sweep", ["-m", "seed=0,1", "lam=0.1,-1"], "lam", "-1"),
    ("multirun-bad-bool-in-sweep", ["-m", "overwrite=false,1"], "overwrite", "1"),
]


#: the cases also run as a real process (exit status, no traceback from the interpreter itself)
SUBPROCESS = ["env-group", "env-kwargs-bad-value", "eval-episodes-huge", "overwrite-int", "unknown-key-plus",
              "seed-string", "view-empty-alone", "results-dir-unwritable", "cfg-job-bad-group", "multirun-bad-group",
              "multirun-bad-value-in-sweep"]


def _case(p):
    return p.values if hasattr(p, "values") else p


def _argv(overrides: list[str]) -> list[str]:
    # flags (-m, --cfg job) first, as Hydra's argparse wants; the case's own values after TINY's
    flags = overrides[:2] if overrides[0] == "--cfg" else overrides[:1] if overrides[0] == "-m" else []
    return [*flags, *TINY, *overrides[len(flags):]]


@pytest.fixture(scope="module")
def bad_results(tmp_path_factory) -> dict[str, Result]:
    base = tmp_path_factory.mktemp("bad")
    jobs = {}
    for p in BAD:
        name, overrides, _, _ = _case(p)
        if name in SUBPROCESS:
            jobs[name] = (base / name, _argv(overrides))
    return run_many(jobs)


def run_entry(cwd: Path, args: list[str], capsys, monkeypatch) -> Result:
    """The console script's entry point in this process (same code path, no interpreter start)."""
    from copier_run import cli as cli_module

    cwd.mkdir(parents=True, exist_ok=True)
    res = cwd / "res"
    argv = list(args) if any(a.startswith("results_dir=") for a in args) else [*args, f"results_dir={res}"]
    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", ["copier-run", *argv])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        cli_module.entry()
    out = capsys.readouterr()
    return Result(argv, cwd, res, exc.value.code, out.out, out.err)


def assert_wrote_nothing(r: Result) -> None:
    assert not r.res.exists() or not any(r.res.iterdir()), f"results_dir not empty: {list(r.res.rglob('*'))}"
    assert not (r.cwd / "outputs").exists(), "outputs/ created"
    assert not (r.cwd / "multirun").exists(), "multirun/ created"
    assert not list(r.cwd.rglob("*.log")), f".log files: {list(r.cwd.rglob('*.log'))}"
    assert not list(r.cwd.iterdir()), f"cwd not empty: {list(r.cwd.rglob('*'))}"


def assert_names(stderr: str, key: str, value) -> None:
    """Some single stderr line names the key and (unless None) the value."""
    def has_value(line):
        if value is None:
            return True
        return bool(value.search(line)) if isinstance(value, re.Pattern) else value in line

    lines = [ln for ln in stderr.splitlines() if key in ln and has_value(ln)]
    assert lines, f"no stderr line names {key!r} and {value!r}:\n{stderr}"


def assert_one_line_naming(r: Result, key: str, value) -> None:
    assert r.returncode == 2, r.describe()
    assert "Traceback" not in r.output, r.describe()
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("copier-run: error: "), r.describe()
    assert_names(r.stderr, key, value)
    # the line names this key first ("key=value: why"), not some other key
    assert lines[0].removeprefix("copier-run: error: ").startswith(key), r.describe()
    assert_wrote_nothing(r)


@pytest.mark.parametrize(
    "name,overrides,key,value",
    [p if hasattr(p, "values") else pytest.param(*p, id=p[0]) for p in BAD],
)
def test_bad_input_fails_cleanly(tmp_path, capsys, monkeypatch, name, overrides, key, value):
    assert_one_line_naming(run_entry(tmp_path / "cwd", _argv(overrides), capsys, monkeypatch), key, value)


@pytest.mark.parametrize("name", SUBPROCESS)
def test_bad_input_fails_cleanly_as_a_process(bad_results, name):
    (_, _, key, value), = [_case(p) for p in BAD if _case(p)[0] == name]
    assert_one_line_naming(bad_results[name], key, value)


def test_results_dir_that_is_a_file_is_refused(tmp_path):
    target = tmp_path / "a-file"
    target.write_text("not a folder\n")
    cwd = tmp_path / "cwd"
    r = run_cli(cwd, *TINY, res=target)
    assert r.returncode == 2 and "Traceback" not in r.output, r.describe()
    assert r.stderr.strip().splitlines() == [f"copier-run: error: results_dir={target}: {target} exists and is not a folder"]
    assert target.read_text() == "not a folder\n"
    assert_wrote_nothing(Result(r.args, cwd, cwd / "res", r.returncode, r.stdout, r.stderr))


def test_bad_multirun_fails_before_any_job(tmp_path):
    # the bad value is in the last job of the sweep: no job runs, no sweep folder is made
    r = run_cli(tmp_path, "-m", *TINY, "seed=0,1,2", "eval_every=1,0")
    assert r.returncode == 2, r.describe()
    assert "Traceback" not in r.output and len(r.stderr.strip().splitlines()) == 1, r.describe()
    assert_names(r.stderr, "eval_every", "0")
    assert_wrote_nothing(r)


# ------------------------------------------------------- a base run shared by several tests


@pytest.fixture(scope="module")
def base_run(shared_runs) -> Result:
    """CoPiEr on Acrobot, seed 0, TINY budget: 8 iterations per view (made once per session, conftest.py)."""
    return shared_runs.get("tiny")


def copy_base(base_run: Result, tmp_path: Path) -> Path:
    res = tmp_path / "res"
    shutil.copytree(base_run.res, res)
    return res


@pytest.mark.parametrize(
    "override,key,new",
    [("lam=0.5", "lam", "0.5"), ("exchange=none", "exchange.mode", "none"),
     ("learner.learning_rate=0.0123", "learner.learning_rate", "0.0123")],
)
def test_rerun_with_different_config_is_refused(base_run, tmp_path, override, key, new):
    res = copy_base(base_run, tmp_path)
    before = snapshot(res)
    stem = run_base(res, "acrobot", "copier")
    csv_path = stem.with_suffix(".csv")
    csv_bytes = csv_path.read_bytes()
    saved = yaml.safe_load(stem.with_suffix(".yaml").read_text())
    for part in key.split("."):
        saved = saved[part]
    old = str(saved)
    assert old != new
    r = run_cli(tmp_path, *TINY, override, res=res)
    assert r.returncode != 0, r.describe()
    assert "Traceback" not in r.output, r.describe()
    assert_names(r.stderr, key, None)
    assert old in r.stderr and new in r.stderr, r.stderr
    assert csv_path.read_bytes() == csv_bytes, "the existing CSV was modified"
    assert snapshot(res) == before, "files under results_dir changed"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"], "something was written to cwd"


def test_a_baseline_is_the_same_run_whatever_lam_and_the_exchange_say(method_runs, tmp_path):
    # single-view PG never reads lam or the exchange: a rerun with others finds the run complete
    # (the run is a copy of method_runs' single-view run on Acrobot, made with env.lam and the
    # interactive exchange)
    res = tmp_path / "a" / "res"
    shutil.copytree(ok(method_runs[("acrobot", "single")]).res, res)
    stem = run_base(res, "acrobot", "single")
    lam = yaml.safe_load(stem.with_suffix(".yaml").read_text())["lam"]
    assert lam != 0.1
    before = snapshot(res)
    again = run_cli(tmp_path / "a", *TINY, "method=single", "lam=0.1", "exchange=trajectory", "quiet=false", res=res)
    assert again.returncode == 0, again.describe()
    assert "complete" in again.stdout and "skipping" in again.stdout, again.describe()
    assert snapshot(res) == before
    assert yaml.safe_load(stem.with_suffix(".yaml").read_text())["lam"] == lam  # the record is untouched
    # while for CoPiEr the same change is another run (test_rerun_with_different_config_is_refused)


def test_env_lam_counts_only_through_the_lam_it_resolves_to(base_run, tmp_path):
    # base_run took lam from env.lam; the same lam given explicitly with another env.lam (the
    # default it no longer uses) is the same run: complete, skipped
    res = copy_base(base_run, tmp_path)
    before = snapshot(res)
    saved = yaml.safe_load(run_base(res, "acrobot", "copier").with_suffix(".yaml").read_text())
    assert saved["lam"] == saved["env"]["lam"] != 0.5
    r = run_cli(tmp_path, *TINY, f"lam={saved['lam']}", "env.lam=0.5", "quiet=false", res=res)
    assert r.returncode == 0 and "skipping" in r.stdout, r.describe()
    assert snapshot(res) == before


# ------------------------------------------------------------------ 2. complete run, overwrite


def test_rerun_of_complete_run_is_skipped_and_overwrite_reruns(base_run, tmp_path):
    res = copy_base(base_run, tmp_path)  # another results_dir: a runtime key, not a config change
    stem = run_base(res, "acrobot", "copier")
    before = snapshot(res)

    r = ok(run_cli(tmp_path, *TINY, "quiet=false", res=res))  # quiet is a runtime key too
    assert "complete" in r.stdout.lower(), r.describe()
    assert "starting" not in r.stdout and "resuming" not in r.stdout, r.describe()
    assert snapshot(res) == before, "a complete run was modified by its rerun"

    old_meta = json.loads(stem.with_suffix(".json").read_text())
    old_rows = read_rows(stem.with_suffix(".csv"))
    r = ok(run_cli(tmp_path, *TINY, "quiet=false", "overwrite=true", res=res))
    assert "complete:" not in r.stdout and "starting" in r.stdout, r.describe()
    meta = json.loads(stem.with_suffix(".json").read_text())
    assert meta["status"] == "complete"
    assert meta["started"] != old_meta["started"], "overwrite=true did not rerun"
    rows = read_rows(stem.with_suffix(".csv"))
    assert_complete(rows, ["A", "B"], T // 2 // BATCH)
    assert without_wall(rows) == without_wall(old_rows), "the rerun of the same seed differs"


# -------------------------------------------------------------------- 3. resume after kill -9

RESUME = ["total_timesteps=24576", "learner.n_steps=128", "learner.n_envs=8", "eval_episodes=2", "eval_every=1",
          "checkpoint_every=2"]  # copier: 12 iterations of 1024 steps per view
RESUME_ITERS = 12


def test_resume_after_kill_matches_uninterrupted_run(shared_runs, tmp_path):
    killed_dir = tmp_path / "killed"
    killed_dir.mkdir()
    # the uninterrupted run, meanwhile (made once per session: test_hardening compares with it too)
    ref_future = shared_runs.start("resume-ref")
    res = killed_dir / "res"
    stem = run_base(res, "acrobot", "copier")
    csv_path = stem.with_suffix(".csv")
    argv = [*cli(), *RESUME, f"results_dir={res}"]
    with open(killed_dir / "out1", "w") as out, open(killed_dir / "err1", "w") as err:
        proc = subprocess.Popen(argv, cwd=killed_dir, stdout=out, stderr=err, env=child_env())
        deadline = time.monotonic() + 300
        try:
            while time.monotonic() < deadline and proc.poll() is None:
                done = [it for it, vs in by_iteration(complete_rows(csv_path)).items() if len(vs) == 2]
                if len(done) >= 5:
                    break
                time.sleep(0.02)
            proc.send_signal(signal.SIGKILL)
        finally:
            proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, (
        f"the run was not killed mid-way (rc={proc.returncode}): {(killed_dir / 'err1').read_text()[-2000:]}"
    )
    at_kill = complete_rows(csv_path)
    assert 5 <= max(int(r["iteration"]) for r in at_kill) < RESUME_ITERS
    assert json.loads(stem.with_suffix(".json").read_text())["status"] == "running"
    assert list(stem.with_suffix(".ckpt").glob("iter_*/COMPLETE")), "no checkpoint before the kill"

    r = ok(run_cli(killed_dir, *RESUME, res=res))
    assert "resuming at iteration" in r.stdout, r.describe()
    ref = ok(ref_future.result())

    rows = read_rows(csv_path)
    assert header(csv_path) == COLUMNS
    assert_complete(rows, ["A", "B"], RESUME_ITERS)
    assert len(rows) == 2 * RESUME_ITERS
    assert json.loads(stem.with_suffix(".json").read_text())["status"] == "complete"
    ref_rows = read_rows(run_base(ref.res, "acrobot", "copier").with_suffix(".csv"))
    assert without_wall(rows) == without_wall(ref_rows), "the resumed run differs from the uninterrupted one"


#: the CLI, with a SIGKILL of itself at the moment checkpoint ``iter_<KILL_AT>`` would be saved, i.e.
#: after that iteration's CSV rows are on disk: a kill -9 at a chosen instant instead of a random one
KILLER = """
import os, signal, sys
import copier_run.control.checkpoint as ckpt
_save = ckpt.save
def save(root, iteration, *args, **kwargs):
    if iteration == int(os.environ["COPIER_TEST_KILL_AT"]):
        os.kill(os.getpid(), signal.SIGKILL)
    return _save(root, iteration, *args, **kwargs)
ckpt.save = save
from copier_run.cli import entry
sys.argv[0] = "copier-run"
entry()
"""


def run_killed_at(cwd: Path, iteration: int, *args: str) -> Result:
    cwd.mkdir(parents=True, exist_ok=True)
    res = cwd / "res"
    argv = [*args, f"results_dir={res}"]
    env = {**child_env(), "COPIER_TEST_KILL_AT": str(iteration)}
    p = subprocess.run([sys.executable, "-c", KILLER, *argv], cwd=cwd, capture_output=True, text=True,
                       timeout=TIMEOUT, env=env)
    r = Result(argv, cwd, res, p.returncode, p.stdout, p.stderr)
    assert r.returncode == -signal.SIGKILL, r.describe()
    return r


def test_resume_mujoco_and_mixed_learners_matches_uninterrupted_run(tmp_path):
    """Hopper (MuJoCo state restored mid-episode), view A on PPO, view B on pg: kill at iteration 6."""
    args = [*TINY, "quiet=false", "env=hopper", "learner_a=ppo", "learner_a.n_steps=64", "learner_a.n_envs=4",
            "checkpoint_every=2"]
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        ref_future = pool.submit(run_cli, tmp_path / "ref", *args)
        killed = run_killed_at(tmp_path / "killed", 6, *args)
        stem = run_base(killed.res, "hopper", "copier")
        assert max(by_iteration(read_rows(stem.with_suffix(".csv")))) == 6
        assert [p.name for p in stem.with_suffix(".ckpt").glob("iter_*")] == ["iter_000004"]
        r = ok(run_cli(killed.cwd, *args))
        ref = ok(ref_future.result())
    assert "resuming at iteration 5" in r.stdout, r.describe()
    rows = read_rows(stem.with_suffix(".csv"))
    assert_complete(rows, ["A", "B"], T // 2 // BATCH)
    ref_rows = read_rows(run_base(ref.res, "hopper", "copier").with_suffix(".csv"))
    assert without_wall(rows) == without_wall(ref_rows), "the resumed run differs from the uninterrupted one"


def test_kill_after_last_rows_before_final_checkpoint(base_run, tmp_path):
    n = T // 2 // BATCH
    args = [*TINY, "checkpoint_every=3"]  # checkpoints at 3, 6 and 8
    killed = run_killed_at(tmp_path, n, *args)
    stem = run_base(killed.res, "acrobot", "copier")
    assert max(by_iteration(read_rows(stem.with_suffix(".csv")))) == n  # every row is on disk

    ok(run_cli(tmp_path, *args))
    meta = json.loads(stem.with_suffix(".json").read_text())
    ckpts = [p.name for p in stem.with_suffix(".ckpt").glob("iter_*")]
    rows = read_rows(stem.with_suffix(".csv"))
    base_rows = read_rows(run_base(base_run.res, "acrobot", "copier").with_suffix(".csv"))
    assert without_wall(rows) == without_wall(base_rows)
    assert ckpts == [f"iter_{n:06d}"], f"final checkpoint missing: {ckpts}"
    assert meta["status"] == "complete", f"status {meta['status']!r} after a rerun that exited 0"


# ---------------------------------------------------------------------------- 4. determinism


def test_same_seed_same_csv_other_seed_differs(base_run, shared_runs, tmp_path):
    shared_runs.start("tiny-seed1")  # seed 1 meanwhile (made once per session: test_sweeps reads it too)
    again_run = run_cli(tmp_path / "again", *TINY)  # a second, independent process with seed 0
    base = read_rows(run_base(base_run.res, "acrobot", "copier").with_suffix(".csv"))
    again = read_rows(run_base(ok(again_run).res, "acrobot", "copier").with_suffix(".csv"))
    other = read_rows(run_base(shared_runs.get("tiny-seed1").res, "acrobot", "copier", seed=1).with_suffix(".csv"))
    assert len(base) == 2 * T // 2 // BATCH
    assert without_wall(again) == without_wall(base), "same seed, different CSV"
    assert [r["wall_time_s"] for r in again] != ["0.0"] * len(again)
    assert len(other) == len(base)
    assert [(r["iteration"], r["view"], r["timesteps"]) for r in other] == [
        (r["iteration"], r["view"], r["timesteps"]) for r in base
    ]
    for col in ("return_mean", "train_return_mean", "kl", "entropy"):
        assert [r[col] for r in other] != [r[col] for r in base], f"seed=1 gives the same {col} as seed=0"


# ------------------------------------------------------------------ 5. every method end to end

METHODS = ["copier", "single", "union", "full"]
ENVS = ["acrobot", "hopper"]


@pytest.fixture(scope="module")
def method_runs(tmp_path_factory, base_run) -> dict[tuple[str, str], Result]:
    base = tmp_path_factory.mktemp("methods")
    # CoPiEr on Acrobot is base_run (acrobot and copier are the defaults): not made twice
    jobs = {(env, m): (base / f"{env}-{m}", [*TINY, f"env={env}", f"method={m}"]) for env in ENVS for m in METHODS
            if (env, m) != ("acrobot", "copier")}
    return {**run_many(jobs), ("acrobot", "copier"): base_run}


def is_nan(v: str) -> bool:
    return math.isnan(float(v))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("env", ENVS)
def test_method_end_to_end(method_runs, env, method):
    r = ok(method_runs[(env, method)])
    stem = run_base(r.res, env, method)
    csv_path = stem.with_suffix(".csv")
    assert csv_path.exists(), f"no CSV at {csv_path}: {list(r.res.rglob('*.csv'))}"
    assert header(csv_path) == COLUMNS
    rows = read_rows(csv_path)
    text = stem.with_suffix(".yaml").read_text()
    cfg = yaml.safe_load(text)

    views = ["full"] if method == "full" else ["A", "B"]
    per_policy = T // 2 if method == "copier" else T
    n = per_policy // BATCH
    n_policies = {"copier": 2, "single": 2, "union": 1, "full": 1}[method]
    assert_complete(rows, views, n)

    # equal-budget accounting, per iteration and at the end
    for row in rows:
        it = int(row["iteration"])
        assert int(row["timesteps"]) == it * BATCH, row
        assert int(row["total_timesteps"]) == it * BATCH * n_policies, row
        assert math.isfinite(fnum(row["return_mean"])) and math.isfinite(fnum(row["return_std"])), row
    final = [row for row in rows if int(row["iteration"]) == n]
    assert {int(row["timesteps"]) for row in final} == {per_policy}
    assert {int(row["total_timesteps"]) for row in final} == {per_policy * n_policies}

    if method == "copier":
        assert all(math.isfinite(fnum(row["kl"])) for row in rows), "copier rows need a finite kl"
        assert all(math.isfinite(fnum(row["aux_loss"])) for row in rows), "interactive exchange: finite aux_loss"
        assert {fnum(row["lam"]) for row in rows} == {cfg["lam"]}
    else:
        assert all(is_nan(row["aux_loss"]) for row in rows), "baselines train without an auxiliary loss"
        assert {fnum(row["lam"]) for row in rows} == {0.0}
    if method in ("union", "full"):
        assert all(is_nan(row["kl"]) for row in rows), "union/full have no partner: kl must be NaN"
    assert {row["teacher"] for row in rows} == {""}

    # the resolved config (lam: ${env.lam} in configs/config.yaml)
    assert "${" not in text, "config not resolved"
    assert cfg["method"] == method and cfg["seed"] == 0 and cfg["total_timesteps"] == T
    assert cfg["env"]["id"] == {"acrobot": "Acrobot-v1", "hopper": "Hopper-v5"}[env]
    assert isinstance(cfg["lam"], float) and cfg["lam"] == cfg["env"]["lam"] > 0
    assert cfg["learner"]["n_steps"] == 64 and cfg["learner"]["n_envs"] == 4 and cfg["learner"]["algo"] == "pg"
    assert cfg["exchange"]["mode"] == "interactive" and cfg["results_dir"] == str(r.res)

    # the metadata
    meta = json.loads(stem.with_suffix(".json").read_text())
    assert meta["status"] == "complete" and meta["iterations"] == n
    assert meta["train_timesteps"] == per_policy * n_policies
    for pkg in ("torch", "stable-baselines3", "gymnasium", "hydra-core", "numpy"):
        assert meta["versions"].get(pkg), f"no version of {pkg} in {meta['versions']}"
    if env == "hopper":
        assert meta["versions"].get("mujoco")

    # the policies in the final checkpoint
    from copier_run.control.learners.pg import VPG

    ckpts = sorted(stem.with_suffix(".ckpt").glob("iter_*"))
    assert [c.name for c in ckpts] == [f"iter_{n:06d}"], "one complete, final checkpoint expected"
    assert (ckpts[0] / "COMPLETE").exists()
    names = {"copier": ["A", "B"], "single": ["A", "B"], "union": ["union"], "full": ["full"]}[method]
    assert sorted(p.stem for p in ckpts[0].glob("*.zip")) == names
    for name in names:
        model = VPG.load(ckpts[0] / f"{name}.zip", device="cpu")
        dim = FULL_DIM[env] if name in ("union", "full") else VIEW_DIM[(env, name)]
        assert model.observation_space.shape == (dim,)
        assert model.num_timesteps == per_policy


# ------------------------------------------------- 6. three views, mixed learners, exchanges


@pytest.fixture(scope="module")
def feature_runs(tmp_path_factory, shared_runs) -> dict[str, Result]:
    base = tmp_path_factory.mktemp("features")
    # the exchanges' runs are test_teaching's, made once per session (conftest.py): TINY evaluated
    # only at the end, lam = 1; Hopper episodes end early, so sampled returns (and so a teacher)
    # exist from the start
    shared = {"trajectory": shared_runs.start("teach-trajectory"), "none": shared_runs.start("teach-none")}
    jobs = {
        "thirds": [*TINY, "views=thirds"],
        "mixed": [*TINY, "learner_a=ppo", "learner_a.n_steps=64", "learner_a.n_envs=4"],
    }
    return {**run_many({k: (base / k, v) for k, v in jobs.items()}), **{k: f.result() for k, f in shared.items()}}


def test_three_views(feature_runs):
    r = ok(feature_runs["thirds"])
    rows = read_rows(r.res / "acrobot" / "thirds" / "copier" / "seed_0.csv")
    n = (T // 3) // BATCH  # 1365 steps per view -> 5 iterations
    assert_complete(rows, ["A", "B", "C"], n)
    assert all(math.isfinite(fnum(row["kl"])) for row in rows)
    assert {int(row["timesteps"]) for row in rows if int(row["iteration"]) == n} == {n * BATCH}
    assert int(rows[-1]["total_timesteps"]) == 3 * n * BATCH
    from copier_run.control.learners.pg import VPG

    (ckpt,) = (r.res / "acrobot" / "thirds" / "copier" / "seed_0.ckpt").glob("iter_*")
    for name in "ABC":
        model = VPG.load(ckpt / f"{name}.zip", device="cpu")
        assert model.observation_space.shape == (4,)  # each third drops 2 of 6 coordinates


def test_mixed_learners(feature_runs):
    r = ok(feature_runs["mixed"])
    stem = run_base(r.res, "acrobot", "copier")
    rows = read_rows(stem.with_suffix(".csv"))
    assert_complete(rows, ["A", "B"], T // 2 // BATCH)
    cfg = yaml.safe_load(stem.with_suffix(".yaml").read_text())
    assert cfg["learner_a"]["algo"] == "ppo" and cfg["learner"]["algo"] == "pg" and cfg.get("learner_b") is None
    (ckpt,) = stem.with_suffix(".ckpt").glob("iter_*")
    data = {v: json.loads(zipfile.ZipFile(ckpt / f"{v}.zip").read("data")) for v in "AB"}
    assert "clip_range" in data["A"] and "n_epochs" in data["A"], "view A was not trained by PPO"
    assert "baseline" in data["B"] and "clip_range" not in data["B"], "view B was not trained by pg"
    from stable_baselines3 import PPO

    from copier_run.control.learners.pg import VPG

    ppo = PPO.load(ckpt / "A.zip", device="cpu")
    assert ppo.n_epochs == 10 and ppo.num_timesteps == T // 2
    vpg = VPG.load(ckpt / "B.zip", device="cpu")
    assert vpg.num_timesteps == T // 2


def test_trajectory_exchange_names_teacher(feature_runs):
    r = ok(feature_runs["trajectory"])
    stem = run_base(r.res, "hopper", "copier")
    rows = read_rows(stem.with_suffix(".csv"))
    lam = yaml.safe_load(stem.with_suffix(".yaml").read_text())["lam"]
    assert lam > 0
    assert_complete(rows, ["A", "B"], T // 2 // BATCH)
    teachers = [row["teacher"] for row in rows]
    assert set(teachers) <= {"", "A", "B"}, set(teachers)
    assert set(teachers) != {""}, "no iteration had a teacher"
    for row in rows:
        if row["teacher"]:
            assert row["teacher"] != row["view"], "a view taught itself"
            assert fnum(row["lam"]) == lam and math.isfinite(fnum(row["aux_loss"])), row
    for it, group in _group(rows).items():
        named = {row["teacher"] for row in group} - {""}
        assert len(named) <= 1, f"iteration {it} names several teachers"
        if named:  # the teacher's own row imitates nobody
            (t,) = named
            (own,) = [row for row in group if row["view"] == t]
            assert own["teacher"] == "" and fnum(own["lam"]) == 0.0 and is_nan(own["aux_loss"])


def _group(rows):
    out = {}
    for row in rows:
        out.setdefault(int(row["iteration"]), []).append(row)
    return out


def test_no_exchange(feature_runs):
    r = ok(feature_runs["none"])
    rows = read_rows(run_base(r.res, "acrobot", "copier").with_suffix(".csv"))
    assert_complete(rows, ["A", "B"], T // 2 // BATCH)
    assert all(is_nan(row["aux_loss"]) for row in rows)
    assert {fnum(row["lam"]) for row in rows} == {0.0}
    assert {row["teacher"] for row in rows} == {""}
    assert all(math.isfinite(fnum(row["kl"])) for row in rows), "kl is a diagnostic and stays finite"


# ------------------------------------------------------------------------ 7. joblib multirun


def test_joblib_multirun(tmp_path):
    r = ok(run_cli(tmp_path, "-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "seed=0,1", *TINY))
    metas = []
    for seed in (0, 1):
        stem = run_base(r.res, "acrobot", "copier", seed)
        assert stem.with_suffix(".csv").exists(), f"seed {seed}: no CSV; {list(r.res.rglob('*.csv'))}"
        assert_complete(read_rows(stem.with_suffix(".csv")), ["A", "B"], T // 2 // BATCH)
        assert yaml.safe_load(stem.with_suffix(".yaml").read_text())["seed"] == seed
        metas.append(json.loads(stem.with_suffix(".json").read_text()))
    assert [m["status"] for m in metas] == ["complete", "complete"]
    a, b = (read_rows(run_base(r.res, "acrobot", "copier", s).with_suffix(".csv")) for s in (0, 1))
    assert without_wall(a) != without_wall(b)


def test_version_is_the_projects_and_runs_nothing(tmp_path):
    import tomllib

    expected = tomllib.loads((Path(__file__).resolve().parent.parent / "pyproject.toml").read_text())["project"]["version"]
    for flag in ("--version", "-V"):
        p = subprocess.run([*cli(), flag], cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT, env=child_env())
        assert (p.returncode, p.stdout, p.stderr) == (0, f"copier-run {expected}\n", "")
    assert list(tmp_path.iterdir()) == []  # no outputs/ or multirun/ folder: Hydra never started
