"""``hoseprint drive ... --port simavr``: the command line against the firmware in simavr.

The same commands as on ``--port sim``, but the board is the firmware's ELF running in
simavr (``make firmware simavr-harness`` builds it; run first here, failing, never skipping,
when it cannot). The move's targets are the model's IK lengths, computed here independently
of the board's report.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hoseprint import cli, model
from hoseprint.robot import Robot

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", autouse=True)
def built() -> None:
    r = subprocess.run(["make", "-s", "firmware", "simavr-harness"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, f"make firmware simavr-harness failed:\n{r.stdout}\n{r.stderr}"


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert cli.main(argv) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


def test_status_reports_the_firmware_and_the_straight_hose(
    capsys: pytest.CaptureFixture[str],
) -> None:
    s = _json(capsys, ["drive", "status", "--port", "simavr", "--json"])
    assert s["firmware_version"] == "0.2.0"
    assert s["faults"] == []
    robot = Robot.prototype()
    # an unzeroed robot file puts the straight hose at the encoder's own zero (mid-range),
    # where the harness's plant starts: the straight lengths, to one count
    np.testing.assert_allclose(s["tendon_lengths_m"], robot.straight_tendon_lengths_m,
                               atol=robot.drive.metres_per_count)


def test_move_reaches_the_ik_lengths_within_tolerance(
    capsys: pytest.CaptureFixture[str],
) -> None:
    shape = np.array([[0.0, 0.0], [0.3, 0.0]])
    robot = Robot.prototype()
    want = model("euler", robot).tendon_lengths(shape)
    tol = 5e-4
    s = _json(capsys, ["drive", "move", "0", "0", "0.3", "0", "--port", "simavr", "--json",
                       "--tol-m", str(tol)])
    got = np.asarray(s["tendon_lengths_m"])
    assert np.abs(got - want).max() <= tol
    assert np.abs(got - robot.straight_tendon_lengths_m).max() > 10 * tol  # it did move
    assert s["faults"] == []


def test_a_missing_harness_is_a_named_error(tmp_path: Path) -> None:
    from hoseprint.drive.link import LinkError
    from hoseprint.drive.sim.simavr import SimavrLink

    with pytest.raises(LinkError, match=r"--port simavr: the simavr harness .*nope does not "
                                        r"exist; build it with `make firmware simavr-harness`"):
        SimavrLink(harness=tmp_path / "nope")
    with pytest.raises(LinkError, match=r"platform_start_m needs a robot with "
                                        r"\[drive.platform\], got 0.1"):
        SimavrLink(platform_start_m=0.1)


def test_the_simavr_link_places_the_platform_plant_and_the_axis_homes_and_moves() -> None:
    """``--port simavr`` with a ``[drive.platform]`` robot: the link puts the harness's stepper
    plant's switch where the robot file says it trips and the carriage 2 mm above it; the
    firmware homes to it and moves the platform 10 mm, and the harness's count of the pulses
    on the STEP pin (the independent record) agrees with the board's position up to the
    homing error (the switch is read once a control step: a step or two at 1600 steps/s)."""
    from hoseprint.drive.client.board import Board, open_link
    from hoseprint.drive.mapping import DriveMap

    robot = Robot.from_file(ROOT / "examples" / "robot_platform.toml")
    pm = DriveMap.from_robot(robot).platform
    assert pm is not None
    link = open_link("simavr", robot)
    try:
        plant = link.command("platform").split()
        assert plant[1] == f"pos={round(0.002 * pm.steps_per_m)}"  # 640 steps above 0
        board = Board(link, robot)
        board.connect(configure=True)
        st = board.home_platform()
        assert st.platform_homed and st.faults == [] and st.platform_steps == pm.min_steps
        homed = int(link.command("platform").split()[1].removeprefix("pos="))
        assert abs(homed - pm.min_steps) <= 8
        st = board.move_to_lengths(robot.straight_tendon_lengths_m, platform_z_m=0.01)
        assert st.platform_steps == round(0.01 * pm.steps_per_m) == 3200 and st.faults == []
        kv = dict(w.split("=") for w in link.command("platform").split()[1:])
        assert int(kv["pos"]) - homed == 3200  # every pulse on the pin, signed by DIR
        assert int(kv["switch"]) == 0
    finally:
        link.close()


def test_a_job_with_the_platform_axis_runs_on_the_firmware_in_simavr(tmp_path: Path) -> None:
    """The whole chain on the real firmware: a two-ring job on the motorised axis planned
    (the layer change timed within the axis), run by ``run_program`` on ``--port simavr``: homed,
    every row applied once in order by the harness's record of what the firmware applied
    (the journal agrees), and the harness's count of the STEP pulses (the independent
    record) puts the carriage at the last row's platform target."""
    import dataclasses

    from hoseprint.drive.client.board import open_link
    from hoseprint.drive.mapping import DriveMap
    from hoseprint.drive.sim.simavr import SimavrLink
    from hoseprint.plan import plan_job
    from hoseprint.plan.pipeline.job import job_from_dict
    from hoseprint.plan.pipeline.programfile import read_program
    from hoseprint.runner import RunOptions, run_program
    from hoseprint.runner.check import INDEX_STRIDE
    from hoseprint.runner.journal import read_journal

    # the example's axis with its 0.2 m of travel at the hose's working height (simavr runs
    # in real time: the carriage starts by the switch, and a 1.45 m approach would take 58 s)
    example = Robot.from_file(ROOT / "examples" / "robot_platform.toml")
    assert example.drive.platform is not None
    robot = dataclasses.replace(example, drive=dataclasses.replace(
        example.drive, platform=dataclasses.replace(
            example.drive.platform, travel_min_m=1.4, travel_max_m=1.6, home_m=1.395)))
    robot_file = tmp_path / "robot.toml"
    robot.to_file(robot_file)
    pm = DriveMap.from_robot(robot).platform
    assert pm is not None
    table = {
        "name": "two small rings", "robot": str(robot_file), "model": "euler",
        "mount": {"kind": "vertical-axis", "base_m": [0.0, 0.0, 1.45], "z_range_m": [1.4, 1.6]},
        "path": {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.03},
        "layers": {"count": 2, "height_m": 0.02},
        "process": {"bead_width_m": 0.04, "bead_height_m": 0.02, "speed_mps": 0.05,
                    "rate_hz": 50},
        "material": {"preset": "paper", "open_time_s": 1200},
    }
    plan_job(job_from_dict(table, source="two small rings"), tmp_path / "plan")
    program = tmp_path / "plan" / "program.csv"
    z = read_program(program).platform_w[:, 2]
    assert np.ptp(z) > 0.015  # the layer change raises the platform
    link = open_link("simavr", robot)
    try:
        summary = run_program(program, robot, link, tmp_path / "journal.sqlite",
                          options=RunOptions(prime=False))
        end = int(link.command("platform").split()[1].removeprefix("pos="))
    finally:
        link.close()
    assert summary.state == "done" and summary.faults == []
    assert isinstance(link, SimavrLink)
    applied = link.applied_indices()  # the firmware's own record: the rows, each once
    assert [k // INDEX_STRIDE - 1 for k in applied if k % INDEX_STRIDE == 0] == list(
        range(len(z)))
    j = read_journal(tmp_path / "journal.sqlite")
    np.testing.assert_array_equal(j.rows.row, np.arange(len(z)))
    assert [e.kind for e in j.events].count("home") == 1
    np.testing.assert_allclose(j.rows.platform_z_m, z)
    # the firmware's encoders follow the commanded motion: each tendon's measured travel is
    # its commanded travel (a board that never moved would show none), within the tracking
    # lag, which is small against the motion (not a fixed bound larger than the motion)
    cmd, meas = j.rows.commanded_m, j.rows.measured_m
    travel = np.ptp(cmd, axis=0)
    assert travel.max() > 2e-3  # the program moves the tendons by millimetres
    count = Robot.prototype().drive.metres_per_count
    np.testing.assert_allclose(np.ptp(meas, axis=0), travel, rtol=0.2, atol=3 * count)
    assert np.abs(meas - cmd).max() < 0.25 * travel.max()
    # the carriage (the harness's count of the pulses on the STEP pin, signed by DIR, from
    # where the link placed it) ends at the last row's target, up to the homing error (the
    # switch read once a control step and debounced: docs/hardware.md)
    assert abs(end - int(pm.z_to_steps(z[-1:])[0])) <= 8


def _read_stats(pty: str) -> object:
    """HELLO and STATS on the harness's pty with pyserial and the protocol module: the
    board's own STATS_REPLY, read apart from the CLI."""
    import time

    import serial

    from hoseprint.drive import protocol as P

    parser, got = P.Parser(), []
    with serial.Serial(pty, 250000, timeout=0.05) as port:
        for seq, msg, kind in ((0, P.Hello(), P.HelloReply), (1, P.Stats(), P.StatsReply)):
            port.write(P.encode(seq, msg.CMD, msg.pack()))
            t0 = time.monotonic()
            while not any(isinstance(r, kind) for r in got):
                assert time.monotonic() - t0 < 2.0, got
                got += [P.decode(f) for f in parser.feed(port.read(256))]
    return next(r for r in got if isinstance(r, P.StatsReply))


def _same_board_stats(cli_stats: dict, raw: object) -> None:
    """``drive status --json``'s ``stats`` against a STATS_REPLY read after it from the same
    board (its raw fields, docs/protocol.md): the counters that cannot move at an idle board
    equal, the clock and the control steps on by the same milliseconds (1 kHz), the frames
    on."""
    from hoseprint.drive import protocol as P

    for key in ("overruns", "underruns", "rx_overruns", "tx_dropped", "crc_errors",
                "length_errors"):
        assert cli_stats[key] == getattr(raw, key), (key, cli_stats, raw)
    assert cli_stats["reset_cause"] == ["POWER_ON"]
    assert raw.reset_cause == P.ResetCause.POWER_ON  # type: ignore[attr-defined]
    dt = raw.board_ms - cli_stats["board_ms"]  # type: ignore[attr-defined]
    assert 0 < dt < 60_000, (cli_stats, raw)
    steps = raw.control_steps - cli_stats["control_steps"]  # type: ignore[attr-defined]
    assert abs(steps - dt) <= 2 + dt // 100, (steps, dt)
    # a step a millisecond since the board started (its clock and its steps both count from
    # the start of the loop, a few ms after reset)
    assert abs(cli_stats["control_steps"] - cli_stats["board_ms"]) <= 50, cli_stats
    assert raw.frames_ok > cli_stats["frames_ok"] > 0  # type: ignore[attr-defined]
    # the longest step and gap, µs on the wire, ms in the JSON: maxima since the start (the
    # CLI restarts none), so the later read's are at least the CLI's
    assert 0 < cli_stats["max_step_ms"] <= raw.max_step_us / 1000  # type: ignore[attr-defined]
    assert 0 < cli_stats["max_step_gap_ms"] <= raw.max_gap_us / 1000  # type: ignore[attr-defined]


def _quiet_for(harness: subprocess.Popen[str], us: int, timeout_s: float = 60.0) -> None:
    """Until the harness's simulated clock is ``us`` µs past the last byte the board
    received (its ``state``: ``t_us``, ``last_rx_us``): the host gone that long, by the
    board's clock. Each ``state`` is answered at the harness's next simulated ms (no sleep);
    fails after ``timeout_s`` of wall time."""
    import time

    assert harness.stdin is not None and harness.stdout is not None
    t0 = time.monotonic()
    while True:
        harness.stdin.write("state\n")
        harness.stdin.flush()
        line = harness.stdout.readline()
        kv = dict(w.split("=", 1) for w in line.split()[1:])
        assert line.startswith("state "), line
        if int(kv["t_us"]) - int(kv["last_rx_us"]) >= us:
            return
        assert time.monotonic() - t0 < timeout_s, f"the line not quiet for {us} us: {line}"


def test_commands_one_after_another_at_a_powered_board(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A person at a powered board types one command after another, each opening the port
    anew, with pauses between them longer than the board's watchdog: an idle board whose
    host went away holds where it is, and that is no fault the next command must clear."""
    harness = subprocess.Popen([str(ROOT / "firmware/build/sim/hoseprint_sim"),
                                str(ROOT / "firmware/build/hoseprint.elf")],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                               bufsize=1)
    try:
        assert harness.stdout is not None
        pty = next(line.split()[1] for line in harness.stdout if line.startswith("pty "))
        s = _json(capsys, ["drive", "status", "--port", pty, "--json"])
        assert s["faults"] == []
        _quiet_for(harness, 500_000)  # the host is gone for longer than watchdog_ms (200)
        m = _json(capsys, ["drive", "move", "0", "0", "0.2", "0", "--port", pty, "--json"])
        assert m["faults"] == []
        _quiet_for(harness, 500_000)
        s = _json(capsys, ["drive", "status", "--port", pty, "--json"])
        assert s["faults"] == [] and s["state"] == "idle"
        # still where the move left it: the idle board held the hose
        np.testing.assert_allclose(s["tendon_lengths_m"], m["tendon_lengths_m"], atol=5e-4)
        _same_board_stats(s["stats"], _read_stats(pty))
        assert cli.main(["drive", "clear", "--port", pty]) == 0, capsys.readouterr().err
        capsys.readouterr()
        _quiet_for(harness, 500_000)
        j = _json(capsys, ["drive", "jog", "1", "0.001", "--port", pty, "--json"])
        assert j["faults"] == []
    finally:
        if harness.poll() is None:
            assert harness.stdin is not None
            harness.stdin.write("quit\n")
            harness.stdin.flush()
            harness.wait(5)


@pytest.mark.parametrize("drop", [0.0, 0.05])
def test_1_khz_under_the_runners_real_traffic(tmp_path: Path, drop: float) -> None:
    """Issue 16, item 4: the firmware in simavr under what ``run_program`` really sends — 50
    set-points a second, its STATUS polls (25 a second), the resends after 5 % of the frames
    lost each way — with the platform axis at full speed (8000 steps/s, reached at 80 % of
    its acceleration): the board's own record (STATS, since the session's start, in the run's
    summary). With and without loss: 1000 control steps a second, no step more than 1.5 ms
    after the last, no period missed. (The firmware of protocol 1 ran its step between
    received frames: with this stream ~100 periods missed in 4 s and steps 2 ms apart; before
    the hand-written UART interrupts and the shorter flush, 5 % loss cost 1 ... 8 periods.)
    ``firmware/bench`` has the cycle counts; docs/benchmarks.md the figures."""
    import dataclasses
    import sys

    from hoseprint.drive.mapping import DriveMap
    from hoseprint.drive.sim.faults import FaultSpec, FaultyLink
    from hoseprint.drive.sim.simavr import SimavrLink
    from hoseprint.runner import RunOptions, run_program

    sys.path.insert(0, str(Path(__file__).parent))
    from runner_programs import platform_ramp_program

    example = Robot.from_file(ROOT / "examples" / "robot_platform.toml")
    assert example.drive.platform is not None
    robot = dataclasses.replace(example, drive=dataclasses.replace(
        example.drive, platform=dataclasses.replace(
            example.drive.platform, travel_min_m=1.4, travel_max_m=1.6, home_m=1.395)))
    platform_ramp_program(tmp_path / "p.csv", robot, seconds=4.0)
    inner = SimavrLink(platform=DriveMap.from_robot(robot).platform)
    link = FaultyLink(inner, FaultSpec(drop=drop, seed=3)) if drop else inner
    try:
        s = run_program(tmp_path / "p.csv", robot, link, tmp_path / "j.sqlite",
                    options=RunOptions(prime=False, manual_platform=False))
    finally:
        link.close()
    assert s.state == "done", s.to_text()
    assert s.control_rate_hz is not None and s.max_step_gap_ms is not None
    assert s.overruns is not None
    if drop:
        assert s.window["resent"] > 0  # the loss was real: frames went again
    # the figures, with and without loss (docs/benchmarks.md: six seeds of 5 % loss,
    # 0 periods missed, the longest gap 1.29 ... 1.36 ms, as long as the longest step)
    assert s.control_rate_hz >= 999.0, s.to_text()
    assert s.max_step_gap_ms <= 1.5, s.to_text()
    assert s.overruns == 0, s.to_text()
