"""The board's following error, predicted and commanded away (``docs/dynamics.md``, "The
drive's following error").

Each tendon's drive is a PID position loop on encoder counts driving a DC gearmotor
(``firmware/core/pid.c``; the robot file's ``[drive]`` table). To move its tendon along ``x(t)``
(counts) under the tension ``T(t)`` the motor needs the duty (‰)

    ``u = 1000 · (−s T r / (G τ_stall) + ẋ / ω_nl)``

— the load duty that holds the tension (stall torque ``τ_stall`` through the gearbox ``G`` onto
the capstan of radius ``r``; ``s`` the encoder direction: a tension pays the tendon out) plus
the back-EMF duty of the speed (``ω_nl`` the capstan's no-load speed, counts/s; the motor's
torque–speed line). The loop supplies it as ``kd ė + kp e + ki ∫e = u`` with the error
``e = target − position`` (counts), so a tendon that follows ``x`` exactly lags its target by

    ``e = u s / (kd s² + kp s + ki)``   (Laplace), i.e. ``HP_{kp/ki}(u) / kp`` with ``kd = 0``:

the load and the speed filtered by a high-pass of time constant ``kp/ki`` (1 s on the
prototype). Commanding ``x + e`` instead of ``x`` makes the tendon follow ``x``: under
linearity this is exact even where the load depends on the tendon's own position (a taut
cable), because the loop then meets the load of the planned position, the one ``e`` was
computed from. :class:`FollowingCompensation` does it set-point by set-point, causally (its
state carries over from one chunk of set-points to the next), from the twin plan's tensions
at each set-point.

What it assumes: the robot file's gains are the board's (they configure it), and its motor
constants (stall torque, no-load speed, gear ratio, capstan radius) are the motor's. On a rig
the compensation is only as good as those; the motor's mechanical time constant (not in the
robot file; 20 ms assumed by the sim) and friction are left out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hoseprint._types import F64
from hoseprint.robot import Robot

__all__ = ["FOLLOWING", "FollowingCompensation", "FollowingLoop"]

#: ``[dynamics] following`` values: the set-points carry the loop's predicted following error
#: (``"compensated"``) or not (``"none"``).
FOLLOWING = ("compensated", "none")


@dataclass(frozen=True)
class FollowingLoop:
    """The board's position loop and motor as the robot file gives them, in the loop's units.

    Attributes
    ----------
    kp, ki, kd
        The gains, ‰/count, ‰/(count·s), ‰·s/count.
    load_permille_per_n
        The duty that holds 1 N of tendon tension still, ‰/N: ``1000 r / (G τ_stall)``.
    no_load_cps
        The capstan's no-load speed at full duty, counts/s.
    direction
        The encoder direction (+1: a tension pays the tendon out toward more counts).
    metres_per_count
        Tendon length of one count, m.
    """

    kp: float
    ki: float
    kd: float
    load_permille_per_n: float
    no_load_cps: float
    direction: int
    metres_per_count: float

    @classmethod
    def from_robot(cls, robot: Robot) -> FollowingLoop:
        """The loop of ``robot``'s ``[drive]`` table."""
        d = robot.drive
        return cls(kp=d.kp_permille_per_count, ki=d.ki_permille_per_count_s,
                   kd=d.kd_permille_s_per_count,
                   load_permille_per_n=1000.0 * d.capstan_radius_m / (
                       d.gear_ratio * d.motor_stall_torque_Nm),
                   no_load_cps=d.max_tendon_speed_mps / d.metres_per_count,
                   direction=int(d.encoder_direction), metres_per_count=d.metres_per_count)

    def counts(self, lengths_m: F64) -> F64:
        """Tendon lengths as (float) counts from length 0, in the encoder's sense."""
        return np.asarray(lengths_m, dtype=np.float64) / (self.direction * self.metres_per_count)

    def duty_permille(self, tensions_n: F64, speed_cps: F64) -> F64:
        """The duty that moves a tendon at ``speed_cps`` (counts/s) under ``tensions_n`` (N),
        ‰: the load duty plus the back-EMF duty."""
        return (-self.direction * self.load_permille_per_n * np.asarray(tensions_n)
                + 1000.0 * np.asarray(speed_cps) / self.no_load_cps)


class FollowingCompensation:
    """Set-points shifted by the board's predicted following error, chunk after chunk.

    The error obeys ``kd ė + kp e + ki q = u``, ``q̇ = e`` (``q`` the loop's integral of the
    error), stepped at the set-points by backward Euler (the board interpolates linearly
    between set-points: the speed over a segment is its difference over its time). The first
    set-point starts settled (``e = 0``, the integral holding its load: the run's approach ends
    with a hold).

    **Within the drive's limits.** The shift adds its own speed and acceleration to the
    commanded lengths, most where the planned motion is already timed at the tendons'
    acceleration limit and the tension bends (a tendon going taut). With ``limits``, each
    commanded length is kept within the speed and acceleration the planner's final check
    allows (the first and second differences at the set-point rate, from the commands
    before): where the shifted length is not, the command goes as far toward it as the limits
    allow and the rest of the shift follows at the next set-points. The planned motion is
    never changed; the summary counts the set-points where the shift was held back and by
    how much (:meth:`to_dict`).

    Parameters
    ----------
    loop
        The board's loop and motor (:meth:`FollowingLoop.from_robot`).
    limits
        ``(max_speed_mps, max_accel_mps2, rate_hz)``: per tendon, the largest speed, m/s, and
        acceleration, m/s², of the commanded lengths, and the set-point rate, Hz; None: the
        shift is not held to them (the final check still is).

    Raises
    ------
    ValueError
        A loop without gains (``kp = ki = kd = 0``): it holds nothing, there is no error to
        predict.
    """

    #: the share of a limit the commands use (the final check allows the limit itself; this
    #: keeps the projection's rounding inside it)
    LIMIT_SHARE = 1.0 - 1e-6

    def __init__(self, loop: FollowingLoop,
                 limits: tuple[F64, F64, float] | None = None) -> None:
        if loop.kp == 0 and loop.ki == 0 and loop.kd == 0:
            raise ValueError("the board's loop has no gains ([drive] kp_permille_per_count, "
                             "ki_permille_per_count_s, kd_permille_s_per_count all 0): its "
                             "following error cannot be predicted")
        self.loop = loop
        self._limits = None if limits is None else (
            np.asarray(limits[0], dtype=np.float64) * self.LIMIT_SHARE,
            np.asarray(limits[1], dtype=np.float64) * self.LIMIT_SHARE, float(limits[2]))
        self._c: tuple[F64, F64] | None = None  # the last two commanded rows, m
        self.limited_setpoints = 0
        self.max_held_back_m = 0.0
        self._t: float | None = None
        self._x: F64 | None = None  # last set-point, counts
        self._e: F64 | None = None  # its predicted error, counts
        self._q: F64 | None = None  # the loop's integral of the error, count·s
        self.n_setpoints = 0
        self.max_shift_m: F64 | None = None
        self._sum_sq = 0.0
        self.last_shift_m: F64 | None = None
        self.time_s = 0.0  # wall-clock time spent

    def errors(self, t_s: F64, lengths_m: F64, tensions_n: F64) -> F64:
        """The predicted following error at each set-point, counts ``(M, n)`` (target minus
        position of a tendon that follows ``lengths_m`` exactly), continuing from the set-points
        of the calls before.

        Parameters
        ----------
        t_s
            ``(M,)`` set-point times, s, increasing (and after the last call's).
        lengths_m
            ``(M, n)`` the tendon lengths to follow, m.
        tensions_n
            ``(M, n)`` the tendon tensions there, N (slack: 0).
        """
        lp = self.loop
        x = lp.counts(lengths_m)
        tensions = np.asarray(tensions_n, dtype=np.float64)
        out = np.empty_like(x)
        for k in range(x.shape[0]):
            t = float(t_s[k])
            if self._t is None or self._x is None or self._e is None or self._q is None:
                u = lp.duty_permille(tensions[k], np.zeros(x.shape[1]))
                if lp.ki > 0:  # settled: the integral holds the load, no error
                    self._e, self._q = np.zeros(x.shape[1]), u / lp.ki
                else:  # a P(D) loop holds a load with an error
                    self._e, self._q = u / lp.kp, np.zeros(x.shape[1])
            else:
                h = t - self._t
                u = lp.duty_permille(tensions[k], (x[k] - self._x) / h)
                # kd (e - e0)/h + kp e + ki (q0 + h e) = u
                e = (u - lp.ki * self._q + lp.kd * self._e / h) / (lp.kd / h + lp.kp + lp.ki * h)
                self._q = self._q + h * e
                self._e = e
            self._t, self._x = t, x[k]
            out[k] = self._e
        return out

    def shift(self, t_s: F64, lengths_m: F64, tensions_n: F64) -> F64:
        """The commanded lengths: ``lengths_m`` plus each set-point's predicted following
        error (:meth:`errors`) as length, m ``(M, n)``."""
        t0 = time.perf_counter()
        e = self.errors(t_s, lengths_m, tensions_n)
        d = e * (self.loop.direction * self.loop.metres_per_count)
        if d.size:
            top = np.abs(d).max(axis=0)
            self.max_shift_m = top if self.max_shift_m is None else np.maximum(
                self.max_shift_m, top)
            self._sum_sq += float(np.sum(d * d))
            self.n_setpoints += d.shape[0]
            self.last_shift_m = d[-1].copy()
        out = np.asarray(lengths_m, dtype=np.float64) + d
        if self._limits is not None:
            out = self._within_limits(out)
        self.time_s += time.perf_counter() - t0
        return out

    def _within_limits(self, wanted: F64) -> F64:
        """``wanted`` ``(M, n)`` commanded lengths, each row moved as far toward it as the
        speed and acceleration limits allow from the two commanded rows before (at rest
        before the first row, as the final check has it)."""
        assert self._limits is not None
        v_max, a_max, rate = self._limits
        dv, da = v_max / rate, a_max / rate / rate  # per set-point: m, m
        out = np.empty_like(wanted)
        c = self._c
        for k in range(wanted.shape[0]):
            if c is None:  # the first row: at rest before it (it carries no shift)
                row = wanted[k].copy()
                c = (row, row)
            else:
                before, last = c
                coast = 2.0 * last - before
                lo = np.maximum(coast - da, last - dv)
                hi = np.minimum(coast + da, last + dv)
                row = np.minimum(np.maximum(wanted[k], lo), hi)
                held = float(np.abs(row - wanted[k]).max())
                if held > 0.0:
                    self.limited_setpoints += 1
                    self.max_held_back_m = max(self.max_held_back_m, held)
                c = (last, row)
            out[k] = row
        self._c = c
        return out

    def to_dict(self) -> dict[str, Any]:
        """``summary.json`` ``dynamics.following``: what was applied, the shifts (m)."""
        lp = self.loop
        n = max(self.n_setpoints, 1)
        width = 1 if self.max_shift_m is None else self.max_shift_m.size
        last = self.last_shift_m
        return {
            "following": "compensated",
            "applied": self.n_setpoints > 0,
            "model": ("each set-point's tendon lengths carry the board's predicted following "
                      "error: the PID (kp, ki, kd of [drive]) supplying the load duty of the "
                      "twin's tension and the back-EMF duty of the speed (motor_stall_torque_Nm, "
                      "motor_speed_rpm, gear_ratio, capstan_radius_m); only as good as those "
                      "constants on a rig"),
            "time_constant_s": lp.kp / lp.ki if lp.ki > 0 else None,  # None: no integral
            "setpoints": self.n_setpoints,
            "max_shift_m": ([0.0] * width if self.max_shift_m is None
                            else [float(v) for v in self.max_shift_m]),
            "rms_shift_m": math.sqrt(self._sum_sq / (n * width)),
            "final_shift_m": None if last is None else [float(v) for v in last],
            "limited_setpoints": self.limited_setpoints,
            "max_held_back_m": self.max_held_back_m,
            "time_s": self.time_s,
        }
