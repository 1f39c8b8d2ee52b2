"""Run ``copier-run`` in a fork of the test process instead of a new interpreter.

A CLI run started as a subprocess spends about 3.5 s of CPU importing torch, SB3, gymnasium, SCIP
and Hydra before it does anything; the suite starts ~150 of them. A fork of a process that has
imported them once starts in milliseconds. The child is made to look like a fresh ``copier-run``
process: its own working directory, environment, file descriptors 0-2 (so that SCIP's C-level
output is captured too), default signal handlers, Python's default warning filters, no pytest
logging handlers, no Hydra global state, an empty atexit table; then the console script's
function runs and the child exits with the code the console script would.

What a fork cannot reproduce: a warning a library prints when it is first imported, and state a
test changed inside this process's modules. Tests that need a real interpreter (signals sent to
the CLI, a Ray cluster) start the console script; ``COPIER_TESTS_SUBPROCESS=1`` makes every run
do so.
"""

from __future__ import annotations

import atexit
import faulthandler
import functools
import logging
import os
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

ENABLED = os.environ.get("COPIER_TESTS_SUBPROCESS") != "1" and hasattr(os, "fork")


@functools.cache
def preload() -> None:
    """Import what every run imports, once, in this process (the forks inherit it)."""
    import pyscipopt  # noqa: F401
    import stable_baselines3  # noqa: F401
    import torch

    import copier_run.cli  # noqa: F401
    import copier_run.combinatorial.experiment  # noqa: F401
    import copier_run.control.plan  # noqa: F401
    import copier_run.control.runner  # noqa: F401

    # one intra-op thread here, so no OpenMP worker threads exist when this process forks (a fork
    # of a process whose OpenMP pool is running can hang in the child's first parallel region)
    torch.set_num_threads(1)


def _python_default_warnings() -> None:
    # Python 3.11's filters in a fresh interpreter (no -W, no PYTHONWARNINGS, not a debug build);
    # pytest replaces them in this process
    warnings.resetwarnings()
    warnings.filterwarnings("default", category=DeprecationWarning, module="__main__", append=True)
    for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
        warnings.filterwarnings("ignore", category=category, append=True)
    getattr(warnings, "onceregistry", {}).clear()


def _stop_loky_workers() -> None:
    # Hydra's joblib launcher leaves loky's reusable workers idle; the interpreter's exit stops them
    # (loky registers that with threading._register_atexit, not atexit), which this fork's os._exit
    # skips, so without this they outlived every test run until loky's 300 s idle timeout.
    # As that exit does: the executor's manager thread stops its workers with a sentinel (killing them
    # instead left their semaphores registered, and loky's resource tracker then printed "leaked
    # semlock objects" into the run's stderr, now and then after the run's last line), then
    # multiprocessing's finalizers unregister what the executor created.
    executor = sys.modules.get("joblib.externals.loky.process_executor")
    if executor is not None:
        executor._python_exit()
        import multiprocessing.util

        multiprocessing.util._run_finalizers()


def _child(cwd: Path, argv: list[str], env: dict[str, str], out: int, err: int) -> int:
    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(out, 1)
    os.dup2(err, 2)
    sys.stdin = open(0, closefd=False)
    sys.stdout = sys.__stdout__ = open(1, "w", buffering=1, encoding="utf-8", closefd=False)
    sys.stderr = sys.__stderr__ = open(2, "w", buffering=1, encoding="utf-8", closefd=False)
    faulthandler.disable()  # pytest's points at its own capture file
    signal.signal(signal.SIGINT, signal.default_int_handler)
    for s in (signal.SIGTERM, signal.SIGALRM, signal.SIGUSR1, signal.SIGUSR2, signal.SIGCHLD):
        signal.signal(s, signal.SIG_DFL)
    _python_default_warnings()
    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    root.setLevel(logging.WARNING)
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    atexit._clear()
    sys.argv = ["copier-run", *argv]
    from copier_run.cli import entry

    try:
        try:
            code = entry()
        finally:
            atexit._run_exitfuncs()
            _stop_loky_workers()
    except SystemExit as exc:
        code = exc.code
    except BaseException:  # as the interpreter does with an uncaught exception
        traceback.print_exc()
        code = 1
    if code is None:
        code = 0
    elif not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    return code


def run(cwd: Path, argv: list[str], env: dict[str, str], timeout: float) -> tuple[int, str, str]:
    """(return code, stdout, stderr) of ``copier-run argv`` in ``cwd``; return codes as subprocess's
    (negative: killed by that signal); subprocess.TimeoutExpired after ``timeout`` seconds."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        pid = os.fork()
        if pid == 0:  # the child never returns into pytest
            code = 1
            try:
                code = _child(cwd, argv, env, out.fileno(), err.fileno())
            finally:
                os._exit(code)
        deadline = time.monotonic() + timeout
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                raise subprocess.TimeoutExpired(["copier-run", *argv], timeout)
            time.sleep(0.02)
        out.seek(0)
        err.seek(0)
        return (os.waitstatus_to_exitcode(status), out.read().decode("utf-8", "replace"),
                err.read().decode("utf-8", "replace"))
