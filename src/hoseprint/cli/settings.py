"""A rig's settings, so that they need not be typed every time: ``--port`` and ``--robot``
from the command line, the environment or a config file (``docs/runner.md``, "A rig's
settings").

Precedence, highest first: the flag (``--port``, ``--robot``), the environment
(``HOSEPRINT_PORT``, ``HOSEPRINT_ROBOT``), the config file, the default (``sim``, the
prototype). The config file is ``config.toml`` in the platform's user config directory
(``platformdirs.user_config_dir("hoseprint")``: ``~/.config/hoseprint/config.toml`` on
Linux), or the file ``HOSEPRINT_CONFIG`` names::

    port = "/dev/ttyACM0"     # the board
    robot = "rig.toml"        # the robot file, relative to this file's folder

Every value records where it came from (:class:`Setting`), so that a command can say which
board and robot it uses and why.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from pathlib import Path

from hoseprint._toml import read_toml
from hoseprint.cli._common import CliError

__all__ = ["CONFIG_KEYS", "ENV_CONFIG", "ENV_PORT", "ENV_ROBOT", "Setting", "apply_settings",
           "config_path", "read_config"]

ENV_PORT = "HOSEPRINT_PORT"
ENV_ROBOT = "HOSEPRINT_ROBOT"
ENV_CONFIG = "HOSEPRINT_CONFIG"
CONFIG_KEYS = ("port", "robot")


@dataclass(frozen=True)
class Setting:
    """One resolved value and its source: ``"flag"``, ``"env"`` (``where`` names the
    variable), ``"config"`` (``where`` names the file) or ``"default"``."""

    value: str | None
    source: str
    where: str = ""

    def describe(self, default_text: str) -> str:
        """``VALUE (from WHERE)`` in words, ``default_text`` for the default."""
        if self.source == "default":
            return default_text
        origin = {"flag": "the command line", "env": self.where,
                  "config": f"the config file {self.where}"}[self.source]
        return f"{self.value} (from {origin})"


def config_path() -> Path:
    """The config file: ``$HOSEPRINT_CONFIG``, else ``config.toml`` in the platform's user
    config directory (it need not exist)."""
    named = os.environ.get(ENV_CONFIG)
    if named:
        return Path(named).expanduser()
    import platformdirs

    return Path(platformdirs.user_config_dir("hoseprint", appauthor=False)) / "config.toml"


def read_config(path: Path | None = None) -> dict[str, str]:
    """The config file's values (``{}`` when there is none), robot paths made absolute
    against the file's folder.

    Raises
    ------
    CliError
        Invalid TOML, an unknown key, or a value that is not a non-empty string (the file,
        the key and what is allowed named); a file ``HOSEPRINT_CONFIG`` names that does
        not exist.
    """
    path = config_path() if path is None else path
    if not path.exists():
        if os.environ.get(ENV_CONFIG):
            raise CliError(f"{ENV_CONFIG} names the config file {str(path)!r}, which does "
                           f"not exist")
        return {}
    data = read_toml(path, CliError, "config file")
    out: dict[str, str] = {}
    for key, value in data.items():
        if key not in CONFIG_KEYS:
            raise CliError(f"config file {path}: unknown key {key!r} (allowed: "
                           f"{', '.join(CONFIG_KEYS)})")
        if not isinstance(value, str) or not value.strip():
            raise CliError(f"config file {path}: {key} must be a non-empty string, got "
                           f"{value!r}")
        out[key] = value
    if "robot" in out:
        out["robot"] = str((path.parent / Path(out["robot"]).expanduser()).resolve())
    return out


def _resolve(flag: str | None, env: str, key: str, config: dict[str, str],
             config_file: Path) -> Setting:
    if flag is not None:
        return Setting(flag, "flag")
    value = os.environ.get(env)
    if value:
        return Setting(value, "env", env)
    if key in config:
        return Setting(config[key], "config", str(config_file))
    return Setting(None, "default")


def apply_settings(args: argparse.Namespace) -> None:
    """Fill ``args.port`` and ``args.robot`` of a parsed command from the environment and
    the config file where the flag was not given, and record each one's source in
    ``args.port_setting`` / ``args.robot_setting``. A command whose robot defaults to
    something other than the rig's (``report``: the plan's own robot) sets
    ``robot_from_settings=False``; ``args.port`` left ``None`` becomes ``"sim"``."""
    has_port, has_robot = hasattr(args, "port"), hasattr(args, "robot")
    use_robot = has_robot and getattr(args, "robot_from_settings", True)
    if not (has_port or use_robot):
        return
    path = config_path()
    config = read_config(path)
    if has_port:
        args.port_setting = _resolve(args.port, ENV_PORT, "port", config, path)
        args.port = args.port_setting.value or "sim"
    if use_robot:
        args.robot_setting = _resolve(args.robot, ENV_ROBOT, "robot", config, path)
        args.robot = args.robot_setting.value


def board_and_robot(args: argparse.Namespace) -> str:
    """The sentence a command that drives a board prints first: which board and which
    robot, and where each came from."""
    port: Setting = getattr(args, "port_setting", Setting(args.port, "flag"))
    robot: Setting = getattr(args, "robot_setting", Setting(args.robot, "flag"))
    board = port.describe(f"{args.port} (the default: no --port, {ENV_PORT} or config port)")
    if args.port == "sim":
        board += ", the in-process sim board"
    rob = robot.describe(f"the prototype (the default: no --robot, {ENV_ROBOT} or config "
                         f"robot)")
    return f"board {board}; robot {rob}"
