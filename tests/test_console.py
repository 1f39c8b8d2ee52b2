"""Lines from processes that share a stream (a joblib sweep's jobs) arrive whole."""

from __future__ import annotations

import subprocess
import sys
import time

WRITER = """
import sys, time
from copier_run.console import say
time.sleep(max(0.0, float(sys.argv[2]) - time.time()))  # all four start writing together
for i in range(2000):
    say(f"copier-run: job {sys.argv[1]} line {i} " + "x" * 60, err=True)
"""


def test_lines_said_by_four_processes_at_once_into_one_file_are_never_spliced(tmp_path):
    # With print(line, file=sys.stderr) the text and its newline are two writes, and a CI run saw
    # "...at instance test_000copier-run: interrupted ...\n\n" from two jobs; one write per line cannot splice.
    err = tmp_path / "err"
    with open(err, "w") as shared:
        start = str(time.time() + 1.0)
        procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(j), start], stderr=shared) for j in range(4)]
        assert [p.wait(timeout=120) for p in procs] == [0, 0, 0, 0]
    lines = err.read_text().split("\n")
    assert lines.pop() == ""  # the file ends with a newline
    expected = {f"copier-run: job {j} line {i} " + "x" * 60 for j in range(4) for i in range(2000)}
    assert len(lines) == 8000 and set(lines) == expected
