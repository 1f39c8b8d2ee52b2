"""A signal to a sweep whose jobs run in other processes (the joblib launcher): every running job
records where it stopped (metadata ``interrupted``, never left ``running`` by a SIGKILL from joblib's
abort), no job starts after the signal, and the sweep ends with one closing line and 128 + the
signal's number. A signal to the sweep's own process alone lets the running jobs finish.

The sweep runs in a process group of its own, as a terminal's foreground job does, so a SIGINT to
the group is what Ctrl-C sends. The moment is marked by files the jobs write, never a fixed sleep.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

from test_cli import child_env, cli, ok, run_cli

#: a run of two test graphs; at 300-400 vertices one SCIP solve of a test graph takes long enough (the
#: scale's 300-node budget: about 12 s) that a signal sent once both jobs have started finds them
#: inside their first solve; at 100-200 a job takes about 4 s
MVC = ["env=mvc", "experiment=mvc_smoke", "env.rounds=1",
       "env.sizes={labelled: 1, unlabelled: 1, validation: 0, test: 2}", "env.label_time_limit=1",
       "env.best_time_limit=1", "env.label_jobs=1"]
STOPPING = ("copier-run: stopping ({}): no new sweep job starts, the running ones record where they stop; "
            "a second signal kills them")
SWEEP = ["-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "method=scip,oracle,greedy"]


def labelled(base: Path, scale: str) -> Path:
    """The instances and labels at ``scale`` (method=labels), made before the sweep."""
    ok(run_cli(base, *MVC, f"env.scale={scale}", "method=labels", "quiet=true", f"env.data_dir={base / 'data'}"))
    return base / "data"


def sweep(cwd: Path, scale: str) -> subprocess.Popen:
    """The sweep in a process group of its own, SIGINT's default handler restored (as a terminal gives it)."""
    data = labelled(cwd, scale)
    out, err = open(cwd / "out", "w"), open(cwd / "err", "w")
    args = [*SWEEP, *MVC, f"env.scale={scale}", "quiet=false", f"env.data_dir={data}", f"results_dir={cwd / 'res'}", f"hydra.sweep.dir={cwd / 'multirun'}"]
    return subprocess.Popen([*cli(), *args], cwd=cwd, stdout=out, stderr=err, env=child_env(), start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def stem(cwd: Path, method: str, scale: str = "300-400") -> Path:
    return cwd / "res" / "mvc" / scale / method / "seed_0"


def meta(cwd: Path, method: str, scale: str = "300-400") -> dict:
    return json.loads(stem(cwd, method, scale).with_suffix(".json").read_text())


def signal_once_running(proc: subprocess.Popen, cwd: Path, send, timeout: float = 300) -> tuple[int, list[str]]:
    """Once scip's and oracle's runs have both said their (baseline's empty) round 1 is done, so
    both are at their first test solve, ``send()``; then wait for the sweep's end: (exit code, the
    lines on stderr). The group is killed if the test fails meanwhile."""
    try:
        deadline = time.monotonic() + timeout
        while (cwd / "out").read_text().count("copier-run: round 1/1 done") < 2:
            assert proc.poll() is None, (cwd / "err").read_text()
            assert time.monotonic() < deadline, "the jobs did not start in time"
            time.sleep(0.02)
        send()
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, (cwd / "err").read_text().strip().splitlines()


def test_ctrl_c_to_a_joblib_sweep_marks_every_running_job_interrupted_and_starts_no_other(tmp_path):
    proc = sweep(tmp_path, "300-400")
    rc, lines = signal_once_running(proc, tmp_path, lambda: os.killpg(proc.pid, signal.SIGINT))
    text = "\n".join(lines)
    assert rc == 130, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    for method in ("scip", "oracle"):  # both were in a SCIP solve of the first test graph
        m = meta(tmp_path, method)
        assert m["status"] == "interrupted" and m["signal"] == "SIGINT", (method, m)
        assert m["where"] == "in the test solves at instance test_000", (method, m)
        assert not list(stem(tmp_path, method).with_suffix(".solutions").rglob("*.json")), method  # no truncated solve
    assert not stem(tmp_path, "greedy").parent.exists()  # the queued job never started, wrote nothing
    said = [line for line in lines if line.startswith("copier-run:")]
    assert said == lines, text  # nothing but copier-run's own lines
    assert said[0] == STOPPING.format("SIGINT"), text  # the sweep's process got Ctrl-C too
    assert said.count("copier-run: interrupted (SIGINT) in the test solves at instance test_000; "
                      "rerun the same command to resume at that instance") == 2, text
    assert "copier-run: not started: the sweep was stopped (SIGINT); rerun the same command to run it" in said, text
    assert said[-1] == ("copier-run: interrupted (SIGINT): 3 of 3 sweep jobs stopped or not started (method=scip; "
                        "method=oracle; method=greedy), each recorded where it was; rerun the same command to resume "
                        "(complete runs are skipped)"), text
    assert len(said) == 5, text


def test_a_signal_to_the_sweeps_process_alone_lets_the_running_jobs_finish_and_starts_no_other(tmp_path):
    proc = sweep(tmp_path, "100-200")  # the two running jobs finish in seconds once the sweep's process is stopped
    rc, lines = signal_once_running(proc, tmp_path, lambda: proc.send_signal(signal.SIGTERM))
    text = "\n".join(lines)
    assert rc == 143, text
    assert lines[0] == STOPPING.format("SIGTERM"), text
    for method in ("scip", "oracle"):
        assert meta(tmp_path, method, "100-200")["status"] == "complete", method
        assert len(list(stem(tmp_path, method, "100-200").with_suffix(".solutions").rglob("test_*.json"))) == 2, method
    assert not stem(tmp_path, "greedy", "100-200").parent.exists()
    assert lines[-1].startswith("copier-run: interrupted (SIGTERM): 1 of 3 sweep jobs stopped or not started "
                                "(method=greedy)"), text
