"""``hoseprint run`` and ``hoseprint job`` as a person uses them: subprocesses, signals, a real
pty to a board in another process (``tests/runner_simserver.py``), the firmware in simavr.

The board's own record is the server's log (every new ``last_applied_index``, every change
of its fault bits, when bytes arrived, all in board time); the journal is read back with
SQLite.
"""

from __future__ import annotations

import csv
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from hoseprint import cli
from hoseprint.robot import Robot
from hoseprint.runner import read_journal
from hoseprint.runner.check import INDEX_STRIDE
from runner_programs import circle_program

ROOT = Path(__file__).resolve().parents[1]
HOSEPRINT = [sys.executable, "-m", "hoseprint.cli"]
WATCHDOG_MS = 1000


def _applied_rows(journal: Path) -> int:
    try:
        con = sqlite3.connect(f"file:{journal}?mode=ro", uri=True, timeout=5)
        try:
            return int(con.execute("SELECT COUNT(*) FROM applied").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _state(journal: Path) -> str:
    return read_journal(journal).state


def _wait(cond: object, timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():  # type: ignore[operator]
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def robot_file(tmp_path: Path) -> Path:
    """The prototype with a 1 s watchdog: the CI machine is shared, and a host (or a board
    server) descheduled for more than 200 ms trips the default one; the watchdog's latency is
    checked against the configured value, and at 200 ms in tests/test_runner.py."""
    d = Robot.prototype().to_dict()
    d["drive"] = {**d["drive"], "watchdog_ms": WATCHDOG_MS}
    path = tmp_path / "robot.toml"
    Robot.from_dict(d).to_file(path)
    return path


@pytest.fixture
def board_server(tmp_path: Path, robot_file: Path) -> Iterator[tuple[str, Path]]:
    log = tmp_path / "board.log"
    srv = subprocess.Popen([sys.executable, str(ROOT / "tests" / "runner_simserver.py"),
                            str(log), str(robot_file)], stdout=subprocess.PIPE, text=True)
    try:
        assert srv.stdout is not None
        yield srv.stdout.readline().strip(), log
    finally:
        srv.kill()
        srv.wait()


def _board_log(log: Path) -> tuple[list[int], list[tuple[int, float]], list[float]]:
    applied, faults, rx = [], [], []
    for line in log.read_text().splitlines():
        f = line.split()
        if f[0] == "applied":
            applied.append(int(f[1]))
        elif f[0] == "faults":
            faults.append((int(f[1]), float(f[2])))
        elif f[0] == "rx":
            rx.append(float(f[1]))
    return applied, faults, rx


@pytest.mark.slow
def test_sigkill_mid_job_then_resume_no_gap_no_repeat(
        tmp_path: Path, board_server: tuple[str, Path], robot_file: Path) -> None:
    pty, log = board_server
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=4.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    cmd = [*HOSEPRINT, "run", str(tmp_path / "program.csv"), "--port", pty,
           "--journal", str(journal), "--robot", str(robot_file), "--no-prime"]
    host = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait(lambda: _applied_rows(journal) >= 5, 60, "the first journaled rows")
    host.send_signal(signal.SIGKILL)
    host.wait()
    killed_at = _applied_rows(journal)
    # the board stopped by itself: WATCHDOG within watchdog_ms (+ one period) of the last bytes
    _wait(lambda: any(bits & 1 for bits, _ in _board_log(log)[1]), 60,
          "the board's WATCHDOG, in its own log")
    applied, faults, rx = _board_log(log)
    # what the board applied that the killed host never journaled: the resume's reconcile
    before = [v // INDEX_STRIDE - 1 for v in applied if v % INDEX_STRIDE == 0 and v > 0]
    unjournaled = before[-1] + 1 - killed_at
    wd = [t for bits, t in faults if bits & 1]
    assert wd, "the board never latched WATCHDOG"
    last_rx = max(t for t in rx if t <= wd[0])
    assert wd[0] - last_rx <= WATCHDOG_MS / 1000 + 0.001 + 0.010  # 10 ms: the log's rx step
    assert wd[0] - last_rx >= WATCHDOG_MS / 1000 - 0.010
    r = subprocess.run([*cmd, "--resume", "--json"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    j = read_journal(journal)
    m = len(prog.t_s)
    assert j.state == "done"
    np.testing.assert_array_equal(j.rows.row, np.arange(m))  # no gap, no repeat
    applied, _, _ = _board_log(log)
    rows = [v // INDEX_STRIDE - 1 for v in applied if v % INDEX_STRIDE == 0]
    assert rows == list(range(m))  # the board applied every row once, in order
    kinds = [e.kind for e in j.events]
    assert kinds.count("fault") == 1 and "WATCHDOG" in j.events[kinds.index("fault")].detail
    assert killed_at <= m
    # the reconcile path ran, for exactly the rows the board applied after the last commit
    # (its queue ran on after the kill until the watchdog): journaled from the board's report
    assert unjournaled > 0, (killed_at, before[-1])
    rec = [e.detail for e in j.events if e.kind == "reconcile"]
    assert len(rec) == 1 and rec[0].startswith(f"{unjournaled} set-points {killed_at}…"), rec


@pytest.mark.slow
def test_sigint_pauses_job_resume_continues_second_sigint_aborts(
        tmp_path: Path, robot_file: Path) -> None:
    circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=3.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    cmd = [*HOSEPRINT, "run", str(tmp_path / "program.csv"), "--journal", str(journal),
           "--speedup", "1", "--robot", str(robot_file), "--no-prime"]
    host = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        _wait(lambda: _applied_rows(journal) >= 10, 60, "the first journaled rows")
        host.send_signal(signal.SIGINT)
        _wait(lambda: _state(journal) == "paused", 10, "the pause")
        # a paused journal holds every row the board applied (the runner journals them once
        # the board's clock has stopped, then the state: stream.py's _hold)
        held = _applied_rows(journal)
        time.sleep(1.0)  # not a synchronisation: the second watched for rows while held
        assert _applied_rows(journal) == held  # nothing applied while held
        st = subprocess.run([*HOSEPRINT, "job", "status", "--journal", str(journal)],
                            capture_output=True, text=True)
        assert st.returncode == 0 and st.stdout.startswith("job paused:")
        assert f"pid {host.pid}" in st.stdout
        r = subprocess.run([*HOSEPRINT, "job", "resume", "--journal", str(journal)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        _wait(lambda: _state(journal) == "running", 10, "the resume")
        _wait(lambda: _applied_rows(journal) > held + 5, 30, "rows after the resume")
        host.send_signal(signal.SIGINT)  # pause again ...
        _wait(lambda: _state(journal) == "paused", 10, "the second pause")
        host.send_signal(signal.SIGINT)  # ... and abort
        _, err = host.communicate(timeout=30)
    finally:
        if host.poll() is None:
            host.kill()
    assert host.returncode == 3, err  # an aborted run is stopped and resumable: exit 3
    assert "aborted after set-point" in err and "--resume" in err
    j = read_journal(journal)
    assert j.state == "aborted"
    kinds = [e.kind for e in j.events]
    assert kinds.count("pause") == 2 and "resume" in kinds and kinds[-1] == "abort"
    no_runner = subprocess.run([*HOSEPRINT, "job", "resume", "--journal", str(journal)],
                               capture_output=True, text=True)
    assert no_runner.returncode == 2
    assert "no runner is running the job" in no_runner.stderr
    assert len(no_runner.stderr.strip().splitlines()) == 1


# -- bad inputs: one line, exit 2, before anything moves -------------------------------------
def _table(path: Path) -> tuple[list[str], list[str], list[list[str]]]:
    lines = path.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    rows = list(csv.reader([ln for ln in lines if not ln.startswith("#")]))
    return head, rows[0], rows[1:]


def _write(path: Path, head: list[str], cols: list[str], rows: list[list[str]]) -> None:
    text = "\n".join(head + [",".join(cols)] + [",".join(r) for r in rows]) + "\n"
    path.write_text(text)


def _bad(tmp_path: Path, name: str, edit: object) -> Path:
    src = tmp_path / "good.csv"
    if not src.exists():
        circle_program(src, Robot.prototype(), seconds=2.0)
    head, cols, rows = _table(src)
    head, cols, rows = edit(head, cols, rows)  # type: ignore[operator]
    out = tmp_path / name
    _write(out, head, cols, rows)
    return out


def _drop_tendon(head: list[str], cols: list[str], rows: list[list[str]]) -> tuple:
    k = cols.index("l_6_m")
    head = [h if not h.startswith("# columns:") else f"# columns: {len(cols) - 1}" for h in head]
    return head, cols[:k] + cols[k + 1:], [r[:k] + r[k + 1:] for r in rows]


def _set(col: str, row: int, fn: object) -> object:
    def edit(head: list[str], cols: list[str], rows: list[list[str]]) -> tuple:
        k = cols.index(col)
        rows[row][k] = str(fn(float(rows[row][k])))  # type: ignore[operator]
        return head, cols, rows
    return edit


def _rename_robot(head: list[str], cols: list[str], rows: list[list[str]]) -> tuple:
    return [("# robot: another robot" if h.startswith("# robot:") else h) for h in head], \
        cols, rows


@pytest.mark.parametrize(("name", "edit", "message"), [
    ("five.csv", _drop_tendon, r"5 tendon lengths per set-point .*has 6 tendons: a program "
                               r"for another robot"),
    ("travel.csv", _set("l_2_m", 40, lambda v: v + 0.5),
     r"set-point 40, tendon 2: length .* m is outside the travel"),
    ("speed.csv", _set("l_3_m", 60, lambda v: v + 0.01),
     r"set-point 60, tendon 3: speed .* exceeds the robot's max_tendon_speed_mps"),
    ("flow.csv", _set("flow_lpm", 70, lambda v: 80.0),
     r"set-point 70: flow_lpm 80.0 L/min is outside the pump's \[0, 50\] L/min"),
    ("robot.csv", _rename_robot, r"planned for robot 'another robot', this robot is"),
    ("cell.csv", _set("t_s", 50, lambda v: "abc"), r"cell.csv: line 61: 'abc' is not a number"),
])
def test_bad_program_is_one_line_exit_2_before_anything_moves(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, edit: object,
        message: str) -> None:
    path = _bad(tmp_path, name, edit)
    journal = tmp_path / f"{name}.sqlite"
    assert cli.main(["run", str(path), "--speedup", "max", "--journal", str(journal)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("hoseprint run: error: ")
    import re

    assert re.search(message, err), err
    assert not journal.exists()  # refused before the board was reached


def test_truncated_program_is_refused(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "good.csv"
    circle_program(src, Robot.prototype(), seconds=2.0)
    text = src.read_text()
    cut = tmp_path / "cut.csv"
    cut.write_text(text[: len(text) - 40])  # mid-line
    assert cli.main(["run", str(cut), "--speedup", "max"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "cut.csv" in err
    assert "values" in err or "line" in err
    assert not (tmp_path / "journal.sqlite").exists()


def test_run_on_the_sim_prints_a_summary_json(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    import json

    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=2.0)
    assert cli.main(["run", str(tmp_path / "program.csv"), "--speedup", "max", "--json",
                     "--no-prime"]) == 0
    s = json.loads(capsys.readouterr().out)
    m = len(prog.t_s)
    assert s["state"] == "done" and s["last_row"] == m - 1 and s["applied"] == m
    assert 0 < s["journal_fraction"] < 1
    st = subprocess.run([*HOSEPRINT, "job", "status", "--journal",
                         str(tmp_path / "journal.sqlite"), "--json"], capture_output=True,
                        text=True)
    got = json.loads(st.stdout)
    assert got["state"] == "done" and got["applied"] == m and got["last_index"] == m - 1
    assert got["runner_alive"] is False


def test_help_has_examples(capsys: pytest.CaptureFixture[str]) -> None:
    for cmd in (["run", "--help"], ["job", "--help"]):
        with pytest.raises(SystemExit):
            cli.main(cmd)
        assert "example" in capsys.readouterr().out


@pytest.mark.slow
def test_a_short_program_on_simavr_end_to_end(tmp_path: Path) -> None:
    r = subprocess.run(["make", "-s", "firmware", "simavr-harness"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, f"make firmware simavr-harness failed:\n{r.stdout}\n{r.stderr}"
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=2.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    r = subprocess.run([*HOSEPRINT, "run", str(tmp_path / "program.csv"), "--port", "simavr",
                        "--journal", str(journal), "--json", "--no-prime"],
                       capture_output=True, text=True,
                       timeout=180, stdin=subprocess.DEVNULL, env={**os.environ})
    assert r.returncode == 0, r.stderr
    j = read_journal(journal)
    m = len(prog.t_s)
    assert j.state == "done" and j.identity.firmware_version == "0.2.0"
    np.testing.assert_array_equal(j.rows.row, np.arange(m))
    # the firmware's encoders follow the commanded motion: each tendon's measured travel is
    # its commanded travel (a board that never moved would show none), within the tracking
    # lag, which is small against the motion (not a fixed bound larger than the motion)
    cmd, meas = j.rows.commanded_m, j.rows.measured_m
    travel = np.ptp(cmd, axis=0)
    assert travel.max() > 2e-3  # the program moves the tendons by millimetres
    count = Robot.prototype().drive.metres_per_count
    np.testing.assert_allclose(np.ptp(meas, axis=0), travel, rtol=0.2, atol=3 * count)
    assert np.abs(meas - cmd).max() < 0.25 * travel.max()


def test_run_with_faults_on_the_sim_link(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    import json

    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=2.0)
    assert cli.main(["run", str(tmp_path / "program.csv"), "--speedup", "max", "--json",
                     "--no-prime", "--faults", "drop=0.1,corrupt=0.1,duplicate=0.1,seed=2"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["state"] == "done" and s["applied"] == len(prog.t_s)
    assert s["window"]["resent"] > 0
    np.testing.assert_array_equal(read_journal(tmp_path / "journal.sqlite").rows.row,
                                  np.arange(len(prog.t_s)))
    assert cli.main(["run", str(tmp_path / "program.csv"), "--journal",
                     str(tmp_path / "x.sqlite"), "--faults", "drop=2"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "drop must be a probability" in err
