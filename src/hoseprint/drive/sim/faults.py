"""Fault injection: a link that loses, corrupts, duplicates, reorders and delays whole frames,
and goes dead once; plus the sim plant's pressure faults, from one ``--faults`` spec.

:class:`FaultSpec` parses ``"drop=0.1,corrupt=0.1,duplicate=0.1,reorder=0.05,delay_ms=30,
disconnect_s=2,seed=1,blockage_at_s=5"``; :class:`FaultyLink` wraps any
:class:`~hoseprint.drive.link.Link`; :func:`apply_faults` puts a spec on a link (the plant
keys need the ``sim`` link). The contract: ``docs/protocol.md``, "Fault injection".
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass, field, fields

from hoseprint._checks import integer
from hoseprint.drive.link import Link
from hoseprint.drive.protocol.parser import scan_frames
from hoseprint.drive.sim.board import SimLink
from hoseprint.drive.sim.plant import PressureFaults
from hoseprint.errors import HoseprintError

__all__ = ["DISCONNECT_WINDOW_S", "FaultSpec", "FaultSpecError", "FaultStats", "FaultyLink",
           "FrameSplitter", "apply_faults"]

#: Without ``disconnect_at_s``, the outage starts at a time drawn uniformly from this window,
#: s of link time after the :class:`FaultyLink` was made (from the spec's seed).
DISCONNECT_WINDOW_S: tuple[float, float] = (2.0, 20.0)

#: A frame held back for a reordering goes out behind the next frame in its direction, or
#: after this long (link time, s) when no other frame comes.
REORDER_HOLD_S: float = 0.05

_MIN_WAIT_S = 1e-4  # the shortest wait on the inner link (time always moves on)

_RATES = ("drop", "corrupt", "duplicate", "reorder")
_DIRS = ("both", "in", "out")
_TIMES = ("delay_ms", "disconnect_s", "disconnect_at_s", "blockage_at_s", "overpressure_at_s",
          "signal_loss_at_s")


class FaultSpecError(HoseprintError):
    """A ``--faults`` spec that cannot be used (names the key, the value and what is allowed)."""


@dataclass(frozen=True)
class FaultSpec:
    """What to inject. Every field optional; the defaults inject nothing.

    Attributes
    ----------
    drop, corrupt, duplicate, reorder
        Per-frame probabilities in ``[0, 1)``, each direction alike: the frame is lost; one
        random bit of it is flipped; it arrives twice; it is held back and arrives after the
        next frame in its direction.
    delay_ms
        Latency added to every frame, each direction, ms of the link's clock (``>= 0``).
    disconnect_s
        Length of the one outage (nothing passes either way), s (``>= 0``; 0: none).
    disconnect_at_s
        When it starts, s of link time after the link was wrapped; ``None``: drawn from the
        seed in :data:`DISCONNECT_WINDOW_S`.
    disconnect_dir
        Which way the outage cuts: ``"both"`` (default), ``"in"`` (board → host only: the
        board still hears the host, its watchdog fed, while the host hears nothing) or
        ``"out"`` (host → board only).
    seed
        The random stream's seed (an integer >= 0).
    blockage_at_s, overpressure_at_s, signal_loss_at_s
        Sim plant faults (``sim`` link only), s of simulated time: a blocked line, a slow
        over-pressure, a lost 4–20 mA signal (:class:`~hoseprint.drive.sim.plant.PressureFaults`).
    """

    drop: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    disconnect_s: float = 0.0
    disconnect_at_s: float | None = None
    disconnect_dir: str = "both"
    seed: int = 0
    blockage_at_s: float | None = None
    overpressure_at_s: float | None = None
    signal_loss_at_s: float | None = None

    def __post_init__(self) -> None:
        for key in _RATES:
            v = getattr(self, key)
            if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                    or not 0.0 <= v < 1.0):
                raise FaultSpecError(f"faults: {key} must be a probability in [0, 1), got {v!r}")
            object.__setattr__(self, key, float(v))
        for key in _TIMES:
            v = getattr(self, key)
            if v is None and key not in ("delay_ms", "disconnect_s"):
                continue
            if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                    or v < 0):
                unit = "ms" if key == "delay_ms" else "s"
                raise FaultSpecError(f"faults: {key} must be a finite number >= 0 ({unit}), "
                                     f"got {v!r}")
            object.__setattr__(self, key, float(v))
        integer("faults: seed", self.seed, 0, error=FaultSpecError)
        if self.disconnect_dir not in _DIRS:
            raise FaultSpecError(f"faults: disconnect_dir must be one of {', '.join(_DIRS)}, "
                                 f"got {self.disconnect_dir!r}")
        if self.disconnect_at_s is not None and self.disconnect_s == 0:
            raise FaultSpecError(f"faults: disconnect_at_s={self.disconnect_at_s:g} needs "
                                 f"disconnect_s > 0 (how long the link is dead)")

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The keys a spec may have, in this order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def parse(cls, text: str) -> FaultSpec:
        """A spec from ``"key=value,key=value"`` (spaces allowed; ``""``: no faults).

        Raises
        ------
        FaultSpecError
            An unknown or repeated key (the known ones listed), a part without ``=``, a
            value that is not a number, or a value outside its range.
        """
        if not isinstance(text, str):
            raise FaultSpecError(f"faults must be a string like 'drop=0.1,seed=1', got {text!r}")
        known = cls.keys()
        values: dict[str, float | int] = {}
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            key, eq, raw = (s.strip() for s in part.partition("="))
            if not eq:
                raise FaultSpecError(f"faults: {part!r} is not key=value (keys: "
                                     f"{', '.join(known)})")
            if key not in known:
                raise FaultSpecError(f"faults: unknown key {key!r} (value {raw!r}); the keys "
                                     f"are {', '.join(known)}")
            if key in values:
                raise FaultSpecError(f"faults: {key} given twice")
            if key == "disconnect_dir":
                values[key] = raw  # type: ignore[assignment]
                continue
            try:
                values[key] = int(raw) if key == "seed" else float(raw)
            except ValueError:
                what = "an integer >= 0" if key == "seed" else "a number"
                raise FaultSpecError(f"faults: {key} must be {what}, got {raw!r}") from None
        return cls(**values)  # type: ignore[arg-type]

    @property
    def link_faults(self) -> bool:
        """Whether the spec does anything to the bytes."""
        return any(getattr(self, k) > 0 for k in (*_RATES, "delay_ms", "disconnect_s"))

    @property
    def pressure_faults(self) -> PressureFaults | None:
        """The sim plant's faults of the spec (``None``: none)."""
        if (self.blockage_at_s is None and self.overpressure_at_s is None
                and self.signal_loss_at_s is None):
            return None
        return PressureFaults(blockage_at_s=self.blockage_at_s,
                              overpressure_at_s=self.overpressure_at_s,
                              signal_loss_at_s=self.signal_loss_at_s)


class FrameSplitter:
    """Cuts a byte stream into whole protocol frames (``SYNC``, ``LEN`` ≤ 200, good CRC) and
    the bytes between them (anything else: a zero flush, noise), in order, never waiting: the
    parser's hunt (:func:`~hoseprint.drive.protocol.parser.scan_frames`).

    :meth:`feed` returns ``(is_frame, bytes)`` pieces; the tail of a frame not yet complete is
    kept (at most 205 bytes) for the next call.
    """

    def __init__(self) -> None:
        self._buf = bytearray()

    @property
    def pending(self) -> int:
        """Bytes held for a frame not yet complete."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[tuple[bool, bytes]]:
        """Feed bytes; returns the pieces they complete."""
        self._buf += data
        out: list[tuple[bool, bytes]] = []
        junk = bytearray()
        for kind, piece in scan_frames(self._buf):
            if kind != "frame":
                junk += piece
                continue
            if junk:
                out.append((False, bytes(junk)))
                junk = bytearray()
            out.append((True, piece))
        if junk:
            out.append((False, bytes(junk)))
        return out


@dataclass
class FaultStats:
    """What a :class:`FaultyLink` did in one direction (``"out"``: host → board).

    ``frames`` counts the whole frames that came in; each is then dropped, or passed on
    (maybe corrupted, maybe twice, maybe held back behind the next one), or lost in the
    outage. ``other_bytes`` are bytes between frames, passed on untouched (or lost in the
    outage, ``outage_bytes``).
    """

    frames: int = 0
    dropped: int = 0
    corrupted: int = 0
    duplicated: int = 0
    reordered: int = 0
    delayed: int = 0
    outage_frames: int = 0
    other_bytes: int = 0
    outage_bytes: int = 0


@dataclass
class _Direction:
    rng: random.Random
    stats: FaultStats = field(default_factory=FaultStats)
    splitter: FrameSplitter = field(default_factory=FrameSplitter)
    queue: deque[tuple[float, bytes]] = field(default_factory=deque)  # (due, bytes), FIFO
    held: bytes | None = None
    held_since: float = 0.0


class FaultyLink:
    """A :class:`~hoseprint.drive.link.Link` that applies a :class:`FaultSpec` to every frame
    in both directions (``docs/protocol.md``, "Fault injection").

    Per frame, with independent draws from a stream seeded by ``spec.seed`` (one per
    direction): lost with ``drop``; else one bit flipped with ``corrupt``; sent twice with
    ``duplicate``; held back with ``reorder`` (it goes out behind the next frame in its
    direction, or after :data:`REORDER_HOLD_S`). Every piece then waits ``delay_ms`` of the
    inner link's :meth:`now` (first in, first out: no overtaking), so with the sim link the
    delays run in simulated time. Once, from :attr:`disconnect_at_s` for ``disconnect_s``,
    nothing passes either way: what would be delivered in that span is lost.

    Parameters
    ----------
    inner
        The link to wrap.
    spec
        What to inject (its plant keys are ignored here: :func:`apply_faults`).
    """

    def __init__(self, inner: Link, spec: FaultSpec) -> None:
        self.inner = inner
        self.spec = spec
        self._delay_s = spec.delay_ms / 1000.0
        t0 = inner.now()
        self.disconnect_at_s: float | None = None
        """Link time the outage starts (``None``: no outage)."""
        if spec.disconnect_s > 0:
            at = spec.disconnect_at_s
            if at is None:
                at = random.Random(f"{spec.seed}:disconnect").uniform(*DISCONNECT_WINDOW_S)
            self.disconnect_at_s = t0 + at
        self._out = _Direction(random.Random(f"{spec.seed}:out"))
        self._in = _Direction(random.Random(f"{spec.seed}:in"))

    # -- public --------------------------------------------------------------------------
    @property
    def stats_out(self) -> FaultStats:
        """Host → board counters."""
        return self._out.stats

    @property
    def stats_in(self) -> FaultStats:
        """Board → host counters."""
        return self._in.stats

    def disconnected(self, t: float | None = None, way: str = "both") -> bool:
        """Whether the link is in its outage at link time ``t`` (default: now), for the
        direction ``way`` (``"in"``: board → host, ``"out"``: host → board)."""
        if self.disconnect_at_s is None:
            return False
        if way != "both" and self.spec.disconnect_dir not in ("both", way):
            return False
        t = self.inner.now() if t is None else t
        return self.disconnect_at_s <= t < self.disconnect_at_s + self.spec.disconnect_s

    def write(self, data: bytes) -> None:
        """Bytes to the board: cut into frames, faulted, queued for their due time."""
        now = self.inner.now()
        self._accept(self._out, data, now)
        self._release_out(now)

    def read(self, timeout_s: float) -> bytes:
        """Bytes from the board whose due time has come, waiting at most ``timeout_s`` of the
        inner link's clock; the frames to the board fall due meanwhile are sent."""
        end = self.inner.now() + max(0.0, timeout_s)
        while True:
            now = self.inner.now()
            self._release_out(now)
            got = self._pop_due(self._in, now)
            if got or now >= end - 1e-9:
                return got
            due = [end]
            for d in (self._out, self._in):
                if d.queue:
                    due.append(d.queue[0][0])
                if d.held is not None:
                    due.append(d.held_since + REORDER_HOLD_S)
            data = self.inner.read(max(_MIN_WAIT_S, min(due) - now))
            if data:
                self._accept(self._in, data, self.inner.now())

    def now(self) -> float:
        """The inner link's clock, s."""
        return self.inner.now()

    def close(self) -> None:
        """Close the inner link."""
        self.inner.close()

    # -- inside --------------------------------------------------------------------------
    def _accept(self, d: _Direction, data: bytes, now: float) -> None:
        """Fault the pieces of ``data`` and queue them with their due time."""
        st = d.stats
        r = d.rng
        sp = self.spec
        for is_frame, piece in d.splitter.feed(data):
            if not is_frame:
                st.other_bytes += len(piece)
                self._queue(d, piece, now)
                continue
            st.frames += 1
            # one draw per fault per frame, always in this order: the stream for a seed is
            # the same whatever the rates (a rate of 0 never fires)
            u_drop, u_corrupt, u_dup, u_reorder = r.random(), r.random(), r.random(), r.random()
            pos, bit = r.randrange(len(piece)), r.randrange(8)
            if u_drop < sp.drop:
                st.dropped += 1
                continue
            if u_corrupt < sp.corrupt:
                st.corrupted += 1
                b = bytearray(piece)
                b[pos] ^= 1 << bit
                piece = bytes(b)
            if u_dup < sp.duplicate:
                st.duplicated += 1
                piece = piece + piece
            if d.held is not None:  # the held frame goes out behind this one
                self._queue(d, piece + d.held, now)
                d.held = None
            elif u_reorder < sp.reorder:
                st.reordered += 1
                d.held, d.held_since = piece, now
            else:
                self._queue(d, piece, now)
        self._flush_held(d, now)

    def _flush_held(self, d: _Direction, now: float) -> None:
        if d.held is not None and now - d.held_since >= REORDER_HOLD_S - 1e-12:
            self._queue(d, d.held, now)
            d.held = None

    def _queue(self, d: _Direction, piece: bytes, now: float) -> None:
        due = now + self._delay_s
        if d.queue and d.queue[-1][0] > due:
            due = d.queue[-1][0]
        if self._delay_s > 0:
            d.stats.delayed += 1
        d.queue.append((due, piece))

    def _pop_due(self, d: _Direction, now: float) -> bytes:
        """The pieces due by ``now``, less those falling in the outage."""
        self._flush_held(d, now)
        out = bytearray()
        way = "out" if d is self._out else "in"
        while d.queue and d.queue[0][0] <= now + 1e-12:
            due, piece = d.queue.popleft()
            if self.disconnected(due, way) or self.disconnected(now, way):
                n = FrameSplitter().feed(piece)
                d.stats.outage_frames += sum(1 for f, _ in n if f)
                d.stats.outage_bytes += len(piece)
                continue
            out += piece
        return bytes(out)

    def _release_out(self, now: float) -> None:
        data = self._pop_due(self._out, now)
        if data:
            self.inner.write(data)


def apply_faults(link: Link, spec: FaultSpec) -> Link:
    """``link`` with ``spec`` on it: the plant faults set on the sim board's plant, and the
    link wrapped in a :class:`FaultyLink` when the spec touches the bytes.

    Raises
    ------
    FaultSpecError
        Plant faults on a link that is not the ``sim`` link.
    """
    pf = spec.pressure_faults
    if pf is not None:
        if not isinstance(link, SimLink):
            raise FaultSpecError(
                f"faults: blockage_at_s, overpressure_at_s and signal_loss_at_s act on the sim "
                f"board's plant: they need --port sim, not a {type(link).__name__}")
        link.board.plant.pressure_faults = pf
    if spec.link_faults:
        return FaultyLink(link, spec)
    return link

