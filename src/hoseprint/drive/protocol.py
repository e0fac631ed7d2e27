"""The host side of the host ↔ board protocol (version 1), re-exported in one place.

``docs/protocol.md`` is the contract. The code lives in one module per job:
:mod:`~hoseprint.drive.wire` (constants, codes, errors, CRC, :func:`encode`, :class:`Frame`),
:mod:`~hoseprint.drive.messages` (payload dataclasses, :func:`decode`, the robot's
``CONFIG``), :mod:`~hoseprint.drive.parser` (:class:`Parser`) and
:mod:`~hoseprint.drive.window` (:class:`SendWindow`).
"""

from __future__ import annotations

from hoseprint.drive.messages import (
    Abort,
    Ack,
    Clear,
    Config,
    Estop,
    Heartbeat,
    Hello,
    HelloReply,
    Hold,
    Nak,
    Run,
    Setpoint,
    Stats,
    StatsReply,
    Status,
    StatusReply,
    config_crc,
    config_from_robot,
    decode,
)
from hoseprint.drive.parser import (
    Parser,
    ParserStats,
)
from hoseprint.drive.window import (
    Outcome,
    SendWindow,
    WindowStats,
)
from hoseprint.drive.wire import (
    BOARD_REPLIES,
    HOST_COMMANDS,
    MAX_PAYLOAD,
    MAX_TENDONS,
    PROTOCOL_VERSION,
    SYNC,
    AckCode,
    Cmd,
    Fault,
    Frame,
    LinkDownError,
    NakReason,
    PayloadError,
    ProtocolError,
    SessionError,
    State,
    WindowFullError,
    crc16,
    encode,
)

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
    "SessionError",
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
