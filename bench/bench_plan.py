"""Benchmark: planning a cylinder (circle R = 0.2 m, 0.05 m/s, 50 Hz) against its layer count.

Plain script, prints a table: layers, set-points, waypoints (IK targets), time of
``hoseprint.plan.program.plan`` (waypoints, batched task-space IK, timing within the drive's
limits, sampling, final check, summary; best of ``REPEAT``), microseconds per set-point, and
the time to write ``program.csv`` (text formatting, once). A least-squares line through the
planning times shows how the cost grows with the number of set-points.

Run: ``.venv/bin/python bench/bench_plan.py``
"""

from __future__ import annotations

import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hoseprint.plan.job import job_from_dict
from hoseprint.plan.program import plan, write_program

LAYERS = (5, 10, 25, 50, 100, 200)
REPEAT = 3


def cylinder_job(layers: int):
    return job_from_dict(
        {
            "robot": "prototype",
            "model": "euler",
            "mount": {"kind": "vertical-axis", "base_m": [0.0, 0.0, 2.0],
                      "z_range_m": [1.2, 4.5]},
            "path": {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
            "layers": {"count": layers, "height_m": 0.015},
            "process": {"bead_width_m": 0.05, "bead_height_m": 0.015, "speed_mps": 0.05,
                        "rate_hz": 50},
        },
        source=f"cylinder-{layers}",
    )


def _plot(m: np.ndarray, t: np.ndarray, slope: float, intercept: float, path: Path) -> None:
    """Planning time against set-points with the least-squares line (the 'curve')."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(m, t, "o", label="plan() time, best of 3")
    grid = np.linspace(0, m.max() * 1.05, 50)
    ax.plot(grid, slope * grid + intercept, "-",
            label=f"t = {intercept:.3f} s + {slope * 1e6:.2f} µs × set-points")
    ax.axhline(2.0, color="tab:red", ls=":", label="target: 2 s at ≥ 10⁵ set-points")
    ax.set_xlabel("set-points (50 Hz)")
    ax.set_ylabel("planning time (s)")
    ax.set_title("planning a cylinder: cost against program size")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.processor()}")
    plan(cylinder_job(2))  # warm up (imports, compiled kernels)
    rows = []
    print(f"{'layers':>6} {'set-points':>10} {'waypoints':>9} {'plan s':>8} {'us/pt':>7} "
          f"{'write s':>8}")
    for n in LAYERS:
        job = cylinder_job(n)
        best = np.inf
        result = None
        for _ in range(REPEAT):
            t0 = time.perf_counter()
            result = plan(job)
            best = min(best, time.perf_counter() - t0)
        assert result is not None
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            write_program(result.program, Path(tmp) / "program.csv")
            write_s = time.perf_counter() - t0
        m = result.program.n_setpoints
        rows.append((n, m, best))
        print(f"{n:>6} {m:>10} {result.toolpath.n_points:>9} {best:>8.3f} "
              f"{best / m * 1e6:>7.2f} {write_s:>8.3f}")
    m = np.array([r[1] for r in rows], dtype=float)
    t = np.array([r[2] for r in rows])
    slope, intercept = np.polyfit(m, t, 1)
    fit = slope * m + intercept
    r2 = 1.0 - np.sum((t - fit) ** 2) / np.sum((t - t.mean()) ** 2)
    print(f"linear fit: t = {intercept:.3f} s + {slope * 1e6:.2f} us x set-points (R^2 = {r2:.4f})")
    figure = Path(__file__).resolve().parents[1] / "docs" / "figures" / "bench_plan.png"
    _plot(m, t, slope, intercept, figure)
    print(f"figure: {figure}")
    at_100 = next(r for r in rows if r[0] == 100)
    verdict = "meets" if at_100[2] <= 2.0 and at_100[1] >= 1e5 else "MISSES"
    print(f"100 layers: {at_100[1]} set-points in {at_100[2]:.3f} s -> {verdict} the "
          "<= 2 s target for >= 1e5 set-points")


if __name__ == "__main__":
    sys.exit(main())
