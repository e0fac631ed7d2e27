"""Running a planned print on a board: the job runner and its journal (``docs/runner.md``)."""

from hoseprint.runner.journal import (
    AppliedRows,
    Event,
    JobIdentity,
    Journal,
    JournalData,
    JournalError,
    JournalMismatchError,
    read_journal,
)

__all__ = [
    "AppliedRows",
    "Event",
    "JobIdentity",
    "Journal",
    "JournalData",
    "JournalError",
    "JournalMismatchError",
    "read_journal",
]
