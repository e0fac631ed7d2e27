"""The runner's side of issue 16 (``docs/runner.md``): index sanity, underruns reported and
ridden through, a program faster than the board carries refused, the board's own record of
its loop in the summary. On the sim board (its C core), through links that tamper with or
slow the traffic."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import pytest

from hoseprint.drive.protocol import Ack, AckCode, Parser, StatusReply, decode, encode
from hoseprint.drive.protocol.wire import Cmd
from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.robot import Robot
from hoseprint.runner import ProgramCheckError, RunError, RunOptions, read_journal, run_program

sys.path.insert(0, str(Path(__file__).parent))
from runner_programs import circle_program

FAST = RunOptions(manual_platform=False, prime=False)


@pytest.fixture
def robot() -> Robot:
    return Robot.prototype()


class _Tamper:
    """A link that rewrites the board's answers: ``ack`` maps a set-point index to the ACK
    code its answer gets; ``ahead`` adds to every STATUS_REPLY's last applied index (after
    ``ahead_after`` replies)."""

    def __init__(self, inner: SimLink, ack: dict[int, int] | None = None,
                 ahead: int = 0, ahead_after: int = 0) -> None:
        self.inner = inner
        self.ack = ack or {}
        self.ahead, self.ahead_after, self.replies = ahead, ahead_after, 0
        self._host = Parser("commands")
        self._board = Parser("replies")
        self._index_of: dict[int, int] = {}  # SEQ -> index of the SETPOINT sent with it

    def write(self, data: bytes) -> None:
        for f in self._host.feed(data):
            if f.cmd == Cmd.SETPOINT:
                self._index_of[f.seq] = int.from_bytes(f.payload[:4], "little")
        self.inner.write(data)

    def read(self, timeout_s: float) -> bytes:
        out = b""
        for f in self._board.feed(self.inner.read(timeout_s)):
            msg: Any = decode(f)
            if isinstance(msg, Ack) and self._index_of.get(msg.seq) in self.ack:
                msg = Ack(msg.seq, self.ack[self._index_of[msg.seq]])
            elif isinstance(msg, StatusReply) and self.ahead:
                self.replies += 1
                if self.replies > self.ahead_after and msg.last_applied_index != \
                        StatusReply.NONE_APPLIED:
                    msg = dataclasses.replace(
                        msg, last_applied_index=msg.last_applied_index + self.ahead)
            out += encode(f.seq, f.cmd, msg.pack())
        return out

    def now(self) -> float:
        return self.inner.now()

    def close(self) -> None:
        self.inner.close()


def _program(tmp_path: Path, robot: Robot, **kw: Any) -> Path:
    path = tmp_path / "program.csv"
    circle_program(path, robot, **kw)
    return path


def test_a_duplicate_for_an_index_never_sent_stops_the_job_with_an_error(
        tmp_path: Path, robot: Robot) -> None:
    from hoseprint.runner.options import board_index

    path = _program(tmp_path, robot, seconds=2.0)
    # the board says it has set-point 20 already (it holds a higher index: another job's)
    link = _Tamper(SimLink(SimBoard(robot), "max"), ack={board_index(20): AckCode.DUPLICATE})
    with pytest.raises(RunError, match=r"DUPLICATE to set-point index \d+, which this session "
                                       r"sent once"):
        run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST)
    j = read_journal(tmp_path / "j.sqlite")
    assert j.state == "faulted" and "index" in [e.kind for e in j.events]
    assert j.last_row < 20  # the job stopped there, not a success past it


def test_a_board_ahead_of_the_host_stops_the_job_with_an_error(
        tmp_path: Path, robot: Robot) -> None:
    path = _program(tmp_path, robot, seconds=2.0)
    link = _Tamper(SimLink(SimBoard(robot), "max"), ahead=1 << 20, ahead_after=20)
    with pytest.raises(RunError, match="the board is ahead of the host"):
        run_program(path, robot, link, tmp_path / "j.sqlite", options=FAST)
    j = read_journal(tmp_path / "j.sqlite")
    assert j.state == "faulted" and "index" in [e.kind for e in j.events]


def test_underruns_are_reported_and_the_job_goes_on(tmp_path: Path, robot: Robot) -> None:
    """A host that sends two set-points ahead and polls four times a second starves the
    board's queue: the board slows along the path to its floor rate (and holds when the
    queue runs dry), the runner journals the underrun and streams on; every row is applied
    once, the job taking longer than its program."""
    path = _program(tmp_path, robot, seconds=2.0)
    board = SimBoard(robot)
    s = run_program(path, robot, SimLink(board, "max"), tmp_path / "j.sqlite",
                    options=dataclasses.replace(FAST, lookahead=2, status_hz=4.0))
    assert s.state == "done" and s.faults == []
    assert s.underruns is not None and s.underruns >= 1  # the board's own count
    assert s.link_s > 2.0 * s.program_s  # slowed, not stopped for good
    j = read_journal(tmp_path / "j.sqlite")
    events = [e for e in j.events if e.kind == "underrun"]
    assert events and "going on as they arrive" in events[0].detail
    assert list(j.rows.row) == list(range(s.n_setpoints))


def test_a_program_faster_than_the_board_carries_is_refused(tmp_path: Path,
                                                            robot: Robot) -> None:
    path = _program(tmp_path, robot, seconds=2.0, rate_hz=200.0)
    with pytest.raises(ProgramCheckError, match=r"200\.0 set-points/s over 64 set-points .* "
                                                r"more than the 100 set-points/s"):
        run_program(path, robot, SimLink(SimBoard(robot), "max"), tmp_path / "j.sqlite",
                    options=FAST)


def test_the_summary_carries_the_boards_own_record_of_its_loop(tmp_path: Path,
                                                                robot: Robot) -> None:
    path = _program(tmp_path, robot, seconds=2.0)
    s = run_program(path, robot, SimLink(SimBoard(robot), "max"), tmp_path / "j.sqlite",
                    options=FAST)
    d = json.loads(json.dumps(s.to_dict()))  # `hoseprint run --json`
    for key in ("control_rate_hz", "max_step_gap_ms", "overruns", "underruns"):
        assert key in d, key
    assert d["control_rate_hz"] == pytest.approx(1000.0, rel=1e-3)  # the sim steps each ms
    assert d["overruns"] == 0 and d["max_step_gap_ms"] == pytest.approx(1.0)
    assert "control steps/s" in s.to_text()


def test_the_boards_tension_flag_is_journaled_and_the_job_goes_on(tmp_path: Path,
                                                                  robot: Robot) -> None:
    """A ``tension_limit_N`` the motors' duty passes while the circle is printed: the board
    sets its ``TENSION`` flag; the runner journals it (event ``tension``, naming the tendon
    and the board's estimate) once per episode and prints on: a report, not a stop. With the
    prototype's limit (10 kN) no such event."""
    low = dataclasses.replace(robot, drive=dataclasses.replace(robot.drive, tension_limit_N=50.0))
    path = _program(tmp_path, low, seconds=2.0)
    runs = {}
    for name, r in (("low", low), ("default", robot)):
        s = run_program(path, r, SimLink(SimBoard(r), "max"), tmp_path / f"{name}.sqlite",
                        options=FAST)
        assert s.state == "done" and s.faults == [], name
        runs[name] = read_journal(tmp_path / f"{name}.sqlite")
    events = [e for e in runs["low"].events if e.kind == "tension"]
    assert events, [e.kind for e in runs["low"].events]
    import re

    for e in events:
        m = re.search(r"estimates (\d+) N on tendon ([1-6]), at or over \[drive\] "
                      r"tension_limit_N \(50 N\)", e.detail)
        assert m and int(m.group(1)) >= 50, e.detail
    # once per episode, not once per poll (25 a second over the 2 s program)
    assert len(events) <= 5, len(events)
    assert list(runs["low"].rows.row) == list(range(len(runs["low"].rows.row)))
    assert not [e for e in runs["default"].events if e.kind == "tension"]
