"""The ``hoseprint`` command line: thin, it parses arguments and calls the library.

Each subcommand is one ``_add_<name>(subparsers)`` function that declares its arguments and
sets ``func`` to a handler ``_<name>(args) -> int``: the model and planning ones in
``cli/models.py``, the board and job ones in ``cli/board.py``, what they share in
``cli/_common.py``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

from numba.core import event as numba_event

from hoseprint import __version__
from hoseprint._numba_cache import announce_compilation
from hoseprint.cli._common import (
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    CliError,
    exit_code,
)
from hoseprint.cli.board import _add_drive, _add_job, _add_report, _add_run, _add_view
from hoseprint.cli.doctor import _add_doctor
from hoseprint.cli.logs import setup_logging
from hoseprint.cli.models import (
    _add_calibrate,
    _add_compare,
    _add_demo,
    _add_experiment,
    _add_fk,
    _add_ik,
    _add_modes,
    _add_plan,
    _add_shape,
)
from hoseprint.cli.settings import apply_settings
from hoseprint.cli.sim import _add_sim
from hoseprint.errors import HoseprintError

__all__ = ["USER_OS_ERRORS", "CliError", "build_parser", "exit_code", "main"]


# -- entry point -------------------------------------------------------------------------
_COMMANDS = (
    _add_ik, _add_fk, _add_shape, _add_compare, _add_demo, _add_calibrate, _add_plan,
    _add_experiment, _add_modes, _add_drive, _add_run, _add_job, _add_report, _add_view,
    _add_sim, _add_doctor,
)

_EPILOG = """settings (flag > environment > config file > default):
  --port   HOSEPRINT_PORT   port = "..."    default sim
  --robot  HOSEPRINT_ROBOT  robot = "..."   default the prototype
  config file: $HOSEPRINT_CONFIG, else config.toml in the user config directory
  (~/.config/hoseprint/config.toml on Linux); `hoseprint doctor` shows which is used

exit status:
  0    done
  1    a run-time error (the board, the link, a solver that did not converge)
  2    usage: bad arguments or input (a value, a file, a job, a target out of reach)
  3    a run stopped (aborted) or faulted that can be resumed: hoseprint run ... --resume
  130  interrupted (Ctrl-C outside a run)"""


def _add_verbosity(p: argparse.ArgumentParser, top: bool) -> None:
    """``-v``/``-q`` on the top parser and on every subcommand (``hoseprint -v run`` and
    ``hoseprint run -v`` alike)."""
    default: object = 0 if top else argparse.SUPPRESS
    p.add_argument("-v", "--verbose", action="count", default=default,
                   help="log more on stderr (-v info, -vv debug)")
    p.add_argument("-q", "--quiet", action="store_true",
                   default=False if top else argparse.SUPPRESS,
                   help="only errors on stderr (no progress, no notes)")
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _add_verbosity(sub, top=False)


def _add_completion(sub: Any) -> None:
    p = sub.add_parser("completion", help="print the shell completion script (bash, zsh, tcsh)",
                       epilog="example: hoseprint completion bash > "
                              "~/.local/share/bash-completion/completions/hoseprint")
    p.add_argument("shell", choices=("bash", "zsh", "tcsh"))
    p.set_defaults(func=_completion)


def _completion(args: argparse.Namespace) -> int:
    import shtab

    print(shtab.complete(build_parser(), shell=args.shell))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="hoseprint",
        description="Model, simulate and plan 3D concrete printing with a continuum robot hose.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"hoseprint {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    _add_completion(sub)
    _add_verbosity(parser, top=True)
    return parser


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    return " ".join(text.split())


#: The operating-system errors a user causes (a missing file, a folder given as a file, a file
#: they may not read or write): user errors like a :class:`~hoseprint.errors.HoseprintError`.
USER_OS_ERRORS: tuple[type[OSError], ...] = (
    FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError, PermissionError,
)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (``hoseprint --help``: 0 done, 1 a
    run-time error, 2 usage, 3 a stopped or faulted run that can be resumed, 130
    interrupted).

    Every error the user can cause (a :class:`~hoseprint.errors.HoseprintError`: a bad value,
    file or line, a target the hose cannot reach, a twin that cannot find an equilibrium for
    the given input, a board that refuses; or one of :data:`USER_OS_ERRORS`) is printed as one
    line naming what is wrong, with the status of :func:`exit_code`; set
    ``HOSEPRINT_TRACEBACK=1`` to see the traceback instead. Any other exception is a bug and
    keeps its traceback.
    """
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose, args.quiet)
    listener = announce_compilation()
    try:
        if os.environ.get("HOSEPRINT_TRACEBACK"):
            apply_settings(args)
            return int(args.func(args))
        try:
            apply_settings(args)
            return int(args.func(args))
        except (HoseprintError, *USER_OS_ERRORS) as exc:
            print(f"hoseprint {args.command}: error: {_one_line(exc)}", file=sys.stderr)
            return exit_code(exc) if isinstance(exc, HoseprintError) else EXIT_USAGE
        except KeyboardInterrupt:
            print(f"hoseprint {args.command}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
    finally:
        numba_event.unregister("numba:compile", listener)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
