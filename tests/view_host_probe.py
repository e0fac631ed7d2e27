"""Run inside a network namespace of the test's own (``unshare -n``, loopback up with the
documentation addresses 192.0.2.7 and 2001:db8::7 on it): start ``hoseprint view --host HOST
--http-port 0``, collect what it prints, then try an HTTP GET on every address it says it
listens on and on the others given, and print all of it as JSON.

``python tests/view_host_probe.py HOST [EXTRA_URL ...]`` (EXTRA_URL with ``{port}``).
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
import urllib.request


def _lines(proc: subprocess.Popen[bytes], until_quiet_s: float) -> list[str]:
    assert proc.stdout is not None
    fd = proc.stdout.fileno()
    buf, out = b"", []
    end = time.monotonic() + 120.0
    while time.monotonic() < end:
        wait = until_quiet_s if any("listening on" in ln for ln in out) else 5.0
        if not select.select([fd], [], [], wait)[0]:
            if any("listening on" in ln for ln in out):
                break
            continue
        chunk = os.read(fd, 4096)
        if not chunk:
            break
        buf += chunk
        while b"\n" in buf:
            line, _, buf = buf.partition(b"\n")
            out.append(line.decode())
    return out


def _get(url: str) -> int | str:
    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            return int(r.status)
    except OSError as e:
        return type(getattr(e, "reason", e)).__name__


def main(host: str, *extra: str) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "hoseprint.cli", "view", "--host", host,
                             "--http-port", "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        lines = _lines(proc, until_quiet_s=1.5)
        port = int(lines[0].split(":")[-1].split("/")[0])
        said = [u for ln in lines if "listening on" in ln for u in ln.split()
                if u.startswith("http://")]
        got = {u: _get(u) for u in [*said, *(e.format(port=port) for e in extra)]}
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    print(json.dumps({"port": port, "lines": lines, "urls": said, "get": got,
                      "stderr": err.decode()}))


if __name__ == "__main__":
    main(*sys.argv[1:])
