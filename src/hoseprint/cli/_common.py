"""What every subcommand shares: errors, arguments, printing."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

from hoseprint.errors import ArgumentError, HoseprintError
from hoseprint.models import known_models
from hoseprint.robot import Robot


class CliError(HoseprintError):
    """An error the user can fix; printed without a traceback, exit status 2."""


# -- exit codes (docs/runner.md, "Exit codes"; `hoseprint --help`) ---------------------------
EXIT_OK, EXIT_RUNTIME, EXIT_USAGE, EXIT_RESUMABLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

#: errors of the run, not of what was typed: the board, the link, the machine (module, class);
#: looked up in ``sys.modules`` so that the CLI imports no layer to classify an error (an
#: exception of a module that was never imported cannot have been raised)
_RUNTIME = (
    ("hoseprint.drive.link", "LinkError"),
    ("hoseprint.drive.protocol.wire", "ProtocolError"),
    ("hoseprint.drive.client.board", "BoardError"),
    ("hoseprint.runner.options", "RunError"),
    ("hoseprint.twin.result", "TwinConvergenceError"),
    ("hoseprint.view.live", "PortInUseError"),
)


def _is(exc: BaseException, module: str, name: str) -> bool:
    mod = sys.modules.get(module)
    cls = getattr(mod, name, None) if mod is not None else None
    return isinstance(cls, type) and isinstance(exc, cls)


def exit_code(exc: BaseException) -> int:
    """The exit status of an error a user sees as one line: 3 a stopped or faulted run that
    can be resumed (``RunFaultError``), 1 a run-time error (the board, the link, a solver that
    did not converge, a port in use), 2 the rest (bad arguments or input: a value, a file, a
    job, a target out of reach)."""
    if _is(exc, "hoseprint.runner.options", "RunFaultError"):
        return EXIT_RESUMABLE
    if isinstance(exc, ArgumentError):  # also a BoardError of a command the robot cannot do
        return EXIT_USAGE
    if any(_is(exc, m, n) for m, n in _RUNTIME):
        return EXIT_RUNTIME
    return EXIT_USAGE


# -- shared argument handling -------------------------------------------------------------
def _ex(*commands: str) -> dict[str, Any]:
    """``add_parser`` keywords for an epilog of example command lines, kept as written."""
    head = "examples:" if len(commands) > 1 else "example:"
    return {"formatter_class": argparse.RawDescriptionHelpFormatter,
            "epilog": "\n".join([head, *(f"  {c}" for c in commands)])}


def _robot(args: argparse.Namespace) -> Robot:
    return Robot.prototype() if args.robot is None else Robot.from_file(args.robot)


def _add_robot(p: argparse.ArgumentParser) -> None:
    a = p.add_argument("--robot", metavar="FILE",
                       help="robot TOML file (default: $HOSEPRINT_ROBOT, the config file's "
                            "robot, else the prototype)")
    a.complete = FILE  # type: ignore[attr-defined]


#: shtab's completion of a file name, per shell (``hoseprint completion``)
FILE = {"bash": "_shtab_compgen_files", "zsh": "_files", "tcsh": "f"}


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



def _speedup(text: str) -> float | str:
    if text == "max":
        return text
    try:
        value = float(text)
    except ValueError:
        raise CliError(f"--speedup must be a number > 0 or 'max', got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise CliError(f"--speedup must be > 0 or 'max', got {value}")
    return value


