"""The ``hoseprint`` command line: thin, it parses arguments and calls the library.

Each subcommand is one ``_add_<name>(subparsers)`` function that declares its arguments and
sets ``func`` to a handler ``_<name>(args) -> int``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numba.core import event as numba_event

from hoseprint import __version__
from hoseprint._numba_cache import announce_compilation
from hoseprint.models import known_models, model
from hoseprint.robot import Robot


class CliError(Exception):
    """An error the user can fix; printed without a traceback, exit status 2."""


# -- shared argument handling -------------------------------------------------------------
def _ex(*commands: str) -> dict[str, Any]:
    """``add_parser`` keywords for an epilog of example command lines, kept as written."""
    head = "examples:" if len(commands) > 1 else "example:"
    return {"formatter_class": argparse.RawDescriptionHelpFormatter,
            "epilog": "\n".join([head, *(f"  {c}" for c in commands)])}


def _robot(args: argparse.Namespace) -> Robot:
    return Robot.prototype() if args.robot is None else Robot.from_file(args.robot)


def _add_robot(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", metavar="FILE", help="robot TOML file (default: the prototype)")


def _add_shape_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "shape", nargs="+", type=float, metavar="THETA_PHI",
        help="THETA_1 PHI_1 THETA_2 PHI_2 ... one (theta, phi) pair per section",
    )
    p.add_argument("--deg", action="store_true", help="angles are in degrees")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    _add_robot(p)


def _shape(args: argparse.Namespace, robot: Robot) -> np.ndarray:
    values = np.asarray(args.shape, dtype=float)
    if values.size != 2 * robot.n_sections:
        raise CliError(
            f"expected {2 * robot.n_sections} angles (THETA PHI for each of the "
            f"{robot.n_sections} sections), got {values.size}"
        )
    if args.deg:
        values = np.deg2rad(values)
    return values.reshape(robot.n_sections, 2)


def _model_arg(p: argparse.ArgumentParser, default: str = "euler") -> None:
    p.add_argument(
        "--model", default=default,
        help=f"kinematic model: {', '.join(known_models())} (default: {default})",
    )


def _pose_dict(pose: np.ndarray) -> dict[str, Any]:
    return {
        "position_m": pose[:3, 3].tolist(),
        "nozzle_axis": pose[:3, 2].tolist(),
        "rotation": pose[:3, :3].tolist(),
    }


def _print(args: argparse.Namespace, data: dict[str, Any], text: str) -> None:
    print(json.dumps(data, indent=2) if getattr(args, "json", False) else text)


def _fmt(values: np.ndarray, digits: int = 6) -> str:
    return "  ".join(f"{v:.{digits}f}" for v in np.ravel(values))


# -- ik / fk / shape --------------------------------------------------------------------
def _add_ik(sub: Any) -> None:
    p = sub.add_parser("ik", help="shape -> tendon lengths (the actuator-space IK)",
                       **_ex("hoseprint ik 0.3 0 0.2 1.0 --model euler --json"))
    _add_shape_args(p)
    _model_arg(p)
    p.set_defaults(func=_ik)


def _ik(args: argparse.Namespace) -> int:
    robot = _robot(args)
    m = model(args.model, robot)
    lengths = m.tendon_lengths(_shape(args, robot))
    data = {"model": m.name, "tendon_lengths_m": lengths.tolist()}
    text = "\n".join(f"l_{i + 1}_m  {v:.6f}" for i, v in enumerate(lengths))
    _print(args, data, text)
    return 0


def _add_fk(sub: Any) -> None:
    p = sub.add_parser("fk", help="shape -> nozzle pose in the base frame",
                       **_ex("hoseprint fk 0 0 1.5708 1.0472 --model constant"))
    _add_shape_args(p)
    _model_arg(p)
    p.set_defaults(func=_fk)


def _fk(args: argparse.Namespace) -> int:
    robot = _robot(args)
    m = model(args.model, robot)
    pose = m.tip_pose(_shape(args, robot))
    text = (
        f"nozzle position (m, base frame): {_fmt(pose[:3, 3])}\n"
        f"nozzle axis (base frame):        {_fmt(pose[:3, 2])}\n"
        f"base2tip:\n{np.array2string(pose, precision=6, suppress_small=True)}"
    )
    _print(args, {"model": m.name, **_pose_dict(pose)}, text)
    return 0


def _add_shape(sub: Any) -> None:
    p = sub.add_parser("shape", help="tendon lengths -> shape (what encoder readings mean)",
                       **_ex("hoseprint shape 0.667 0.7165 0.7165 1.361524 1.444887 1.393589 "
                             "--model euler"))
    p.add_argument("lengths", nargs="+", type=float, metavar="L_M", help="l_1 ... l_n in metres")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument(
        "--tol", type=float, default=1e-3, metavar="M",
        help="largest accepted residual in metres (default 0.001)",
    )
    _add_robot(p)
    _model_arg(p)
    p.set_defaults(func=_shape_cmd)


def _shape_cmd(args: argparse.Namespace) -> int:
    robot = _robot(args)
    m = model(args.model, robot)
    res = m.shape_from_tendon_lengths(np.asarray(args.lengths), tol_m=args.tol)
    rows = [
        f"section {k + 1}: theta {t:.6f} rad ({np.rad2deg(t):.3f} deg)  "
        f"phi {p:.6f} rad ({np.rad2deg(p):.3f} deg)"
        for k, (t, p) in enumerate(res.shape)
    ]
    rows.append(f"residual {float(res.residual_m):.3e} m")
    data = {
        "model": m.name,
        "shape_rad": res.shape.tolist(),
        "residual_m": float(res.residual_m),
        "tendon_residual_m": res.tendon_residual_m.tolist(),
    }
    _print(args, data, "\n".join(rows))
    return 0


# -- compare -----------------------------------------------------------------------------
def _add_compare(sub: Any) -> None:
    p = sub.add_parser("compare", help="constant curvature vs Euler curve for one shape",
                       **_ex("hoseprint compare 0 0 1.5708 1.0472 --json"))
    _add_shape_args(p)
    p.add_argument(
        "--png", metavar="FILE", default="compare.png",
        help="3D figure of both backbones (default: compare.png; '' for none)",
    )
    p.set_defaults(func=_compare)


def _compare(args: argparse.Namespace) -> int:
    from hoseprint.compare import compare_models

    robot = _robot(args)
    report = compare_models(robot, _shape(args, robot))
    if args.png:
        from hoseprint.view.plots import backbone_figure

        backbone_figure(report, Path(args.png))
    _print(args, report.to_dict(), report.to_text())
    return 0


# -- demo --------------------------------------------------------------------------------
def _add_demo(sub: Any) -> None:
    p = sub.add_parser("demo", help="the main job on the built-in prototype: writes out/demo/",
                       **_ex("hoseprint demo -o out/demo"))
    p.add_argument("-o", "--out", default="out/demo", metavar="DIR", help="output folder")
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from hoseprint.demo import run_demo

    with _StepBars() as bars:
        for line in run_demo(Path(args.out), progress=bars.update):
            bars.print(line)
    return 0


class _StepBars:
    """One rich progress bar per named step (``update(step, fraction)``), on stderr when it
    is a terminal; lines printed through :meth:`print` go above the bars."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self._console = Console(stderr=True)
        self._bars = Progress(TextColumn("{task.description}"), BarColumn(),
                              TextColumn("{task.percentage:>3.0f} %"), TimeElapsedColumn(),
                              console=self._console, disable=not self._console.is_terminal)
        self._tasks: dict[str, Any] = {}

    def __enter__(self) -> _StepBars:
        self._bars.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._bars.__exit__(None, None, None)

    def update(self, step: str, fraction: float) -> None:
        if step not in self._tasks:
            self._tasks[step] = self._bars.add_task(step, total=1.0)
        self._bars.update(self._tasks[step], completed=min(max(fraction, 0.0), 1.0))

    def print(self, line: str) -> None:
        if self._console.is_terminal:
            self._bars.console.print(line, markup=False, highlight=False, soft_wrap=True)
        else:
            print(line, flush=True)


# -- calibrate ---------------------------------------------------------------------------
def _add_calibrate(sub: Any) -> None:
    p = sub.add_parser(
        "calibrate", help="fit the calibrated model (n, g per section) to measured tip poses, "
        "or identify the twin's mechanics (--model twin)",
        epilog="example: hoseprint calibrate meas.csv --model twin -o identified.toml",
    )
    p.add_argument("measurements", metavar="MEASUREMENTS.csv", help="measurement CSV file")
    p.add_argument("-o", "--out", required=True, metavar="CALIBRATED.toml",
                   help="robot file to write, with the fitted values")
    p.add_argument("--fit-offset", action="store_true",
                   help="fit the effective tendon offset instead of the actuator gain")
    p.add_argument("--position-sigma-m", type=float, default=1e-3, metavar="M",
                   help="position noise per coordinate, m (residual weight; default 0.001)")
    p.add_argument("--axis-sigma-deg", type=float, default=0.5, metavar="DEG",
                   help="nozzle-axis noise per component, degrees (residual weight; default 0.5)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    # -- calibrate --model twin (docs/calibration.md, "Identifying the twin") --
    p.add_argument("--model", choices=("calibrated", "twin"), default="calibrated",
                   help="'calibrated' (the kinematic family, default) or 'twin' (identify the "
                        "mechanics: stiffnesses, tendon offsets, tip mass)")
    p.add_argument("--holdout-every", type=int, default=None, metavar="K",
                   help="twin only: hold out every K-th row and report its errors (default 5; "
                        "0: none)")
    _add_robot(p)
    p.set_defaults(func=_calibrate)


def _calibrate_twin(args: argparse.Namespace) -> int:
    from hoseprint.calibrate import calibrate_twin_file

    if args.fit_offset:
        raise CliError("--fit-offset is for --model calibrated; the twin fits tendon offsets "
                       "itself")
    result = calibrate_twin_file(
        args.measurements, args.out, robot_path=args.robot,
        holdout_every=5 if args.holdout_every is None else args.holdout_every,
        position_sigma_m=args.position_sigma_m, axis_sigma_rad=np.deg2rad(args.axis_sigma_deg),
    )
    tail = (f"wrote {args.out}" if result.converged else
            f"the identification did not converge: nothing written to {args.out}")
    _print(args, result.to_dict(), f"{result.to_text()}\n{tail}")
    return 0 if result.converged else 1


def _calibrate(args: argparse.Namespace) -> int:
    from hoseprint.calibrate import calibrate_file

    if args.model == "twin":
        return _calibrate_twin(args)
    if args.holdout_every is not None:
        raise CliError("--holdout-every is for --model twin")

    result = calibrate_file(
        args.measurements, args.out, robot_path=args.robot, fit_offset=args.fit_offset,
        position_sigma_m=args.position_sigma_m, axis_sigma_rad=np.deg2rad(args.axis_sigma_deg),
    )
    _print(args, result.to_dict(), f"{result.to_text()}\nwrote {args.out}")
    return 0 if result.converged else 1


# -- plan --------------------------------------------------------------------------------
def _add_plan(sub: Any) -> None:
    p = sub.add_parser(
        "plan", help="job TOML -> timed program (DIR/program.csv, summary.json, figures)",
        **_ex("hoseprint plan examples/cylinder.toml -o out/cylinder",
              "hoseprint plan examples/cylinder_twin.toml -o out/cylinder_twin --progress on",
              "hoseprint plan examples/cylinder.toml -o out/cyl --predict twin --json")
    )
    p.add_argument("job", metavar="JOB.toml", help="job file")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--no-preview", action="store_true", help="do not draw the preview figures")
    p.add_argument("--json", action="store_true", help="print summary.json instead of text")
    p.add_argument("--progress", choices=["auto", "on", "off"], default="auto",
                   help="progress bar on stderr (auto: when stderr is a terminal)")
    p.add_argument("--predict", choices=["twin"], default=None,
                   help="also report what the mechanics twin predicts the program prints "
                        "(summary.json twin_predicted)")
    p.set_defaults(func=_plan)


def _progress_bar(stream: Any) -> Any:
    """A ``progress(done, estimated)`` callback drawing one bar line on ``stream``."""
    def draw(done: int, estimated: int) -> None:
        frac = min(done / estimated, 1.0) if estimated > 0 else 1.0
        bar = "#" * int(30 * frac)
        stream.write(f"\rplanning [{bar:<30}] {100 * frac:3.0f}% {done} set-points")
        stream.flush()
    return draw


def _plan(args: argparse.Namespace) -> int:
    from hoseprint.plan.program import plan_job
    from hoseprint.view.preview import preview_figures

    show = args.progress == "on" or (args.progress == "auto" and sys.stderr.isatty())
    try:
        summary = plan_job(args.job, Path(args.out),
                           preview=None if args.no_preview else preview_figures,
                           progress=_progress_bar(sys.stderr) if show else None,
                           predict=args.predict)
    finally:
        if show:
            sys.stderr.write("\n")
    _print(args, summary.to_dict(), summary.to_text())
    return 0


# -- experiment --------------------------------------------------------------------------
def _add_experiment(sub: Any) -> None:
    p = sub.add_parser(
        "experiment", help="the paper's experiments (Figs. 6, 7) in the mechanics twin",
        **_ex("hoseprint experiment paper -o out/experiment --quick")
    )
    p.add_argument("name", choices=["paper"], help="which experiment (paper: Figs. 6 and 7)")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--pretension-n", type=float, default=100.0, metavar="N",
                   help="tendon tension in the straight hose, N (default 100)")
    p.add_argument("--fill-density-kg-m3", "--fill-density", dest="fill_density_kg_m3",
                   type=float, default=0.0, metavar="KG_M3",
                   help="mortar in the bore, kg/m³ (default 0: empty hose, as validated)")
    p.add_argument("--quick", action="store_true", help="fewer sweep values")
    p.add_argument("--no-figures", action="store_true", help="do not draw the PNG figures")
    p.add_argument("--json", action="store_true", help="print experiment.json instead of text")
    _add_robot(p)
    p.set_defaults(func=_experiment)


def _experiment(args: argparse.Namespace) -> int:
    from hoseprint.experiment import run_paper_experiment
    from hoseprint.view.experiment_report import write_report

    report = run_paper_experiment(
        _robot(args), pretension_n=args.pretension_n,
        fill_density_kg_m3=args.fill_density_kg_m3, quick=args.quick,
    )
    write_report(report, Path(args.out), figures=not args.no_figures)
    _print(args, report.to_dict(), f"{report.to_text()}\nwrote {args.out}")
    return 0


# -- drive -------------------------------------------------------------------------------
def _add_drive(sub: Any) -> None:
    p = sub.add_parser("drive", help="talk to the board: status, zero, move, jog, clear, home",
                       **_ex("hoseprint drive status --port sim --json",
                             "hoseprint drive move 0.3 0 0.2 1.0 --port /dev/ttyACM0"))
    dsub = p.add_subparsers(dest="drive_command", required=True, metavar="ACTION")

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--port", default="sim",
                       help="'sim' (an in-process board running the firmware's C core, the "
                            "default), 'simavr' (the firmware itself in simavr) or a serial "
                            "device path")
        q.add_argument("--speedup", default="1",
                       help="sim only: simulated seconds per second, or 'max' (default 1)")
        q.add_argument("--plant", choices=("ideal", "twin"), default="ideal",
                       help="sim only: 'ideal' (unloaded motors, the default) or 'twin' "
                            "(tendon tensions from the mechanics twin load the motors)")
        q.add_argument("--configure", action="store_true",
                       help="configure a board that holds another robot's configuration")
        q.add_argument("--json", action="store_true", help="machine-readable output")
        _add_robot(q)

    common(dsub.add_parser("status", help="handshake and the board's report",
                           **_ex("hoseprint drive status --port /dev/ttyACM0 --json")))
    q = dsub.add_parser("zero", help="record the counts at the straight, pretensioned hose",
                        **_ex("hoseprint drive zero --port /dev/ttyACM0 --robot rig.toml"))
    q.add_argument("-o", "--out", required=True, metavar="ROBOT.toml",
                   help="write the zeroed robot file here")
    common(q)
    q = dsub.add_parser("move", help="move to a shape (THETA PHI per section) through the IK",
                        **_ex("hoseprint drive move 0.3 0 0.2 1.0 --port sim --json"))
    q.add_argument("shape", nargs="+", type=float, metavar="THETA_PHI",
                   help="THETA_1 PHI_1 THETA_2 PHI_2 ... one (theta, phi) pair per section, rad")
    q.add_argument("--deg", action="store_true", help="angles are in degrees")
    _model_arg(q)
    q.add_argument("--tol-m", type=float, default=5e-4,
                   help="encoder tolerance per tendon, m (default 0.0005)")
    q.add_argument("--platform-z", type=float, default=None, metavar="Z_M",
                   help="with [drive.platform]: move the platform axis to Z_M metres too "
                        "(default: it stays)")
    common(q)
    q = dsub.add_parser("jog", help="move one tendon by DELTA_M metres",
                        **_ex("hoseprint drive jog 1 -0.002 --port sim"))
    q.add_argument("tendon", type=int, metavar="TENDON", help="tendon number, 1-based")
    q.add_argument("delta_m", type=float, metavar="DELTA_M", help="length change, m")
    q.add_argument("--tol-m", type=float, default=5e-4, help="encoder tolerance, m")
    common(q)
    common(dsub.add_parser("clear", help="clear latched faults",
                           **_ex("hoseprint drive clear --port /dev/ttyACM0")))
    common(dsub.add_parser(
        "home", help="home the platform axis to its limit switch ([drive.platform])",
        **_ex("hoseprint drive home --robot examples/robot_platform.toml --json")))
    _add_drive_measure(dsub, common)
    p.set_defaults(func=_drive)


# -- drive measure (docs/calibration.md, "Identifying the twin") ---------------------------
def _add_drive_measure(dsub: Any, common: Any) -> None:
    q = dsub.add_parser(
        "measure", help="move through the excitation set and record nozzle poses (CSV)",
        epilog="example: hoseprint drive measure --port sim --plant twin --plant-robot "
               "TRUE.toml --poses 60 --noise-mm 1 --noise-deg 0.5 -o meas.csv",
    )
    q.add_argument("-o", "--out", required=True, metavar="MEAS.csv", help="file to write")
    q.add_argument("--poses", type=int, default=60, metavar="N",
                   help="poses of the excitation set (default 60; at least 13 on the prototype)")
    q.add_argument("--theta-max-deg", type=float, default=15.0, metavar="DEG",
                   help="largest commanded bend per section, degrees (default 15)")
    q.add_argument("--pretension-mm", type=float, default=0.5, metavar="MM",
                   help="every tendon hauled in by this much, mm (default 0.5)")
    q.add_argument("--command-model", default="constant",
                   help="model whose IK gives the commanded lengths (default constant)")
    q.add_argument("--plant-robot", metavar="FILE",
                   help="sim only: the simulated machine's own robot file (default: --robot)")
    q.add_argument("--noise-mm", type=float, default=0.0, metavar="MM",
                   help="sim only: position noise per coordinate, mm (default 0)")
    q.add_argument("--noise-deg", type=float, default=0.0, metavar="DEG",
                   help="sim only: nozzle-axis noise per component, degrees (default 0)")
    q.add_argument("--seed", type=int, default=0, help="sim only: noise seed (default 0)")
    q.add_argument("--tracker-cmd", metavar="CMD",
                   help="command printing 'x y z [zx zy zz]' (m, base frame) at each held pose; "
                        "without it on a real board, Enter at each pose and fill in the CSV")
    common(q)
    q.set_defaults(func=_drive_measure, plant="twin", speedup="max")


def _drive_measure(args: argparse.Namespace) -> int:
    from hoseprint.drive.measure import measure_file

    robot = _robot(args)
    plant_robot = None if args.plant_robot is None else Robot.from_file(args.plant_robot)
    res = measure_file(
        args.out, robot, port=args.port, plant=args.plant, plant_robot=plant_robot,
        n_poses=args.poses, theta_max_rad=np.deg2rad(args.theta_max_deg),
        pretension_m=args.pretension_mm * 1e-3, command_model=args.command_model,
        noise_m=args.noise_mm * 1e-3, noise_rad=np.deg2rad(args.noise_deg), seed=args.seed,
        tracker_cmd=args.tracker_cmd, speedup=_speedup(args.speedup), configure=args.configure,
        progress=None if args.json else
        lambda i, n: print(f"\rpose {i}/{n}", end="\n" if i == n else "", file=sys.stderr,
                           flush=True),
    )
    data = {"out": str(args.out), "poses": len(res.labels),
            "largest_settle_error_m": res.largest_settle_error_m}
    text = (f"wrote {args.out}: {len(res.labels)} poses (encoder-read lengths within "
            f"{1e3 * res.largest_settle_error_m:.3f} mm of the commanded ones)")
    _print(args, data, text)
    return 0


def _speedup(text: str) -> float | str:
    if text == "max":
        return text
    try:
        return float(text)
    except ValueError:
        raise CliError(f"--speedup must be a number > 0 or 'max', got {text!r}") from None


def _status_text(st: Any) -> str:
    lines = [f"firmware {st.firmware_version}, state {st.state}, faults "
             f"{', '.join(st.faults) or 'none'}, pressure {st.pressure_bar:.3f} bar"]
    lines += [f"l_{i + 1}_m  {v:.6f}  ({c} counts)"
              for i, (v, c) in enumerate(zip(st.tendon_lengths_m, st.encoder_counts, strict=True))]
    if st.platform_z_m is not None:
        lines.append(f"platform_z_m  {st.platform_z_m:.6f}  ({st.platform_steps} steps, "
                     f"{'homed' if st.platform_homed else 'not homed'})")
    return "\n".join(lines)


def _drive(args: argparse.Namespace) -> int:
    from hoseprint.drive.client import Board, open_link
    from hoseprint.drive.mapping import zero

    robot = _robot(args)
    action = args.drive_command
    # the IK first: compiling it can take seconds, and a silent host trips the watchdog
    lengths = (model(args.model, robot).tendon_lengths(_shape(args, robot))
               if action == "move" else None)
    if args.plant != "ideal" and args.port != "sim":
        raise CliError(f"--plant {args.plant} needs --port sim, got --port {args.port}")
    link = open_link(args.port, robot, speedup=_speedup(args.speedup), plant=args.plant)
    try:
        board = Board(link, robot)
        board.connect(configure=args.configure)
        if lengths is not None:
            st = board.move_to_lengths(lengths, tol_m=args.tol_m, platform_z_m=args.platform_z)
        elif action == "home":
            st = board.home_platform()
        elif action == "jog":
            st = board.jog(args.tendon, args.delta_m, tol_m=args.tol_m)
        elif action == "clear":
            board.clear()
            st = board.status()
        else:
            st = board.status()
        data = st.as_dict()
        text = _status_text(st)
        if action == "zero":
            zeroed = zero(robot, st.encoder_counts)
            zeroed.to_file(args.out)
            data["zero_counts"] = list(st.encoder_counts)
            text += f"\nwrote {args.out} (zero_counts = {list(st.encoder_counts)})"
        _print(args, data, text)
    finally:
        link.close()
    return 0


# -- run and job -------------------------------------------------------------------------
_RUN_EPILOG = """examples:
  hoseprint run out/wall/program.csv --speedup max            # on the sim board
  hoseprint run out/wall/program.csv --port /dev/ttyACM0 --journal wall.sqlite
  hoseprint run out/wall/program.csv --journal wall.sqlite --resume   # after a fault/abort

Ctrl-C pauses (HOLD), a second Ctrl-C aborts; from another terminal:
  hoseprint job pause|resume|abort|status --journal wall.sqlite"""


def _add_run(sub: Any) -> None:
    p = sub.add_parser("run", help="run a planned program on the board, journaled",
                       epilog=_RUN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("program", metavar="PROGRAM.csv", help="the planned program (hoseprint plan)")
    p.add_argument("--journal", metavar="FILE",
                   help="the job's journal (default: job.sqlite next to the program)")
    p.add_argument("--resume", action="store_true",
                   help="continue the journal's job from the board's last applied set-point")
    p.add_argument("--clear", action="store_true",
                   help="clear latched faults other than WATCHDOG first (ESTOP, LIMIT, "
                        "pressure: once their cause is gone)")
    p.add_argument("--port", default="sim",
                   help="'sim' (the default), 'simavr' or a serial device path")
    p.add_argument("--speedup", default="1",
                   help="sim only: simulated seconds per second, or 'max' (default 1)")
    p.add_argument("--plant", choices=("ideal", "twin"), default="ideal",
                   help="sim only: 'twin' loads the motors with the twin's tensions and "
                        "journals the as-printed nozzle (the twin at the measured lengths)")
    p.add_argument("--plant-robot", metavar="FILE",
                   help="with --plant twin: the simulated hose is this robot file's (it may "
                        "differ from --robot, which the board is configured for)")
    p.add_argument("--manual-platform", action="store_true",
                   help="stop at each layer change for the operator to move the platform "
                        "(the default on serial and simavr links)")
    p.add_argument("--faults", metavar="SPEC", default="",
                   help="sim only: inject faults, e.g. 'drop=0.1,corrupt=0.1,duplicate=0.1,"
                        "reorder=0.05,delay_ms=30,disconnect_s=2,seed=1' (docs/protocol.md, "
                        "\"Fault injection\")")
    p.add_argument("--no-prime", action="store_true",
                   help="do not prime the empty line before a new job's first printing row")
    p.add_argument("--configure", action="store_true",
                   help="configure a board that holds another robot's configuration")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    _add_robot(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from hoseprint.drive.client import open_link
    from hoseprint.runner import RunControl, RunOptions, check_program, run_job

    robot = _robot(args)
    program = Path(args.program)
    journal = Path(args.journal) if args.journal else program.with_name("job.sqlite")
    if args.plant != "ideal" and args.port != "sim":
        raise CliError(f"--plant {args.plant} needs --port sim, got --port {args.port}")
    from hoseprint.drive.faults import FaultSpec, apply_faults

    faults = FaultSpec.parse(args.faults)
    if args.faults and args.port != "sim":
        raise CliError(f"--faults needs --port sim, got --port {args.port}")
    speedup = _speedup(args.speedup)
    plant_robot = None
    if args.plant_robot:
        if args.plant != "twin":
            raise CliError(f"--plant-robot needs --plant twin, got --plant {args.plant}")
        plant_robot = Robot.from_file(args.plant_robot)
    options = RunOptions(resume=args.resume, clear=args.clear, configure=args.configure,
                         manual_platform=True if args.manual_platform else None,
                         printed=args.plant == "twin", prime=not args.no_prime,
                         plant_robot=plant_robot)
    info = check_program(program, robot)
    control = RunControl()

    def read_stdin() -> None:  # Enter resumes a pause or a platform wait
        try:
            for _ in sys.stdin:
                control.resume()
        except (OSError, ValueError):
            return

    if sys.stdin is not None and not sys.stdin.closed:
        threading.Thread(target=read_stdin, daemon=True).start()
    show = _run_display(args, info)
    old = signal.signal(signal.SIGINT, lambda *_: control.interrupt())
    link = apply_faults(open_link(args.port, robot, speedup=speedup, plant=args.plant,
                                  plant_robot=plant_robot), faults)
    try:
        summary = run_job(program, robot, link, journal, options=options, progress=show,
                          control=control, checked=info)
    finally:
        signal.signal(signal.SIGINT, old)
        show(None)
        link.close()
    _print(args, summary.to_dict(), summary.to_text())
    if summary.state == "aborted":
        print(f"hoseprint run: {summary.message}", file=sys.stderr)
        return 130
    return 0


def _run_display(args: argparse.Namespace, info: Any) -> Any:
    """The progress callback of ``hoseprint run``: a rich progress bar on stderr (messages
    above it); ``show(None)`` ends it."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    bar = Progress(TextColumn("{task.description}"), BarColumn(),
                   TextColumn("{task.completed:.0f}/{task.total:.0f}"), TimeElapsedColumn(),
                   TextColumn("{task.fields[info]}"), console=console, transient=False,
                   disable=args.json or not console.is_terminal)
    task = bar.add_task("run", total=info.n_setpoints, info="")
    started = [False]

    def show(p: Any) -> None:
        if p is None:
            if started[0]:
                bar.stop()
            return
        if not started[0]:
            bar.start()
            started[0] = True
        if p.message:
            console.print(f"hoseprint run: {p.message}", highlight=False)
        bar.update(task, completed=p.last_row + 1, description=p.state,
                   info=f"remaining {p.remaining_s:.0f} s  layer {p.layer + 1}/{p.n_layers}  "
                        f"flow {p.flow_lpm:.1f} L/min  {p.pressure_bar:.2f} bar")

    return show


def _add_job(sub: Any) -> None:
    p = sub.add_parser(
        "job", help="pause, resume, abort or look at a running job (through its journal)",
        epilog="example: hoseprint job pause --journal out/wall/job.sqlite",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=("pause", "resume", "abort", "status"))
    p.add_argument("--journal", required=True, metavar="FILE", help="the job's journal")
    p.add_argument("--json", action="store_true", help="machine-readable output (status)")
    p.set_defaults(func=_job)


def _job(args: argparse.Namespace) -> int:
    from hoseprint.runner.journal import journal_status, post_command

    st = journal_status(args.journal)
    if args.action == "status":
        n = st["n_setpoints"]
        lines = [f"job {st['state']}: {st['applied']} of {n if n is not None else '?'} "
                 f"set-points applied (last {st['last_index']}), program {st['program_path']}, "
                 f"firmware {st['firmware_version']}, runner "
                 + (f"pid {st['runner_pid']}" if st["runner_alive"] else "not running")]
        lines += [f"  {e['kind']:<14} at {e['index']:>8}  {e['detail']}"
                  for e in st["events"]]  # type: ignore[union-attr]
        _print(args, st, "\n".join(lines))
        return 0
    if not st["runner_alive"]:
        raise CliError(f"no runner is running the job of {args.journal} (state {st['state']}): "
                       f"continue it with `hoseprint run PROGRAM --journal {args.journal} "
                       f"--resume`")
    post_command(args.journal, args.action)
    print(f"hoseprint job: {args.action} sent to the runner (pid {st['runner_pid']})")
    return 0


# -- report ------------------------------------------------------------------------------
def _add_report(sub: Any) -> None:
    p = sub.add_parser(
        "report", help="report of a planned or executed job: DIR/report.html, report.json",
        description="Write DIR/report.html (self-contained), DIR/report.json and the figures "
                    "for the plan in DIR; with a journal (DIR/journal.sqlite, DIR/job.sqlite "
                    "or --journal), for the executed job.",
        epilog="example: hoseprint plan examples/cylinder.toml -o out/cyl && "
               "hoseprint report out/cyl",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("dir", metavar="DIR", help="the folder `hoseprint plan -o DIR` wrote")
    p.add_argument("--journal", metavar="FILE",
                   help="the job's journal (default: DIR/journal.sqlite or DIR/job.sqlite "
                        "when one exists)")
    p.add_argument("--mcap", action="store_true",
                   help="also write the run as DIR/run.mcap (opens in Foxglove; needs a journal)")
    p.add_argument("--json", action="store_true", help="print report.json instead of text")
    _add_robot(p)
    p.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    from hoseprint.report import write_job_report

    rep = write_job_report(Path(args.dir), args.journal, robot=args.robot, mcap=args.mcap)
    _print(args, rep.numbers, rep.to_text())
    return 0


# -- view ------------------------------------------------------------------------------
def _add_view(sub: Any) -> None:
    p = sub.add_parser(
        "view", help="the live 3D viewer in the browser: models, twin, program, job",
        epilog="example: hoseprint view --program out/demo/program.csv --port 8080 "
               "(then open the printed URL)",
    )
    _add_robot(p)
    p.add_argument("--program", metavar="DIR/program.csv", help="planned program to play")
    p.add_argument("--journal", metavar="FILE", help="job journal (SQLite) to follow")
    p.add_argument("--port", type=int, default=8080, help="port to listen on (default 8080; "
                   "0: any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.set_defaults(func=_view)


def _view(args: argparse.Namespace) -> int:
    from hoseprint.view.live import open_viewer

    viewer = open_viewer(args.robot, program=args.program, journal=args.journal,
                         host=args.host, port=args.port)
    print(f"hoseprint view: serving on {viewer.url} (Ctrl-C to stop)", flush=True)
    viewer.serve_forever()
    return 0


# -- entry point -------------------------------------------------------------------------
_COMMANDS = (
    _add_ik, _add_fk, _add_shape, _add_compare, _add_demo, _add_calibrate, _add_plan,
    _add_experiment, _add_drive, _add_run, _add_job, _add_report, _add_view,
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="hoseprint",
        description="Model, simulate and plan 3D concrete printing with a continuum robot hose.",
    )
    parser.add_argument("--version", action="version", version=f"hoseprint {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    return " ".join(text.split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 a fit that did not converge,
    2 an error the user can fix, 130 interrupted).

    Every error the user can cause (a bad value, file or line; a target the hose cannot reach;
    a twin that cannot find an equilibrium for the given input) is printed as one line naming
    what is wrong; set ``HOSEPRINT_TRACEBACK=1`` to see the traceback instead.
    """
    from hoseprint.twin import TwinConvergenceError

    args = build_parser().parse_args(argv)
    listener = announce_compilation()
    try:
        if os.environ.get("HOSEPRINT_TRACEBACK"):
            return int(args.func(args))
        try:
            return int(args.func(args))
        except (CliError, ValueError, OSError, TwinConvergenceError, MemoryError) as exc:
            print(f"hoseprint {args.command}: error: {_one_line(exc)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"hoseprint {args.command}: interrupted", file=sys.stderr)
            return 130
    finally:
        numba_event.unregister("numba:compile", listener)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
