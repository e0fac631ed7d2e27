"""Links for the runner's in-process tests that misbehave on cue: :class:`Withhold` (the
host's bytes held back for a span of link time from an event on, as a stalled host's are,
while the board's still flow)."""

from __future__ import annotations

from collections.abc import Callable

from hoseprint.drive.protocol.parser import Parser
from hoseprint.drive.protocol.wire import Cmd, NakReason
from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.runner.check import INDEX_STRIDE


class Withhold:
    """A link that, from the first moment ``when()`` is true (an event: the board's own
    applied index, read as the host's bytes pass), or from the first frame of command
    ``cmd`` the host writes after it, withholds the host's bytes for ``span_s`` of link
    time and then delivers them at once (a host stalled, its frames written when it runs
    again), while the board's bytes still flow to the host."""

    def __init__(self, inner: SimLink, when: Callable[[], bool], span_s: float,
                 cmd: int | None = None) -> None:
        self.inner, self.when, self.span_s, self.cmd = inner, when, span_s, cmd
        self.t0: float | None = None
        self.released = False
        self.held: list[bytes] = []
        self._replies = Parser("replies")
        self.naks_faulted = 0  # the board's NAK FAULTED answers, as they came

    def _closed(self, data: bytes = b"") -> bool:
        if self.t0 is None and self.when() and (
                self.cmd is None or (len(data) > 3 and data[3] == self.cmd)):
            self.t0 = self.inner.now()
        if self.t0 is not None and not self.released and \
                self.inner.now() >= self.t0 + self.span_s:
            self.released = True
            for b in self.held:
                self.inner.write(b)
            self.held = []
        return self.t0 is not None and not self.released

    def write(self, data: bytes) -> None:
        if self._closed(data):
            self.held.append(data)
        else:
            self.inner.write(data)

    def read(self, timeout_s: float) -> bytes:
        end = self.inner.now() + timeout_s
        out = b""
        while True:
            self._closed()
            got = self.inner.read(0.001)
            for f in self._replies.feed(got):
                if f.cmd == Cmd.NAK and len(f.payload) == 2 and \
                        f.payload[1] == NakReason.FAULTED:
                    self.naks_faulted += 1
            out += got
            if out or self.inner.now() >= end - 1e-9:
                return out

    def now(self) -> float:
        return self.inner.now()

    def close(self) -> None:
        self.inner.close()


def past_row(board: SimBoard, row: int) -> Callable[[], bool]:
    """True once the board's own record has applied program row ``row``."""
    def when() -> bool:
        k = board.last_applied_index
        return k is not None and k >= INDEX_STRIDE * (row + 1)
    return when
