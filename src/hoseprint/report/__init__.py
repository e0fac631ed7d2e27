"""Reports of planned and executed print jobs: ``report.html``, ``report.json``, PNGs, MCAP.

:func:`write_job_report` writes the report of a plan folder (and its journal);
:func:`~hoseprint.report.runlog.write_run_mcap` writes a run as an MCAP file for Foxglove.
``docs/report.md``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hoseprint._types import Progress
from hoseprint.figures.report import FIGURES, draw_figures
from hoseprint.report.collect import ReportError, collect
from hoseprint.report.html import SECTIONS, render_html
from hoseprint.report.path_error import PathDeviation, distance_to_segments, path_error
from hoseprint.report.runlog import write_run_mcap
from hoseprint.robot import Robot

__all__ = [
    "JOURNAL_NAME",
    "SECTIONS",
    "JobReport",
    "PathDeviation",
    "ReportError",
    "default_journal",
    "distance_to_segments",
    "path_error",
    "write_job_report",
    "write_run_mcap",
]


@dataclass(frozen=True)
class JobReport:
    """What :func:`write_job_report` wrote.

    Attributes
    ----------
    html, json
        ``DIR/report.html`` and ``DIR/report.json``.
    figures
        The PNGs.
    mcap
        ``DIR/run.mcap`` or None.
    numbers
        The content of ``report.json``.
    elapsed_s
        Wall time of the report, s.
    """

    html: Path
    json: Path
    figures: tuple[Path, ...]
    mcap: Path | None
    numbers: dict[str, Any]
    elapsed_s: float

    def to_text(self) -> str:
        """A few lines: what was written, the path error."""
        n = self.numbers
        lines = [f"report of {n['job']!r} ({'executed' if n['executed'] else 'planned'})"]
        if n["path_error_rms_m"] is not None:
            lines.append(f"path error: RMS {1e3 * n['path_error_rms_m']:.3f} mm, max "
                         f"{1e3 * n['path_error_max_m']:.3f} mm")
        lines += [f"wrote {self.html}", f"wrote {self.json}"]
        if self.mcap is not None:
            lines.append(f"wrote {self.mcap}")
        return "\n".join(lines)


#: The journal's file name in a plan folder: ``hoseprint run``'s default journal, next to the
#: program.
JOURNAL_NAME = "journal.sqlite"


def default_journal(plan_dir: str | Path) -> Path | None:
    """``DIR/journal.sqlite`` when it exists, else None."""
    p = Path(plan_dir) / JOURNAL_NAME
    return p if p.is_file() else None


def write_job_report(plan_dir: str | Path, journal: str | Path | None = None, *,
                     robot: Robot | str | Path | None = None, mcap: bool = False,
                     progress: Progress | None = None) -> JobReport:
    """Write ``DIR/report.html``, ``DIR/report.json`` and the figures (and ``DIR/run.mcap``).

    Parameters
    ----------
    plan_dir
        The folder ``hoseprint plan`` wrote (``program.csv``, ``summary.json``).
    journal
        The run's journal; None: :func:`default_journal` (``DIR/journal.sqlite``) if it
        exists, else a planned job.
    robot
        The robot or its file (default: the one the plan's summary names).
    mcap
        Also write the run as ``DIR/run.mcap`` (needs a journal).
    progress
        Called as ``progress(step, fraction)``.

    Raises
    ------
    ReportError
        Not a plan folder, a journal of another program size, ``mcap`` without a journal.
    """
    t0 = time.perf_counter()
    out = Path(plan_dir)
    jpath = Path(journal) if journal is not None else default_journal(out)
    if mcap and jpath is None:
        raise ReportError(f"--mcap needs a journal: no {JOURNAL_NAME} in {out} "
                          "(give --journal)")
    data = collect(out, jpath, robot=robot, progress=progress)
    if progress is not None:
        progress("figures", 0.0)
    pngs = draw_figures(data, out)
    if progress is not None:
        progress("figures", 1.0)
    data.numbers["figures"] = sorted(pngs)
    (out / "report.json").write_text(json.dumps(data.numbers, indent=2, allow_nan=False),
                                     encoding="utf-8")
    page = render_html(data.numbers, {k: (FIGURES[k][0], p) for k, p in pngs.items()})
    (out / "report.html").write_text(page, encoding="utf-8")
    run = (write_run_mcap(jpath, out / "run.mcap", program=out / "program.csv",
                          robot=data.robot) if mcap else None)
    return JobReport(html=out / "report.html", json=out / "report.json",
                     figures=tuple(pngs.values()), mcap=run, numbers=data.numbers,
                     elapsed_s=time.perf_counter() - t0)
