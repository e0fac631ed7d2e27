"""The first frequency and the damping ratio from a ring-down (calibrate/ringdown.py,
docs/calibration.md): recovered from the damped oscillator's closed form with noise, and from
ring-downs of the twin's linearised dynamics (docs/dynamics.md) whose modes are the truth;
the file format, its refusals and the CLI that writes ``[hose] damping_ratio``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hoseprint import Robot, model
from hoseprint.calibrate import MeasurementFileError
from hoseprint.calibrate.ringdown import (
    RingDown,
    RingDownError,
    fit_ringdown,
    read_ringdown,
    twin_frequencies,
    write_ringdown,
)
from hoseprint.cli import main
from hoseprint.studies.twin_calibration import synthetic_ringdown


def test_recovers_a_damped_oscillator_from_its_closed_form() -> None:
    """x(t) = A e^{-zeta w t} cos(w_d t + p) along a fixed direction, 0.2 mm noise: the
    natural frequency and the damping ratio within 3 standard errors, which are small."""
    f, zeta = 2.5, 0.03
    w = 2 * math.pi * f
    t = np.arange(1, 1201) / 100.0
    x = 4e-3 * np.exp(-zeta * w * t) * np.cos(w * math.sqrt(1 - zeta**2) * t + 0.7)
    direction = np.array([0.6, 0.8, 0.0])
    rng = np.random.default_rng(0)
    pos = np.array([0.1, 0.0, 1.4]) + x[:, None] * direction + rng.normal(0, 2e-4, (t.size, 3))
    fit = fit_ringdown(RingDown(t, pos))
    assert abs(fit.frequency_hz[0] - f) <= 3 * fit.frequency_std_hz[0]
    assert abs(fit.damping_ratio[0] - zeta) <= 3 * fit.damping_ratio_std[0]
    assert fit.frequency_std_hz[0] < 1e-3 * f and fit.damping_ratio_std[0] < 0.05 * zeta
    assert abs(abs(fit.direction_b["position"] @ direction) - 1.0) < 1e-3
    assert fit.residual_rms["position"] == pytest.approx(2e-4, rel=0.1)
    # the logarithmic decrement of the peaks agrees (a coarser check)
    assert fit.log_decrement_damping_ratio == pytest.approx(zeta, rel=0.15)
    assert fit.log_decrement_frequency_hz == pytest.approx(f * math.sqrt(1 - zeta**2), rel=0.01)


@pytest.mark.parametrize("zeta", [0.02, 0.05, 0.1])
def test_recovers_the_linearised_hoses_first_mode(zeta: float) -> None:
    """A ring-down of the prototype's linearised dynamics (straight, 3 mm pretension, tendons
    held through the servos), recorded at 100 Hz with 0.1 mm and 0.05 deg of noise: the fit
    gives its first mode's frequency and damping ratio."""
    rd, lin = synthetic_ringdown(damping_ratio=zeta, rng=1)
    f_true = float(lin.modes.frequencies_hz[0])
    assert lin.modes.kinds[0] == "bending" and lin.modes.damping_ratios[0] == pytest.approx(zeta)
    fit = fit_ringdown(rd)
    assert abs(fit.frequency_hz[0] - f_true) <= 3 * fit.frequency_std_hz[0]
    assert abs(fit.frequency_hz[0] / f_true - 1) < 3e-3
    assert abs(fit.damping_ratio[0] - zeta) <= 3 * fit.damping_ratio_std[0]
    assert abs(fit.damping_ratio[0] / zeta - 1) < 0.05
    # the push was along x_B: so is the swing, in position and in the axis
    assert abs(fit.direction_b["position"][0]) > 0.99
    assert abs(fit.direction_b["axis"][0]) > 0.9  # the axis swing is 0.07 deg, its noise 0.05
    # the file's held lengths give the twin's own prediction: the truth
    assert twin_frequencies(Robot.prototype(), rd.lengths_m)[0] == pytest.approx(f_true,
                                                                                  rel=1e-9)


def test_a_split_pair_at_a_bent_pose_takes_two_modes() -> None:
    """Bent 0.4 rad toward tendon 1 (tendon 5 slack) the first pair splits; a push between its
    two directions beats in one fit and is resolved by two."""
    robot = Robot.prototype()
    lengths = model("constant", robot).tendon_lengths(np.array([[0.4, 0.0], [0.4, 0.0]])) - 3e-3
    rd, lin = synthetic_ringdown(robot, lengths, push_n=(4.0, 4.0, 0.0), damping_ratio=0.03,
                                 duration_s=12.0, rng=2)
    f = np.sort(lin.modes.frequencies_hz[:2])
    assert f[1] - f[0] > 0.2  # split
    fit = fit_ringdown(rd, n_modes=2)
    got = np.sort(fit.frequency_hz)
    sd = fit.frequency_std_hz[np.argsort(fit.frequency_hz)]
    assert np.all(np.abs(got - f) <= 3 * sd + 1e-3 * f)
    assert np.allclose(fit.damping_ratio, 0.03, rtol=0.1)


def test_file_round_trip_and_refusals(tmp_path) -> None:
    rd, _ = synthetic_ringdown(duration_s=2.0, rng=3)
    path = tmp_path / "ring.csv"
    write_ringdown(path, rd, comment="a test\nsecond line")
    back = read_ringdown(path, n_tendons=6)
    assert np.array_equal(back.t_s, rd.t_s) and np.array_equal(back.tip_position_m,
                                                                 rd.tip_position_m)
    np.testing.assert_allclose(back.tip_axis, rd.tip_axis, atol=1e-15)
    assert np.allclose(back.lengths_m, rd.lengths_m, rtol=0, atol=1e-15)
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,tip_x_m,tip_y_m,tip_z_m,speed\n0,0,0,1,2\n", encoding="utf-8")
    with pytest.raises(MeasurementFileError, match=r"bad\.csv, line 1: unknown column 'speed'"):
        read_ringdown(bad)
    bad.write_text("t_s,tip_x_m,tip_y_m,tip_z_m\n0.1,0,0,1\n0.1,0,0,1\n", encoding="utf-8")
    with pytest.raises(MeasurementFileError, match=r"line 3, column t_s: 0\.1 s does not "
                                                   r"increase"):
        read_ringdown(bad)
    bad.write_text("t_s,tip_x_m,tip_y_m\n0,0,0\n", encoding="utf-8")
    with pytest.raises(MeasurementFileError, match=r"column 'tip_x_m' needs tip_x_m, tip_y_m, "
                                                   r"tip_z_m"):
        read_ringdown(bad)
    short = RingDown(rd.t_s[:10], rd.tip_position_m[:10])
    with pytest.raises(RingDownError, match=r"holds 10 samples; a ring-down fit needs at "
                                            r"least 20"):
        fit_ringdown(short)
    still = RingDown(rd.t_s, np.ones((rd.t_s.size, 3)))
    with pytest.raises(RingDownError, match=r"does not move"):
        fit_ringdown(still)
    with pytest.raises(RingDownError, match=r"n_modes must be 1 or 2, got 3"):
        fit_ringdown(rd, n_modes=3)


def test_cli_writes_the_damping_ratio_into_the_robot_file(tmp_path, capsys) -> None:
    rd, lin = synthetic_ringdown(damping_ratio=0.07, rng=5)
    path = tmp_path / "ring.csv"
    write_ringdown(path, rd)
    out = tmp_path / "robot.toml"
    assert main(["calibrate", str(path), "--model", "ringdown", "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    zeta = report["damping_ratio"][0]
    assert abs(zeta - 0.07) <= 3 * report["damping_ratio_std"][0]
    assert Robot.from_file(out).hose.damping_ratio == pytest.approx(zeta)
    assert Robot.from_file(out).hose.damping_source == "ring-down"  # no longer assumed
    assert main(["modes", "--robot", str(out), "--count", "1", "--json"]) == 0
    modes = json.loads(capsys.readouterr().out)
    assert modes["damping_ratios"] == [pytest.approx(zeta)] and not modes["damping_assumed"]
    assert report["twin_frequencies_hz"][0] == pytest.approx(lin.modes.frequencies_hz[0])
    assert main(["calibrate", str(path), "--model", "ringdown", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "mode 1: natural frequency" in text and "damping_ratio = " in text
    assert main(["calibrate", str(path), "--modes", "2", "-o", str(out)]) == 2
    assert "--start-s and --modes are for --model ringdown" in capsys.readouterr().err
