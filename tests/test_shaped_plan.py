"""Plans shaped for the swaying, full hose (docs/dynamics.md, "Shaping the motion";
docs/planning.md, "The full hose").

References: a fresh twin filled with the paper mix's mortar and linearised by hand at the
program's own lengths (the modes); the hose stepped at the board's 1 kHz by
``HoseDynamics`` through the program's lengths, linear between set-points (the sway); the
nozzle columns differentiated (the speed); the robot file's drive limits (the limits).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from hoseprint import Robot, Twin
from hoseprint.plan import plan
from hoseprint.plan.pipeline.job import JobError, job_from_dict
from hoseprint.process import PAPER_MIX
from hoseprint.twin import HoseDynamics, linearise

R_WB = np.diag([1.0, -1.0, -1.0])
MORTAR = PAPER_MIX.per_cubic_metre().fresh_density_kg_m3
PROTO = Robot.prototype()

WALL = {
    "name": "twin-wall", "robot": "prototype", "model": "twin",
    "mount": {"kind": "vertical-axis", "base_m": [0.0, 0.0, 2.0], "z_range_m": [1.2, 3.5]},
    "path": {"kind": "line", "start_m": [-0.1, -0.1], "end_m": [0.1, -0.1]},
    "layers": {"count": 1, "height_m": 0.015},
    "process": {"bead_width_m": 0.05, "bead_height_m": 0.015, "speed_mps": 0.05,
                "rate_hz": 50},
    "material": {"preset": "paper", "open_time_s": 1200},
}


def _job(shaper: str | None = None, **changes: object) -> dict:
    data = copy.deepcopy(WALL)
    # the lengths as planned (not shifted by the drive's predicted following error): the hose
    # stepped through the program's lengths is the hose the plan meant
    data["dynamics"] = {"following": "none"}
    data.update(changes)
    if shaper is not None:
        data["dynamics"] = {**data["dynamics"], "shaper": shaper}
    return data


@pytest.fixture(scope="module")
def walls() -> dict[str, object]:
    return {name: plan(job_from_dict(_job(None if name == "default" else name)))
            for name in ("default", "none", "zvd")}


def _full_twin() -> Twin:
    return Twin(PROTO, gravity_mps2=(0.0, 0.0, 9.81), fill_density_kg_m3=MORTAR)


def _first_pair(lengths: np.ndarray) -> np.ndarray:
    twin = _full_twin()
    lin = linearise(twin, twin.solve(lengths_m=lengths), servo="gains", n_modes=4)
    return lin.modes.frequencies_hz[:2]


def test_the_default_plan_is_shaped_with_ei_for_the_full_hoses_first_modes(walls) -> None:
    p = walls["default"]
    dyn, fill = p.summary.dynamics, p.summary.fill
    assert dyn["shaper"] == "ei" and dyn["stretches"] == 1 and dyn["not_shaped"] == 0
    assert fill["state"] == "full" and fill["density_kg_m3"] == pytest.approx(MORTAR)
    assert fill["bore_m"] == PROTO.hose.bore_diameter_m
    assert fill["kg_per_m"] == pytest.approx(MORTAR * np.pi * 0.0508**2 / 4)  # 4.38 kg/m
    lengths = p.program.tendon_lengths_m
    f = np.concatenate([_first_pair(lengths[0]), _first_pair(lengths[-1])])
    assert dyn["first_mode_hz"] == pytest.approx([f.min(), f.max()], rel=1e-6)
    assert 3.0 < f.min() < f.max() < 3.6  # the full hose, held: 3.3 Hz (docs/dynamics.md)
    # the move takes the EI's duration (one damped period of the band's centre) longer
    centre = np.sqrt(f.min() * f.max())
    plain = walls["none"].summary.duration_s
    assert p.summary.duration_s - plain == pytest.approx(1.0 / (centre * np.sqrt(1 - 0.05**2)),
                                                        abs=0.03)
    assert walls["none"].summary.dynamics["added_time_s"] == 0.0


def test_the_shaped_flow_is_the_shaped_speed_times_the_bead(walls) -> None:
    for name in ("default", "zvd"):
        prog = walls[name].program
        area = 0.05 * 0.015
        pr = prog.printing
        np.testing.assert_allclose(prog.flow_lpm[pr], prog.speed_mps[pr] * area * 60_000,
                                   rtol=1e-12)
        # the speed is the nozzle's along the path: the program's own nozzle differentiated
        d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(prog.nozzle_w, axis=0),
                                                            axis=1))])
        # between two set-points the nozzle moves the trapezoid rule of their speeds (the
        # shaped speed is piecewise linear: off by a ramp's acceleration change times dt/8
        # where a kink falls between them)
        step = np.diff(d) * 50
        mean = 0.5 * (prog.speed_mps[1:] + prog.speed_mps[:-1])
        np.testing.assert_allclose(step, mean, atol=0.25 * 0.02 / 8 + 1e-6)
        assert d[-1] == pytest.approx(np.sum(mean) / 50, rel=1e-4)
        assert prog.speed_mps.max() <= 0.05 * (1 + 1e-9)


def test_shaped_plans_keep_the_drive_limits(walls) -> None:
    drive = PROTO.drive
    vmax = drive.motor_speed_rpm / 60 / drive.gear_ratio * 2 * np.pi * drive.capstan_radius_m
    for p in walls.values():
        lengths = p.program.tendon_lengths_m
        speed = np.abs(np.diff(lengths, axis=0)) * 50
        padded = np.concatenate([lengths[:1], lengths, lengths[-1:]])
        accel = np.abs(np.diff(padded, n=2, axis=0)) * 50**2
        assert speed.max() <= vmax and accel.max() <= drive.max_accel_mps2


def _sway_at_1khz(p, settle_s: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """The hose stepped at 1 kHz through the program's lengths (linear between set-points),
    then held at the last ones: the nozzle's distance from where it would rest, and time."""
    prog = p.program
    t = np.arange(0.0, prog.t_s[-1] + settle_s, 1e-3)
    lengths = np.column_stack([np.interp(t, prog.t_s, prog.tendon_lengths_m[:, i])
                               for i in range(6)])
    hose = HoseDynamics(_full_twin(), lengths[0], servo="gains", dt_s=1e-3)
    sway = np.empty(t.size)
    for k in range(t.size):
        out = hose.step(lengths[k])
        sway[k] = np.linalg.norm(out.position_b - out.static_position_b)
    return t, sway


def test_shaping_leaves_the_hose_still_at_the_stop(walls) -> None:
    """Unshaped, the full hose rings about a millimetre after the wall's end; the EI-shaped
    and ZVD-shaped moves leave a twentieth of it. The planner's prediction (the modes of the
    end pose, stepped at the set-point rate) agrees with the 1 kHz re-linearised hose."""
    ring = {}
    for name, p in walls.items():
        t, sway = _sway_at_1khz(p)
        after = t > p.program.t_s[-1]
        ring[name] = sway[after].max()
        pred = p.summary.dynamics["predicted_sway"]
        assert pred["setpoints"] == p.summary.n_setpoints
        k_end = np.searchsorted(t, p.program.t_s[-1] - 1e-9)
        assert pred["at_stops_max_m"] == pytest.approx(max(sway[0], sway[k_end]), rel=0.15,
                                                       abs=2e-5)
        assert pred["max_m"] == pytest.approx(sway[: k_end + 1].max(), rel=0.15)
    assert 3e-4 < ring["none"] < 3e-3
    assert ring["default"] < 0.08 * ring["none"] and ring["zvd"] < 0.08 * ring["none"]


def test_bad_dynamics_values_are_named() -> None:
    with pytest.raises(JobError, match=r"\[dynamics\]: shaper must be one of 'none', 'zv', "
                                       r"'zvd', 'mzv', 'ei', got 'zvdd'"):
        job_from_dict(_job("zvdd"), source="job.toml")
    with pytest.raises(JobError, match=r"\[dynamics\]: unknown key 'frequency_hz'; allowed "
                                       r"keys are shaper"):
        job_from_dict(_job(dynamics={"frequency_hz": 3.0}), source="job.toml")
    with pytest.raises(JobError, match=r"\[twin\] fill_density_kg_m3 must be >= 0, got -1"):
        job_from_dict(_job(twin={"fill_density_kg_m3": -1.0}), source="job.toml")


def test_an_empty_hose_is_planned_when_asked(walls) -> None:
    p = plan(job_from_dict(_job(twin={"fill_density_kg_m3": 0.0})))
    assert p.summary.fill["state"] == "empty" and p.summary.fill["full_from_setpoint"] is None
    assert p.summary.twin["fill_density_kg_m3"] == 0.0
    # the empty hose is stiffer for its mass: its first mode is higher (4.2 Hz)
    assert p.summary.dynamics["first_mode_hz"][0] > walls["default"].summary.dynamics[
        "first_mode_hz"][1] + 0.5


def test_the_prediction_hands_the_sway_over_at_every_corner() -> None:
    """A square planned with the twin: a stretch per edge, each with the modes of its end;
    the predicted sway at the corners is the 1 kHz re-linearised hose's there (the sway,
    not the coordinates, handed from one stretch's linearisation to the next: with the
    coordinates the static error of a linearisation 10 mm of tendon away read as a
    centimetre of sway)."""
    square = {"kind": "polygon", "vertices_m": [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1],
                                                [-0.1, 0.1]]}
    for shaper in ("none", "ei"):
        p = plan(job_from_dict(_job(shaper, path=square)))
        t, sway = _sway_at_1khz(p, settle_s=0.0)
        stops = p.timings[0].stop_times_s
        assert stops.size == 5  # the start (a corner), three corners and the end
        k = np.searchsorted(t, stops - 1e-9)
        at_stops = sway[np.minimum(k, t.size - 1)]
        pred = p.summary.dynamics["predicted_sway"]
        assert pred["at_stops_max_m"] == pytest.approx(at_stops.max(), rel=0.15, abs=2e-5)
        assert pred["max_m"] == pytest.approx(sway.max(), rel=0.15)
        if shaper == "none":
            plain = at_stops.max()
            assert plain > 3e-4
        else:
            assert at_stops.max() < 0.1 * plain
