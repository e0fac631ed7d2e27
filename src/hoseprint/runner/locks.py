"""One runner per run: the journal's lock.

A runner holds an exclusive ``flock`` on ``JOURNAL.lock`` (the journal's path with
``.lock`` added: a file of its own, since SQLite's locks live on the journal itself and
closing another descriptor of it would drop them) for as long as it runs, with its pid
written in it. The kernel releases the lock when the process ends, however it ends, so a
lock held is a runner alive, and a lock file left by a killed runner is no lock. A second
runner of the same journal is refused naming the first; ``hoseprint job`` asks the lock
(not only the pid, which a later process may reuse) whether a runner is there. The port's
lock is the link's (:class:`~hoseprint.drive.link.SerialLink`). ``docs/runner.md``,
"One runner per run".
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from types import TracebackType

from hoseprint.runner.options import RunError

__all__ = ["RunLock", "RunLockedError", "lock_path", "runner_holding"]


class RunLockedError(RunError):
    """Another runner holds the run's journal (names its pid)."""


def lock_path(journal: str | Path) -> Path:
    """The lock file of a journal: ``JOURNAL.lock`` beside it."""
    p = Path(journal)
    return p.with_name(p.name + ".lock")


def _pid_in(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def runner_holding(journal: str | Path) -> int | None:
    """The pid of the runner that holds the journal's lock (``0`` when it is held but the
    pid cannot be read), or None when no runner holds it (no lock file, or one left by a
    runner that ended)."""
    path = lock_path(journal)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _pid_in(path)
            return 0 if pid is None else pid
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


class RunLock:
    """The exclusive lock of a run's journal, held by this process while it runs the run.

    Raises
    ------
    RunLockedError
        From :meth:`acquire`: another runner holds it (its pid named).
    """

    def __init__(self, journal: str | Path) -> None:
        self.journal = Path(journal)
        self.path = lock_path(journal)
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        """Take the lock (at once or not at all) and write this process' pid in it."""
        if self._fd is not None:
            return self
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise RunError(f"journal {self.journal}: cannot create its lock {self.path} "
                           f"({e.strerror})") from e
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            pid = _pid_in(self.path)
            raise RunLockedError(
                f"journal {self.journal} is being run by another runner"
                + (f" (pid {pid})" if pid else "") + ": one runner per run; control it with "
                f"`hoseprint job pause|resume|abort --journal {self.journal}`") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Let the lock go (idempotent). The file stays: it is no lock once released."""
        if self._fd is None:
            return
        try:
            os.ftruncate(self._fd, 0)
        except OSError:
            pass
        os.close(self._fd)  # closing the descriptor releases the flock
        self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()
