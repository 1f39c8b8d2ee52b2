"""One process per run: an exclusive OS lock on ``seed_<n>.lock`` beside the run's CSV.

``fcntl.flock`` locks belong to the open file, so the kernel releases them when the holder exits,
however it exits (kill -9 included): a lock file left on disk is never mistaken for a live holder.
The file's text (pid, host, start time) only names the holder in the message a second process gets.
"""

from __future__ import annotations

import fcntl
import os
import socket
from datetime import datetime, timezone
from pathlib import Path


class RunLocked(Exception):
    """Another live process holds the run; ``holder`` is what it wrote into the lock file."""

    def __init__(self, path: Path, holder: str):
        self.path, self.holder = path, holder
        super().__init__(f"{path.parent} is in use: run {path.stem} is held by {holder}")


class RunLock:
    def __init__(self, path: Path):
        self.path = path
        self.fd: int | None = None

    def _holder(self, fd: int) -> str:
        text = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
        return text or "another process"

    def held_elsewhere(self) -> str | None:
        """The holder's description if another process holds the lock now; writes nothing."""
        if self.fd is not None:
            return None
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except FileNotFoundError:
            return None  # a holder always has the file
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return self._holder(fd)
        finally:
            os.close(fd)
        return None

    def acquire(self) -> None:
        """Take the lock or raise :class:`RunLocked`; records this process as the holder."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = self._holder(fd)
            os.close(fd)
            raise RunLocked(self.path, holder) from None
        since = datetime.now(timezone.utc).isoformat(timespec="seconds")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since {since}\n".encode(), 0)
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the last descriptor releases the flock
            self.fd = None

    def __enter__(self) -> "RunLock":
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
