"""One line to the terminal in one ``write``.

``print(line)`` writes the text and its newline separately, so two jobs of a joblib sweep sharing a
stream can splice their lines ("...at test_000copier-run: ...\\n\\n"). A line written whole, newline
included, reaches the file or pipe as one write and never interleaves with another process's.
"""

from __future__ import annotations

import sys


def say(*parts: object, err: bool = False) -> None:
    """``print(*parts)`` to stdout (stderr with ``err``) as a single write, flushed at once."""
    stream = sys.stderr if err else sys.stdout
    stream.write(" ".join(map(str, parts)) + "\n")
    stream.flush()


def teller(quiet: bool):
    """A run's progress lines, "copier-run: ..." each, or nothing when the run is ``quiet``."""
    return (lambda *parts: None) if quiet else (lambda *parts: say("copier-run:", *parts))
