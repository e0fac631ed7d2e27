"""The mechanics twin: static equilibrium of the tendon-driven hose under gravity.

>>> from hoseprint import Robot, Twin
>>> twin = Twin(Robot.prototype(), gravity_mps2=(9.81, 0.0, 0.0))  # horizontal mount
>>> result = twin.solve(tensions_n=[0.0] * 6)
>>> bool(result.converged), bool(result.tip_position_m[0] > 0.1)  # sags along gravity
(True, True)
"""

from __future__ import annotations

from hoseprint.twin.result import (
    TendonThroughHoseError,
    TwinConvergenceError,
    TwinResult,
    UnreachableError,
)
from hoseprint.twin.solver import FILL_DIAMETER_M, Twin

__all__ = [
    "FILL_DIAMETER_M",
    "TendonThroughHoseError",
    "Twin",
    "TwinConvergenceError",
    "TwinResult",
    "UnreachableError",
]
