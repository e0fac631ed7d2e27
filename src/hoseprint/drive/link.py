"""Byte links between the host and a board: the interface and the ``serial`` link.

A link moves bytes and keeps a clock; the same host code
(:class:`~hoseprint.drive.client.board.Board`) drives the in-process ``sim`` board
(:mod:`~hoseprint.drive.sim.board`), a board on a serial port, and the firmware in simavr
(:mod:`~hoseprint.drive.sim.simavr`). ``docs/protocol.md`` is the contract on the bytes.
"""

from __future__ import annotations

import fcntl
import os
import stat
import time
from typing import Any, Protocol, runtime_checkable

from hoseprint.errors import HoseprintError

BAUD = 250_000


class LinkError(HoseprintError):
    """A link that cannot be opened or used (names the port and why)."""


@runtime_checkable
class Link(Protocol):
    """What the host needs of a link: bytes both ways and the link's clock. A link with a
    port may also have ``reopen()`` (close it and open the same path again) and a wrapper
    its wrapped link as ``inner`` (:func:`reopen_link`)."""

    def write(self, data: bytes) -> None:
        """Send bytes to the board (never blocks for long)."""

    def read(self, timeout_s: float) -> bytes:
        """Bytes from the board, waiting at most ``timeout_s`` of the link's clock (seconds)
        for the first one; ``b""`` when none came."""

    def now(self) -> float:
        """The link's monotonic clock, s (simulated time for the sim link)."""

    def close(self) -> None:
        """Release the port (idempotent)."""


def wrapped_links(link: Link) -> list[Link]:
    """``link`` and the links it wraps, outermost first: a wrapper (a fault injector) names
    the link it wraps ``inner`` (at most 8 deep)."""
    chain = [link]
    while len(chain) < 8 and getattr(chain[-1], "inner", None) is not None:
        chain.append(chain[-1].inner)  # type: ignore[attr-defined]
    return chain


def reopen_link(link: Link) -> bool:
    """Close and open again the port of ``link`` (or of the link it wraps, ``inner``), where
    it has one (``reopen()``: a serial device, the simavr harness's pty); False when there is
    none to reopen (the in-process sim)."""
    for each in wrapped_links(link):
        fn = getattr(each, "reopen", None)
        if fn is not None:
            fn()
            return True
    return False


#: How long a serial board may take to boot after the port was opened, s: opening a stock
#: Arduino Mega's USB port asserts DTR, which resets it, and its bootloader listens for a
#: programmer for about a second and a half (bytes sent then may keep it there).
BOOT_WAIT_S = 2.0


def _is_pty(port: str) -> bool:
    """Whether ``port`` is a pseudo-terminal's slave (no DTR, no reset on open)."""
    try:
        real = os.path.realpath(port)
        return real.startswith("/dev/pts/") or os.major(os.stat(real).st_rdev) in (136, 143)
    except OSError:
        return False


def port_holders(port: str) -> list[int]:
    """The pids of the other processes that hold ``port`` open (Linux ``/proc``; empty where
    that cannot be read)."""
    try:
        want = os.stat(port).st_rdev
    except OSError:
        return []
    out = []
    for d in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            for fd in os.listdir(f"/proc/{d}/fd"):
                try:
                    st = os.stat(f"/proc/{d}/fd/{fd}")
                except OSError:
                    continue
                if st.st_rdev == want and stat.S_ISCHR(st.st_mode):
                    out.append(int(d))
                    break
        except OSError:
            continue
    return out


def keep_dtr_on_close(fd: int) -> bool:
    """Clear ``HUPCL`` on an open serial port, so that closing it leaves DTR up.

    A stock Arduino Mega resets when DTR rises (its USB bridge pulses the reset pin), and a
    Linux USB serial port drops DTR at its last close (``HUPCL``, the default), so every open
    would reset the board and lose what it holds (its configuration, faults, queue, last
    applied index; the motors stop for the bootloader's second). With ``HUPCL`` cleared only
    the first open after the board is plugged in resets it (``docs/hardware.md``, "Reset on
    open"). Returns whether the flag was set; a port without termios is left alone.
    """
    try:
        import termios
    except ImportError:  # pragma: no cover - not POSIX
        return False
    try:
        attrs = termios.tcgetattr(fd)
        if not attrs[2] & termios.HUPCL:
            return False
        attrs[2] &= ~termios.HUPCL
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except (termios.error, OSError):
        return False
    return True


class SerialLink:
    """A board on a serial port (pyserial), 250 000 baud 8N1, monotonic wall-clock time.

    The port is opened the way boards need (``docs/runner.md``, "The port"): exclusively
    (an advisory lock, and ``TIOCEXCL``: a second runner, or a terminal program, is refused
    with the holder named), with ``HUPCL`` off (closing the port then leaves DTR asserted, so
    that the next open does not reset a board whose USB chip resets it on DTR, as a stock
    Arduino Mega's does), and after the open it waits ``boot_wait_s`` without sending (the
    reset of a first open: the bootloader must not be kept listening), throwing away what the
    bootloader prints. :meth:`reopen` closes and opens the same path again (a USB device that
    went and came back).

    Parameters
    ----------
    port
        The device path (``/dev/ttyACM0``, a pseudo-terminal, ...).
    baudrate
        The UART rate, 250 000 for the board.
    boot_wait_s
        Seconds to stay quiet after opening (default: :data:`BOOT_WAIT_S` for a serial
        device, 0 for a pseudo-terminal, which no open resets).
    exclusive
        Lock the port against other openers (default True).
    """

    def __init__(self, port: str, baudrate: int = BAUD, boot_wait_s: float | None = None,
                 exclusive: bool = True) -> None:
        self.port = port
        self.baudrate = baudrate
        self.exclusive = exclusive
        self.boot_wait_s = (0.0 if _is_pty(port) else BOOT_WAIT_S) if boot_wait_s is None \
            else float(boot_wait_s)
        self.opens = 0
        self._s: Any = None
        self._open()

    def _open(self) -> None:
        try:
            import serial
        except ImportError as e:  # pragma: no cover - declared dependency
            raise LinkError(f"port {self.port}: pyserial is not installed ({e})") from e
        try:
            s = serial.Serial(timeout=0, write_timeout=1.0, exclusive=self.exclusive)
            s.port = self.port
            s.baudrate = self.baudrate
            s.open()
        except (serial.SerialException, OSError) as e:
            held = port_holders(self.port) if "lock" in str(e).lower() or getattr(
                e, "errno", None) in (11, 16) else []
            who = (f": it is held by pid {', '.join(str(p) for p in held)}"
                   if held else "")
            raise LinkError(f"port {self.port}: cannot open it ({e}){who}") from e
        try:
            _board_friendly(s.fileno(), self.exclusive)
        except OSError as e:
            s.close()
            raise LinkError(f"port {self.port}: cannot set it up ({e})") from e
        self._s = s
        self.opens += 1
        if self.boot_wait_s > 0:  # the reset of an open: let the bootloader time out
            end = time.monotonic() + self.boot_wait_s
            while time.monotonic() < end:
                self._s.timeout = max(0.0, end - time.monotonic())
                self._s.read(4096)
            self._s.timeout = 0

    def reopen(self) -> None:
        """Close the port and open the same path again (the device may have gone and come
        back, under the same name).

        Raises
        ------
        LinkError
            The path cannot be opened (yet).
        """
        self.close()
        self._open()

    def write(self, data: bytes) -> None:
        """Send bytes (write timeout 1 s: a stuck port is a :class:`LinkError`)."""
        try:
            self._s.write(data)
        except Exception as e:  # serial.SerialTimeoutException, OSError
            raise LinkError(f"port {self.port}: write failed ({e})") from e

    def read(self, timeout_s: float) -> bytes:
        """Bytes from the board; waits at most ``timeout_s`` for the first one."""
        try:
            self._s.timeout = max(0.0, timeout_s)
            first = self._s.read(1)
            if not first:
                return b""
            self._s.timeout = 0
            return bytes(first) + bytes(self._s.read(4096))
        except Exception as e:
            raise LinkError(f"port {self.port}: read failed ({e})") from e

    def now(self) -> float:
        """Wall-clock monotonic time, s."""
        return time.monotonic()

    def close(self) -> None:
        """Close the port (idempotent)."""
        if self._s is not None:
            try:
                self._s.close()
            except Exception:  # a port already gone closes as it can
                pass


def _board_friendly(fd: int, exclusive: bool) -> None:
    """``HUPCL`` off (:func:`keep_dtr_on_close`: DTR stays asserted when the port closes, no
    reset at the next open) and, with ``exclusive``, ``TIOCEXCL`` (no other open of the
    tty, root aside)."""
    import termios

    keep_dtr_on_close(fd)
    if exclusive:
        fcntl.ioctl(fd, termios.TIOCEXCL)
