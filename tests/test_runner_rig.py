"""``hoseprint run`` at a rig, as issue 18 attacked it: a board in its own process behind a
real pty (``tests/runner_simserver.py``), a cable that is pulled and comes back under the
same name (``tests/runner_ptyproxy.py``), signals, a second runner, a disk that fills, the
reset of a first open. The judge is the board's own log (every new ``last_applied_index``,
fault bits and state, in board time), never the runner's journal alone.

Waits are on events the processes write (the journal's rows, a line on the runner's
stderr, the server's log), each with a deadline; none is a sleep.
"""

from __future__ import annotations

import collections
import queue
import resource
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from hoseprint.robot import Robot
from hoseprint.runner import read_journal
from hoseprint.runner.check import INDEX_STRIDE
from runner_programs import circle_program

ROOT = Path(__file__).resolve().parents[1]
HOSEPRINT = [sys.executable, "-m", "hoseprint.cli"]
WATCHDOG_MS = 1000

pytestmark = pytest.mark.slow


def _until(cond: Callable[[], bool], timeout_s: float, what: str,
           runner: _Runner | None = None) -> None:
    """Wait for ``cond`` (a condition another process makes true), polling its files; with
    ``runner``, fail at once when it has ended, and show what it said."""
    end = time.monotonic() + timeout_s
    while not cond():
        said = "" if runner is None else f"; the runner said {''.join(runner.err)[-2000:]!r}"
        if runner is not None and runner.proc.poll() is not None:
            raise AssertionError(f"the runner ended (exit {runner.proc.returncode}) before "
                                 f"{what}{said}")
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}{said}")
        select_wait(0.02)


def select_wait(s: float) -> None:
    import select

    select.select([], [], [], s)


def _rows(journal: Path) -> int:
    import sqlite3

    try:
        con = sqlite3.connect(f"file:{journal}?mode=ro", uri=True, timeout=5)
        try:
            return int(con.execute("SELECT COUNT(*) FROM applied").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0


@pytest.fixture
def robot_file(tmp_path: Path) -> Path:
    """The prototype with a 1 s watchdog (a shared machine deschedules the board's server)."""
    d = Robot.prototype().to_dict()
    d["drive"] = {**d["drive"], "watchdog_ms": WATCHDOG_MS}
    path = tmp_path / "robot.toml"
    Robot.from_dict(d).to_file(path)
    return path


class _Server:
    def __init__(self, tmp: Path, robot_file: Path, *extra: str) -> None:
        self.log = tmp / "board.log"
        self.proc = subprocess.Popen([sys.executable, str(ROOT / "tests" / "runner_simserver.py"),
                                      str(self.log), str(robot_file), *extra],
                                     stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        self.pty = self.proc.stdout.readline().strip()

    def lines(self, kind: str) -> list[list[str]]:
        return [ln.split()[1:] for ln in self.log.read_text().splitlines()
                if ln.startswith(kind + " ")]

    def rows(self) -> list[int]:
        """Program rows in the order the board applied them."""
        return [int(f[0]) // INDEX_STRIDE - 1 for f in self.lines("applied")
                if int(f[0]) % INDEX_STRIDE == 0 and int(f[0]) > 0]

    def stop(self) -> None:
        self.proc.kill()
        self.proc.wait()


@pytest.fixture
def server(tmp_path: Path, robot_file: Path) -> Iterator[_Server]:
    s = _Server(tmp_path, robot_file)
    try:
        yield s
    finally:
        s.stop()


def _exactly_once(rows: list[int], m: int) -> None:
    twice = [r for r, n in collections.Counter(rows).items() if n > 1]
    assert not twice, f"rows applied twice by the board: {twice[:10]}"
    assert rows == list(range(m))


class _Runner:
    """``hoseprint run`` in its own process, its stderr read line by line as it comes."""

    def __init__(self, args: list[str], **kw: object) -> None:
        self.proc = subprocess.Popen([*HOSEPRINT, "run", *args], stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     **kw)  # type: ignore[call-overload]
        self.err: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.err.append(line)
            self._q.put(line)

    def wait_line(self, text: str, timeout_s: float) -> str:
        end = time.monotonic() + timeout_s
        while True:
            try:
                line = self._q.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no line with {text!r} on the runner's stderr; it said "
                                     f"{''.join(self.err)[-2000:]}") from None
            if text in line:
                return line

    def finish(self, timeout_s: float = 120) -> int:
        try:
            self.proc.wait(timeout_s)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(5)
        return int(self.proc.returncode)


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP"])
def test_a_signal_stops_in_order_with_the_board_held_then_resume_exactly_once(
        tmp_path: Path, server: _Server, robot_file: Path, sig: str) -> None:
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=4.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    args = [str(tmp_path / "program.csv"), "--port", server.pty, "--journal", str(journal),
            "--robot", str(robot_file), "--no-prime"]
    run = _Runner(args)
    _until(lambda: _rows(journal) >= 10, 60, "the first journaled rows", run)
    run.proc.send_signal(getattr(signal, sig))
    rc = run.finish()
    err = [ln for ln in run.err if ln.startswith("hoseprint run: error:")]
    # the documented exit of a stopped run that can be resumed, and its one line, said once
    assert rc == 3 and len(err) == 1 and f"stopped on {sig} after set-point" in err[0], run.err
    assert sum("stopped on" in ln for ln in run.err) == 1, run.err
    j = read_journal(journal)
    assert j.state == "stopped" and j.events[-1].kind == "stop"
    # the board, by its own log: no WATCHDOG after the runner went (HOLD, then ABORT: the
    # job ended, the idle board holds; a job left running would latch it) and it applied no
    # row the journal lacks
    assert not any(int(f[0]) & 1 for f in server.lines("faults")), server.lines("faults")
    assert server.rows()[-1] == j.last_row
    r = subprocess.run([*HOSEPRINT, "run", *args, "--resume"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    _exactly_once(server.rows(), len(prog.t_s))


def test_a_second_runner_is_refused_naming_the_first_and_job_control_keeps_working(
        tmp_path: Path, server: _Server, robot_file: Path) -> None:
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=20.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    args = [str(tmp_path / "program.csv"), "--port", server.pty, "--journal", str(journal),
            "--robot", str(robot_file), "--no-prime"]
    a = _Runner(args)
    _until(lambda: _rows(journal) >= 5, 60, "the first journaled rows", a)
    b = subprocess.run([*HOSEPRINT, "run", *args, "--resume"], capture_output=True, text=True,
                       timeout=60)
    assert b.returncode == 1 and len(b.stderr.strip().splitlines()) == 1, b.stderr  # run-time
    assert f"being run by another runner (pid {a.proc.pid})" in b.stderr
    other = tmp_path / "other.sqlite"
    c = subprocess.run([*HOSEPRINT, "run", str(tmp_path / "program.csv"), "--port", server.pty,
                        "--journal", str(other), "--robot", str(robot_file), "--no-prime"],
                       capture_output=True, text=True, timeout=60)
    held = c.stderr.split("held by pid ")[-1].strip().split(", ")
    assert c.returncode == 1 and str(a.proc.pid) in held, c.stderr  # a port in use: run-time
    assert a.proc.poll() is None  # A ran all along
    # nor can any other command reach the board mid-run (its HELLO would take the session)
    d = subprocess.run([*HOSEPRINT, "drive", "status", "--port", server.pty, "--robot",
                        str(robot_file)], capture_output=True, text=True, timeout=60)
    assert d.returncode == 1 and str(a.proc.pid) in d.stderr, d.stderr
    assert not other.exists()
    st = subprocess.run([*HOSEPRINT, "job", "status", "--journal", str(journal)],
                        capture_output=True, text=True)
    assert f"pid {a.proc.pid}" in st.stdout  # the refused runners cleared nothing
    p = subprocess.run([*HOSEPRINT, "job", "pause", "--journal", str(journal)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    _until(lambda: read_journal(journal).state == "paused", 30, "the pause")
    p = subprocess.run([*HOSEPRINT, "job", "resume", "--journal", str(journal)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert a.finish() == 0, "".join(a.err)
    _exactly_once(server.rows(), len(prog.t_s))


def test_a_pulled_cable_that_comes_back_on_the_same_name_is_reopened_in_the_same_run(
        tmp_path: Path, robot_file: Path) -> None:
    """The cable goes for seconds (the runner's descriptor fails) and comes back as a new
    pty under the same name: the runner closes and reopens the port, reporting each attempt,
    settles the board and finishes the run in the same process, each row once. The board's
    auto-reset is off (a stock Mega resets when its cable comes back, and the runner then
    stops as after any reset: ``test_a_board_reset_mid_run_behind_a_pty_is_refused_...``); with
    it on, whether the rig saw the cable go before it came back was a race of its polling."""
    server = _Server(tmp_path, robot_file, "--no-reset-on-open")
    try:
        _pulled_cable(tmp_path, server, robot_file)
    finally:
        server.stop()


def _pulled_cable(tmp_path: Path, server: _Server, robot_file: Path) -> None:
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=6.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    name = str(tmp_path / "ttyBOARD")
    proxy = [sys.executable, str(ROOT / "tests" / "runner_ptyproxy.py"), name, server.pty]

    def cable() -> subprocess.Popen[str]:
        p = subprocess.Popen(proxy, stdout=subprocess.PIPE, text=True)
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
        return p

    first = cable()
    run = _Runner([str(tmp_path / "program.csv"), "--port", name, "--journal", str(journal),
                   "--robot", str(robot_file), "--no-prime"])
    second = None
    try:
        _until(lambda: _rows(journal) >= 20, 60, "the first journaled rows", run)
        first.kill()
        first.wait()
        run.wait_line("link lost", 30)
        run.wait_line("reconnect attempt 3 failed", 30)  # it keeps trying, and says so
        second = cable()
        assert run.finish() == 0, "".join(run.err)
    finally:
        for p in (first, second):
            if p is not None:
                p.kill()
                p.wait()
    j = read_journal(journal)
    assert j.state == "done"
    recon = [e.detail for e in j.events if e.kind == "reconnect"]
    assert any("the port reopened" in d for d in recon), recon
    _exactly_once(server.rows(), len(prog.t_s))
    np.testing.assert_array_equal(j.rows.row, np.arange(len(prog.t_s)))


def test_a_full_disk_stops_in_order_and_the_resume_finishes(
        tmp_path: Path, server: _Server, robot_file: Path) -> None:
    """The runner may write files of at most 120 kB (the operating system's own limit,
    RLIMIT_FSIZE): the journal fills mid-run. One named line, the board held (idle, no
    WATCHDOG), and a resume without the limit finishes exactly once."""
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=6.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    args = [str(tmp_path / "program.csv"), "--port", server.pty, "--journal", str(journal),
            "--robot", str(robot_file), "--no-prime"]

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (120_000, 120_000))

    run = _Runner(args, preexec_fn=limit)
    rc = run.finish()
    err = [ln for ln in run.err if ln.startswith("hoseprint run: error:")]
    assert rc == 3 and len(err) == 1, run.err  # stopped, resumable
    assert "journal write that failed" in err[0] and "the board holds" in err[0], err
    assert "Traceback" not in "".join(run.err)
    assert not any(int(f[0]) & 1 for f in server.lines("faults")), server.lines("faults")
    r = subprocess.run([*HOSEPRINT, "run", *args, "--resume"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    _exactly_once(server.rows(), len(prog.t_s))
    np.testing.assert_array_equal(read_journal(journal).rows.row, np.arange(len(prog.t_s)))


def test_the_boot_reset_of_a_first_open_is_waited_for_and_hupcl_is_off(
        tmp_path: Path, server: _Server, robot_file: Path) -> None:
    """The virtual rig resets its board when its port is first opened (DTR rises) and the
    bootloader swallows what arrives for a second. A link that waits for the boot gets its
    first HELLO answered (nothing resent, nothing lost to the bootloader), with the reset
    cause EXTERNAL; the port is left with HUPCL off, so the next open resets nothing."""
    import termios

    from hoseprint.drive.client.board import Board
    from hoseprint.drive.link import SerialLink
    from hoseprint.drive.protocol.wire import reset_cause_names

    robot = Robot.from_file(robot_file)
    patient = SerialLink(server.pty, boot_wait_s=1.5)
    board = Board(patient, robot)
    hr = board.connect()
    assert reset_cause_names(hr.reset_cause) == ["EXTERNAL"] and board.configured_it
    assert board.window.stats.resent == 0  # the first HELLO was heard
    assert not termios.tcgetattr(patient._s.fileno())[2] & termios.HUPCL
    patient.close()
    again = SerialLink(server.pty)  # HUPCL off: this open does not reset it
    assert Board(again, robot).connect().config_crc == hr.config_crc  # still configured
    again.close()
    assert [f[0] for f in server.lines("reset")] == ["dtr"]  # one reset: the first open


def test_a_board_reset_mid_run_behind_a_pty_is_refused_and_repeats_nothing(
        tmp_path: Path, server: _Server, robot_file: Path) -> None:
    """The board resets mid-run (its reset pin): the runner tells it from the boot reset by
    its cause and its lost record, refuses, naming the uncertain rows; by the board's log no
    row was applied twice."""
    circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=6.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    run = _Runner([str(tmp_path / "program.csv"), "--port", server.pty, "--journal",
                   str(journal), "--robot", str(robot_file), "--no-prime"])
    _until(lambda: _rows(journal) >= 20, 60, "the first journaled rows", run)
    server.proc.send_signal(signal.SIGUSR1)
    rc = run.finish()
    err = [ln for ln in run.err if ln.startswith("hoseprint run: error:")]
    assert rc == 3 and len(err) == 1, run.err  # refused, resumable once confirmed
    assert "the board reset (reset cause EXTERNAL" in err[0] and "--confirm-reset" in err[0]
    assert [f[0] for f in server.lines("reset")] == ["dtr", "console"]
    rows = server.rows()
    assert len(rows) == len(set(rows)) and rows == sorted(rows)
    assert read_journal(journal).state == "faulted"


def test_a_runner_stopped_past_the_watchdog_in_the_run_that_configured_the_board_goes_on(
        tmp_path: Path, server: _Server, robot_file: Path) -> None:
    """A fresh rig: the run's first open resets the board and the run configures it. The
    runner is then stopped (SIGSTOP) until the board's own log shows WATCHDOG, and let go on
    (SIGCONT): the board held with its record intact, so the run clears WATCHDOG and
    finishes in the same process, each row once by the board's log (it refused: "the board
    reset ... unconfigured ... --confirm-reset", exit 3)."""
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=6.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    run = _Runner([str(tmp_path / "program.csv"), "--port", server.pty, "--journal",
                   str(journal), "--robot", str(robot_file), "--no-prime"])
    _until(lambda: _rows(journal) >= 20, 60, "the first journaled rows")
    run.proc.send_signal(signal.SIGSTOP)
    try:
        _until(lambda: any(int(f[0]) & 1 for f in server.lines("faults")), 30,
               "WATCHDOG in the board's log")
    finally:
        run.proc.send_signal(signal.SIGCONT)
    assert run.finish() == 0, "".join(run.err)
    j = read_journal(journal)
    assert j.state == "done" and "reset" not in [e.kind for e in j.events]
    assert [f[0] for f in server.lines("reset")] == ["dtr"]  # reset once: the first open
    _exactly_once(server.rows(), len(prog.t_s))
