"""The virtual rig (``hoseprint sim serve``): one powered sim board behind a pty that outlives
the commands, keeps its state, and resets when DTR rises as a stock Mega does.

The board's own record is the rig's console (``state``: the core's state, faults and applied
index, the plant's encoder counts, its resets) and its log, read independently of the host
commands under test.
"""

from __future__ import annotations

import json
import math
import sys
import termios
from pathlib import Path

import numpy as np
import pytest
import serial

from hoseprint.drive.client import Board
from hoseprint.drive.link import LinkError, SerialLink
from hoseprint.drive.mapping import DriveMap
from hoseprint.drive.protocol.messages import Hello, HelloReply, Status, StatusReply
from hoseprint.drive.protocol.wire import Fault, State
from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.drive.sim.serve import HOST_HEARTBEAT_S, VirtualRig, max_speedup
from hoseprint.robot import Robot

sys.path.insert(0, str(Path(__file__).parent))
from rigs import hoseprint, virtual_rig


def _raw_status(board: Board) -> StatusReply:
    r = board.request(Status())
    assert isinstance(r, StatusReply)
    return r


def test_a_reset_restarts_the_firmware_and_leaves_the_hose_where_it_is() -> None:
    robot = Robot.prototype()
    sim = SimBoard(robot)
    board = Board(SimLink(sim, speedup="max"), robot)
    board.connect()
    st = board.jog(2, -0.003)
    moved = np.asarray(sim.plant.encoder_counts()).copy()
    assert abs(st.encoder_counts[1] - (2**25 - round(0.003 / board.map.metres_per_count))) <= 11
    sim.plant.estop = True
    for _ in range(5):
        sim.step()
    sim.plant.estop = False
    assert sim.faults & Fault.ESTOP and sim.last_applied_index is not None
    ms_before = sim.board_ms

    sim.reset(boot_s=0.25)
    assert sim.booting and sim.resets == 1
    assert not sim.plant.duty.any() and not sim.plant.pump_on  # the outputs dropped at once
    sim.feed(b"\xaa\x00\x07\x01\x00\x00")  # bytes during the bootloader are lost
    assert sim.bytes_lost_booting == 6 and sim.take() == b""
    for _ in range(249):
        sim.step()
    assert sim.booting  # 249 ms < 250 ms
    sim.step()
    assert not sim.booting
    # the firmware from its start: no faults, nothing applied, unconfigured, its clock from 0
    assert sim.faults == 0 and sim.last_applied_index is None and sim.state == State.IDLE
    assert sim.board_ms == 0 and sim.ms == ms_before + 250  # the rig's time runs on
    board.window.restart()
    board.hello = None
    hello = board.request(Hello())
    assert isinstance(hello, HelloReply) and hello.config_crc == 0
    # ... and the hose where it was (the ideal plant carries no load: it does not move)
    np.testing.assert_array_equal(sim.plant.encoder_counts(), moved)
    board.connect()
    assert list(_raw_status(board).encoder_counts[:6]) == [int(c) for c in moved]


def test_bad_rig_arguments_are_named_errors(tmp_path: Path) -> None:
    robot = Robot.prototype()
    with pytest.raises(LinkError, match=r"speedup must be in \[1, 5\] for this robot's board, "
                                        r"got -1: every wait of a host is timed in wall time"):
        VirtualRig(robot, speedup=-1.0)
    with pytest.raises(LinkError, match=r"speedup must be finite, got inf"):
        VirtualRig(robot, speedup=math.inf)
    with pytest.raises(LinkError, match=r"plant must be one of .*'ideal'.*'twin'.* got 'rigid'"):
        VirtualRig(robot, plant="rigid")
    with pytest.raises(LinkError, match=r"boot_s must be >= 0, got -0.5"):
        VirtualRig(robot, boot_s=-0.5)
    rig = VirtualRig(robot, link=tmp_path / "rig")
    try:
        assert (tmp_path / "rig").resolve() == Path(rig.path).resolve()
        assert rig.command("encfail 6 1").startswith("error encfail: channel 6 is not 0 … 5")
        assert rig.command("jump").startswith("error unknown command 'jump': state, estop")
        assert rig.command("estop 1") == "ok estop 1" and rig.board.plant.estop
        st = json.loads(rig.command("state"))
        assert st["path"] == rig.path and st["port_open"] is False and st["resets"] == 0
    finally:
        rig.close()
    assert not (tmp_path / "rig").exists()  # the link goes with the rig


@pytest.mark.slow
def test_the_console_empties_and_fills_the_hose_and_the_tensions_follow() -> None:
    """``hose empty|fill``: the plant's line, and its tendons' tensions, are those of a twin
    solved afresh, empty or full of the mortar, at the lengths the encoders read."""
    from hoseprint.drive.sim.hose import MORTAR_KG_M3, PlantSpec
    from hoseprint.twin import Twin

    robot = Robot.prototype()
    rig = VirtualRig(robot, plant=PlantSpec("twin", hose_full=True))
    try:
        p = rig.board.plant
        # a bent pose: the paths of one tendon pulled (a twin in tension mode)
        pulled = Twin(robot).solve(tensions_n=[3000.0, 0, 0, 0, 0, 0]).tendon_path_m
        p.position = p.drive.lengths_to_counts(pulled).astype(np.float64)
        p.solve_twin()
        lengths = p.drive.counts_to_lengths(p.encoder_counts())

        def expected(rho: float) -> np.ndarray:
            return np.asarray(Twin(robot, fill_density_kg_m3=rho).solve(lengths_m=lengths)
                              .tensions_n)

        assert json.loads(rig.command("state"))["hose_fill"] == 1.0
        full = expected(MORTAR_KG_M3)
        np.testing.assert_allclose(p.tensions_n, full, rtol=1e-6, atol=1e-6)
        assert rig.command("hose empty") == "ok hose empty"
        assert json.loads(rig.command("state"))["hose_fill"] == 0.0
        empty = expected(0.0)
        np.testing.assert_allclose(p.tensions_n, empty, rtol=1e-6, atol=1e-6)
        assert full.sum() > empty.sum() + 100.0  # the mortar's weight, carried by the tendons
        assert rig.command("hose fill") == "ok hose fill"
        np.testing.assert_allclose(p.tensions_n, full, rtol=1e-6, atol=1e-6)
        assert rig.command("hose drain").startswith("error unknown command 'hose drain'")
    finally:
        rig.close()
    ideal = VirtualRig(robot)
    try:
        assert ideal.command("hose empty") == ("error hose empty: the 'ideal' plant has no hose "
                                               "(plant 'twin' or 'dynamic' has one)")
        assert json.loads(ideal.command("state"))["hose_fill"] is None
    finally:
        ideal.close()


def test_the_rig_outlives_its_commands_and_keeps_the_hose_and_the_board_state(
        tmp_path: Path) -> None:
    log = tmp_path / "rig.log"
    with virtual_rig("--log", str(log)) as rig:
        fresh = rig.state()
        assert fresh["port_open"] is False and fresh["resets"] == 0
        assert fresh["encoder_counts"] == [2**25] * 6  # the straight, unzeroed hose
        r = hoseprint("drive", "jog", "1", "-0.002", "--port", rig.path, "--json")
        assert r.returncode == 0, r.stderr
        jogged = json.loads(r.stdout)
        after = rig.state()
        # the command has gone, the board has not: the hose where the jog left it
        assert after["port_open"] is False
        # the jog ended within its tolerance; the board holds its target since (the PI loop
        # at rest within 3 counts of it): 2 mm = 43.5 counts
        target = DriveMap.from_robot(Robot.prototype()).lengths_to_counts(
            Robot.prototype().straight_tendon_lengths_m + np.array([-0.002, 0, 0, 0, 0, 0]))
        assert abs(jogged["encoder_counts"][0] - target[0]) <= 11
        assert np.abs(np.subtract(after["encoder_counts"], target)).max() <= 3
        assert after["last_applied_index"] is not None  # the jog's last set-point
        assert after["resets"] == 1  # the first open raised DTR: a stock Mega resets
        r = hoseprint("drive", "status", "--port", rig.path, "--json")
        assert r.returncode == 0, r.stderr
        seen = json.loads(r.stdout)
        now = rig.state()
        # the board holds the hose between the commands (its loop dithers a count)
        assert np.abs(np.subtract(seen["encoder_counts"], after["encoder_counts"])).max() <= 2
        assert seen["last_applied_index"] == after["last_applied_index"]  # not reset
        assert seen["faults"] == now["faults"] == [] and now["resets"] == 1
    kinds = [line.split()[0] for line in log.read_text().splitlines()]
    assert kinds.count("open") == 2 and kinds.count("close") == 2
    assert kinds.count("reset") == 1 and kinds.index("reset") == kinds.index("open") + 1


@pytest.mark.slow
def test_dtr_rising_resets_the_board_and_hupcl_cleared_keeps_it_up() -> None:
    with virtual_rig("--boot-s", "0.2") as rig:
        link = SerialLink(rig.path)  # the first open: DTR rises, the board resets
        link.close()
        assert rig.state()["resets"] == 1
        link = SerialLink(rig.path)  # SerialLink cleared HUPCL: DTR stayed up, no reset
        link.close()
        assert rig.state()["resets"] == 1
        # a program that leaves HUPCL set (a terminal, a plain pyserial user) drops DTR on
        # its close: the next open resets the board again
        s = serial.Serial(rig.path, 250000, timeout=0)
        attrs = termios.tcgetattr(s.fileno())
        attrs[2] |= termios.HUPCL
        termios.tcsetattr(s.fileno(), termios.TCSANOW, attrs)
        s.close()
        st = rig.state()
        assert st["resets"] == 1 and st["dtr"] is False
        link = SerialLink(rig.path)
        link.close()
        assert rig.state()["resets"] == 2
    with virtual_rig("--no-reset-on-open") as rig:
        for _ in range(2):
            s = serial.Serial(rig.path, 250000, timeout=0)
            s.close()
        assert rig.state()["resets"] == 0


# -- --speedup (issue 17, item 5) -------------------------------------------------------------
def _robot_with_watchdog(tmp_path: Path, ms: int) -> Path:
    d = Robot.prototype().to_dict()
    d["drive"] = {**d["drive"], "watchdog_ms": ms}
    path = tmp_path / f"robot_{ms}.toml"
    Robot.from_dict(d).to_file(path)
    return path


def test_a_speedup_the_hosts_heartbeats_cannot_keep_up_with_is_refused_naming_the_range(
        tmp_path: Path) -> None:
    """The host beats every 20 ms of wall time (the client's own ``HEARTBEAT_S``), the
    rig's board counts its watchdog in simulated time: two beats within it allow at most
    ``watchdog_ms / 40 ms`` (5 for the prototype's 200 ms, 25 for a 1 s watchdog). At 10
    ``drive clear`` then ``drive move`` latched WATCHDOG; now the rig refuses to start. Below
    1 a host's waits (in wall time) end before the board's boot does. A ``--speedup`` with a
    port that would ignore it is refused too."""
    from hoseprint.drive.client import board as client

    assert HOST_HEARTBEAT_S == client.HEARTBEAT_S
    robot = Robot.prototype()
    assert max_speedup(robot) == pytest.approx(0.2 / (2 * client.HEARTBEAT_S)) == 5.0
    with pytest.raises(LinkError, match=r"speedup must be in \[1, 5\] for this robot's board, "
                                        r"got 10: .*watchdog_ms 200 ms .* 20 ms of wall time"):
        VirtualRig(robot, speedup=10.0)
    r = hoseprint("sim", "serve", "--speedup", "10")
    assert r.returncode == 2 and "--speedup must be in [1, 5]" in r.stderr, r.stderr
    r = hoseprint("sim", "serve", "--speedup", "0.5")
    assert r.returncode == 2 and "--speedup must be in [1, 5]" in r.stderr, r.stderr
    slow = _robot_with_watchdog(tmp_path, 1000)
    r = hoseprint("sim", "serve", "--speedup", "30", "--robot", str(slow))
    assert r.returncode == 2 and "--speedup must be in [1, 25]" in r.stderr, r.stderr
    assert "from 1 to the robot's [drive] watchdog_ms / 40 ms" in " ".join(
        hoseprint("sim", "serve", "--help").stdout.split())  # the help says the same
    for cmd in (["drive", "status", "--port", str(tmp_path / "ttyACM0")],
                ["run", str(tmp_path / "program.csv"), "--port", "simavr"]):
        r = hoseprint(*cmd, "--speedup", "2")
        assert r.returncode == 2, r.stderr
        assert r.stderr.strip().endswith(
            "--speedup 2 needs --port sim (the in-process board), got --port "
            f"{cmd[3] if cmd[0] == 'drive' else 'simavr'}: a serial board and simavr run in "
            "real time (the virtual rig takes its own: hoseprint sim serve --speedup X)"), \
            r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("speedup", ["1", "5"])
def test_drive_commands_one_after_another_across_the_rigs_speedups(
        tmp_path: Path, speedup: str) -> None:
    """At the least and the largest allowed speedup of the prototype's board: ``drive
    clear``, ``move`` there and back and ``status``, each in its own process; by the rig's
    own log the board never latched WATCHDOG, and it holds the hose where the last move
    left it."""
    log = tmp_path / "rig.log"
    with virtual_rig("--speedup", speedup, "--log", str(log)) as rig:
        for cmd in (["drive", "clear"], ["drive", "move", "0.1", "0", "0.05", "1.0"],
                    ["drive", "move", "0", "0", "0", "0"], ["drive", "status"]):
            r = hoseprint(*cmd, "--port", rig.path, "--json")
            assert r.returncode == 0, f"{' '.join(cmd)} at {speedup}x: {r.stderr}"
        last = json.loads(r.stdout)
        st = rig.state()
    assert st["speedup"] == float(speedup) and st["faults"] == [] and st["applied"] > 0
    faults = [ln.split()[1] for ln in log.read_text().splitlines() if ln.startswith("faults ")]
    assert not any(int(f) & Fault.WATCHDOG for f in faults), faults
    straight = DriveMap.from_robot(Robot.prototype()).lengths_to_counts(
        Robot.prototype().straight_tendon_lengths_m)
    assert np.abs(np.subtract(last["encoder_counts"], straight)).max() <= 11  # back home
