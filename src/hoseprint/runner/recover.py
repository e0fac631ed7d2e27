"""Recovery from a fresh truth: the board stopped, its record read, checked and journaled.

Every session (a start, a resume, a restart after a lost link) begins here, never from what
the host believed before: :func:`settle` stops the board if it is still running (``HOLD``,
then the status until its clock has stopped; ``ABORT`` only then), so that its
``last_applied_index`` can no longer move; :func:`check_record` refuses a board whose record
of this run is gone (it reset, or ran another job) while rows it may have applied are
unjournaled; :func:`reconcile` journals the rows it applied that the journal lacks;
:func:`check_position` refuses a hose that moved since the last applied row. A lost link is
:func:`reconnect`'s: the port closed and opened again, ``HELLO``, each attempt reported,
within ``reconnect_s``. ``docs/runner.md``, "Recovery".
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from hoseprint.drive.client.board import BoardError, FirmwareMismatchError
from hoseprint.drive.link import LinkError, reopen_link
from hoseprint.drive.protocol.messages import Abort, Hold, Nak, StatusReply
from hoseprint.drive.protocol.wire import ProtocolError, State, StatusFlag, reset_cause_names
from hoseprint.runner.options import (
    BoardResetError,
    HoseMovedError,
    LinkLostError,
    RunError,
    RunStoppedError,
    board_index,
    row_of_board_index,
)
from hoseprint.runner.session import Item, Session, program_rows

__all__ = ["LINK_ERRORS", "check_position", "check_record", "reconcile", "reconnect",
           "settle"]

_NONE = StatusReply.NONE_APPLIED

#: What a failing link raises through the board client.
LINK_ERRORS = (BoardError, LinkError, ProtocolError, OSError)


def _stopped(st: StatusReply) -> bool:
    return st.state != State.RUNNING and not st.flags & StatusFlag.STOPPING


def settle(session: Session) -> StatusReply:
    """The board's truth once it has stopped: ``HOLD`` a board still running (its clock
    slows to a stop along the path, set-points still applied meanwhile), the status until it
    holds (or a fault's stop along the path is over), ``ABORT`` a holding board (the idle
    board holds where it stopped; nothing more can be applied), until the encoders are
    still; that status.

    Raises
    ------
    RunError
        The board refused ``HOLD`` or did not stop within the hold's bound.
    """
    board = session.board
    st = session.status()
    if st.state == State.RUNNING and not st.flags & StatusFlag.STOPPING:
        a = board.request(Hold())
        if isinstance(a, Nak):
            raise RunError(f"the board refused HOLD ({a!r}) while running")
        st = session.status()
    deadline = session.link.now() + session.hold_bound_s
    while not _stopped(st):
        if session.link.now() > deadline:
            raise RunError(f"the board did not stop within {session.hold_bound_s:.1f} s of "
                           f"HOLD (state {State(st.state).name.lower()})")
        board.service(0.005)
        st = session.status()
    if st.state == State.HOLDING:
        board.request(Abort())  # the clock has stopped: the queue can go
        st = session.status()
    return _still(session, st)


def _still(session: Session, st: StatusReply, tol_counts: int = 1) -> StatusReply:
    """Status polls until the encoders move at most ``tol_counts`` between two (at most
    1 s of the link's clock): the hose has come to rest at the held target."""
    n = session.map.n_tendons
    deadline = session.link.now() + 1.0
    prev = np.asarray(st.encoder_counts[:n])
    while session.link.now() < deadline:
        session.board.service(0.02)
        st = session.status()
        now = np.asarray(st.encoder_counts[:n])
        if int(np.max(np.abs(now - prev))) <= tol_counts:
            break
        prev = now
    return st


def _uncertain_rows(session: Session) -> tuple[int, int] | None:
    """The rows after the journal's last that the board may have applied unjournaled
    (``(first, last)``), None when none can be: this call has sent nothing past the last
    row it saw applied, and the journal was left in a state written after the board
    stopped (any but ``running``), with no such rows noted by an earlier refusal (the
    journal's ``uncertain_rows``)."""
    j = session.last_row
    hello = session.board.hello
    limit = session.options.flush_rows + 2 * (hello.queue_capacity if hello else 64) + 16
    noted = session.journal.meta().get("uncertain_rows", "")
    if noted:
        a, b = (int(v) for v in noted.split(","))
        return (a, b)
    if session.sent_hi_index >= 0:  # this call streamed: it knows what it sent
        hi = row_of_board_index(session.sent_hi_index)
        return (j + 1, hi) if hi > j else None
    if session.state_at_open != "running":
        return None
    return (j + 1, min(session.info.n_setpoints - 1, j + limit))


def check_record(session: Session, r: StatusReply) -> bool:
    """Whether the board's record of applied set-points is this run's (True: reconcile from
    it). A board that reset (the connect this session follows had to configure it, or its
    applied index is gone) or ran another job since (its index below this run's last row)
    has lost it; a board this call configured at an earlier connect, and has streamed to
    since, has not (a session after a ``WATCHDOG`` trip). A lost record is journaled
    (``reset``) and the run goes on after the journal's last row when no row is uncertain,
    or when the operator confirmed (``confirm_reset``); False then.

    Raises
    ------
    BoardResetError
        The record is gone and rows after the journal's last may have been applied.
    """
    j = session.last_row
    index = r.last_applied_index
    board = session.board
    configured = session.configured_at_connect
    reset = configured or (index == _NONE and j >= 0)
    other = not reset and j >= 0 and index < board_index(j)
    if not reset and not other:
        return True
    hello = board.first_hello
    if reset:
        causes = ", ".join(reset_cause_names(hello.reset_cause if hello else 0))
        what = (f"the board reset (reset cause {causes}, up {r.board_ms / 1000:.1f} s"
                + (", unconfigured" if configured else "") + ")")
    else:
        what = (f"the board ran another job since (its last applied index {index} is below "
                f"this run's set-point {j}, index {board_index(j)})")
    rows = _uncertain_rows(session)
    if rows is not None and not session.options.confirm_reset:
        session.event("reset", f"{what}; refused: set-points {rows[0]}…{rows[1]} may have been "
                               f"applied unjournaled")
        session.journal.set_meta("uncertain_rows", f"{rows[0]},{rows[1]}")  # until confirmed
        session.set_state("faulted")
        raise BoardResetError(
            f"{what}: its record of the set-points it applied is gone, and set-points "
            f"{rows[0]}…{rows[1]} of this run may have been applied after the journal's last "
            f"({j}). Look at the print; to go on after set-point {j} (those rows print "
            f"again where they were applied), resume with --resume --confirm-reset; or "
            f"start a new journal", [], j)
    how = ("confirmed by the operator (--confirm-reset)" if rows is not None
           else "no set-point of this run was unjournaled")
    session.event("reset", f"{what}; {how}: the run goes on after set-point {j}")
    session.journal.set_meta("uncertain_rows", "")
    session.report(f"{what}: {how}")
    return False


def reconcile(session: Session, r: StatusReply) -> None:
    """Journal the rows the board applied that the journal lacks (the host was killed, or
    the link lost, before it wrote them), from the board's report (``reconcile`` event).

    Raises
    ------
    RunError
        The board reports more than this run can have left unjournaled, or past the
        program's end: it ran another job since.
    """
    index = r.last_applied_index
    j = session.journal.last_row()
    if index == _NONE:
        return
    p = row_of_board_index(index)
    if p <= j:
        return
    hello = session.board.hello
    limit = session.options.flush_rows + 2 * (hello.queue_capacity if hello else 64) + 16
    if session.sent_hi_index >= 0:  # this call streamed: the board cannot be past its sends
        ours = index <= session.sent_hi_index
        bound = f"the highest index this run sent is {session.sent_hi_index}"
    else:
        ours = p - j <= limit
        bound = f"more than this run can have left unjournaled ({limit} set-points)"
    if p >= session.info.n_setpoints or not ours:
        session.set_state("faulted")
        raise BoardResetError(
            f"the board reports set-point {p} applied (index {index}) and the journal ends at "
            f"{j}: {bound}; the board ran another job since (start a new journal)", [], j)
    enc = session.lengths(r)
    last = session.journal.last_measured()
    items = list(_take_rows(session, j + 1, p))
    for it in items:
        if last is None or items[-1].t_s <= last[0]:
            w = 1.0
        else:
            w = (it.t_s - last[0]) / (items[-1].t_s - last[0])
        measured = enc if last is None else last[1] + w * (enc - last[1])
        session.buffer.append((it, measured, r.pressure_mbar / 1000.0, time.time()))
        session.layer, session.t_s, session.flow = it.layer, it.t_s, it.flow_lpm
    session.reconciled += len(items)
    session.last_row = p
    session.flush()
    session.event("reconcile", f"{len(items)} set-points {j + 1}…{p} applied by the board "
                               f"(last_applied_index {index}) after the journal's last write: "
                               f"journaled from its report")


def _take_rows(session: Session, a: int, b: int) -> Iterator[Item]:
    for it in program_rows(session.info.path, a, session.robot, session.map,
                           session.options.chunk_rows):
        if it.row > b:
            return
        yield it


def check_position(session: Session, r: StatusReply) -> float:
    """The approach's speed (1, or ``slow_approach`` once a moved hose was confirmed): the
    encoders against the lengths of the last set-point the board applied (this call's, an
    approach's too; else the journal's last row), where it held the hose, within
    ``position_tol_m`` per tendon.

    Raises
    ------
    HoseMovedError
        Farther, without ``confirm_moved`` (how far, which tendon, and what to do).
    """
    last = session.journal.last_commanded()
    if last is None:
        return 1.0
    row, want_m = last
    if session.last_applied_counts is not None:  # in this call: the very set-point held
        want_m = session.map.counts_to_lengths(np.asarray(session.last_applied_counts,
                                                          dtype=np.int64))
    have_m = session.lengths(r)
    off = np.abs(have_m - want_m)
    k = int(np.argmax(off))
    tol = session.options.position_tol_m
    if off[k] <= tol:
        return 1.0
    what = (f"the hose moved since set-point {row}: tendon {k + 1} is {off[k] * 1000:.1f} mm "
            f"from its length there (the tolerance is {tol * 1000:.1f} mm)")
    if session.options.confirm_moved:
        f = session.options.slow_approach
        session.event("moved", f"{what}; confirmed by the operator (--confirm-moved): the "
                               f"approach runs at {100 * f:.0f} % of its speed")
        session.report(f"{what}: confirmed, a slow approach")
        return f
    session.event("moved", f"{what}; refused")
    session.set_state("faulted")
    raise HoseMovedError(
        f"{what}: look at the hose and the print, then continue with --resume "
        f"--confirm-moved (the approach from where it is then runs at "
        f"{100 * session.options.slow_approach:.0f} % of its speed)", [], row)


def reconnect(session: Session, exc: BaseException) -> None:
    """The link failed: journal what is known, then close and open the port again (where the
    link has one) and ``HELLO``, every ``reconnect_every_s`` until it answers or
    ``reconnect_s`` has passed, each attempt reported; the caller starts a new session (which
    settles the board first).

    Raises
    ------
    LinkLostError
        Not back within ``reconnect_s`` (the board holds on its watchdog).
    RunStoppedError
        A stop was asked for meanwhile (a signal).
    FirmwareMismatchError, ConfigMismatchError
        What came back is not this run's board.
    """
    opts = session.options
    board = session.board
    session.flush()
    session.event("disconnect", " ".join(str(exc).split()))
    session.report(f"link lost: {' '.join(str(exc).split())}; reconnecting (at most "
                   f"{opts.reconnect_s:g} s)")
    start = time.monotonic()
    attempt = 0
    while True:
        why = session.stop_requested()
        if why is not None:
            session.event("stop", f"{why} while reconnecting")
            session.set_state("stopped")
            raise RunStoppedError(f"stopped on {why} while reconnecting after set-point "
                                  f"{session.last_row} (journal {session.journal.path}; "
                                  f"continue with --resume)", [], session.last_row)
        attempt += 1
        board.stop_io()
        try:
            reopened = reopen_link(board.link)
            board.connect()
            session.configured_at_connect = board.configured_it
            board.start_io()
        except FirmwareMismatchError:
            raise
        except LINK_ERRORS as e:
            elapsed = time.monotonic() - start
            session.report(f"reconnect attempt {attempt} failed after {elapsed:.1f} s of "
                           f"{opts.reconnect_s:g}: {' '.join(str(e).split())}")
            if elapsed >= opts.reconnect_s:
                session.event("disconnect", f"not back after {attempt} attempts in "
                                            f"{elapsed:.1f} s: {' '.join(str(e).split())}")
                session.set_state("faulted")
                raise LinkLostError(
                    f"the link was lost after set-point {session.last_row} and did not come "
                    f"back within {opts.reconnect_s:g} s ({attempt} attempts; last: "
                    f"{' '.join(str(e).split())}); the board holds on its watchdog; continue "
                    f"with --resume when it is back", [], session.last_row) from e
            time.sleep(min(opts.reconnect_every_s, max(0.0, opts.reconnect_s - elapsed)))
            continue
        session.reconnects += 1
        hr = board.first_hello
        session.event("reconnect", f"attempt {attempt}" + (", the port reopened" if reopened
                                                            else "")
                      + (f"; reset cause {', '.join(reset_cause_names(hr.reset_cause))}"
                         if hr is not None else ""))
        session.report(f"link back after {attempt} attempt{'s' if attempt > 1 else ''}: the "
                       f"board is settled and read before the run goes on")
        return

