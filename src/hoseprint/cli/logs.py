"""Logging for the command line: ``-v``/``-q`` on stderr, and a run's log file beside its
journal (``docs/runner.md``, "Logging").

The library logs through ``logging.getLogger("hoseprint.…")`` (the runner every journaled
event and state, the board client its handshake) and adds no handler; the command line adds
one on stderr at WARNING (``-v`` INFO, ``-vv`` DEBUG, ``-q`` ERROR), and ``hoseprint run``
one more at INFO into ``JOURNAL.log`` (``journal.log`` beside ``journal.sqlite``), appended
to, so that an unattended print leaves its log whatever the terminal showed.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["FORMAT", "journal_log", "log_path", "quiet", "say", "setup_logging"]

FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
_ROOT = logging.getLogger("hoseprint")
_CONSOLE: logging.Handler | None = None
_OURS: list[logging.Handler] = []  # the handlers set here (others may be added, by pytest)


def setup_logging(verbose: int = 0, quiet: bool = False) -> None:
    """The stderr handler of the ``hoseprint`` loggers: WARNING, INFO with one ``-v``,
    DEBUG with two, ERROR with ``-q`` (replacing one set up before)."""
    global _CONSOLE
    level = logging.ERROR if quiet else max(logging.DEBUG, logging.WARNING - 10 * verbose)
    if _CONSOLE is not None:
        _ROOT.removeHandler(_CONSOLE)
        _OURS.remove(_CONSOLE)
    _CONSOLE = logging.StreamHandler(sys.stderr)
    _CONSOLE.setFormatter(logging.Formatter("%(name)s %(levelname)s: %(message)s"))
    _CONSOLE.setLevel(level)
    _ROOT.addHandler(_CONSOLE)
    _OURS.append(_CONSOLE)
    _ROOT.propagate = False
    _update_level()


def _update_level() -> None:
    """The loggers' level: the lowest of the handlers set here (so that a record one of them
    takes is made at all)."""
    _ROOT.setLevel(min((h.level for h in _OURS), default=logging.WARNING))


def log_path(journal: Path) -> Path:
    """The run's log file: the journal's name with ``.log`` (``journal.log``)."""
    return journal.with_suffix(".log")


@contextmanager
def journal_log(journal: Path) -> Iterator[Path]:
    """Log INFO and above into :func:`log_path` of ``journal`` while the block runs."""
    path = log_path(journal)
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setFormatter(logging.Formatter(FORMAT))
    handler.setLevel(logging.INFO)
    _ROOT.addHandler(handler)
    _OURS.append(handler)
    _update_level()
    try:
        yield path
    finally:
        _ROOT.removeHandler(handler)
        _OURS.remove(handler)
        handler.close()
        _update_level()


def quiet(args: argparse.Namespace) -> bool:
    """``-q`` was given."""
    return bool(getattr(args, "quiet", False))


def say(args: argparse.Namespace, text: str) -> None:
    """A line for the operator on stderr (not with ``-q``)."""
    if not quiet(args):
        print(text, file=sys.stderr, flush=True)
