"""The as-printed record: where the twin puts the nozzle at the measured tendon lengths.

Batched (one warm-started twin solve per applied set-point, a batch per journal flush),
off the streaming loop's per-frame path. ``docs/runner.md``, "As-printed record".
"""

from __future__ import annotations

import time

import numpy as np

from hoseprint._types import F64
from hoseprint.drive.mapping import DriveMap
from hoseprint.frames import R_WB
from hoseprint.robot import Robot
from hoseprint.twin import Twin, TwinResult, TwinUnreachableError

__all__ = ["PrintedTracker"]


class PrintedTracker:
    """The twin (warm-started from one batch to the next) at measured lengths.

    Parameters
    ----------
    robot
        The robot the board is configured for: the measured lengths are its encoder counts
        through its ``[drive]`` mapping.
    twin
        The twin to solve (default: ``plant``'s, else ``robot``'s).
    plant
        The hose itself when it differs from ``robot`` (the sim's ``plant_robot``): the
        encoders' counts are mapped to *its* tendon lengths (its zeros, capstans) and its twin
        says where the nozzle went.
    """

    def __init__(self, robot: Robot, twin: Twin | None = None,
                 plant: Robot | None = None) -> None:
        self.twin = twin if twin is not None else Twin(plant if plant is not None else robot)
        self._convert = None
        if plant is not None:
            a, b = DriveMap.from_robot(robot), DriveMap.from_robot(plant)
            # counts = z_a + (L − L0_a) / (s_a m_a);  L_plant = L0_b + (counts − z_b) s_b m_b
            self._convert = (a, b)
        self._warm: TwinResult | None = None
        self.time_s = 0.0
        self.solves = 0
        self.failures = 0

    def nozzle_w(self, measured_m: F64, platform_w: F64) -> F64:
        """``(B, 3)`` nozzle positions in W, m, for measured lengths ``(B, n)`` and the
        platform positions ``(B, 3)``; NaN where the twin finds no equilibrium."""
        t0 = time.perf_counter()
        if self._convert is not None:
            a, b = self._convert
            counts = a.zero_counts + (np.asarray(measured_m) - a.straight_m) / (
                a.direction * a.metres_per_count)
            measured_m = b.straight_m + (counts - b.zero_counts) * (b.direction
                                                                    * b.metres_per_count)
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
