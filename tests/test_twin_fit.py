"""Identifying the twin (calibrate/twin_fit.py): recovery of a known plant from noisy twin
poses, held-out errors against the noise floor, identifiability, refusals, the robot file.

The data come from independent twin solves of a "true" robot written in the test; the fit
never sees the truth.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from hoseprint import Robot, Twin
from hoseprint.calibrate import (
    Measurements,
    TwinFitError,
    calibrate_twin_file,
    fit_twin,
    read_measurements,
    write_measurements,
)
from hoseprint.cli import main
from hoseprint.drive.mapping import DriveMap
from hoseprint.drive.measure import excitation_lengths, excitation_shapes
from hoseprint.robot import TendonSpec

SIGMA_P = 1e-3
SIGMA_A = math.radians(0.5)
OFFSETS_M = np.array([0.8, -0.5, 1.2, -1.0, 0.4, 0.9]) * 1e-3  # the true length offsets


def true_robot(ea_factor: float = 1.0) -> Robot:
    """The prototype with EI +40 % / -30 %, GJ -30 % / +30 %, tip mass +30 %, EA x factor."""
    r = Robot.prototype()
    s = r.sections
    return replace(
        r, name="true plant",
        sections=(replace(s[0], bending_stiffness_Nm2=350.0, torsional_stiffness_Nm2=133.0),
                  replace(s[1], bending_stiffness_Nm2=175.0, torsional_stiffness_Nm2=247.0)),
        tendon=TendonSpec(stiffness_N=7.0e5 * ea_factor), tip_mass_kg=1.95,
    )


def twin_data(truth: Robot, n: int, seed: int, *, noise: bool = True,
              theta_max_deg: float = 15.0) -> tuple[Measurements, Measurements]:
    """Noisy and exact measurements: the excitation set's lengths, the truth's twin poses
    at those lengths plus the true offsets."""
    prior = Robot.prototype()
    shapes, _ = excitation_shapes(prior, n, math.radians(theta_max_deg))
    lengths = excitation_lengths(prior, shapes, pretension_m=0.5e-3)
    twin = Twin(truth)
    res = [twin.solve(lengths_m=lengths[i] + OFFSETS_M) for i in range(n)]
    pos = np.array([r.position_b for r in res])
    axis = np.array([r.axis_b for r in res])
    exact = Measurements(lengths, pos, axis)
    if not noise:
        return exact, exact
    rng = np.random.default_rng(seed)
    noisy_axis = axis + rng.normal(0.0, SIGMA_A, axis.shape)
    noisy_axis /= np.linalg.norm(noisy_axis, axis=1, keepdims=True)
    return Measurements(lengths, pos + rng.normal(0.0, SIGMA_P, pos.shape), noisy_axis), exact


def truth_values(truth: Robot) -> dict[str, float]:
    out = {f"tendon {i + 1} length_offset_m": float(v) for i, v in enumerate(OFFSETS_M)}
    for k, s in enumerate(truth.sections):
        out[f"section {k + 1} bending_stiffness_Nm2"] = s.bending_stiffness_Nm2
        out[f"section {k + 1} torsional_stiffness_Nm2"] = s.torsional_stiffness_Nm2
    out["tendon stiffness_N"] = truth.tendon.stiffness_N
    out["tip_mass_kg"] = truth.tip_mass_kg
    return out


@pytest.fixture(scope="module")
def matched() -> tuple:
    """60 fitting and 20 held-out poses of the true plant (EA as the prior), and the fit."""
    truth = true_robot()
    noisy, exact = twin_data(truth, 80, seed=0)
    fit_rows, test_rows = noisy.subset(np.arange(60)), noisy.subset(np.arange(60, 80))
    result = fit_twin(Robot.prototype(), fit_rows, holdout=test_rows)
    return truth, noisy, exact, result


@pytest.mark.slow
def test_recovers_the_true_plant_within_three_standard_errors(matched: tuple) -> None:
    truth, _, _, result = matched
    assert result.converged, result.message
    want = truth_values(truth)
    fitted = [p for p in result.parameters if p.fitted]
    assert {p.name for p in fitted} == {
        "section 1 bending_stiffness_Nm2", "section 2 bending_stiffness_Nm2",
        *(f"tendon {i} length_offset_m" for i in range(1, 7)),
    }
    for p in fitted:
        assert p.std_error is not None and p.std_error > 0.0
        assert abs(p.value - want[p.name]) <= 3.0 * p.std_error, (p.name, p.value, want[p.name])
        assert not p.at_bound
    # the prior was 20-50 % off: the fit moved the stiffnesses most of the way
    ei1 = result.parameter("section 1 bending_stiffness_Nm2")
    assert abs(ei1.value - 350.0) < 0.1 * abs(ei1.prior - 350.0)
    # the continuous offsets are the result's; the robot file holds them as zero counts
    assert np.allclose(result.length_offsets_m,
                       [result.parameter(f"tendon {i} length_offset_m").value
                        for i in range(1, 7)])


@pytest.mark.slow
def test_held_out_rms_within_the_noise_floor(matched: tuple) -> None:
    _, noisy, exact, result = matched
    after = result.holdout_after
    assert after is not None and result.n_holdout == 20 and result.n_fit == 60
    floor_p = math.sqrt(3.0) * SIGMA_P
    floor_a = math.sqrt(2.0) * SIGMA_A
    assert result.position_floor_m == pytest.approx(floor_p)
    assert after.rms_position_m <= 1.2 * floor_p
    assert after.rms_axis_rad <= 1.2 * floor_a
    # the floor of the noise actually injected into the held-out rows
    inj_p = np.sqrt(np.mean(np.sum((noisy.tip_position_m[60:] - exact.tip_position_m[60:]) ** 2,
                                   axis=1)))
    assert after.rms_position_m <= 1.2 * inj_p
    # the prior is centimetres off: identification is what brings it to the floor
    assert result.holdout_before.rms_position_m > 10.0 * after.rms_position_m


@pytest.mark.slow
def test_holds_what_the_design_cannot_see(matched: tuple) -> None:
    """Tip mass, torsion and the cable stiffness are held, and the reason is physical:
    scaling EI of both sections and EA together by 1.3 (the tendons act through EI/(d² EA);
    only gravity sees the scale) moves the nozzle by less than the noise per coordinate
    (0.59 mm rms), and so does the tip mass's 30 %, while EI alone moves it by centimetres."""
    truth, noisy, _, result = matched
    held = {p.name: p for p in result.parameters if not p.fitted}
    assert set(held) == {"section 1 torsional_stiffness_Nm2", "section 2 torsional_stiffness_Nm2",
                         "tendon stiffness_N", "tip_mass_kg"}
    for p in held.values():
        assert p.value == p.prior and p.std_error is None
        assert p.status.startswith("held: not determined by the data")
    assert result.singular_values.min() < 1e-2 * result.singular_values.max()
    # independent: the twin with (EI1, EI2, EA) x 1.3 against the truth, same lengths
    lengths = noisy.lengths_m[:20] + OFFSETS_M
    s = truth.sections
    scaled = replace(truth, sections=tuple(
        replace(x, bending_stiffness_Nm2=1.3 * x.bending_stiffness_Nm2) for x in s),
        tendon=TendonSpec(stiffness_N=1.3 * truth.tendon.stiffness_N))
    a = Twin(truth).solve(lengths_m=lengths).position_b
    b = Twin(scaled).solve(lengths_m=lengths).position_b
    c = Twin(replace(truth, tip_mass_kg=1.5)).solve(lengths_m=lengths).position_b
    def rms(u: np.ndarray, v: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((u - v) ** 2, axis=1))))

    assert rms(a, b) < SIGMA_P, rms(a, b)
    assert rms(a, c) < SIGMA_P, rms(a, c)
    # while EI alone x 1.3 moves it by many sigmas (so EI is seen, relative to EA)
    ei_only = replace(truth, sections=scaled.sections)
    d = Twin(ei_only).solve(lengths_m=lengths).position_b
    assert rms(a, d) > 5.0 * SIGMA_P, rms(a, d)


@pytest.mark.slow
def test_a_different_cable_is_absorbed_in_the_stiffness_ratio() -> None:
    """EA 30 % stiffer than the prior: EA is held, and the fitted EI estimates what the data
    determine, close to EI_true · EA_prior / EA_true (gravity moves it by a few %). Its exact
    value, EI*, is the fit of the noise-free data; the noisy fit is within 3σ of it, and the
    held-out error stays at the floor."""
    truth = true_robot(1.3)
    noisy, exact = twin_data(truth, 80, seed=1)
    groups = ("bending", "tendon_stiffness", "length_offsets")
    star = fit_twin(Robot.prototype(), exact.subset(np.arange(60)), fit=groups)
    result = fit_twin(Robot.prototype(), noisy.subset(np.arange(60)),
                      holdout=noisy.subset(np.arange(60, 80)), fit=groups)
    assert result.converged and star.converged
    assert not result.parameter("tendon stiffness_N").fitted
    assert star.after.rms_position_m < 0.1 * SIGMA_P  # the held EA costs < 0.1 mm
    for k, ei in enumerate((350.0, 175.0)):
        name = f"section {k + 1} bending_stiffness_Nm2"
        ei_star = star.parameter(name).value
        assert ei_star == pytest.approx(ei / 1.3, rel=0.03)
        p = result.parameter(name)
        assert abs(p.value - ei_star) <= 3.0 * p.std_error, (p.value, ei_star)
    assert result.holdout_after.rms_position_m <= 1.2 * math.sqrt(3.0) * SIGMA_P


def test_noise_free_data_of_the_prior_give_the_prior_and_no_error() -> None:
    """Exact poses of the prior itself: the fit stays at the prior (to solver precision)."""
    prior = Robot.prototype()
    shapes, _ = excitation_shapes(prior, 14, math.radians(15.0))
    lengths = excitation_lengths(prior, shapes, pretension_m=0.5e-3)
    res = Twin(prior).solve(lengths_m=lengths)
    data = Measurements(lengths, res.position_b, res.axis_b)
    result = fit_twin(prior, data, fit=("bending", "length_offsets"))
    assert result.before.rms_position_m < 1e-9
    for p in result.parameters:
        if p.fitted:
            scale = 1e-3 if p.unit == "m" else p.prior
            assert abs(p.value - p.prior) < 1e-5 * scale, p.name


# -- refusals ---------------------------------------------------------------------------------
def _data(shapes: np.ndarray) -> Measurements:
    prior = Robot.prototype()
    lengths = excitation_lengths(prior, shapes)
    res = Twin(prior).solve(lengths_m=lengths)
    return Measurements(lengths, res.position_b, res.axis_b)


def test_refuses_too_few_poses() -> None:
    shapes, _ = excitation_shapes(Robot.prototype(), 13, 0.2)
    with pytest.raises(TwinFitError, match=r"too few poses: 9 rows \(54 residuals\) for 12"):
        fit_twin(Robot.prototype(), _data(shapes[:9]))


def test_refuses_all_straight_poses() -> None:
    shapes = np.zeros((12, 2, 2))
    shapes[:, :, 0] = np.linspace(0.0, 0.01, 12)[:, None]  # below 1 degree
    with pytest.raises(TwinFitError, match=r"all 12 poses are straight \(largest bend 0\.57"):
        fit_twin(Robot.prototype(), _data(shapes))


def test_refuses_a_section_that_never_bends() -> None:
    shapes, _ = excitation_shapes(Robot.prototype(), 20, 0.2)
    shapes[:, 1, 0] = 0.0
    with pytest.raises(TwinFitError, match=r"section 2 is straight in all 20 poses"):
        fit_twin(Robot.prototype(), _data(shapes))


def test_refuses_one_bending_plane() -> None:
    rng = np.random.default_rng(3)
    shapes = np.zeros((15, 2, 2))
    shapes[:, :, 0] = rng.uniform(0.05, 0.25, (15, 2))
    shapes[:, 0, 1] = np.where(rng.uniform(size=15) < 0.5, 0.0, math.pi)  # both directions
    shapes[:, 1, 1] = rng.uniform(-math.pi, math.pi, 15)
    with pytest.raises(TwinFitError, match=r"section 1: all 15 bent poses lie in one bending "
                                           r"plane \(phi = 0\.0 or 180\.0 deg\)"):
        fit_twin(Robot.prototype(), _data(shapes))


def test_bad_options_are_named() -> None:
    shapes, _ = excitation_shapes(Robot.prototype(), 13, 0.2)
    data = _data(shapes)
    with pytest.raises(ValueError, match=r"fit must be a non-empty subset"):
        fit_twin(Robot.prototype(), data, fit=("mass",))
    with pytest.raises(ValueError, match=r"position_sigma_m must be > 0, got 0\.0"):
        fit_twin(Robot.prototype(), data, position_sigma_m=0.0)


# -- the file, the CLI, non-convergence --------------------------------------------------------
@pytest.fixture(scope="module")
def meas_file(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    truth = replace(true_robot(), drive=replace(
        Robot.prototype().drive,
        zero_counts=tuple(33554432 + d for d in (-17, 11, -26, 22, -9, -20))))
    noisy, _ = twin_data(truth, 40, seed=4)
    path = tmp_path_factory.mktemp("twinfit") / "meas.csv"
    write_measurements(path, noisy)
    return truth, path


@pytest.mark.slow
def test_calibrate_file_writes_a_robot_that_round_trips(meas_file: tuple, tmp_path) -> None:
    _, path = meas_file
    out = tmp_path / "identified.toml"
    result = calibrate_twin_file(path, out, holdout_every=5)
    assert result.converged and result.n_fit == 32 and result.n_holdout == 8
    loaded = Robot.from_file(out)
    assert loaded == result.robot
    loaded.to_file(tmp_path / "again.toml")
    assert Robot.from_file(tmp_path / "again.toml") == loaded
    # the offsets are a zero correction: the twin's length L (= measured l + offset) goes to
    # the counts that the prior's map gave l = L - offset
    prior_map, new_map = DriveMap.from_robot(Robot.prototype()), DriveMap.from_robot(loaded)
    l_cmd = Robot.prototype().straight_tendon_lengths_m - 0.01
    reached = prior_map.counts_to_lengths(new_map.lengths_to_counts(l_cmd))
    assert np.all(np.abs(reached - (l_cmd - result.length_offsets_m))
                  <= prior_map.metres_per_count)  # two roundings to whole counts
    # the identified stiffness is in the file
    assert loaded.sections[0].bending_stiffness_Nm2 == pytest.approx(
        result.parameter("section 1 bending_stiffness_Nm2").value)


def test_a_fit_that_does_not_converge_writes_nothing(meas_file: tuple, tmp_path) -> None:
    _, path = meas_file
    robot_file = tmp_path / "robot.toml"
    Robot.prototype().to_file(robot_file)
    before = robot_file.read_bytes()
    result = calibrate_twin_file(path, robot_file, robot_path=robot_file, max_nfev=1)
    assert not result.converged
    assert robot_file.read_bytes() == before
    assert "NOT converged" in result.to_text()


def test_cli_not_converged_exit_1_and_nothing_written(meas_file: tuple, tmp_path, capsys,
                                                      monkeypatch) -> None:
    import hoseprint.calibrate.twin_fit as tf

    _, path = meas_file
    out = tmp_path / "out.toml"
    real = tf.fit_twin
    monkeypatch.setattr(tf, "fit_twin", lambda *a, **k: real(*a, **{**k, "max_nfev": 1}))
    assert main(["calibrate", str(path), "--model", "twin", "-o", str(out)]) == 1
    assert not out.exists()
    assert "did not converge: nothing written" in capsys.readouterr().out


@pytest.mark.slow
def test_cli_json(meas_file: tuple, tmp_path, capsys) -> None:
    _, path = meas_file
    out = tmp_path / "out.toml"
    assert main(["calibrate", str(path), "--model", "twin", "--holdout-every", "0", "--json",
                 "-o", str(out)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["converged"] and data["n_holdout"] == 0 and data["holdout_after"] is None
    names = {p["name"]: p for p in data["parameters"]}
    assert names["tip_mass_kg"]["status"].startswith("held")
    assert Robot.from_file(out).sections[1].bending_stiffness_Nm2 == pytest.approx(
        names["section 2 bending_stiffness_Nm2"]["value"])


def test_cli_refusals_are_one_line(tmp_path, capsys) -> None:
    shapes, _ = excitation_shapes(Robot.prototype(), 13, 0.2)
    path = tmp_path / "few.csv"
    write_measurements(path, _data(shapes[:8]))
    assert read_measurements(path).lengths_m.shape == (8, 6)
    assert main(["calibrate", str(path), "--model", "twin", "--holdout-every", "0", "-o",
                 str(tmp_path / "x.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "too few poses: 8 rows" in err
    assert main(["calibrate", str(path), "--model", "twin", "--holdout-every", "1", "-o",
                 str(tmp_path / "x.toml")]) == 2
    assert "holdout_every must be 0 (none) or >= 2" in capsys.readouterr().err
    assert main(["calibrate", str(path), "--holdout-every", "3", "-o",
                 str(tmp_path / "x.toml")]) == 2
    assert "--holdout-every is for --model twin" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()
