"""The start of a session: faults cleared, the approach from where the hose is, the priming.

After :func:`~hoseprint.runner.recover.settle` has stopped the board and read its truth,
:func:`clear_faults` clears what may be cleared and ends any job (``ABORT`` of a board that
has stopped: the idle board holds); :func:`approach` brings the hose from its encoders to the
session's first row in the index gap below it, with the priming of a new run's empty line
after it (:func:`priming`), and :func:`session_t0_ms` gives the session's gap before the
program so that any approach and priming fit (``docs/runner.md``, "Set-point indices and
times on the wire").
"""

from __future__ import annotations

import math

import numpy as np

from hoseprint.drive.client.board import (
    SPEED_MARGIN,
    fault_names,
    move_profile,
    move_profile_axes,
)
from hoseprint.drive.protocol.messages import Abort, Ack, Clear, Nak, Setpoint, StatusReply
from hoseprint.drive.protocol.wire import Fault, PlatformFlag
from hoseprint.runner.check import INDEX_STRIDE, ProgramInfo
from hoseprint.runner.options import T0_MS, RunError, RunFaultError
from hoseprint.runner.pump import Priming, pump_line
from hoseprint.runner.session import Item, Session

__all__ = ["HOLD_MS", "SETTLE_MS", "Approach", "approach", "clear_faults", "prime_at",
           "priming", "session_t0_ms"]

#: The approach's last set-point, this long before the row it leads to, ms.
HOLD_MS = 20
#: Without priming, the approach ends by holding the hose this long: the approach is the
#: drive's fastest move and sets a heavy hose swinging by centimetres (docs/dynamics.md,
#: "As printed, in motion"); about ten of its first mode's time constants 1/(ζω).
SETTLE_MS = 3000
_T_MAX_MS = 0xFFFFFFFF  # the board's t_ms is 32 bits


def clear_faults(session: Session, r: StatusReply) -> StatusReply:
    """Clear what may be cleared (``WATCHDOG`` always: the host or the link went away; the
    rest with ``clear``), ``ABORT`` (the board has stopped: an empty queue, the index rule
    restarted, the idle board holds) and home an unhomed platform axis; the status the
    approach starts from.

    Raises
    ------
    RunFaultError
        A fault other than ``WATCHDOG`` without ``clear``, or a ``CLEAR`` the board refuses.
    """
    if r.faults:
        names = fault_names(r.faults)
        session.event("fault", f"{', '.join(names)} latched at connect")
        session.report(f"the board has latched {', '.join(names)}")
        if r.faults & ~int(Fault.WATCHDOG) and not session.options.clear:
            session.set_state("faulted")
            raise session.fault_error(r.faults, "before this session")
        a = session.board.request(Clear())
        if isinstance(a, Nak) or session.status().faults:
            session.set_state("faulted")
            left = fault_names(session.status().faults)
            raise RunFaultError(
                f"the board refused CLEAR: {', '.join(left) or ', '.join(names)} persists "
                f"(set-point {session.last_row}; remove the cause, then --resume --clear)",
                left or names, session.last_row)
        session.cleared += [n for n in names if n not in session.cleared]
        session.event("clear", ", ".join(names))
    a = session.board.request(Abort())
    if not isinstance(a, Ack):
        raise RunError(f"the board refused ABORT before the run ({a!r})")
    r = session.status()
    if session.map.platform is not None and not (r.platform_flags or 0) & PlatformFlag.HOMED:
        session.event("home", "the platform axis homes to its limit switch")
        session.board.home_platform()
        r = session.status()
    return r


class Approach:
    """The approach of one session, before its gap is known: ``t_ms`` from 0, the counts,
    the pump's per mille and the platform steps of each of its set-points (the priming's two
    at the end)."""

    def __init__(self, t_ms: np.ndarray, counts: np.ndarray, permille: np.ndarray,
                 plat: np.ndarray | None) -> None:
        self.t_ms, self.counts, self.permille, self.plat = t_ms, counts, permille, plat

    @property
    def span_ms(self) -> int:
        """From its first set-point to the row it leads to, ms."""
        return int(self.t_ms[-1] - self.t_ms[0]) + HOLD_MS

    def items(self, target: Item) -> list[Item]:
        """Its set-points, in the index gap below row ``target``, ending ``HOLD_MS`` before it
        (checked against the drive's limits)."""
        shift = target.t_ms - HOLD_MS - int(self.t_ms[-1])
        if int(self.t_ms[0]) + shift < 0:  # session_t0_ms makes room: a caller's error
            raise RunError(f"the approach and the priming take {self.span_ms / 1000:.1f} s, "
                           f"more than the gap before set-point {target.row}")
        return [Item(board_index=target.board_index - len(self.t_ms) + k,
                     t_ms=int(self.t_ms[k] + shift),
                     counts=tuple(int(c) for c in self.counts[k]),
                     permille=int(self.permille[k]),
                     flags=Setpoint.PUMP_ON if self.permille[k] > 0 else 0,
                     platform_steps=None if self.plat is None else int(self.plat[k]))
                for k in range(len(self.t_ms))]


def approach(session: Session, r: StatusReply, target_counts: tuple[int, ...],
             target_steps: int | None, prime_ms: int = 0, prime_permille: int = 0,
             speed: float = 1.0) -> Approach:
    """Set-points from the encoders to ``target_counts`` (and the platform to
    ``target_steps``): the drive's trapezoid at ``speed`` × 80 % of its limits, pump off;
    with ``prime_ms``, two more at the target's counts that run the pump at
    ``prime_permille`` that long (the line's priming), or, without priming, hold the hose
    :data:`SETTLE_MS` there for its swing to die down. At most ``INDEX_STRIDE - 3`` of them
    (coarser steps, the same profile): they fit in the index gap below a row."""
    dmap = session.map
    n = dmap.n_tendons
    start = np.asarray(r.encoder_counts[:n], dtype=np.float64)
    goal = np.asarray(target_counts, dtype=np.float64)
    m = SPEED_MARGIN * speed
    pm = dmap.platform
    if pm is not None:  # the motorised axis moves with the tendons, each within its limits
        assert r.platform_steps is not None and target_steps is not None
        v = np.append(np.full(n, float(dmap.max_speed_cps)), float(pm.max_speed_sps))
        acc = np.append(np.full(n, float(dmap.max_accel_cps2)), float(pm.max_accel_sps2))
        t_ms, both = move_profile_axes(np.append(start, float(r.platform_steps)),
                                       np.append(goal, float(target_steps)), m * v, m * acc)
        counts, plat = both[:, :n], both[:, n]
    else:
        t_ms, counts = move_profile(start, goal, m * dmap.max_speed_cps,
                                    m * dmap.max_accel_cps2)
        plat = None
    room = INDEX_STRIDE - 3
    if len(t_ms) > room:  # keep within the gap: coarser steps, same profile
        keep = np.unique(np.linspace(0, len(t_ms) - 1, room).round().astype(int))
        t_ms, counts = t_ms[keep], counts[keep]
        plat = None if plat is None else plat[keep]
    permille = np.zeros(len(t_ms), dtype=np.int64)
    # then two set-points at the row's counts: the priming (the pump on), or a settle
    hold_ms, hold_pm = (prime_ms, prime_permille) if prime_ms > 0 else (SETTLE_MS, 0)
    t_ms = np.append(t_ms, [t_ms[-1] + HOLD_MS, t_ms[-1] + HOLD_MS + hold_ms])
    counts = np.vstack([counts, counts[-1:], counts[-1:]])
    permille = np.append(permille, [hold_pm, hold_pm])
    plat = None if plat is None else np.append(plat, [plat[-1], plat[-1]])
    end = np.vstack([counts, goal[None].astype(np.int64)])
    dmap.check_counts(counts, travel=True)
    dmap.check_counts_motion(end, np.append(t_ms, t_ms[-1] + HOLD_MS))
    if pm is not None and plat is not None:
        pm.check_steps_motion(np.append(plat, target_steps),
                              np.append(t_ms, t_ms[-1] + HOLD_MS))
    return Approach(t_ms, counts, permille, plat)


def session_t0_ms(session: Session, next_t_s: float, span_ms: int) -> int:
    """The session's gap before the program (added to every row's ``t_ms``): at least
    :data:`T0_MS`, and long enough that the approach and the priming (``span_ms``) end
    before the session's first row, at program time ``next_t_s``.

    Raises
    ------
    RunError
        The program would then run past the board's 32-bit millisecond clock.
    """
    first = round(next_t_s * 1000.0)
    t0 = max(T0_MS, span_ms + 1000 - first)
    last = round(session.info.t_last_s * 1000.0) + t0
    if last > _T_MAX_MS:
        raise RunError(f"the program runs {session.info.t_last_s:.0f} s and the approach and "
                       f"priming {span_ms / 1000:.0f} s: past the board's 32-bit millisecond "
                       f"clock (49.7 days)")
    return t0


def _full_note(info: ProgramInfo, how: str) -> str:
    """The ``hose`` event of a full hose: how, and the mortar the program was planned for."""
    rho = info.meta.get("fill_density_kg_m3")
    return f"full: {how}" + ("" if rho is None else f" (planned for {float(rho):g} kg/m³)")


def priming(session: Session, next_row: int) -> tuple[int, int]:
    """``(ms, permille)`` of the empty line's priming before a new run's first printing row
    (``(0, 0)``: none), with its event: at the print's flow (the largest of its printing
    rows), for the line's dead time and the volume not yet primed at that flow (a stop, a
    resume or a restart during the priming primes what is left: ``Session.primed_l``, by
    the board's record). The hose is full from then on (the ``hose`` event with the first
    rows)."""
    info = session.info
    primed = session.primed_l()  # the earlier sessions' (this one's priming is its own)
    session.prime = None
    new = session.journal.last_row() < 0 and info.first_printing_row >= 0
    if not session.options.prime and new:
        session.hose_note = _full_note(info, "the line taken as primed (prime off)")
    if not (session.options.prime and new and next_row <= info.first_printing_row):
        return 0, 0
    line = pump_line(session.robot)
    q = info.print_flow_lpm or info.first_printing_flow_lpm
    primed = min(primed, line.volume_l)
    left = line.volume_l - primed
    if left <= 1e-6 * line.volume_l:
        session.event("prime", f"{line.volume_l:.2f} L primed already (by the board's record "
                               f"of the earlier priming): none before set-point {next_row}")
        session.hose_note = _full_note(info, f"primed before set-point {next_row}")
        return 0, 0
    prime_s = line.dead_time_s + left / q * 60.0
    session.priming_s += prime_s
    what = (f"{line.volume_l:.2f} L" if primed <= 0.0 else
            f"{left:.2f} L of {line.volume_l:.2f} L ({primed:.2f} L primed already, by the "
            f"board's record)")
    session.event("prime", f"{what} at {q:g} L/min (the print's flow): the pump runs "
                           f"{prime_s:.1f} s at set-point {next_row}'s position before it")
    session.hose_note = _full_note(info, f"primed before set-point {next_row}")
    session.prime = Priming(0, 0, 0, 0, flow_lpm=q, dead_s=line.dead_time_s,
                            before_l=primed, left_l=left)  # its set-points: prime_at
    return math.ceil(prime_s * 1000.0), int(session.map.pump_permille(q))


def prime_at(session: Session, lead: list[Item], target: Item) -> None:
    """Place the session's priming (:func:`priming`) at its set-points: the approach's
    last two (``lead``), before row ``target``."""
    p = session.prime
    if p is None:
        return
    p.first_index, p.t_start_ms = lead[-2].board_index, lead[-2].t_ms
    p.row_index, p.t_end_ms = target.board_index, target.t_ms
