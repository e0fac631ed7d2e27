"""Kinematics benchmark: CC vs Euler IK and FK on 10^6 random shapes, one core.

Run: ``.venv/bin/python bench/bench_kinematics.py`` (results go in docs/benchmarks.md).
Threads are pinned to one before numpy loads, so the numbers are single-core.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[var] = "1"

import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import hoseprint as hp  # noqa: E402


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def median_call(fn, calls: int) -> float:
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter_ns()
        fn()
        times[i] = time.perf_counter_ns() - t0
    return float(np.median(times)) * 1e-9


def main(n: int = 1_000_000) -> None:
    rng = np.random.default_rng(0)
    shapes = np.stack([rng.uniform(0, 2.5, (n, 2)), rng.uniform(-np.pi, np.pi, (n, 2))], -1)
    one = shapes[0]
    robot = hp.Robot.prototype()
    models = {name: hp.model(name, robot) for name in ("constant", "euler")}
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"python {platform.python_version()}, numpy {np.__version__}; one thread")
    print(f"{n:,} random shapes, theta in [0, 2.5], phi in [-pi, pi]\n")
    rows = {}
    for name, m in models.items():
        m.tendon_lengths(shapes[:1000])
        m.tip_pose(shapes[:1000])
        ik = best_of(lambda m=m: m.tendon_lengths(shapes), 7)
        fk = best_of(lambda m=m: m.tip_pose(shapes), 3)
        single = median_call(lambda m=m: m.tendon_lengths(one), 20000)
        rows[name] = (ik, fk, single)
    print(f"{'model':<10}{'IK batch (ms)':>15}{'IK (M shapes/s)':>17}{'IK one (us)':>13}"
          f"{'FK batch (ms)':>15}{'FK (M/s)':>10}")
    for name, (ik, fk, single) in rows.items():
        print(f"{name:<10}{1e3 * ik:>15.1f}{n / ik / 1e6:>17.1f}{1e6 * single:>13.2f}"
              f"{1e3 * fk:>15.1f}{n / fk / 1e6:>10.2f}")
    ik_ratio = rows["euler"][0] / rows["constant"][0]
    fk_ratio = rows["euler"][1] / rows["constant"][1]
    print(f"\nEuler/CC IK time ratio: {ik_ratio:.3f} (target <= 1.1)")
    print(f"Euler/CC FK time ratio: {fk_ratio:.3f} (target <= 2)")


if __name__ == "__main__":
    main()
