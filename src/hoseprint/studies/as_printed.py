"""Print what you mean, checked: plan a job with a model, run it on the sim drive whose plant is
the twin (or the swaying hose), and measure how far the as-printed bead lies from the planned
path.

:func:`print_on_sim` does one job (plan → ``hoseprint run --port sim --plant twin`` →
report), the hose full of mortar as it prints; :func:`print_with_each_model` does it for each
model on one plant, with the calibrated kinematic model fitted to measurements of that plant;
:func:`identify_and_print` prints on a plant that differs from the planning robot before and
after identifying the twin from ``drive measure`` data; :func:`print_in_motion` prints twin
plans shaped and not on the dynamic, filled plant and measures the error at the corners. The
numbers and what they show: ``docs/compensation.md`` and ``docs/dynamics.md``.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hoseprint._types import F64
from hoseprint.calibrate.fit import calibrate_file
from hoseprint.calibrate.twin_fit import TwinFitResult, calibrate_twin_file
from hoseprint.drive.client.board import open_link
from hoseprint.drive.measure import measure_file
from hoseprint.drive.sim.hose import PlantSpec
from hoseprint.plan import job_from_dict, plan_job
from hoseprint.report import write_job_report
from hoseprint.report.path_error import LayerPolylines, path_error
from hoseprint.robot import Robot
from hoseprint.runner import RunOptions, run_program
from hoseprint.runner.journal import read_journal

__all__ = ["CORNER_RADIUS_M", "HEADER", "MODELS", "MOTION_HEADER", "MotionRun", "PrintRun",
           "corner_errors", "identify_and_print", "measure_and_fit", "mismatched_plant",
           "print_in_motion", "print_on_sim", "print_with_each_model", "runs_to_json"]

#: The models compared, in the order of docs/compensation.md's table.
MODELS = ("constant", "euler", "calibrated", "twin")

Say = Callable[[str], None]

#: Per tendon, how far the mismatched plant's zero lies from the robot file's, m (a zeroing
#: and pretension error of 0.4–1.2 mm).
PLANT_ZERO_ERROR_M = (0.8e-3, -0.5e-3, 1.2e-3, -1.0e-3, 0.4e-3, 0.9e-3)


def mismatched_plant(robot: Robot | None = None) -> Robot:
    """A plant that differs from ``robot`` (the prototype) as a real hose would from its file:
    EI +40 % / −30 % (sections 1 / 2), GJ −30 % / +30 %, tip mass +30 %, and the zeros of
    :data:`PLANT_ZERO_ERROR_M`."""
    r = Robot.prototype() if robot is None else robot
    s = r.sections
    d = r.drive
    mpc = d.metres_per_count
    zero = np.asarray(d.zero_counts_for(r.n_tendons)) + np.round(
        np.asarray(PLANT_ZERO_ERROR_M[: r.n_tendons]) / mpc).astype(np.int64)
    return replace(
        r, name=f"{r.name}, mismatched plant", tip_mass_kg=1.3 * r.tip_mass_kg,
        sections=(replace(s[0], bending_stiffness_Nm2=1.4 * s[0].bending_stiffness_Nm2,
                          torsional_stiffness_Nm2=0.7 * s[0].torsional_stiffness_Nm2),
                  replace(s[1], bending_stiffness_Nm2=0.7 * s[1].bending_stiffness_Nm2,
                          torsional_stiffness_Nm2=1.3 * s[1].torsional_stiffness_Nm2),
                  *s[2:]),
        drive=replace(d, zero_counts=tuple(int(z) for z in zero)))


@dataclass(frozen=True)
class PrintRun:
    """One job planned with one model and run on the sim drive with the twin as plant.

    Attributes
    ----------
    label
        What was printed (the model, and the plant when it differs).
    model
        The planning model.
    plan_dir
        The folder with ``program.csv``, ``summary.json``, ``journal.sqlite``, ``report.json``.
    setpoints
        Set-points run.
    path_error_rms_m, path_error_max_m
        The as-printed nozzle's distance from the planned path (``report.json``), m.
    predicted_rms_m, predicted_max_m
        What the planning robot's twin predicted for the program's lengths (``summary.json``
        ``twin`` / ``twin_predicted``), m; None when it was not asked for.
    max_tension_n
        The largest tendon tension the planning twin predicted, N (None as above).
    run_s
        Host seconds of the run.
    """

    label: str
    model: str
    plan_dir: str
    setpoints: int
    path_error_rms_m: float
    path_error_max_m: float
    predicted_rms_m: float | None
    predicted_max_m: float | None
    max_tension_n: float | None
    run_s: float

    def row(self) -> str:
        """One line of the comparison table (mm)."""
        pred = ("" if self.predicted_rms_m is None else
                f"{self.predicted_rms_m * 1e3:9.2f} {self.predicted_max_m * 1e3:9.2f}")
        return (f"{self.label:<34} {self.path_error_rms_m * 1e3:9.2f} "
                f"{self.path_error_max_m * 1e3:9.2f}   {pred}")


#: The two header lines of the comparison table (:meth:`PrintRun.row` gives its rows).
HEADER = (f"{'planned with':<34} {'printed':>9} {'(mm)':>9}   {'twin pred':>9} {'(mm)':>9}\n"
          f"{'':<34} {'RMS':>9} {'max':>9}   {'RMS':>9} {'max':>9}")


def print_on_sim(table: dict[str, Any], out_dir: str | Path, *, model: str,
                 robot: str | Path = "prototype", plant_robot: Robot | None = None,
                 label: str | None = None, speedup: float | str = "max",
                 say: Say | None = None, plant: str = "twin",
                 shaper: str | None = None, following: str | None = None) -> PrintRun:
    """Plan ``table`` (a job table, as in a job file) with ``model`` for ``robot``, run it on the
    sim drive with the twin as plant (``plant_robot``'s twin when given; ``plant="dynamic"``:
    the swaying hose), its line full of the job's mortar from the start (a primed line: the
    run does not prime), and report. ``shaper``, ``following``: the job's ``[dynamics]
    shaper`` and ``following`` (None: the table's, else the default).

    Returns
    -------
    PrintRun
        The as-printed path error and the planning twin's prediction.
    """
    out = Path(out_dir)
    t = copy.deepcopy(table)
    t["model"] = model
    t["robot"] = str(robot)
    if model != "twin":
        t.pop("twin", None)  # [twin] is the twin planner's table only
    if shaper is not None:
        t["dynamics"] = {**t.get("dynamics", {}), "shaper": shaper}
    if following is not None:
        t["dynamics"] = {**t.get("dynamics", {}), "following": following}
    job = job_from_dict(t, source=f"{label or model} job")
    summary = plan_job(job, out, predict=None if model == "twin" else "twin")
    rob = job.robot
    rho = summary.fill["density_kg_m3"] if summary.fill else 0.0
    spec = PlantSpec(plant, plant_robot, hose_full=rho > 0,
                     **({"mortar_density_kg_m3": rho} if rho > 0 else {}))
    link = open_link("sim", rob, speedup=speedup, plant=spec)
    t0 = time.perf_counter()
    try:
        run_program(out / "program.csv", rob, link, out / "journal.sqlite",
                options=RunOptions(printed=True, prime=False, plant_robot=plant_robot))
    finally:
        link.close()
    run_s = time.perf_counter() - t0
    write_job_report(out, out / "journal.sqlite", robot=rob)
    rep = json.loads((out / "report.json").read_text(encoding="utf-8"))
    d = summary.to_dict()
    pred = (d.get("twin") or {}).get("predicted_nozzle_error") or d.get("twin_predicted")
    tens = ((d.get("twin") or {}).get("tensions") or (d.get("twin_predicted") or {})
            .get("tensions"))
    run = PrintRun(
        label=label or model, model=model, plan_dir=str(out), setpoints=summary.n_setpoints,
        path_error_rms_m=float(rep["path_error_rms_m"]),
        path_error_max_m=float(rep["path_error_max_m"]),
        predicted_rms_m=None if pred is None else float(pred["rms_position_m"]),
        predicted_max_m=None if pred is None else float(pred["max_position_m"]),
        max_tension_n=None if tens is None else float(max(tens["max_tension_N"])),
        run_s=run_s)
    if say is not None:
        say(run.row())
    return run


def measure_and_fit(out_dir: str | Path, robot: Robot, robot_path: str | Path | None, *,
                    plant_robot: Robot | None, n_poses: int = 60, noise_m: float = 1e-3,
                    noise_rad: float = 0.5 * 3.141592653589793 / 180.0, seed: int = 0,
                    kinematic: bool = True, excitation: str = "loaded"
                    ) -> tuple[Path, Path | None, TwinFitResult]:
    """``drive measure`` on the sim (plant ``plant_robot``, the ``excitation`` set), then
    ``calibrate --model twin`` (and ``--model calibrated``): the identified twin's and the
    calibrated model's robot files.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meas = out / "meas.csv"
    measure_file(meas, robot, plant_robot=plant_robot, n_poses=n_poses, noise_m=noise_m,
                 noise_rad=noise_rad, seed=seed, excitation=excitation)
    fit = calibrate_twin_file(meas, out / "robot_twin.toml", robot_path=robot_path)
    kin = None
    if kinematic:
        calibrate_file(meas, out / "robot_calibrated.toml", robot_path=robot_path)
        kin = out / "robot_calibrated.toml"
    return out / "robot_twin.toml", kin, fit


def print_with_each_model(table: dict[str, Any], out_dir: str | Path, *,
                   models: Sequence[str] = MODELS, n_poses: int = 60,
                   speedup: float | str = "max", say: Say | None = None) -> list[PrintRun]:
    """The job planned with each model for the prototype and printed on the prototype's own
    twin (a matched plant). The calibrated model is first fitted to ``drive measure`` data of
    that plant (``n_poses``, 1 mm + 0.5° noise) from the uniform excitation set (bends up to
    15°, the cylinder's workspace: a kinematic model is fitted where it is used; the loaded
    set is for the twin's identification, docs/calibration.md)."""
    out = Path(out_dir)
    proto = Robot.prototype()
    runs = []
    calibrated = None
    if "calibrated" in models:
        _, calibrated, _ = measure_and_fit(out / "measure", proto, None, plant_robot=None,
                                           n_poses=n_poses, excitation="uniform")
    for m in models:
        robot: str | Path = calibrated if m == "calibrated" and calibrated else "prototype"
        runs.append(print_on_sim(table, out / m, model=m, robot=robot, speedup=speedup,
                                 say=say))
    return runs


def identify_and_print(table: dict[str, Any], out_dir: str | Path, plant_robot: Robot, *,
                       n_poses: int = 60, speedup: float | str = "max",
                       say: Say | None = None) -> tuple[PrintRun, PrintRun, TwinFitResult]:
    """On a plant that differs from the prototype: the twin-planned print before (planned with
    the prototype) and after identifying the twin from ``drive measure`` data of the plant."""
    out = Path(out_dir)
    before = print_on_sim(table, out / "before", model="twin", plant_robot=plant_robot,
                          label="twin, prototype (mismatched plant)", speedup=speedup, say=say)
    ident, _, fit = measure_and_fit(out / "measure", Robot.prototype(), None,
                                    plant_robot=plant_robot, n_poses=n_poses, kinematic=False)
    after = print_on_sim(table, out / "after", model="twin", robot=ident,
                         plant_robot=plant_robot, label="twin, identified (mismatched plant)",
                         speedup=speedup, say=say)
    return before, after, fit


def runs_to_json(runs: Sequence[PrintRun]) -> list[dict[str, Any]]:
    """The runs as JSON-ready dicts."""
    return [asdict(r) for r in runs]


# -- as printed, in motion (docs/dynamics.md) --------------------------------------------------
#: The error at a corner is the largest over the printed points whose planned point lies
#: within this of it (top view), m: a bead width.
CORNER_RADIUS_M = 0.05


def corner_errors(journal: str | Path, corners_xy: F64, radius_m: float = CORNER_RADIUS_M
                  ) -> F64:
    """The largest as-printed path error near each corner, m, over the layers.

    The path error of a printed point is its distance to the planned path of its layer (the
    journal's planned nozzle through its printing rows: ``report.path_error``); a point is
    near a corner when its planned point lies within ``radius_m`` of it in the top view.

    Parameters
    ----------
    journal
        The run's journal.
    corners_xy
        ``(C, 2)`` corners in W, m.
    radius_m
        How near, m.

    Returns
    -------
    F64
        ``(C,)`` m (NaN where no point is near).
    """
    rows = read_journal(journal).rows
    planned = LayerPolylines()
    planned.add(rows.nozzle_w, rows.layer, rows.printing)
    planned.finish()
    err = path_error(planned, rows.row, rows.layer, rows.printing, rows.printed_w)
    where = {int(i): k for k, i in enumerate(rows.row)}
    xy = rows.nozzle_w[[where[int(i)] for i in err.row], :2]
    out = np.full(len(corners_xy), np.nan)
    for c, corner in enumerate(np.asarray(corners_xy, dtype=np.float64)):
        near = np.linalg.norm(xy - corner, axis=1) <= radius_m
        if near.any():
            out[c] = float(err.distance_m[near].max())
    return out


@dataclass(frozen=True)
class MotionRun:
    """A twin plan, shaped or not, printed on the dynamic, filled plant.

    Attributes
    ----------
    job, shaper, plant
        What was printed, its ``[dynamics] shaper`` and the sim's plant.
    following
        Its ``[dynamics] following`` (``"compensated"``: the set-points carry the drive's
        predicted following error).
    run
        The print (:class:`PrintRun`: the path error over every printed point).
    corner_errors_m
        The largest path error near each corner (:func:`corner_errors`), m.
    duration_s
        The program's duration, s.
    first_mode_hz
        The band of the first bending pair over the plan's stretches (``summary.json``), Hz.
    predicted_at_stops_m, predicted_max_m
        The planner's predicted sway at the stops and anywhere (``summary.json``), m.
    """

    job: str
    shaper: str
    plant: str
    following: str
    run: PrintRun
    corner_errors_m: tuple[float, ...]
    duration_s: float
    first_mode_hz: tuple[float, float]
    predicted_at_stops_m: float
    predicted_max_m: float

    @property
    def corner_error_max_m(self) -> float:
        """The largest error at any corner, m."""
        return float(np.nanmax(self.corner_errors_m))

    def row(self) -> str:
        """One line of the table (mm)."""
        r = self.run
        return (f"{self.job:<10} {self.shaper:<6} {self.following[:4]:<5} {self.plant:<8} "
                f"{self.duration_s:8.1f} "
                f"{r.path_error_rms_m * 1e3:8.2f} {r.path_error_max_m * 1e3:8.2f} "
                f"{self.corner_error_max_m * 1e3:8.2f} {self.predicted_at_stops_m * 1e3:9.3f} "
                f"{self.predicted_max_m * 1e3:9.3f}")


#: The two header lines of the in-motion table (:meth:`MotionRun.row`).
MOTION_HEADER = (f"{'job':<10} {'shaper':<6} {'foll.':<5} {'plant':<8} {'time':>8} "
                 f"{'printed':>8} {'(mm)':>8} {'corners':>8} {'predicted':>9} {'sway (mm)':>9}\n"
                 f"{'':<10} {'':<6} {'':<5} {'':<8} {'(s)':>8} {'RMS':>8} {'max':>8} "
                 f"{'max':>8} {'at stops':>9} {'max':>9}")


def print_in_motion(jobs: dict[str, tuple[dict[str, Any], F64]], out_dir: str | Path, *,
                    shapers: Sequence[str] = ("none", "ei"), plant: str = "dynamic",
                    robot: str | Path = "prototype", speedup: float | str = "max",
                    say: Say | None = None, following: str | None = None) -> list[MotionRun]:
    """Each job planned with the twin for the full hose, shaped with each of ``shapers``,
    printed on the sim's ``plant`` (the swaying hose, its line full), and measured at its
    corners.

    Parameters
    ----------
    jobs
        Name → (job table, ``(C, 2)`` corners in W, m).
    out_dir
        A folder per job and shaper.
    shapers
        ``[dynamics] shaper`` values.
    plant
        The sim's plant (``"dynamic"``; ``"twin"``: the static one, for comparison).
    robot
        The robot planned for and simulated (``"prototype"`` or a robot file).
    following
        ``[dynamics] following`` (None: the job's, else the default, ``"compensated"`` for
        these twin plans); the folders are named with it when given.
    """
    out = Path(out_dir)
    runs = []
    for name, (table, corners) in jobs.items():
        for shaper in shapers:
            tag = f"{name}_{shaper}" + ("" if following is None else f"_{following}")
            run = print_on_sim(table, out / tag, model="twin", plant=plant,
                               robot=robot, shaper=shaper, label=f"{name}, {shaper}",
                               speedup=speedup, following=following)
            summary = json.loads((Path(run.plan_dir) / "summary.json").read_text(
                encoding="utf-8"))
            dyn = summary["dynamics"]
            pred = dyn["predicted_sway"]
            errs = corner_errors(Path(run.plan_dir) / "journal.sqlite", corners)
            m = MotionRun(name, shaper, plant, dyn["following"]["following"], run,
                          tuple(float(e) for e in errs),
                          float(summary["duration_s"]), tuple(dyn["first_mode_hz"]),
                          float(pred["at_stops_max_m"]), float(pred["max_m"]))
            runs.append(m)
            if say is not None:
                say(m.row())
    return runs
