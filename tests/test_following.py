"""The board's following error, predicted and commanded away (``plan/timing/following.py``,
docs/dynamics.md "The drive's following error").

References:

- **closed forms** of the PI loop ``kp e + ki ∫e = u`` (``kd = 0``) for a load ramp then hold
  and for a speed step, written out here;
- **the board's own loop**: the sim's C core (``firmware/core/pid.c``) driving the static twin
  plant through one layer of the shaped square with the lengths as planned; its following
  error is the journal's commanded minus measured counts at each applied set-point (the
  encoders' own reading), compared with the model from the twin's tensions at the commanded
  lengths;
- **the job file's rules** (field, value, allowed).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hoseprint import Robot, Twin
from hoseprint.frames import R_WB
from hoseprint.plan import job_from_dict
from hoseprint.plan.pipeline.job import JobError
from hoseprint.plan.timing.following import FollowingCompensation, FollowingLoop
from hoseprint.runner.journal import read_journal
from hoseprint.studies.as_printed import print_on_sim

ROOT = Path(__file__).resolve().parents[1]
PROTO = Robot.prototype()
RATE_HZ = 50.0


def _loop() -> FollowingLoop:
    return FollowingLoop.from_robot(PROTO)


def test_the_loop_constants_are_the_robot_files() -> None:
    d = PROTO.drive
    lp = _loop()
    # 1 N on a 30 mm capstan through 100:1 onto a 3 N·m stall torque: 0.1 ‰ of duty
    assert lp.load_permille_per_n == pytest.approx(1000 * 0.03 / (100 * 3.0), rel=1e-12)
    assert lp.load_permille_per_n == pytest.approx(
        1000 * d.capstan_radius_m / (d.gear_ratio * d.motor_stall_torque_Nm), rel=1e-12)
    # 5300 rpm / 100 at 4096 counts a turn
    assert lp.no_load_cps == pytest.approx(5300 / 60 / 100 * 4096, rel=1e-12)
    assert (lp.kp, lp.ki, lp.kd) == (10.0, 10.0, 0.0)


def test_a_load_ramp_then_hold_lags_as_the_pi_loop_in_closed_form() -> None:
    """Standing still, the tension ramps by ``rate`` N/s for ``t1`` s, then holds: the PI's
    error ``(a/ki)(1 − e^{−t/τ})``, then decaying as ``e^{−(t−t1)/τ}`` (a the load duty's
    rate, τ = kp/ki)."""
    lp = _loop()
    comp = FollowingCompensation(lp)
    t = np.arange(0.0, 6.0, 1.0 / RATE_HZ)
    rate, t1 = 300.0, 1.5  # N/s, s: 450 N more, as a corner changes a proximal tendon's
    tension = 2900.0 + rate * np.minimum(t, t1)
    lengths = np.full((t.size, 1), 0.69)
    e = comp.errors(t, lengths, tension[:, None])[:, 0]
    a = -lp.direction * lp.load_permille_per_n * rate  # ‰/s
    tau = lp.kp / lp.ki
    ref = np.where(t <= t1, a / lp.ki * (1 - np.exp(-t / tau)),
                   a / lp.ki * (1 - np.exp(-t1 / tau)) * np.exp(-(t - t1) / tau))
    peak = float(np.max(np.abs(ref)))
    assert peak == pytest.approx(3.0 * (1 - math.exp(-1.5)), rel=1e-9)  # 2.33 counts
    # backward Euler at the set-point rate: first order in h / tau = 0.02
    np.testing.assert_allclose(e, ref, atol=0.015 * peak)
    assert e[0] == 0.0  # the run starts settled


def test_a_speed_step_lags_by_the_back_emf_duty_over_kp_decaying() -> None:
    """From rest the tendon pays out at ``v`` counts/s: the motor needs ``v/ω_nl`` more duty,
    the P term gives it at once, the integral takes it over: ``e = (1000 v / ω_nl / kp)
    e^{−t/τ}``."""
    lp = _loop()
    comp = FollowingCompensation(lp)
    t = np.arange(0.0, 4.0, 1.0 / RATE_HZ)
    v = 100.0  # counts/s, the square's fastest tendons
    x = np.where(t > 0, v * t, 0.0)
    lengths = (x * lp.direction * lp.metres_per_count + 0.69)[:, None]
    e = comp.errors(t, lengths, np.full((t.size, 1), 1500.0))[:, 0]
    tau = lp.kp / lp.ki
    e0 = 1000.0 * v / lp.no_load_cps / lp.kp  # 2.76 counts
    ref = np.where(t > 0, e0 * np.exp(-(t - 1.0 / RATE_HZ) / tau), 0.0)
    np.testing.assert_allclose(e[1:], ref[1:], atol=0.03 * e0)
    # the commanded lengths lead by the error: a count is metres_per_count of tendon
    shifted = FollowingCompensation(lp).shift(t, lengths, np.full((t.size, 1), 1500.0))
    np.testing.assert_allclose((shifted - lengths)[:, 0],
                               e * lp.direction * lp.metres_per_count, rtol=1e-12, atol=1e-15)


def test_chunks_continue_the_state() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(200) / RATE_HZ
    lengths = 0.69 + np.cumsum(rng.normal(0, 2e-5, (200, 3)), axis=0)
    tensions = 2000 + np.cumsum(rng.normal(0, 20, (200, 3)), axis=0)
    whole = FollowingCompensation(_loop()).errors(t, lengths, tensions)
    comp = FollowingCompensation(_loop())
    parts = [comp.errors(t[a:b], lengths[a:b], tensions[a:b]) for a, b in
             ((0, 7), (7, 120), (120, 200))]
    np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_the_commands_stay_within_the_drive_limits_and_catch_up() -> None:
    """A tendon that reverses at the acceleration limit (its second difference ``a_max h²``
    at one set-point, as a timed plan may have) and goes taut there (the tension ramping
    up): the shifted commands break the limits the final check has (first and second
    differences, ``check_limits``); held to them, they pass it, equal the shift wherever it
    was within reach, and catch up with it within a few set-points."""
    from hoseprint.plan.timing.limits import ChannelLimits, check_limits

    limits = ChannelLimits.tendons(PROTO)
    h = 1.0 / RATE_HZ
    t = np.arange(0.0, 2.0, h)
    v = PROTO.drive.max_accel_mps2 * h / 2  # 5 mm/s: ±v is a_max over one set-point
    t_k = 0.8  # the reversal
    x = 0.69 - v * np.where(t <= t_k, t, 2 * t_k - t)
    n = PROTO.n_tendons
    lengths = np.repeat(x[:, None], n, axis=1)
    tensions = (100.0 + 2000.0 * np.clip((t - t_k) / 0.3, 0.0, 1.0))[:, None] * np.ones(n)
    plan_check = check_limits(lengths, RATE_HZ, limits)
    assert plan_check.ok and plan_check.accel_ratio.max() == pytest.approx(1.0, rel=1e-6)
    wanted = FollowingCompensation(_loop()).shift(t, lengths, tensions)
    assert not check_limits(wanted, RATE_HZ, limits).ok
    bounded = (limits.max_speed[:n], limits.max_accel[:n], RATE_HZ)
    comp = FollowingCompensation(_loop(), bounded)
    out = comp.shift(t, lengths, tensions)
    assert check_limits(out, RATE_HZ, limits).ok
    held = np.abs(out - wanted).max(axis=1)
    assert 0 < comp.limited_setpoints == int(np.count_nonzero(held)) <= 10
    assert comp.max_held_back_m == pytest.approx(float(held.max()), rel=1e-12)
    # held back only where the tendon starts from rest (the back-EMF's step on top of the
    # start) and at the reversal; caught up within a quarter second
    when = t[np.flatnonzero(held)]
    assert np.all((when <= 2 * h) | ((when >= t_k - 1e-9) & (when < t_k + 0.25))), when
    np.testing.assert_array_equal(out[held == 0], wanted[held == 0])
    assert comp.to_dict()["limited_setpoints"] == comp.limited_setpoints
    # in chunks: the same commands (the limits' state carries over)
    parts = FollowingCompensation(_loop(), bounded)
    chunks = [parts.shift(t[a:b], lengths[a:b], tensions[a:b]) for a, b in
              ((0, 3), (3, 41), (41, t.size))]
    np.testing.assert_array_equal(np.concatenate(chunks), out)


def test_a_loop_without_gains_is_refused() -> None:
    with pytest.raises(ValueError, match="no gains"):
        FollowingCompensation(replace(_loop(), kp=0.0, ki=0.0))


# -- the job file -----------------------------------------------------------------------------
def _square(**dynamics: str) -> dict:
    table = tomllib.loads((ROOT / "examples" / "square_twin.toml").read_text())
    table["path"]["file"] = str(ROOT / "examples" / "square.gcode")
    table["dynamics"] = {"shaper": "ei", **dynamics}
    return table


def test_twin_plans_compensate_by_default_kinematic_plans_do_not() -> None:
    assert job_from_dict(_square(), source="sq").dynamics.following == "compensated"
    assert job_from_dict(_square(following="none"), source="sq").dynamics.following == "none"
    kin = _square()
    kin["model"] = "constant"
    del kin["twin"]
    assert job_from_dict(kin, source="sq").dynamics.following == "none"
    kin["dynamics"]["following"] = "compensated"
    with pytest.raises(JobError, match=r'sq: \[dynamics\] following = "compensated" needs '
                                       r'model = "twin".*allowed with this model: "none"'):
        job_from_dict(kin, source="sq")


@pytest.mark.parametrize("value", ["on", 1, "Compensated"])
def test_a_bad_following_value_names_field_value_and_allowed(value: object) -> None:
    with pytest.raises(JobError) as exc:
        job_from_dict(_square(following=value), source="sq")  # type: ignore[arg-type]
    msg = str(exc.value)
    assert "[dynamics]" in msg and "following" in msg and repr(value) in msg
    assert "'compensated'" in msg and "'none'" in msg


# -- against the board's own loop -------------------------------------------------------------
def _one_layer(tmp: Path) -> dict:
    lines = (ROOT / "examples" / "square.gcode").read_text().splitlines()
    second = [i for i, line in enumerate(lines) if line.startswith(";LAYER_CHANGE")][1]
    (tmp / "one_layer.gcode").write_text("\n".join(lines[:second]) + "\n")
    table = _square(following="none")
    table["path"]["file"] = str(tmp / "one_layer.gcode")
    return table


@pytest.mark.slow
def test_the_model_predicts_the_boards_own_following_error_through_the_corners(
        tmp_path: Path) -> None:
    """One layer of the shaped square, lengths as planned, on the static twin plant (the
    motors loaded by the twin's tensions at the encoders' lengths): the board's following
    error at each set-point against the model from the twin's tensions at the planned lengths
    (speeds and loads change at every corner: the transient, not only the steady ramp)."""
    run = print_on_sim(_one_layer(tmp_path), tmp_path / "run", model="twin", plant="twin",
                       following="none")
    rows = read_journal(Path(run.plan_dir) / "journal.sqlite").rows
    lp = _loop()
    per = lp.direction * lp.metres_per_count
    measured = np.rint((rows.commanded_m - rows.measured_m) / per)  # whole counts
    program = Path(run.plan_dir) / "program.csv"
    rho = float(program.read_text().split("fill_density_kg_m3: ")[1].split()[0])
    twin = Twin(PROTO, R_WB.T @ np.array([0.0, 0.0, -9.81]), fill_density_kg_m3=rho)
    tensions = np.asarray(twin.solve(lengths_m=rows.commanded_m).tensions_n)
    np.testing.assert_array_equal(np.diff(rows.row), 1)  # every set-point, in order
    predicted = FollowingCompensation(lp).errors(rows.t_s, rows.commanded_m, tensions)
    load_only = FollowingCompensation(replace(lp, no_load_cps=math.inf)).errors(
        rows.t_s, rows.commanded_m, tensions)
    p = rows.printing
    rms = np.sqrt(np.mean(measured[p] ** 2, axis=0))
    resid = np.sqrt(np.mean((measured[p] - predicted[p]) ** 2, axis=0))
    resid_load = np.sqrt(np.mean((measured[p] - load_only[p]) ** 2, axis=0))
    assert np.all(rms > 1.5)  # a lag of counts: 1.9–3.9 counts RMS
    # within the encoder's count (the floor reading and the loop's hunting): 0.3–0.6 counts
    assert np.all(resid <= 0.7)
    assert np.all(resid <= 0.3 * rms)
    slope = np.sum(predicted[p] * measured[p], axis=0) / np.sum(predicted[p] ** 2, axis=0)
    np.testing.assert_allclose(slope, 1.0, atol=0.05)
    # the motor's back-EMF is half of what the tension-only model leaves on the proximal
    # tendons (the prototype that overcorrected the corners left it out)
    assert np.all(resid[:3] <= 0.8 * resid_load[:3])
