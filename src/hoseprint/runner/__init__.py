"""Running a planned print on a board: the job runner and its journal (``docs/runner.md``)."""

from hoseprint.runner.check import ProgramCheckError, ProgramInfo, check_program
from hoseprint.runner.journal import (
    AppliedRows,
    Event,
    JobIdentity,
    Journal,
    JournalData,
    JournalError,
    JournalMismatchError,
    post_command,
    read_journal,
)
from hoseprint.runner.run import (
    Progress,
    RunControl,
    RunError,
    RunFaultError,
    RunOptions,
    RunSummary,
    run_job,
)

__all__ = [
    "AppliedRows",
    "Event",
    "JobIdentity",
    "Journal",
    "JournalData",
    "JournalError",
    "JournalMismatchError",
    "ProgramCheckError",
    "ProgramInfo",
    "Progress",
    "RunControl",
    "RunError",
    "RunFaultError",
    "RunOptions",
    "RunSummary",
    "check_program",
    "post_command",
    "read_journal",
    "run_job",
]
