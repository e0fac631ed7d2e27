"""The board client's errors: what a board cannot do, or is not the board for this robot."""

from __future__ import annotations

from hoseprint.errors import ArgumentError, HoseprintError


class BoardError(HoseprintError):
    """The board cannot do what was asked (no answer, wrong firmware, a fault, a refusal)."""


class ConfigMismatchError(BoardError):
    """The board holds the configuration of another robot (both CRC-32s in the message)."""


class NoPlatformAxisError(BoardError, ArgumentError):
    """A platform command for a robot file without ``[drive.platform]`` (a usage error)."""


class FirmwareMismatchError(BoardError):
    """The board speaks another protocol or firmware major version, or counts its encoders
    in other units than the robot file says: not a board this host can drive."""
