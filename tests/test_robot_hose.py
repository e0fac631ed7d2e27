"""The robot file's optional ``[hose]`` table: bore, outer diameter, assumed damping ratio."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
import tomli_w

from hoseprint import Hose, Robot, RobotFileError, Twin

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path


def test_prototype_hose_and_files_without_the_table(tmp_path: Path) -> None:
    robot = Robot.prototype()
    assert robot.hose == Hose(0.0508, 0.068, 0.05)  # 2" bore (paper); OD, damping assumed
    data = robot.to_dict()
    assert "hose" not in data  # at its defaults the table is not written
    assert Robot.from_file(write(tmp_path, data)) == robot
    assert Robot.from_file(EXAMPLES / "robot_platform.toml").hose == Hose()


def test_a_hose_table_round_trips_and_sets_the_fill_diameter(tmp_path: Path) -> None:
    robot = replace(Robot.prototype(), hose=Hose(bore_diameter_m=0.038, damping_ratio=0.02))
    path = tmp_path / "robot.toml"
    robot.to_file(path)
    assert "[hose]" in path.read_text()
    again = Robot.from_file(path)
    assert again == robot and again.hose.bore_diameter_m == 0.038
    twin = Twin(again, fill_density_kg_m3=2100.0)
    fill = 2100.0 * math.pi * 0.038**2 / 4
    assert twin.mass_per_length_kg_m == pytest.approx([2.6 + fill] * 2, rel=1e-12)
    assert Twin(again, fill_density_kg_m3=2100.0, fill_diameter_m=0.0508).fill_diameter_m == 0.0508


@pytest.mark.parametrize(("table", "words"), [
    ({"bore_diameter_m": -0.05}, "hose: bore_diameter_m must be > 0, got -0.05"),
    ({"outer_diameter_m": 0.04, "bore_diameter_m": 0.05},
     "hose: outer_diameter_m must be > bore_diameter_m (0.05), got 0.04"),
    ({"damping_ratio": 1.0}, "hose: damping_ratio must be in [0, 1), got 1.0"),
    ({"damping_ratio": "low"}, "hose: damping_ratio must be a number, got 'low' (str)"),
    ({"damping_source": "guessed"},
     "hose: damping_source must be one of 'assumed', 'ring-down', got 'guessed'"),
    ({"colour": "black"}, "hose: unknown key 'colour'; allowed keys are bore_diameter_m, "
                          "outer_diameter_m, damping_ratio, damping_source"),
])
def test_bad_hose_values_are_named(tmp_path: Path, table: dict, words: str) -> None:
    path = write(tmp_path, {**Robot.prototype().to_dict(), "hose": table})
    with pytest.raises(RobotFileError) as err:
        Robot.from_file(path)
    assert str(err.value) == f"{path}: {words}"
