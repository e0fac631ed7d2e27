"""The runner's options, progress, control requests, summary and errors; the board's
set-point index and time of each program row on the wire (``docs/runner.md``)."""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from hoseprint._checks import integer, positive
from hoseprint.errors import HoseprintError
from hoseprint.runner.check import INDEX_STRIDE

if TYPE_CHECKING:
    from hoseprint.robot import Robot

__all__ = ["INDEX_STRIDE", "T0_MS", "BoardResetError", "HoseMovedError", "LinkLostError",
           "RunControl", "RunError", "RunFaultError", "RunOptions", "RunProgress",
           "RunStoppedError", "RunSummary", "board_index", "row_of_board_index"]

#: Added to every set-point's ``t_ms`` so that an approach and a priming before the first
#: row fit (15 min: priming the prototype's line at the pump's lowest 2 L/min takes 6.5 min).
T0_MS = 900_000


def board_index(row: int) -> int:
    """The board's set-point index of program row ``row`` (``-1``: the gap before row 0)."""
    return (row + 1) * INDEX_STRIDE


def row_of_board_index(index: int) -> int:
    """The last program row applied when the board reports ``index`` applied (an approach
    index in the gap after row ``k`` gives ``k``; ``-1`` before row 0)."""
    return index // INDEX_STRIDE - 1


class RunError(HoseprintError):
    """A run that cannot start or go on (a refused journal, a board that does not answer)."""


class RunFaultError(RunError):
    """The board latched a fault: the run stopped (state ``faulted``), resumable.

    Attributes
    ----------
    faults
        The fault names (``WATCHDOG``, ``ESTOP``, ...).
    last_row
        The last program row the board applied (``-1``: none).
    """

    def __init__(self, message: str, faults: list[str], last_row: int) -> None:
        super().__init__(message)
        self.faults = faults
        self.last_row = last_row


class RunStoppedError(RunFaultError):
    """The runner stopped in order (a signal, a journal it could not write): the board was
    held, the journal's state is ``stopped`` where it could be written; resumable."""


class LinkLostError(RunFaultError):
    """The link failed and did not come back within ``reconnect_s`` (every attempt to reopen
    and reconnect is reported); the board holds on its watchdog; resumable."""


class BoardResetError(RunFaultError):
    """The board reset (or ran another job) since rows it may have applied were journaled:
    its record of them is gone. Refused, saying which rows are uncertain; resumable with
    ``confirm_reset`` once the operator has looked."""


class HoseMovedError(RunFaultError):
    """The hose is farther than ``position_tol_m`` from where the board held it after the
    last applied row (it moved, or was moved, meanwhile). Refused, saying how far; resumable
    with ``confirm_moved`` (the approach is then slow)."""


@dataclass(frozen=True)
class RunOptions:
    """How :func:`~hoseprint.runner.run.run_program` runs a program.

    Attributes
    ----------
    resume
        Continue the run of an existing journal (else the journal must not exist).
    clear
        ``CLEAR`` latched faults other than ``WATCHDOG`` before starting (an e-stop, a limit, a
        pressure stop: the operator has dealt with the cause). ``WATCHDOG`` (the host or the
        link went away) is cleared whenever the runner starts or resumes.
    configure
        Configure a board that holds another robot's configuration.
    manual_platform
        True: stop at each layer change where the platform moves and wait for the operator;
        False: a motorised (simulated) platform; None: manual unless the link is the sim.
    printed
        Journal the as-printed nozzle (the twin at the measured lengths).
    status_hz
        ``STATUS`` polls per second of link time.
    flush_s, flush_rows
        Journal a batch when it is this old (host s) or this long.
    chunk_rows
        Program rows read at a time.
    lookahead
        Set-points sent and not yet applied, at most (default: the board's queue capacity).
    reconnect_s
        After a link failure, how long to try to reconnect (host s) before giving up.
    prime
        Prime the empty line before a new run's first printing row: the pump runs at that
        row's flow for ``PumpLine.priming_s`` with the hose held at the run's first set-point
        (``docs/runner.md``, "Pump").
    plant_robot
        With ``printed``: the hose itself, when it differs from the robot the board is
        configured for (the sim's ``plant_robot``, ``--plant-robot``): the as-printed nozzle is
        its twin at its own tendon lengths for the encoders' counts. None: the run's robot.
    reconnect_every_s
        Between two attempts to reopen and reconnect a lost link, s.
    position_tol_m
        How far (per tendon, m) the hose may be from the last applied row's lengths when a
        session starts after one (a resume, a reconnect) before it is refused
        (:class:`HoseMovedError`).
    confirm_moved
        The operator has looked at a hose that moved: go on from wherever it is, with the
        approach at ``slow_approach`` of the usual speed (``--confirm-moved``).
    slow_approach
        The approach's speed and acceleration after ``confirm_moved``, as a fraction of the
        usual (80 % of the drive's limits).
    confirm_reset
        The operator has looked at a board that reset (or ran another job) with rows of this
        run it may have applied unjournaled: go on after the journal's last row
        (``--confirm-reset``).
    """

    resume: bool = False
    clear: bool = False
    configure: bool = False
    manual_platform: bool | None = None
    printed: bool = False
    status_hz: float = 25.0
    flush_s: float = 1.0
    flush_rows: int = 2048
    chunk_rows: int = 4096
    lookahead: int | None = None
    reconnect_s: float = 30.0
    prime: bool = True
    plant_robot: Robot | None = None
    reconnect_every_s: float = 0.5
    position_tol_m: float = 0.005
    confirm_moved: bool = False
    slow_approach: float = 0.2
    confirm_reset: bool = False

    def __post_init__(self) -> None:
        for name in ("status_hz", "flush_s", "reconnect_s", "reconnect_every_s",
                     "position_tol_m"):
            positive(f"RunOptions.{name}", getattr(self, name), error=RunError)
        for name in ("flush_rows", "chunk_rows"):
            integer(f"RunOptions.{name}", getattr(self, name), 1, error=RunError)
        if self.lookahead is not None:
            integer("RunOptions.lookahead", self.lookahead, 1, error=RunError)
        positive("RunOptions.slow_approach", self.slow_approach, error=RunError)
        if self.slow_approach > 1:
            raise RunError(f"RunOptions.slow_approach must be in (0, 1], got "
                           f"{self.slow_approach}")


@dataclass(frozen=True)
class RunProgress:
    """What :func:`~hoseprint.runner.run.run_program` reports at every status poll (and at
    each event): the state, the last applied program row of ``n_setpoints``, program time
    (s), layer, flow (L/min), pressure (bar), host time since the session started (s)."""

    state: str
    last_row: int
    n_setpoints: int
    t_s: float
    t_first_s: float
    t_last_s: float
    layer: int
    n_layers: int
    flow_lpm: float
    pressure_bar: float
    elapsed_s: float
    message: str | None = None

    @property
    def remaining_s(self) -> float:
        """Program time left, s."""
        return max(0.0, self.t_last_s - self.t_s)


class RunControl:
    """Requests to the runner from other threads (a signal handler, a stdin reader):
    :meth:`pause`, :meth:`resume`, :meth:`abort`, :meth:`interrupt` (pauses the run,
    aborts a paused one). The runner takes them between frames."""

    def __init__(self) -> None:
        # deque.append and deque.popleft are atomic: no lock, which a signal handler running
        # in the thread that holds it would wait on for ever
        self._q: deque[str] = deque()

    def _put(self, cmd: str) -> None:
        self._q.append(cmd)

    def pause(self) -> None:
        """Pause (``HOLD``) at the next chance."""
        self._put("pause")

    def resume(self) -> None:
        """Resume a pause or a platform wait."""
        self._put("resume")

    def abort(self) -> None:
        """Abort (``ABORT``): the run stops, resumable with ``resume=True``."""
        self._put("abort")

    def stop(self, why: str) -> None:
        """Stop in order (a ``SIGTERM``, a ``SIGHUP``: ``why`` names it): ``HOLD``, the
        applied rows journaled, ``ABORT`` (the idle board holds), state ``stopped``, a
        :class:`RunStoppedError` (signal-handler safe: one atomic append)."""
        self._q.append(f"stop:{why}")

    def interrupt(self) -> None:
        """A Ctrl-C: pauses the run, aborts a paused or waiting one (signal-handler
        safe: one atomic append)."""
        self._q.append("interrupt")

    def take(self) -> list[str]:
        """The requests since the last call, oldest first.

        One at a time off the queue, so that a request put meanwhile — by a signal handler,
        which Python runs between any two bytecodes of this very call — is taken now or by
        the next call, never lost (copying the queue, then clearing it, would lose such a Ctrl-C).
        """
        out: list[str] = []
        while True:
            try:
                out.append(self._q.popleft())
            except IndexError:
                return out


@dataclass
class RunSummary:
    """The end of a run (a whole run, or one session of a resumed one)."""

    state: str
    program: str
    journal: str
    n_setpoints: int
    first_row: int
    last_row: int
    applied: int
    reconciled: int
    approach_setpoints: int
    priming_s: float
    pauses: int
    platform_waits: int
    faults: list[str]
    faults_cleared: list[str]
    program_s: float
    link_s: float
    host_s: float
    journal_s: float
    printed_s: float
    status_polls: int
    max_pressure_bar: float
    window: dict[str, int] = field(default_factory=dict)
    message: str = ""
    # the board's own record of its control loop over the session (STATS at its start and
    # end; None when the board did not answer them)
    control_rate_hz: float | None = None
    max_step_gap_ms: float | None = None
    overruns: int | None = None
    underruns: int | None = None
    # sessions (a start, each restart after a link loss) and reconnects of this call; the
    # longest the link's thread went between two passes, ms (0: no thread)
    sessions: int = 0
    reconnects: int = 0
    link_longest_gap_ms: float = 0.0

    @property
    def journal_fraction(self) -> float:
        """Journal writes' share of the host time of the session."""
        return self.journal_s / self.host_s if self.host_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (``hoseprint run --json``)."""
        d = asdict(self)
        d["journal_fraction"] = self.journal_fraction
        return d

    def to_text(self) -> str:
        """A one-screen summary."""
        rows = f"{self.first_row}…{self.last_row}" if self.last_row >= self.first_row else "none"
        lines = [
            f"job {self.state}: {self.program}",
            f"  set-points  {self.last_row + 1} of {self.n_setpoints} applied "
            f"(this run: rows {rows}, {self.applied} journaled"
            + (f", {self.reconciled} of them reconciled from the board" if self.reconciled
               else "")
            + f"; {self.sessions} session{'s' if self.sessions != 1 else ''}"
            + (f", {self.reconnects} reconnect{'s' if self.reconnects != 1 else ''}"
               if self.reconnects else "") + ")",
            f"  journal     {self.journal}",
            f"  time        {self.program_s:.2f} s of program, {self.link_s:.2f} s on the link, "
            f"{self.host_s:.2f} s on the host",
            f"  journal     writes {self.journal_s:.3f} s ({100 * self.journal_fraction:.1f} % of "
            f"the host time)" + (f", as-printed twin {self.printed_s:.2f} s"
                                 if self.printed_s else ""),
            f"  approach    {self.approach_setpoints} set-points; priming "
            f"{self.priming_s:.1f} s; pauses {self.pauses}; "
            f"platform waits {self.platform_waits}",
            f"  pressure    max {self.max_pressure_bar:.2f} bar; status polls "
            f"{self.status_polls}",
            f"  faults      {', '.join(self.faults) or 'none'}"
            + (f" (cleared at start: {', '.join(self.faults_cleared)})"
               if self.faults_cleared else ""),
            "  link        " + ", ".join(f"{k} {v}" for k, v in self.window.items() if v),
        ]
        if self.control_rate_hz is not None:
            lines.append(f"  board       {self.control_rate_hz:.1f} control steps/s, longest gap "
                         f"{self.max_step_gap_ms:.2f} ms, overruns {self.overruns}, underruns "
                         f"{self.underruns}")
        if self.message:
            lines.append(f"  {self.message}")
        return "\n".join(lines)
