"""The streaming loop of one session: look-ahead, requests, status polls, platform waits.

:class:`Stream` sends the session's items (an approach, then the program's rows) with a
look-ahead bounded by the board's queue, takes pause / resume / abort / stop requests between
frames, polls ``STATUS`` for the applied index and journals what was applied, and holds for
a manual platform's moves. Its :class:`Phase` is ``streaming``, ``paused`` (``HOLD``) or
``platform_wait`` (``HOLD`` until the operator has moved the platform). A stop (a signal, a
journal that cannot be written) holds the board, journals what it applied where it can and
raises :class:`~hoseprint.runner.options.RunStoppedError`. ``docs/runner.md``.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Iterator
from typing import NoReturn

import numpy as np

from hoseprint.drive.client.board import BoardError
from hoseprint.drive.protocol.messages import Abort, Ack, Hold, Nak, Run, StatusReply
from hoseprint.drive.protocol.wire import AckCode, Fault, NakReason, State, StatusFlag
from hoseprint.runner.journal import JournalWriteError
from hoseprint.runner.options import RunError, RunStoppedError, RunSummary
from hoseprint.runner.platform import PlatformMove, platform_move
from hoseprint.runner.session import Item, Session

__all__ = ["Phase", "Stream", "WatchdogTripped"]

_NONE = StatusReply.NONE_APPLIED
_WRAP_MS = 0xFFFFFFFF


class WatchdogTripped(Exception):
    """The board latched only ``WATCHDOG`` while the link was up (200 ms without a frame it
    could read: a bad patch of line). It stopped along the path and holds; what it applied
    is journaled; the caller starts a new session, which clears it and goes on."""


class Phase(enum.Enum):
    """What the stream is doing between frames."""

    STREAMING = "streaming"
    PAUSED = "paused"  # HOLD on request; set-points keep filling the look-ahead
    PLATFORM_WAIT = "platform_wait"  # HOLD before a layer whose manual platform moves


class Stream:
    """The streaming of one session's items, from the first ``RUN`` to the end, an abort, a
    fault, a stop or a lost link.

    Parameters
    ----------
    session
        The session (its board is connected, idle and at ``baseline``).
    items
        The set-points to send, in index order: the approach, then the program's rows.
    baseline
        The board's ``last_applied_index`` before the first of them (its report moves off it
        once this session's set-points are applied).
    layer
        The layer of the last row applied before this session (-1: none): a manual platform
        is asked to move before a row of another layer.
    """

    def __init__(self, session: Session, items: Iterator[Item], baseline: int,
                 layer: int = -1) -> None:
        self.session = session
        self.board = session.board
        self.baseline = baseline
        self.phase = Phase.STREAMING
        self._items = items
        self.held: Item | None = None  # taken from ``items``, not sent yet
        self.pending: deque[Item] = deque()  # sent, not yet seen applied
        self.exhausted = False  # every item was sent
        self.ran = False  # RUN was sent
        self.seen = False  # the board's applied index moved off the baseline
        self.gate: PlatformMove | None = None  # a manual platform move before ``held``
        self.layer = layer  # the layer of the last program row sent (or applied before)
        self.passed = -1  # the row after a platform wait (let through once)
        hello = self.board.hello
        assert hello is not None
        self.lookahead = session.options.lookahead or hello.queue_capacity
        self.period_s = 1.0 / session.options.status_hz
        self.last_poll = -math.inf

    # -- the loop ------------------------------------------------------------------------
    def run(self) -> RunSummary | None:
        """Stream until every item is applied (None) or an abort (its summary).

        Raises
        ------
        RunFaultError
            A latched fault (journaled once the board stopped, state ``faulted``).
        RunStoppedError
            A stop was asked for (a signal), or the journal could not be written: the board
            was held first.
        RunError
            A refused set-point, ``HOLD`` or ``RUN``.
        BoardError, LinkError, ProtocolError, OSError
            The link failed, or the board reset (the caller reconnects).
        """
        try:
            return self._loop()
        except JournalWriteError as e:
            raise self._stop(f"a journal write that failed ({e})", journal_ok=False) from e

    def _loop(self) -> RunSummary | None:
        while True:
            now = self.session.link.now()
            poll = now - self.last_poll >= self.period_s
            for cmd in self.session.requests(journal=poll):
                summary = self._obey(cmd)
                if summary is not None:
                    return summary
            self._fill()
            self._check_answers()
            if not self.ran and self.pending and self.phase is not Phase.PAUSED:
                self._run()
                self.ran = True
            if not poll:
                self.board.service(0.002)
                continue
            self.last_poll = now
            if self._poll():
                return None

    def _obey(self, cmd: str) -> RunSummary | None:
        """Carry out one request; the summary when it aborts the run."""
        s = self.session
        if cmd.startswith("stop:"):
            raise self._stop(cmd[5:])
        if cmd == "interrupt":
            cmd = "abort" if self.phase is not Phase.STREAMING else "pause"
        if cmd == "abort":
            return self._abort()
        if cmd == "pause" and self.phase is Phase.STREAMING:
            self.phase = Phase.PAUSED
            s.pauses += 1
            if self.ran:
                self._take_applied(self._hold("pause", f"after set-point {s.last_row}"))
                s.flush()
            else:
                s.event("pause", "before RUN")
            s.set_state("paused")
            s.report(f"paused after set-point {s.last_row} (HOLD): resume with "
                     f"`hoseprint job resume --journal {s.journal.path}`")
        elif cmd == "resume" and self.phase is not Phase.STREAMING:
            detail = f"after set-point {s.last_row}"
            if self.phase is Phase.PLATFORM_WAIT:
                self.passed = self.held.row if self.held is not None else -1
                if self.gate is not None:  # what the operator confirmed
                    s.platform_z_m = self.gate.to_z_m
                    detail += (f": the operator moved the platform to z {self.gate.to_z_m:.4f} "
                               f"m for layer {self.gate.layer}")
                self.gate = None
            self.phase = Phase.STREAMING
            if self.ran:
                self._run()
            s.event("resume", detail)
            s.set_state("running")
            s.report("resumed")
        return None

    def _abort(self) -> RunSummary:
        s = self.session
        a = self.board.request(Abort())
        self._take_applied(s.status())
        s.flush()
        s.event("abort", f"after set-point {s.last_row}")
        s.set_state("aborted")
        msg = f"aborted after set-point {s.last_row} of {s.info.n_setpoints - 1}: continue with " \
              f"--resume"
        if not isinstance(a, Ack):
            msg += f" (ABORT answered {a!r})"
        s.report(msg)
        return s.summary("aborted", msg)

    def _stop(self, why: str, journal_ok: bool = True) -> RunStoppedError:
        """A stop in order: ``HOLD`` (the board slows along the path and holds), the rows it
        applied journaled, ``ABORT`` (the idle board holds), event ``stop`` and state
        ``stopped`` where the journal can still be written; the error to raise."""
        s = self.session
        held = False
        try:
            st = self._hold_quietly() if self.ran else s.status()
            self._take_applied(st)
            self.board.request(Abort())
            held = True
        except (BoardError, RunError, OSError) as e:
            why += f"; the board could not be held ({' '.join(str(e).split())}): it holds on "
            why += "its watchdog"
        written = True
        try:
            s.flush()
            s.event("stop", why)
            s.set_state("stopped")
        except JournalWriteError:
            written = False
        state = "state stopped" if written else "its state could not be written; the resume " \
                                                "reconciles from the board"
        msg = (f"stopped on {why} after set-point {s.last_row} of {s.info.n_setpoints - 1}"
               + (": the board holds where it stopped" if held else "")
               + f" (journal {s.journal.path}, {state}); continue with --resume")
        try:
            s.report()  # the state; the message is the error's, said once by its catcher
        except JournalWriteError:
            pass
        return RunStoppedError(msg, [], s.last_row)

    # -- sending -------------------------------------------------------------------------
    def _fill(self) -> None:
        """Keep the look-ahead full, never past the board's queue; stop before a row whose
        manual platform move the operator has to make first."""
        s = self.session
        while (not self.exhausted and len(self.pending) < self.lookahead
               and self.phase is not Phase.PLATFORM_WAIT):
            it = self.held if self.held is not None else next(self._items, None)
            self.held = None
            if it is None:
                self.exhausted = True
                return
            if self.gate is None and it.row >= 0 and it.row != self.passed:
                self.gate = self._platform_move(it)
            if it.row >= 0 and s.manual_platform and it.platform_w is not None \
                    and self.gate is None:
                # a manual platform is where the operator put it: journal that height
                it.platform_w = np.array([it.platform_w[0], it.platform_w[1], s.platform_z_m])
            if self.gate is not None or not self.board.send_setpoint(it.setpoint()):
                self.held = it
                return
            s.sent_hi_index = max(s.sent_hi_index, it.board_index)
            self.pending.append(it)
            if it.row >= 0:
                self.layer = it.layer

    def _platform_move(self, it: Item) -> PlatformMove | None:
        """The manual platform move before row ``it``: at a row of another layer, the whole
        change from where the platform is to where the layer prints (its first printing
        row's height, ``ProgramInfo.layer_print_z_m``), even when the program ramps it up
        over the layer's first rows (None: none, or a motorised axis)."""
        s = self.session
        if not s.manual_platform or self.layer < 0 or it.layer == self.layer:
            return None
        z = s.info.layer_print_z_m.get(it.layer, float(it.platform_w[2])
                                       if it.platform_w is not None else s.platform_z_m)
        return platform_move(self.layer, s.platform_z_m, it.layer, z)

    def _check_answers(self) -> None:
        """Stop at a refused set-point: a fault, or a refusal the program check missed; a
        board that says it is not configured has reset (the caller reconnects)."""
        s = self.session
        answers = self.board.take_setpoint_answers()
        self._check_indices(None)
        for index, answer in answers.items():
            if not isinstance(answer, Nak):
                continue
            if answer.reason == NakReason.NOT_CONFIGURED:
                raise BoardError(f"the board answered set-point index {index} NOT_CONFIGURED: "
                                 f"it has reset")
            st = s.status()
            self._take_applied(st)
            if st.faults == Fault.WATCHDOG:  # as a status poll sees it: a restart
                self._watchdog_tripped(st, f"(set-point index {index} refused NAK FAULTED)")
            if st.faults:
                raise self._faulted(st, f"(set-point index {index} refused)")
            s.flush()
            s.set_state("faulted")
            raise RunError(f"the board refused set-point index {index} (NAK "
                           f"{NakReason(answer.reason).name}) after set-point {s.last_row}")

    def _run(self) -> None:
        """``RUN`` (start, or resume after a ``HOLD``)."""
        s = self.session
        a = self.board.request(Run())
        if isinstance(a, Ack) and a.code == AckCode.DUPLICATE:
            st = s.status()  # a resend after a lost answer: did it start?
            if st.state not in (State.RUNNING,):
                a = Nak(a.seq, NakReason.FAULTED if st.faults else NakReason.NOT_CONFIGURED)
        if isinstance(a, Nak):
            st = s.status()
            if st.faults:
                raise self._faulted(st, "at RUN")
            raise RunError(f"the board refused RUN (NAK {NakReason(a.reason).name})")

    def _hold(self, kind: str, detail: str) -> StatusReply:
        """``HOLD``, its event, and the status once the board holds (its state is ``running``
        while the clock slows, set-points still being applied); the caller journals what was
        applied, then the state ``paused`` (so that a paused journal holds every row the
        board applied)."""
        st = self._hold_quietly()
        self.session.event(kind, detail)
        return st

    def _hold_quietly(self) -> StatusReply:
        s = self.session
        a = self.board.request(Hold())
        if isinstance(a, Nak):
            raise RunError(f"the board refused HOLD ({a!r})")
        return self._until_stopped(s.status())

    def _until_stopped(self, st: StatusReply) -> StatusReply:
        """Status polls, taking what is applied, until the board's clock has stopped (a
        ``HOLD``, or a fault's stop along the path), within the hold's bound."""
        s = self.session
        deadline = s.link.now() + s.hold_bound_s
        while ((st.state == State.RUNNING or st.flags & StatusFlag.STOPPING)
               and s.link.now() < deadline):
            self._take_applied(st)
            self.board.service(0.005)
            st = s.status()
        return st

    # -- status ----------------------------------------------------------------------------
    def _poll(self) -> bool:
        """One status poll: journal what was applied, stop at a fault, hold for a manual
        platform move; True when every item was applied."""
        s = self.session
        prev = s.last_sample
        st = s.status()
        if prev is not None and _clock_went_back(prev.board_ms, st.board_ms):
            raise BoardError(f"the board's clock went back from {prev.board_ms:.0f} ms to "
                             f"{st.board_ms} ms: it has reset")
        self._check_indices(st)
        self._take_applied(st)
        if st.faults == Fault.WATCHDOG:
            self._watchdog_tripped(st)
        if st.faults:
            raise self._faulted(st, "while running")
        self._watch_underrun(st, self.ran and self.phase is Phase.STREAMING
                             and self.gate is None and not self.exhausted)
        self._watch_tension(st)
        if s.flush_due():
            s.flush()
        if (self.gate is not None and self.phase is not Phase.PLATFORM_WAIT and not self.pending
                and self.ran):
            self.phase = Phase.PLATFORM_WAIT
            s.platform_waits += 1
            s.flush()
            text = self.gate.text()
            self._hold("platform_wait", text)
            s.set_state("paused")
            s.report(text)
            return False
        if self.exhausted and not self.pending:
            return True
        s.report()
        return False

    def _watchdog_tripped(self, st: StatusReply, seen: str = "") -> NoReturn:
        """Only ``WATCHDOG`` latched, seen by a status poll or through a refused set-point
        (``seen``): the rows the board applies while it stops along the path taken and
        journaled, the event; :class:`WatchdogTripped` (the next session clears it)."""
        s = self.session
        st = self._until_stopped(st)
        self._take_applied(st)
        s.flush()
        s.event("fault", "WATCHDOG while the link was up" + (f" {seen}" if seen else "")
                + " (the board heard no frame it could read for its watchdog's time): it "
                  "held; the run goes on")
        raise WatchdogTripped

    def _faulted(self, st: StatusReply, where: str) -> Exception:
        """A fault: the rows the board applies while it stops along the path taken, then
        the fault journaled (a faulted journal holds every row the board applied)."""
        st = self._until_stopped(st)
        self._take_applied(st)
        return self.session.stop_faulted(st.faults, where)

    def _check_indices(self, st: StatusReply | None) -> None:
        """Index sanity (``docs/runner.md``): a ``DUPLICATE`` for an index this session sent
        once, or a board that reports an index applied past the highest it was sent, stops
        the run."""
        board = self.board
        if board.unexpected_duplicates:
            i = board.unexpected_duplicates[0]
            raise self.session.stop_index(
                f"the board answered DUPLICATE to set-point index {i}, which this session sent "
                f"once: it holds a higher index than the host sent (another job, or a "
                f"corrupted index)")
        if st is not None:
            b = st.last_applied_index
            if b != _NONE and b != self.baseline and b > board.highest_sent:
                raise self.session.stop_index(
                    f"the board reports set-point index {b} applied, the host sent at most "
                    f"{board.highest_sent}: the board is ahead of the host")

    def _watch_underrun(self, st: StatusReply, streaming: bool) -> None:
        """An underrun the board reports (it slowed along the path and holds for want of
        set-points): journaled and reported once per episode; the run goes on as they come."""
        s = self.session
        under = bool(st.flags & StatusFlag.UNDERRUN) and streaming
        if under and not s.in_underrun:
            msg = (f"underrun after set-point {s.last_row}: the board ran out of set-points, "
                   f"slowed along the path and holds; going on as they arrive")
            s.event("underrun", msg)
            s.report(msg)
        s.in_underrun = under

    def _watch_tension(self, st: StatusReply) -> None:
        """The board's ``TENSION`` flag (a tension estimate at or over ``tension_limit_N``:
        the hose near what the motors hold while the board holds): journaled and reported
        once per episode, naming the tendon and the estimate; a report, not a stop
        (``docs/safety.md``, "Tension")."""
        s = self.session
        over = bool(st.flags & StatusFlag.TENSION)
        if over and not s.in_over_tension:
            tensions = st.tension_n or (0,)
            i = max(range(len(tensions)), key=tensions.__getitem__)
            d = s.robot.drive
            limit = d.hold_tension_N if d.tension_limit_N is None else d.tension_limit_N
            msg = (f"tension after set-point {s.last_row}: the board estimates {tensions[i]} N "
                   f"on tendon {i + 1}, at or over [drive] tension_limit_N ({limit:.0f} N): "
                   f"the hose is near what the motors hold; going on")
            s.event("tension", msg)
            s.report(msg)
        s.in_over_tension = over

    def _take_applied(self, st: StatusReply) -> None:
        """Take the set-points the board reports applied off the look-ahead, their measured
        lengths and pressure interpolated between the last two status samples at the board
        time the set-point was applied (the job clock runs with the board's from the earlier
        sample until it reaches the set-point's ``t_ms``; it may stop after that, at an
        underrun or a hold)."""
        s = self.session
        self.seen = self.seen or st.last_applied_index != self.baseline
        index = st.last_applied_index
        cur = s.sample(st)
        prev = s.last_sample or cur
        if self.seen and index != _NONE:
            while self.pending and self.pending[0].board_index <= index:
                it = self.pending.popleft()
                s.last_applied_counts = it.counts  # where the board holds the hose now
                if it.row < 0:
                    continue
                span = cur.board_ms - prev.board_ms
                w = 1.0 if span <= 0 else min(1.0, max(0.0, (it.t_ms - prev.job_ms) / span))
                measured = prev.lengths_m + w * (cur.lengths_m - prev.lengths_m)
                pressure = prev.pressure_bar + w * (cur.pressure_bar - prev.pressure_bar)
                host = prev.host_s + w * (cur.host_s - prev.host_s)
                s.applied_row(it, measured, pressure, host)
        if self.seen and s.prime is not None:  # what the pump ran, by the board's clock
            s.prime.note(st)
        s.last_sample = cur


def _clock_went_back(prev_ms: float, now_ms: int) -> bool:
    """The board's millisecond clock is behind an earlier report by more than a second (not
    its 49.7-day wrap): it restarted."""
    return now_ms + 1000 < prev_ms and prev_ms - now_ms < _WRAP_MS - 86_400_000
