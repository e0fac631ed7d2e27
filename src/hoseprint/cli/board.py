"""Subcommands that talk to a board or look at a run: drive, run, job, report, view.

In their words a *job* is what ``hoseprint plan`` reads (``JOB.toml``) and its plan folder; a
*run* is a program executed on a board, recorded in its journal; ``hoseprint job`` controls
a run through that journal.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hoseprint.cli._common import (
    EXIT_RESUMABLE,
    FILE,
    CliError,
    _add_robot,
    _ex,
    _model_arg,
    _print,
    _robot,
    _shape,
    _speedup,
)
from hoseprint.cli.logs import journal_log, quiet, say
from hoseprint.cli.settings import board_and_robot
from hoseprint.models import model
from hoseprint.robot import Robot

log = logging.getLogger("hoseprint.cli")


# -- the board's link (drive and run) ------------------------------------------------------
def _add_board_link(p: argparse.ArgumentParser) -> None:
    """The arguments that name the board's link and the sim board behind it."""
    a = p.add_argument("--port", default=None,
                       help="'sim' (an in-process board running the firmware's C core), "
                            "'simavr' (the firmware itself in simavr) or a serial device path "
                            "(default: $HOSEPRINT_PORT, the config file's port, else sim)")
    a.complete = FILE  # type: ignore[attr-defined]
    p.add_argument("--speedup", default=None,
                   help="with --port sim only: simulated seconds per second, or 'max' "
                        "(default 1; a serial board and simavr run in real time, and the "
                        "virtual rig takes its own: hoseprint sim serve --speedup)")
    p.add_argument("--plant", choices=("ideal", "twin", "dynamic"), default="ideal",
                   help="sim only: 'ideal' (unloaded motors, the default), 'twin' (the "
                        "mechanics twin's tendon tensions load the motors; hoseprint run then "
                        "journals the as-printed nozzle, the twin at the measured lengths) or "
                        "'dynamic' (the hose sways by its dynamics and loads them; hoseprint "
                        "run journals where the board's hose had the nozzle)")
    p.add_argument("--configure", action="store_true",
                   help="configure a board that holds another robot's configuration")


def _add_plant_robot(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant-robot", metavar="FILE",
                   help="with --plant twin or dynamic: the simulated hose is this robot "
                        "file's (it may differ from --robot, which the board is configured "
                        "for)")


def _check_plant(args: argparse.Namespace) -> None:
    if args.plant != "ideal" and args.port != "sim":
        raise CliError(f"--plant {args.plant} needs --port sim, got --port {args.port}")


def _board_speedup(args: argparse.Namespace) -> float | str:
    """``--speedup`` of the sim board (the command's default when not given: 1, or
    ``default_speedup``); refused with another port, where it would do nothing."""
    if args.speedup is None:
        return _speedup(getattr(args, "default_speedup", "1"))
    if args.port != "sim":
        raise CliError(f"--speedup {args.speedup} needs --port sim (the in-process board), got "
                       f"--port {args.port}: a serial board and simavr run in real time (the "
                       f"virtual rig takes its own: hoseprint sim serve --speedup X)")
    return _speedup(args.speedup)


def _open_board_link(args: argparse.Namespace, robot: Robot, plant_robot: Robot | None = None,
                     speedup: float | str | None = None, plant: Any = None) -> Any:
    """The link of ``--port`` (``--plant`` only with the sim board; ``plant``: a
    :class:`~hoseprint.drive.sim.hose.PlantSpec` instead of ``--plant`` and the robot)."""
    from hoseprint.drive.client import open_link

    _check_plant(args)
    return open_link(args.port, robot, speedup=_board_speedup(args) if speedup is None
                     else speedup, plant=args.plant if plant is None else plant,
                     plant_robot=plant_robot if plant is None else None)


# -- drive -------------------------------------------------------------------------------
def _add_drive(sub: Any) -> None:
    p = sub.add_parser("drive", help="talk to the board: status, zero, move, jog, clear, home",
                       **_ex("hoseprint drive status --port sim --json",
                             "hoseprint drive move 0.3 0 0.2 1.0 --port /dev/ttyACM0"))
    dsub = p.add_subparsers(dest="drive_command", required=True, metavar="ACTION")

    def common(q: argparse.ArgumentParser) -> None:
        _add_board_link(q)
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
    q.add_argument("--excitation", choices=("loaded", "uniform"), default="loaded",
                   help="'loaded' (default): every pose bent as far as the motors hold with a "
                        "margin, and hanging poses; 'uniform': bends up to --theta-max-deg "
                        "(docs/calibration.md, 'The excitation set')")
    q.add_argument("--theta-max-deg", type=float, default=None, metavar="DEG",
                   help="largest commanded bend per section, degrees (default 75 loaded, "
                        "15 uniform)")
    q.add_argument("--tension-fraction", type=float, default=0.55, metavar="F",
                   help="loaded: the largest tendon tension of the robot file's twin, as a "
                        "share of what the motors hold (default 0.55)")
    q.add_argument("--pretension-mm", type=float, default=0.5, metavar="MM",
                   help="every tendon hauled in by this much, mm (default 0.5)")
    q.add_argument("--command-model", default="constant",
                   help="model whose IK gives the commanded lengths (default constant)")
    q.add_argument("--noise-mm", type=float, default=0.0, metavar="MM",
                   help="sim only: position noise per coordinate, mm (default 0)")
    q.add_argument("--noise-deg", type=float, default=0.0, metavar="DEG",
                   help="sim only: nozzle-axis noise per component, degrees (default 0)")
    q.add_argument("--seed", type=int, default=0, help="sim only: noise seed (default 0)")
    q.add_argument("--tracker-cmd", metavar="CMD",
                   help="command printing 'x y z [zx zy zz]' (m, base frame) at each held pose; "
                        "without it on a real board, Enter at each pose and fill in the CSV")
    common(q)
    _add_plant_robot(q)
    q.set_defaults(func=_drive_measure, plant="twin", default_speedup="max")


def _drive_measure(args: argparse.Namespace) -> int:
    from hoseprint.drive.measure import measure_file

    robot = _robot(args)
    plant_robot = None if args.plant_robot is None else Robot.from_file(args.plant_robot)
    res = measure_file(
        args.out, robot, port=args.port, plant=args.plant, plant_robot=plant_robot,
        n_poses=args.poses, excitation=args.excitation,
        theta_max_rad=None if args.theta_max_deg is None else np.deg2rad(args.theta_max_deg),
        tension_fraction=args.tension_fraction,
        pretension_m=args.pretension_mm * 1e-3, command_model=args.command_model,
        noise_m=args.noise_mm * 1e-3, noise_rad=np.deg2rad(args.noise_deg), seed=args.seed,
        tracker_cmd=args.tracker_cmd, speedup=_board_speedup(args), configure=args.configure,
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


def _status_text(st: Any) -> str:
    lines = [f"firmware {st.firmware_version}, state {st.state}, faults "
             f"{', '.join(st.faults) or 'none'}, pressure {st.pressure_bar:.3f} bar"]
    lines += [f"l_{i + 1}_m  {v:.6f}  ({c} counts)"
              for i, (v, c) in enumerate(zip(st.tendon_lengths_m, st.encoder_counts, strict=True))]
    if st.platform_z_m is not None:
        lines.append(f"platform_z_m  {st.platform_z_m:.6f}  ({st.platform_steps} steps, "
                     f"{'homed' if st.platform_homed else 'not homed'})")
    lines.append("motors " + ("de-energised (brakes engaged)" if st.deenergised else
                              "driven (holding or moving)")
                 + (f", tensions {st.tension_N} N" if any(st.tension_N) else "")
                 + f"; last reset: {', '.join(st.reset_cause)}")
    if st.stats is not None:
        b = st.stats
        lines.append(f"board loop: {b.control_steps} steps, overruns {b.overruns}, longest step "
                     f"{b.max_step_ms:.2f} ms, longest gap {b.max_step_gap_ms:.2f} ms, "
                     f"underruns {b.underruns}")
    return "\n".join(lines)


def _drive(args: argparse.Namespace) -> int:
    from hoseprint.drive.client import Board
    from hoseprint.drive.mapping import zero

    robot = _robot(args)
    action = args.drive_command
    log.info("drive %s on %s", action, board_and_robot(args))
    # the IK first: compiling it can take seconds, and a silent host trips the watchdog
    lengths = (model(args.model, robot).tendon_lengths(_shape(args, robot))
               if action == "move" else None)
    link = _open_board_link(args, robot)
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
        if action == "status":  # the board's own record of its loop (STATS)
            st = dataclasses.replace(st, stats=board.stats())
        for w in board.warnings:
            print(f"warning: {w}", file=sys.stderr)
        data = st.as_dict()
        text = f"{board_and_robot(args)}\n{_status_text(st)}"
        if action == "zero":
            zeroed = zero(robot, st.encoder_counts)
            zeroed.to_file(args.out)
            data["zero_counts"] = list(st.encoder_counts)
            text += f"\nwrote {args.out} (zero_counts = {list(st.encoder_counts)})"
        _print(args, data, text)
    finally:
        link.close()
    return 0


# -- run, and job (controls a run) -------------------------------------------------------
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
                   help="the run's journal (default: journal.sqlite next to the program)")
    p.add_argument("--resume", action="store_true",
                   help="continue the journal's run from the board's last applied set-point")
    p.add_argument("--clear", action="store_true",
                   help="clear latched faults other than WATCHDOG first (ESTOP, LIMIT, "
                        "pressure: once their cause is gone)")
    _add_board_link(p)
    _add_plant_robot(p)
    p.add_argument("--manual-platform", action="store_true",
                   help="stop at each layer change for the operator to move the platform "
                        "(the default on serial and simavr links)")
    p.add_argument("--faults", metavar="SPEC", default="",
                   help="sim only: inject faults, e.g. 'drop=0.1,corrupt=0.1,duplicate=0.1,"
                        "reorder=0.05,delay_ms=30,disconnect_s=2,seed=1' (docs/protocol.md, "
                        "\"Fault injection\")")
    p.add_argument("--no-prime", action="store_true",
                   help="do not prime the line before a new run's first printing row (it is "
                        "primed: a sim plant's line starts full)")
    p.add_argument("--confirm-moved", action="store_true",
                   help="with --resume: the hose moved since the last applied set-point and "
                        "you have looked at it: go on from where it is, approaching slowly")
    p.add_argument("--confirm-reset", action="store_true",
                   help="with --resume: the board reset (or ran another job) while set-points "
                        "of this run may have been applied unjournaled, and you have looked at "
                        "the print: go on after the journal's last set-point")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    _add_robot(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from hoseprint.drive.sim.faults import FaultSpec, apply_faults
    from hoseprint.runner import RunControl, RunOptions, check_program, run_program

    robot = _robot(args)
    program = Path(args.program)
    journal = Path(args.journal) if args.journal else program.with_name("journal.sqlite")
    _check_plant(args)
    faults = FaultSpec.parse(args.faults)
    if args.faults and args.port != "sim":
        raise CliError(f"--faults needs --port sim, got --port {args.port}")
    speedup = _board_speedup(args)
    plant_robot = None
    if args.plant_robot:
        if args.plant == "ideal":
            raise CliError(f"--plant-robot needs --plant twin or dynamic, got --plant "
                           f"{args.plant}")
        plant_robot = Robot.from_file(args.plant_robot)
    if (args.confirm_moved or args.confirm_reset) and not args.resume:
        raise CliError("--confirm-moved and --confirm-reset go with --resume")
    options = RunOptions(resume=args.resume, clear=args.clear, configure=args.configure,
                         manual_platform=True if args.manual_platform else None,
                         printed=args.plant != "ideal", prime=not args.no_prime,
                         plant_robot=plant_robot, confirm_moved=args.confirm_moved,
                         confirm_reset=args.confirm_reset)
    info = check_program(program, robot)
    plant = _plant_spec(args.plant, plant_robot, info.meta, primed=args.no_prime)
    _refuse_a_second_runner(journal)  # before the port is touched
    say(args, f"hoseprint run: {board_and_robot(args)}")  # once the input is known good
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
    # Ctrl-C pauses (a second aborts); SIGTERM and SIGHUP stop in order (HOLD, the journal
    # written, the board left holding): the handlers only queue a request
    old = {sig: signal.signal(sig, handler) for sig, handler in (
        (signal.SIGINT, lambda *_: control.interrupt()),
        (signal.SIGTERM, lambda *_: control.stop("SIGTERM")),
        (signal.SIGHUP, lambda *_: control.stop("SIGHUP")))}
    try:
        link = apply_faults(_open_board_link(args, robot, speedup=speedup, plant=plant), faults)
        try:
            with journal_log(journal):  # journal.log beside the journal: the run's log file
                log.info("run %s on %s", program, board_and_robot(args))
                summary = run_program(program, robot, link, journal, options=options,
                                      progress=show, control=control, checked=info)
        finally:
            link.close()
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        show(None)
    _print(args, summary.to_dict(), summary.to_text())
    if summary.state == "aborted":  # stopped, resumable (docs/runner.md, "Exit codes")
        print(f"hoseprint run: {summary.message}", file=sys.stderr)
        return EXIT_RESUMABLE
    return 0


def _refuse_a_second_runner(journal: Path) -> None:
    """One runner per run: a journal whose lock a runner holds is refused, naming it (the
    runner takes the lock itself, ``runner.locks``; this asks first, so that a second runner
    does not open the port the first one drives)."""
    from hoseprint.runner.locks import RunLockedError, runner_holding

    pid = runner_holding(journal)
    if pid is not None:
        raise RunLockedError(
            f"journal {journal} is being run by another runner"
            + (f" (pid {pid})" if pid else "") + ": one runner per run; control it with "
            f"`hoseprint job pause|resume|abort --journal {journal}`")


def _plant_spec(kind: str, plant_robot: Robot | None, meta: dict[str, str], *,
                primed: bool) -> Any:
    """The sim's plant for ``hoseprint run``: its line full when the run takes it as primed,
    its mortar the one the program was planned for (its header)."""
    from hoseprint.drive.sim.hose import MORTAR_KG_M3, PlantSpec

    rho = float(meta.get("fill_density_kg_m3", MORTAR_KG_M3)) or MORTAR_KG_M3
    return PlantSpec(kind, plant_robot, hose_full=primed and kind != "ideal",
                     mortar_density_kg_m3=rho)


def _run_display(args: argparse.Namespace, info: Any) -> Any:
    """The progress callback of ``hoseprint run``: a rich progress bar on stderr (messages
    above it); ``show(None)`` ends it."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    bar = Progress(TextColumn("{task.description}"), BarColumn(),
                   TextColumn("{task.completed:.0f}/{task.total:.0f}"), TimeElapsedColumn(),
                   TextColumn("{task.fields[info]}"), console=console, transient=False,
                   disable=args.json or quiet(args) or not console.is_terminal)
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
        if p.message and not quiet(args):
            console.print(f"hoseprint run: {p.message}", highlight=False)
        bar.update(task, completed=p.last_row + 1, description=p.state,
                   info=f"remaining {p.remaining_s:.0f} s  layer {p.layer + 1}/{p.n_layers}  "
                        f"flow {p.flow_lpm:.1f} L/min  {p.pressure_bar:.2f} bar")

    return show


def _add_job(sub: Any) -> None:
    p = sub.add_parser(
        "job", help="pause, resume, abort or look at a run (through its journal)",
        epilog="example: hoseprint job pause --journal out/wall/journal.sqlite",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=("pause", "resume", "abort", "status"))
    p.add_argument("--journal", required=True, metavar="FILE", help="the run's journal")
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
                    "for the plan in DIR; with a journal (DIR/journal.sqlite or --journal), for "
                    "the executed job.",
        epilog="example: hoseprint plan examples/cylinder.toml -o out/cyl && "
               "hoseprint report out/cyl",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("dir", metavar="DIR", help="the folder `hoseprint plan -o DIR` wrote")
    p.add_argument("--journal", metavar="FILE",
                   help="the run's journal (default: DIR/journal.sqlite when it exists)")
    p.add_argument("--mcap", action="store_true",
                   help="also write the run as DIR/run.mcap (opens in Foxglove; needs a journal)")
    p.add_argument("--json", action="store_true", help="print report.json instead of text")
    p.add_argument("--robot", metavar="FILE",
                   help="robot TOML file (default: the plan's own, its summary's robot_ref)")
    p.set_defaults(func=_report, robot_from_settings=False)


def _report(args: argparse.Namespace) -> int:
    from hoseprint.report import write_job_report

    rep = write_job_report(Path(args.dir), args.journal, robot=args.robot, mcap=args.mcap)
    _print(args, rep.numbers, rep.to_text())
    return 0


# -- view ------------------------------------------------------------------------------
def _add_view(sub: Any) -> None:
    p = sub.add_parser(
        "view", help="the live 3D viewer in the browser: models, twin, program, run",
        epilog="example: hoseprint view --program out/demo/program.csv --http-port 8080 "
               "(then open the printed URL)",
    )
    _add_robot(p)
    p.add_argument("--program", metavar="DIR/program.csv", help="planned program to play")
    p.add_argument("--journal", metavar="FILE", help="a run's journal (SQLite) to follow")
    p.add_argument("--http-port", type=int, default=8080,
                   help="TCP port the viewer's web server listens on (default 8080; 0: any "
                        "free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only; any "
                        "other is warned about, and the addresses really listened on printed)")
    p.set_defaults(func=_view)


def _view(args: argparse.Namespace) -> int:
    from hoseprint.view.live import open_viewer

    viewer = open_viewer(args.robot, program=args.program, journal=args.journal,
                         host=args.host, http_port=args.http_port)
    print(f"hoseprint view: serving on {viewer.url} (Ctrl-C to stop)", flush=True)
    _say_where_the_viewer_listens(args.host, viewer.http_port)
    viewer.serve_forever()
    return 0


def _say_where_the_viewer_listens(host: str, port: int) -> None:
    """The sockets the viewer really listens on (the kernel's tables) and the addresses they
    answer on; a warning on stderr when that is more than this machine (docs/viewer.md)."""
    from hoseprint.view.addresses import is_loopback_host, listening, urls

    sockets = listening(port)
    if not (is_loopback_host(host) and all(s.loopback for s in sockets)):
        print(f"hoseprint view: warning: --host {host} is not loopback: any machine that can "
              f"reach this one may open the viewer on port {port} and see the robot, the "
              f"program and the journal (it cannot move the board); --host 127.0.0.1 keeps "
              f"it to this machine", file=sys.stderr, flush=True)
    for s in sockets:
        what = (f" (every IPv{6 if ':' in s.address else 4} address of this machine)"
                if s.wildcard else "")
        shown = f"[{s.address}]" if ":" in s.address else s.address
        print(f"hoseprint view: listening on {shown}:{s.port}{what}: "
              f"{' '.join(urls([s]))}", flush=True)


