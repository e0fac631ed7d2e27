"""The job runner on the in-process sim board: exactly once against the board's own record.

The reference is the sim board's core itself: ``SimBoard.applied`` (every new value of its
``last_applied_index``, read from the C core after each control step) and its ``STATUS``;
the journal is read back with the csv-free SQLite reader. Programs come from
``tests/runner_programs.py`` (written with the program writer, not the planner).
"""

from __future__ import annotations

import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from hoseprint.drive.protocol.wire import Fault, State
from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.robot import Robot
from hoseprint.runner import (
    JournalError,
    JournalMismatchError,
    RunControl,
    RunFaultError,
    RunOptions,
    RunProgress,
    post_command,
    read_journal,
    run_program,
)
from hoseprint.runner.check import INDEX_STRIDE
from hoseprint.runner.run import T0_MS
from runner_programs import circle_program

FAST = RunOptions(manual_platform=False, prime=False)


def _rows_applied(board: SimBoard) -> list[int]:
    """Program rows in the order the board applied them (approach indices left out)."""
    return [v // INDEX_STRIDE - 1 for v in board.applied if v % INDEX_STRIDE == 0]


class _RecordingBoard(SimBoard):
    """The sim board, recording the encoders at the step each index was applied."""

    def __init__(self, robot: Robot) -> None:
        self.encoders_at: dict[int, np.ndarray] = {}
        super().__init__(robot)

    def step(self) -> None:
        n = self.applied.total
        super().step()
        if self.applied.total > n:
            self.encoders_at[self.applied[-1]] = self.plant.encoder_counts().copy()


@pytest.fixture
def robot() -> Robot:
    return Robot.prototype()


@pytest.fixture
def program(tmp_path: Path, robot: Robot) -> tuple[Path, object]:
    path = tmp_path / "program.csv"
    return path, circle_program(path, robot, seconds=2.0)


def test_a_program_runs_to_completion_every_index_once_in_order(
        tmp_path: Path, robot: Robot, program: tuple[Path, object]) -> None:
    path, prog = program
    board = _RecordingBoard(robot)
    link = SimLink(board, "max")
    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST)
    m = len(prog.t_s)
    assert s.state == "done" and s.last_row == m - 1 and s.applied == m
    j = read_journal(tmp_path / "j.sqlite")
    assert j.state == "done"
    np.testing.assert_array_equal(j.rows.row, np.arange(m))
    assert _rows_applied(board) == list(range(m))  # the board applied each row once, in order
    # the board's own report after the job: the last row's index, idle, no fault
    from hoseprint.drive.client.board import Board

    st = Board(link, robot).status_reply()
    assert st.last_applied_index == (m) * INDEX_STRIDE and st.faults == 0
    assert st.state == State.IDLE
    # the journal's columns are the program's (the csv module reads the file independently)
    import csv

    with open(path) as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    table = list(csv.reader(lines))
    head, body = table[0], np.array(table[1:], dtype=float)
    for i in range(robot.n_tendons):
        np.testing.assert_allclose(j.rows.commanded_m[:, i], body[:, head.index(f"l_{i + 1}_m")])
    np.testing.assert_allclose(j.rows.t_s, body[:, head.index("t_s")])
    np.testing.assert_allclose(j.rows.platform_z_m, body[:, head.index("platform_z_m")])
    np.testing.assert_array_equal(j.rows.layer, body[:, head.index("layer")].astype(int))
    # measured: the STATUS encoder lengths interpolated to each applied set-point; the truth
    # is the encoders at the control step the core applied it (recorded by the board)
    truth = np.array([board.encoders_at[(r + 1) * INDEX_STRIDE] for r in range(m)])
    from hoseprint.drive.mapping import DriveMap

    truth_m = DriveMap.from_robot(robot).counts_to_lengths(truth)
    off = np.abs(j.rows.measured_m - truth_m) / robot.drive.metres_per_count
    assert off.max() < 8.0  # counts: 40 ms between polls, a smooth motion
    assert np.abs(j.rows.measured_m - j.rows.commanded_m).max() < 0.01  # tracking lag
    assert np.all(np.isnan(j.rows.printed_w))  # no twin: unknown
    kinds = [e.kind for e in j.events]
    assert kinds[0] == "start" and kinds[-1] == "done"


def test_host_stops_sending_watchdog_within_200_ms_then_resume_is_exactly_once(
        tmp_path: Path, robot: Robot, program: tuple[Path, object]) -> None:
    path, prog = program
    board = SimBoard(robot)
    link = SimLink(board, "max")
    jpath = tmp_path / "j.sqlite"

    class HostDied(Exception):
        pass

    def die(p: RunProgress) -> None:
        if p.last_row >= 40:
            raise HostDied  # the host stops here: no more frames, journal batch unwritten

    with pytest.raises(HostDied):
        run_program(path, robot, link, jpath, options=FAST, progress=die)
    last_rx_s = board.t_s  # nothing more is written to the link from here
    stop_s = None
    held = None
    while board.t_s - last_rx_s < 1.0:
        board.step()
        if board.faults & Fault.WATCHDOG and stop_s is None:
            stop_s = board.t_s
            assert board.state == State.FAULTED
            # docs/safety.md: the pump off at once, the hose held (motors driven)
            assert not board.plant.pump_on and not board.plant.brake
        if stop_s is not None and board.t_s - stop_s >= 0.5 and held is None:
            held = board.plant.encoder_counts()  # stopped along the path by now
    assert stop_s is not None and held is not None
    assert stop_s - last_rx_s <= 0.200 + board.period_s + 1e-9
    assert np.abs(board.plant.encoder_counts() - held).max() <= 1  # and it stays
    before = read_journal(jpath).last_row
    board_row = _rows_applied(board)[-1]
    assert board_row >= 40 and before <= board_row  # some rows were applied, not journaled
    events: list[str] = []
    s = run_program(path, robot, link, jpath, options=RunOptions(resume=True,
                                                              manual_platform=False),
                progress=lambda p: events.append(p.message or ""))
    assert s.state == "done" and "WATCHDOG" in s.faults_cleared
    assert s.reconciled == board_row - before > 0  # the reconcile path ran, and journaled
    rec = [e.detail for e in read_journal(jpath).events if e.kind == "reconcile"]
    assert len(rec) == 1 and rec[0].startswith(f"{board_row - before} set-points ")
    assert any("WATCHDOG" in e for e in events)  # reported on reconnect
    j = read_journal(jpath)
    m = len(prog.t_s)
    np.testing.assert_array_equal(j.rows.row, np.arange(m))  # no gap, no repeat
    assert _rows_applied(board) == list(range(m))
    kinds = [e.kind for e in j.events]
    assert kinds.count("fault") == 1 and "reconcile" in kinds and kinds[-1] == "done"


def test_estop_during_a_job_stops_it_and_resume_needs_clear(
        tmp_path: Path, robot: Robot, program: tuple[Path, object]) -> None:
    path, prog = program
    board = SimBoard(robot)
    link = SimLink(board, "max")
    jpath = tmp_path / "j.sqlite"

    def press(p: RunProgress) -> None:
        if p.last_row >= 30:
            board.plant.estop = True

    with pytest.raises(RunFaultError, match=r"ESTOP .*after set-point (\d+)") as e:
        run_program(path, robot, link, jpath, options=FAST, progress=press)
    j = read_journal(jpath)
    assert j.state == "faulted" and e.value.faults == ["ESTOP"]
    assert e.value.last_row == j.last_row == _rows_applied(board)[-1]
    # still pressed: --clear is refused by the board (the condition persists)
    with pytest.raises(RunFaultError, match="refused CLEAR: ESTOP persists"):
        run_program(path, robot, link, jpath, options=RunOptions(resume=True, clear=True,
                                                             manual_platform=False))
    board.plant.estop = False
    with pytest.raises(RunFaultError, match=r"latched ESTOP before this session.*--clear"):
        run_program(path, robot, link, jpath, options=RunOptions(resume=True,
                                                             manual_platform=False))
    s = run_program(path, robot, link, jpath, options=RunOptions(resume=True, clear=True,
                                                             manual_platform=False))
    assert s.state == "done" and s.faults_cleared == ["ESTOP"]
    m = len(prog.t_s)
    np.testing.assert_array_equal(read_journal(jpath).rows.row, np.arange(m))
    assert _rows_applied(board) == list(range(m))


def test_pause_holds_the_job_clock_and_resume_continues(
        tmp_path: Path, robot: Robot, program: tuple[Path, object]) -> None:
    path, prog = program
    board = SimBoard(robot)
    link = SimLink(board, "max")
    control = RunControl()
    seen: dict[str, object] = {}

    def on(p: RunProgress) -> None:
        if p.last_row >= 30 and "paused_at" not in seen:
            control.interrupt()  # a first Ctrl-C
            seen["paused_at"] = -1
        elif p.state == "paused" and seen.get("paused_at") == -1:
            # paused once the board holds (HOLD slows the clock to a stop along the path,
            # applying set-points meanwhile), with every row it applied journaled
            assert board.state == State.HOLDING
            assert _rows_applied(board)[-1] == p.last_row == read_journal(
                tmp_path / "j.sqlite").last_row
            seen["paused_at"] = p.last_row
            seen["t"] = board.t_s
            seen["job_ms"] = int(board._lib.hp_core_state(board._core))
        elif p.state == "paused" and board.t_s - float(seen["t"]) > 0.5:  # type: ignore[arg-type]
            assert board.state == State.HOLDING and not board.plant.pump_on
            assert p.last_row == seen["paused_at"]  # nothing applied while held
            post_command(tmp_path / "j.sqlite", "resume")  # `hoseprint job resume`

    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST, control=control,
                progress=on)
    assert s.state == "done" and s.pauses == 1
    j = read_journal(tmp_path / "j.sqlite")
    np.testing.assert_array_equal(j.rows.row, np.arange(len(prog.t_s)))
    kinds = [e.kind for e in j.events]
    assert kinds.index("pause") < kinds.index("resume") < kinds.index("done")


def test_second_interrupt_aborts_and_resume_completes(
        tmp_path: Path, robot: Robot, program: tuple[Path, object]) -> None:
    path, prog = program
    board = SimBoard(robot)
    link = SimLink(board, "max")
    control = RunControl()

    def on(p: RunProgress) -> None:
        if p.last_row >= 20:
            control.interrupt()

    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST, control=control,
                progress=on)
    assert s.state == "aborted" and "--resume" in s.message
    j = read_journal(tmp_path / "j.sqlite")
    assert j.state == "aborted" and j.last_row == _rows_applied(board)[-1]
    assert board.state == State.IDLE
    s = run_program(path, robot, link, tmp_path / "j.sqlite",
                options=RunOptions(resume=True, manual_platform=False))
    assert s.state == "done" and s.first_row == j.last_row + 1
    np.testing.assert_array_equal(read_journal(tmp_path / "j.sqlite").rows.row,
                                  np.arange(len(prog.t_s)))
    assert _rows_applied(board) == list(range(len(prog.t_s)))


def test_manual_platform_waits_at_each_layer_change_with_the_pump_stopped(
        tmp_path: Path, robot: Robot) -> None:
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=3.0, layers=3, platform_step_m=0.012)
    board = SimBoard(robot)
    link = SimLink(board, "max")
    control = RunControl()
    waits: list[tuple[str, int]] = []

    def on(p: RunProgress) -> None:
        if p.message and "move the platform" in p.message:
            assert board.state == State.HOLDING and not board.plant.pump_on
            waits.append((p.message, p.last_row))
            control.resume()  # the operator pressed Enter

    s = run_program(path, robot, link, tmp_path / "j.sqlite",
                options=RunOptions(manual_platform=True, prime=False), control=control,
                progress=on)
    assert s.state == "done" and s.platform_waits == 2
    last_of_layer = [int(np.flatnonzero(prog.layer == k)[-1]) for k in (0, 1)]
    assert [w[1] for w in waits] == last_of_layer  # held at the layer's last set-point
    assert all("up by 12.0 mm" in w[0] for w in waits)
    j = read_journal(tmp_path / "j.sqlite")
    assert [e.row for e in j.events if e.kind == "platform_wait"] == last_of_layer
    np.testing.assert_array_equal(j.rows.row, np.arange(len(prog.t_s)))


def test_resume_is_refused_for_another_program_or_robot(
        tmp_path: Path, robot: Robot, program: tuple[Path, object]) -> None:
    path, _ = program
    board = SimBoard(robot)
    link = SimLink(board, "max")
    jpath = tmp_path / "j.sqlite"
    run_program(path, robot, link, jpath, options=FAST)
    other = tmp_path / "other.csv"
    circle_program(other, robot, seconds=2.0, flow_lpm=12.0)
    n_frames = board.steps
    with pytest.raises(JournalMismatchError, match=r"the program differs \(program_sha256"):
        run_program(other, robot, link, jpath, options=RunOptions(resume=True))
    stiffer = Robot.from_dict({**robot.to_dict(),
                               "drive": {**robot.to_dict()["drive"], "max_accel_mps2": 0.6}})
    with pytest.raises(JournalMismatchError, match=r"the robot file differs \(robot_sha256"):
        run_program(path, stiffer, link, jpath, options=RunOptions(resume=True))
    assert board.steps == n_frames  # refused before a frame was sent
    with pytest.raises(JournalError, match="already exists"):
        run_program(path, robot, link, jpath, options=FAST)
    with pytest.raises(JournalError, match="does not exist"):
        run_program(path, robot, link, tmp_path / "none.sqlite", options=RunOptions(resume=True))


def test_a_journal_written_by_another_firmware_is_refused(
        tmp_path: Path, robot: Robot, program: tuple[Path, object]) -> None:
    path, _ = program
    link = SimLink(SimBoard(robot), "max")
    jpath = tmp_path / "j.sqlite"
    run_program(path, robot, link, jpath, options=FAST)
    con = sqlite3.connect(jpath)
    with con:
        con.execute("UPDATE job SET value = '0.0.9' WHERE key = 'firmware_version'")
    con.close()
    with pytest.raises(JournalMismatchError, match=r"firmware_version is '0\.0\.9' there"):
        run_program(path, robot, link, jpath, options=RunOptions(resume=True))


def test_setpoint_times_and_indices_on_the_wire(robot: Robot) -> None:
    from hoseprint.runner.run import board_index, row_of_board_index

    assert board_index(0) == INDEX_STRIDE and board_index(-1) == 0
    assert row_of_board_index(board_index(7)) == 7
    assert row_of_board_index(board_index(7) + INDEX_STRIDE - 1) == 7  # an approach after 7
    assert row_of_board_index(5) == -1
    assert T0_MS > 0


def test_twin_plant_journals_the_as_printed_nozzle(tmp_path: Path, robot: Robot) -> None:
    from hoseprint.frames import R_WB
    from hoseprint.twin import Twin

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=1.5, theta_rad=0.03, layers=1)
    board = SimBoard(robot, plant="twin")
    s = run_program(path, robot, SimLink(board, "max"), tmp_path / "j.sqlite",
                options=RunOptions(manual_platform=False, printed=True, prime=False))
    assert s.state == "done" and s.printed_s > 0
    j = read_journal(tmp_path / "j.sqlite")
    assert np.isfinite(j.rows.printed_w).all()
    # the reference: a cold twin solve (no warm start) at the journaled measured lengths,
    # placed by the program's platform (p_W = platform + R_WB p_B)
    k = np.array([0, len(prog.t_s) // 2, len(prog.t_s) - 1])
    ref = Twin(robot).solve(lengths_m=j.rows.measured_m[k], raise_on_failure=False,
                            raise_on_unreachable=False, closest=False)
    assert np.all(ref.converged)
    want = prog.platform_w[k] + ref.position_b @ R_WB.T
    np.testing.assert_allclose(j.rows.printed_w[k], want, atol=1e-9)
    # as printed is not as planned: the twin sags under gravity where the model does not,
    # by millimetres to centimetres, never metres
    gap = np.linalg.norm(j.rows.printed_w - j.rows.nozzle_w, axis=1)
    assert 1e-4 < gap.max() < 0.05


class _CutLink:
    """A link whose cable can be pulled: while cut, nothing passes either way (the board runs
    on: its time advances as the host waits)."""

    def __init__(self, inner: SimLink) -> None:
        self.inner = inner
        self.cut_until = -1.0

    def write(self, data: bytes) -> None:
        if self.inner.now() >= self.cut_until:
            self.inner.write(data)

    def read(self, timeout_s: float) -> bytes:
        data = self.inner.read(timeout_s)
        return data if self.inner.now() >= self.cut_until else b""

    def now(self) -> float:
        return self.inner.now()

    def close(self) -> None:
        self.inner.close()


def test_a_link_down_past_the_watchdog_is_ridden_through_in_one_call(
        tmp_path: Path, robot: Robot, program: tuple[Path, object]) -> None:
    """3 s without a cable: the board latches WATCHDOG and holds the hose where it stopped;
    the runner reconnects, reads the board once it has stopped, journals what it applied,
    clears the WATCHDOG (the hose is where it was) and goes on: one call, every row once."""
    path, prog = program
    board = SimBoard(robot)
    link = _CutLink(SimLink(board, "max"))
    jpath = tmp_path / "j.sqlite"

    def pull(p: RunProgress) -> None:
        if p.last_row >= 30 and link.cut_until < 0:
            link.cut_until = link.now() + 3.0  # 3 s without a cable

    s = run_program(path, robot, link, jpath, options=FAST, progress=pull)
    m = len(prog.t_s)
    assert s.state == "done" and s.reconnects >= 1 and s.sessions >= 2
    assert s.first_row == 0 and s.last_row == m - 1 and s.applied == m
    assert "WATCHDOG" in s.faults_cleared
    j = read_journal(jpath)
    kinds = [ev.kind for ev in j.events]
    assert kinds.index("disconnect") < kinds.index("reconnect") < kinds.index("fault") \
        < kinds.index("clear") < kinds.index("done")
    assert any(f & Fault.WATCHDOG for _, f in board.fault_events)  # the board did latch it
    np.testing.assert_array_equal(j.rows.row, np.arange(m))
    assert _rows_applied(board) == list(range(m))  # exactly once, by the board's own record


@pytest.mark.parametrize(("fault", "drive"), [
    ("OVER_PRESSURE", "over"), ("PRESSURE_RUNAWAY", "runaway"),
    ("PRESSURE_SIGNAL", "signal")])
def test_pressure_stops_end_the_job_naming_the_fault(
        tmp_path: Path, robot: Robot, program: tuple[Path, object], fault: str,
        drive: str) -> None:
    path, _ = program
    board = SimBoard(robot)
    link = SimLink(board, "max")
    plant = board.plant
    advance = plant.advance

    def blocked(h: float) -> None:  # a blockage: the line pressure climbs at 10 bar/s
        advance(h)
        plant.pressure_bar = plant.pressure_bar + 10.0 * h

    def stuck(h: float) -> None:  # past over_pressure_bar 15, and it stays there
        advance(h)
        plant.pressure_bar = 16.0

    def on(p: RunProgress) -> None:
        if p.last_row < 30:
            return
        if drive == "over":
            plant.advance = stuck  # type: ignore[method-assign]
        elif drive == "runaway":
            plant.advance = blocked  # type: ignore[method-assign]
        else:
            plant.loop_current_ua = lambda: 3000  # type: ignore[method-assign]  # < 3.6 mA

    with pytest.raises(RunFaultError, match=fault) as e:
        run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST, progress=on)
    # a jump to 16 bar is a runaway as well (both latch at the same sample)
    assert fault in e.value.faults and set(e.value.faults) <= {fault, "PRESSURE_RUNAWAY"}
    assert board.state == State.FAULTED and not plant.pump_on
    j = read_journal(tmp_path / "j.sqlite")
    assert j.state == "faulted" and j.last_row == _rows_applied(board)[-1]
    assert any(ev.kind == "fault" and fault in ev.detail for ev in j.events)


class _LossyLink:
    """Frames dropped, corrupted and duplicated at random (seeded) both ways: the window's
    job, not the runner's; the job must go on, exactly once."""

    def __init__(self, inner: SimLink, p: float, seed: int = 7) -> None:
        self.inner = inner
        self.p = p
        self.rng = np.random.default_rng(seed)
        self.counts = {"drop": 0, "corrupt": 0, "duplicate": 0}

    def _mangle(self, data: bytes) -> list[bytes]:
        u = self.rng.random()
        if not data or u >= 3 * self.p:
            return [data]
        if u < self.p:
            self.counts["drop"] += 1
            return []
        if u < 2 * self.p:
            self.counts["corrupt"] += 1
            b = bytearray(data)
            k = int(self.rng.integers(len(b)))
            b[k] ^= 1 << int(self.rng.integers(8))
            return [bytes(b)]
        self.counts["duplicate"] += 1
        return [data, data]

    def write(self, data: bytes) -> None:
        for piece in self._mangle(data):
            self.inner.write(piece)

    def read(self, timeout_s: float) -> bytes:
        return b"".join(self._mangle(self.inner.read(timeout_s)))

    def now(self) -> float:
        return self.inner.now()

    def close(self) -> None:
        self.inner.close()


@pytest.mark.slow
def test_ten_thousand_setpoints_through_a_lossy_link_exactly_once(
        tmp_path: Path, robot: Robot) -> None:
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=100.0, rate_hz=100.0, layers=4,
                          theta_rad=0.05)
    m = len(prog.t_s)
    assert m >= 10_000
    board = SimBoard(robot)
    link = _LossyLink(SimLink(board, "max"), p=0.10)  # 10 % each: drop, corrupt, duplicate
    s = run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST)
    assert s.state == "done"
    assert min(link.counts.values()) > 1000  # the faults did happen, thousands of each
    assert s.window["resent"] > 0 and s.window["duplicates"] > 0
    np.testing.assert_array_equal(read_journal(tmp_path / "j.sqlite").rows.row,
                                  np.arange(m))
    assert _rows_applied(board) == list(range(m))


def test_the_pump_is_commanded_the_lines_dead_time_ahead(
        tmp_path: Path, robot: Robot) -> None:
    from hoseprint.process import PumpLine

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=6.0, layers=1, flow_lpm=10.0)
    first = int(np.flatnonzero(prog.printing)[0])
    board = _RecordingBoard(robot)
    on_at: list[float] = []
    applied_at: dict[int, float] = {}
    permille: list[int] = []  # the pump's command on the board's output, each step it ran
    step = board.step

    def watch() -> None:
        n = len(board.applied)
        step()
        if board.plant.pump_on and not on_at:
            on_at.append(board.t_s)
        if board.plant.pump_on:
            permille.append(board.plant.pump_permille)
        if len(board.applied) > n:
            applied_at[board.applied[-1]] = board.t_s

    board.step = watch  # type: ignore[method-assign]
    s = run_program(path, robot, SimLink(board, "max"), tmp_path / "j.sqlite", options=FAST)
    lead = PumpLine.from_robot(robot).lead_s
    t_first = applied_at[(first + 1) * INDEX_STRIDE]  # board time row `first` was applied
    # on at the set-point `lead` before the first printing one (50 Hz: within 20 ms + 1 ms)
    assert abs((t_first - on_at[0]) - lead) <= 0.021
    # and at the flow's per mille on the wire: 10 L/min of 50 at 1000 ‰, the pump's output
    # while the job clock ran at full rate (it scales it down only while the clock slows,
    # at the end of the queue)
    on = np.asarray(permille)
    assert on.max() == 200 and np.median(on) == 200 and np.mean(on == 200) > 0.9
    # the look-ahead never overran the board's queue: not one QUEUE_FULL on a clean line
    assert s.window["queue_full"] == 0 and s.window["resent"] == 0


@pytest.mark.slow
def test_ten_thousand_setpoints_through_the_faulty_link_with_an_outage_in_one_call(
        tmp_path: Path, robot: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    from hoseprint.drive.client import board as client
    from hoseprint.drive.sim.faults import FaultSpec, FaultyLink

    # on a lossy line the host beats every 20 ms (docs/protocol.md, "Fault injection"): with
    # the default 50 ms a streak of lost heartbeats trips the 200 ms watchdog by itself
    monkeypatch.setattr(client, "HEARTBEAT_S", 0.02)

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=100.0, rate_hz=100.0, layers=4,
                          theta_rad=0.05)
    m = len(prog.t_s)
    board = SimBoard(robot)
    spec = FaultSpec.parse("drop=0.1,corrupt=0.1,duplicate=0.1,reorder=0.05,delay_ms=5,"
                           "disconnect_s=2,disconnect_at_s=30,seed=3")
    link = FaultyLink(SimLink(board, "max"), spec)
    jpath = tmp_path / "j.sqlite"
    # the 2 s outage outlasts the watchdog: the board faults and holds; the runner
    # reconnects, reads the board once it stopped, journals what it applied, clears the
    # WATCHDOG (the hose is where it was) and goes on, in the same call
    s = run_program(path, robot, link, jpath, options=FAST)
    assert s.state == "done" and s.window["resent"] > 0 and s.reconnects >= 1
    assert "WATCHDOG" in s.faults_cleared and s.first_row == 0 and s.applied == m
    np.testing.assert_array_equal(read_journal(jpath).rows.row, np.arange(m))
    assert _rows_applied(board) == list(range(m))  # exactly once, in order, on the board
    assert board.faults == 0  # and nothing latched after the end


def test_a_new_job_primes_the_empty_line_at_its_first_set_point(
        tmp_path: Path, robot: Robot) -> None:
    from hoseprint.process import PumpLine

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=2.0, layers=1, flow_lpm=10.0)
    board = SimBoard(robot)
    runs: list[tuple[float, float]] = []  # (start, end) board time of each pump run
    step = board.step

    row0_at: list[float] = []

    def watch() -> None:
        was = board.plant.pump_on
        step()
        if not row0_at and board.applied and board.applied[-1] == INDEX_STRIDE:
            row0_at.append(board.t_s)
        if board.plant.pump_on and not was:
            runs.append((board.t_s, board.t_s))
        elif board.plant.pump_on:
            runs[-1] = (runs[-1][0], board.t_s)

    board.step = watch  # type: ignore[method-assign]
    s = run_program(path, robot, SimLink(board, "max"), tmp_path / "j.sqlite",
                options=RunOptions(manual_platform=False))
    line = PumpLine.from_robot(robot)
    want = line.priming_s(10.0)  # dead time + 12.97 L at 10 L/min: 78.8 s
    assert s.state == "done" and s.priming_s == pytest.approx(want)
    # the pump starts the priming time (+ the 20 ms hold) before row 0 is applied, and runs
    # on into the program (which prints from its start, the dead time ahead)
    start, end = runs[0]
    assert row0_at[0] - start == pytest.approx(want + 0.020, abs=0.003)
    assert end > row0_at[0]
    j = read_journal(tmp_path / "j.sqlite")
    assert [e.kind for e in j.events][:3] == ["start", "prime", "approach"]
    np.testing.assert_array_equal(j.rows.row, np.arange(len(prog.t_s)))
    assert _rows_applied(board) == list(range(len(prog.t_s)))
