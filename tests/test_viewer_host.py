"""``hoseprint view --host``: a host other than loopback is warned about on stderr, and the
viewer prints the addresses it really listens on (read from the kernel's tables) — checked by
opening each of them, and the ones it does not list, in a network namespace of the test's own
(``unshare -n``): loopback with two documentation addresses, nothing else."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hoseprint.view.addresses import Listening, _hex_address, urls

PROBE = Path(__file__).with_name("view_host_probe.py")
NETNS = ("ip link set lo up && ip addr add 192.0.2.7/32 dev lo && "
         "ip addr add 2001:db8::7/128 dev lo && exec \"$0\" \"$@\"")


def _probe(host: str, *extra: str) -> dict:
    r = subprocess.run(["unshare", "-n", "bash", "-c", NETNS, sys.executable, str(PROBE), host,
                        *extra], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.mark.slow
def test_every_ipv4_address_is_warned_about_and_listed() -> None:
    r = _probe("0.0.0.0", "http://[2001:db8::7]:{port}/")
    p = r["port"]
    assert r["lines"][0] == f"hoseprint view: serving on http://127.0.0.1:{p}/ (Ctrl-C to stop)"
    assert r["lines"][1:] == [f"hoseprint view: listening on 0.0.0.0:{p} (every IPv4 address "
                              f"of this machine): http://127.0.0.1:{p}/ http://192.0.2.7:{p}/"]
    assert "warning: --host 0.0.0.0 is not loopback" in r["stderr"]
    get = r["get"]
    assert get[f"http://127.0.0.1:{p}/"] == 200 and get[f"http://192.0.2.7:{p}/"] == 200
    assert get[f"http://[2001:db8::7]:{p}/"] != 200  # IPv4 only: not listed, not listening


@pytest.mark.slow
def test_loopback_is_quiet_and_one_address_is_that_address() -> None:
    r = _probe("127.0.0.1", "http://192.0.2.7:{port}/")
    p = r["port"]
    assert r["urls"] == [f"http://127.0.0.1:{p}/"] and "warning" not in r["stderr"]
    assert r["get"] == {f"http://127.0.0.1:{p}/": 200,
                        f"http://192.0.2.7:{p}/": "ConnectionRefusedError"}
    r = _probe("192.0.2.7", "http://127.0.0.1:{port}/")
    p = r["port"]
    assert r["urls"] == [f"http://192.0.2.7:{p}/"]
    assert "warning: --host 192.0.2.7 is not loopback" in r["stderr"]
    assert r["get"] == {f"http://192.0.2.7:{p}/": 200,
                        f"http://127.0.0.1:{p}/": "ConnectionRefusedError"}


def test_kernel_addresses_and_urls() -> None:
    # /proc/net/tcp prints 127.0.0.1 as 0100007F, tcp6 ::1 as four little-endian words
    assert _hex_address("0100007F", v6=False) == "127.0.0.1"
    assert _hex_address("00000000000000000000000001000000", v6=True) == "::1"
    socks = [Listening("0.0.0.0", 8080), Listening("::", 8080)]
    assert urls(socks, ["127.0.0.1", "192.0.2.7", "::1", "fe80::1", "2001:db8::7"]) == [
        "http://127.0.0.1:8080/", "http://192.0.2.7:8080/", "http://[::1]:8080/",
        "http://[2001:db8::7]:8080/"]
    assert socks[0].wildcard and not socks[0].loopback and Listening("::1", 1).loopback
