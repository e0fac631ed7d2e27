"""``hoseprint modes``: the hose's modes at a pose, printed (the library: twin/modes_report.py)."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hoseprint import Hose, Robot
from hoseprint.cli import main

sys.path.insert(0, str(Path(__file__).parent))
from beam_reference import ritz_hanging_beam  # a helper beside the tests


def run_json(capsys, *argv: str) -> dict:
    assert main(["modes", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("fill", [0.0, 2100.0])
def test_free_hanging_hose_prints_the_ritz_beam_frequencies(capsys, fill) -> None:
    """No pretension, tendons free: the bare hanging hose, empty and full, against the Ritz
    beam with its gravity tension (tests/beam_reference.py); pairs of equal bending modes."""
    out = run_json(capsys, "--tendons", "free", "--pretension-m", "0", "--fill-density",
                   str(fill), "--count", "5")
    f = np.array(out["frequencies_hz"])
    assert len(f) == 5 and np.all(np.diff(f) >= 0)
    reference = ritz_hanging_beam(Robot.prototype(), fill * math.pi * 0.0254**2)
    assert f[[0, 2]] == pytest.approx(reference[:2], rel=0.005)
    assert f[1] == pytest.approx(f[0], rel=1e-9)
    assert out["damping_ratios"] == [0.05] * 5  # the prototype's assumed [hose] damping
    assert out["damping_source"] == "assumed" and out["damping_assumed"] is True
    assert out["tensions_n"] == [0.0] * 6 and out["servo"] is None
    assert out["kinds"][:4] == ["bending"] * 4


def test_held_tendons_and_a_robot_file(capsys, tmp_path) -> None:
    """Held by the drives at the planner's 3 mm pretension, a bent pose, and a robot file
    with its own damping ratio; --shapes adds the node shapes."""
    robot = Robot.prototype()
    path = tmp_path / "robot.toml"
    replace(robot, hose=Hose(damping_ratio=0.02)).to_file(path)
    held = run_json(capsys, "--robot", str(path), "--shapes", "--count", "3")
    assert held["damping_ratios"] == [0.02] * 3
    assert held["damping_assumed"]  # a value written into the file is still an assumption
    assert 4.0 < held["frequencies_hz"][0] < 5.0  # measured 4.21 Hz
    assert min(held["tensions_n"]) > 1000.0
    shapes = np.array(held["node_shapes"])
    assert shapes.shape == (3, 21, 3)
    assert np.linalg.norm(shapes, axis=-1).max(axis=-1) == pytest.approx([1.0] * 3, abs=1e-12)
    bent = run_json(capsys, "0.4", "0", "0.4", "0")
    assert bent["tensions_n"][4] == 0.0  # tendon 5, opposite the bend, slack
    assert bent["shape_rad"] == [[0.4, 0.0], [0.4, 0.0]]
    deg = run_json(capsys, "--deg", str(math.degrees(0.4)), "0", str(math.degrees(0.4)), "0")
    assert deg["frequencies_hz"] == pytest.approx(bent["frequencies_hz"], rel=1e-9)
    rigid = run_json(capsys, "--servo", "rigid")
    assert rigid["frequencies_hz"][0] > held["frequencies_hz"][0]  # 4.47 Hz: no servo give


def test_text_output(capsys) -> None:
    assert main(["modes", "--count", "2"]) == 0
    text = capsys.readouterr().out
    assert "tendons held (servo gains)" in text and "frequency_hz" in text
    assert len([line for line in text.splitlines() if "bending" in line]) == 2
    assert "damping ratio: ASSUMED (the robot file's [hose] damping_ratio" in text


def test_an_identified_damping_is_not_marked_assumed(capsys, tmp_path) -> None:
    path = tmp_path / "robot.toml"
    replace(Robot.prototype(), hose=Hose(damping_ratio=0.08, damping_source="ring-down")
            ).to_file(path)
    assert "damping_source = \"ring-down\"" in path.read_text()
    out = run_json(capsys, "--robot", str(path), "--count", "1")
    assert out["damping_ratios"] == [0.08] and out["damping_source"] == "ring-down"
    assert not out["damping_assumed"]
    assert main(["modes", "--robot", str(path), "--count", "1"]) == 0
    text = capsys.readouterr().out
    assert "identified from a ring-down" in text and "ASSUMED" not in text


@pytest.mark.parametrize(("argv", "words"), [
    (["--fill-density", "-5"], "fill_density_kg_m3 must be >= 0, got -5.0"),
    (["--pretension-m", "-0.001"], "pretension_m must be >= 0, got -0.001"),
    (["--count", "0"], "count must be an integer >= 1, got 0"),
    (["0.1", "0", "0.2"], "expected 4 angles (THETA PHI for each of the 2 sections), got 3"),
])
def test_bad_input_is_named(capsys, argv, words) -> None:
    assert main(["modes", *argv]) == 2
    assert words in capsys.readouterr().err


def test_a_bad_choice_is_refused_with_the_allowed_ones(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["modes", "--tendons", "slack"])
    assert exc.value.code == 2
    assert "invalid choice: 'slack' (choose from 'held', 'free')" in capsys.readouterr().err
