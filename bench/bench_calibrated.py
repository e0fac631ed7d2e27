"""Speed of the calibrated model's FK against the closed-form models, and of one fit.

Run: ``.venv/bin/python bench/bench_calibrated.py`` (prints Markdown tables; one thread).
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[var] = "1"

import math  # noqa: E402
import timeit  # noqa: E402

import numpy as np  # noqa: E402

from hoseprint import Robot, model  # noqa: E402
from hoseprint.calibrate import Measurements, fit  # noqa: E402
from hoseprint.models import CalibratedModel  # noqa: E402


def best_of(fn, repeat: int = 5) -> float:
    """Smallest time of one call, s (timeit autorange, best of ``repeat``)."""
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    return min(timer.repeat(repeat=repeat, number=number)) / number


def main() -> None:
    robot = Robot.prototype()
    rng = np.random.default_rng(0)
    models = {
        "constant": model("constant", robot),
        "euler": model("euler", robot),
        "calibrated n=(0,0)": model("calibrated", robot),
        "calibrated n=(0.6,2.4)": CalibratedModel(robot, exponents=(0.6, 2.4), gains=(1.4, 1.8)),
    }
    print("| model | batch | tip_pose µs/call | µs/sample | backbone(20) µs/sample |")
    print("|---|---:|---:|---:|---:|")
    for batch in (1, 1000, 100_000):
        shapes = np.stack(
            [rng.uniform(0, 3, (batch, 2)), rng.uniform(-np.pi, np.pi, (batch, 2))], -1
        )
        if batch == 1:
            shapes = shapes[0]
        for name, m in models.items():
            t = best_of(lambda m=m, s=shapes: m.tip_pose(s))
            bb = "" if batch == 100_000 else (
                f"{1e6 * best_of(lambda m=m, s=shapes: m.backbone(s, 20)) / batch:.3f}"
            )
            print(f"| {name} | {batch} | {1e6 * t:.1f} | {1e6 * t / batch:.3f} | {bb} |")
    truth = CalibratedModel(robot, exponents=(0.6, 2.4), gains=(1.4, 1.8))
    shapes = np.stack([rng.uniform(0, np.pi / 2, (40, 2)), rng.uniform(-np.pi, np.pi, (40, 2))], -1)
    pose = truth.tip_pose(shapes)
    noise_p = rng.normal(0, 1e-3, (40, 3))
    axis = pose[:, :3, 2] + rng.normal(0, math.radians(0.5), (40, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    data = Measurements(truth.tendon_lengths(shapes), pose[:, :3, 3] + noise_p, axis)
    t = best_of(lambda: fit(robot, data), repeat=3)
    res = fit(robot, data)
    print()
    print("| fit | rows | parameters | time ms | residual evaluations |")
    print("|---|---:|---:|---:|---:|")
    print(f"| n, g per section (3 starts) | 40 | 4 | {1e3 * t:.1f} | {res.function_evaluations} |")


if __name__ == "__main__":
    main()
