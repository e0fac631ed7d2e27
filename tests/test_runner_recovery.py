"""The runner against a real line and a real operator (issue 18), in process: links that come
back, boards that reset or ran another job, hoses that moved, a host that stalls, signals and
a disk that fills, a damaged journal. The judge is the board's own record
(``SimBoard.applied``: each new value of the core's ``last_applied_index``; a row applied
twice shows as its index twice), never the runner's."""

from __future__ import annotations

import collections
import sqlite3
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from hoseprint.drive.client.board import Board
from hoseprint.drive.protocol.wire import Cmd, Fault, State
from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.robot import Robot
from hoseprint.runner import (
    RunControl,
    RunFaultError,
    RunOptions,
    RunProgress,
    read_journal,
    run_program,
)
from hoseprint.runner.check import INDEX_STRIDE
from runner_links import Withhold as _Withhold
from runner_links import past_row as _past_row
from runner_programs import circle_program

FAST = RunOptions(manual_platform=False, prime=False)
RESUME = RunOptions(manual_platform=False, prime=False, resume=True)


def _rows_applied(board: SimBoard) -> list[int]:
    """Program rows in the order the board applied them (approach indices, and index 0 of
    another job's moves, left out)."""
    return [v // INDEX_STRIDE - 1 for v in board.applied if v % INDEX_STRIDE == 0 and v > 0]


def _exactly_once(board: SimBoard, m: int) -> None:
    rows = _rows_applied(board)
    twice = [r for r, n in collections.Counter(rows).items() if n > 1]
    assert not twice, f"rows applied twice by the board: {twice[:10]}"
    assert rows == list(range(m))


class _DeafLink:
    """A link whose board → host direction goes dead for ``span_s`` from ``at_s`` of link time
    (the host hears nothing; the board still hears the host, so its watchdog is fed), with a
    ``delay_s`` on every byte to the board after it (a real line's latency)."""

    def __init__(self, inner: SimLink, at_s: float, span_s: float, delay_s: float) -> None:
        self.inner = inner
        self.at_s, self.span_s, self.delay_s = at_s, span_s, delay_s
        self._q: collections.deque[tuple[float, bytes]] = collections.deque()

    def _deaf(self) -> bool:
        return self.at_s <= self.inner.now() < self.at_s + self.span_s

    def _release(self) -> None:
        while self._q and self._q[0][0] <= self.inner.now():
            self.inner.write(self._q.popleft()[1])

    def write(self, data: bytes) -> None:
        self._q.append((self.inner.now() + self.delay_s, data))
        self._release()

    def read(self, timeout_s: float) -> bytes:
        end = self.inner.now() + timeout_s
        out = b""
        while True:
            self._release()
            got = self.inner.read(0.001)  # one control period at a time
            if not self._deaf():
                out += got
            if out or self.inner.now() >= end - 1e-9:
                return out

    def now(self) -> float:
        return self.inner.now()

    def close(self) -> None:
        self.inner.close()


@pytest.fixture
def robot() -> Robot:
    return Robot.prototype()


def test_a_watchdog_trip_in_the_call_that_configured_the_board_is_not_a_reset(
        tmp_path: Path, robot: Robot) -> None:
    """A fresh board (unconfigured, as after power-up): the run configures it. Mid-run the
    host's frames are withheld for 0.4 s (twice the watchdog): the board latches WATCHDOG
    and holds, with its record intact. The next session must not take the configuring of
    this call's first connect for a reset (it refused, "the board reset ... unconfigured",
    asking for --confirm-reset): it clears WATCHDOG, reconciles and finishes, each row once
    by the board's own record."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=4.0)
    board = SimBoard(robot)
    assert board.state == State.IDLE
    link = _Withhold(SimLink(board, "max"), _past_row(board, 40), 0.4)
    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST)
    assert link.released
    m = len(prog.t_s)
    assert s.state == "done" and s.sessions == 2 and s.reconnects == 0
    assert [f for _, f in board.fault_events] == [int(Fault.WATCHDOG), 0]  # tripped, cleared
    _exactly_once(board, m)
    j = read_journal(tmp_path / "j.sqlite")
    np.testing.assert_array_equal(j.rows.row, np.arange(m))
    assert "reset" not in [e.kind for e in j.events]
    assert "configured now" in j.events[0].detail  # this call configured the board


def test_the_last_sessions_refusals_are_not_read_by_the_next_one(
        tmp_path: Path, robot: Robot) -> None:
    """The host's frames are withheld for 0.3 s from a set-point it sends past row 40 (a
    host stalled): the board latches WATCHDOG, then gets those set-points and refuses them
    (NAK FAULTED) while the host waits for the STATUS behind them, which shows WATCHDOG:
    a restart. The refusals were answers to the last session's set-points, kept past its
    ABORT: the next session read one as its own, for an index the board never applied,
    and died ("the board refused set-point index 108544 (NAK FAULTED)"). They end with the
    job: the run finishes, each row once by the board's own record."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=4.0)
    board = SimBoard(robot)
    link = _Withhold(SimLink(board, "max"), _past_row(board, 40), 0.3, cmd=Cmd.SETPOINT)
    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST)
    assert link.released and link.naks_faulted > 0  # the refusals came
    m = len(prog.t_s)
    assert s.state == "done" and s.sessions == 2 and s.reconnects == 0
    assert [f for _, f in board.fault_events] == [int(Fault.WATCHDOG), 0]
    _exactly_once(board, m)
    np.testing.assert_array_equal(read_journal(tmp_path / "j.sqlite").rows.row, np.arange(m))


def test_a_link_back_before_the_watchdog_never_applies_a_row_twice(
        tmp_path: Path, robot: Robot) -> None:
    """1.5 s in which the host hears nothing while the board, fed, runs on; 20 ms on every
    byte to the board. The runner must not start again from a status taken while the board
    ran, nor ABORT a running job and send a row it applied (issue 18, item 1)."""
    path = tmp_path / "program.csv"
    # 20 set-points/s: the board's queue of 64 holds 3.2 s, so it still runs when the host,
    # whose window gave up after about a second, has reconnected
    prog = circle_program(path, robot, seconds=10.0, rate_hz=20.0)
    board = SimBoard(robot)
    link = _DeafLink(SimLink(board, "max"), at_s=1.5, span_s=1.5, delay_s=0.02)
    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST)
    m = len(prog.t_s)
    _exactly_once(board, m)
    assert s.state == "done" and s.reconnects >= 1
    np.testing.assert_array_equal(read_journal(tmp_path / "j.sqlite").rows.row, np.arange(m))
    assert not any(f for _, f in board.fault_events)  # fed all along: nothing latched
    assert s.applied == m and s.first_row == 0 and s.last_row == m - 1


class _HostDied(Exception):
    """The host stops at once: no more frames, the journal's last batch unwritten."""


def _die_at(row: int):  # type: ignore[no-untyped-def]
    def on(p: RunProgress) -> None:
        if p.last_row >= row:
            raise _HostDied
    return on


def _run_until_watchdog(board: SimBoard) -> None:
    """The board alone after its host died: it runs out its queue and its watchdog."""
    end = board.t_s + 2.0
    while board.t_s < end:
        board.step()
    assert board.faults & Fault.WATCHDOG


def test_a_watchdog_seen_through_a_refused_setpoint_restarts_as_a_status_poll_does(
        tmp_path: Path, robot: Robot) -> None:
    """As in the test above, but with two status polls a second: the host reads the
    board's refusals (NAK FAULTED) of the set-points it sent into a latched WATCHDOG before
    its next poll, and asks the status: only WATCHDOG. That is the trip a poll rides through
    (a restart), not a stop ("the board latched WATCHDOG (set-point index 91136 refused)",
    state faulted): the run finishes, each row once by the board's own record."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=4.0)
    board = SimBoard(robot)
    link = _Withhold(SimLink(board, "max"), _past_row(board, 41), 0.3, cmd=Cmd.SETPOINT)
    opts = RunOptions(manual_platform=False, prime=False, status_hz=2.0)
    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=opts)
    assert link.naks_faulted > 0
    m = len(prog.t_s)
    assert s.state == "done" and s.sessions == 2 and not s.faults
    assert [f for _, f in board.fault_events] == [int(Fault.WATCHDOG), 0]
    _exactly_once(board, m)
    j = read_journal(tmp_path / "j.sqlite")
    np.testing.assert_array_equal(j.rows.row, np.arange(m))
    trip = [e.detail for e in j.events if e.kind == "fault"]
    assert len(trip) == 2 and "refused NAK FAULTED" in trip[0] and "goes on" in trip[0]


def test_a_board_reset_mid_run_is_refused_naming_the_uncertain_rows_until_confirmed(
        tmp_path: Path, robot: Robot) -> None:
    """The board resets while set-points are in its queue (a brown-out, its reset pin): its
    record of what it applied is gone. The runner says which rows are uncertain and stops;
    a resume is refused the same way until the operator confirms (issue 18, item 4)."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=4.0)
    board = SimBoard(robot)
    link = SimLink(board, "max")
    jpath = tmp_path / "j.sqlite"

    def reset(p: RunProgress) -> None:
        if p.last_row >= 40 and not board.resets:
            board.reset()

    with pytest.raises(RunFaultError, match=r"the board reset \(reset cause EXTERNAL.*"
                                            r"set-points (\d+)…(\d+) of this run may have been "
                                            r"applied.*--confirm-reset") as e:
        run_program(path, robot, link, jpath, options=FAST, progress=reset)
    j = read_journal(jpath)
    assert j.state == "faulted" and j.last_row == e.value.last_row
    assert "reset" in [ev.kind for ev in j.events]
    with pytest.raises(RunFaultError, match="may have been applied"):  # still refused
        run_program(path, robot, link, jpath, options=RESUME)
    s = run_program(path, robot, link, jpath, options=RunOptions(
        manual_platform=False, resume=True, confirm_reset=True))
    assert s.state == "done" and s.first_row == j.last_row + 1
    m = len(prog.t_s)
    np.testing.assert_array_equal(read_journal(jpath).rows.row, np.arange(m))
    assert [ev.detail for ev in read_journal(jpath).events if ev.kind == "reset"][-1].count(
        "confirmed by the operator") == 1


def test_a_reset_while_nothing_was_unjournaled_goes_on_without_a_repeat_or_a_gap(
        tmp_path: Path, robot: Robot) -> None:
    """Paused (every applied row journaled), the board resets: nothing is uncertain, so the
    resume goes on from the next row, the board's own record without a repeat."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=3.0)
    board = SimBoard(robot)
    link = SimLink(board, "max")
    control = RunControl()
    jpath = tmp_path / "j.sqlite"

    def on(p: RunProgress) -> None:
        if p.last_row >= 30 and p.state == "running" and not board.resets:
            control.interrupt()  # pause
        elif p.state == "paused":
            control.interrupt()  # abort: a journal that holds every row applied

    s = run_program(path, robot, link, jpath, options=FAST, control=control, progress=on)
    assert s.state == "aborted"
    board.reset()  # unplugged overnight
    s = run_program(path, robot, link, jpath, options=RESUME)
    m = len(prog.t_s)
    assert s.state == "done"
    np.testing.assert_array_equal(read_journal(jpath).rows.row, np.arange(m))
    rows = _rows_applied(board)
    assert sorted(rows) == list(range(m)) and len(rows) == m  # each row once


def test_a_board_that_ran_another_job_is_refused_while_rows_may_be_unjournaled(
        tmp_path: Path, robot: Robot) -> None:
    """The host died mid-run (rows applied, unjournaled); someone then moved the hose with
    another job (``hoseprint drive move``) on the same board: its record of this run is gone.
    The resume is refused, naming that (issue 18: "a board that ran another job since")."""
    path = tmp_path / "program.csv"
    circle_program(path, robot, seconds=3.0)
    board = SimBoard(robot)
    link = SimLink(board, "max")
    jpath = tmp_path / "j.sqlite"
    with pytest.raises(_HostDied):
        run_program(path, robot, link, jpath, options=FAST, progress=_die_at(40))
    _run_until_watchdog(board)
    other = Board(link, robot)
    other.clear()
    st = other.status()
    other.move_to_lengths(np.asarray(st.tendon_lengths_m) + 0.001)
    with pytest.raises(RunFaultError, match=r"the board ran another job since \(its last applied "
                                            r"index \d+ is below this run's set-point"):
        run_program(path, robot, link, jpath, options=RESUME)
    assert read_journal(jpath).state == "faulted"


def test_a_hose_moved_since_the_last_row_is_refused_then_approached_slowly(
        tmp_path: Path, robot: Robot) -> None:
    """After an abort the hose is moved 8 mm (another job, every row journaled: no
    uncertainty). The resume refuses, saying how far and what to do; confirmed, the approach
    runs at 20 % of its speed (issue 18, item 8)."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=3.0)
    board = SimBoard(robot)
    link = SimLink(board, "max")
    control = RunControl()
    jpath = tmp_path / "j.sqlite"

    def on(p: RunProgress) -> None:
        if p.last_row >= 30:
            control.abort()

    assert run_program(path, robot, link, jpath, options=FAST, control=control,
                       progress=on).state == "aborted"
    other = Board(link, robot)
    st = other.status()
    moved = np.asarray(st.tendon_lengths_m)
    moved[2] += 0.008
    other.move_to_lengths(moved)
    with pytest.raises(RunFaultError, match=r"the hose moved since set-point \d+: tendon 3 is "
                                            r"(\d+\.\d) mm from its length there \(the tolerance "
                                            r"is 5\.0 mm\).*--confirm-moved") as e:
        run_program(path, robot, link, jpath, options=RESUME)
    assert 7.0 < float(e.value.args[0].split("tendon 3 is ")[1].split(" mm")[0]) < 9.0
    fast = [ev for ev in read_journal(jpath).events if ev.kind == "approach"][-1]
    s = run_program(path, robot, link, jpath, options=RunOptions(
        manual_platform=False, resume=True, confirm_moved=True))
    assert s.state == "done"
    slow = [ev for ev in read_journal(jpath).events if ev.kind == "approach"][-1]
    assert "at 20 % speed" in slow.detail and slow is not fast
    secs = float(slow.detail.split(" counts, ")[1].split(" s")[0])
    # the slow approach: 8 mm at 20 % of 80 % of the drive's limits takes seconds, where the
    # usual one would take a fraction of one
    d = robot.drive
    v, a = 0.2 * 0.8 * d.max_tendon_speed_mps, 0.2 * 0.8 * d.max_accel_mps2
    want = 0.008 / v + v / a if 0.008 > v * v / a else 2 * np.sqrt(0.008 / a)
    assert secs == pytest.approx(want, rel=0.2)
    m = len(prog.t_s)
    np.testing.assert_array_equal(read_journal(jpath).rows.row, np.arange(m))
    _exactly_once(board, m)


# -- the link's own thread (issue 18, item 5) ------------------------------------------------
def _stall_at(row: int, seconds: float, stalls: list[float]):  # type: ignore[no-untyped-def]
    """A progress callback that, once, keeps the main thread busy for ``seconds`` of wall
    time (a CPU-bound parse, a slow fsync, a twin solve: holding the GIL as they do)."""
    def on(p: RunProgress) -> None:
        if p.last_row >= row and not stalls:
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < seconds:
                pass
            stalls.append(time.perf_counter() - t0)
    return on


@pytest.mark.parametrize("speedup", [1.0, "max"])
def test_a_main_thread_stalled_for_a_second_latches_nothing_and_loses_nothing(
        tmp_path: Path, robot: Robot, speedup: float | str) -> None:
    """The main thread busy for 1 s mid-run: the link's thread keeps the board's watchdog
    fed and takes its answers (at real time); at 'max' the sim's clock runs only while the
    host reads, so the stall cannot starve it. Nothing latches, every row once."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=3.0)
    board = SimBoard(robot)
    stalls: list[float] = []
    s = run_program(path, robot, SimLink(board, speedup), tmp_path / "j.sqlite", options=FAST,
                    progress=_stall_at(30, 1.0, stalls))
    assert stalls and stalls[0] >= 1.0
    assert not list(board.fault_events), f"the board latched {list(board.fault_events)}"
    m = len(prog.t_s)
    assert s.state == "done" and not s.faults
    _exactly_once(board, m)
    np.testing.assert_array_equal(read_journal(tmp_path / "j.sqlite").rows.row, np.arange(m))
    if speedup == 1.0:
        # the link's thread ran through the stall (a link served by the main thread would
        # show the whole second); how often it ran is the scheduler's on a loaded machine,
        # and what matters of it, the board's watchdog fed, is asserted above by its record
        assert 0 < s.link_longest_gap_ms < 0.5 * 1000.0 * stalls[0]


def test_speedup_ten_with_a_slow_journal_keeps_the_board_fed(
        tmp_path: Path, robot: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    """At ``--speedup 10`` the watchdog's 200 ms are 20 ms of wall time; every journal batch
    here takes 50 ms (a slow disk): the link's thread serves the board meanwhile."""
    from hoseprint.runner.journal import Journal

    record = Journal.record

    def slow(self: Journal, rows: object) -> None:
        t0 = time.perf_counter()
        record(self, rows)  # type: ignore[arg-type]
        while time.perf_counter() - t0 < 0.05:
            pass

    monkeypatch.setattr(Journal, "record", slow)
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=6.0)
    board = SimBoard(robot)
    s = run_program(path, robot, SimLink(board, 10.0), tmp_path / "j.sqlite",
                    options=RunOptions(manual_platform=False, prime=False, flush_s=0.05))
    assert not list(board.fault_events)
    m = len(prog.t_s)
    assert s.state == "done"
    _exactly_once(board, m)


# -- orderly stops (issue 18, item 6) ----------------------------------------------------------
def test_a_full_disk_holds_the_board_and_stops_in_order(
        tmp_path: Path, robot: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    """The journal's file may grow by a few pages only: SQLite's own "database or disk is
    full" at a batch. The runner holds the board (its clock stopped along the path, then
    idle, holding), says so in one error, and a resume with room finishes the run exactly
    once (the rows applied meanwhile reconciled from the board)."""
    from hoseprint.runner.journal import Journal

    create = Journal.create

    def small(path: object, identity: object) -> Journal:
        j = create(path, identity)  # type: ignore[arg-type]
        n = j._con.execute("PRAGMA page_count").fetchone()[0]
        j._con.execute(f"PRAGMA max_page_count = {n + 4}")
        return j

    monkeypatch.setattr(Journal, "create", staticmethod(small))
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=6.0)
    board = SimBoard(robot)
    link = SimLink(board, "max")
    jpath = tmp_path / "j.sqlite"
    with pytest.raises(RunFaultError, match=r"stopped on a journal write that failed \(.*"
                                            r"database or disk is full.*the board holds") as e:
        run_program(path, robot, link, jpath, options=FAST)
    assert type(e.value).__name__ == "RunStoppedError"
    assert len(str(e.value).splitlines()) == 1
    assert board.state == State.IDLE and not board.faults  # held, then ABORT: idle, holding
    at = board.plant.encoder_counts().copy()
    for _ in range(500):
        board.step()
    assert np.abs(board.plant.encoder_counts() - at).max() <= 1  # and it stays there
    monkeypatch.undo()
    s = run_program(path, robot, link, jpath, options=RESUME)
    m = len(prog.t_s)
    assert s.state == "done" and s.reconciled > 0
    np.testing.assert_array_equal(read_journal(jpath).rows.row, np.arange(m))
    _exactly_once(board, m)


def test_a_stop_request_holds_journals_and_leaves_the_board_idle(
        tmp_path: Path, robot: Robot) -> None:
    """What SIGTERM and SIGHUP do (the CLI's handlers call ``RunControl.stop``): HOLD, the
    rows applied journaled, ABORT, state ``stopped``; the journal then holds every row the
    board applied, and the resume goes on from the next."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=3.0)
    board = SimBoard(robot)
    link = SimLink(board, "max")
    control = RunControl()
    jpath = tmp_path / "j.sqlite"

    def on(p: RunProgress) -> None:
        if p.last_row >= 30:
            control.stop("SIGTERM")

    with pytest.raises(RunFaultError, match=r"stopped on SIGTERM after set-point (\d+) of 150: "
                                            r"the board holds where it stopped") as e:
        run_program(path, robot, link, jpath, options=FAST, control=control, progress=on)
    j = read_journal(jpath)
    assert j.state == "stopped" and j.last_row == e.value.last_row == _rows_applied(board)[-1]
    assert board.state == State.IDLE and not board.faults
    assert [ev.kind for ev in j.events][-1] == "stop"
    s = run_program(path, robot, link, jpath, options=RESUME)
    assert s.state == "done" and s.first_row == j.last_row + 1 and s.reconciled == 0
    _exactly_once(board, len(prog.t_s))


# -- the journal checked before it is trusted (issue 18, item 7) -------------------------------
def _damage(path: Path, n: int = 200, seed: int = 1) -> None:
    """Flip ``n`` bytes in the pages after the first (the schema's), seeded."""
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(seed)
    for k in rng.integers(4096, len(data), n):
        data[int(k)] ^= 0xFF
    path.write_bytes(bytes(data))


def test_a_damaged_journal_is_refused_by_resume_status_and_report(
        tmp_path: Path, robot: Robot) -> None:
    from hoseprint.runner.journal import JournalCorruptError, journal_status

    path = tmp_path / "program.csv"
    circle_program(path, robot, seconds=8.0)
    board = SimBoard(robot)
    link = SimLink(board, "max")
    jpath = tmp_path / "j.sqlite"
    control = RunControl()

    def on(p: RunProgress) -> None:
        if p.last_row >= 300:
            control.abort()

    run_program(path, robot, link, jpath, options=FAST, control=control, progress=on)
    con = sqlite3.connect(jpath)
    assert con.execute("PRAGMA quick_check").fetchone()[0] == "ok"
    con.close()
    _damage(jpath)
    con = sqlite3.connect(jpath)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] != "ok"  # damaged indeed
    con.close()
    frames = board.steps
    with pytest.raises(JournalCorruptError, match=r"is damaged \(SQLite quick_check: .*\); .*"
                                                  r"\.recover"):
        run_program(path, robot, link, jpath, options=RESUME)
    assert board.steps == frames  # refused before the board was touched
    with pytest.raises(JournalCorruptError, match="is damaged"):
        journal_status(jpath)
    with pytest.raises(JournalCorruptError, match="is damaged"):
        read_journal(jpath)


def test_the_journal_file_alone_is_a_journal_even_mid_run_and_whole_after_a_clean_exit(
        tmp_path: Path, robot: Robot) -> None:
    """The write-ahead log: mid-run (as after a crash) the latest rows may be in the -wal
    file, but the schema and the identity are in the ``.sqlite`` from the start, so a copy
    of it alone still opens; after a clean exit it holds every row (docs/runner.md:
    copy all three files of a journal that was not closed)."""
    import shutil

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=2.0)
    jpath = tmp_path / "j.sqlite"
    copies: list[Path] = []

    def copy_now(p: RunProgress) -> None:
        if p.last_row >= 40 and not copies:
            d = tmp_path / "mid"
            d.mkdir()
            shutil.copy(jpath, d / "j.sqlite")  # -wal and -shm left behind
            copies.append(d / "j.sqlite")

    run_program(path, robot, SimLink(SimBoard(robot), "max"), jpath, options=FAST,
                progress=copy_now)
    mid = read_journal(copies[0])  # no "no such table: job"
    assert mid.identity.n_tendons == robot.n_tendons
    alone = tmp_path / "copy" / "j.sqlite"
    alone.parent.mkdir()
    shutil.copy(jpath, alone)
    assert not (alone.parent / "j.sqlite-wal").exists()
    np.testing.assert_array_equal(read_journal(alone).rows.row, np.arange(len(prog.t_s)))


# -- harsh lines (issue 18, item 9) --------------------------------------------------------
@pytest.mark.slow
def test_ten_thousand_setpoints_through_20_percent_loss_and_corruption_in_one_call(
        tmp_path: Path, robot: Robot) -> None:
    """A fifth of the frames lost and a fifth of the rest corrupted, each way, over 10⁴
    set-points: one ``run_program`` call finishes the run, every row applied once by the
    board's own record, and nothing latched after the end."""
    from hoseprint.drive.sim.faults import FaultSpec, FaultyLink

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=200.0, rate_hz=50.0, layers=4)
    m = len(prog.t_s)
    assert m >= 10_000
    board = SimBoard(robot)
    link = FaultyLink(SimLink(board, "max"), FaultSpec(drop=0.2, corrupt=0.2, seed=5))
    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST)
    assert s.state == "done" and s.first_row == 0 and s.applied == m
    assert s.sessions == 1  # not even a reconnect: the window rode through it
    for st in (link.stats_out, link.stats_in):  # the faults did happen, at their rates
        assert 0.17 * st.frames < st.dropped < 0.23 * st.frames
        assert 0.13 * st.frames < st.corrupted < 0.19 * st.frames
    _exactly_once(board, m)
    np.testing.assert_array_equal(read_journal(tmp_path / "j.sqlite").rows.row, np.arange(m))
    assert board.faults == 0


# -- the manual platform (issue 17, item 4) ----------------------------------------------------
def test_a_manual_platform_is_asked_for_the_whole_layer_change_and_every_layer_prints_at_height(
        tmp_path: Path, robot: Robot) -> None:
    """The planner ramps the platform up over a layer's first rows (not printing). The runner
    must ask the operator, before the layer's first row, for the whole change to where the
    layer prints, and journal where the operator put it. The operator here moves it exactly
    as asked; the printed nozzle's height is where they put it plus the hose's own offset
    (the program's nozzle above its platform): every layer's printing rows at their planned
    height, and the journal's platform where the operator confirmed it."""
    import re

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=4.0, layers=2, platform_step_m=0.015,
                          ramp_rows=25)
    board = SimBoard(robot)
    control = RunControl()
    true_z = {0: float(prog.platform_w[0, 2])}  # the operator set layer 0 up as planned
    asked: list[str] = []

    def operator(p: RunProgress) -> None:
        if p.message and "move the platform" in p.message:
            asked.append(p.message)
            layer = int(p.message.split("layer ")[1].split(":")[0])
            true_z[layer] = float(re.search(r"-> ([0-9.]+) m\)", p.message).group(1))
            control.resume()  # moved as asked, then Enter

    s = run_program(path, robot, SimLink(board, "max"), tmp_path / "j.sqlite",
                    options=RunOptions(manual_platform=True, prime=False), control=control,
                    progress=operator)
    assert s.state == "done" and s.platform_waits == 1
    assert len(asked) == 1 and "up by 15.0 mm" in asked[0]  # the whole change, at once
    j = read_journal(tmp_path / "j.sqlite")
    for k in (0, 1):
        rows = prog.layer == k
        np.testing.assert_allclose(j.rows.platform_z_m[rows], true_z[k], atol=1e-9)
        printing = rows & prog.printing
        offset = prog.nozzle_w[printing, 2] - prog.platform_w[printing, 2]
        printed_z = true_z[k] + offset  # where the nozzle was, the platform as it really was
        np.testing.assert_allclose(printed_z, prog.nozzle_w[printing, 2], atol=1e-6)
    waits = [e for e in j.events if e.kind == "platform_wait"]
    resumes = [e for e in j.events if e.kind == "resume"]
    assert len(waits) == 1 and waits[0].row == int(np.flatnonzero(prog.layer == 0)[-1])
    assert "moved the platform to z 1.0150 m for layer 1" in resumes[-1].detail


def test_the_window_is_not_down_while_the_board_takes_its_frames_however_slowly() -> None:
    """A lossy line lets one frame of the window through every second go-back round: the
    last of 16 is sent 32 times before its turn. The board takes frames all along, so the
    link is not down (it was declared down at 21 sends of the last, and the run stopped)."""
    from hoseprint.drive.protocol.messages import Heartbeat
    from hoseprint.drive.protocol.wire import SYNC, Cmd, Frame, crc16

    def ack(seq: int) -> Frame:
        payload = bytes((seq, 0))
        body = bytes((len(payload), 0, Cmd.ACK)) + payload
        raw = bytes((SYNC,)) + body + crc16(body).to_bytes(2, "little")
        return Frame(raw[2], raw[3], raw[4:-2])

    from hoseprint.drive.protocol.window import SendWindow

    w = SendWindow(next_seq=0)
    now = 0.0
    for _ in range(16):
        w.send(Heartbeat(), now)
    taken = 0
    for round_ in range(40):
        now += w.rto_s
        w.poll(now)  # a go-back round: every frame in flight sent again
        if round_ % 2 == 1 and taken < 16:
            w.receive(ack(taken), now)  # the board took the oldest
            taken += 1
    assert taken == 16 and w.in_flight == 0
