"""The board's bytes, served by the caller or by the link's own thread.

:class:`LinkIO` is the part of :class:`~hoseprint.drive.client.board.Board` that moves bytes:
``_write`` (frames out) and ``_service`` (bytes in, accounted by the board's ``_account``:
answers, resends, heartbeats). Without its thread every wait of the caller reads the link
itself; after :meth:`LinkIO.start_io` one thread, ``hoseprint-link``, is the only
one that touches the link: it writes what the caller queued, reads, accounts, resends and
beats, every few milliseconds, so that the board's watchdog is fed and its answers are taken
while the caller commits a journal batch, solves a twin or parses the next chunk of a
program (``docs/runner.md``, "The link's thread"). The caller's waits then wait on a
condition the thread signals after every pass. Everything the two share is guarded by one
re-entrant lock, held by the caller inside a board method and released while it waits.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from hoseprint.drive.link import Link, wrapped_links
from hoseprint.drive.protocol.wire import LinkDownError

__all__ = ["BOOT_PATIENCE_S", "FLUSH", "IO_WAIT_S", "LinkIO", "flush_for", "host_paced", "locked",
           "patiently"]

FLUSH = bytes(206)  # a longest frame of zeros: what a resend after a timeout must bring


def flush_for(frames: list[bytes]) -> bytes:
    """The zeros sent before a go-back round after a timeout: enough that the round's bytes
    and they make a longest frame (206 bytes), so that a frame whose corrupted ``LEN`` holds
    the board's parser is complete by the round's end (``docs/protocol.md``, "Sequence
    numbers"); none when the round is that long itself.

    >>> len(flush_for([bytes(45)] * 3)), len(flush_for([bytes(45)] * 5))
    (71, 0)
    """
    return FLUSH[:max(0, len(FLUSH) - sum(len(f) for f in frames))]


#: How long a first ``HELLO`` keeps being sent, s of the link's clock: a board whose port was
#: opened a moment ago may still be in its bootloader (a stock Mega listens about 1 s after
#: the reset the open makes); a serial link waits for that itself, a pty (the virtual rig, a
#: USB-serial bridge's) cannot tell, and one window's resends (21 × 50 ms) barely cover it.
BOOT_PATIENCE_S = 3.0

_T = TypeVar("_T")


def patiently(link: Link, attempt: Callable[[], _T], restart: Callable[[], None],
              patience_s: float = BOOT_PATIENCE_S) -> _T:
    """``attempt()`` again (after ``restart()``) while it finds the link down
    (:class:`~hoseprint.drive.protocol.wire.LinkDownError`), until ``patience_s`` of the
    link's clock have passed since the first; then the last error."""
    end = link.now() + patience_s
    while True:
        try:
            return attempt()
        except LinkDownError:
            if link.now() >= end:
                raise
            restart()


#: How long the link's thread waits for bytes in one pass, s of the link's clock: the
#: longest a queued frame waits before it is written.
IO_WAIT_S = 0.002

_F = TypeVar("_F", bound=Callable[..., Any])


def host_paced(link: Link) -> bool:
    """Whether ``link`` (or a link it wraps, as ``inner``) has a clock that runs only while
    the host reads it (the sim link at ``speedup="max"``: ``paced_by_host``). Such a board
    cannot starve while the host is busy, and the link's thread is not started for it."""
    return any(getattr(each, "paced_by_host", False) for each in wrapped_links(link))


def locked(fn: _F) -> _F:
    """Run a board method with the board's lock held (released while it waits)."""

    @functools.wraps(fn)
    def run(self: LinkIO, *a: Any, **k: Any) -> Any:
        with self._cond:
            return fn(self, *a, **k)

    return run  # type: ignore[return-value]


class LinkIO:
    """Moving a board's bytes: by the caller, or by the link's own thread.

    Attributes
    ----------
    link
        The byte link.
    frames_written
        Frames written (queued, with the thread) so far.
    io_passes
        Passes of the link's thread (read, account, write) since it started.
    io_longest_gap_s
        The longest wall-clock time between two passes of the thread, s (what the board's
        watchdog saw of the host at worst, less the line's own delay).
    """

    link: Link

    def _io_init(self, link: Link) -> None:
        self.link = link
        self.frames_written = 0
        self._last_write = -math.inf
        self._cond = threading.Condition(threading.RLock())
        self._thread: threading.Thread | None = None
        self._stop = False
        self._outbox: list[bytes] = []
        self._io_error: BaseException | None = None
        self.io_passes = 0
        self.io_longest_gap_s = 0.0

    def _account(self, data: bytes, now: float) -> None:  # pragma: no cover - the board's
        raise NotImplementedError

    # -- bytes out and in --------------------------------------------------------------
    def _write(self, frames: list[bytes], count: bool = True) -> None:
        """Frames (or other bytes, ``count`` False) to the board: written now, or queued for
        the link's thread."""
        with self._cond:
            if self._thread is not None:
                self._outbox.extend(frames)
            else:
                for f in frames:
                    self.link.write(f)
            if count:
                self.frames_written += len(frames)
                if frames:
                    self._last_write = self.link.now()

    def _service(self, wait_s: float = IO_WAIT_S) -> None:
        """Take what came (waiting at most ``wait_s`` of the link's clock), resend what is
        due, keep the watchdog fed: by reading the link, or, with the thread, by waiting for
        its next pass. An error of the thread (the link failed) is raised here."""
        with self._cond:
            if self._thread is None:
                data = self.link.read(wait_s)
                self._account(data, self.link.now())
                return
            self._raise_io_error()
            self._cond.wait(timeout=min(max(wait_s, 1e-4), 0.05))
            self._raise_io_error()

    def _raise_io_error(self) -> None:
        if self._io_error is not None:
            raise self._io_error

    # -- the link's thread ---------------------------------------------------------------
    @property
    def io_running(self) -> bool:
        """Whether the link's thread serves the link."""
        return self._thread is not None

    def start_io(self) -> None:
        """Start the link's thread (idempotent): from now on it alone reads and writes the
        link; the board's methods work the same. Not for a link whose clock runs only while
        the host reads it (:func:`host_paced`: the sim at ``"max"``, in lock-step with the
        host, which a busy host cannot starve)."""
        with self._cond:
            if self._thread is not None or host_paced(self.link):
                return
            self._stop = False
            self._io_error = None
            self._outbox = []
            self.io_passes = 0
            self.io_longest_gap_s = 0.0
            self._thread = threading.Thread(target=self._io_loop, name="hoseprint-link",
                                            daemon=True)
            self._thread.start()

    def stop_io(self) -> BaseException | None:
        """Stop the link's thread (idempotent; frames it was given are written first unless
        the link failed) and serve the link from the caller again. Returns the thread's error
        (None: none). Call it without the board's lock held (not from a board method)."""
        with self._cond:
            t = self._thread
            if t is None:
                return None
            self._stop = True
            self._cond.notify_all()
        t.join()
        with self._cond:
            self._thread = None
            err, self._io_error = self._io_error, None
            self._outbox = []
            self._cond.notify_all()
        return err

    def _io_loop(self) -> None:
        link = self.link
        last = time.monotonic()
        try:
            while True:
                with self._cond:
                    out, self._outbox = self._outbox, []
                    stop = self._stop
                for b in out:
                    link.write(b)
                if stop:
                    return
                data = link.read(IO_WAIT_S)
                now = link.now()
                with self._cond:
                    self._account(data, now)
                    self.io_passes += 1
                    t = time.monotonic()
                    self.io_longest_gap_s = max(self.io_longest_gap_s, t - last)
                    last = t
                    self._cond.notify_all()
        except BaseException as e:  # the link failed: the caller's next wait raises it
            with self._cond:
                self._io_error = e
                self._cond.notify_all()
