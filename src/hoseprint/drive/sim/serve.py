"""The virtual rig: one powered sim board behind a pseudo-terminal, outliving its hosts.

``hoseprint sim serve`` runs a :class:`~hoseprint.drive.sim.board.SimBoard` (the firmware's
C core with the motor, pump and twin plant) in real time (or ``speedup`` × real time) behind a
pty, as a board on ``/dev/ttyACM0`` is powered and runs whether or not a host has its port
open. Every ``hoseprint drive``, ``run`` and ``job`` command reaches it by the pty's path, as
it reaches a real board by its device path. Its state — the counts, faults, queue, last
applied index and the hose's pose — lasts until the rig is stopped, except across a reset.

**Reset on open (DTR).** A stock Arduino Mega resets when its port is opened: the USB bridge
turns the rising DTR line into a pulse on the reset pin. DTR rises when the port is opened
while it is low: the first open after the board is plugged in, and every open after a close
that dropped it, which a port with ``HUPCL`` set (Linux's default for a USB serial port) does.
The rig models exactly that on its pty: ``HUPCL`` is set when it starts (a pty has no modem
lines; the flag is read from the pty's termios when the last host closes it), DTR is low until
the first open, and a rising DTR resets the board (:meth:`SimBoard.reset`: outputs off, the
bootloader for ``boot_s``, then the firmware from its start, the hose where it is).
``reset_on_open=False`` is a Mega whose auto-reset is disabled (``RESET-EN`` cut, or 10 µF
from RESET to GND). ``docs/hardware.md`` ("The virtual rig") has the rest.

The rig's own record (``log``, one line a change, ``BOARD_S`` the rig's simulated time, s):
``applied INDEX BOARD_S`` (every new ``last_applied_index``), ``faults BITS BOARD_S`` (every
change of the latched fault bits), ``rx BOARD_S`` (bytes arrived, at most one line per 10 ms),
``open BOARD_S`` / ``close BOARD_S`` (a host opened / closed the port), ``reset dtr|console
BOARD_S``, ``hose empty|fill BOARD_S``. Its console (one command a line on ``console``, one
answer a line on ``out``):
``state`` (the board as JSON: :meth:`VirtualRig.state`), ``estop 0|1``, ``encfail CH 0|1``,
``hose empty|fill`` (the line cleaned out after a print, or primed by hand: a plant with a
hose only), ``reset``, ``quit``.

**Latency** (``latency_ms``, :class:`LineLatency`): every byte, each way, reaches the other
end that long after it was sent, in the rig's time — a USB-serial adapter's latency timer
(an FTDI's is 16 ms by default), a long line, a radio bridge. The board's ``rx`` record and
``last_rx_s`` are when bytes reach its UART.
"""

from __future__ import annotations

import ctypes
import errno
import json
import math
import os
import select
import termios
import time
import tty
from collections import deque
from pathlib import Path
from typing import IO, Any

from hoseprint._checks import nonnegative, number
from hoseprint.drive.link import LinkError
from hoseprint.drive.protocol.wire import Fault, State
from hoseprint.drive.sim.board import SimBoard
from hoseprint.drive.sim.hose import PlantSpec
from hoseprint.robot import Robot

__all__ = ["BOOT_S", "HOST_HEARTBEAT_S", "MAX_LAG_S", "LineLatency", "VirtualRig", "check_speedup",
           "max_speedup"]

BOOT_S = 1.0
"""The bootloader's time after a reset before the firmware runs, s (**assumed**: the stock
Mega 2560's stk500v2 bootloader listens for a programmer for about a second)."""

HOST_HEARTBEAT_S = 0.02
"""How often a host beats on a quiet line, s of wall time (the client's ``HEARTBEAT_S``):
its cadence, and every other of its timeouts, is the wall clock's, while the rig's board
counts its watchdog in simulated time."""


def max_speedup(robot: Robot, heartbeat_s: float = HOST_HEARTBEAT_S) -> float:
    """The largest speedup the rig runs ``robot``'s board at: two of the host's heartbeats
    (``heartbeat_s`` of wall time apart) within the board's watchdog (``[drive]
    watchdog_ms`` of simulated time, ``watchdog_ms / speedup`` of wall time): 5 for the
    prototype's 200 ms. Beyond it a host's silence between two heartbeats trips the
    watchdog (at 10, ``drive clear`` then ``drive move`` latched ``WATCHDOG``)."""
    return robot.drive.watchdog_ms / 1000.0 / (2.0 * heartbeat_s)


def check_speedup(robot: Robot, speedup: Any, *, name: str = "speedup",
                  error: type[Exception] = LinkError) -> float:
    """``speedup`` for the rig of ``robot``, in ``[1, max_speedup(robot)]``: every wait of a
    host is timed in wall time, so the board may not run slower than real time (at 0.5 the
    bootloader's second after the first open outlasted the host's ``HELLO``, and a long
    move the host's deadline for it), nor faster than its heartbeats feed its watchdog.

    Raises
    ------
    error
        Not a finite number, or outside the range (naming the value, the range and why).
    """
    v = number(name, speedup, error=error)
    top = max_speedup(robot)
    if not 1.0 <= v <= top:
        d = robot.drive
        why = (f"the host beats every {1000 * HOST_HEARTBEAT_S:.0f} ms of wall time, and "
               f"its [drive] watchdog_ms {d.watchdog_ms} ms of simulated time are "
               f"{d.watchdog_ms / v:.0f} ms of wall time at {v:g}x (two heartbeats must come "
               f"within it; a robot file with a longer watchdog_ms allows more)" if v > top
               else "every wait of a host is timed in wall time: its deadlines end before a "
                    "slower board's boot and moves do")
        raise error(f"{name} must be in [1, {top:g}] for this robot's board, got {v:g}: {why}")
    return v


_RX_LOG_S = 0.01  # at most one ``rx`` line a 10 ms
_MAX_STEPS = 20  # control steps between two looks at the port and the console
_MAX_PENDING = 1 << 16  # reply bytes kept for a host that does not read (then dropped)
MAX_LAG_S = 0.05
"""The most the simulation trails the wall clock (× speedup) before it slips, s: after a
longer stall of the rig's process the board's time resumes where it stopped instead of
racing through the gap without the bytes the host sent meanwhile (which would trip its
watchdog for a delay the host never made). ``state()["slipped_s"]`` sums the slips."""


class _OpenWatch:
    """Every open and close of the pty by a host, in order: inotify on the pty's device file
    (Linux; an open and close quicker than the rig's loop is still seen, as a Mega's reset
    circuit sees the shortest DTR pulse), else the pty's hang-up state between two looks."""

    _IN_OPEN, _IN_CLOSE = 0x20, 0x08 | 0x10  # IN_OPEN; IN_CLOSE_WRITE | IN_CLOSE_NOWRITE

    def __init__(self, path: str, master: int) -> None:
        self._poll = select.poll()
        self._poll.register(master, select.POLLIN)
        self._master = master
        self._was_open = False
        self.fd = -1
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            fd = libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
            if fd >= 0 and libc.inotify_add_watch(fd, os.fsencode(path),
                                                  self._IN_OPEN | self._IN_CLOSE) < 0:
                os.close(fd)
                fd = -1
            self.fd = fd
        except (OSError, AttributeError):  # no inotify: look at the hang-up state
            self.fd = -1

    def events(self) -> list[bool]:
        """The opens (True) and closes (False) since the last call, in order."""
        if self.fd < 0:
            now_open = not dict(self._poll.poll(0)).get(self._master, 0) & select.POLLHUP
            changed = now_open != self._was_open
            self._was_open = now_open
            return [now_open] if changed else []
        out: list[bool] = []
        while True:
            try:
                data = os.read(self.fd, 4096)
            except BlockingIOError:
                return out
            i = 0
            while i + 16 <= len(data):
                mask, name_len = int.from_bytes(data[i + 4:i + 8], "little"), int.from_bytes(
                    data[i + 12:i + 16], "little")
                if mask & self._IN_OPEN:
                    out.append(True)
                if mask & self._IN_CLOSE:
                    out.append(False)
                i += 16 + name_len

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class LineLatency:
    """A line that delivers every byte a fixed time after it was sent, each way, in order
    (``docs/hardware.md``, "The virtual rig": ``--latency-ms``).

    Parameters
    ----------
    latency_ms
        The delay of every byte, each way, ms of the rig's time (finite, >= 0; 0: none).

    Raises
    ------
    LinkError
        ``latency_ms`` negative, not finite or not a number (named).
    """

    def __init__(self, latency_ms: float = 0.0) -> None:
        self.latency_ms = nonnegative("latency_ms", latency_ms, error=LinkError)
        self._delay_s = self.latency_ms / 1000.0
        #: bytes on the way, (when they arrive, s of the rig's time, the bytes), each way
        self._to_board: deque[tuple[float, bytes]] = deque()
        self._to_host: deque[tuple[float, bytes]] = deque()

    @staticmethod
    def _due(q: deque[tuple[float, bytes]], t_s: float) -> bytes:
        out = bytearray()
        while q and q[0][0] <= t_s:
            out += q.popleft()[1]
        return bytes(out)

    def to_board(self, t_s: float, data: bytes) -> None:
        """Bytes the host sent, read from the port at ``t_s`` (s of the rig's time)."""
        if data:
            self._to_board.append((t_s + self._delay_s, bytes(data)))

    def at_board(self, t_s: float) -> bytes:
        """The bytes from the host that have reached the board's UART by ``t_s``."""
        return self._due(self._to_board, t_s)

    def to_host(self, t_s: float, data: bytes) -> bytes:
        """Bytes out of the board's UART at ``t_s``; returns those that reach the host's
        port by then (these, at once, without latency)."""
        if data:
            self._to_host.append((t_s + self._delay_s, bytes(data)))
        return self._due(self._to_host, t_s)

    def host_gone(self) -> None:
        """The host closed the port: the bytes still on their way to it are lost (those on
        their way to the board arrive)."""
        self._to_host.clear()


class VirtualRig:
    """A powered :class:`SimBoard` behind a pty (``docs/hardware.md``, "The virtual rig").

    Parameters
    ----------
    robot
        The robot the plant has (the board starts unconfigured: a host configures it).
    plant
        The sim board's plant, one of ``PLANTS`` (``"ideal"``, ``"twin"``, ``"dynamic"``), or a
        :class:`~hoseprint.drive.sim.hose.PlantSpec` (then without ``plant_robot``).
    speedup
        Simulated seconds per wall-clock second (1: real time), in ``[1, max_speedup(robot)]``
        (:func:`check_speedup`): the host's heartbeats are timed in wall time, so the board's
        watchdog sees them ``speedup`` times apart.
    reset_on_open
        Model the stock Mega's reset when DTR rises (see the module); False: auto-reset
        disabled.
    boot_s
        The bootloader's time after a reset, s of simulated time (default :data:`BOOT_S`).
    log
        The rig's record (a file appended to, one line a change), or None.
    link
        A symbolic link to create to the pty (a stable name for a config file), removed
        when the rig stops; None: none.
    plant_robot
        The simulated machine's own robot (``SimBoard``'s ``plant_robot``), or None.
    latency_ms
        Every byte, each way, delayed by this long, ms of the rig's time (finite, >= 0;
        default 0): :class:`LineLatency`.
    """

    def __init__(self, robot: Robot, plant: str | PlantSpec = "ideal", speedup: float = 1.0, *,
                 reset_on_open: bool = True, boot_s: float = BOOT_S,
                 log: str | Path | None = None, link: str | Path | None = None,
                 plant_robot: Robot | None = None, latency_ms: float = 0.0) -> None:
        spec = PlantSpec.of(plant, plant_robot)
        self.speedup = check_speedup(robot, speedup)  # finite: it runs alone
        self.boot_s = nonnegative("boot_s", boot_s, error=LinkError)
        self.reset_on_open = bool(reset_on_open)
        self.line = LineLatency(latency_ms)
        self.board = SimBoard(robot, plant=spec)
        self.plant = spec.kind
        self._master, slave = os.openpty()
        tty.setraw(slave)
        attrs = termios.tcgetattr(slave)
        attrs[2] |= termios.HUPCL  # as a USB serial port opens by default (cdc_acm)
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        self.path = os.ttyname(slave)
        os.close(slave)  # the rig holds only the master: a host's close is seen (POLLHUP)
        os.set_blocking(self._master, False)
        self._watch = _OpenWatch(self.path, self._master)
        self._openers = 0  # hosts that have the port open
        self.port_open = False
        self.dtr = False  # nobody has opened the port yet
        self._pending = bytearray()
        self._log: IO[str] | None = None if log is None else open(log, "a", buffering=1)
        self._link = None if link is None else Path(link)
        if self._link is not None:
            if self._link.is_symlink():
                self._link.unlink()
            self._link.symlink_to(self.path)
        self._faults = self.board.faults
        self._n_applied = 0
        self._last_rx = -math.inf
        self._wall0 = time.monotonic()
        self._sim0 = self.board.t_s
        self.slipped_s = 0.0
        self.last_rx_s: float | None = None  # the rig's time of the last byte from a host
        self.running = True

    # -- the record ----------------------------------------------------------------------
    def _note(self, text: str) -> None:
        if self._log is not None:
            self._log.write(f"{text} {self.board.t_s:.3f}\n")

    def state(self) -> dict[str, Any]:
        """The board as the console's ``state`` prints it: rig time ``t_s``, the firmware's
        ``board_ms``, ``state``, ``faults`` (names), ``last_applied_index`` (None before the
        first), ``applied`` (how many new indices so far), the plant's ``encoder_counts``,
        ``motor_permille``, ``pump_on`` / ``pump_permille``, the port (``port_open``,
        ``dtr``, ``last_rx_s``: the rig's time of the last byte from a host), ``resets``,
        ``booting``, ``lag_s`` (how far the simulation trails the wall clock × speedup) and
        ``slipped_s`` (:data:`MAX_LAG_S`), ``latency_ms`` (:class:`LineLatency`),
        ``hose_fill`` (how full of mortar the hose is, 0 … 1; None: a plant without a hose)."""
        b = self.board
        p = b.plant
        return {
            "t_s": round(b.t_s, 6), "board_ms": b.board_ms,
            "state": State(b.state).name.lower(),
            "faults": [f.name for f in Fault if b.faults & f], "fault_bits": b.faults,
            "last_applied_index": b.last_applied_index,
            "applied": b.applied.total,
            "encoder_counts": [int(c) for c in p.encoder_counts()],
            "motor_permille": [round(1000.0 * d) for d in p.duty],
            "pump_on": bool(p.pump_on), "pump_permille": int(p.pump_permille),
            "platform_steps": None if b.platform is None else int(b.platform.position_steps),
            "port_open": self.port_open, "dtr": self.dtr, "resets": b.resets,
            "last_rx_s": None if self.last_rx_s is None else round(self.last_rx_s, 6),
            "booting": b.booting, "lag_s": round(max(0.0, self._target() - b.t_s), 6),
            "slipped_s": round(self.slipped_s, 6),
            "plant": self.plant, "speedup": self.speedup, "path": self.path,
            "latency_ms": self.line.latency_ms,
            "hose_fill": None if p.fill_fraction is None else round(p.fill_fraction, 6),
        }

    # -- the port ------------------------------------------------------------------------
    def _port_events(self) -> None:
        """Opens and closes of the pty by hosts, DTR, and the bytes that arrived."""
        for opened in self._watch.events():
            self._openers = max(0, self._openers + (1 if opened else -1))
            if opened and not self.port_open:
                self.port_open = True
                self._note("open")
                if not self.dtr:
                    self.dtr = True
                    if self.reset_on_open:
                        self.reset("dtr")
            elif not opened and self._openers == 0 and self.port_open:
                self.port_open = False
                self._pending.clear()
                self._note("close")
                if termios.tcgetattr(self._master)[2] & termios.HUPCL:
                    self.dtr = False  # the last close dropped DTR: the next open resets
        if self.port_open:
            try:
                data = os.read(self._master, 4096)
            except OSError as e:  # EIO: the host closed it; EAGAIN: nothing came
                if e.errno not in (errno.EIO, errno.EAGAIN):
                    raise
                data = b""
            self.line.to_board(self.board.t_s, data)
        data = self.line.at_board(self.board.t_s)
        if data:
            self.board.feed(data)
            self.last_rx_s = self.board.t_s
            if self.board.t_s - self._last_rx >= _RX_LOG_S:
                self._note("rx")
                self._last_rx = self.board.t_s

    def _send(self) -> None:
        out = self.line.to_host(self.board.t_s, self.board.take())
        if not self.port_open:
            self.line.host_gone()
            return  # no host: the bytes leave the UART and are lost
        self._pending += out
        if len(self._pending) > _MAX_PENDING:
            del self._pending[:len(self._pending) - _MAX_PENDING]
        while self._pending:
            try:
                n = os.write(self._master, self._pending)
            except OSError as e:
                if e.errno in (errno.EAGAIN, errno.EIO):
                    return
                raise
            del self._pending[:n]

    def reset(self, why: str) -> None:
        """Reset the board (``why``: ``dtr`` or ``console``, for the record)."""
        self.board.reset(self.boot_s)
        self._note(f"reset {why}")

    # -- time ----------------------------------------------------------------------------
    def _target(self) -> float:
        return self._sim0 + (time.monotonic() - self._wall0) * self.speedup

    def _advance(self) -> None:
        """Step the board towards the wall clock (a few steps at a time), recording what
        changed."""
        b = self.board
        target = self._target()
        lag = target - b.t_s
        if lag > MAX_LAG_S * self.speedup:  # stalled (descheduled, or slower than asked)
            slip = lag - MAX_LAG_S * self.speedup
            self._sim0 -= slip
            self.slipped_s += slip
            target -= slip
        for _ in range(_MAX_STEPS):
            if b.t_s >= target:
                break
            b.step()
            if b.faults != self._faults:
                self._faults = b.faults
                self._note(f"faults {self._faults}")
            if b.applied.total != self._n_applied:
                for k in b.applied.since(self._n_applied):
                    self._note(f"applied {k}")
                self._n_applied = b.applied.total

    def _wait_s(self) -> float:
        """How long the loop may sleep: until the next control step is due (≤ 1 ms)."""
        ahead = (self.board.t_s - self._target()) / self.speedup
        return min(0.001, max(0.0, ahead))

    # -- the console ---------------------------------------------------------------------
    def command(self, line: str) -> str:
        """One console command (see the module) and its one-line answer."""
        words = line.split()
        p = self.board.plant
        try:
            if words == ["state"]:
                return json.dumps(self.state())
            if len(words) == 2 and words[0] == "estop" and words[1] in ("0", "1"):
                p.estop = words[1] == "1"
                return f"ok estop {words[1]}"
            if len(words) == 3 and words[0] == "encfail" and words[2] in ("0", "1"):
                ch = int(words[1])
                if not 0 <= ch < self.board.n:
                    return f"error encfail: channel {ch} is not 0 … {self.board.n - 1}"
                p.encoder_ok[ch] = words[2] == "0"
                return f"ok encfail {ch} {words[2]}"
            if len(words) == 2 and words[0] == "hose" and words[1] in ("empty", "fill"):
                if p.line is None:
                    return (f"error hose {words[1]}: the {self.plant!r} plant has no hose "
                            f"(plant 'twin' or 'dynamic' has one)")
                (p.empty_hose if words[1] == "empty" else p.fill_hose)()
                self._note(f"hose {words[1]}")
                return f"ok hose {words[1]}"
            if words == ["reset"]:
                self.reset("console")
                return "ok reset"
            if words == ["quit"]:
                self.running = False
                return "ok quit"
        except ValueError:
            pass
        return (f"error unknown command {line.strip()!r}: state, estop 0|1, encfail CH 0|1, "
                f"hose empty|fill, reset, quit")

    # -- the loop ------------------------------------------------------------------------
    def serve(self, console: IO[str] | None = None, out: IO[str] | None = None) -> None:
        """Run until :meth:`stop` (or ``quit`` on the console); ``console``: a text stream
        of commands (its file descriptor is polled), ``out``: where their answers go."""
        fd = None if console is None else console.fileno()
        buf = b""
        try:
            while self.running:
                self._port_events()
                self._advance()
                self._send()
                # sleep until the next step is due, or a byte from the host or the console
                # (a closed pty always reads as ready: it is not waited on)
                fds = ([] if fd is None else [fd]) + ([self._master] if self.port_open else [])
                fds += [self._watch.fd] if self._watch.fd >= 0 else []
                ready = select.select(fds, [], [], self._wait_s())[0]
                if fd is not None and fd in ready:
                    self._port_events()  # a command sees every open and close before it
                    chunk = os.read(fd, 4096)
                    if not chunk:
                        fd = None  # the console closed: serve on
                    buf += chunk
                    while b"\n" in buf:
                        line, _, buf = buf.partition(b"\n")
                        answer = self.command(line.decode("utf-8", "replace"))
                        if out is not None:
                            print(answer, file=out, flush=True)
        finally:
            self.close()

    def stop(self) -> None:
        """Make :meth:`serve` return (from a signal handler or another thread)."""
        self.running = False

    def close(self) -> None:
        """Close the pty (hosts then see their port gone) and the record (idempotent)."""
        if self._master >= 0:
            self._watch.close()
            os.close(self._master)
            self._master = -1
        if self._link is not None and self._link.is_symlink():
            self._link.unlink()
        if self._log is not None:
            self._log.close()
            self._log = None
