"""A sim board in its own process behind a real pty, in real time (for the runner's tests
that kill the host: the board outlives it, as a real one does) — the virtual rig of
``hoseprint sim serve`` (:class:`hoseprint.drive.sim.serve.VirtualRig`).

``python tests/runner_simserver.py LOG [ROBOT.toml] [--no-reset-on-open]``: prints the pty
path on stdout, runs the firmware's C core (``SimBoard``, ideal plant) at real time until
killed, appending to LOG one line per change the board makes: ``applied INDEX BOARD_S``,
``faults BITS BOARD_S``, ``rx BOARD_S`` (at most one per 10 ms: when bytes last arrived), and
the rig's ``open``, ``close`` and ``reset`` lines (docs/hardware.md, "The virtual rig").
``SIGUSR1`` resets the board (its reset pin, as a brown-out or a bumped cable would) mid-run;
``--no-reset-on-open``: a board whose auto-reset on DTR is disabled.
"""

from __future__ import annotations

import signal
import sys

from hoseprint.drive.sim.serve import VirtualRig
from hoseprint.robot import Robot


def main(argv: list[str]) -> None:
    reset_on_open = "--no-reset-on-open" not in argv
    args = [a for a in argv if not a.startswith("--")]
    robot = Robot.prototype() if len(args) < 2 else Robot.from_file(args[1])
    rig = VirtualRig(robot, log=args[0], reset_on_open=reset_on_open)
    signal.signal(signal.SIGUSR1, lambda *_: rig.reset("console"))
    print(rig.path, flush=True)
    rig.serve()


if __name__ == "__main__":
    main(sys.argv[1:])
