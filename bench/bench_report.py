"""Benchmark: the report of a cylinder (R = 0.2 m, 0.05 m/s, 50 Hz), planned and executed.

For each layer count the cylinder is planned (not timed), then ``write_job_report`` is
timed on the plan (planned), and again with a journal of the whole program (the real
writer, every printed point 2 mm out) plus ``--mcap``. The executed time is split into the
report and the MCAP file, the latter without and with the hose itself (``/hose`` and ``/tf``
at 10 Hz: the model at the measured lengths and the twin's equilibrium). One run per size:
the numbers are upper bounds on a shared machine.

Run: ``.venv/bin/python bench/bench_report.py`` (``--quick``: the 20-layer cylinder only).
"""

from __future__ import annotations

import hashlib
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hoseprint.figures.preview import preview_figures
from hoseprint.plan import plan_job
from hoseprint.plan.pipeline.job import job_from_dict
from hoseprint.plan.pipeline.programfile import iter_program
from hoseprint.report import write_job_report, write_run_mcap
from hoseprint.robot import Robot
from hoseprint.runner.journal import Journal, RunIdentity, rows_from_arrays

LAYERS = (20, 200)  # 25 600 and 256 000 set-points


def _journal(plan: Path) -> Path:
    program = plan / "program.csv"
    path = plan / "journal.sqlite"
    sha = hashlib.sha256(program.read_bytes()).hexdigest()
    with Journal.create(path, RunIdentity(sha, "00" * 32, "0.1.0", 6, str(program))) as j:
        j.event("start", host_time_s=1.7e9)
        row = 0
        for c in iter_program(program):
            m = c.n_setpoints
            u = c.nozzle_w[:, :2] / np.linalg.norm(c.nozzle_w[:, :2], axis=1, keepdims=True)
            printed = c.nozzle_w.copy()
            printed[:, :2] += 0.002 * u
            printed[~c.printing] = np.nan
            j.record(rows_from_arrays(
                np.arange(row, row + m), 6, t_s=c.t_s, host_time_s=1.7e9 + c.t_s,
                layer=c.layer, printing=c.printing, flow_lpm=c.flow_lpm,
                pressure_bar=3.0 + 0.2 * c.flow_lpm, commanded_m=c.tendon_lengths_m,
                measured_m=c.tendon_lengths_m, nozzle_w=c.nozzle_w, printed_w=printed,
                platform_z_m=c.platform_w[:, 2]))
            row += m
        j.event("done", host_time_s=1.7e9 + float(c.t_s[-1]))
    return path


def main() -> None:
    layers = LAYERS[:1] if "--quick" in sys.argv else LAYERS
    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(f"{'layers':>6} {'set-points':>10} {'planned (s)':>12} {'executed (s)':>13} "
          f"{'mcap (s)':>9} {'run.mcap (MB)':>14} {'+hose (s)':>10} {'(MB)':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in layers:
            plan = Path(tmp) / f"cyl{n}"
            summary = plan_job(job_from_dict({
                "robot": "prototype", "model": "euler",
                "mount": {"kind": "vertical-axis", "base_m": [0.0, 0.0, 2.0],
                          "z_range_m": [1.2, 10.0]},
                "path": {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
                "layers": {"count": n, "height_m": 0.015},
                "process": {"bead_width_m": 0.05, "bead_height_m": 0.015, "speed_mps": 0.05,
                            "rate_hz": 50},
                "material": {"open_time_s": 1200}}, source=f"cylinder-{n}"), plan,
                preview=preview_figures)
            t0 = time.perf_counter()
            write_job_report(plan)
            planned = time.perf_counter() - t0
            journal = _journal(plan)
            t0 = time.perf_counter()
            write_job_report(plan, journal)
            executed = time.perf_counter() - t0
            t0 = time.perf_counter()
            out = write_run_mcap(journal, plan / "run.mcap", program=plan / "program.csv")
            mcap = time.perf_counter() - t0
            size = out.stat().st_size / 1e6
            t0 = time.perf_counter()
            out = write_run_mcap(journal, plan / "run.mcap", program=plan / "program.csv",
                                 robot=Robot.prototype())
            hose = time.perf_counter() - t0
            print(f"{n:>6} {summary.n_setpoints:>10} {planned:>12.1f} {executed:>13.1f} "
                  f"{mcap:>9.1f} {size:>14.1f} {hose:>10.1f} {out.stat().st_size / 1e6:>6.1f}",
                  flush=True)


if __name__ == "__main__":
    main()
