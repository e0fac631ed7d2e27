"""One session of a run: its state, the program's rows as items to send, fault stops.

:class:`Session` holds what the steps of :func:`~hoseprint.runner.run.run_program` share (the
board, the journal and its batched writes, counters, the progress report, the summary, the
fault stops); :func:`program_rows` reads the program from a row on, one chunk in memory, with
the pump's commands resolved. ``docs/runner.md``.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoseprint.drive.client.board import Board, BoardStats, control_rate_hz, fault_names
from hoseprint.drive.link import LinkError
from hoseprint.drive.mapping import DriveMap
from hoseprint.drive.protocol.messages import Abort, Setpoint, StatusReply
from hoseprint.drive.protocol.wire import ProtocolError
from hoseprint.plan.pipeline.programfile import iter_program
from hoseprint.robot import Robot
from hoseprint.runner.check import ProgramInfo
from hoseprint.runner.journal import Journal, rows_from_arrays
from hoseprint.runner.options import (
    T0_MS,
    RunControl,
    RunError,
    RunFaultError,
    RunOptions,
    RunProgress,
    RunSummary,
    board_index,
)
from hoseprint.runner.platform import platform_target_m
from hoseprint.runner.printed import BoardPrinted, PrintedTracker, printed_source
from hoseprint.runner.pump import Priming, pump_scheduler

__all__ = ["Item", "Sample", "Session", "is_sim_link", "program_rows"]

log = logging.getLogger("hoseprint.runner")  # every journaled event and state (cli: -v, the
#                                              run's journal.log)


@dataclass
class Item:
    """A set-point to send (or sent and not yet seen applied): program row ``row`` at the
    board's set-point index ``board_index`` (an approach set-point: ``row`` -1, in the index
    gap below the row it leads to)."""

    board_index: int
    t_ms: int
    counts: tuple[int, ...]
    permille: int
    flags: int
    row: int = -1
    t_s: float = 0.0
    layer: int = 0
    printing: bool = False
    flow_lpm: float = 0.0
    lengths_m: np.ndarray | None = None
    nozzle_w: np.ndarray | None = None
    platform_w: np.ndarray | None = None
    platform_steps: int | None = None  # the motorised axis' target ([drive.platform])

    def setpoint(self) -> Setpoint:
        """The ``SETPOINT`` that sends it."""
        return Setpoint(self.board_index, self.t_ms, self.counts, self.permille, self.flags,
                        platform_steps=self.platform_steps)


@dataclass
class Sample:
    """One status report read on the host: the board's clocks (ms), the encoders' lengths (m),
    the pressure (bar) and the host's wall-clock time (Unix, s)."""

    board_ms: float
    job_ms: float
    lengths_m: np.ndarray
    pressure_bar: float
    host_s: float


def is_sim_link(link: Any) -> bool:
    """Whether ``link`` is the in-process sim board's (or wraps it, e.g. with faults)."""
    from hoseprint.drive.sim.board import SimLink

    for _ in range(8):
        if isinstance(link, SimLink):
            return True
        link = getattr(link, "inner", None)
        if link is None:
            return False
    return False


def program_rows(path: Path, start: int, robot: Robot, dmap: DriveMap,
                 chunk_rows: int, t0_ms: int = T0_MS) -> Iterator[Item]:
    """The program's set-points from row ``start``, as items to send (one chunk in memory);
    their pump commands from the scheduler (:func:`~hoseprint.runner.pump.pump_scheduler`),
    which resolves a row once the rows ``lead_s`` after it have been read. A row's ``t_ms``
    is its ``t_s`` in ms plus ``t0_ms`` (the session's gap before the program)."""
    scheduler = pump_scheduler(robot, dmap)
    waiting: deque[Item] = deque()

    def resolved(on: np.ndarray, permille: np.ndarray) -> Iterator[Item]:
        for k in range(len(on)):
            it = waiting.popleft()
            it.permille = int(permille[k])
            it.flags = Setpoint.PUMP_ON if on[k] else 0
            yield it

    offset = 0
    for chunk in iter_program(path, chunk_rows):
        m = chunk.n_setpoints
        if offset + m <= start:
            offset += m
            continue
        a = max(0, start - offset)
        counts = dmap.lengths_to_counts(chunk.tendon_lengths_m)
        steps = (None if dmap.platform is None else dmap.platform.z_to_steps(
            np.array([platform_target_m(p) for p in chunk.platform_w])))
        t_ms = np.rint(chunk.t_s * 1000.0).astype(np.int64) + t0_ms
        for k in range(a, m):
            row = offset + k
            waiting.append(Item(
                board_index=board_index(row), t_ms=int(t_ms[k]),
                counts=tuple(int(c) for c in counts[k]), permille=0, flags=0, row=row,
                t_s=float(chunk.t_s[k]), layer=int(chunk.layer[k]),
                printing=bool(chunk.printing[k]), flow_lpm=float(chunk.flow_lpm[k]),
                lengths_m=chunk.tendon_lengths_m[k], nozzle_w=chunk.nozzle_w[k],
                platform_w=chunk.platform_w[k],
                platform_steps=None if steps is None else int(steps[k])))
        yield from resolved(*scheduler.feed(chunk.t_s[a:], chunk.flow_lpm[a:],
                                            chunk.printing[a:]))
        offset += m
    yield from resolved(*scheduler.finish())


def _float_meta(value: str | None) -> float:
    """A number the runner journaled in the ``job`` table (0 when there is none)."""
    return float(value) if value else 0.0


class Session:
    """One session of a run (from a connect to a stop; a resume starts another): the state
    the steps of :func:`~hoseprint.runner.run.run_program` share, the journal's batched
    writes, the progress reports, the summary and the fault stops."""

    def __init__(self, info: ProgramInfo, robot: Robot, board: Board, journal: Journal,
                 options: RunOptions, progress: Callable[[RunProgress], None] | None,
                 control: RunControl | None, manual_platform: bool) -> None:
        self.info = info
        self.robot = robot
        self.board = board
        self.link = board.link
        self.map = board.map
        self.journal = journal
        self.options = options
        self.progress_cb = progress
        self.control = control
        self.manual_platform = manual_platform
        self.tracker: PrintedTracker | BoardPrinted | None = (
            printed_source(robot, self.link, options.plant_robot) if options.printed else None)
        self.hose_note: str | None = None  # the hose's fill, journaled with the next rows
        self.buffer: list[tuple[Item, np.ndarray, float, float]] = []
        self.last_flush = time.monotonic()
        self.journal_s = 0.0
        self.last_row = journal.last_row()
        self.first_row = self.last_row + 1
        self.applied = 0
        self.reconciled = 0
        self.approach_n = 0
        self.priming_s = 0.0
        #: the current session's priming (None: none), and the line primed as journaled
        self.prime: Priming | None = None
        self._primed_written = _float_meta(journal.meta().get("primed_l"))
        self.pauses = 0
        self.platform_waits = 0
        self.status_polls = 0
        self.max_pressure = 0.0
        self.cleared: list[str] = []
        self.faults: list[str] = []
        self.t0_host = time.monotonic()
        self.t0_link = self.link.now()
        self.last_sample: Sample | None = None
        self.cmd_id = journal.last_command_id()
        self.state = "running"
        self.layer = 0
        self.t_s = info.t_first_s
        self.flow = 0.0
        self.pressure = 0.0
        self.stats0: BoardStats | None = None  # the board's STATS at the session's start
        self.in_underrun = False
        self.in_over_tension = False  # the board's TENSION flag at the last poll
        #: the highest board index sent in this call (-1: none): rows above the last one
        #: seen applied and up to this one are uncertain after the board's record is lost
        self.sent_hi_index = -1
        #: the connect this session follows configured the board (it had lost its
        #: configuration: a reset, or a new board); set at each connect (the first, a
        #: reconnect), taken by the next session's start: a later session of the same
        #: connection (after a WATCHDOG trip) finds the board as this call left it
        self.configured_at_connect = board.configured_it
        self.reconnects = 0
        self.sessions = 0
        self.t0_ms = T0_MS  # the current session's gap before the program, ms of job time
        self.state_at_open = "new"  # the journal's state when this call opened it
        self.platform_z_m = math.nan  # a manual platform: where the operator put it, m
        #: the counts of the last set-point seen applied in this call (an approach's too):
        #: where the board held the hose when it stopped
        self.last_applied_counts: tuple[int, ...] | None = None
        self._requests: list[str] = []  # taken from the control queue, not yet obeyed
        drive = robot.drive
        #: the board slows its job clock to a stop over T = max v_i / max_accel_i after HOLD
        #: (docs/protocol.md, "Execution on the board"): at most this, and a second for the
        #: link
        self.hold_bound_s = drive.max_tendon_speed_mps / drive.max_accel_mps2 + 1.0

    # -- journal -------------------------------------------------------------------------
    def timed(self, fn: Callable[..., Any], *a: Any) -> Any:
        """``fn(*a)``, its time counted as journal time."""
        t0 = time.perf_counter()
        try:
            return fn(*a)
        finally:
            self.journal_s += time.perf_counter() - t0

    def event(self, kind: str, detail: str = "") -> None:
        """Journal an event (and log it: ``hoseprint.runner``, INFO)."""
        self.timed(self.journal.event, kind, detail)
        log.info("%s after row %d: %s", kind, self.last_row, detail)

    def set_state(self, state: str) -> None:
        """Journal the run's state (and log it)."""
        self.state = state
        self.timed(self.journal.set_state, state)
        log.info("state %s after row %d", state, self.last_row)

    def requests(self, journal: bool) -> list[str]:
        """The requests to obey: this process' (signals, stdin: :class:`RunControl`) and,
        with ``journal``, ``hoseprint job``'s, oldest first."""
        out = self._requests + (self.control.take() if self.control is not None else [])
        self._requests = []
        if journal:
            out += self.commands()
        return out

    def stop_requested(self) -> str | None:
        """A ``stop:WHY`` request waiting (a signal): its ``WHY``; the other requests wait on
        for the stream."""
        self._requests += self.control.take() if self.control is not None else []
        for r in self._requests:
            if r.startswith("stop:"):
                return r[5:]
        return None

    def commands(self) -> list[str]:
        """The commands left in the journal's ``control`` table since the last call."""
        out = []
        for cid, c in self.timed(self.journal.commands, self.cmd_id):
            self.cmd_id = cid
            out.append(c)
        return out

    def flush_due(self) -> bool:
        """Whether the batch of applied rows is long or old enough to be journaled."""
        return (len(self.buffer) >= self.options.flush_rows
                or time.monotonic() - self.last_flush >= self.options.flush_s)

    def primed_l(self) -> float:
        """The line primed so far, L: as journaled (``primed_l``, by the board's record of
        the earlier sessions' priming) or as this session's priming has seen it."""
        return max(self._primed_written, self.prime.primed_l if self.prime else 0.0)

    def flush(self) -> None:
        """Journal the applied rows batched so far (one transaction), and how much of the
        line is primed when that moved (``primed_l``)."""
        self.last_flush = time.monotonic()
        primed = self.primed_l()
        if primed > self._primed_written:
            self.timed(self.journal.set_meta, "primed_l", f"{primed:.6f}")
            self._primed_written = primed
        if not self.buffer:
            return
        t0 = time.perf_counter()
        printed_before = self.tracker.time_s if self.tracker is not None else 0.0
        items = [b[0] for b in self.buffer]
        measured = np.array([b[1] for b in self.buffer])
        platform = np.array([it.platform_w for it in items])
        printed = (self.tracker.nozzle_w(measured, platform, [it.board_index for it in items])
                   if self.tracker is not None else np.full((len(items), 3), np.nan))
        rows = rows_from_arrays(
            [it.row for it in items], self.map.n_tendons,
            t_s=[it.t_s for it in items], host_time_s=[b[3] for b in self.buffer],
            layer=np.array([it.layer for it in items], dtype=np.int64),
            printing=np.array([it.printing for it in items], dtype=bool),
            flow_lpm=[it.flow_lpm for it in items], pressure_bar=[b[2] for b in self.buffer],
            commanded_m=np.array([it.lengths_m for it in items]), measured_m=measured,
            nozzle_w=np.array([it.nozzle_w for it in items]), printed_w=printed,
            platform_z_m=[platform_target_m(p) for p in platform])
        if self.hose_note is not None:  # the first rows of the full hose
            self.journal.event("hose", self.hose_note)
            log.info("hose after row %d: %s", self.last_row, self.hose_note)
            self.hose_note = None
        self.journal.record(rows)  # a JournalWriteError keeps the batch for another try
        self.buffer = []
        printed = (self.tracker.time_s if self.tracker is not None else 0.0) - printed_before
        self.journal_s += time.perf_counter() - t0 - printed  # building the rows included

    def applied_row(self, item: Item, measured: np.ndarray, pressure: float,
                    host_s: float) -> None:
        """A program row the board applied, with what was measured: batched for the journal."""
        self.buffer.append((item, measured, pressure, host_s))
        self.last_row = item.row
        self.applied += 1
        self.layer, self.t_s, self.flow = item.layer, item.t_s, item.flow_lpm

    # -- board ---------------------------------------------------------------------------
    def status(self) -> StatusReply:
        """The board's ``STATUS_REPLY`` (counted; the pressure kept for the report)."""
        r = self.board.status_reply()
        self.status_polls += 1
        self.pressure = r.pressure_mbar / 1000.0
        self.max_pressure = max(self.max_pressure, self.pressure)
        return r

    def lengths(self, r: StatusReply) -> np.ndarray:
        """The tendon lengths, m, of a status' encoder counts."""
        return self.map.counts_to_lengths(np.asarray(r.encoder_counts[:self.map.n_tendons],
                                                     dtype=np.int64))

    def sample(self, r: StatusReply) -> Sample:
        """A status report as a :class:`Sample` (the host's time now)."""
        return Sample(float(r.board_ms), float(r.job_ms), self.lengths(r),
                      r.pressure_mbar / 1000.0, time.time())

    def report(self, message: str | None = None) -> None:
        """Call the progress callback with the run's progress (and ``message``)."""
        if self.progress_cb is None:
            return
        self.progress_cb(RunProgress(
            state=self.state, last_row=self.last_row, n_setpoints=self.info.n_setpoints,
            t_s=self.t_s, t_first_s=self.info.t_first_s, t_last_s=self.info.t_last_s,
            layer=self.layer, n_layers=self.info.n_layers, flow_lpm=self.flow,
            pressure_bar=self.pressure, elapsed_s=time.monotonic() - self.t0_host,
            message=message))

    def board_record(self) -> dict[str, Any]:
        """The board's own record of its loop since the session's start (``STATS``):
        ``control_rate_hz``, ``max_step_gap_ms``, ``overruns``, ``underruns``; empty when the
        board does not answer."""
        if self.stats0 is None:
            return {}
        try:
            s1 = self.board.stats()
        except (ValueError, LinkError, ProtocolError, OSError):
            return {}
        return dict(control_rate_hz=control_rate_hz(self.stats0, s1),
                    max_step_gap_ms=s1.max_step_gap_ms,
                    overruns=s1.overruns - self.stats0.overruns,
                    underruns=s1.underruns - self.stats0.underruns)

    def summary(self, state: str, message: str = "") -> RunSummary:
        """The call's :class:`RunSummary`, ending in ``state``: its rows from the journal
        (the first this call journaled, the last, how many, how many of them reconciled from
        the board's report), whatever the reconnects and sessions in between."""
        ws = self.board.window.stats
        record = self.board_record()
        last = self.timed(self.journal.last_row)
        return RunSummary(
            state=state, program=str(self.info.path), journal=str(self.journal.path),
            n_setpoints=self.info.n_setpoints, first_row=self.first_row,
            last_row=last, applied=max(0, last - self.first_row + 1),
            reconciled=self.reconciled,
            approach_setpoints=self.approach_n, priming_s=self.priming_s, pauses=self.pauses,
            platform_waits=self.platform_waits, faults=self.faults,
            faults_cleared=self.cleared,
            program_s=self._program_s(),
            link_s=self.link.now() - self.t0_link, host_s=time.monotonic() - self.t0_host,
            journal_s=self.journal_s,
            printed_s=self.tracker.time_s if self.tracker is not None else 0.0,
            status_polls=self.status_polls, max_pressure_bar=self.max_pressure,
            window={k: int(v) for k, v in asdict(ws).items()}, message=message,
            sessions=self.sessions, reconnects=self.reconnects,
            link_longest_gap_ms=1000.0 * self.board.io_longest_gap_s, **record)

    def _program_s(self) -> float:
        return self.t_s - self.info.t_first_s if self.last_row >= 0 else 0.0

    # -- faults --------------------------------------------------------------------------
    def fault_error(self, bits: int, where: str) -> RunFaultError:
        """The error of latched faults ``bits`` (``where``: when they were seen)."""
        names = fault_names(bits)
        return RunFaultError(
            f"the board latched {', '.join(names)} {where}: the job stopped after set-point "
            f"{self.last_row} of {self.info.n_setpoints - 1} (journal {self.journal.path}; "
            f"continue with --resume"
            + ("" if names == ["WATCHDOG"] else " --clear once the cause is gone") + ")",
            names, self.last_row)

    def stop_faulted(self, bits: int, where: str) -> RunFaultError:
        """Journal what was applied, the fault event and the state ``faulted``; the error."""
        self.flush()
        self.faults = fault_names(bits)
        err = self.fault_error(bits, where)
        self.event("fault", f"{', '.join(self.faults)} {where}")
        self.set_state("faulted")
        self.report()  # the state; the message is the error's, said once by its catcher
        return err

    def stop_index(self, detail: str) -> RunError:
        """The board reports an index this session did not send (index sanity,
        ``docs/runner.md``): the run is stopped (``ABORT``: the board holds), journaled
        ``faulted`` with the event ``index``, and its error built."""
        self.flush()
        try:
            self.board.request(Abort())
        except (ValueError, LinkError, ProtocolError, OSError):
            pass
        self.event("index", detail)
        self.set_state("faulted")
        err = RunError(f"{detail}: the job stopped after set-point {self.last_row} (the board "
                       f"holds; journal {self.journal.path})")
        self.report()
        return err
