"""The ``simavr`` link: the firmware's own ELF running in simavr, reached over a pty.

``firmware/build/sim/hoseprint_sim`` (``make firmware simavr-harness``) runs
``firmware/build/hoseprint.elf`` on a simulated ATmega2560 with UART0 bridged to a
pseudo-terminal and a plant on the pins (motors → encoders on the SPI bus, the loop current
on the ADC, the e-stop contact); ``docs/hardware.md`` ("simavr") describes it. This link starts
the harness, opens its pty as a :class:`~hoseprint.drive.link.SerialLink` and stops the
harness when closed.
"""

from __future__ import annotations

import os
import select
import subprocess
import time
from pathlib import Path

from hoseprint.drive.link import LinkError, SerialLink

__all__ = ["ELF", "HARNESS", "SimavrLink"]

_ROOT = Path(__file__).resolve().parents[3]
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
    """

    def __init__(self, elf: Path = ELF, harness: Path = HARNESS,
                 start_timeout_s: float = 10.0) -> None:
        for what, path in (("firmware image", elf), ("simavr harness", harness)):
            if not Path(path).is_file():
                raise LinkError(
                    f"--port simavr: the {what} {path} does not exist; build it with "
                    "`make firmware simavr-harness`"
                )
        self._proc = subprocess.Popen(
            [str(harness), str(elf)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, bufsize=0,
        )
        pty = self._wait_for_pty(start_timeout_s)
        try:
            self._serial = SerialLink(pty)
        except LinkError:
            self._stop()
            raise
        self.port = pty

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
            for line in out.decode("utf-8", "replace").splitlines():
                if line.startswith("pty ") and out.endswith(b"\n"):
                    return line.split()[1]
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
