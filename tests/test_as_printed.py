"""Printing what you mean on the sim drive (issue 10 §4, docs/compensation.md): one layer of
the demo cylinder, planned with the twin, printed on a plant that differs from the planning
robot (EI ±30-40 %, GJ, tip mass, tendon zeros off by 0.4-1.2 mm) before and after the twin is
identified from `drive measure` data of that plant.

The as-printed nozzle is the *plant's* twin, full of the mortar the job is planned for (the
line primed), at the plant's tendon lengths (the journal's printed columns), checked here
against an independent solve of that twin; the path error is report.json's (point-to-segment
distance to the planned path)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from hoseprint.drive.mapping import DriveMap
from hoseprint.frames import R_WB
from hoseprint.plan.pipeline.programfile import read_program
from hoseprint.process import PAPER_MIX
from hoseprint.report.path_error import LayerPolylines, path_error
from hoseprint.robot import Robot
from hoseprint.runner.journal import read_journal
from hoseprint.studies.as_printed import identify_and_print, mismatched_plant
from hoseprint.twin import Twin

ROOT = Path(__file__).resolve().parents[1]
#: The mortar the job is planned for and the sim's line is primed with: the paper mix's.
MORTAR = PAPER_MIX.per_cubic_metre().fresh_density_kg_m3


@pytest.mark.slow
def test_identification_puts_a_mismatched_plant_back_on_the_path(tmp_path: Path) -> None:
    table = tomllib.loads((ROOT / "examples" / "cylinder_twin.toml").read_text())
    table["layers"]["count"] = 1
    plant = mismatched_plant()
    before, after, fit = identify_and_print(table, tmp_path, plant, n_poses=60)
    # the targets: after identification within 2 mm RMS of the path, and better
    assert after.path_error_rms_m <= 2e-3
    assert before.path_error_rms_m > 2.0 * after.path_error_rms_m
    # the identified stiffnesses are the plant's (EI 350 and 175 N m^2; the prior 250, 250)
    # as far as the data determine them: relative to the held tip mass (the file's 1.5 kg,
    # the plant's 1.95 kg), by the derivative the fit reports (docs/calibration.md)
    params = {p.name: p for p in fit.parameters}
    assert not params["tip_mass_kg"].fitted
    for k, truth in enumerate((350.0, 175.0)):
        p = params[f"section {k + 1} bending_stiffness_Nm2"]
        assert p.fitted and p.std_error is not None
        assert "tip_mass_kg" in p.known_relative_to
        per_kg = dict((n, d) for n, d, _ in p.held_sensitivity)["tip_mass_kg"]
        at_plant_tip = p.value + per_kg * (plant.tip_mass_kg - 1.5)
        assert abs(at_plant_tip - truth) <= 3.0 * p.std_error + 0.05 * truth
    # the as-printed record is the plant's twin at the plant's tendon lengths: re-solve rows
    rows = read_journal(Path(after.plan_dir) / "journal.sqlite").rows
    planning = Robot.from_file(tmp_path / "measure" / "robot_twin.toml")
    a, b = DriveMap.from_robot(planning), DriveMap.from_robot(plant)  # the board's, the hose's
    counts = a.zero_counts + (rows.measured_m - a.straight_m) / (a.direction * a.metres_per_count)
    plant_lengths = b.straight_m + (counts - b.zero_counts) * (b.direction * b.metres_per_count)
    twin = Twin(plant, fill_density_kg_m3=MORTAR)  # the line primed: the hose full
    for k in np.linspace(50, len(rows.row) - 1, 5).astype(int):
        res = twin.solve(lengths_m=plant_lengths[k])
        platform = np.array([0.0, 0.0, rows.platform_z_m[k]])  # the mount's axis at x = y = 0
        np.testing.assert_allclose(rows.printed_w[k], platform + R_WB @ res.position_b,
                                   atol=1e-5)


@pytest.mark.slow
def test_the_calibrated_model_on_a_matched_plant_misses_as_its_twin_prediction_says(
        tmp_path: Path) -> None:
    """The calibrated kinematic model, fitted to `drive measure` poses of the plant, printed
    on it: better than CC (docs/compensation.md), still centimetres off, and off by what the
    twin predicts from its lengths (an independent route: the plan's twin solve, before the
    drive, the motors and the encoders); the twin plan on the same plant within 1 mm."""
    from hoseprint.studies.as_printed import print_with_each_model

    table = tomllib.loads((ROOT / "examples" / "cylinder_twin.toml").read_text())
    table["layers"]["count"] = 1
    runs = {r.model: r for r in print_with_each_model(
        table, tmp_path, models=("constant", "calibrated", "twin"))}
    cal, cc, tw = runs["calibrated"], runs["constant"], runs["twin"]
    assert tw.path_error_rms_m <= 1e-3
    assert 5e-3 < cal.path_error_rms_m < cc.path_error_rms_m
    assert cal.predicted_rms_m is not None
    assert cal.path_error_rms_m == pytest.approx(cal.predicted_rms_m, rel=0.25)


@pytest.mark.slow
def test_the_papers_sweep_prints_on_motors_that_hold_it(tmp_path: Path) -> None:
    """One layer of examples/triangle_twin.toml (the snug law's plan, 13.3 kN on the proximal
    tendons) run on the sim drive: with the prototype's motors (10 kN hold) the board stops
    the job (a saturated motor that cannot move its tendon: docs/safety.md); with its
    detectors relaxed the tendons are pulled out and the nozzle misses by centimetres; with
    5 N m motors (16.7 kN) it prints the meant circle within millimetres once the tensions
    have built up."""
    from dataclasses import replace

    from hoseprint.runner import RunFaultError
    from hoseprint.studies.as_printed import print_on_sim

    table = tomllib.loads((ROOT / "examples" / "triangle_twin.toml").read_text())
    table["layers"]["count"] = 1
    proto = Robot.prototype()
    with pytest.raises(RunFaultError, match=r"STALL|RUNAWAY|FOLLOWING"):
        print_on_sim(table, tmp_path / "stopped", model="twin")
    relaxed = replace(proto, drive=replace(
        proto.drive, following_error_m=1.0, following_error_ms=65535, stall_ms=65535,
        runaway_m=1.0))
    relaxed_file = tmp_path / "relaxed.toml"
    relaxed.to_file(relaxed_file)
    weak = print_on_sim(table, tmp_path / "weak", model="twin", robot=relaxed_file)
    strong_robot = replace(proto, drive=replace(proto.drive, motor_stall_torque_Nm=5.0))
    assert strong_robot.drive.hold_tension_N > 1.2 * 13.3e3 > proto.drive.hold_tension_N
    strong_file = tmp_path / "strong.toml"
    strong_robot.to_file(strong_file)
    strong = print_on_sim(table, tmp_path / "strong", model="twin", robot=strong_file)
    assert weak.max_tension_n is not None and weak.max_tension_n > proto.drive.hold_tension_N
    assert weak.path_error_rms_m > 0.05
    assert strong.path_error_rms_m < 4e-3
    # past the first 3 s (the tensions building up from the approach) within 2 mm
    rows = read_journal(Path(strong.plan_dir) / "journal.sqlite").rows
    prog = read_program(Path(strong.plan_dir) / "program.csv")
    lines = LayerPolylines()
    lines.add(prog.nozzle_w, prog.layer, prog.printing)
    lines.finish()
    err = path_error(lines, rows.row, rows.layer, rows.printing, rows.printed_w)
    late = prog.t_s[err.row] > 3.0
    assert late.sum() > 1500 and err.distance_m[late].max() < 2e-3
