"""Where a server of this process really listens, from the kernel's own tables (Linux).

``hoseprint view --host`` hands the host to viser, whose server binds every address the
name resolves to; what it bound is read back here: the TCP sockets in state LISTEN on the
port (``/proc/net/tcp``, ``/proc/net/tcp6``) that belong to this process (their inodes among
``/proc/self/fd``), and, for a wildcard (``0.0.0.0``, ``::``), the machine's addresses of that
family (``/proc/net/fib_trie``'s local IPv4 addresses, ``/proc/net/if_inet6``), the ones a
browser elsewhere could open.
"""

from __future__ import annotations

import ipaddress
import itertools
import os
import socket
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Listening", "is_loopback_host", "listening", "local_addresses", "urls"]

_LISTEN = "0A"  # TCP_LISTEN in /proc/net/tcp*


@dataclass(frozen=True)
class Listening:
    """A listening socket: ``address`` (``0.0.0.0``, ``::`` or one address) and ``port``."""

    address: str
    port: int

    @property
    def wildcard(self) -> bool:
        """Every address of its family (``0.0.0.0`` or ``::``)."""
        return ipaddress.ip_address(self.address).is_unspecified

    @property
    def loopback(self) -> bool:
        """Reachable from this machine only."""
        return ipaddress.ip_address(self.address).is_loopback


def _socket_inodes(proc: Path) -> set[str]:
    out = set()
    for fd in (proc / "fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            out.add(target[8:-1])
    return out


def _hex_address(text: str, v6: bool) -> str:
    raw = bytes.fromhex(text)
    # the kernel prints each 32-bit word in host (little-endian) order
    raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    return str(ipaddress.IPv6Address(raw) if v6 else ipaddress.IPv4Address(raw))


def listening(port: int, proc: Path = Path("/proc/self"),
              net: Path = Path("/proc/net")) -> list[Listening]:
    """The TCP sockets of this process listening on ``port``, IPv4 first (``[]`` without
    ``/proc``)."""
    try:
        inodes = _socket_inodes(proc)
    except OSError:
        return []
    out = []
    for name, v6 in (("tcp", False), ("tcp6", True)):
        try:
            lines = (net / name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            local, state, inode = f[1], f[3], f[9]
            addr, _, hex_port = local.partition(":")
            if state == _LISTEN and inode in inodes and int(hex_port, 16) == port:
                out.append(Listening(_hex_address(addr, v6), port))
    return sorted(set(out), key=lambda s: (":" in s.address, s.address))


def local_addresses(net: Path = Path("/proc/net")) -> list[str]:
    """This machine's IPv4 and IPv6 addresses (loopback included), IPv4 first."""
    v4: set[str] = set()
    try:
        lines = (net / "fib_trie").read_text().splitlines()
    except OSError:
        lines = []
    for prev, line in itertools.pairwise(lines):
        if line.strip() == "/32 host LOCAL":
            v4.add(prev.split()[-1])
    v6: set[str] = set()
    try:
        for line in (net / "if_inet6").read_text().splitlines():
            v6.add(str(ipaddress.IPv6Address(bytes.fromhex(line.split()[0]))))
    except OSError:
        pass
    return sorted(v4, key=ipaddress.IPv4Address) + sorted(v6, key=ipaddress.IPv6Address)


def urls(sockets: list[Listening], addresses: list[str] | None = None) -> list[str]:
    """The ``http://…/`` addresses the sockets answer on (a wildcard: each local address of
    its family; IPv6 link-local ones left out, they need an interface to be opened)."""
    addresses = local_addresses() if addresses is None else addresses
    out: list[str] = []
    for s in sockets:
        v6 = ":" in s.address
        hosts = [a for a in addresses if (":" in a) == v6
                 and not ipaddress.ip_address(a).is_link_local] if s.wildcard else [s.address]
        for h in hosts:
            url = f"http://[{h}]:{s.port}/" if v6 else f"http://{h}:{s.port}/"
            if url not in out:
                out.append(url)
    return out


def is_loopback_host(host: str) -> bool:
    """Whether every address ``host`` names is a loopback one (``127.0.0.1``, ``::1``,
    ``localhost``); an empty host or a wildcard is not."""
    if not host:
        return False
    try:
        infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
    except OSError:
        return False
    return all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)
