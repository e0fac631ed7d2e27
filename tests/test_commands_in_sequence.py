"""A person at a powered board: ``drive status``, ``move``, ``jog``, ``zero``, ``clear``,
``measure`` and ``run`` typed one after another against one board, each once the line has
been quiet for longer than the board's watchdog — on the virtual rig (``hoseprint sim
serve``) and on the firmware's ELF in simavr, both reached by the pty path they print, each
command in its own process as typed.

Between the commands the board's own state is read from its console (the rig's ``state``
JSON: the core's faults, state, applied index, the plant's counts; the harness's ``state``
line: the plant's counts, the brake, the AVR's resets) and checked against what the
commands reported: an idle board whose host went away has no fault to clear and holds the
hose where the last command left it (docs/safety.md), and nothing resets it.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hoseprint.drive.mapping import DriveMap
from hoseprint.models import model
from hoseprint.robot import Robot
from hoseprint.runner import read_journal
from hoseprint.runner.check import INDEX_STRIDE

sys.path.insert(0, str(Path(__file__).parent))
from rigs import ROOT, PtyBoard, Rig, firmware_version, hoseprint, simavr_board, virtual_rig
from runner_programs import circle_program

pytestmark = pytest.mark.slow

WATCHDOG_MS = 1000  # a loaded CI machine may stall a host 200 ms; the gaps are longer still
GAP_S = WATCHDOG_MS / 1000 + 0.5  # the line quiet this long before the next command
TOL_M = 5e-4
HOLD = 3  # counts: a held target, the PI loop at rest (docs/hardware.md: within 3 counts)


@pytest.fixture(scope="module")
def robot_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = Robot.prototype().to_dict()
    d["drive"] = {**d["drive"], "watchdog_ms": WATCHDOG_MS}
    path = tmp_path_factory.mktemp("robot") / "robot.toml"
    Robot.from_dict(d).to_file(path)
    return path


@pytest.fixture(scope="module")
def built() -> None:
    import subprocess

    r = subprocess.run(["make", "-s", "firmware", "simavr-harness"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, f"make firmware simavr-harness failed:\n{r.stdout}\n{r.stderr}"


# -- the boards' own reports ---------------------------------------------------------------
def _harness_state(board: PtyBoard) -> dict[str, Any]:
    fields = dict(f.split("=", 1) for f in board.ask("state").split()[1:])
    return {"t_s": int(fields["t_us"]) / 1e6, "last_rx_s": int(fields["last_rx_us"]) / 1e6,
            "encoder_counts": [int(c) for c in fields["counts"].split(",")],
            "brake": int(fields["brake"]), "resets": int(fields["resets"])}


def _rig_state(rig: PtyBoard) -> dict[str, Any]:
    assert isinstance(rig, Rig)
    return rig.state()


def _quiet(state: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """Wait, on the board's own clock, until no byte has come for GAP_S; its state then."""
    end = time.monotonic() + 60.0
    while time.monotonic() < end:
        st = state()
        if st["last_rx_s"] is not None and st["t_s"] - st["last_rx_s"] >= GAP_S:
            return st
        time.sleep(0.05)
    raise AssertionError(f"the board's line was not quiet for {GAP_S} s within 60 s")


def _ok(*args: str) -> dict[str, Any]:
    r = hoseprint(*args)
    assert r.returncode == 0, f"hoseprint {' '.join(args)}: {r.returncode}\n{r.stderr}"
    return json.loads(r.stdout) if "--json" in args else {"stdout": r.stdout}


def _close(a: list[int], b: list[int], counts: int = 2) -> bool:
    return int(np.max(np.abs(np.subtract(a[:6], b[:6])))) <= counts


# -- the sequence ---------------------------------------------------------------------------
def _sequence(board: PtyBoard, state: Callable[[], dict[str, Any]], robot_file: Path,
              tmp: Path, estop: bool) -> dict[str, Any]:
    """The commands one after another; returns what the checks below need."""
    port = ["--port", board.path, "--robot", str(robot_file)]
    robot = Robot.from_file(robot_file)
    dmap = DriveMap.from_robot(robot)
    st = _ok("drive", "status", *port, "--json")
    assert st["faults"] == [] and st["firmware_version"] == firmware_version()
    _quiet(state)

    want = model("euler", robot).tendon_lengths(np.array([[0.0, 0.0], [0.15, 0.5]]))
    st = _ok("drive", "move", "0", "0", "0.15", "0.5", *port, "--json")
    assert np.abs(np.subtract(st["tendon_lengths_m"], want)).max() <= TOL_M
    b = _quiet(state)
    # the host has gone for GAP_S: the board holds the move's target (its loop at rest)
    assert _close(b["encoder_counts"], list(dmap.lengths_to_counts(want)), counts=HOLD)

    target = dmap.lengths_to_counts(dmap.counts_to_lengths(np.asarray(b["encoder_counts"][:6]))
                                    + np.array([0, -0.002, 0, 0, 0, 0]))
    st = _ok("drive", "jog", "2", "-0.002", *port, "--json")
    assert np.abs(np.subtract(st["tendon_lengths_m"], dmap.counts_to_lengths(target))).max() \
        <= TOL_M
    b = _quiet(state)
    assert _close(b["encoder_counts"], list(target), counts=HOLD + 2)  # + the jog's start

    _ok("drive", "zero", *port, "-o", str(tmp / "zeroed.toml"))
    zeroed = Robot.from_file(tmp / "zeroed.toml")
    b = _quiet(state)
    assert _close(list(zeroed.drive.zero_counts), b["encoder_counts"])

    if estop:  # the e-stop pressed and released between two commands: a fault to clear
        t0 = state()["t_s"]
        assert board.ask("estop 1").startswith("ok")
        while state()["t_s"] < t0 + 0.05:  # pressed for 50 ms of the board's clock
            time.sleep(0.01)
        assert board.ask("estop 0").startswith("ok")
        r = hoseprint("drive", "jog", "1", "0.001", *port)
        assert r.returncode == 1 and "latched faults ESTOP" in r.stderr, r.stderr
        _quiet(state)
    st = _ok("drive", "clear", *port, "--json")
    assert st["faults"] == []
    _quiet(state)

    tracker = f"{sys.executable} -c \"print('0 0 1.4')\""
    _ok("drive", "measure", *port, "--poses", "13", "--tracker-cmd", tracker,
        "-o", str(tmp / "meas.csv"))
    with (tmp / "meas.csv").open() as fh:
        meas = [r for r in csv.reader(line for line in fh if not line.startswith("#"))]
    assert len(meas) == 1 + 13
    _quiet(state)

    prog = circle_program(tmp / "program.csv", robot, seconds=3.0, layers=1)
    _ok("run", str(tmp / "program.csv"), *port, "--no-prime", "--journal",
        str(tmp / "journal.sqlite"), "--json")
    j = read_journal(tmp / "journal.sqlite")
    assert j.state == "done"
    np.testing.assert_array_equal(j.rows.row, np.arange(len(prog.t_s)))
    job = hoseprint("job", "status", "--journal", str(tmp / "journal.sqlite"))
    assert job.returncode == 0 and job.stdout.startswith("job done:")
    b = _quiet(state)
    st = _ok("drive", "status", *port, "--json")
    assert st["faults"] == []
    end = dmap.lengths_to_counts(prog.tendon_lengths_m[-1])
    assert _close(st["encoder_counts"], list(end), counts=12)  # where the run ended, held
    assert _close(st["encoder_counts"], b["encoder_counts"])
    return {"last_status": st, "program": prog}


def test_commands_one_after_another_on_the_virtual_rig(robot_file: Path, tmp_path: Path,
                                                        ) -> None:
    log = tmp_path / "rig.log"
    with virtual_rig("--robot", str(robot_file), "--log", str(log)) as rig:
        out = _sequence(rig, lambda: _rig_state(rig), robot_file, tmp_path, estop=True)
        final = rig.state()
    assert final["resets"] == 1  # the first open's DTR, and no other
    assert final["faults"] == [] and final["state"] == "idle"
    lines = [ln.split() for ln in log.read_text().splitlines()]
    faults = [int(f[1]) for f in lines if f[0] == "faults"]
    assert faults == [2, 0]  # ESTOP latched once and cleared once; never WATCHDOG
    applied = [int(f[1]) for f in lines if f[0] == "applied"]
    rows = [v // INDEX_STRIDE - 1 for v in applied if v >= INDEX_STRIDE and v % INDEX_STRIDE == 0]
    assert rows == list(range(len(out["program"].t_s)))  # the run: every row once, in order


def test_commands_one_after_another_on_the_firmware_in_simavr(
        built: None, robot_file: Path, tmp_path: Path) -> None:
    with simavr_board() as board:
        first = _harness_state(board)
        _sequence(board, lambda: _harness_state(board), robot_file, tmp_path, estop=True)
        final = _harness_state(board)
    assert final["resets"] == first["resets"]  # the AVR never reset (no watchdog reset)
    assert final["brake"] == 0  # the motors hold the hose, brakes released


def test_a_run_paused_and_resumed_by_job_commands_on_the_virtual_rig(
        robot_file: Path, tmp_path: Path) -> None:
    """``hoseprint job pause`` / ``resume`` from another process while ``hoseprint run``
    drives the rig: the board holds (its applied index stands still on its own clock), then
    the run goes on to the end, every row once."""
    import subprocess

    from rigs import HOSEPRINT

    # long enough that `hoseprint job pause`, a process of its own, starts well before the
    # end on a loaded machine
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=20.0, layers=1)
    journal = tmp_path / "journal.sqlite"
    with virtual_rig("--robot", str(robot_file)) as rig:
        run = subprocess.Popen([*HOSEPRINT, "run", str(tmp_path / "program.csv"), "--port",
                                rig.path, "--robot", str(robot_file), "--no-prime",
                                "--journal", str(journal)], stdin=subprocess.DEVNULL,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            end = time.monotonic() + 60
            while (rig.state()["last_applied_index"] or 0) < 10 * INDEX_STRIDE:
                assert time.monotonic() < end and run.poll() is None
                time.sleep(0.05)
            _ok("job", "pause", "--journal", str(journal))
            while read_journal(journal).state != "paused":
                assert time.monotonic() < end and run.poll() is None
                time.sleep(0.05)
            a = rig.state()
            while rig.state()["t_s"] < a["t_s"] + 1.0:
                time.sleep(0.05)
            b = rig.state()
            assert a["state"] == b["state"] == "holding"
            assert a["last_applied_index"] == b["last_applied_index"]  # nothing applied held
            assert a["last_applied_index"] < (len(prog.t_s) - 1) * INDEX_STRIDE  # mid-run
            assert _close(a["encoder_counts"], b["encoder_counts"])
            _ok("job", "resume", "--journal", str(journal))
            _, err = run.communicate(timeout=120)
        finally:
            if run.poll() is None:
                run.kill()
    assert run.returncode == 0, err
    j = read_journal(journal)
    assert j.state == "done"
    np.testing.assert_array_equal(j.rows.row, np.arange(len(prog.t_s)))
    kinds = [e.kind for e in j.events]
    assert kinds.count("pause") == 1 and kinds.count("resume") == 1
