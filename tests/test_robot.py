"""Robot description: prototype values, TOML round trip, validation messages."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from hoseprint import Robot, RobotFileError, Section


def test_prototype_matches_design_table(prototype: Robot) -> None:
    assert prototype.n_sections == 2 and prototype.n_tendons == 6
    assert [s.length_m for s in prototype.sections] == [0.7, 0.7]
    assert prototype.tendon_angles_deg == (0.0, 120.0, 240.0, 60.0, 180.0, 300.0)
    assert all(s.collars == 5 for s in prototype.sections)
    assert all(s.tendon_offset_m == 0.055 for s in prototype.sections)
    assert prototype.tip_mass_kg == 1.5
    assert prototype.drive.gear_ratio == 100.0 and prototype.drive.motor_speed_rpm == 5300.0
    # 5300 rpm / 100 = 53 rpm on a 30 mm capstan: 53/60 * 2 pi * 0.03 m/s
    assert prototype.drive.max_tendon_speed_mps == pytest.approx(53 / 60 * 2 * math.pi * 0.03)
    np.testing.assert_array_equal(prototype.straight_tendon_lengths_m, [0.7] * 3 + [1.4] * 3)
    np.testing.assert_array_equal(prototype.tendon_end_section, [0, 0, 0, 1, 1, 1])
    np.testing.assert_allclose(prototype.sections[0].collar_positions_m,
                               [0.14, 0.28, 0.42, 0.56, 0.70])


def test_round_trip_is_lossless(tmp_path: Path, prototype: Robot) -> None:
    path = tmp_path / "robot.toml"
    prototype.to_file(path)
    assert Robot.from_file(path) == prototype
    calibrated = prototype.with_sections(curvature_exponent=0.7, actuator_gain=1.6)
    calibrated.to_file(path)
    again = Robot.from_file(path)
    assert again == calibrated and again.sections[1].actuator_gain == 1.6


def three_sections() -> dict:
    base = Robot.prototype().to_dict()
    sec = dict(base["section"][0])
    return {
        **base,
        "name": "three sections, four tendons each",
        "section": [
            {**sec, "tendon_angles_deg": [0.0, 90.0, 180.0, 270.0]},
            {**sec, "length_m": 0.5, "tendon_angles_deg": [30.0, 120.0, 210.0, 300.0]},
            {**sec, "length_m": 0.3, "tendon_angles_deg": [10.0, 100.0, 250.0]},
        ],
    }


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path


def test_any_number_of_sections_and_tendons(tmp_path: Path) -> None:
    robot = Robot.from_file(write(tmp_path, three_sections()))
    assert robot.n_sections == 3 and robot.n_tendons == 11
    np.testing.assert_allclose(robot.straight_tendon_lengths_m,
                               [0.7] * 4 + [1.2] * 4 + [1.5] * 3)
    robot.to_file(tmp_path / "again.toml")
    assert Robot.from_file(tmp_path / "again.toml") == robot


def mutate(path_keys: tuple, value) -> dict:
    data = Robot.prototype().to_dict()
    target = data
    for key in path_keys[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path_keys[-1]]
    else:
        target[path_keys[-1]] = value
    return data


@pytest.mark.parametrize(
    "keys,value,match",
    [
        (("section", 1, "length_m"), -0.7, r"section 2: length_m must be > 0, got -0\.7"),
        (("section", 0, "length_m"), 0.0, r"section 1: length_m must be > 0, got 0\.0"),
        (("section", 0, "bending_stiffness_Nm2"), math.nan,
         r"section 1: bending_stiffness_Nm2 must be finite, got nan"),
        (("section", 1, "torsional_stiffness_Nm2"), math.inf,
         r"section 2: torsional_stiffness_Nm2 must be finite, got inf"),
        (("section", 0, "tendon_offset_m"), 0.7,
         r"section 1: tendon_offset_m must be smaller than length_m \(0\.7\), got 0\.7"),
        (("section", 0, "tendon_offset_m"), -0.01,
         r"section 1: tendon_offset_m must be > 0, got -0\.01"),
        (("section", 1, "tendon_angles_deg"), [60.0, 180.0, 420.0],
         r"section 2: tendon_angles_deg must be distinct modulo 360°, got 60\.0 and 420\.0"),
        (("section", 1, "tendon_angles_deg"), [0.0, 180.0],
         r"section 2: tendon_angles_deg must list at least 3 azimuths, got \[0\.0, 180\.0\]"),
        (("section", 0, "tendon_angles_deg"), [0.0, "x", 240.0],
         r"section 1: tendon_angles_deg\[1\] must be a number, got 'x' \(str\)"),
        (("section", 1, "effective_offset_m"), 0.8,
         r"section 2: effective_offset_m must be smaller than length_m \(0\.7\), got 0\.8"),
        (("section", 0, "curvature_exponent"), -0.5,
         r"section 1: curvature_exponent must be >= 0, got -0\.5"),
        (("drive", "encoder_counts_per_rev"), 4096.0,
         r"drive: encoder_counts_per_rev must be an integer >= 1, got 4096\.0"),
        (("section", 0, "collars"), 0, r"section 1: collars must be an integer >= 1, got 0"),
        (("section", 0, "collars"), 2.5, r"section 1: collars must be an integer >= 1, got 2\.5"),
        (("section", 0, "mass_per_length_kg_m"), -2.6,
         r"section 1: mass_per_length_kg_m must be >= 0, got -2\.6"),
        (("section", 0, "collar_mass_kg"), KeyError, r"section 1: missing key 'collar_mass_kg'"),
        (("section", 0, "colour"), "red",
         r"section 1: unknown key 'colour'; allowed keys are length_m, tendon_offset_m"),
        (("tip_mass_kg",), -1.5, r"tip_mass_kg must be >= 0, got -1\.5"),
        (("tendon", "stiffness_N"), 0.0, r"tendon: stiffness_N must be > 0, got 0\.0"),
        (("drive", "gear_ratio"), "100", r"drive: gear_ratio must be a number, got '100'"),
        (("drive", "travel_min_m"), 0.1,
         r"drive: travel_min_m < 0 < travel_max_m is required, got travel_min_m=0\.1, "
         r"travel_max_m=0\.3"),
        (("drive",), KeyError, r"missing key 'drive'"),
        (("pump",), {"x": 1}, r"unknown key 'pump'; allowed keys are name, tip_mass_kg"),
    ],
)
def test_bad_files_are_rejected_with_named_errors(tmp_path, keys, value, match) -> None:
    path = write(tmp_path, mutate(keys, value))
    with pytest.raises(RobotFileError, match=match) as info:
        Robot.from_file(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("sections", [KeyError, []])
def test_a_robot_file_with_zero_sections_is_an_error(tmp_path: Path, sections) -> None:
    # no [[section]] table at all, or an explicit empty "section = []"
    path = write(tmp_path, mutate(("section",), sections))
    got = "none" if sections is KeyError else r"\[\]"
    assert ("[[section]]" in path.read_text(encoding="utf-8")) is False
    with pytest.raises(
        RobotFileError,
        match=rf"robot\.toml: section must be one or more \[\[section\]\] tables \(a robot has "
        rf"at least 1 section\), got {got}$",
    ):
        Robot.from_file(path)


def test_zero_sections_in_the_constructor() -> None:
    p = Robot.prototype()
    with pytest.raises(RobotFileError, match=r"section: at least one \[\[section\]\] is required, "
                                             r"got 0"):
        Robot("r", (), 1.5, p.tendon, p.drive)


def test_file_errors(tmp_path: Path) -> None:
    missing = tmp_path / "missing.toml"
    with pytest.raises(RobotFileError, match=r"robot file .*missing\.toml.* does not exist"):
        Robot.from_file(missing)
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [", encoding="utf-8")
    with pytest.raises(RobotFileError, match=r"bad\.toml: not valid TOML: "):
        Robot.from_file(bad)


def test_constructor_validates_too() -> None:
    with pytest.raises(RobotFileError, match=r"section: length_m must be > 0, got -1\.0"):
        Section(-1.0, 0.05, (0.0, 120.0, 240.0), 250.0, 190.0, 2.6, 5, 0.15)


def test_robot_constructor_checks_component_types(prototype: Robot) -> None:
    sections = prototype.sections
    with pytest.raises(RobotFileError, match=r"tendon must be a TendonSpec, got 700000\.0"):
        Robot("r", sections, 1.5, 700000.0, prototype.drive)  # type: ignore[arg-type]
    with pytest.raises(RobotFileError, match=r"drive must be a Drive, got None"):
        Robot("r", sections, 1.5, prototype.tendon, None)  # type: ignore[arg-type]


# -- the board's hold and detectors (issue 16; docs/robot.md, docs/safety.md) -------------
def test_the_safety_keys_default_and_round_trip(tmp_path: Path, prototype: Robot) -> None:
    d = prototype.drive
    assert d.hold_output_limit_permille is None  # the output limit
    assert (d.following_error_m, d.following_error_ms) == (0.02, 500)
    assert (d.stall_m, d.stall_ms, d.runaway_m) == (0.0005, 300, 0.01)
    assert (d.encoder_max_speed_mps, d.encoder_bad_reads, d.tension_limit_N) == (0.5, 3, None)
    import dataclasses

    r = dataclasses.replace(prototype, drive=dataclasses.replace(
        d, hold_output_limit_permille=400, following_error_m=0.03, following_error_ms=250,
        stall_m=0.001, stall_ms=200, runaway_m=0.02, encoder_max_speed_mps=0.3,
        encoder_bad_reads=5, tension_limit_N=120.0))
    r.to_file(tmp_path / "r.toml")
    assert Robot.from_file(tmp_path / "r.toml") == r


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("hold_output_limit_permille", 1001, r"hold_output_limit_permille must be an integer in "
                                             r"\[1, 1000\]"),
        ("hold_output_limit_permille", 0, r"hold_output_limit_permille must be an integer"),
        ("following_error_m", 0.0, r"following_error_m must be > 0"),
        ("following_error_ms", 70000, r"following_error_ms must be an integer in \[1, 65535\]"),
        ("stall_ms", 0, r"stall_ms must be an integer"),
        ("runaway_m", -0.01, r"runaway_m must be > 0"),
        ("encoder_max_speed_mps", 0.0, r"encoder_max_speed_mps must be > 0"),
        ("encoder_bad_reads", 256, r"encoder_bad_reads must be an integer in \[1, 255\]"),
        ("tension_limit_N", 0.0, r"tension_limit_N must be > 0"),
    ],
)
def test_bad_safety_keys_are_named(tmp_path: Path, key: str, value: object, match: str) -> None:
    path = write(tmp_path, mutate(("drive", key), value))
    with pytest.raises(RobotFileError, match=f"drive: {match}"):
        Robot.from_file(path)


def test_every_safety_key_is_in_the_configuration_crc(prototype: Robot) -> None:
    """A key that changes the board's units or limits changes HELLO's config_crc: a board
    configured from another file is seen for what it is."""
    import dataclasses

    from hoseprint.drive.protocol import config_crc

    base = config_crc(prototype)
    changes = dict(hold_output_limit_permille=500, following_error_m=0.03,
                   following_error_ms=600, stall_m=0.001, stall_ms=400, runaway_m=0.02,
                   encoder_max_speed_mps=0.4, encoder_bad_reads=4, tension_limit_N=99.0,
                   encoder_direction=-prototype.drive.encoder_direction,
                   pump_full_flow_lpm=40.0, motor_stall_torque_Nm=0.8)
    for key, value in changes.items():
        r = dataclasses.replace(prototype, drive=dataclasses.replace(prototype.drive,
                                                                     **{key: value}))
        assert config_crc(r) != base, key


def test_what_the_motors_hold_is_at_the_boards_hold_limit(prototype: Robot) -> None:
    """The tension the planner warns against and the board flags by default is the one the
    board can hold while it holds (paused, held, stopped by a fault that holds): the stall
    torque at ``hold_output_limit_permille`` through the gearbox onto the capstan."""
    import dataclasses

    from hoseprint.drive.protocol import config_from_robot

    d = prototype.drive
    # 3 N·m × 100 / 0.03 m at full duty: 10 kN; the hold limit unset is the output limit
    assert d.hold_limit_permille == d.output_limit_permille == 1000
    assert d.hold_tension_N == pytest.approx(3.0 * 100 / 0.03)
    held = dataclasses.replace(d, output_limit_permille=900, hold_output_limit_permille=400)
    assert held.hold_limit_permille == 400
    assert held.hold_tension_N == pytest.approx(3.0 * 0.4 * 100 / 0.03)  # 4 kN, not 9 kN
    cfg = config_from_robot(dataclasses.replace(prototype, drive=held))
    # the board's hold limit and its TENSION flag's default limit are the same figure
    assert cfg.safety.hold_limit_permille == 400 and cfg.output_limit_permille == 900
    assert cfg.safety.tension_limit_n == 4000
    assert cfg.safety.tension_limit_n == round(
        cfg.safety.tension_full_n * cfg.safety.hold_limit_permille / 1000)
