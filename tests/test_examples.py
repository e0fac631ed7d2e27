"""Every example job plans with the defaults (issue 17 item 6), and its program is within the
drive's limits by two checks independent of the planner: the runner's pre-flight check
(:func:`hoseprint.runner.check.check_program`, the board's whole counts and milliseconds) and
finite differences of the program's rows, read back with the csv module, against the robot
file's limits; then it runs with the defaults on the sim board (``hoseprint run``'s, as fast
as the sim goes), each row applied once by the board's own record. ``examples/robot_*.toml``
are robot files: they load as robots, are refused as jobs by name, and a job uses each of
them."""

from __future__ import annotations

import csv
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hoseprint.plan import PlanSummary
from hoseprint.plan.pipeline.job import JobError, load_job
from hoseprint.robot import Robot
from hoseprint.runner.check import check_program

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FILES = sorted(EXAMPLES.glob("*.toml"))
ROBOT_FILES = [p for p in FILES if "section" in tomllib.loads(p.read_text(encoding="utf-8"))]
JOB_FILES = [p for p in FILES if p not in ROBOT_FILES]


def test_examples_are_jobs_and_robot_files_each_named_for_what_it_is() -> None:
    assert [p.name for p in ROBOT_FILES] == ["robot_5nm.toml", "robot_platform.toml"]
    assert len(JOB_FILES) >= 7
    for p in JOB_FILES:
        assert not p.name.startswith("robot_"), p
    used = {load_job(p).robot_ref for p in JOB_FILES}
    assert Robot.from_file(EXAMPLES / "robot_platform.toml").drive.platform is not None
    strong = Robot.from_file(EXAMPLES / "robot_5nm.toml")  # the prototype but for its motors
    proto = Robot.prototype()
    assert strong.drive.motor_stall_torque_Nm == 5.0
    assert strong.drive.hold_tension_N == pytest.approx(proto.drive.hold_tension_N * 5 / 3)
    assert strong.to_dict()["section"] == proto.to_dict()["section"]
    for p in ROBOT_FILES:
        with pytest.raises(JobError, match=rf"{p.name}: this is a robot file \(it has "
                                           r"\[\[section\]\] tables\), not a job"):
            load_job(p)
        assert any(ref.endswith(p.name) for ref in used), f"no example job uses {p.name}"


def _rows(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="", encoding="utf-8") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    body = np.array(rows[1:], dtype=float)
    return {name: body[:, i] for i, name in enumerate(rows[0])}


@pytest.mark.slow
@pytest.mark.parametrize("path", JOB_FILES, ids=[p.stem for p in JOB_FILES])
def test_every_example_job_plans_within_the_drive_limits(
        path: Path, tmp_path: Path,
        planned_example: Callable[[str], tuple[PlanSummary, Path]]) -> None:
    job = load_job(path)
    summary, out = planned_example(path.name)  # plan_job(path, out): once a session
    program = out / "program.csv"
    robot = job.robot
    info = check_program(program, robot)  # the runner's check, as before the first frame
    assert info.n_setpoints == summary.n_setpoints > 1
    prog = _rows(program)
    n_t = robot.n_tendons
    lengths = np.column_stack([prog[f"l_{i}_m"] for i in range(1, n_t + 1)])
    d = robot.drive
    disp = lengths - robot.straight_tendon_lengths_m
    assert disp.min() >= d.travel_min_m - 1e-9 and disp.max() <= d.travel_max_m + 1e-9
    dt = np.diff(prog["t_s"])
    assert np.allclose(dt, 1.0 / job.process.rate_hz, atol=1e-9)
    step = 1.0 / job.process.rate_hz
    rounding = 2e-10  # the file's 10 significant digits on a ~1 m length
    speed = np.abs(np.diff(lengths, axis=0)) / step
    accel = np.abs(np.diff(lengths, 2, axis=0)) / step**2
    assert speed.max() <= d.max_tendon_speed_mps * (1 + 1e-9) + rounding / step
    assert accel.max() <= d.max_accel_mps2 * (1 + 1e-9) + 4 * rounding / step**2
    if d.platform is not None:
        z = prog["platform_z_m"]
        p = d.platform
        assert z.min() >= p.travel_min_m and z.max() <= p.travel_max_m
        assert np.abs(np.diff(z)).max() / step <= p.max_speed_mps * (1 + 1e-9)
        assert np.abs(np.diff(z, 2)).max() / step**2 <= p.max_accel_mps2 * (1 + 1e-6)
    flow = prog["flow_lpm"]
    assert flow.min() >= 0.0 and flow.max() <= job.pump.max_flow_lpm * (1 + 1e-9)
    assert np.all(flow[prog["printing"] == 0] == 0.0)
    assert not [w for w in summary.warnings if "more than" in w and "hold" in w], \
        summary.warnings  # the motors hold what the plan asks
    _runs_with_the_defaults(program, robot, info.n_setpoints, tmp_path / "journal.sqlite")


def _runs_with_the_defaults(program: Path, robot: Robot, n: int, journal: Path) -> None:
    """``hoseprint run PROGRAM`` with the defaults, on the sim board at its fastest: the line
    primed at the print's flow, done, every row applied once and in order by the board's own
    record (``SimBoard.applied``), no fault latched."""
    from hoseprint.drive.sim.board import SimBoard, SimLink
    from hoseprint.runner import RunOptions, run_program
    from hoseprint.runner.check import INDEX_STRIDE

    board = SimBoard(robot)
    link = SimLink(board, "max")
    try:
        s = run_program(program, robot, link, journal,
                        options=RunOptions(manual_platform=False))
    finally:
        link.close()
    assert s.state == "done" and s.applied == n, s.to_text()
    assert s.priming_s is not None and s.priming_s > 0  # the line was primed first
    rows = [v // INDEX_STRIDE - 1 for v in board.applied if v % INDEX_STRIDE == 0 and v > 0]
    assert rows == list(range(n))
    assert not list(board.fault_events)
