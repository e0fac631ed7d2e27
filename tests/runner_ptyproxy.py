"""A cable that can be pulled: ``python tests/runner_ptyproxy.py LINK TARGET`` makes a new
pseudo-terminal, points the symbolic link LINK at it (the name a host opens, as
``/dev/serial/by-id/...`` names a USB device), prints ``ready`` and copies bytes both ways
between it and TARGET (the board's pty) until killed. Killed, its pty is gone: the host's
descriptor fails. Started again with the same LINK, the device is back under the same name
at a new pty, as a USB board that was unplugged and plugged in again."""

from __future__ import annotations

import os
import select
import sys
import termios
import tty


def main(link: str, target: str) -> None:
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    os.close(slave)  # the host opens it by LINK
    tmp = link + ".new"
    if os.path.lexists(tmp):
        os.unlink(tmp)
    os.symlink(name, tmp)
    os.replace(tmp, link)
    board = os.open(target, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(board)
    attrs = termios.tcgetattr(board)  # the cable keeps DTR up when it goes: no board reset
    attrs[2] &= ~termios.HUPCL
    termios.tcsetattr(board, termios.TCSANOW, attrs)
    print("ready", flush=True)
    while True:
        r, _, _ = select.select([master, board], [], [], 0.5)
        for fd in r:
            try:
                data = os.read(fd, 4096)
            except OSError:  # no host has the pty open (yet, or any more): wait for one
                select.select([], [], [], 0.005)
                continue
            if data:
                os.write(board if fd == master else master, data)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
