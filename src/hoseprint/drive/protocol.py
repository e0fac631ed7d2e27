"""The host side of the host ↔ board protocol (version 1): frames, payloads, parser, window.

Exactly ``docs/protocol.md``: frames ``SYNC LEN SEQ CMD payload CRC`` with CRC-16/CCITT-FALSE,
little-endian payloads packed and unpacked by one dataclass per command and reply, the
``CONFIG`` payload of a robot file and its CRC-32, an incremental byte-fed :class:`Parser`
with the board's rules and counters, and :class:`SendWindow`, the sender's sequence numbers,
16-frame window and go-back-N resend bookkeeping. Pure logic: no I/O, nothing blocks, every
buffer is bounded.
"""

from __future__ import annotations

import binascii
import struct
import zlib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, ClassVar, Literal

from hoseprint.drive.mapping import DriveMap
from hoseprint.robot import Robot

__all__ = [
    "BOARD_REPLIES",
    "HOST_COMMANDS",
    "MAX_PAYLOAD",
    "MAX_TENDONS",
    "PROTOCOL_VERSION",
    "SYNC",
    "Abort",
    "Ack",
    "AckCode",
    "Clear",
    "Cmd",
    "Config",
    "Estop",
    "Fault",
    "Frame",
    "Heartbeat",
    "Hello",
    "HelloReply",
    "Hold",
    "LinkDownError",
    "Nak",
    "NakReason",
    "Outcome",
    "Parser",
    "ParserStats",
    "PayloadError",
    "ProtocolError",
    "Run",
    "SendWindow",
    "Setpoint",
    "State",
    "Stats",
    "StatsReply",
    "Status",
    "StatusReply",
    "WindowFullError",
    "WindowStats",
    "config_crc",
    "config_from_robot",
    "crc16",
    "decode",
    "encode",
]

SYNC = 0xA5
MAX_PAYLOAD = 200
PROTOCOL_VERSION = 1
MAX_TENDONS = 8


class ProtocolError(ValueError):
    """A frame or payload that the protocol does not allow (names the field and the value)."""


class PayloadError(ProtocolError):
    """A payload of the wrong length or with a value outside its field's range."""


class WindowFullError(ProtocolError):
    """:meth:`SendWindow.send` with 16 frames already unacknowledged (nothing was sent)."""


class LinkDownError(ProtocolError):
    """A frame was resent the maximum number of times without an answer: the link is down."""


class Cmd(IntEnum):
    """Command bytes: host → board ``0x01 … 0x7F``, board → host ``0x80 … 0xFF``."""

    HELLO = 0x01
    CONFIG = 0x02
    SETPOINT = 0x03
    RUN = 0x04
    HOLD = 0x05
    ABORT = 0x06
    CLEAR = 0x07
    ESTOP = 0x08
    HEARTBEAT = 0x09
    STATUS = 0x0A
    STATS = 0x0B
    ACK = 0x80
    HELLO_REPLY = 0x81
    STATUS_REPLY = 0x8A
    STATS_REPLY = 0x8B
    NAK = 0xFF


HOST_COMMANDS = frozenset(c for c in Cmd if c < 0x80)
BOARD_REPLIES = frozenset(c for c in Cmd if c >= 0x80)


class AckCode(IntEnum):
    """``ACK`` codes."""

    APPLIED = 0
    DUPLICATE = 1
    QUEUE_FULL = 2


class NakReason(IntEnum):
    """``NAK`` reasons."""

    CRC = 1
    LENGTH = 2
    UNKNOWN_COMMAND = 3
    OUT_OF_WINDOW = 4
    BAD_PAYLOAD = 5
    NOT_CONFIGURED = 6
    LIMIT = 7
    FAULTED = 8


class State(IntEnum):
    """The board's ``state`` in ``STATUS_REPLY``."""

    IDLE = 0
    RUNNING = 1
    HOLDING = 2
    FAULTED = 3


class Fault(IntEnum):
    """Bits of ``faults`` (latched until ``CLEAR``)."""

    WATCHDOG = 1 << 0
    ESTOP = 1 << 1
    LIMIT = 1 << 2
    SPEED = 1 << 3
    OVER_PRESSURE = 1 << 4
    PRESSURE_RUNAWAY = 1 << 5
    PRESSURE_SIGNAL = 1 << 6
    ENCODER = 1 << 7


# -- frames -------------------------------------------------------------------------------
def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR)."""
    return binascii.crc_hqx(data, 0xFFFF)


def _u8(name: str, v: Any) -> int:
    return _int(name, v, 0, 0xFF)


def _int(name: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise PayloadError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")
    return v


def encode(seq: int, cmd: int, payload: bytes = b"") -> bytes:
    """One frame: ``SYNC LEN SEQ CMD payload CRC16`` (CRC over ``LEN … payload``, little-endian)."""
    _u8("SEQ", seq)
    _int("CMD", cmd, 0x01, 0xFF)
    if len(payload) > MAX_PAYLOAD:
        raise PayloadError(f"payload must be at most {MAX_PAYLOAD} bytes, got {len(payload)}")
    body = bytes((len(payload), seq, cmd)) + bytes(payload)
    return bytes((SYNC,)) + body + struct.pack("<H", crc16(body))


@dataclass(frozen=True)
class Frame:
    """A frame the parser accepted: header fields and the raw payload."""

    seq: int
    cmd: int
    payload: bytes

    def encode(self) -> bytes:
        """The frame's bytes (what was on the wire)."""
        return encode(self.seq, self.cmd, self.payload)


# -- payloads -----------------------------------------------------------------------------
_KINDS = {"u8": ("B", 0, 0xFF), "u16": ("H", 0, 0xFFFF), "u32": ("I", 0, 0xFFFFFFFF),
          "i16": ("h", -0x8000, 0x7FFF), "i32": ("i", -0x80000000, 0x7FFFFFFF)}


class _Payload:
    """Base of the payload dataclasses: ``CMD``, fixed fields ``_LAYOUT``, ``pack``/``unpack``.

    ``_LAYOUT`` lists ``(field, kind)`` in wire order; per-tendon tuples are handled by the
    subclasses that have them.
    """

    CMD: ClassVar[Cmd]
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = ()

    def __post_init__(self) -> None:
        for name, kind in self._LAYOUT:
            _, lo, hi = _KINDS[kind]
            _int(f"{type(self).__name__}.{name}", getattr(self, name), lo, hi)

    @classmethod
    def _fmt(cls) -> str:
        return "<" + "".join(_KINDS[k][0] for _, k in cls._LAYOUT)

    def pack(self) -> bytes:
        """The payload bytes."""
        return struct.pack(self._fmt(), *(getattr(self, n) for n, _ in self._LAYOUT))

    @classmethod
    def sizes(cls) -> Callable[[int], bool]:
        """A test of a payload length for this command (fixed length here)."""
        size = struct.calcsize(cls._fmt())
        return lambda n: n == size

    @classmethod
    def unpack(cls, payload: bytes) -> Any:
        """The dataclass of ``payload``; :class:`PayloadError` for a wrong length or value."""
        size = struct.calcsize(cls._fmt())
        if len(payload) != size:
            raise PayloadError(
                f"{cls.CMD.name} payload must be {size} bytes, got {len(payload)}"
            )
        return cls(*struct.unpack(cls._fmt(), payload))

    def frame(self, seq: int) -> bytes:
        """This payload as a frame with sequence number ``seq``."""
        return encode(seq, self.CMD, self.pack())


def _empty(name: str, cmd: Cmd, doc: str) -> type[_Payload]:
    cls = dataclass(frozen=True)(type(name, (_Payload,), {"CMD": cmd, "__doc__": doc}))
    return cls


Run = _empty("Run", Cmd.RUN, "``RUN``: start (or resume) executing the queue.")
Hold = _empty("Hold", Cmd.HOLD, "``HOLD``: freeze the job clock; the motors hold the target.")
Abort = _empty("Abort", Cmd.ABORT, "``ABORT``: empty the queue, motors and pump off, idle.")
Clear = _empty("Clear", Cmd.CLEAR, "``CLEAR``: clear latched faults.")
Estop = _empty("Estop", Cmd.ESTOP, "``ESTOP``: latch the ``ESTOP`` fault.")
Heartbeat = _empty("Heartbeat", Cmd.HEARTBEAT, "``HEARTBEAT``: keeps the watchdog fed.")
Status = _empty("Status", Cmd.STATUS, "``STATUS``: ask for a ``STATUS_REPLY``.")
Stats = _empty("Stats", Cmd.STATS, "``STATS``: ask for a ``STATS_REPLY``.")


@dataclass(frozen=True)
class Hello(_Payload):
    """``HELLO``: open a session (any ``SEQ``); answered by ``HELLO_REPLY``."""

    protocol_version: int = PROTOCOL_VERSION
    CMD: ClassVar[Cmd] = Cmd.HELLO
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = (("protocol_version", "u8"),)


@dataclass(frozen=True)
class Ack(_Payload):
    """``ACK`` of the host frame ``seq`` with ``code`` (:class:`AckCode`)."""

    seq: int
    code: int
    CMD: ClassVar[Cmd] = Cmd.ACK
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = (("seq", "u8"), ("code", "u8"))

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.code not in set(AckCode):
            raise PayloadError(f"Ack.code must be one of 0, 1, 2, got {self.code!r}")


@dataclass(frozen=True)
class Nak(_Payload):
    """``NAK`` of the host frame ``seq`` (0 for ``CRC``) with ``reason`` (:class:`NakReason`)."""

    seq: int
    reason: int
    CMD: ClassVar[Cmd] = Cmd.NAK
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = (("seq", "u8"), ("reason", "u8"))

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.reason not in set(NakReason):
            raise PayloadError(f"Nak.reason must be one of 1 … 8, got {self.reason!r}")


@dataclass(frozen=True)
class HelloReply(_Payload):
    """``HELLO_REPLY``: versions, tendons, queue capacity, CRC-32 of the board's ``CONFIG``."""

    protocol_version: int
    fw_major: int
    fw_minor: int
    fw_patch: int
    n_tendons: int
    queue_capacity: int
    config_crc: int
    CMD: ClassVar[Cmd] = Cmd.HELLO_REPLY
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = (
        ("protocol_version", "u8"), ("fw_major", "u8"), ("fw_minor", "u8"),
        ("fw_patch", "u8"), ("n_tendons", "u8"), ("queue_capacity", "u16"),
        ("config_crc", "u32"),
    )

    @property
    def configured(self) -> bool:
        """False when the board has no configuration (``config_crc`` 0)."""
        return self.config_crc != 0


@dataclass(frozen=True)
class StatsReply(_Payload):
    """``STATS_REPLY``: the board's frame counters by outcome."""

    frames_ok: int
    crc_errors: int
    length_errors: int
    unknown_commands: int
    bad_payloads: int
    out_of_window: int
    duplicates: int
    CMD: ClassVar[Cmd] = Cmd.STATS_REPLY
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = tuple(
        (n, "u32") for n in ("frames_ok", "crc_errors", "length_errors", "unknown_commands",
                             "bad_payloads", "out_of_window", "duplicates")
    )


def _tendon_tuple(owner: str, name: str, values: Any, n: int | None, kind: str) -> tuple[int, ...]:
    if not isinstance(values, (tuple, list)):
        raise PayloadError(f"{owner}.{name} must be a tuple of integers, got {values!r}")
    if n is None and not 1 <= len(values) <= MAX_TENDONS:
        raise PayloadError(
            f"{owner}.{name} must hold 1 … {MAX_TENDONS} values (one per tendon), got "
            f"{len(values)}"
        )
    if n is not None and len(values) != n:
        raise PayloadError(
            f"{owner}.{name} must hold {n} values (one per tendon), got {len(values)}"
        )
    _, lo, hi = _KINDS[kind]
    return tuple(_int(f"{owner}.{name}[{i}]", v, lo, hi) for i, v in enumerate(values))


@dataclass(frozen=True)
class Setpoint(_Payload):
    """``SETPOINT``: absolute counts per tendon at program time ``t_ms``, pump and flags.

    ``flags``: bit 0 pump on, bit 1 vibrator 1, bit 2 vibrator 2 (other bits refused);
    ``pump_permille`` 0 … 1000.
    """

    index: int
    t_ms: int
    counts: tuple[int, ...]
    pump_permille: int = 0
    flags: int = 0
    CMD: ClassVar[Cmd] = Cmd.SETPOINT
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = (("index", "u32"), ("t_ms", "u32"))
    PUMP_ON: ClassVar[int] = 1
    VIBRATOR_1: ClassVar[int] = 2
    VIBRATOR_2: ClassVar[int] = 4

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "counts", _tendon_tuple("Setpoint", "counts", self.counts,
                                                         None, "i32"))
        _int("Setpoint.pump_permille", self.pump_permille, 0, 1000)
        _int("Setpoint.flags", self.flags, 0, 7)

    def pack(self) -> bytes:
        n = len(self.counts)
        return struct.pack(f"<II{n}iHB", self.index, self.t_ms, *self.counts,
                           self.pump_permille, self.flags)

    @classmethod
    def sizes(cls) -> Callable[[int], bool]:
        return lambda n: n >= 15 and (n - 11) % 4 == 0 and (n - 11) // 4 <= MAX_TENDONS

    @classmethod
    def unpack(cls, payload: bytes) -> Setpoint:
        if not cls.sizes()(len(payload)):
            raise PayloadError(
                f"SETPOINT payload must be 11 + 4 n bytes (n = 1 … {MAX_TENDONS} tendons), got "
                f"{len(payload)}"
            )
        n = (len(payload) - 11) // 4
        v = struct.unpack(f"<II{n}iHB", payload)
        return cls(v[0], v[1], tuple(v[2:2 + n]), v[2 + n], v[3 + n])


@dataclass(frozen=True)
class StatusReply(_Payload):
    """``STATUS_REPLY``: clocks, state, faults, queue, pressure, encoders and motor outputs."""

    board_ms: int
    job_ms: int
    state: int
    faults: int
    last_applied_index: int
    queue_depth: int
    pressure_mbar: int
    encoder_counts: tuple[int, ...]
    motor_permille: tuple[int, ...]
    CMD: ClassVar[Cmd] = Cmd.STATUS_REPLY
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = (
        ("board_ms", "u32"), ("job_ms", "u32"), ("state", "u8"), ("faults", "u32"),
        ("last_applied_index", "u32"), ("queue_depth", "u16"), ("pressure_mbar", "u16"),
    )
    NONE_APPLIED: ClassVar[int] = 0xFFFFFFFF

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.state not in set(State):
            raise PayloadError(f"StatusReply.state must be one of 0 … 3, got {self.state!r}")
        enc = _tendon_tuple("StatusReply", "encoder_counts", self.encoder_counts, None, "i32")
        out = _tendon_tuple("StatusReply", "motor_permille", self.motor_permille, len(enc),
                            "i16")
        object.__setattr__(self, "encoder_counts", enc)
        object.__setattr__(self, "motor_permille", out)

    def pack(self) -> bytes:
        n = len(self.encoder_counts)
        head = struct.pack(self._fmt(), *(getattr(self, k) for k, _ in self._LAYOUT))
        return head + struct.pack(f"<B{n}i{n}h", n, *self.encoder_counts, *self.motor_permille)

    @classmethod
    def sizes(cls) -> Callable[[int], bool]:
        head = struct.calcsize(cls._fmt()) + 1
        return lambda n: n > head and (n - head) % 6 == 0 and (n - head) // 6 <= MAX_TENDONS

    @classmethod
    def unpack(cls, payload: bytes) -> StatusReply:
        head = struct.calcsize(cls._fmt())
        if not cls.sizes()(len(payload)) or payload[head] * 6 != len(payload) - head - 1:
            raise PayloadError(
                f"STATUS_REPLY payload must be {head + 1} + 6 n bytes with n (byte {head}) = "
                f"1 … {MAX_TENDONS} tendons, got {len(payload)} bytes"
                + (f" with n = {payload[head]}" if len(payload) > head else "")
            )
        fixed = struct.unpack(cls._fmt(), payload[:head])
        n = payload[head]
        rest = struct.unpack(f"<{n}i{n}h", payload[head + 1:])
        return cls(*fixed, tuple(rest[:n]), tuple(rest[n:]))


_CONFIG_TAIL = (("kp_q16", "i32"), ("ki_q16", "i32"), ("kd_q16", "i32"),
                ("output_limit_permille", "u16"), ("control_hz", "u16"), ("watchdog_ms", "u16"),
                ("pressure_full_scale_mbar", "u16"), ("over_pressure_mbar", "u16"),
                ("runaway_mbar_per_s", "u16"), ("signal_loss_ua", "u16"))
_TAIL_FMT = "<" + "".join(_KINDS[k][0] for _, k in _CONFIG_TAIL)
_PER_TENDON = ("min_counts", "max_counts", "max_speed_cps", "max_accel_cps2")


@dataclass(frozen=True)
class Config(_Payload):
    """``CONFIG``: the drive configuration (per-tendon limits in counts, PID, safety).

    Per-tendon tuples are in paper order and of one length, 1 … 8. Values are checked
    against their wire types and the ranges of ``docs/protocol.md`` (``min_counts <=
    max_counts``, speeds and accelerations > 0, ``output_limit_permille`` <= 1000,
    ``control_hz`` >= 1000, ``watchdog_ms`` >= 1).
    """

    min_counts: tuple[int, ...]
    max_counts: tuple[int, ...]
    max_speed_cps: tuple[int, ...]
    max_accel_cps2: tuple[int, ...]
    kp_q16: int
    ki_q16: int
    kd_q16: int
    output_limit_permille: int
    control_hz: int
    watchdog_ms: int
    pressure_full_scale_mbar: int
    over_pressure_mbar: int
    runaway_mbar_per_s: int
    signal_loss_ua: int
    CMD: ClassVar[Cmd] = Cmd.CONFIG
    _LAYOUT: ClassVar[tuple[tuple[str, str], ...]] = _CONFIG_TAIL

    def __post_init__(self) -> None:
        super().__post_init__()
        n = len(self.min_counts) if isinstance(self.min_counts, (tuple, list)) else None
        for name in _PER_TENDON:
            t = _tendon_tuple("Config", name, getattr(self, name), n, "i32")
            object.__setattr__(self, name, t)
            n = len(t)
        for i, (lo, hi) in enumerate(zip(self.min_counts, self.max_counts, strict=True)):
            if lo > hi:
                raise PayloadError(
                    f"Config: tendon {i + 1}: min_counts {lo} must be <= max_counts {hi}"
                )
        for name in ("max_speed_cps", "max_accel_cps2"):
            for i, v in enumerate(getattr(self, name)):
                if v <= 0:
                    raise PayloadError(f"Config.{name}[{i}] must be > 0, got {v}")
        for name in ("kp_q16", "ki_q16", "kd_q16"):
            if getattr(self, name) < 0:
                raise PayloadError(f"Config.{name} must be >= 0, got {getattr(self, name)}")
        _int("Config.output_limit_permille", self.output_limit_permille, 0, 1000)
        _int("Config.control_hz", self.control_hz, 1000, 0xFFFF)
        _int("Config.watchdog_ms", self.watchdog_ms, 1, 0xFFFF)

    @property
    def n_tendons(self) -> int:
        """Number of tendons."""
        return len(self.min_counts)

    def pack(self) -> bytes:
        n = self.n_tendons
        per = [v for i in range(n) for v in (self.min_counts[i], self.max_counts[i],
                                             self.max_speed_cps[i], self.max_accel_cps2[i])]
        return (struct.pack(f"<B{4 * n}i", n, *per)
                + struct.pack(_TAIL_FMT, *(getattr(self, k) for k, _ in _CONFIG_TAIL)))

    @property
    def crc32(self) -> int:
        """CRC-32 (IEEE 802.3, ``zlib.crc32``) of the payload: ``HELLO_REPLY.config_crc``."""
        return zlib.crc32(self.pack())

    @classmethod
    def sizes(cls) -> Callable[[int], bool]:
        tail = struct.calcsize(_TAIL_FMT)
        return lambda n: n > 1 + tail and (n - 1 - tail) % 16 == 0 and (
            (n - 1 - tail) // 16 <= MAX_TENDONS)

    @classmethod
    def unpack(cls, payload: bytes) -> Config:
        tail = struct.calcsize(_TAIL_FMT)
        if not cls.sizes()(len(payload)) or payload[0] * 16 != len(payload) - 1 - tail:
            raise PayloadError(
                f"CONFIG payload must be {1 + tail} + 16 n bytes with n (byte 0) = 1 … "
                f"{MAX_TENDONS} tendons, got {len(payload)} bytes"
                + (f" with n = {payload[0]}" if payload else "")
            )
        n = payload[0]
        per = struct.unpack(f"<{4 * n}i", payload[1:1 + 16 * n])
        rest = struct.unpack(_TAIL_FMT, payload[1 + 16 * n:])
        return cls(*(tuple(per[k::4]) for k in range(4)), *rest)


_PAYLOADS: dict[int, type[_Payload]] = {
    c.CMD: c for c in (Hello, Config, Setpoint, Run, Hold, Abort, Clear, Estop, Heartbeat,
                       Status, Stats, Ack, HelloReply, StatusReply, StatsReply, Nak)
}
_SIZES = {cmd: cls.sizes() for cmd, cls in _PAYLOADS.items()}


def decode(frame: Frame) -> Any:
    """The payload dataclass of an accepted frame (:class:`PayloadError` for a bad value)."""
    cls = _PAYLOADS.get(frame.cmd)
    if cls is None:
        raise ProtocolError(f"CMD 0x{frame.cmd:02x} is not a command of protocol version 1")
    return cls.unpack(frame.payload)


# -- the configuration of a robot ---------------------------------------------------------
def _q16(name: str, v: float) -> int:
    q = round(v * 65536.0)
    return _int(f"[drive] {name} (Q16.16)", q, 0, 0x7FFFFFFF)


def config_from_robot(robot: Robot) -> Config:
    """The ``CONFIG`` payload of ``robot``'s ``[drive]`` table (``docs/protocol.md``).

    Travel limits are the inward-rounded counts of :class:`~hoseprint.drive.mapping.DriveMap`,
    speeds and accelerations rounded down to whole counts/s and counts/s², gains rounded to
    Q16.16, pressures to whole millibar, the signal-loss current to whole µA.
    """
    if robot.n_tendons > MAX_TENDONS:
        raise ProtocolError(
            f"the protocol carries at most {MAX_TENDONS} tendons, the robot has {robot.n_tendons}"
        )
    m = DriveMap.from_robot(robot)
    d = robot.drive
    n = robot.n_tendons
    return Config(
        min_counts=tuple(int(c) for c in m.min_counts),
        max_counts=tuple(int(c) for c in m.max_counts),
        max_speed_cps=(m.max_speed_cps,) * n,
        max_accel_cps2=(m.max_accel_cps2,) * n,
        kp_q16=_q16("kp_permille_per_count", d.kp_permille_per_count),
        ki_q16=_q16("ki_permille_per_count_s", d.ki_permille_per_count_s),
        kd_q16=_q16("kd_permille_s_per_count", d.kd_permille_s_per_count),
        output_limit_permille=d.output_limit_permille,
        control_hz=d.control_hz,
        watchdog_ms=d.watchdog_ms,
        pressure_full_scale_mbar=round(d.pressure_full_scale_bar * 1000.0),
        over_pressure_mbar=round(d.over_pressure_bar * 1000.0),
        runaway_mbar_per_s=round(d.pressure_runaway_bar_per_s * 1000.0),
        signal_loss_ua=round(d.signal_loss_mA * 1000.0),
    )


def config_crc(robot: Robot) -> int:
    """CRC-32 of ``robot``'s ``CONFIG`` payload (compare with ``HelloReply.config_crc``)."""
    return config_from_robot(robot).crc32


# -- the parser ---------------------------------------------------------------------------
@dataclass
class ParserStats:
    """What the parser did with the bytes it was fed.

    Every byte ends up in exactly one place: ``bytes_skipped`` (hunting for ``SYNC``),
    ``crc_errors + length_errors`` (the ``SYNC`` byte of a rejected start), the bytes of
    whole frames (accepted, unknown command or bad payload), or the parser's pending buffer.
    """

    frames_ok: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    unknown_commands: int = 0
    bad_payloads: int = 0
    bytes_skipped: int = 0
    frame_bytes: int = 0

    @property
    def rejected(self) -> int:
        """Frame starts rejected for any reason."""
        return self.crc_errors + self.length_errors + self.unknown_commands + self.bad_payloads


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
        if accept not in sets:
            raise ValueError(f"accept must be 'replies', 'commands' or 'all', got {accept!r}")
        if n_tendons is not None:
            _int("n_tendons", n_tendons, 1, MAX_TENDONS)
        self._accept = sets[accept]
        self._n = n_tendons
        self._buf = bytearray()
        self.stats = ParserStats()

    @property
    def pending(self) -> int:
        """Bytes held for a frame not yet complete (at most 205 between calls)."""
        return len(self._buf)

    def _size_ok(self, cmd: int, n: int) -> bool:
        if cmd == Cmd.SETPOINT and self._n is not None:
            return n == 11 + 4 * self._n
        return _SIZES[cmd](n)

    def feed(self, data: bytes) -> list[Frame]:
        """Feed bytes; returns the frames completed by them, in order."""
        buf = self._buf
        buf += data
        out: list[Frame] = []
        st = self.stats
        while buf:
            i = buf.find(SYNC)
            if i < 0:
                st.bytes_skipped += len(buf)
                buf.clear()
                break
            if i:
                st.bytes_skipped += i
                del buf[:i]
            if len(buf) < 2:
                break
            n = buf[1]
            if n > MAX_PAYLOAD:
                st.length_errors += 1
                del buf[:1]
                continue
            total = n + 6
            if len(buf) < total:
                break
            if crc16(bytes(buf[1:4 + n])) != buf[4 + n] | (buf[5 + n] << 8):
                st.crc_errors += 1
                del buf[:1]
                continue
            seq, cmd, payload = buf[2], buf[3], bytes(buf[4:4 + n])
            del buf[:total]
            st.frame_bytes += total
            if cmd not in self._accept:
                st.unknown_commands += 1
            elif not self._size_ok(cmd, n) or not _counts_match(cmd, payload):
                st.bad_payloads += 1
            else:
                st.frames_ok += 1
                out.append(Frame(seq, cmd, payload))
        return out


def _counts_match(cmd: int, payload: bytes) -> bool:
    """The tendon count byte of ``CONFIG`` / ``STATUS_REPLY`` agrees with the length."""
    if cmd == Cmd.CONFIG:
        return payload[0] * 16 == len(payload) - 1 - struct.calcsize(_TAIL_FMT)
    if cmd == Cmd.STATUS_REPLY:
        head = struct.calcsize(StatusReply._fmt())
        return payload[head] * 6 == len(payload) - head - 1
    return True


# -- the sender's window ------------------------------------------------------------------
_QUERY_REPLY = {Cmd.HELLO_REPLY: Cmd.HELLO, Cmd.STATUS_REPLY: Cmd.STATUS,
                Cmd.STATS_REPLY: Cmd.STATS}


@dataclass
class _InFlight:
    seq: int
    cmd: int
    payload: bytes
    frame: bytes
    sent_s: float
    sends: int = 1
    unanswered: int = 1
    refused_full: bool = False


@dataclass(frozen=True)
class Outcome:
    """A host frame that left the window, and how.

    Attributes
    ----------
    seq, cmd, payload
        The frame.
    answer
        Its answer (:class:`Ack`, :class:`Nak` or a reply dataclass), or ``None`` when a later
        frame's answer acknowledged it (go-back-N: the board applies frames in order).
    """

    seq: int
    cmd: int
    payload: bytes
    answer: Any = None


@dataclass
class WindowStats:
    """Counters of the sender's window."""

    sent: int = 0
    resent: int = 0
    go_backs: int = 0
    acked: int = 0
    duplicates: int = 0
    queue_full: int = 0
    refused: int = 0
    stale_answers: int = 0
    unexpected_duplicates: int = 0


@dataclass
class SendWindow:
    """The host's sequence numbers, window and go-back-N resend bookkeeping (no I/O).

    The caller sends the bytes :meth:`send` and :meth:`poll` return, feeds every board frame
    to :meth:`receive`, and calls :meth:`poll` often (every few ms). Times are the caller's
    monotonic clock in seconds.

    Rules (``docs/protocol.md``): at most ``size`` (16) frames unacknowledged; an ``ACK``,
    a refusing ``NAK`` (``BAD_PAYLOAD``, ``NOT_CONFIGURED``, ``LIMIT``, ``FAULTED``,
    ``UNKNOWN_COMMAND``) for ``seq`` acknowledges that frame and every earlier one (the board
    applies frames in order); a reply (``HELLO_REPLY``, ``STATUS_REPLY``, ``STATS_REPLY``)
    acknowledges only the unacknowledged query of its kind whose ``SEQ`` its header carries.
    ``NAK CRC``, ``NAK LENGTH`` and ``NAK OUT_OF_WINDOW`` resend every unacknowledged frame
    in order at once (go-back-N), at most once per ``timeout_s`` (the NAKs of frames sent
    before that resend are stale); so does the oldest frame waiting ``timeout_s`` (50 ms)
    without an answer. ``ACK QUEUE_FULL``: the frame was not taken; it stays oldest in the
    window and it and the later frames are resent after ``timeout_s``. A frame sent
    ``1 + max_resends`` (21) times without an answer raises :class:`LinkDownError`. After a
    ``HELLO`` nothing else is sent until its ``HELLO_REPLY`` arrives. Answers for frames not
    in the window are counted (``stats.stale_answers``) and ignored.

    Examples
    --------
    >>> w = SendWindow(next_seq=0)
    >>> w.send(Hello(), now=0.0).hex(" ")
    'a5 01 00 01 01 64 d1'
    >>> w.can_send
    False
    """

    next_seq: int = 0
    size: int = 16
    timeout_s: float = 0.05
    max_resends: int = 20
    stats: WindowStats = field(default_factory=WindowStats)

    def __post_init__(self) -> None:
        _u8("next_seq", self.next_seq)
        _int("size", self.size, 1, 16)
        _int("max_resends", self.max_resends, 0, 1000)
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s!r}")
        self._q: deque[_InFlight] = deque()
        self._last_go_back_s = -float("inf")
        self._hello_pending = False

    @property
    def in_flight(self) -> int:
        """Frames sent and not yet acknowledged."""
        return len(self._q)

    @property
    def can_send(self) -> bool:
        """True when :meth:`send` would send (room in the window, no ``HELLO`` unanswered)."""
        return len(self._q) < self.size and not self._hello_pending

    def unacknowledged(self) -> list[tuple[int, int]]:
        """``(seq, cmd)`` of the frames in the window, oldest first."""
        return [(f.seq, f.cmd) for f in self._q]

    def send(self, payload: Any, now: float) -> bytes:
        """Assign the next ``SEQ`` to a payload dataclass; returns the frame's bytes to send.

        Raises
        ------
        WindowFullError
            When :attr:`can_send` is False (nothing is sent; try after an answer).
        """
        if not self.can_send:
            why = ("a HELLO is unanswered" if self._hello_pending
                   else f"{len(self._q)} frames are unacknowledged (the window is {self.size})")
            raise WindowFullError(f"cannot send {type(payload).__name__}: {why}")
        cmd = payload.CMD
        if cmd not in HOST_COMMANDS:
            raise ProtocolError(f"{type(payload).__name__} is not a host command ({cmd.name})")
        if cmd == Cmd.HELLO and self._q:
            raise ProtocolError(
                f"a HELLO starts a session: call restart() first ({len(self._q)} "
                f"unacknowledged frame{'s' if len(self._q) != 1 else ''})"
            )
        data = payload.pack()
        seq = self.next_seq
        frame = encode(seq, cmd, data)
        self._q.append(_InFlight(seq, cmd, data, frame, now))
        self.next_seq = (seq + 1) & 0xFF
        self.stats.sent += 1
        if cmd == Cmd.HELLO:
            self._hello_pending = True
        return frame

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
        """Frames to resend now: every unacknowledged one, in order, when the oldest waited
        ``timeout_s`` since it was last sent; else nothing.

        Raises
        ------
        LinkDownError
            When a frame would be sent more than ``1 + max_resends`` times.
        """
        if self._q and now - self._q[0].sent_s >= self.timeout_s:
            return self._go_back(now)
        return []

    def _position(self, seq: int) -> int | None:
        for k, f in enumerate(self._q):
            if f.seq == seq:
                return k
        return None

    def _complete(self, k: int, answer: Any) -> list[Outcome]:
        out = []
        for _ in range(k):
            f = self._q.popleft()
            out.append(Outcome(f.seq, f.cmd, f.payload, None))
        f = self._q.popleft()
        out.append(Outcome(f.seq, f.cmd, f.payload, answer))
        self.stats.acked += len(out)
        if any(o.cmd == Cmd.HELLO for o in out):
            self._hello_pending = False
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
        LinkDownError
            When a go-back-N would pass ``max_resends``.
        """
        answer = decode(frame)
        if isinstance(answer, Ack):
            k = self._position(answer.seq)
            if k is None:
                self.stats.stale_answers += 1
                return [], []
            f = self._q[k]
            if answer.code == AckCode.QUEUE_FULL:
                # not taken (and the board has not moved past it): it and every later frame
                # are resent after timeout_s, the board's answers show the link is alive
                self.stats.queue_full += 1
                f.refused_full = True
                f.unanswered = 1  # answered: its resends count afresh
                return (self._complete(k - 1, None) if k else []), []
            if answer.code == AckCode.DUPLICATE:
                self.stats.duplicates += 1
                if f.sends == 1 or f.refused_full:
                    # the board holds a frame we sent once, or one it refused as full
                    self.stats.unexpected_duplicates += 1
            return self._complete(k, answer), []
        if isinstance(answer, Nak):
            if answer.reason in (NakReason.CRC, NakReason.LENGTH, NakReason.OUT_OF_WINDOW):
                # a frame of ours was lost or corrupted: go back, once per timeout_s (the
                # NAKs of the frames sent before that resend are stale), and not while the
                # oldest frame waits out a QUEUE_FULL
                if answer.reason == NakReason.OUT_OF_WINDOW and self._position(answer.seq) is None:
                    self.stats.stale_answers += 1
                    return [], []
                if (not self._q or self._q[0].refused_full
                        or now - self._last_go_back_s < self.timeout_s):
                    self.stats.stale_answers += 1
                    return [], []
                return [], self._go_back(now)
            k = self._position(answer.seq)
            if k is None:
                self.stats.stale_answers += 1
                return [], []
            self.stats.refused += 1
            return self._complete(k, answer), []
        if frame.cmd not in _QUERY_REPLY:
            raise ProtocolError(f"CMD 0x{frame.cmd:02x} is not a board reply")
        query = _QUERY_REPLY[Cmd(frame.cmd)]
        k = self._position(frame.seq)
        if k is None or self._q[k].cmd != query:
            self.stats.stale_answers += 1
            return [], []
        f = self._q[k]
        del self._q[k]
        self.stats.acked += 1
        if f.cmd == Cmd.HELLO:
            self._hello_pending = False
        return [Outcome(f.seq, f.cmd, f.payload, answer)], []

    def restart(self) -> list[Outcome]:
        """Drop every unacknowledged frame (before a new ``HELLO``); returns them."""
        out = [Outcome(f.seq, f.cmd, f.payload, None) for f in self._q]
        self._q.clear()
        self._hello_pending = False
        return out

