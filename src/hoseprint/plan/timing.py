"""Time parametrisation of a toolpath and the drive-limit checks.

The nozzle moves at the requested speed along printing moves, measured along the *tip path*
(the arc length of the model's forward kinematics of the planned shapes, not a distance in
shape space), with trapezoidal ramps of a stated acceleration where it starts and stops. The
drive's channels (the tendon lengths; any other actuator given as a channel) must stay within
their speed and acceleration limits; where the requested speed would break one, that stretch
is slowed (and reported as a :class:`SlowDown`), or the plan is refused with a
:class:`LimitError` naming the limit, the value and the set-point.

How (``docs/planning.md``, "Timing and drive limits")
-----------------------------------------------------
Waypoints ``i = 0..N-1`` with arc length ``s_i``; between waypoints every channel is linear in
``s`` (tendon lengths are linear in the bending vectors, which are interpolated linearly), with
slope ``c'_j``. Then on segment ``j``:

- channel speed ``|c'_j| v`` must stay below ``margin * max_speed``: a speed cap per segment;
- channel acceleration ``|c'_j| a + |c''| v^2``: the ramp acceleration of a segment is at most
  ``margin * max_accel / (2 |c'_j|)`` (half the budget), and the kink ``c''`` at a waypoint
  caps the speed through it at ``sqrt(margin * max_accel / |c''|)``;
- the nozzle's own path acceleration (``accel_mps2``) bounds the ramps and, through the
  discrete curvature of the tip path, the speed through bends.

Speeds at the waypoints come from one forward and one backward pass (``v_{i+1}^2 <= v_i^2 +
2 a_j ds_j``), each a cumulative minimum (no Python loop). Inside each segment the speed rises
to a peak and falls (trapezoid), so every segment has an exact time and the set-points follow
by evaluating that profile at ``t = k / rate_hz``. The sampled channels are then re-checked by
finite differences (``|dc| rate`` and ``|d^2 c| rate^2``, at rest before the first and after
the last set-point); any violation tightens the caps around it and the plan is redone, until
none is left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hoseprint.plan.paths import turning_angles

__all__ = [
    "ON_LIMIT",
    "ChannelLimits",
    "LimitCheck",
    "LimitError",
    "SlowDown",
    "Timing",
    "TimingOptions",
    "channel_rates",
    "check_limits",
    "interpolate_channels",
    "plan_timing",
]

F64 = NDArray[np.float64]

#: What to do where the requested speed would break a drive limit.
ON_LIMIT: tuple[str, ...] = ("slow", "refuse")

_EPS_DS = 1e-9  # floor of a segment's tip-path length, m
_MIN_ACCEL = 1e-9  # floor of a segment's ramp acceleration, m/s^2

# reasons a speed is capped
_REQ, _SPEED, _ACCEL, _CURV, _VSPEED, _VACCEL = range(6)
_REASON_NAMES = {
    _SPEED: "speed",
    _ACCEL: "acceleration",
    _CURV: "path curvature",
    _VSPEED: "speed",
    _VACCEL: "acceleration",
}


class LimitError(ValueError):
    """A plan that would break a drive limit (or could not be brought within it).

    Attributes
    ----------
    limit
        E.g. ``"tendon speed"``.
    channel
        The channel, e.g. ``"l_4_m"``.
    value, allowed
        The value the plan would need and the limit, in SI units (m/s or m/s^2).
    setpoint
        0-based index of the first set-point concerned, or -1 when not known.
    t_s
        Its time, s.
    """

    def __init__(
        self,
        message: str,
        *,
        limit: str,
        channel: str,
        value: float,
        allowed: float,
        setpoint: int,
        t_s: float,
    ) -> None:
        super().__init__(message)
        self.limit = limit
        self.channel = channel
        self.value = value
        self.allowed = allowed
        self.setpoint = setpoint
        self.t_s = t_s


@dataclass(frozen=True)
class ChannelLimits:
    """Speed and acceleration limits of the channels a program commands.

    Parameters
    ----------
    names
        Column name of each channel, e.g. ``("l_1_m", ...)``.
    max_speed
        ``(C,)`` largest speed, channel units per s (``inf``: unlimited).
    max_accel
        ``(C,)`` largest acceleration, channel units per s^2.
    kind
        What the channels are, for messages (``"tendon"``).
    source
        Where the limits come from, for messages.
    """

    names: tuple[str, ...]
    max_speed: F64
    max_accel: F64
    kind: str = "tendon"
    source: str = "robot.drive"

    def __post_init__(self) -> None:
        c = len(self.names)
        for name in ("max_speed", "max_accel"):
            arr = np.broadcast_to(np.asarray(getattr(self, name), dtype=np.float64), (c,)).copy()
            if np.isnan(arr).any() or (arr <= 0).any():
                raise ValueError(f"ChannelLimits: {name} must be > 0 (inf allowed), got {arr}")
            object.__setattr__(self, name, arr)

    @classmethod
    def tendons(cls, robot: Any) -> ChannelLimits:
        """The tendon limits of ``robot.drive`` (the same for every tendon).

        Speed: ``motor_speed_rpm / 60 / gear_ratio * 2 pi * capstan_radius_m``
        (``Drive.max_tendon_speed_mps``); acceleration: ``max_accel_mps2``.
        """
        n = robot.n_tendons
        return cls(
            names=tuple(f"l_{i + 1}_m" for i in range(n)),
            max_speed=np.full(n, robot.drive.max_tendon_speed_mps),
            max_accel=np.full(n, robot.drive.max_accel_mps2),
            kind="tendon",
            source="robot.drive (max_tendon_speed_mps, max_accel_mps2)",
        )


@dataclass(frozen=True)
class TimingOptions:
    """Options of :func:`plan_timing`.

    Parameters
    ----------
    rate_hz
        Set-point rate, Hz (> 0); the paper's rig ran its loops on an Arduino: 50 Hz default.
    accel_mps2
        Nozzle acceleration of the ramps (and the bound on its acceleration through bends),
        m/s^2 (> 0). Default 0.25 m/s^2 (a choice: about 0.2 s and 5 mm to reach 0.05 m/s).
    on_limit
        ``"slow"``: slow down stretches that would break a drive limit and report them;
        ``"refuse"``: raise :class:`LimitError` instead.
    margin
        Share of each drive limit the planner aims at (0 < margin <= 1), default 0.95; the
        sampled program is checked against the full limit.
    max_iterations
        Largest number of check-and-tighten rounds before giving up.
    """

    rate_hz: float = 50.0
    accel_mps2: float = 0.25
    on_limit: str = "slow"
    margin: float = 0.95
    max_iterations: int = 60

    def __post_init__(self) -> None:
        for name in ("rate_hz", "accel_mps2"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                math.isfinite(v) and v > 0
            ):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if self.on_limit not in ON_LIMIT:
            raise ValueError(
                f"on_limit must be one of {', '.join(repr(x) for x in ON_LIMIT)}, "
                f"got {self.on_limit!r}"
            )
        if (
            isinstance(self.margin, bool)
            or not isinstance(self.margin, (int, float))
            or not (0.0 < self.margin <= 1.0)
        ):
            raise ValueError(f"margin must be a number in (0, 1], got {self.margin!r}")
        if isinstance(self.max_iterations, bool) or not (
            isinstance(self.max_iterations, int) and self.max_iterations >= 1
        ):
            raise ValueError(f"max_iterations must be an integer >= 1, got {self.max_iterations!r}")


@dataclass(frozen=True)
class SlowDown:
    """A stretch planned slower than requested because of a limit.

    Attributes
    ----------
    limit
        ``"tendon speed"``, ``"tendon acceleration"`` (drive limits) or ``"path curvature"``
        (the nozzle acceleration through a bend).
    channel
        The channel whose limit binds (``"l_4_m"``), or ``"nozzle"``.
    first_setpoint, last_setpoint
        0-based set-point range of the stretch.
    start_s, end_s
        Its times, s.
    layer
        Layer of its first set-point.
    requested_mps
        Requested nozzle speed, m/s.
    planned_mps
        Largest speed the limit allows on the stretch (its lowest point), m/s.
    value_at_requested
        The limited quantity at the requested speed (m/s or m/s^2).
    allowed
        The limit (m/s or m/s^2).
    drive_limit
        True for a limit of the drive (refused with ``on_limit = "refuse"``).
    """

    limit: str
    channel: str
    first_setpoint: int
    last_setpoint: int
    start_s: float
    end_s: float
    layer: int
    requested_mps: float
    planned_mps: float
    value_at_requested: float
    allowed: float
    drive_limit: bool

    @property
    def reduction(self) -> float:
        """``1 - planned / requested``: the share of the speed given up."""
        return 1.0 - self.planned_mps / self.requested_mps

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values."""
        return {
            "limit": self.limit,
            "channel": self.channel,
            "first_setpoint": self.first_setpoint,
            "last_setpoint": self.last_setpoint,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "layer": self.layer,
            "requested_mps": self.requested_mps,
            "planned_mps": self.planned_mps,
            "reduction": self.reduction,
            "value_at_requested": self.value_at_requested,
            "allowed": self.allowed,
            "drive_limit": self.drive_limit,
        }


@dataclass(frozen=True)
class LimitCheck:
    """Finite-difference speeds and accelerations of sampled channels against their limits.

    Attributes
    ----------
    max_speed, max_accel
        ``(C,)`` largest ``|dc| rate`` and ``|d^2 c| rate^2`` per channel.
    speed_ratio, accel_ratio
        ``(C,)`` those over the limits (<= 1 is within).
    speed_at, accel_at
        ``(C,)`` set-point index where each maximum occurs (for speed: the later set-point of
        the pair).
    """

    max_speed: F64
    max_accel: F64
    speed_ratio: F64
    accel_ratio: F64
    speed_at: NDArray[np.intp]
    accel_at: NDArray[np.intp]

    @property
    def ok(self) -> bool:
        """True when no channel exceeds a limit (1e-9 relative rounding allowed)."""
        return bool((self.speed_ratio <= 1 + 1e-9).all() and (self.accel_ratio <= 1 + 1e-9).all())


@dataclass(frozen=True)
class Timing:
    """A time parametrisation of a toolpath, sampled at ``rate_hz``.

    Attributes
    ----------
    t_s
        ``(M,)`` set-point times ``k / rate_hz``, s. The last one is at rest at the end.
    segment
        ``(M,)`` waypoint segment each set-point lies on (``0..N-2``).
    fraction
        ``(M,)`` position along that segment, 0..1 (of its tip-path length).
    speed_mps
        ``(M,)`` planned nozzle speed, m/s.
    distance_m
        ``(M,)`` tip-path arc length from the start, m.
    point_speed_mps
        ``(N,)`` planned speed at the waypoints, m/s.
    segment_time_s
        ``(N - 1,)`` time spent on each segment, s.
    slowdowns
        Stretches slowed below the request by a limit.
    iterations
        Check-and-tighten rounds used (1: the first plan was within every limit).
    check
        The finite-difference check of the sampled channels.
    rate_hz
        Set-point rate, Hz.
    """

    t_s: F64
    segment: NDArray[np.intp]
    fraction: F64
    speed_mps: F64
    distance_m: F64
    point_speed_mps: F64
    segment_time_s: F64
    slowdowns: tuple[SlowDown, ...]
    iterations: int
    check: LimitCheck
    rate_hz: float
    notes: tuple[str, ...] = field(default=())

    @property
    def duration_s(self) -> float:
        """Time of the last set-point, s."""
        return float(self.t_s[-1])

    @property
    def n_setpoints(self) -> int:
        """Number of set-points ``M``."""
        return int(self.t_s.shape[0])


def interpolate_channels(values: ArrayLike, segment: ArrayLike, fraction: ArrayLike) -> F64:
    """Values ``(N, ...)`` at waypoints, linearly interpolated at ``(segment, fraction)``."""
    v = np.asarray(values, dtype=np.float64)
    seg = np.asarray(segment)
    f = np.asarray(fraction, dtype=np.float64).reshape(seg.shape + (1,) * (v.ndim - 1))
    return v[seg] + f * (v[seg + 1] - v[seg])


def channel_rates(values: ArrayLike, rate_hz: float) -> tuple[F64, F64]:
    """Finite-difference speed ``(M - 1, C)`` and acceleration ``(M, C)`` of sampled channels.

    The channels are at rest before the first and after the last set-point (the drive holds
    them), so the accelerations at both ends include starting and stopping.
    """
    v = np.asarray(values, dtype=np.float64)
    speed = np.abs(np.diff(v, axis=0)) * rate_hz
    padded = np.concatenate([v[:1], v, v[-1:]], axis=0)
    accel = np.abs(padded[2:] - 2.0 * padded[1:-1] + padded[:-2]) * rate_hz * rate_hz
    return speed, accel


def check_limits(values: ArrayLike, rate_hz: float, limits: ChannelLimits) -> LimitCheck:
    """Check sampled channels ``(M, C)`` against ``limits`` by finite differences."""
    speed, accel = channel_rates(values, rate_hz)
    c = len(limits.names)
    if speed.shape[0]:
        max_speed = speed.max(axis=0)
        speed_at = speed.argmax(axis=0) + 1
    else:
        max_speed, speed_at = np.zeros(c), np.zeros(c, dtype=np.intp)
    return LimitCheck(
        max_speed=max_speed,
        max_accel=accel.max(axis=0),
        speed_ratio=max_speed / limits.max_speed,
        accel_ratio=accel.max(axis=0) / limits.max_accel,
        speed_at=speed_at.astype(np.intp),
        accel_at=accel.argmax(axis=0).astype(np.intp),
    )


def _passes(vlim2: F64, a: F64, ds: F64) -> F64:
    """Forward and backward acceleration passes (cumulative minima); ``v^2`` at waypoints."""
    step = 2.0 * a * ds
    acc = np.concatenate([[0.0], np.cumsum(step)])  # A_i = sum_{j<i} 2 a_j ds_j
    fwd = np.minimum.accumulate(vlim2 - acc) + acc
    v2 = np.minimum(vlim2, fwd)
    suf = np.concatenate([np.cumsum(step[::-1])[::-1], [0.0]])  # B_i = sum_{j>=i} 2 a_j ds_j
    bwd = np.minimum.accumulate((v2 - suf)[::-1])[::-1] + suf
    return np.maximum(np.minimum(v2, bwd), 0.0)


@dataclass
class _Profile:
    v0: F64
    v1: F64
    vp: F64
    a: F64
    t1: F64
    t2: F64
    t3: F64
    d1: F64
    d2: F64
    start: F64  # (S + 1,) cumulative segment start times


def _profile(ds: F64, v: F64, cap: F64, a: F64) -> _Profile:
    v0, v1 = v[:-1], v[1:]
    vp = np.minimum(cap, np.sqrt(a * ds + 0.5 * (v0 * v0 + v1 * v1)))
    vp = np.maximum(vp, np.maximum(v0, v1))
    t1 = (vp - v0) / a
    t3 = (vp - v1) / a
    d1 = (vp * vp - v0 * v0) / (2.0 * a)
    d3 = (vp * vp - v1 * v1) / (2.0 * a)
    d2 = np.maximum(ds - d1 - d3, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t2 = np.where(vp > 0, d2 / vp, 0.0)
    start = np.concatenate([[0.0], np.cumsum(t1 + t2 + t3)])
    return _Profile(v0, v1, vp, a, t1, t2, t3, d1, d2, start)


def _sample(pr: _Profile, ds: F64, rate_hz: float) -> tuple[F64, NDArray[np.intp], F64, F64]:
    total = float(pr.start[-1])
    m = math.ceil(total * rate_hz - 1e-9) + 1
    t = np.arange(m) / rate_hz
    s_count = ds.size
    seg = np.clip(np.searchsorted(pr.start, t, side="right") - 1, 0, s_count - 1)
    seg_t = pr.t1 + pr.t2 + pr.t3
    tau = np.clip(t - pr.start[seg], 0.0, seg_t[seg])
    v0, vp, a = pr.v0[seg], pr.vp[seg], pr.a[seg]
    t1, t2 = pr.t1[seg], pr.t2[seg]
    in1 = tau < t1
    in2 = ~in1 & (tau < t1 + t2)
    tau3 = tau - t1 - t2
    d = np.where(
        in1,
        v0 * tau + 0.5 * a * tau * tau,
        np.where(in2, pr.d1[seg] + vp * (tau - t1),
                 pr.d1[seg] + pr.d2[seg] + vp * tau3 - 0.5 * a * tau3 * tau3),
    )
    speed = np.where(in1, v0 + a * tau, np.where(in2, vp, vp - a * tau3))
    frac = np.clip(d / ds[seg], 0.0, 1.0)
    return t, seg, frac, np.maximum(speed, 0.0)


def _windows(idx: NDArray[np.intp], seg: NDArray[np.intp], lo_off: int, hi_off: int) -> tuple:
    """Segment ranges touched by samples ``idx + lo_off .. idx + hi_off``."""
    m = seg.size
    lo = seg[np.clip(idx + lo_off, 0, m - 1)]
    hi = seg[np.clip(idx + hi_off, 0, m - 1)]
    n = hi - lo + 1
    rep = np.repeat(np.arange(idx.size), n)
    start = np.cumsum(n) - n
    segs = lo[rep] + (np.arange(n.sum()) - start[rep])
    return rep, segs


def plan_timing(
    positions_w: ArrayLike,
    channels: ArrayLike,
    requested_mps: ArrayLike,
    stop: ArrayLike,
    limits: ChannelLimits,
    options: TimingOptions | None = None,
    *,
    layer: ArrayLike | None = None,
) -> Timing:
    """Time a toolpath at constant nozzle speed within the drive's limits.

    Parameters
    ----------
    positions_w
        ``(N, 3)`` nozzle positions of the waypoints in W, m, from the model's forward
        kinematics of the planned shapes: their arc length parametrises the motion.
    channels
        ``(N, C)`` commanded channel values at the waypoints (tendon lengths, m), linear in
        arc length between waypoints.
    requested_mps
        ``(N - 1,)`` requested nozzle speed on each segment, m/s.
    stop
        ``(N,)`` bool: waypoints where the nozzle comes to rest (the first and last always do).
    limits
        Channel speed and acceleration limits.
    options
        Rate, ramp acceleration, what to do at a limit.
    layer
        ``(N - 1,)`` layer of each segment, for the slow-down report.

    Returns
    -------
    Timing

    Raises
    ------
    LimitError
        With ``on_limit = "refuse"``, where the requested speed breaks a drive limit; in any
        mode, when the plan cannot be brought within the limits.
    """
    opt = TimingOptions() if options is None else options
    p = np.asarray(positions_w, dtype=np.float64)
    c = np.asarray(channels, dtype=np.float64)
    req = np.asarray(requested_mps, dtype=np.float64)
    stp = np.asarray(stop, dtype=bool).copy()
    n = p.shape[0]
    if n < 2 or p.shape != (n, 3) or c.shape[0] != n or req.shape != (n - 1,):
        raise ValueError(
            f"plan_timing: positions (N, 3), channels (N, C), requested_mps (N - 1,) with "
            f"N >= 2 are required, got {p.shape}, {c.shape}, {req.shape}"
        )
    if stp.shape != (n,):
        raise ValueError(f"plan_timing: stop must have shape ({n},), got {stp.shape}")
    if not (np.isfinite(p).all() and np.isfinite(c).all()):
        raise ValueError("plan_timing: positions and channels must be finite")
    if not (np.isfinite(req).all() and (req > 0).all()):
        raise ValueError("plan_timing: requested_mps must be finite and > 0")
    lay = np.zeros(n - 1, dtype=np.int64) if layer is None else np.asarray(layer)
    stp[[0, -1]] = True
    vmax, amax = limits.max_speed, limits.max_accel
    m = opt.margin
    a_noz = float(opt.accel_mps2)

    ds = np.maximum(np.linalg.norm(np.diff(p, axis=0), axis=1), _EPS_DS)
    slope = np.diff(c, axis=0) / ds[:, None]  # (S, C)
    aslope = np.abs(slope)
    with np.errstate(divide="ignore"):
        ratio = (m * vmax) / aslope  # inf where a channel does not move
        ramp = (0.5 * m * amax) / aslope
    cap_t = ratio.min(axis=1)
    chan_t = ratio.argmin(axis=1)
    a_seg = np.maximum(np.minimum(a_noz, ramp.min(axis=1)), _MIN_ACCEL)

    cap = req.copy()
    reason = np.full(n - 1, _REQ)
    chan = np.zeros(n - 1, dtype=np.intp)
    lower = cap_t < cap
    cap[lower], reason[lower], chan[lower] = cap_t[lower], _SPEED, chan_t[lower]

    pcap = np.full(n, np.inf)
    preason = np.full(n, _REQ)
    pchan = np.zeros(n, dtype=np.intp)
    kink = np.zeros((max(n - 2, 0), c.shape[1]))
    kappa = np.zeros(max(n - 2, 0))
    if n > 2:
        h = 0.5 * (ds[:-1] + ds[1:])
        kink = np.abs(np.diff(slope, axis=0)) / h[:, None]  # |c''| at interior waypoints
        with np.errstate(divide="ignore"):
            pc = np.sqrt((m * amax) / kink)
        kappa = turning_angles(p) / h
        with np.errstate(divide="ignore"):
            pk = np.sqrt(a_noz / kappa)
        pa = pc.min(axis=1)
        use_k = pk < pa
        pcap[1:-1] = np.where(use_k, pk, pa)
        preason[1:-1] = np.where(use_k, _CURV, _ACCEL)
        pchan[1:-1] = pc.argmin(axis=1)

    ds_true = np.linalg.norm(np.diff(p, axis=0), axis=1)
    for iteration in range(1, opt.max_iterations + 1):
        vlim = pcap.copy()
        vlim[stp] = 0.0
        vlim[:-1] = np.minimum(vlim[:-1], cap)
        vlim[1:] = np.minimum(vlim[1:], cap)
        v = np.sqrt(_passes(vlim * vlim, a_seg, ds))
        prof = _profile(ds, v, cap, a_seg)
        t, seg, frac, speed = _sample(prof, ds, opt.rate_hz)
        values = interpolate_channels(c, seg, frac)
        sp, ac = channel_rates(values, opt.rate_hz)
        bad_s = (sp > vmax * (1 + 1e-9)).any(axis=1)
        bad_a = (ac > amax * (1 + 1e-9)).any(axis=1)
        if not (bad_s.any() or bad_a.any()):
            break
        if iteration == opt.max_iterations:
            if bad_s.any():
                k = int(np.flatnonzero(bad_s)[0])
                ch = int(np.argmax(sp[k] / vmax))
                what, value, allowed, k = "speed", float(sp[k, ch]), float(vmax[ch]), k + 1
            else:
                k = int(np.flatnonzero(bad_a)[0])
                ch = int(np.argmax(ac[k] / amax))
                what, value, allowed = "acceleration", float(ac[k, ch]), float(amax[ch])
            raise LimitError(
                f"could not bring the plan within the {limits.kind} limits of {limits.source} "
                f"after {opt.max_iterations} rounds: {limits.kind} {what} {value:.6g} on "
                f"{limits.names[ch]} at set-point {k} (t = {t[k]:.3f} s) exceeds {allowed:.6g}",
                limit=f"{limits.kind} {what}",
                channel=limits.names[ch],
                value=value,
                allowed=allowed,
                setpoint=k,
                t_s=float(t[k]),
            )
        # speed violations: between samples k and k+1
        ks = np.flatnonzero(bad_s)
        if ks.size:
            r = (sp[ks] / vmax).max(axis=1)
            ch = (sp[ks] / vmax).argmax(axis=1)
            rep, segs = _windows(ks, seg, 0, 1)
            local = np.maximum(speed[ks], speed[np.minimum(ks + 1, speed.size - 1)])
            new = 0.97 * local / r
            tight = new[rep] < cap[segs]
            np.minimum.at(cap, segs, new[rep])
            reason[segs[tight]] = _VSPEED
            chan[segs[tight]] = ch[rep[tight]]
        ka = np.flatnonzero(bad_a)
        if ka.size:
            r = (ac[ka] / amax).max(axis=1)
            ch = (ac[ka] / amax).argmax(axis=1)
            # share of the acceleration due to the ramp: |c'| |s''| at that sample
            dist = np.concatenate([[0.0], np.cumsum(ds)])[seg] + frac * ds[seg]
            padded = np.concatenate([dist[:1], dist, dist[-1:]])
            s_acc = np.abs(padded[2:] - 2 * padded[1:-1] + padded[:-2]) * opt.rate_hz**2
            ramp_part = aslope[seg[ka], ch] * s_acc[ka]
            ramp_driven = ramp_part > 0.5 * ac[ka, ch]
            rep, segs = _windows(ka, seg, -1, 1)
            fac = 0.97 / r
            a_new = a_seg[segs] * np.where(ramp_driven[rep], fac[rep], 1.0)
            np.minimum.at(a_seg, segs, np.maximum(a_new, _MIN_ACCEL))
            lo = np.maximum(ka - 1, 0)
            hi = np.minimum(ka + 1, speed.size - 1)
            local = np.maximum(np.maximum(speed[lo], speed[ka]), speed[hi])
            new = np.where(ramp_driven, np.inf, np.sqrt(fac) * local)
            tight = new[rep] < cap[segs]
            np.minimum.at(cap, segs, new[rep])
            reason[segs[tight]] = _VACCEL
            chan[segs[tight]] = ch[rep[tight]]
    check = check_limits(values, opt.rate_hz, limits)

    slowdowns = _slowdowns(
        req, cap, reason, chan, pcap, preason, pchan, stp, aslope, kink, kappa, seg, t,
        lay, limits, a_noz,
    )
    if opt.on_limit == "refuse":
        for sd in slowdowns:
            if sd.drive_limit:
                unit = "m/s" if sd.limit.endswith("speed") else "m/s^2"
                raise LimitError(
                    f"the requested nozzle speed {sd.requested_mps:.4g} m/s needs "
                    f"{sd.limit} {sd.value_at_requested:.4g} {unit} on {sd.channel} at "
                    f"set-point {sd.first_setpoint} (t = {sd.start_s:.3f} s, layer "
                    f"{sd.layer}), above the limit {sd.allowed:.4g} {unit} of {limits.source}; "
                    f"lower speed_mps (it would be slowed to {sd.planned_mps:.4g} m/s) or set "
                    f"[process] on_limit = \"slow\"",
                    limit=sd.limit,
                    channel=sd.channel,
                    value=sd.value_at_requested,
                    allowed=sd.allowed,
                    setpoint=sd.first_setpoint,
                    t_s=sd.start_s,
                )
    dist = np.concatenate([[0.0], np.cumsum(ds_true)])
    distance = dist[seg] + frac * ds_true[seg]
    return Timing(
        t_s=t,
        segment=seg,
        fraction=frac,
        speed_mps=speed,
        distance_m=distance,
        point_speed_mps=v,
        segment_time_s=np.diff(prof.start),
        slowdowns=tuple(slowdowns),
        iterations=iteration,
        check=check,
        rate_hz=float(opt.rate_hz),
    )


def _slowdowns(
    req: F64,
    cap: F64,
    reason: NDArray[np.int64],
    chan: NDArray[np.intp],
    pcap: F64,
    preason: NDArray[np.int64],
    pchan: NDArray[np.intp],
    stop: NDArray[np.bool_],
    aslope: F64,
    kink: F64,
    kappa: F64,
    seg: NDArray[np.intp],
    t: F64,
    layer: NDArray[np.int64],
    limits: ChannelLimits,
    a_noz: float,
) -> list[SlowDown]:
    """Group segments whose effective cap is below the request into reported stretches."""
    pc = np.where(stop, np.inf, pcap)
    cand = np.stack([cap, pc[:-1], pc[1:]])  # (3, S)
    which = cand.argmin(axis=0)
    eff = cand[which, np.arange(cap.size)]
    src_reason = np.where(which == 0, reason, np.where(which == 1, preason[:-1], preason[1:]))
    src_chan = np.where(which == 0, chan, np.where(which == 1, pchan[:-1], pchan[1:]))
    src_point = np.where(which == 1, np.arange(cap.size), np.arange(cap.size) + 1)
    limited = eff < req * (1.0 - 1e-6)
    if not limited.any():
        return []
    idx = np.flatnonzero(limited)
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [idx.size - 1]])
    first_sample = np.searchsorted(seg, idx[starts], side="left")
    last_sample = np.searchsorted(seg, idx[ends], side="right") - 1
    out = []
    names = limits.names
    for a, b, fs, ls in zip(starts, ends, first_sample, last_sample, strict=True):
        segs = idx[a : b + 1]
        j = segs[np.argmin(eff[segs])]
        why = int(src_reason[j])
        ch = int(src_chan[j])
        r = float(req[j])
        fs = int(min(fs, t.size - 1))
        ls = int(max(min(ls, t.size - 1), fs))
        if why == _CURV:
            point = int(src_point[j])
            value = r * r * float(kappa[point - 1])
            allowed, limit, channel, drive = a_noz, "path curvature", "nozzle", False
        else:
            kind = "speed" if why in (_SPEED, _VSPEED) else "acceleration"
            limit = f"{limits.kind} {kind}"
            channel = names[ch]
            allowed = float(limits.max_speed[ch] if kind == "speed" else limits.max_accel[ch])
            if why == _SPEED:
                value = r * float(aslope[j, ch])
            elif why == _ACCEL:
                point = int(src_point[j])
                value = r * r * float(kink[point - 1, ch])
            elif why == _VSPEED:
                value = allowed * r / float(eff[j])
            else:
                value = allowed * (r / float(eff[j])) ** 2
            drive = True
        out.append(
            SlowDown(
                limit=limit,
                channel=channel,
                first_setpoint=fs,
                last_setpoint=ls,
                start_s=float(t[fs]),
                end_s=float(t[ls]),
                layer=int(layer[segs[0]]),
                requested_mps=r,
                planned_mps=float(eff[j]),
                value_at_requested=float(value),
                allowed=allowed,
                drive_limit=drive,
            )
        )
    return out
