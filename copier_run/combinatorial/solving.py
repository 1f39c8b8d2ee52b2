"""One SCIP solve that SIGINT or SIGTERM stops cleanly: a stopped solve is never a result.

SCIP catches SIGINT itself during a solve (``misc/catchctrlc``), stops, and reports the status
``userinterrupt``; the solution it has then is a truncated one. SIGTERM is not caught by SCIP, and
Python's handler only runs between bytecodes, so during a long C solve it would wait until the
solve ends. :func:`optimize` covers both: for the solve's duration SIGINT and SIGTERM get a handler
that only notes the signal and asks SCIP to stop (it never raises inside SCIP's callbacks, where an
exception cannot get out), and a no-op event handler gives Python a chance to run that handler at
every node. The caller raises :class:`~copier_run.interrupt.Interrupted` when ``optimize`` returns a
signal number, so no interrupted solve is ever written or counted.
"""

from __future__ import annotations

import signal
import threading

from pyscipopt import SCIP_EVENTTYPE, SCIP_STAGE, Eventhdlr, Model

from copier_run.interrupt import CALLBACKS, SIGNALS

_STOPPABLE = (SCIP_STAGE.PRESOLVING, SCIP_STAGE.SOLVING)  # where SCIPinterruptSolve may be called


class _Watch(Eventhdlr):
    """Called when SCIP focuses a node: Python's pending signal handlers run here, and a noted
    signal stops the solve (the handler itself may run in a stage where SCIP cannot be stopped)."""

    def __init__(self):
        self.signum: int | None = None

    def eventinit(self):
        self.model.catchEvent(SCIP_EVENTTYPE.NODEFOCUSED, self)

    def eventexit(self):
        self.model.dropEvent(SCIP_EVENTTYPE.NODEFOCUSED, self)

    def eventexec(self, event):
        if self.signum is not None:
            self.stop()

    def stop(self) -> None:
        if self.model.getStage() in _STOPPABLE:
            self.model.interruptSolve()


CALLBACKS.update(f.__code__ for f in (_Watch.eventinit, _Watch.eventexit, _Watch.eventexec, _Watch.stop))


def optimize(model: Model) -> int | None:
    """``model.optimize()``; returns the signal that stopped it (SIGINT, SIGTERM) or None.

    A status of ``userinterrupt`` without a noted signal is SIGINT caught by SCIP itself (or a
    callback's ``interruptSolve``: callers that interrupt on purpose check their own error first).
    A signal the process ignores (a background job's SIGINT) stays ignored, by SCIP too.
    """
    watch = _Watch()
    model.includeEventhdlr(watch, "copier_signals", "notes SIGINT/SIGTERM during a solve")
    previous: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():  # handlers live in the main thread only

        def note(signum, frame):
            watch.signum = signum
            watch.stop()

        for s in SIGNALS:
            if signal.getsignal(s) is signal.SIG_IGN:
                if s == signal.SIGINT:
                    model.setParam("misc/catchctrlc", False)
                continue
            previous[s] = signal.signal(s, note)
    try:
        model.optimize()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if watch.signum is not None:
        return watch.signum
    if model.getStatus() == "userinterrupt":
        return int(signal.SIGINT)
    return None
