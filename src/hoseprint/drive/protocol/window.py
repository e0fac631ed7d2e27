"""The host's sender window of the host ↔ board protocol: SEQs, 16 frames, go-back-N.

``docs/protocol.md``, "Sequence numbers, acknowledgement, resend" and the ``QUEUE_FULL``
rules of ``SETPOINT``. Pure logic: no I/O; the caller sends the bytes it returns.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

from hoseprint._checks import nonnegative, positive
from hoseprint.drive.protocol.messages import Ack, Nak, decode
from hoseprint.drive.protocol.wire import (
    HOST_COMMANDS,
    REALTIME_COMMANDS,
    AckCode,
    Cmd,
    Frame,
    LinkDownError,
    NakReason,
    ProtocolError,
    SessionError,
    WindowFullError,
    check_field,
    encode,
)
from hoseprint.errors import HoseprintError

_QUERY_REPLY = {Cmd.HELLO_REPLY: Cmd.HELLO, Cmd.STATUS_REPLY: Cmd.STATUS,
                Cmd.STATS_REPLY: Cmd.STATS}
_GO_BACK = (NakReason.CRC, NakReason.LENGTH, NakReason.OUT_OF_WINDOW)
_MISMATCH = (NakReason.UNKNOWN_COMMAND, NakReason.PAYLOAD_LENGTH)


#: The longest resend timeout the round-trip estimate may set, s.
MAX_RTO_S = 1.0


@dataclass
class _InFlight:
    seq: int
    cmd: int
    payload: bytes
    frame: bytes
    sent_s: float
    sends: int = 1
    unanswered: int = 1
    again: bool = False  # a set-point sent again with a new SEQ


@dataclass(frozen=True)
class Outcome:
    """A host frame that left the window, and how.

    Attributes
    ----------
    seq, cmd, payload
        The frame (for a set-point resent after ``QUEUE_FULL``: its last ``SEQ``).
    answer
        Its answer (:class:`Ack`, :class:`Nak` or a reply dataclass), or ``None`` when a later
        frame's answer acknowledged it (the board processes frames in ``SEQ`` order).
    unexpected_duplicate
        True for a ``SETPOINT`` sent once, never again, and answered ``DUPLICATE``: the board
        holds a higher index than this session sent (a job runner stops on it).
    """

    seq: int
    cmd: int
    payload: bytes
    answer: Any = None
    unexpected_duplicate: bool = False


@dataclass
class WindowStats:
    """Counters of the sender's window."""

    sent: int = 0
    resent: int = 0
    go_backs: int = 0
    acked: int = 0
    duplicates: int = 0
    queue_full: int = 0
    sent_again: int = 0
    refused: int = 0
    stale_answers: int = 0
    unexpected_duplicates: int = 0
    keepalives: int = 0


@dataclass
class SendWindow:
    """The host's sequence numbers, window and go-back-N resend bookkeeping (no I/O).

    The caller sends the bytes :meth:`send` and :meth:`poll` return, feeds every board frame
    to :meth:`receive`, and calls :meth:`poll` often (every few ms). Times are the caller's
    monotonic clock in seconds.

    Rules (``docs/protocol.md``): at most ``size`` (16) frames unacknowledged. Every answer
    (``ACK``, ``NAK``, ``HELLO_REPLY``, ``STATUS_REPLY``, ``STATS_REPLY``) carries the ``SEQ``
    it answers in its payload and acknowledges that frame and every earlier one (the board
    processes frames in order); an earlier ``SETPOINT`` acknowledged so (its own answer lost:
    queued or refused?) is sent again like a refused one. ``NAK CRC``, ``LENGTH`` and
    ``OUT_OF_WINDOW`` resend every unacknowledged frame in order (go-back-N), at most once per
    the resend timeout (:attr:`rto_s`); so does the oldest frame waiting that long without an
    answer. ``ACK QUEUE_FULL`` used the ``SEQ``: the set-point leaves the window and is sent
    again with a **new** ``SEQ`` ``backoff_s`` after the last refusal, sorted by index, once no
    set-point is in flight. The board answers a copy of a frame with the answer the first got,
    so ``ACK DUPLICATE`` is final: the index was queued before. ``NAK UNKNOWN_COMMAND`` /
    ``PAYLOAD_LENGTH`` (the board did not use the ``SEQ``) raise :class:`SessionError`: call
    :meth:`restart` and send a new ``HELLO``. A frame sent ``1 + max_resends`` (21) times
    without an answer, and without the board taking any frame of the window meanwhile (a
    frame behind others that a lossy line lets through one by one counts its resends from
    the last one taken), raises :class:`LinkDownError`. After a ``HELLO`` nothing else is sent
    until its ``HELLO_REPLY``. Answers for frames not in the window are counted
    (``stats.stale_answers``) and ignored.

    Examples
    --------
    >>> from hoseprint.drive.protocol.messages import Hello
    >>> w = SendWindow(next_seq=0)
    >>> w.send(Hello(), now=0.0).hex(" ")
    'a5 01 00 01 02 07 e1'
    >>> w.can_send
    False
    """

    next_seq: int = 0
    size: int = 16
    timeout_s: float = 0.05
    max_resends: int = 20
    backoff_s: float = 0.05
    stats: WindowStats = field(default_factory=WindowStats)
    #: the longest resend timeout (:attr:`rto_s`); a host below the board's watchdog_ms keeps
    #: it fed while the window is full and its answers are lost (the client: 3/4 of it)
    max_rto_s: float = MAX_RTO_S

    def __post_init__(self) -> None:
        check_field("next_seq", self.next_seq, 0, 0xFF)
        check_field("size", self.size, 1, 16)
        check_field("max_resends", self.max_resends, 0, 1000)
        positive("timeout_s", self.timeout_s, error=HoseprintError)
        nonnegative("backoff_s", self.backoff_s, error=HoseprintError)
        if not self.max_rto_s >= self.timeout_s:
            raise HoseprintError(f"max_rto_s must be >= timeout_s ({self.timeout_s!r}), got "
                                 f"{self.max_rto_s!r}")
        self._srtt_s: float | None = None  # smoothed round trip (RFC 6298), link clock
        self._rttvar_s = 0.0
        self._rx_now = 0.0
        self._q: deque[_InFlight] = deque()
        self._again: deque[tuple[int, bytes]] = deque()  # (cmd, payload) to send anew
        self._again_at_s = -float("inf")
        self._last_go_back_s = -float("inf")
        self._hello_pending = False

    @property
    def in_flight(self) -> int:
        """Frames sent and not yet acknowledged."""
        return len(self._q)

    @property
    def waiting(self) -> int:
        """Set-points refused (``QUEUE_FULL``) or unconfirmed that wait to be sent again."""
        return len(self._again)

    @property
    def idle(self) -> bool:
        """Nothing in flight and nothing waiting to be sent again."""
        return not self._q and not self._again

    @property
    def can_send(self) -> bool:
        """True when :meth:`send` would send a ``SETPOINT`` (room in the window, no
        ``HELLO`` unanswered, no refused set-point waiting)."""
        return self.can_send_cmd(Cmd.SETPOINT)

    def can_send_cmd(self, cmd: int) -> bool:
        """True when :meth:`send` would send a frame of ``cmd`` (other commands than
        ``SETPOINT`` may go while refused set-points wait)."""
        return (len(self._q) < self.size and not self._hello_pending
                and (cmd != Cmd.SETPOINT or not self._again))

    def keepalive(self) -> bytes:
        """A ``HEARTBEAT`` outside the window, for a line whose frames in flight wait for
        their answers: its ``SEQ`` is the one before the oldest in flight, which the board has
        taken, so it changes nothing there (a duplicate ``HEARTBEAT`` is answered as usual, an
        answer the window ignores) but feeds the board's watchdog (any frame with a good CRC
        does), without a place in the window or in its go-back rounds. With nothing in
        flight, send a :class:`~hoseprint.drive.protocol.messages.Heartbeat` in the window."""
        seq = ((self._q[0].seq if self._q else self.next_seq) - 1) & 0xFF
        self.stats.keepalives += 1
        return encode(seq, Cmd.HEARTBEAT, b"")

    def has_in_flight(self, cmd: int) -> bool:
        """Whether a frame of ``cmd`` is in the window, unacknowledged."""
        return any(f.cmd == cmd for f in self._q)

    def unacknowledged(self) -> list[tuple[int, int]]:
        """``(seq, cmd)`` of the frames in the window, oldest first."""
        return [(f.seq, f.cmd) for f in self._q]

    def _push(self, cmd: int, data: bytes, now: float, again: bool = False) -> bytes:
        seq = self.next_seq
        frame = encode(seq, cmd, data)
        self._q.append(_InFlight(seq, cmd, data, frame, now, again=again))
        self.next_seq = (seq + 1) & 0xFF
        self.stats.sent += 1
        if cmd == Cmd.HELLO:
            self._hello_pending = True
        return frame

    def send(self, payload: Any, now: float) -> bytes:
        """Assign the next ``SEQ`` to a payload dataclass; returns the frame's bytes to send
        (a real-time command, ``ESTOP``/``HOLD``/``CLEAR``, goes outside the window: the
        :class:`~hoseprint.drive.client.Board` sends those).

        Raises
        ------
        WindowFullError
            When :attr:`can_send` is False (nothing is sent; try after an answer).
        """
        if not self.can_send_cmd(payload.CMD):
            if self._hello_pending:
                why = "a HELLO is unanswered"
            elif self._again:
                why = f"{len(self._again)} refused set-points wait to be sent again"
            else:
                why = f"{len(self._q)} frames are unacknowledged (the window is {self.size})"
            raise WindowFullError(f"cannot send {type(payload).__name__}: {why}")
        cmd = payload.CMD
        if cmd not in HOST_COMMANDS:
            raise ProtocolError(f"{type(payload).__name__} is not a host command ({cmd.name})")
        if cmd in REALTIME_COMMANDS:
            raise ProtocolError(f"{cmd.name} is a real-time command: it goes outside the window "
                                f"(Board.realtime)")
        if cmd == Cmd.HELLO and self._q:
            raise ProtocolError(
                f"a HELLO starts a session: call restart() first ({len(self._q)} "
                f"unacknowledged frame{'s' if len(self._q) != 1 else ''})"
            )
        return self._push(cmd, payload.pack(), now)

    def _go_back(self, now: float) -> list[bytes]:
        for f in self._q:
            if f.unanswered > self.max_resends:
                raise LinkDownError(
                    f"frame SEQ {f.seq} ({Cmd(f.cmd).name}) was resent {f.unanswered - 1} "
                    f"times without an answer (the limit is {self.max_resends}): the link is "
                    f"down"
                )
        self._last_go_back_s = now
        self.stats.go_backs += 1
        out = []
        for f in self._q:
            f.sends += 1
            f.unanswered += 1
            f.sent_s = now
            out.append(f.frame)
        self.stats.resent += len(out)
        return out

    def poll(self, now: float) -> list[bytes]:
        """Frames to send now: every unacknowledged one, in order, when the oldest waited
        ``timeout_s`` since it was last sent; refused set-points (new ``SEQ``s, in order) once
        ``backoff_s`` has passed and the window has room; else nothing.

        Raises
        ------
        LinkDownError
            When a frame would be sent more than ``1 + max_resends`` times.
        """
        out: list[bytes] = []
        if self._q and now - self._q[0].sent_s >= self.rto_s:
            out += self._go_back(now)
        # a round of resends waits until no set-point is in flight: every set-point sent
        # after a refused one comes back refused (or duplicate) first, so the round holds
        # them all, sorted by index, and the board sees the indices in order (a later one
        # taken first would make the earlier one's resend look like a duplicate: lost)
        if (self._again and now >= self._again_at_s and not self._hello_pending
                and not any(f.cmd == Cmd.SETPOINT for f in self._q)):
            while self._again and len(self._q) < self.size:
                cmd, data = self._again.popleft()
                out.append(self._push(cmd, data, now, again=True))
                self.stats.sent_again += 1
        return out

    def _position(self, seq: int) -> int | None:
        for k, f in enumerate(self._q):
            if f.seq == seq:
                return k
        return None

    def _insert_again(self, f: _InFlight) -> None:
        index = int.from_bytes(f.payload[:4], "little")
        at = len(self._again)  # keep them sorted by set-point index
        while at and int.from_bytes(self._again[at - 1][1][:4], "little") > index:
            at -= 1
        self._again.insert(at, (f.cmd, f.payload))

    @property
    def rto_s(self) -> float:
        """The resend timeout: ``timeout_s``, or more on a slow line — the smoothed round
        trip plus four deviations (RFC 6298, samples of frames sent once only), at most
        :attr:`max_rto_s`."""
        if self._srtt_s is None:
            return self.timeout_s
        return min(self.max_rto_s, max(self.timeout_s, self._srtt_s + 4.0 * self._rttvar_s))

    def _rtt_sample(self, r: float) -> None:
        if self._srtt_s is None:
            self._srtt_s, self._rttvar_s = r, r / 2.0
        else:
            self._rttvar_s = 0.75 * self._rttvar_s + 0.25 * abs(self._srtt_s - r)
            self._srtt_s = 0.875 * self._srtt_s + 0.125 * r

    def _complete(self, k: int, answer: Any, unexpected: bool = False) -> list[Outcome]:
        out = self._before(k)
        f = self._q.popleft()
        if f.cmd == Cmd.ABORT:  # the job ended: none of its set-points goes after it
            self._again.clear()
        if f.sends == 1:  # Karn: a resent frame's answer does not say which send it answers
            self._rtt_sample(max(0.0, self._rx_now - f.sent_s))
        out.append(Outcome(f.seq, f.cmd, f.payload, answer, unexpected))
        self.stats.acked += len(out)
        if any(o.cmd == Cmd.HELLO for o in out):
            self._hello_pending = False
        return out

    def _before(self, k: int) -> list[Outcome]:
        """The ``k`` oldest frames, acknowledged by the answer of a later one (a set-point
        among them is sent again, unless that later one is an ``ABORT``, which ended its
        job: sent after it, it would start the next one)."""
        out = []
        ended = k < len(self._q) and self._q[k].cmd == Cmd.ABORT
        for _ in range(k):
            f = self._q.popleft()
            if f.cmd == Cmd.SETPOINT and ended:
                out.append(Outcome(f.seq, f.cmd, f.payload, None))
                continue
            if f.cmd == Cmd.SETPOINT:
                # processed (a later frame was answered) but its answer was lost: queued or
                # refused? Sent again with a new SEQ; the index rule makes that harmless
                self._insert_again(f)
                continue
            out.append(Outcome(f.seq, f.cmd, f.payload, None))
        return out

    def _send_again(self, k: int, delay_s: float, now: float) -> list[Outcome]:
        """Frames before ``k`` are done; ``k`` (a set-point) leaves to be sent anew."""
        out = self._before(k)
        self.stats.acked += len(out)
        if any(o.cmd == Cmd.HELLO for o in out):
            self._hello_pending = False
        f = self._q.popleft()
        if f.cmd != Cmd.SETPOINT:
            raise ProtocolError(f"QUEUE_FULL for SEQ {f.seq} ({Cmd(f.cmd).name}), not a SETPOINT")
        self._insert_again(f)
        self._again_at_s = max(self._again_at_s, now + delay_s)
        return out

    def receive(self, frame: Frame, now: float) -> tuple[list[Outcome], list[bytes]]:
        """Account for one board frame.

        Returns
        -------
        outcomes
            The frames it acknowledged, oldest first (empty for a stale answer).
        resend
            Frames to send again now (a go-back-N after ``NAK CRC`` / ``OUT_OF_WINDOW``).

        Raises
        ------
        PayloadError
            A reply whose payload does not decode.
        SessionError
            ``NAK UNKNOWN_COMMAND`` or ``NAK PAYLOAD_LENGTH`` for a frame in the window.
        LinkDownError
            When a go-back-N would pass ``max_resends``.
        """
        self._rx_now = now
        if frame.cmd == Cmd.RT_REPLY:  # a real-time command's: outside the window
            return [], []
        before = len(self._q)
        outcomes, resend = self._receive(frame, now)
        if len(self._q) < before:
            # the board took frames in order: the link is up, however slow, so the frames
            # behind them count their resends from here (a frame sent in every go-back round
            # while a lossy line let the ones before it through one by one is not lost)
            for f in self._q:
                f.unanswered = 1
        return outcomes, resend

    def _receive(self, frame: Frame, now: float) -> tuple[list[Outcome], list[bytes]]:
        answer = decode(frame)
        if isinstance(answer, Nak) and answer.reason in _GO_BACK:
            # a frame of ours was lost or corrupted: go back, once per timeout_s (the NAKs of
            # the frames sent before that resend are stale)
            if answer.reason == NakReason.OUT_OF_WINDOW and self._position(answer.seq) is None:
                self.stats.stale_answers += 1
                return [], []
            if not self._q or now - self._last_go_back_s < self.rto_s:
                self.stats.stale_answers += 1
                return [], []
            return [], self._go_back(now)
        if frame.cmd not in (Cmd.ACK, Cmd.NAK) and frame.cmd not in _QUERY_REPLY:
            raise ProtocolError(f"CMD 0x{frame.cmd:02x} is not a board reply")
        k = self._position(answer.seq)
        if k is None or (frame.cmd in _QUERY_REPLY
                         and self._q[k].cmd != _QUERY_REPLY[Cmd(frame.cmd)]):
            self.stats.stale_answers += 1
            return [], []
        f = self._q[k]
        unexpected = False
        if isinstance(answer, Ack):
            if answer.code == AckCode.QUEUE_FULL:
                self.stats.queue_full += 1
                return self._send_again(k, self.backoff_s, now), []
            if answer.code == AckCode.DUPLICATE:
                self.stats.duplicates += 1
                # The board answers a copy of a frame (a resend, or a duplicate the line made)
                # with the answer the first got, so DUPLICATE is the index rule's: the
                # set-point was queued before. (Sending it again with a new SEQ would livelock
                # a slow line: with the round trip above the resend timeout every frame
                # would be sent twice.)
                if f.sends == 1 and not f.again:
                    self.stats.unexpected_duplicates += 1
                    unexpected = f.cmd == Cmd.SETPOINT
        elif isinstance(answer, Nak):
            if answer.reason in _MISMATCH:
                raise SessionError(
                    f"the board answered SEQ {f.seq} ({Cmd(f.cmd).name}, {len(f.payload)} "
                    f"payload bytes) with NAK {NakReason(answer.reason).name}: host and board "
                    f"disagree on the protocol; restart the session with HELLO"
                )
            self.stats.refused += 1
        return self._complete(k, answer, unexpected), []

    def drop_waiting(self) -> int:
        """Forget the set-points waiting to be sent again with new ``SEQ``s (before an
        ``ABORT``: sent after it, each would be the first set-point of the next job);
        returns how many. Those in flight keep their ``SEQ``s, older than the ``ABORT``'s:
        the board takes them before it."""
        n = len(self._again)
        self._again.clear()
        return n

    def restart(self) -> list[Outcome]:
        """Drop every unacknowledged frame and every set-point waiting to be sent again
        (before a new ``HELLO``); returns them (``seq`` -1 for the waiting ones)."""
        out = [Outcome(f.seq, f.cmd, f.payload, None) for f in self._q]
        out += [Outcome(-1, cmd, data, None) for cmd, data in self._again]
        self._q.clear()
        self._again.clear()
        self._hello_pending = False
        return out
