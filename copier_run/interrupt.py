"""SIGINT and SIGTERM as a clean stop: an :class:`Interrupted` raised between records, never inside.

Ctrl-C sends SIGINT; Slurm and most schedulers send SIGTERM before they kill. Either becomes an
exception in the main thread, so the runner can mark its metadata ``interrupted`` and exit with
128 + the signal's number. While a record is being written (a CSV append, a checkpoint) the signal
is held back and raised right after, so a stop never leaves half a record behind.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: code objects of Python callbacks that C code (SCIP) calls, where an exception cannot get out: a
#: signal whose handler runs inside one is deferred like one inside ``critical()`` (registered by
#: ``combinatorial/solving.py``; SCIP calls its event handler's exit while freeing a model, after
#: the solve's own handler is gone)
CALLBACKS: set = set()


def _in_callback(frame) -> bool:
    while frame is not None:
        if frame.f_code in CALLBACKS:
            return True
        frame = frame.f_back
    return False


class Interrupted(BaseException):
    """A stop asked for by a signal (a BaseException, like KeyboardInterrupt: no ``except
    Exception`` in a library swallows it)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.iteration = 0  # the iteration that was running (set by the runner)
        self.resume_from = 0  # the last complete checkpoint's iteration (0: none)
        #: a combinatorial run's own words: where it stopped ("in round 2 at test_013") and what a
        #: rerun does ("resume at that instance"); None for control runs (iteration/resume_from)
        self.where: str | None = None
        self.then: str = "resume"

    def __reduce__(self):  # rebuilt from the signal number when a labelling worker process sends it back
        return type(self), (self.signum,)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum  # the shell's convention: 130 for SIGINT, 143 for SIGTERM

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


class Signals:
    """Within ``with Signals() as s:`` SIGINT/SIGTERM raise Interrupted, deferred inside ``s.critical()``."""

    def __init__(self):
        self.depth = 0
        self.pending: int | None = None
        self.previous: dict[int, object] = {}

    def _handle(self, signum, frame) -> None:
        if self.depth or _in_callback(frame):  # raised at the next critical() exit
            self.pending = signum
        else:
            raise Interrupted(signum)

    def __enter__(self) -> "Signals":
        if threading.current_thread() is threading.main_thread():  # handlers live in the main thread only
            for s in SIGNALS:
                self.previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self.previous.items():
            signal.signal(s, h)
        self.previous = {}

    @contextmanager
    def critical(self):
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
        if not self.depth and self.pending is not None:
            signum, self.pending = self.pending, None
            raise Interrupted(signum)
