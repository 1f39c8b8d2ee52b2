"""Runs that several test files read, each made once per session (``shared_runs``).

Every control run through the CLI costs ~20 s of CPU, 6 of them only to start the interpreter and
import torch; test_cli, test_hardening, test_sweeps and test_teaching each made the same few runs for
themselves (and test_mvc_run, test_path_run and test_comb_integrity the same tiny MVC and path runs).
A shared run starts on first use in a background thread (so a test can make its own run meanwhile,
as ``run_many`` does), and its Result (or folder) is returned once it is done. Tests only read a
shared run; a test that changes one copies it first (``shutil.copytree``).

Under pytest-xdist the test files are spread over workers, and files on both workers read the same
runs (``tiny`` is read by test_cli, test_hardening and test_sweeps): each run is made once for the
whole session, in the session's common temporary folder, by whichever worker asks first; the other
waits on the run's file lock and reads the pickled result (the pattern of pytest-xdist's docs).
"""

from __future__ import annotations

import concurrent.futures
import fcntl
import os
import pickle

# before torch is imported: the CLI runs are forks of this process (forkrun.py), which must hold no
# OpenMP worker threads when it forks; the runs set their own thread count (torch_threads)
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest


def _tiny(cwd, *extra):
    from test_cli import TINY, ok, run_cli

    return ok(run_cli(cwd, *TINY, *extra))


def _teach(cwd, *extra):
    from test_cli import ok, run_cli
    from test_teaching import TEACH

    return ok(run_cli(cwd, *TEACH, *extra))


def _comb(cwd, family):
    from test_cli import ok, run_cli

    if family == "mvc":
        from test_mvc_run import TINY_MVC as args
    else:
        from test_path_run import TINY_PATH as args
    return ok(run_cli(cwd, *args, f"env.data_dir={cwd / 'data'}"))


def _resume_reference(cwd):
    from test_cli import RESUME, ok, run_cli

    return ok(run_cli(cwd, *RESUME))


def _killed_at_6(cwd):
    from test_cli import TINY, run_killed_at

    run_killed_at(cwd, 6, *TINY, "checkpoint_every=2")
    return cwd / "res"


#: name -> how it is made (from its own cwd). checkpoint_every is a runtime key (copier_run.config):
#: a run made with the default is the same run as one made with checkpoint_every=2, and once
#: complete both hold only their final checkpoint
SHARED = {
    # CoPiEr on Acrobot, seed 0, TINY budget (8 iterations per view): test_cli's base_run
    "tiny": lambda cwd: _tiny(cwd),
    "tiny-seed1": lambda cwd: _tiny(cwd, "seed=1"),
    # test_cli.RESUME uninterrupted (12 iterations per view): the reference of the resumed runs
    "resume-ref": _resume_reference,
    # TINY with checkpoints every 2 iterations, killed -9 at iteration 6: rows 1..6, checkpoint 4
    # (the folder passed as results_dir)
    "killed-at-6": _killed_at_6,
    # test_teaching.TEACH (TINY, evaluated once at the end, lam = 1) with no exchange, and with the
    # trajectory exchange on Hopper: test_teaching's thresholds are measured on these; test_cli's
    # exchange tests read the same runs
    "teach-none": lambda cwd: _teach(cwd, "exchange=none"),
    "teach-trajectory": lambda cwd: _teach(cwd, "env=hopper", "exchange=trajectory"),
    # test_mvc_run.TINY_MVC and test_path_run.TINY_PATH complete, their instances in <cwd>/data
    # (Result.cwd): the runs those files check, and test_comb_integrity's, which damage copies of them
    "mvc-tiny": lambda cwd: _comb(cwd, "mvc"),
    "path-tiny": lambda cwd: _comb(cwd, "path"),
}


class SharedRuns:
    def __init__(self, base):
        self.base = base
        self.pool = concurrent.futures.ThreadPoolExecutor(2)
        self.futures: dict[str, concurrent.futures.Future] = {}

    def start(self, name: str) -> concurrent.futures.Future:
        """Start the run (once); its future."""
        if name not in self.futures:
            self.futures[name] = self.pool.submit(self._once, name)
        return self.futures[name]

    def get(self, name: str):
        return self.start(name).result()

    def _once(self, name: str):
        """The run's result, made here unless another worker made it (or is making it: wait for it)."""
        done, failed = self.base / f"{name}.pickle", self.base / f"{name}.failed"
        with open(self.base / f"{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            if done.exists():
                return pickle.loads(done.read_bytes())
            if failed.exists():  # made and failed on another worker: fail here too, not rerun over it
                raise AssertionError(failed.read_text())
            try:
                result = SHARED[name](self.base / name)
            except BaseException as exc:
                failed.write_text(f"shared run {name} failed on another worker: {exc}")
                raise
            done.write_bytes(pickle.dumps(result))
            return result


@pytest.fixture(scope="session")
def shared_runs(tmp_path_factory, worker_id):
    base = tmp_path_factory.getbasetemp()
    if worker_id != "master":  # xdist: gw0, gw1, ... share the session's folder (one level up)
        base = base.parent
    base = base / "shared"
    base.mkdir(exist_ok=True)
    runs = SharedRuns(base)
    yield runs
    runs.pool.shutdown(wait=True, cancel_futures=True)
