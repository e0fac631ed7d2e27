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
    assert s["firmware_version"] == "0.1.0"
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
    from hoseprint.drive.simavr import SimavrLink

    with pytest.raises(LinkError, match=r"--port simavr: the simavr harness .*nope does not "
                                        r"exist; build it with `make firmware simavr-harness`"):
        SimavrLink(harness=tmp_path / "nope")


def test_the_simavr_link_places_the_platform_plant_and_the_axis_homes_and_moves() -> None:
    """``--port simavr`` with a ``[drive.platform]`` robot: the link puts the harness's stepper
    plant's switch where the robot file says it trips and the carriage 2 mm above it; the
    firmware homes to it and moves the platform 10 mm, and the harness's count of the pulses
    on the STEP pin (the independent record) agrees with the board's position up to the
    homing error (the switch is read once a control step: a step or two at 1600 steps/s)."""
    from hoseprint.drive.client import Board, open_link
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
