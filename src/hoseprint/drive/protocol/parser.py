"""The byte-fed frame parser of the host ↔ board protocol, with the board's rules.

``docs/protocol.md``, "Frame": hunt for ``SYNC``, length and CRC errors with a rescan, and
every rejected frame counted by reason. Pure logic: no I/O, never waits, bounded buffer.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Literal

from hoseprint._checks import one_of
from hoseprint.drive.protocol.messages import payload_fits
from hoseprint.drive.protocol.wire import (
    BOARD_REPLIES,
    HOST_COMMANDS,
    MAX_PAYLOAD,
    MAX_TENDONS,
    SYNC,
    Cmd,
    Frame,
    check_field,
    crc16,
)
from hoseprint.errors import HoseprintError

#: What :func:`scan_frames` yields for the bytes it passes over or cuts off.
Piece = Literal["frame", "skipped", "length", "crc"]


def scan_frames(buf: bytearray) -> Iterator[tuple[Piece, bytes]]:
    """Cut whole CRC-good frames off the front of ``buf`` (in place), in order, never waiting.

    The hunt of ``docs/protocol.md``, "Frame": yields ``("frame", bytes)`` for a frame
    (``SYNC LEN SEQ CMD payload CRC``, whatever its command), and for every byte passed over
    ``("skipped", bytes)`` (before a ``SYNC``), ``("length", sync)`` (a ``SYNC`` whose ``LEN``
    is over 200) or ``("crc", sync)`` (a ``SYNC`` whose frame fails its CRC; the hunt goes on
    from the byte after it, so a frame behind a corrupted start is still found). Stops when
    what is left may be the start of a frame: at most 205 bytes stay in ``buf``.
    """
    while buf:
        i = buf.find(SYNC)
        if i < 0:
            yield "skipped", bytes(buf)
            buf.clear()
            return
        if i:
            yield "skipped", bytes(buf[:i])
            del buf[:i]
        if len(buf) < 2:
            return
        n = buf[1]
        if n > MAX_PAYLOAD:
            del buf[:1]
            yield "length", bytes((SYNC,))
            continue
        total = n + 6
        if len(buf) < total:
            return
        if crc16(bytes(buf[1:4 + n])) != buf[4 + n] | (buf[5 + n] << 8):
            del buf[:1]
            yield "crc", bytes((SYNC,))
            continue
        frame = bytes(buf[:total])
        del buf[:total]
        yield "frame", frame


@dataclass
class ParserStats:
    """What the parser did with the bytes it was fed.

    Every byte ends up in exactly one place: ``bytes_skipped`` (hunting for ``SYNC``),
    ``crc_errors + length_errors + expired`` (the ``SYNC`` byte of a rejected start), the
    bytes of whole frames (accepted, unknown command or bad payload), or the parser's
    pending buffer.
    """

    frames_ok: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    unknown_commands: int = 0
    bad_payloads: int = 0
    bytes_skipped: int = 0
    frame_bytes: int = 0
    expired: int = 0  # partial frames given up by :meth:`Parser.expire`

    @property
    def rejected(self) -> int:
        """Frame starts rejected for any reason."""
        return (self.crc_errors + self.length_errors + self.unknown_commands
                + self.bad_payloads + self.expired)


class Parser:
    """Incremental, byte-fed frame parser with the board's rules (``docs/protocol.md``).

    Hunt for ``SYNC``; a ``LEN`` above 200 is a length error (the ``SYNC`` is dropped and the
    hunt goes on from the next byte); wait for the whole frame; a CRC mismatch is a CRC error
    (the hunt goes on from the byte after the ``SYNC``, so a frame behind a corrupted start is
    still found). A CRC-good frame whose ``CMD`` is not one ``accept`` allows is an unknown
    command; one whose payload length is wrong for its command is a bad payload. Between
    calls at most 205 bytes are kept; :meth:`feed` never waits.

    Parameters
    ----------
    accept
        ``"replies"`` (the host: board → host frames), ``"commands"`` (the board's side:
        host → board frames) or ``"all"``.
    n_tendons
        With ``"commands"``/``"all"``: the configured tendon count a ``SETPOINT`` must carry
        (``None``: any 1 … 8).

    Examples
    --------
    >>> p = Parser()
    >>> frames = p.feed(bytes.fromhex("00 a5 02 03 80 2a 00 24 1c ff"))
    >>> frames, p.stats.frames_ok, p.stats.bytes_skipped
    ([Frame(seq=3, cmd=128, payload=b'*\\x00')], 1, 2)
    """

    def __init__(self, accept: Literal["replies", "commands", "all"] = "replies",
                 n_tendons: int | None = None) -> None:
        sets = {"replies": BOARD_REPLIES, "commands": HOST_COMMANDS,
                "all": BOARD_REPLIES | HOST_COMMANDS}
        one_of("accept", accept, tuple(sets), error=HoseprintError)
        if n_tendons is not None:
            check_field("n_tendons", n_tendons, 1, MAX_TENDONS)
        self._accept = sets[accept]
        self._n = n_tendons
        self._buf = bytearray()
        self.stats = ParserStats()

    @property
    def pending(self) -> int:
        """Bytes held for a frame not yet complete (at most 205 between calls)."""
        return len(self._buf)

    def _fits(self, cmd: int, payload: bytes) -> bool:
        if cmd == Cmd.SETPOINT and self._n is not None:
            return len(payload) == 11 + 4 * self._n
        return payload_fits(cmd, payload)

    def expire(self) -> list[Frame]:
        """Give up the partial frame held: drop its ``SYNC`` and hunt on from the next byte;
        returns the frames then found. For a reader with an inter-frame timeout: a corrupted
        ``LEN`` makes the parser wait for up to 206 bytes, which on a quiet line are the
        frames behind it (the protocol has no inter-byte timeout; the host's reader applies
        one, ``docs/protocol.md``, "Frame")."""
        if not self._buf:
            return []
        self.stats.expired += 1
        del self._buf[:1]
        return self.feed(b"")

    def feed(self, data: bytes) -> list[Frame]:
        """Feed bytes; returns the frames completed by them, in order."""
        self._buf += data
        out: list[Frame] = []
        st = self.stats
        for kind, piece in scan_frames(self._buf):
            if kind == "skipped":
                st.bytes_skipped += len(piece)
            elif kind == "length":
                st.length_errors += 1
            elif kind == "crc":
                st.crc_errors += 1
            else:
                st.frame_bytes += len(piece)
                cmd, payload = piece[3], piece[4:-2]
                if cmd not in self._accept:
                    st.unknown_commands += 1
                elif not self._fits(cmd, payload):
                    st.bad_payloads += 1
                else:
                    st.frames_ok += 1
                    out.append(Frame(piece[2], cmd, payload))
        return out
