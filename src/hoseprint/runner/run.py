"""The runner: stream a checked program to a board, journal every applied row once.

:func:`run_program` checks the program, takes the run's lock, connects, and runs sessions
until the program is done, aborted, faulted or stopped. Every session starts from the
board's truth (:mod:`~hoseprint.runner.recover`: the board stopped and read, its record
checked and reconciled with the journal, the hose where it was left), brings the hose to the
next row (:mod:`~hoseprint.runner.start`: an approach in the index gap below it, and the
priming of a new run), then streams the program (:class:`~hoseprint.runner.stream.Stream`: a
look-ahead bounded by the board's queue, ``STATUS`` polls, journal batches) while the link's
own thread keeps the board fed. A link that fails is reopened and the run goes on in a new
session. ``docs/runner.md``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from hoseprint.drive.client.board import Board
from hoseprint.drive.link import Link
from hoseprint.drive.protocol.messages import Abort
from hoseprint.drive.protocol.wire import reset_cause_names
from hoseprint.robot import Robot
from hoseprint.runner.check import (
    INDEX_STRIDE,
    RATE_WINDOW,
    ProgramInfo,
    check_program,
    robot_sha256,
)
from hoseprint.runner.journal import (
    Journal,
    JournalError,
    JournalMismatchError,
    JournalWriteError,
    RunIdentity,
)
from hoseprint.runner.locks import RunLock
from hoseprint.runner.options import (
    T0_MS,
    RunControl,
    RunError,
    RunFaultError,
    RunOptions,
    RunProgress,
    RunStoppedError,
    RunSummary,
    board_index,
    row_of_board_index,
)
from hoseprint.runner.recover import (
    LINK_ERRORS,
    check_position,
    check_record,
    reconcile,
    reconnect,
    settle,
)
from hoseprint.runner.session import Item, Session, is_sim_link, program_rows
from hoseprint.runner.start import approach, clear_faults, prime_at, priming, session_t0_ms
from hoseprint.runner.stream import Stream, WatchdogTripped

__all__ = ["INDEX_STRIDE", "T0_MS", "RunControl", "RunError", "RunFaultError", "RunOptions",
           "RunProgress", "RunSummary", "board_index", "row_of_board_index", "run_program"]

#: Sessions in a row that may end in a lost link without a new row applied.
MAX_RESTARTS = 10


class _Restart(Exception):
    """The link failed and came back: start a new session (from the board's truth)."""


# -- the run ------------------------------------------------------------------------------
def _open_journal(journal_path: Path, info: ProgramInfo, robot: Robot, rsha: str,
                  resume: bool) -> str:
    """Refuse a journal to resume that is missing, damaged or another run's, or one to
    start that exists, before the board is touched; the state it was left in (``new``)."""
    if not resume:
        if journal_path.exists():
            raise JournalError(f"journal {journal_path} already exists (use --resume to "
                               f"continue it, or give another --journal)")
        return "new"
    if not journal_path.is_file():
        raise JournalError(f"journal {journal_path} does not exist (nothing to resume; "
                           f"start without --resume)")
    stored = Journal.open(journal_path)  # its integrity checked
    try:
        for name, ours in (("program_sha256", info.sha256), ("robot_sha256", rsha),
                           ("n_tendons", robot.n_tendons)):
            theirs = getattr(stored.identity, name)
            if theirs != ours:
                what = {"program_sha256": "the program", "robot_sha256": "the robot file",
                        "n_tendons": "the tendon count"}[name]
                raise JournalMismatchError(
                    f"journal {journal_path} belongs to another job: {what} differs "
                    f"({name} {theirs!r} there, {ours!r} now)")
        return stored.state()
    finally:
        stored.close()


def run_program(program_path: str | Path, robot: Robot, link: Link, journal_path: str | Path,
                *, options: RunOptions | None = None,
                progress: Callable[[RunProgress], None] | None = None,
                control: RunControl | None = None,
                checked: ProgramInfo | None = None) -> RunSummary:
    """Run (or, with ``options.resume``, continue) the program on the board behind ``link``.

    Parameters
    ----------
    program_path
        ``program.csv`` (``docs/planning.md``, "Program format").
    robot
        The robot the program was planned for (the board's configuration comes from it).
    link
        An open link (:func:`hoseprint.drive.client.open_link`); not closed here (reopened,
        where it has a port, after it failed).
    journal_path
        The run's journal (created; with ``resume`` reopened and checked).
    options
        :class:`RunOptions`.
    progress
        Called with a :class:`RunProgress` at every status poll and event (in this thread).
    control
        Pause / resume / abort / stop requests (:class:`RunControl`); the journal's
        ``control`` table (``hoseprint job``) is read too.
    checked
        The :func:`~hoseprint.runner.check.check_program` result of this program and robot,
        when the caller has it (else the program is checked here).

    Returns
    -------
    RunSummary
        State ``done`` or ``aborted`` (a fault or a stop raises).

    Raises
    ------
    ProgramFormatError, ProgramCheckError
        Before anything is sent: a malformed program, one for another robot or past a limit.
    JournalError, JournalMismatchError, JournalCorruptError
        A journal that exists (without ``resume``), is missing, damaged, or another run's.
    RunLockedError
        Another runner runs this journal.
    RunFaultError
        The run stopped where it can be resumed (journaled): a latched fault, and its
        subclasses :class:`RunStoppedError` (a signal, a journal write that failed: the board
        was held first), :class:`LinkLostError`, :class:`BoardResetError`,
        :class:`HoseMovedError`.
    RunError, BoardError
        The board does not answer at the start, refuses ``ABORT``/``RUN``, or reports what
        this run cannot have done.
    """
    opts = options or RunOptions()
    journal_path = Path(journal_path)
    info = checked or check_program(program_path, robot)
    rsha = robot_sha256(robot)
    with RunLock(journal_path):
        state = _open_journal(journal_path, info, robot, rsha, opts.resume)
        board = Board(link, robot)
        hello = board.connect(configure=opts.configure)
        _check_board_rate(info, hello.max_setpoint_hz)
        axis = robot.drive.platform is not None  # a motorised axis follows the program
        if axis and opts.manual_platform:
            raise RunError("--manual-platform: the robot file has a motorised platform axis "
                           "([drive.platform]); the runner drives it")
        manual = False if axis else (opts.manual_platform if opts.manual_platform is not None
                                     else not is_sim_link(link))
        fw = f"{hello.fw_major}.{hello.fw_minor}.{hello.fw_patch}"
        ident = RunIdentity(program_sha256=info.sha256, robot_sha256=rsha,
                            firmware_version=fw, n_tendons=robot.n_tendons,
                            program_path=str(Path(program_path)))
        journal = Journal.open(journal_path, ident) if opts.resume else Journal.create(
            journal_path, ident)
        board.start_io()
        try:
            session = Session(info, robot, board, journal, opts, progress, control, manual)
            session.state_at_open = state
            return _run(session, fw, axis)
        finally:
            board.stop_io()
            journal.close()


def _run(session: Session, fw: str, axis: bool) -> RunSummary:
    """The sessions of one call, and what is written whatever way it ends."""
    journal = session.journal
    board = session.board
    try:
        journal.set_meta("n_setpoints", str(session.info.n_setpoints))
        journal.set_meta("runner_pid", str(os.getpid()))
        hr = board.first_hello
        boot = "" if hr is None else (
            f", last reset {', '.join(reset_cause_names(hr.reset_cause))}"
            + (", configured now" if board.configured_it else ""))
        queue = board.hello.queue_capacity if board.hello else 0
        kind = ("manual" if session.manual_platform
                else "motorised" if axis else "motorised (sim)")
        session.event("reconnect" if session.options.resume else "start",
                      f"firmware {fw}, queue {queue}, {kind} platform{boot}")
        for w in board.warnings:  # a minor-version mismatch: reported, not refused
            session.event("warning", w)
            session.report(f"warning: {w}")
        session.set_state("running")
        return _sessions(session)
    except JournalWriteError as e:
        raise _stop_outside(session, f"a journal write that failed ({e})") from e
    except BaseException:
        _unclaim(session)
        raise
    finally:
        try:
            session.flush()
            journal.set_meta("runner_pid", "")
        except JournalWriteError:
            pass


def _unclaim(session: Session) -> None:
    """A run that ends in an error before this call sent a set-point leaves its journal as
    it was (a new run: ``stopped``), never ``running``: it did not run."""
    if session.sent_hi_index >= 0:
        return
    try:
        if session.journal.state() == "running":
            before = session.state_at_open
            session.journal.set_state("stopped" if before in ("new", "running") else before)
    except (JournalError, OSError):
        pass


def _stop_outside(session: Session, why: str) -> RunStoppedError:
    """A stop in order outside the stream (nothing is in flight): the board settled (held,
    then idle), the state ``stopped`` where it can be written."""
    held = True
    try:
        settle(session)
    except (*LINK_ERRORS, RunError):
        held = False
    written = True
    try:
        session.flush()
        session.event("stop", why)
        session.set_state("stopped")
    except JournalWriteError:
        written = False
    return RunStoppedError(
        f"stopped on {why} after set-point {session.last_row}"
        + (": the board holds where it stopped" if held else "")
        + f" (journal {session.journal.path}"
        + ("" if written else ", its state could not be written") + "); continue with --resume",
        [], session.last_row)


def _check_board_rate(info: ProgramInfo, board_hz: int) -> None:
    """The program's peak set-point rate against the rate the board says it carries."""
    if board_hz and info.peak_setpoint_hz > board_hz * (1 + 1e-9):
        raise RunError(
            f"{info.path}: {info.peak_setpoint_hz:.1f} set-points/s over {RATE_WINDOW} "
            f"set-points, more than the {board_hz} set-points/s this board carries beside its "
            f"1 kHz loop (its HELLO): plan it with a longer set-point period")


def _sessions(session: Session) -> RunSummary:
    """Sessions until the run ends: a lost link that comes back starts the next one; at most
    :data:`MAX_RESTARTS` of them in a row without a new row applied."""
    stalled = 0
    first = True
    while True:
        before = session.last_row
        try:
            return _session(session, reconcile_first=session.options.resume or not first)
        except _Restart:
            first = False
            stalled = 0 if session.last_row > before else stalled + 1
            if stalled > MAX_RESTARTS:
                session.set_state("faulted")
                raise RunFaultError(
                    f"the link failed {stalled} times in a row without a set-point applied "
                    f"(after set-point {session.last_row}): stopped; continue with --resume",
                    [], session.last_row) from None


def _session(session: Session, reconcile_first: bool) -> RunSummary:
    """One session: the board settled and its record checked (and reconciled), the faults
    cleared, the hose's position checked, the approach, the stream to the end."""
    session.sessions += 1
    try:
        r = settle(session)
        if reconcile_first and check_record(session, r):
            reconcile(session, r)
        session.configured_at_connect = False  # this connect's configuring is accounted for
        next_row = session.last_row + 1
        if next_row >= session.info.n_setpoints:
            session.set_state("done")
            session.event("done", "every set-point was already applied")
            return session.summary("done", "every set-point was already applied")
        r = clear_faults(session, r)
        speed = check_position(session, r)
        baseline = r.last_applied_index
        session.stats0 = session.board.stats(restart_max=True)  # the board's record from here
        session.last_sample = session.sample(r)
        items, layer = _items(session, r, next_row, speed)
        session.report(f"streaming from set-point {next_row}")
        aborted = Stream(session, items, baseline, layer).run()
    except WatchdogTripped:
        raise _Restart from None
    except LINK_ERRORS as exc:
        reconnect(session, exc)
        raise _Restart from exc
    if aborted is not None:
        return aborted
    session.flush()
    session.board.request(Abort())  # the program is done: idle, its index rule ends
    session.event("done", f"{session.info.n_setpoints} set-points")
    session.set_state("done")
    session.report("done")
    return session.summary("done")


def _items(session: Session, r: object, next_row: int, speed: float
           ) -> tuple[Iterator[Item], int]:
    """The session's set-points (the approach, with the priming of a new run, then the
    program from ``next_row``, with the session's gap before the program) and the layer of
    the last row applied before it (-1: none)."""
    rows = program_rows(session.info.path, next_row, session.robot, session.map,
                        session.options.chunk_rows, t0_ms=0)
    first = next(rows)
    prime_ms, prime_permille = priming(session, next_row)
    appr = approach(session, r, first.counts, first.platform_steps,  # type: ignore[arg-type]
                    prime_ms, prime_permille, speed)
    t0 = session_t0_ms(session, first.t_s, appr.span_ms)
    session.t0_ms = t0
    first.t_ms += t0
    lead = appr.items(first)
    prime_at(session, lead, first)
    session.approach_n += len(lead) - 2  # the priming's or the settle's two
    d = int(np.max(np.abs(np.asarray(first.counts) - np.asarray(
        r.encoder_counts[:session.map.n_tendons]))))  # type: ignore[attr-defined]
    move_s = (lead[-3].t_ms - lead[0].t_ms) / 1000 if len(lead) > 2 else 0.0
    tail = "priming" if prime_ms > 0 else "held to settle"
    session.event("approach", f"{len(lead)} set-points to set-point {next_row} ({d} counts, "
                              f"{move_s:.2f} s"
                              + (f", at {100 * speed:.0f} % speed" if speed < 1 else "")
                              + f"; then {(lead[-1].t_ms - lead[-3].t_ms) / 1000:.2f} s "
                              f"{tail})")
    last = session.journal.last_platform()
    layer = -1 if last is None else last[0]
    if session.manual_platform:
        z = last[1] if last is not None and np.isfinite(last[1]) else (
            float(first.platform_w[2]) if first.platform_w is not None else 0.0)
        session.platform_z_m = z

    def items() -> Iterator[Item]:
        yield from lead
        yield first
        for it in rows:
            it.t_ms += t0
            yield it

    return items(), layer
