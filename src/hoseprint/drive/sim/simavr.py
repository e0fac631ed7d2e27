"""The ``simavr`` link: the firmware's own ELF running in simavr, reached over a pty.

``firmware/build/sim/hoseprint_sim`` (``make firmware simavr-harness``) runs
``firmware/build/hoseprint.elf`` on a simulated ATmega2560 with UART0 bridged to a
pseudo-terminal and a plant on the pins (motors → encoders on the SPI bus, the loop current
on the ADC, the e-stop contact); ``docs/hardware.md`` ("simavr") describes it. This link starts
the harness, opens its pty as a :class:`~hoseprint.drive.link.SerialLink` and stops the
harness when closed. For a robot with a motorised platform axis it places the harness's
stepper plant: the limit switch where the robot file says it trips, the carriage near it.

The harness keeps the board's own record of what it applied (``--applied FILE``): each
control step it reads the core's ``last_applied_index`` in the AVR's memory and writes each
new value as ``applied INDEX T`` (``T``: simulated time, s), each reset as ``reset T``, as the
virtual rig's record does. :meth:`SimavrLink.applied_indices` reads it: what a test of the
runner judges by, apart from the host's journal.
"""

from __future__ import annotations

import os
import select
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from hoseprint.drive.link import LinkError, SerialLink
from hoseprint.drive.mapping import PlatformMap

__all__ = ["ELF", "HARNESS", "AppliedRecord", "SimavrLink", "read_applied"]

_ROOT = Path(__file__).resolve().parents[4]
ELF = _ROOT / "firmware" / "build" / "hoseprint.elf"
HARNESS = _ROOT / "firmware" / "build" / "sim" / "hoseprint_sim"


@dataclass(frozen=True)
class AppliedRecord:
    """The harness's record of what the firmware applied.

    Attributes
    ----------
    indices
        Every new ``last_applied_index`` of the core, in the order the board reached them.
    t_s
        The simulated time of each (the control step that saw it), s since the harness
        started.
    resets
        The simulated times of the board's resets (a watchdog's), s.
    """

    indices: tuple[int, ...]
    t_s: tuple[float, ...]
    resets: tuple[float, ...]


def read_applied(path: str | Path) -> AppliedRecord:
    """The harness's ``--applied`` record at ``path`` (a line being written is left out).

    Raises
    ------
    LinkError
        A line that is neither ``applied INDEX T`` nor ``reset T``.
    """
    rows: list[tuple[int, float]] = []
    resets: list[float] = []
    text = Path(path).read_text(encoding="ascii")
    for n, line in enumerate(text.splitlines(keepends=True), 1):
        if not line.endswith("\n"):
            break  # the harness is writing it
        f = line.split()
        try:
            if len(f) == 3 and f[0] == "applied":
                rows.append((int(f[1]), float(f[2])))
                continue
            if len(f) == 2 and f[0] == "reset":
                resets.append(float(f[1]))
                continue
        except ValueError:
            pass
        raise LinkError(f"{path}:{n}: not a line of the harness's record: {line.strip()!r} "
                        "(expected 'applied INDEX T' or 'reset T')")
    return AppliedRecord(tuple(k for k, _ in rows), tuple(t for _, t in rows), tuple(resets))


class SimavrLink:
    """The firmware in simavr behind a pseudo-terminal (wall-clock time, simulated in step).

    Parameters
    ----------
    elf, harness
        The firmware image and the harness binary (both built by ``make firmware
        simavr-harness``).
    start_timeout_s
        How long to wait for the harness to print its pty.
    platform
        The robot's platform axis (``DriveMap.platform``), or None: the harness's stepper plant
        then has no switch (nothing is wired to the STEP/DIR outputs).
    platform_start_m
        Where the carriage starts, m (default: 2 mm inside the travel from the switch's end,
        as a machine parked by its last homing: simavr runs in real time, and a seek from
        mid-travel would take minutes).
    harness_args
        More options for the harness (``("--profile", FILE)``: a cycle profile of the
        firmware, written when the link closes; ``firmware/bench/README.md``).
    applied_log
        Where the harness writes its record of applied indices (see the module); None: a
        temporary file, removed when the link closes (:meth:`applied_indices` still answers
        from what it held then).
    """

    def __init__(self, elf: Path = ELF, harness: Path = HARNESS,
                 start_timeout_s: float = 10.0, platform: PlatformMap | None = None,
                 platform_start_m: float | None = None,
                 harness_args: tuple[str, ...] = (),
                 applied_log: str | Path | None = None) -> None:
        if platform is None and platform_start_m is not None:
            raise LinkError(f"platform_start_m needs a robot with [drive.platform], got "
                            f"{platform_start_m!r}")
        for what, path in (("firmware image", elf), ("simavr harness", harness)):
            if not Path(path).is_file():
                raise LinkError(
                    f"--port simavr: the {what} {path} does not exist; build it with "
                    "`make firmware simavr-harness`"
                )
        self._tmp = None if applied_log is not None else tempfile.TemporaryDirectory(
            prefix="hoseprint-simavr-")
        self.applied_log = (Path(applied_log) if applied_log is not None
                            else Path(self._tmp.name) / "applied.log")  # type: ignore[union-attr]
        self._applied_at_close: AppliedRecord | None = None
        self._proc = subprocess.Popen(
            [str(harness), *harness_args, "--applied", str(self.applied_log), str(elf)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, bufsize=0,
        )
        self._out = b""  # the harness's stdout not yet taken as lines
        pty = self._wait_for_pty(start_timeout_s)
        try:
            if platform is not None:
                self._place_platform(platform, platform_start_m)
            self._serial = SerialLink(pty)
        except LinkError:
            self._stop()
            raise
        self.port = pty

    def _place_platform(self, pm: PlatformMap, start_m: float | None) -> None:
        if start_m is None:
            start_m = pm.travel_max_m - 0.002 if pm.switch_at_max else pm.travel_min_m + 0.002
        pos = round(pm.check_z(start_m) * pm.steps_per_m)
        side = "max" if pm.switch_at_max else "min"
        reply = self.command(f"platform {pos} {pm.home_steps} {side}")
        if not reply.startswith("ok platform"):
            raise LinkError(f"--port simavr: the harness refused the platform plant: {reply}")

    def command(self, line: str, timeout_s: float = 5.0) -> str:
        """One line to the harness's console (``docs/hardware.md``, "simavr") and its answer.

        Raises
        ------
        LinkError
            When the harness does not answer within ``timeout_s`` (wall clock).
        """
        assert self._proc.stdin is not None and self._proc.stdout is not None
        try:
            self._proc.stdin.write(line.encode("ascii") + b"\n")
            self._proc.stdin.flush()
        except OSError as e:
            raise LinkError(f"--port simavr: the harness is gone ({e})") from None
        fd = self._proc.stdout.fileno()
        deadline = time.monotonic() + timeout_s
        while b"\n" not in self._out:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                raise LinkError(f"--port simavr: the harness did not answer {line!r} within "
                                f"{timeout_s:g} s")
            chunk = os.read(fd, 4096)
            if not chunk:
                raise LinkError(f"--port simavr: the harness ended before answering {line!r}")
            self._out += chunk
        answer, _, self._out = self._out.partition(b"\n")
        return answer.decode("utf-8", "replace").strip()

    def _wait_for_pty(self, timeout_s: float) -> str:
        # raw reads of the pipe: a buffered reader would hold lines that select cannot see
        assert self._proc.stdout is not None
        fd = self._proc.stdout.fileno()
        out = b""
        ended = False
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([fd], [], [], 0.05)
            if not ready:
                continue
            chunk = os.read(fd, 4096)
            if not chunk:  # the harness ended (or is ending: its stdout closed)
                ended = True
                break
            out += chunk
            head, nl, rest = out.partition(b"\n")
            while nl:
                line = head.decode("utf-8", "replace")
                if line.startswith("pty "):
                    self._out = rest
                    return line.split()[1]
                out = rest
                head, nl, rest = out.partition(b"\n")
        try:
            rc = self._proc.wait(5.0) if ended else self._proc.poll()
        except subprocess.TimeoutExpired:
            rc = None
        err = b"" if self._proc.stderr is None or rc is None else self._proc.stderr.read()
        self._stop()
        raise LinkError(
            f"--port simavr: the harness printed no pty within {timeout_s:g} s"
            + (f" (exit {rc}: {err.decode('utf-8', 'replace').strip()})" if rc is not None
               else "")
        )

    def write(self, data: bytes) -> None:
        """Send bytes to the simulated board's UART."""
        self._serial.write(data)

    def read(self, timeout_s: float) -> bytes:
        """Bytes from the board; waits at most ``timeout_s`` (wall clock) for the first."""
        return self._serial.read(timeout_s)

    def reopen(self) -> None:
        """Close the harness's pty and open it again (the harness keeps running)."""
        self._serial.reopen()

    def now(self) -> float:
        """Wall-clock monotonic time, s (the harness paces simulated time to it)."""
        return self._serial.now()

    def _stop(self) -> None:
        if self._proc.poll() is None:
            try:
                assert self._proc.stdin is not None
                self._proc.stdin.write(b"quit\n")
                self._proc.stdin.flush()
                self._proc.wait(5)
            except (OSError, subprocess.TimeoutExpired):
                self._proc.kill()
                self._proc.wait()

    def applied_record(self) -> AppliedRecord:
        """The board's own record so far: every new ``last_applied_index`` the firmware
        reached, with its simulated time, in order, and its resets (:func:`read_applied`;
        after :meth:`close`, the record as it was then)."""
        if self._applied_at_close is not None:
            return self._applied_at_close
        return read_applied(self.applied_log)

    def applied_indices(self) -> list[int]:
        """The board indices the firmware applied, in order (:meth:`applied_record`)."""
        return list(self.applied_record().indices)

    def close(self) -> None:
        """Close the pty and stop the harness (idempotent)."""
        if hasattr(self, "_serial"):
            self._serial.close()
        self._stop()
        if self._tmp is not None:
            if self._applied_at_close is None and self.applied_log.is_file():
                self._applied_at_close = read_applied(self.applied_log)
            self._tmp.cleanup()
