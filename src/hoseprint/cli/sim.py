"""``hoseprint sim serve``: the virtual rig, a powered sim board behind a pty
(``docs/hardware.md``, "The virtual rig")."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from hoseprint._checks import nonnegative
from hoseprint.cli._common import CliError, _add_robot, _ex, _robot
from hoseprint.cli.logs import say
from hoseprint.robot import Robot

_SERVE_EPILOG = """examples:
  hoseprint sim serve --plant twin            # prints: pty /dev/pts/N
  hoseprint drive status --port /dev/pts/N    # from another terminal, as on /dev/ttyACM0
  hoseprint sim serve --link /tmp/hoseprint-rig --log rig.log   # a stable name, a record
  hoseprint sim serve --latency-ms 16         # behind a USB-serial adapter's latency timer

console (stdin, one command a line): state, estop 0|1, encfail CH 0|1, reset, quit"""


def _add_sim(sub: Any) -> None:
    p = sub.add_parser("sim", help="the virtual rig: a powered sim board on a pty",
                       **_ex("hoseprint sim serve --plant twin"))
    ssub = p.add_subparsers(dest="sim_command", required=True, metavar="ACTION")
    q = ssub.add_parser(
        "serve", help="run one powered sim board behind a pty until stopped",
        description="Run the firmware's C core with the motor, pump and plant (as --port sim\n"
                    "has) behind a pseudo-terminal until Ctrl-C, keeping its state between\n"
                    "the commands that open it; it resets when an open raises DTR, as a\n"
                    "stock Mega does (docs/hardware.md, \"The virtual rig\"). Prints\n"
                    "'pty PATH' on stdout; every drive, run and job command reaches the\n"
                    "board with --port PATH.",
        epilog=_SERVE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_robot(q)
    q.add_argument("--plant", default="ideal",
                   help="the plant behind the board, one the sim board has (default ideal: "
                        "unloaded motors; twin: the mechanics twin's tendon tensions load them; "
                        "dynamic: the hose sways by its dynamics and loads them)")
    q.add_argument("--plant-robot", metavar="FILE",
                   help="with --plant twin or dynamic: the simulated hose is this robot file's")
    q.add_argument("--hose-full", action="store_true",
                   help="with --plant twin or dynamic: the line starts primed, the hose full of "
                        "the paper mix (default: empty until a run primes it)")
    q.add_argument("--speedup", type=float, default=1.0, metavar="X",
                   help="simulated seconds per second (default 1: real time), from 1 to "
                        "the robot's [drive] watchdog_ms / 40 ms (5 for the prototype's "
                        "200 ms): a host times its waits in wall time, and beats every 20 ms "
                        "of it; two beats must come within the board's watchdog")
    q.add_argument("--no-reset-on-open", action="store_true",
                   help="a board whose auto-reset is disabled: opening the port (DTR) does "
                        "not reset it (default: it does, as a stock Arduino Mega)")
    q.add_argument("--boot-s", type=float, default=None, metavar="S",
                   help="the bootloader's time after a reset, s (default 1)")
    q.add_argument("--log", metavar="FILE",
                   help="append the rig's record here: applied indices, fault changes, opens, "
                        "resets (one line each)")
    q.add_argument("--link", metavar="PATH",
                   help="also make PATH a symbolic link to the pty (removed when it stops)")
    q.add_argument("--latency-ms", type=float, default=0.0, metavar="MS",
                   help="delay every byte, each way, by MS ms of the rig's time (>= 0, "
                        "default 0): a USB-serial adapter's latency timer, a long line")
    p.set_defaults(func=_sim)


def _sim(args: argparse.Namespace) -> int:
    from hoseprint.drive.sim.hose import PlantSpec
    from hoseprint.drive.sim.serve import BOOT_S, VirtualRig, check_speedup

    robot = _robot(args)
    check_speedup(robot, args.speedup, name="--speedup", error=CliError)
    plant_robot = None
    for flag, given in (("--plant-robot", args.plant_robot), ("--hose-full", args.hose_full)):
        if given and args.plant == "ideal":
            raise CliError(f"{flag} needs --plant twin or dynamic, got --plant {args.plant}")
    if args.plant_robot:
        plant_robot = Robot.from_file(args.plant_robot)
    latency_ms = nonnegative("--latency-ms", args.latency_ms, error=CliError)
    rig = VirtualRig(robot, plant=PlantSpec(args.plant, plant_robot, hose_full=args.hose_full),
                     speedup=args.speedup,
                     reset_on_open=not args.no_reset_on_open,
                     boot_s=BOOT_S if args.boot_s is None else args.boot_s,
                     log=args.log, link=args.link, latency_ms=latency_ms)
    stop = lambda *_: rig.stop()  # noqa: E731
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        print(f"pty {rig.path}", flush=True)
        name = "prototype" if args.robot is None else args.robot
        say(args, f"hoseprint sim serve: a powered board on {rig.path}"
            + (f" (also {args.link})" if args.link else "")
            + f": robot {name}, plant {args.plant}, {args.speedup:g}x real time, "
            + (f"{latency_ms:g} ms latency each way, " if latency_ms else "")
            + ("resets when its port is opened (DTR)" if not args.no_reset_on_open
               else "no reset on open")
            + f"; use --port {args.link or rig.path}; Ctrl-C stops it")
        console = sys.stdin if sys.stdin is not None and not sys.stdin.closed else None
        rig.serve(console=console, out=sys.stdout)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        rig.close()
    return 0
