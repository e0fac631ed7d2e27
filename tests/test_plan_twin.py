"""Planning with the mechanics twin: ``model = "twin"`` in a job file (docs/planning.md,
"Planning with the twin").

References are independent of the planner: the program is read back with the csv module,
the twin's nozzle at the program's lengths comes from a fresh :class:`hoseprint.Twin`
(gravity along +z_B, the hanging hose), the path from the job's own geometry (a circle of
radius 0.2 m about the z axis at the layer's height; a straight wall), the limits from the
robot file.
"""

from __future__ import annotations

import copy
import csv
import math
from pathlib import Path

import numpy as np
import pytest

from hoseprint import Robot, Twin
from hoseprint.errors import UnreachableError
from hoseprint.plan import TwinPathError, plan, plan_job
from hoseprint.plan.pipeline.job import JobError, job_from_dict
from hoseprint.process import PAPER_MIX
from hoseprint.twin.ik import TwinIK

R_WB = np.diag([1.0, -1.0, -1.0])  # docs/conventions.md: the hose hangs from the platform
#: The mortar that fills the hose while a job prints: the paper mix's fresh density
#: (test_process checks it as mass over volume), in the robot's 2" bore.
MORTAR = PAPER_MIX.per_cubic_metre().fresh_density_kg_m3

CYLINDER = {
    "name": "twin-cylinder", "robot": "prototype", "model": "twin",
    "mount": {"kind": "vertical-axis", "base_m": [0.0, 0.0, 2.0], "z_range_m": [1.2, 3.5]},
    "path": {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
    "layers": {"count": 1, "height_m": 0.015},
    "process": {"bead_width_m": 0.05, "bead_height_m": 0.015, "speed_mps": 0.05,
                "rate_hz": 50},
    "material": {"preset": "paper", "open_time_s": 1200},
    # the program's lengths as the twin planned them (not shifted by the drive's predicted
    # following error, docs/dynamics.md): the twin's nozzle at them is what is checked here
    "dynamics": {"following": "none"},
}


def _job(**changes: object) -> dict:
    data = copy.deepcopy(CYLINDER)
    for key, value in changes.items():
        data[key] = value
    return data


def _read(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    header, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, i] for i, name in enumerate(header)}


def _cols(prog: dict[str, np.ndarray], fmt: str, n: int) -> np.ndarray:
    return np.column_stack([prog[fmt.format(i)] for i in range(1, n + 1)])


def _twin_nozzle(lengths: np.ndarray, platform: np.ndarray, fill: float = MORTAR
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A fresh twin's nozzle position and axis in W at the lengths (one warm-started chain),
    the hose full of the job's mortar (every row runs after the runner's priming)."""
    twin = Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81), fill_density_kg_m3=fill)
    res = twin.solve(lengths_m=lengths)
    assert bool(np.all(res.converged))
    return platform + res.position_b @ R_WB.T, res.axis_b @ R_WB.T


@pytest.fixture(scope="module")
def cylinder(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, dict]:
    out = tmp_path_factory.mktemp("twin-cylinder")
    calls: list[tuple[str, float]] = []
    summary = plan_job(job_from_dict(_job()), out,
                       progress=lambda step, fraction: calls.append((step, fraction)))
    return summary, {"program": _read(out / "program.csv"), "calls": calls, "out": out}


def test_twin_program_puts_the_twins_nozzle_on_the_circle(cylinder: tuple) -> None:
    summary, data = cylinder
    prog = data["program"]
    lengths = _cols(prog, "l_{}_m", 6)
    platform = np.column_stack([prog["platform_x_m"], prog["platform_y_m"],
                                prog["platform_z_m"]])
    pos, axis = _twin_nozzle(lengths, platform)
    # every row, those between waypoints included (5 mm waypoints, 1 mm set-points)
    tol = 1e-4  # [ik] max_deviation_m
    sagitta = 0.005**2 / (8 * 0.2)  # the chord between 5 mm waypoints vs the circle
    radial = np.abs(np.hypot(pos[:, 0], pos[:, 1]) - 0.2)
    assert radial.max() <= tol + sagitta
    assert np.abs(pos[:, 2] - 0.015).max() <= tol  # the first layer's bead height
    down = np.arccos(np.clip(-axis[:, 2], -1.0, 1.0))
    assert down.max() <= 1e-3  # [twin] max_axis_deviation_rad default
    # the program's nozzle columns are the twin's prediction (10 significant digits)
    nozzle = np.column_stack([prog["nozzle_x_m"], prog["nozzle_y_m"], prog["nozzle_z_m"]])
    assert np.abs(nozzle - pos).max() < 1e-8
    err = summary.twin["predicted_nozzle_error"]
    assert err["setpoints"] == summary.n_setpoints == lengths.shape[0]
    assert radial.max() <= err["max_position_m"] + sagitta + 1e-9
    assert err["max_position_m"] <= tol and err["max_axis_rad"] <= 1e-3
    assert 0 < err["rms_position_m"] <= err["max_position_m"]
    # planned for the full hose: the same lengths in the empty hose miss the circle
    assert summary.twin["fill_density_kg_m3"] == pytest.approx(MORTAR, rel=1e-12)
    assert summary.fill["state"] == "full" and summary.fill["full_from_setpoint"] == 0
    empty, _ = _twin_nozzle(lengths, platform, fill=0.0)
    assert np.abs(np.hypot(empty[:, 0], empty[:, 1]) - 0.2).max() > 1e-3


def test_twin_program_shape_columns_are_the_cc_equivalent(cylinder: tuple) -> None:
    from hoseprint import model

    summary, data = cylinder
    prog = data["program"]
    shape = np.stack([np.column_stack([prog[f"theta_{k}_rad"], prog[f"phi_{k}_rad"]])
                      for k in (1, 2)], axis=1)
    pre = summary.twin["pretension_m"]
    assert pre == 3e-3
    cc = model("constant", Robot.prototype()).tendon_lengths(shape) - pre
    assert np.abs(cc - _cols(prog, "l_{}_m", 6)).max() < 5e-9


def test_twin_program_within_the_drive_limits(cylinder: tuple) -> None:
    summary, data = cylinder
    prog = data["program"]
    robot = Robot.prototype()
    dt = 1.0 / 50
    t = prog["t_s"]
    assert np.allclose(np.diff(t), dt, atol=1e-9)
    lengths = _cols(prog, "l_{}_m", 6)
    speed = np.abs(np.diff(lengths, axis=0)) / dt
    accel = np.abs(np.diff(lengths, 2, axis=0)) / dt**2
    assert speed.max() <= robot.drive.max_tendon_speed_mps * (1 + 1e-6)
    assert accel.max() <= robot.drive.max_accel_mps2 * (1 + 1e-6) + 2e-9 / dt**2
    # flow = speed x bead area on printing rows (a 0.05 x 0.015 m bead; 6e4 L/min per m³/s)
    area = 0.05 * 0.015
    printing = prog["printing"] == 1
    assert np.allclose(prog["flow_lpm"][printing], prog["speed_mps"][printing] * area * 6e4,
                       rtol=1e-8, atol=1e-9)
    assert summary.limits["tendon_speed"]["ratio"] <= 1.0


def test_the_tension_warning_is_against_what_the_board_holds(tmp_path: Path) -> None:
    """The cylinder's proximal tendons carry ~5.4 kN. The prototype's motors hold 10 kN at
    full duty: no warning. With ``hold_output_limit_permille`` 400 they hold 4 kN while the
    board holds (a pause, a fault's stop), whatever a running job's output limit: warned,
    naming the 4 kN (3 N·m × 0.4 × 100 / 0.03 m)."""
    import dataclasses

    process = dict(CYLINDER["process"], rate_hz=10, speed_mps=0.1)  # a short plan
    warnings, tensions = [], []
    for limit in (None, 400):
        r = Robot.prototype()
        r = dataclasses.replace(r, drive=dataclasses.replace(
            r.drive, hold_output_limit_permille=limit))
        r.to_file(tmp_path / f"robot-{limit}.toml")
        s = plan_job(job_from_dict(_job(robot=str(tmp_path / f"robot-{limit}.toml"),
                                        process=process)), tmp_path / f"out-{limit}")
        warnings.append([w for w in s.warnings if "its motor can hold" in w])
        tensions.append(s.twin["tensions"])
    top = max(tensions[0]["max_tension_N"])
    assert 4000.0 < top < 10000.0, top
    assert warnings[0] == [] and tensions[0]["within_hold"]
    assert tensions[1]["hold_tension_N"] == pytest.approx(4000.0)
    assert not tensions[1]["within_hold"]
    assert len(warnings[1]) == 1 and "more than the 4000 N" in warnings[1][0], warnings
    assert "hold_output_limit_permille" in warnings[1][0]


def test_progress_is_reported_per_chunk(cylinder: tuple) -> None:
    summary, data = cylinder
    calls = data["calls"]
    # one call per chunk, the fraction of the size estimate's set-points, then 1.0 at the end
    assert len(calls) >= 2 and all(step == "plan" for step, _ in calls)
    done = [f for _, f in calls]
    assert done == sorted(done) and done[-1] == 1.0
    assert done[-2] == min(summary.n_setpoints / int(summary.estimated_setpoints), 1.0)


def test_interpolation_is_checked_and_refined(tmp_path: Path) -> None:
    """A straight wall with waypoints 0.2 m apart: interpolating the lengths between two
    solved waypoints leaves the twin's nozzle off the wall; the planner bisects."""
    data = _job(path={"kind": "line", "start_m": [-0.2, -0.1], "end_m": [0.2, -0.1],
                      "step_m": 0.2})
    tol = 1e-4
    # plain interpolation of the built waypoints, solved independently on the twin
    twin = Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81))
    ik = TwinIK(twin, pretension_m=3e-3, tol_rad=1e-5)
    ends = []
    for x in (-0.2, 0.0):
        target_b = R_WB.T @ (np.array([x, -0.1, 0.015]) - [0.0, 0.0, 2.0])
        ends.append(ik.solve([0.0, 0.0, 1.0], target_b, free_b=[[0.0, 0.0, 1.0]]))
    mid = twin.solve(lengths_m=0.5 * (ends[0].tendon_lengths_m + ends[1].tendon_lengths_m))
    mid_xy = mid.position_b[:2] * [1.0, -1.0]
    plain = math.hypot(mid_xy[0] + 0.1, mid_xy[1] + 0.1)  # from the wall's midpoint
    assert plain > 5 * tol  # plain interpolation would miss the wall (0.65 mm)
    out = tmp_path / "wall"
    summary = plan_job(job_from_dict(data), out)
    assert summary.twin["waypoints"]["inserted_by_bisection"] > 0
    assert summary.twin["waypoints"]["segments_refined"] >= 2
    prog = _read(out / "program.csv")
    lengths = _cols(prog, "l_{}_m", 6)
    platform = np.column_stack([prog["platform_x_m"], prog["platform_y_m"],
                                prog["platform_z_m"]])
    pos, axis = _twin_nozzle(lengths, platform)
    printing = prog["printing"] == 1
    assert np.abs(pos[printing, 1] + 0.1).max() <= tol  # on the wall's line y = -0.1
    assert np.abs(pos[printing, 2] - 0.015).max() <= tol
    assert pos[:, 0].min() >= -0.2 - tol and pos[:, 0].max() <= 0.2 + tol
    assert np.arccos(np.clip(-axis[:, 2], -1, 1)).max() <= 1e-3


def test_unreachable_waypoint_is_refused_naming_it(tmp_path: Path) -> None:
    """A rated bend radius the S-bend of the cylinder needs more than: the twin refuses."""
    data = _job(twin={"min_bend_radius_m": 4.0})
    out = tmp_path / "never"
    with pytest.raises(TwinPathError, match=r"layer 0, waypoint 0: the twin's nozzle cannot "
                                            r"reach \[0\.2, 0\.0, 0\.015\]") as info:
        plan_job(job_from_dict(data), out)
    assert isinstance(info.value, UnreachableError)
    assert info.value.waypoint == 0 and info.value.layer == 0
    assert "bending limit" in info.value.reason or "error" in info.value.reason
    assert not out.exists()  # nothing written


def test_job_file_refuses_twin_options_where_they_do_not_apply() -> None:
    with pytest.raises(JobError, match=r"\[twin\] is only read with model = \"twin\", got "
                                       r"model = 'euler'"):
        job_from_dict(_job(model="euler", twin={"pretension_m": 1e-3}))
    with pytest.raises(JobError, match=r"axis_w = \"free\" is not planned with model"):
        job_from_dict(_job(path={**CYLINDER["path"], "axis_w": "free"}))
    with pytest.raises(JobError, match=r"\[twin\]: pretension_m .*-0\.001"):
        job_from_dict(_job(twin={"pretension_m": -1e-3}))
    with pytest.raises(JobError, match=r"\[twin\]: unknown key 'tension'"):
        job_from_dict(_job(twin={"tension": 1.0}))
    with pytest.raises(JobError, match=r"intent_model must be one of .*got 'twin'"):
        job_from_dict(_job(twin={"intent_model": "twin"}))
    job = job_from_dict(_job(twin={"pretension_m": 2e-3, "max_axis_deviation_deg": 0.1}))
    assert job.twin is not None and job.twin.pretension_m == 2e-3
    assert job.twin.max_axis_deviation_rad == pytest.approx(math.radians(0.1))


def test_twin_plan_in_memory_matches_the_streamed_one(cylinder: tuple) -> None:
    summary, data = cylinder
    p = plan(job_from_dict(_job()))
    prog = data["program"]
    assert p.program.t_s.size == prog["t_s"].size
    assert np.abs(p.program.tendon_lengths_m - _cols(prog, "l_{}_m", 6)).max() < 5e-9
    assert p.summary.twin["predicted_nozzle_error"] == summary.twin["predicted_nozzle_error"]


@pytest.mark.slow
def test_fig8_sweep_prints_a_triangle_open_loop_and_the_meant_circle_planned() -> None:
    """The paper's sweep (theta = pi/2 on the distal section, 1 mm pretension) on the twin:
    Euler lengths give a rounded triangle (three radius maxima 120 degrees apart), CC
    lengths a circle 0.452-0.461 m; planned with the twin, the meant circle."""
    from hoseprint import model
    from hoseprint.studies.compensation import radius_maxima, shape_sweep_on_twin

    sweep = shape_sweep_on_twin(pretension_m=1e-3)
    euler = sweep.open_loop["euler"]
    r = np.hypot(euler[:, 0], euler[:, 1])
    assert 0.610 < r.min() < 0.620 and 0.670 < r.max() < 0.680
    peaks, radii = radius_maxima(euler[:, :2])
    assert peaks.size == 3 and np.allclose(radii, r.max(), atol=1e-4)
    gaps = np.diff(np.sort(np.degrees(peaks)))
    assert np.allclose(gaps, 120.0, atol=0.5)
    cc = sweep.open_loop["constant"]
    r_cc = np.hypot(cc[:, 0], cc[:, 1])
    assert 0.450 < r_cc.min() < 0.454 and 0.459 < r_cc.max() < 0.463
    # the meant circle: the Euler model's own tip path, from its closed form in the plane
    # of the bend (independent of the sweep's code path: one shape)
    tip = model("euler", Robot.prototype()).tip_pose(np.array([[0.0, 0.0], [np.pi / 2, 0.0]]))
    meant_r = float(np.hypot(*tip[:2, 3]))
    assert np.allclose(np.hypot(sweep.meant[:, 0], sweep.meant[:, 1]), meant_r, atol=1e-9)
    # planned with the twin: a fresh twin at the program's lengths is on the meant circle
    twin = Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81))
    rows = sweep.planned_lengths_m[::7]
    pos = twin.solve(lengths_m=rows).position_b
    r_planned = np.hypot(pos[:, 0], pos[:, 1])
    assert np.abs(r_planned - meant_r).max() <= 1e-4  # [ik] max_deviation_m
    assert r_planned.max() - r_planned.min() <= 2e-4  # against 60 mm open loop
    azimuth = np.sort(np.degrees(np.mod(np.arctan2(-pos[:, 1], pos[:, 0]), 2 * np.pi)))
    assert azimuth[0] < 1.0 and azimuth[-1] > 359.0 and np.diff(azimuth).max() < 2.0


def test_the_papers_sweep_plans_at_its_own_speed_with_every_tendon_snug() -> None:
    """examples/triangle_twin.toml, one layer: with the snug law (the default [twin]
    min_tension_n) the plan has no crease slow-downs: it takes the meant circle's length at
    0.05 m/s plus one start/stop ramp, its tendons within the drive limits, every tendon of a
    fresh twin at its lengths at the minimum tension or above. The CC law alone
    (min_tension_n = 0) jumps at the creases and is slowed there."""
    import tomllib

    from hoseprint import model

    table = tomllib.loads((Path(__file__).parents[1] / "examples" / "triangle_twin.toml")
                          .read_text(encoding="utf-8"))
    table["layers"]["count"] = 1
    table["robot"] = "prototype"  # the law's plan: the motors (robot_5nm.toml's) play no part
    # the law alone: an empty hose (the fresh twin below is empty) and no input shaping (its
    # ramps would lengthen the trapezoid the expected duration is computed from)
    table["twin"]["fill_density_kg_m3"] = 0.0
    table["dynamics"] = {"shaper": "none", "following": "none"}
    p = plan(job_from_dict(table))
    s = p.summary
    assert s.twin["min_tension_n"] == 100.0 and not s.slowdowns
    tip = model("euler", Robot.prototype()).tip_pose(np.array([[0.0, 0.0], [np.pi / 2, 0.0]]))
    circle = 2 * np.pi * float(np.hypot(*tip[:2, 3]))  # the meant circle (Euler's), m
    speed, accel = 0.05, 0.25  # [process] speed_mps, the default accel_mps2
    expected = circle / speed + speed / accel  # cruise plus one trapezoid's ramps, s
    assert expected <= s.duration_s <= expected + 1.0 / 50  # on the 50 Hz grid
    lengths = p.program.tendon_lengths_m
    dt = 1.0 / 50
    drive = Robot.prototype().drive
    assert (np.abs(np.diff(lengths, axis=0)) / dt).max() <= drive.max_tendon_speed_mps
    assert (np.abs(np.diff(lengths, 2, axis=0)) / dt**2).max() <= drive.max_accel_mps2
    fresh = Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81)).solve(lengths_m=lengths)
    assert fresh.tensions_n.min() >= 100.0 - 0.1
    r = np.hypot(fresh.position_b[:, 0], fresh.position_b[:, 1])
    assert np.abs(r - circle / (2 * np.pi)).max() <= 1e-4  # [ik] max_deviation_m
    table["twin"]["min_tension_n"] = 0.0
    creased = plan(job_from_dict(table)).summary
    assert creased.slowdowns and creased.duration_s > 3 * expected
    assert {sd["limit"] for sd in creased.slowdowns} == {"tendon acceleration"}


@pytest.mark.parametrize("name", ["cylinder_twin.toml", "triangle_twin.toml", "square_twin.toml"])
def test_twin_examples_load(name: str) -> None:
    from hoseprint.plan.pipeline.job import load_job

    job = load_job(Path(__file__).parents[1] / "examples" / name)
    assert job.model == "twin" and job.twin is not None


# -- the two public additions to TwinIK.solve the planner uses --------------------------------
def test_twin_ik_free_position_direction_leaves_that_component_to_the_platform() -> None:
    twin = Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81))
    ik = TwinIK(twin, pretension_m=3e-3, tol_rad=1e-5)
    res = ik.solve([0.0, 0.0, 1.0], [0.2, 0.05, 9.0], free_b=[[0.0, 0.0, 2.0]])
    fresh = Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81)).solve(
        lengths_m=res.tendon_lengths_m)
    assert np.abs(fresh.position_b[:2] - [0.2, 0.05]).max() <= 1e-5  # x, y met
    # z is the hose's own: the IK's equilibrium is the fresh one, nearly the straight hose
    # hanging along the asked vertical axis (its length), nowhere near the 9 m asked
    np.testing.assert_allclose(res.position_b, fresh.position_b, atol=1e-6)
    length = sum(s.length_m for s in Robot.prototype().sections)
    assert abs(fresh.position_b[2] - length) <= 0.05 * length
    assert float(res.position_error_m) <= 1e-5  # the error counts the constrained part only
    assert np.degrees(np.arccos(min(fresh.axis_b[2], 1.0))) <= 1e-3
    with pytest.raises(ValueError, match=r"free_b must be \(m, 3\) directions in B with "
                                         r"m <= 2, got shape \(3, 3\)"):
        ik.solve([0.0, 0.0, 1.0], [0.2, 0.0, 1.38], free_b=np.eye(3))
    with pytest.raises(ValueError, match=r"free_b needs a position_b target"):
        ik.solve([0.0, 0.0, 1.0], free_b=[[0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match=r"free_b must be linearly independent"):
        ik.solve([0.0, 0.0, 1.0], [0.2, 0.0, 1.38], free_b=[[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])


def test_twin_ik_start_command_crosses_a_crease() -> None:
    """At the sweep's phi = 60 degrees the taut distal tendons switch: the warm-started
    solve from 60 degrees misses 60.5, a start turned 10 degrees about the axis meets it."""
    from hoseprint import model

    twin = Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81))
    ik = TwinIK(twin, pretension_m=3e-3, tol_rad=1e-5)
    euler = model("euler", Robot.prototype())

    def pose(deg: float) -> np.ndarray:
        return euler.tip_pose(np.array([[0.0, 0.0], [np.pi / 2, np.radians(deg)]]))

    free = [[0.0, 0.0, 1.0]]
    at60 = ik.solve(pose(60)[:3, 2], pose(60)[:3, 3], free_b=free)
    t = pose(60.5)
    warm = ik.solve(t[:3, 2], t[:3, 3], free_b=free, warm_start=at60, raise_on_unreachable=False)
    a = np.radians(10.0)
    turn = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
    turned = ik.solve(t[:3, 2], t[:3, 3], free_b=free, start_bending_rad=at60.bending_rad @ turn)
    assert not bool(warm.reachable) and bool(turned.reachable)
    fresh = Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81)).solve(
        lengths_m=turned.tendon_lengths_m)
    assert np.arccos(np.clip(fresh.axis_b @ t[:3, 2], -1, 1)) <= 1e-5 + 1e-9
    with pytest.raises(ValueError, match=r"start_bending_rad must be \(2, 2\) bending vectors "
                                         r"in rad, got shape \(4,\)"):
        ik.solve(t[:3, 2], start_bending_rad=np.zeros(4))


# -- what the twin predicts of a kinematic plan (summary twin_predicted) -----------------------
@pytest.mark.parametrize("name", ["constant", "euler"])
def test_predict_twin_reports_the_twins_nozzle_against_a_kinematic_plan(
        tmp_path: Path, name: str) -> None:
    out = tmp_path / name
    summary = plan_job(job_from_dict(_job(model=name)), out, predict="twin")
    pred = summary.twin_predicted
    assert pred is not None and summary.twin is None
    prog = _read(out / "program.csv")
    lengths = _cols(prog, "l_{}_m", 6)
    platform = np.column_stack([prog["platform_x_m"], prog["platform_y_m"],
                                prog["platform_z_m"]])
    nozzle = np.column_stack([prog["nozzle_x_m"], prog["nozzle_y_m"], prog["nozzle_z_m"]])
    pos, _ = _twin_nozzle(lengths, platform)  # a fresh twin at the program's own lengths
    err = np.linalg.norm(pos - nozzle, axis=1)
    assert pred["setpoints"] == lengths.shape[0]
    assert pred["max_position_m"] == pytest.approx(err.max(), abs=1e-8)
    assert pred["rms_position_m"] == pytest.approx(np.sqrt(np.mean(err**2)), abs=1e-8)
    assert pred["max_position_m"] > 0.02  # centimetres: the kinematic lengths miss (twin_ik.md)
    # the path itself did not change: the kinematic nozzle is on the circle
    assert np.abs(np.hypot(nozzle[:, 0], nozzle[:, 1]) - 0.2).max() < 1e-4


def test_predict_refuses_an_unknown_predictor(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"predict must be one of 'twin' or None, got 'fem'"):
        plan_job(job_from_dict(_job(model="euler")), tmp_path / "x", predict="fem")
    assert not (tmp_path / "x").exists()


def test_twin_plan_in_windows_of_one_layer_is_the_whole_plan(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Three layers planned a layer per window (the warm start carried across the stops)
    against one window: the same rows, to rounding."""
    from hoseprint.plan.pipeline import waypoints

    data = _job(layers={"count": 3, "height_m": 0.015})
    monkeypatch.setattr(waypoints, "WINDOW_WAYPOINTS", 10**9)
    whole = plan(job_from_dict(data))
    monkeypatch.setattr(waypoints, "WINDOW_WAYPOINTS", 1)
    windowed = plan(job_from_dict(data))
    assert len(whole.timings) == 1 and len(windowed.timings) == 3
    assert windowed.program.t_s.size == whole.program.t_s.size
    assert np.array_equal(windowed.program.printing, whole.program.printing)
    assert np.abs(windowed.program.tendon_lengths_m - whole.program.tendon_lengths_m).max() < 1e-12
    assert np.abs(windowed.program.nozzle_w - whole.program.nozzle_w).max() < 1e-9
    err_w = windowed.summary.twin["predicted_nozzle_error"]
    err = whole.summary.twin["predicted_nozzle_error"]
    assert err_w["max_position_m"] == pytest.approx(err["max_position_m"], abs=1e-9)
    assert windowed.summary.twin["waypoints"]["solved"] == whole.summary.twin["waypoints"]["solved"]


# -- the CLI: the bar, --predict, the one-line refusal -------------------------------------------
def _write_job(path: Path, data: dict) -> Path:
    import tomli_w

    path.write_bytes(tomli_w.dumps(data).encode())
    return path


def test_cli_plan_twin_draws_the_bar_and_prints_the_predicted_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from hoseprint.cli import main

    job = _write_job(tmp_path / "euler.toml", _job(model="euler"))
    assert main(["plan", str(job), "-o", str(tmp_path / "out"), "--no-preview",
                 "--progress", "on", "--predict", "twin"]) == 0
    cap = capsys.readouterr()
    assert "planning [" in cap.err and "100%" in cap.err and "set-points" in cap.err
    assert "twin-predicted nozzle vs the euler model's: position max" in cap.out
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["twin_predicted"]["max_position_m"] > 0.02 and summary["twin"] is None
    bad = _write_job(tmp_path / "bad.toml", _job(twin={"min_bend_radius_m": 4.0}))
    assert main(["plan", str(bad), "-o", str(tmp_path / "bad"), "--progress", "off"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "layer 0, waypoint 0: the twin's nozzle cannot reach" in err[0]
    assert not (tmp_path / "bad").exists()
