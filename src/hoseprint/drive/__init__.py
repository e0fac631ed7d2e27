"""The drive: from tendon lengths to the board (``docs/hardware.md``, ``docs/protocol.md``).

``mapping``: tendon length ↔ capstan angle ↔ absolute encoder counts, limits and zeroing;
``protocol``: the host side of the host ↔ board protocol (frames, payloads, parser, window).
The links and the job runner come later.
"""

from hoseprint.drive.mapping import DriveMap, LimitError, zero

__all__ = ["DriveMap", "LimitError", "zero"]
