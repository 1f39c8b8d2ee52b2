"""One run's life, the same for every family: the run's lock, the decision read from its files,
then skip, resume or train.

Why one function: the order below is what keeps a record trustworthy (two processes never write one
run; a refusal comes before anything is written; the files are judged again once no one else can
change them), and a fix to it must reach the control and the combinatorial runs alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from copier_run.console import say
from copier_run.errors import ConfigError, RunError
from copier_run.runlock import RunLock, RunLocked

#: ``inspect(locked)`` -> ``(decision, done)``: ``done`` is the line saying the run is complete (None: it is not)
Inspect = Callable[[bool], "tuple[Any, str | None]"]


def run_once(stem: Path, results_dir: str, inspect: Inspect, train: Callable[[Any], str], *,
             multirun: bool = False, quiet: bool = False) -> str:
    """Train (or resume, or skip) the run whose files are ``<stem>.*`` (``.../seed_<n>``); returns
    what happened: ``complete``, ``busy`` (a multirun's job held by another process) or ``train``'s.

    ``inspect(locked)`` reads the run's files and decides what it must do, raising for what it cannot
    trust (a ConfigError for a run of another config, a DamagedError); it is called before the lock
    is taken (so the refusals happen before anything is written) and again under it. ``train(decision)``
    runs under the lock. Outside a multirun a run held by another process is a RunError.
    """
    lock = RunLock(stem.with_suffix(".lock"))
    holder = lock.held_elsewhere()
    if holder:
        return busy(stem, holder, multirun, quiet)
    _, done = inspect(False)
    if done:
        if not quiet:
            say(done)
        return "complete"
    try:
        lock.acquire()
    except RunLocked as exc:
        return busy(stem, exc.holder, multirun, quiet)
    except OSError as exc:
        raise ConfigError("results_dir", results_dir, f"cannot write {stem.parent}: {exc.strerror}") from None
    try:
        decision, done = inspect(True)  # again, now that no one else can change the files
        if done:
            if not quiet:
                say(done)
            return "complete"
        return train(decision)
    finally:
        lock.release()


def busy(stem: Path, holder: str, multirun: bool, quiet: bool) -> str:
    if multirun:  # a re-launched sweep leaves runs in progress to their process
        if not quiet:
            say(f"in use: {stem} is held by {holder}; skipping")
        return "busy"
    raise RunError(f"{stem.parent} is in use: {stem.name} is held by {holder}; wait for it or stop it")
