"""``hoseprint doctor``: what a rig needs, checked one line each (``docs/runner.md``,
"hoseprint doctor").

The settings in force (config file, ``--port``, ``--robot``), the toolchain, the firmware's C
core (loaded, and a sim board's ``HELLO``), the numba cache, the simavr harness, the serial
port (it exists, it is a serial device, this user may read and write it) and the board's
``HELLO`` against the robot file (protocol, firmware, channels, configuration CRC; nothing is
sent that changes the board). Each check is ``ok``, ``warn`` (works, with a caveat) or
``FAIL``; the exit status is 1 when one failed.
"""

from __future__ import annotations

import argparse
import grp
import json
import os
import shutil
import stat
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hoseprint import __version__
from hoseprint.cli._common import EXIT_RUNTIME, FILE, _add_robot, _ex, _robot
from hoseprint.cli.settings import board_and_robot, config_path, read_config

__all__ = ["Check", "can_read_write", "run_checks"]


@dataclass(frozen=True)
class Check:
    """One line of the doctor: ``name``, ``status`` (``ok``, ``warn``, ``FAIL``), ``detail``."""

    name: str
    status: str
    detail: str


def _add_doctor(sub: Any) -> None:
    p = sub.add_parser("doctor", help="check the toolchain, the C core, the port and the board",
                       **_ex("hoseprint doctor --port /dev/ttyACM0 --robot rig.toml"))
    a = p.add_argument("--port", default=None,
                       help="the board to check (default: $HOSEPRINT_PORT, the config file's "
                            "port, else sim)")
    a.complete = FILE  # type: ignore[attr-defined]
    _add_robot(p)
    p.add_argument("--no-board", action="store_true",
                   help="do not open the port (opening resets a stock Mega the first time)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_doctor)


def _doctor(args: argparse.Namespace) -> int:
    checks = run_checks(args)
    if args.json:
        print(json.dumps([asdict(c) for c in checks], indent=2))
    else:
        width = max(len(c.name) for c in checks)
        for c in checks:
            print(f"{c.status:<5} {c.name:<{width}}  {c.detail}")
    return EXIT_RUNTIME if any(c.status == "FAIL" for c in checks) else 0


def run_checks(args: argparse.Namespace) -> list[Check]:
    """Every check, in order (``args``: ``port``, ``robot`` resolved by the settings)."""
    out = [_settings(args), Check("python", "ok", f"{sys.version.split()[0]} "
                                                   f"({sys.executable}), hoseprint "
                                                   f"{__version__}")]
    out += _toolchain()
    out += [_c_core(), _numba_cache(), _simavr()]
    robot_check, robot = _robot_file(args)
    out.append(robot_check)
    if args.port not in ("sim", "simavr"):
        out.append(_serial_port(args.port))
    if not args.no_board and robot is not None and out[-1].status != "FAIL":
        out.append(_board_hello(args.port, robot))
    return out


# -- the checks ----------------------------------------------------------------------------
def _settings(args: argparse.Namespace) -> Check:
    path = config_path()
    where = f"config file {path}" + ("" if path.exists() else " (none)")
    try:
        read_config(path)
    except ValueError as e:
        return Check("settings", "FAIL", f"{where}: {e}")
    return Check("settings", "ok", f"{where}; {board_and_robot(args)}")


def _first_line(cmd: list[str]) -> str:
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"({e})"
    text = (r.stdout or r.stderr).strip().splitlines()
    return text[0] if text else ""


#: (program, what it is for, how to get it)
_TOOLS = (
    ("gcc", "builds the C core from source (pip install from a checkout)", "apt-get install gcc"),
    ("avr-gcc", "builds the firmware (make firmware)", "apt-get install gcc-avr avr-libc"),
    ("avrdude", "flashes the board (docs/hardware.md)", "apt-get install avrdude"),
)


def _toolchain() -> list[Check]:
    out = []
    for prog, what, how in _TOOLS:
        path = shutil.which(prog)
        if path is None:
            out.append(Check(prog, "warn", f"not found: it {what}; {how}"))
        else:
            version = _first_line([path, "--version"]) if prog != "avrdude" else "found"
            out.append(Check(prog, "ok", f"{path}: {version}"))
    return out


def _c_core() -> Check:
    from hoseprint.drive.client import Board
    from hoseprint.drive.protocol.messages import Hello, HelloReply
    from hoseprint.drive.sim.board import SimBoard, SimLink, core_library
    from hoseprint.robot import Robot

    try:
        robot = Robot.prototype()
        board = Board(SimLink(SimBoard(robot), speedup="max"), robot)
        hr = board.request(Hello())
    except (ValueError, OSError) as e:  # what is wrong is the answer here
        return Check("C core", "FAIL", f"the sim board does not run: {' '.join(str(e).split())}")
    if not isinstance(hr, HelloReply):
        return Check("C core", "FAIL", f"the sim board answered HELLO with {hr!r}")
    return Check("C core", "ok", f"{core_library()}: firmware {hr.fw_major}.{hr.fw_minor}."
                                 f"{hr.fw_patch}, protocol {hr.protocol_version}")


def _numba_cache() -> Check:
    from hoseprint.twin import rod

    cache = getattr(rod._element, "_cache", None)
    path = Path(getattr(cache, "cache_path", "") or ".")
    if not path.is_dir() and not os.access(path.parent, os.W_OK):
        return Check("numba cache", "warn", f"{path} cannot be created: every run compiles "
                                            f"the kernels (about 15 s); set NUMBA_CACHE_DIR")
    n = len(list(path.glob("*.nbi"))) if path.is_dir() else 0
    if path.is_dir() and not os.access(path, os.W_OK):
        return Check("numba cache", "warn", f"{path} is not writable ({n} kernels cached "
                                            f"there): set NUMBA_CACHE_DIR")
    if n == 0:
        return Check("numba cache", "warn", f"{path}: nothing cached yet, the first run "
                                            f"compiles the kernels (about 15 s)")
    return Check("numba cache", "ok", f"{path}: {n} of the twin's kernels cached")


def _simavr() -> Check:
    from hoseprint.drive.sim.simavr import ELF, HARNESS

    missing = [str(p) for p in (HARNESS, ELF) if not p.is_file()]
    if missing:
        return Check("simavr harness", "warn", f"{', '.join(missing)} missing: --port simavr "
                                               f"needs `make firmware simavr-harness` in a "
                                               f"source checkout")
    return Check("simavr harness", "ok", f"{HARNESS} with {ELF}")


def _robot_file(args: argparse.Namespace) -> tuple[Check, Any]:
    try:
        robot = _robot(args)
    except (ValueError, OSError) as e:
        return Check("robot", "FAIL", " ".join(str(e).split())), None
    return Check("robot", "ok", f"{args.robot or 'the prototype'}: {robot.name}"), robot


def can_read_write(st: os.stat_result, uid: int, groups: set[int]) -> bool:
    """Whether a user (``uid``, in ``groups``) may read and write a file of status ``st``
    (root always may; else the owner's, the group's or the others' bits, as the kernel
    picks them)."""
    if uid == 0:
        return True
    mode = st.st_mode
    if st.st_uid == uid:
        return bool(mode & stat.S_IRUSR and mode & stat.S_IWUSR)
    if st.st_gid in groups:
        return bool(mode & stat.S_IRGRP and mode & stat.S_IWGRP)
    return bool(mode & stat.S_IROTH and mode & stat.S_IWOTH)


def _serial_port(port: str, uid: int | None = None, groups: set[int] | None = None) -> Check:
    uid = os.getuid() if uid is None else uid
    groups = set(os.getgroups()) | {os.getgid()} if groups is None else groups
    try:
        st = os.stat(port)
    except FileNotFoundError:
        return Check("serial port", "FAIL", f"{port} does not exist: is the board plugged in "
                                            f"(ls /dev/ttyACM* /dev/ttyUSB*)?")
    except OSError as e:
        return Check("serial port", "FAIL", f"{port}: {e.strerror}")
    if not stat.S_ISCHR(st.st_mode):
        return Check("serial port", "FAIL", f"{port} is not a serial device (not a character "
                                            f"device)")
    if not can_read_write(st, uid, groups):
        try:
            group = grp.getgrgid(st.st_gid).gr_name
        except KeyError:
            group = str(st.st_gid)
        return Check("serial port", "FAIL",
                     f"{port}: this user may not read and write it (mode "
                     f"{stat.filemode(st.st_mode)}, group {group}): `sudo usermod -aG {group} "
                     f"$USER`, then log in again")
    return Check("serial port", "ok", f"{port}: a serial device this user may read and write")


def _board_hello(port: str, robot: Any) -> Check:
    from hoseprint.drive.client import Board, open_link
    from hoseprint.drive.client.board import FIRMWARE_MAJOR, fault_names
    from hoseprint.drive.protocol.messages import Hello, HelloReply, Status, StatusReply
    from hoseprint.drive.protocol.wire import PROTOCOL_VERSION

    try:
        link = open_link(port, robot, speedup="max" if port == "sim" else 1.0)
    except ValueError as e:
        return Check("board", "FAIL", " ".join(str(e).split()))
    try:
        board = Board(link, robot, timeout_s=3.0)
        hr = board.request(Hello())
        if not isinstance(hr, HelloReply):
            return Check("board", "FAIL", f"{port}: HELLO answered {hr!r}")
        st = board.request(Status())
    except ValueError as e:
        return Check("board", "FAIL", f"{port}: {' '.join(str(e).split())}")
    finally:
        link.close()
    fw = f"{hr.fw_major}.{hr.fw_minor}.{hr.fw_patch}"
    ours = board.config.crc32
    head = f"{port}: firmware {fw}, protocol {hr.protocol_version}, {hr.n_tendons} channels"
    if hr.protocol_version != PROTOCOL_VERSION or hr.fw_major != FIRMWARE_MAJOR:
        return Check("board", "FAIL", f"{head}: this host speaks protocol {PROTOCOL_VERSION} "
                                      f"to firmware {FIRMWARE_MAJOR}.x")
    if hr.n_tendons < robot.n_tendons:
        return Check("board", "FAIL", f"{head}: the robot has {robot.n_tendons} tendons")
    faults = fault_names(st.faults) if isinstance(st, StatusReply) else []
    tail = f"; latched faults {', '.join(faults)} (hoseprint drive clear)" if faults else ""
    if hr.config_crc == ours:
        return Check("board", "warn" if faults else "ok",
                     f"{head}, configured for this robot (CRC-32 0x{ours:08x}){tail}")
    if hr.config_crc == 0:
        return Check("board", "warn" if faults else "ok",
                     f"{head}, not configured yet (the first command configures it){tail}")
    return Check("board", "FAIL", f"{head}: configured for another robot (CRC-32 "
                                  f"0x{hr.config_crc:08x}, this robot's 0x{ours:08x}): check "
                                  f"--robot, or reconfigure with --configure{tail}")
