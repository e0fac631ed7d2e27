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
    p = sub.add_parser("ik", help="shape -> tendon lengths (the actuator-space IK)")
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
    p = sub.add_parser("fk", help="shape -> nozzle pose in the base frame")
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
    p = sub.add_parser("shape", help="tendon lengths -> shape (what encoder readings mean)")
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
    p = sub.add_parser("compare", help="constant curvature vs Euler curve for one shape")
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
    p = sub.add_parser("demo", help="the main job on the built-in prototype: writes out/demo/")
    p.add_argument("-o", "--out", default="out/demo", metavar="DIR", help="output folder")
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from hoseprint.demo import run_demo

    for line in run_demo(Path(args.out)):
        print(line)
    return 0


# -- calibrate ---------------------------------------------------------------------------
def _add_calibrate(sub: Any) -> None:
    p = sub.add_parser(
        "calibrate", help="fit the calibrated model (n, g per section) to measured tip poses"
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
    _add_robot(p)
    p.set_defaults(func=_calibrate)


def _calibrate(args: argparse.Namespace) -> int:
    from hoseprint.calibrate import calibrate_file

    result = calibrate_file(
        args.measurements, args.out, robot_path=args.robot, fit_offset=args.fit_offset,
        position_sigma_m=args.position_sigma_m, axis_sigma_rad=np.deg2rad(args.axis_sigma_deg),
    )
    _print(args, result.to_dict(), f"{result.to_text()}\nwrote {args.out}")
    return 0 if result.converged else 1


# -- plan --------------------------------------------------------------------------------
def _add_plan(sub: Any) -> None:
    p = sub.add_parser(
        "plan", help="job TOML -> timed program (DIR/program.csv, summary.json, figures)"
    )
    p.add_argument("job", metavar="JOB.toml", help="job file")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--no-preview", action="store_true", help="do not draw the preview figures")
    p.add_argument("--json", action="store_true", help="print summary.json instead of text")
    p.set_defaults(func=_plan)


def _plan(args: argparse.Namespace) -> int:
    from hoseprint.plan.program import plan_job
    from hoseprint.view.preview import preview_figures

    summary = plan_job(args.job, Path(args.out),
                       preview=None if args.no_preview else preview_figures)
    _print(args, summary.to_dict(), summary.to_text())
    return 0


# -- experiment --------------------------------------------------------------------------
def _add_experiment(sub: Any) -> None:
    p = sub.add_parser(
        "experiment", help="the paper's experiments (Figs. 6, 7) in the mechanics twin"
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
    p = sub.add_parser("drive", help="talk to the board: status, zero, move, jog, clear")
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

    common(dsub.add_parser("status", help="handshake and the board's report"))
    q = dsub.add_parser("zero", help="record the counts at the straight, pretensioned hose")
    q.add_argument("-o", "--out", required=True, metavar="ROBOT.toml",
                   help="write the zeroed robot file here")
    common(q)
    q = dsub.add_parser("move", help="move to a shape (THETA PHI per section) through the IK")
    q.add_argument("shape", nargs="+", type=float, metavar="THETA_PHI",
                   help="THETA_1 PHI_1 THETA_2 PHI_2 ... one (theta, phi) pair per section, rad")
    q.add_argument("--deg", action="store_true", help="angles are in degrees")
    _model_arg(q)
    q.add_argument("--tol-m", type=float, default=5e-4,
                   help="encoder tolerance per tendon, m (default 0.0005)")
    common(q)
    q = dsub.add_parser("jog", help="move one tendon by DELTA_M metres")
    q.add_argument("tendon", type=int, metavar="TENDON", help="tendon number, 1-based")
    q.add_argument("delta_m", type=float, metavar="DELTA_M", help="length change, m")
    q.add_argument("--tol-m", type=float, default=5e-4, help="encoder tolerance, m")
    common(q)
    common(dsub.add_parser("clear", help="clear latched faults"))
    p.set_defaults(func=_drive)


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
            st = board.move_to_lengths(lengths, tol_m=args.tol_m)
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
    options = RunOptions(resume=args.resume, clear=args.clear, configure=args.configure,
                         manual_platform=True if args.manual_platform else None,
                         printed=args.plant == "twin", prime=not args.no_prime)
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
    link = apply_faults(open_link(args.port, robot, speedup=speedup, plant=args.plant), faults)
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


# -- entry point -------------------------------------------------------------------------
_COMMANDS = (
    _add_ik, _add_fk, _add_shape, _add_compare, _add_demo, _add_calibrate, _add_plan,
    _add_experiment, _add_drive, _add_run, _add_job,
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
