"""The ``simavr`` link: the firmware's own ELF running in simavr, reached over a pty.

``firmware/build/sim/hoseprint_sim`` (``make firmware simavr-harness``) runs
``firmware/build/hoseprint.elf`` on a simulated ATmega2560 with UART0 bridged to a
pseudo-terminal and a plant on the pins (motors → encoders on the SPI bus, the loop current
on the ADC, the e-stop contact); ``docs/hardware.md`` ("simavr") describes it. This link starts
the harness, opens its pty as a :class:`~hoseprint.drive.link.SerialLink` and stops the
harness when closed. For a robot with a motorised platform axis it places the harness's
stepper plant: the limit switch where the robot file says it trips, the carriage near it.
"""

from __future__ import annotations

import os
import select
import subprocess
import time
from pathlib import Path

from hoseprint.drive.link import LinkError, SerialLink
from hoseprint.drive.mapping import PlatformMap

__all__ = ["ELF", "HARNESS", "SimavrLink"]

_ROOT = Path(__file__).resolve().parents[4]
ELF = _ROOT / "firmware" / "build" / "hoseprint.elf"
HARNESS = _ROOT / "firmware" / "build" / "sim" / "hoseprint_sim"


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
    """

    def __init__(self, elf: Path = ELF, harness: Path = HARNESS,
                 start_timeout_s: float = 10.0, platform: PlatformMap | None = None,
                 platform_start_m: float | None = None,
                 harness_args: tuple[str, ...] = ()) -> None:
        if platform is None and platform_start_m is not None:
            raise LinkError(f"platform_start_m needs a robot with [drive.platform], got "
                            f"{platform_start_m!r}")
        for what, path in (("firmware image", elf), ("simavr harness", harness)):
            if not Path(path).is_file():
                raise LinkError(
                    f"--port simavr: the {what} {path} does not exist; build it with "
                    "`make firmware simavr-harness`"
                )
        self._proc = subprocess.Popen(
            [str(harness), *harness_args, str(elf)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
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
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([fd], [], [], 0.05)
            if not ready:
                continue
            chunk = os.read(fd, 4096)
            if not chunk:  # the harness ended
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
        rc = self._proc.poll()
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

    def close(self) -> None:
        """Close the pty and stop the harness (idempotent)."""
        if hasattr(self, "_serial"):
            self._serial.close()
        self._stop()
