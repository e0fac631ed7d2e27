"""The pump commands of the set-points: one function, :func:`pump_scheduler`, gives the
scheduler every set-point's pump bit and per mille come from; :class:`Priming`, what a
session's priming has pumped by the board's record.

It is the drive's :class:`~hoseprint.drive.client.pump.PumpScheduler` (the program's ``flow_lpm``
and ``printing`` through ``DriveMap.pump_permille``, the robot file's ``[drive]
pump_full_flow_lpm``), commanded the line's dead time early
(:class:`~hoseprint.process.PumpLine`, ``lead_s``). ``docs/runner.md``, "Pump".
"""

from __future__ import annotations

from dataclasses import dataclass

from hoseprint.drive.client.pump import PumpScheduler
from hoseprint.drive.mapping import DriveMap
from hoseprint.drive.protocol.messages import StatusReply
from hoseprint.process import PumpLine
from hoseprint.robot import Robot

__all__ = ["Priming", "pump_line", "pump_scheduler"]


def pump_line(robot: Robot) -> PumpLine:
    """The robot's pump line (volume, dead time, lead; ``docs/planning.md``, "Pump")."""
    return PumpLine.from_robot(robot)


def pump_scheduler(robot: Robot, drive: DriveMap) -> PumpScheduler:
    """A new scheduler for one pass over a program (from the row a session starts at)."""
    return PumpScheduler(drive, pump_line(robot).lead_s)


@dataclass
class Priming:
    """One session's priming on the board, and how much of it the board has pumped.

    The board runs the pump while its job clock runs from the priming's first set-point on
    (its per mille follows the clock when it slows to a hold or speeds back up; it stops at
    once at a fault, at an underrun), so the job time it reports past that set-point is the
    pump's time. The line counts as primed by ``flow_lpm`` over that time less the pump's
    dead time (``PumpLine.priming_s`` backwards), at most ``left_l``.

    Attributes
    ----------
    first_index, t_start_ms
        The priming's first set-point: its board index and time (the pump on from it).
    row_index, t_end_ms
        The row it leads to: board index and time (the priming is over when it is applied).
    flow_lpm
        The priming's flow, L/min.
    dead_s
        The pump's dead time, s.
    before_l
        The line primed before this session, L.
    left_l
        What this session primes, L.
    done_l
        What the board has pumped of ``left_l`` so far, by the statuses seen, L.
    """

    first_index: int
    t_start_ms: int
    row_index: int
    t_end_ms: int
    flow_lpm: float
    dead_s: float
    before_l: float
    left_l: float
    done_l: float = 0.0

    @property
    def primed_l(self) -> float:
        """The line primed, L: before this session and in it."""
        return self.before_l + self.done_l

    def note(self, st: StatusReply) -> bool:
        """Take a status of this session's job (its applied index and job clock) into
        account; True when more is primed. A status with faults is not taken: the pump
        stopped at the fault while the clock ran on along the path (the last status before
        it counts, less than the pump ran)."""
        index = st.last_applied_index
        if st.faults or index == StatusReply.NONE_APPLIED or index < self.first_index:
            return False
        span = self.t_end_ms - self.t_start_ms
        ran_ms = span if index >= self.row_index else min(max(st.job_ms - self.t_start_ms, 0),
                                                          span)
        done = min(self.left_l, self.flow_lpm * max(0.0, ran_ms / 1000.0 - self.dead_s) / 60.0)
        if done <= self.done_l:
            return False
        self.done_l = done
        return True
