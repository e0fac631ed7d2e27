"""Before and at a run's start: the program check bounded, the priming at the print's flow and
of any length, a refused run that leaves no journal claiming to run, every ``--speedup`` the
help allows (issue 18 item 11, issue 17 items 3 and 5). The references: the board's own
record (``SimBoard``), the program's own columns, SQLite read back."""

from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.plan.pipeline.programfile import ProgramFormatError
from hoseprint.robot import Robot
from hoseprint.runner import (
    RunOptions,
    RunProgress,
    check_program,
    read_journal,
    run_program,
)
from hoseprint.runner.check import INDEX_STRIDE
from runner_programs import circle_program

FAST = RunOptions(manual_platform=False, prime=False)


@pytest.fixture
def robot() -> Robot:
    return Robot.prototype()


def _rows_applied(board: SimBoard) -> list[int]:
    return [v // INDEX_STRIDE - 1 for v in board.applied if v % INDEX_STRIDE == 0 and v > 0]


# -- the program check, bounded (issue 18, item 11) --------------------------------------------
def test_an_endless_line_is_refused_as_soon_as_read_in_bounded_memory(
        tmp_path: Path, robot: Robot) -> None:
    """A 64 MB program of one line (no newline anywhere): refused naming the line before more
    than a line's worth of it is in memory."""
    path = tmp_path / "one_line.csv"
    with open(path, "w") as fh:
        block = "1.0," * 16_384
        for _ in range(1024):
            fh.write(block)
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(ProgramFormatError, match=r"line 1 is longer than 65536 characters"):
        check_program(path, robot)
    took = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 2_000_000, f"{peak} bytes held for one line"
    assert took < 5.0  # the file is never read to its end (64 MB at once took seconds)


def test_a_data_line_longer_than_its_columns_allow_is_refused(
        tmp_path: Path, robot: Robot) -> None:
    path = tmp_path / "program.csv"
    circle_program(path, robot, seconds=1.0)
    lines = path.read_text().splitlines()
    body = [k for k, ln in enumerate(lines) if ln and not ln.startswith("#")]
    lines[body[5]] += "," + "9" * 100_000  # one cell of 10^5 digits
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ProgramFormatError, match=rf"line {body[5] + 1} is longer than"):
        check_program(path, robot)


@pytest.mark.parametrize(("column", "value", "message"), [
    ("printing", "7", r"printing is 7\.0; it must be 0 or 1"),
    ("printing", "0.5", r"printing is 0\.5; it must be 0 or 1"),
    ("layer", "1.5", r"layer is 1\.5; it must be a whole number >= 0"),
    ("layer", "-1", r"layer is -1\.0; it must be a whole number >= 0"),
])
def test_printing_and_layer_take_only_the_values_the_format_allows(
        tmp_path: Path, robot: Robot, column: str, value: str, message: str) -> None:
    path = tmp_path / "program.csv"
    circle_program(path, robot, seconds=1.0)
    lines = path.read_text().splitlines()
    head = next(k for k, ln in enumerate(lines) if ln and not ln.startswith("#"))
    cols = lines[head].split(",")
    cells = lines[head + 11].split(",")
    cells[cols.index(column)] = value
    lines[head + 11] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ProgramFormatError, match=rf"line {head + 12}: {message}"):
        check_program(path, robot)


def test_the_checks_messages_print_plain_numbers(tmp_path: Path, robot: Robot) -> None:
    """Every refusal of a bad value, for each column of a program: never ``np.float64(...)``."""
    from hoseprint.errors import HoseprintError

    src = tmp_path / "good.csv"
    circle_program(src, robot, seconds=1.0)
    lines = src.read_text().splitlines()
    head = next(k for k, ln in enumerate(lines) if ln and not ln.startswith("#"))
    cols = lines[head].split(",")
    seen = 0
    for c in range(len(cols)):
        for value in ("50", "-50", "1e9", "7"):
            bad = list(lines)
            cells = bad[head + 20].split(",")
            cells[c] = value
            bad[head + 20] = ",".join(cells)
            path = tmp_path / "bad.csv"
            path.write_text("\n".join(bad) + "\n")
            try:
                check_program(path, robot)
            except HoseprintError as e:
                seen += 1
                assert "np." not in str(e) and "float64" not in str(e), str(e)
    assert seen > 20  # most of them are refused


# -- priming (issue 17, item 3) ------------------------------------------------------------
def test_the_line_is_primed_at_the_prints_flow_not_at_its_first_rows(
        tmp_path: Path, robot: Robot) -> None:
    """The print's flow ramps up from a tenth over its first printing rows (as the planner's
    acceleration does): the priming runs at the print's flow, for the line's volume at it."""
    from hoseprint.drive.mapping import DriveMap
    from hoseprint.plan.pipeline.programfile import read_program, write_program
    from hoseprint.process import PumpLine

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=3.0, layers=1, flow_lpm=10.0)
    first = int(np.flatnonzero(prog.printing)[0])
    flow = prog.flow_lpm.copy()
    flow[first:first + 20] = np.linspace(1.0, 10.0, 20)  # the ramp: 1 L/min first
    write_program(type(prog)(**{**prog.__dict__, "flow_lpm": flow}), path)
    assert read_program(path).flow_lpm[first] == pytest.approx(1.0)
    board = SimBoard(robot)
    on: list[tuple[float, int]] = []
    step = board.step

    row0: list[float] = []

    def watch() -> None:
        step()
        if not row0 and board.applied.total and board.applied[-1] == INDEX_STRIDE:
            row0.append(board.t_s)
        if board.plant.pump_on and not row0:  # the priming, before row 0 is applied
            on.append((board.t_s, board.plant.pump_permille))

    board.step = watch  # type: ignore[method-assign]
    s = run_program(path, robot, SimLink(board, "max"), tmp_path / "j.sqlite",
                    options=RunOptions(manual_platform=False))
    want_s = PumpLine.from_robot(robot).priming_s(10.0)  # at the print's 10 L/min: 78.8 s
    assert s.state == "done" and s.priming_s == pytest.approx(want_s)
    permille = int(DriveMap.from_robot(robot).pump_permille(10.0))
    t = np.array([a for a, _ in on])
    pm = np.array([b for _, b in on])
    assert t[-1] - t[0] == pytest.approx(want_s, abs=0.03)  # the pump ran that long
    assert np.all(pm == permille)  # at the print's flow (the first rows' 1 L/min: 20 ‰)
    ev = [e.detail for e in read_journal(tmp_path / "j.sqlite").events if e.kind == "prime"]
    assert ev and "at 10 L/min (the print's flow)" in ev[0]


class _PumpRecord:
    """The sim board's pump, measured every control period until the board applies row 0:
    the litres it pumped (its plant's flow, ``PumpModel.q_max_m3_h`` at the per mille the
    core writes), how many times it started and the litres of each start."""

    def __init__(self, board: SimBoard) -> None:
        self.litres = 0.0
        self.starts = 0
        self.per_start: list[float] = []  # the litres of each start
        self._on = False
        self._row0 = False
        q_lpm = board.plant.pump.q_max_m3_h * 1000.0 / 60.0
        step = board.step

        def watch() -> None:
            step()
            if board.applied.total and board.applied[-1] == INDEX_STRIDE:
                self._row0 = True
            p = board.plant
            on = p.pump_on and not self._row0
            if on:
                if not self._on:
                    self.starts += 1
                    self.per_start.append(0.0)
                dv = q_lpm * p.pump_permille / 1000.0 * board.period_s / 60.0
                self.litres += dv
                self.per_start[-1] += dv
            self._on = on

        board.step = watch  # type: ignore[method-assign]


@pytest.mark.parametrize("how", ["stop", "watchdog"])
def test_a_priming_stopped_half_way_primes_only_the_rest(
        tmp_path: Path, robot: Robot, how: str) -> None:
    """The priming stops when the pump has filled half the line: a stop (SIGTERM) and a
    resume in a new call, or a WATCHDOG trip (the host's frames withheld 0.4 s) and the
    restart in the same call. By the sim pump's own record the line takes its volume
    (``PumpLine.volume_l``) and the pump's dead time at each of its two starts, not the
    half and then the whole again (at a fault, what the pump ran after the last status is
    primed again: never less than the line's volume)."""
    from hoseprint.process import PumpLine
    from hoseprint.runner import RunControl
    from hoseprint.runner.options import RunStoppedError
    from runner_links import Withhold

    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=3.0, layers=1, flow_lpm=10.0)
    line = PumpLine.from_robot(robot)
    board = SimBoard(robot)
    pump = _PumpRecord(board)
    half = lambda: pump.litres >= 0.5 * line.volume_l  # noqa: E731
    jpath = tmp_path / "j.sqlite"
    opts = RunOptions(manual_platform=False)
    if how == "stop":
        control = RunControl()

        def on(p: RunProgress) -> None:
            if half():
                control.stop("SIGTERM")

        with pytest.raises(RunStoppedError, match="stopped on SIGTERM"):
            run_program(path, robot, SimLink(board, "max"), jpath, options=opts,
                        control=control, progress=on)
        assert 0.5 * line.volume_l <= pump.litres < 0.55 * line.volume_l
        s = run_program(path, robot, SimLink(board, "max"), jpath, options=RunOptions(
            manual_platform=False, resume=True))
    else:
        link = Withhold(SimLink(board, "max"), half, 0.4)
        s = run_program(path, robot, link, jpath, options=opts)
        assert link.released and s.sessions == 2
        assert [f for _, f in board.fault_events] == [1, 0]  # WATCHDOG tripped, cleared
    assert s.state == "done" and pump.starts == 2
    dead_l = 10.0 * line.dead_time_s / 60.0  # what the pump moves in its dead time
    over = pump.litres - (line.volume_l + 2 * dead_l)
    if how == "stop":  # held: the pump follows the board's clock to the stop, all seen
        assert over == pytest.approx(0.0, abs=0.01)
    else:  # a fault stops the pump at once: what it ran since the last status without one
        # (the watchdog's time and a poll) is not counted; the line is never short
        unseen_s = robot.drive.watchdog_ms / 1000.0 + 1.0 / opts.status_hz
        assert 0.0 <= over <= 10.0 * unseen_s / 60.0 + 0.005
    j = read_journal(jpath)
    ev = [e.detail for e in j.events if e.kind == "prime"]
    assert len(ev) == 2 and "primed already, by the board's record" in ev[1], ev
    left = float(ev[1].split(" L of ")[0])  # what the second priming was for
    first, second = pump.per_start
    rest = line.volume_l - (first - dead_l)  # the event's litres to two decimals
    assert rest - 0.005 <= left <= rest + (0.01 if how == "stop" else 10.0 * unseen_s / 60.0)
    assert second == pytest.approx(left + dead_l, abs=0.01)
    np.testing.assert_array_equal(j.rows.row, np.arange(len(prog.t_s)))


def test_a_priming_longer_than_the_fixed_gap_fits_its_session(robot: Robot, tmp_path: Path
                                                              ) -> None:
    """An hour of priming (a slow pump, a long line): the session's gap before the program
    grows with it (no refusal), the approach and the priming end 20 ms before row 0, and the
    first set-point's time is still on the board's clock."""
    from hoseprint.drive.protocol.messages import StatusReply
    from hoseprint.runner.options import T0_MS
    from hoseprint.runner.session import Session, program_rows
    from hoseprint.runner.start import HOLD_MS, approach, session_t0_ms

    path = tmp_path / "program.csv"
    circle_program(path, robot, seconds=2.0)
    info = check_program(path, robot)
    board = SimBoard(robot)
    from hoseprint.drive.client.board import Board
    from hoseprint.runner.journal import Journal, RunIdentity

    b = Board(SimLink(board, "max"), robot)
    b.connect()
    j = Journal.create(tmp_path / "j.sqlite", RunIdentity("p", "r", "0.2.0", 6))
    sess = Session(info, robot, b, j, FAST, None, None, False)
    r: StatusReply = b.status_reply()
    first = next(program_rows(path, 0, robot, b.map, 4096, t0_ms=0))
    prime_ms = 3_600_000
    appr = approach(sess, r, first.counts, None, prime_ms, 300)
    t0 = session_t0_ms(sess, first.t_s, appr.span_ms)
    assert t0 > T0_MS and t0 >= appr.span_ms
    first.t_ms += t0
    items = appr.items(first)
    assert items[0].t_ms >= 0 and items[-1].t_ms == first.t_ms - HOLD_MS
    assert items[-1].t_ms - items[-2].t_ms == prime_ms
    assert all(it.board_index < first.board_index for it in items)
    j.close()


def test_a_run_refused_before_anything_was_sent_leaves_no_journal_claiming_to_run(
        tmp_path: Path, robot: Robot) -> None:
    path = tmp_path / "program.csv"
    circle_program(path, robot, seconds=2.0)

    class Refused(Exception):
        pass

    def refuse(p: RunProgress) -> None:
        if p.message and p.message.startswith("streaming from"):
            raise Refused

    with pytest.raises(Refused):
        run_program(path, robot, SimLink(SimBoard(robot), "max"), tmp_path / "j.sqlite",
                    options=FAST, progress=refuse)
    assert read_journal(tmp_path / "j.sqlite").state == "stopped"


# -- --speedup (issue 17, item 5) ------------------------------------------------------------
@pytest.mark.parametrize("speedup", [2.0, 10.0, 15.0, 50.0, 1000.0])
def test_every_speedup_the_help_allows_runs_exactly_once_without_a_fault(
        tmp_path: Path, robot: Robot, speedup: float) -> None:
    """At 10× the watchdog's 200 ms are 20 ms of wall time; at 1000× this machine cannot
    keep the pace, and the board, in step with the host, runs as fast as it can instead of
    past its watchdog."""
    path = tmp_path / "program.csv"
    prog = circle_program(path, robot, seconds=2.0)
    board = SimBoard(robot)
    s = run_program(path, robot, SimLink(board, speedup), tmp_path / "j.sqlite", options=FAST)
    assert s.state == "done" and not list(board.fault_events)
    assert _rows_applied(board) == list(range(len(prog.t_s)))


@pytest.mark.slow
def test_an_example_job_plans_and_runs_with_the_defaults(tmp_path: Path) -> None:
    """``hoseprint plan examples/gcode_tower.toml`` then ``hoseprint run`` with the defaults
    (the line primed at the print's 2.25 L/min: 347 s, more than the 15 min gap once allowed
    at the ramp's 0.225), on the sim board as fast as it goes."""
    import json
    import subprocess

    root = Path(__file__).resolve().parents[1]
    exe = [sys.executable, "-m", "hoseprint.cli"]
    r = subprocess.run([*exe, "plan", str(root / "examples" / "gcode_tower.toml"), "-o",
                        str(tmp_path / "plan")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    program = tmp_path / "plan" / "program.csv"
    info = check_program(program, Robot.prototype())
    assert info.print_flow_lpm > 5 * info.first_printing_flow_lpm  # the ramp's first flow
    r = subprocess.run([*exe, "run", str(program), "--speedup", "max", "--json"],
                       capture_output=True, text=True, timeout=900, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    from hoseprint.process import PumpLine

    assert s["state"] == "done" and s["applied"] == info.n_setpoints
    assert s["priming_s"] == pytest.approx(
        PumpLine.from_robot(Robot.prototype()).priming_s(info.print_flow_lpm))
    assert read_journal(tmp_path / "plan" / "journal.sqlite").state == "done"
