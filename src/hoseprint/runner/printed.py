"""The as-printed record: where the twin puts the nozzle at the measured tendon lengths.

Batched (one warm-started twin solve per applied set-point, a batch per journal flush),
off the streaming loop's per-frame path. ``docs/runner.md``, "As-printed record".
"""

from __future__ import annotations

import time

import numpy as np

from hoseprint._types import F64
from hoseprint.frames import R_WB
from hoseprint.robot import Robot
from hoseprint.twin import Twin, TwinResult, TwinUnreachableError

__all__ = ["PrintedTracker"]


class PrintedTracker:
    """The twin of ``robot`` (warm-started from one batch to the next) at measured lengths."""

    def __init__(self, robot: Robot, twin: Twin | None = None) -> None:
        self.twin = twin if twin is not None else Twin(robot)
        self._warm: TwinResult | None = None
        self.time_s = 0.0
        self.solves = 0
        self.failures = 0

    def nozzle_w(self, measured_m: F64, platform_w: F64) -> F64:
        """``(B, 3)`` nozzle positions in W, m, for measured lengths ``(B, n)`` and the
        platform positions ``(B, 3)``; NaN where the twin finds no equilibrium."""
        t0 = time.perf_counter()
        out = np.full((len(measured_m), 3), np.nan)
        for k in range(len(measured_m)):
            try:
                res = self.twin.solve(lengths_m=measured_m[k], warm_start=self._warm,
                                      raise_on_failure=False, raise_on_unreachable=False,
                                      closest=False)
            except TwinUnreachableError:
                self.failures += 1
                continue
            self.solves += 1
            if not bool(np.all(res.converged)):
                self.failures += 1
                continue
            self._warm = res
            out[k] = platform_w[k] + R_WB @ np.asarray(res.position_b, dtype=np.float64)
        self.time_s += time.perf_counter() - t0
        return out
