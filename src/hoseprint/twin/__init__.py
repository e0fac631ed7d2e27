"""The mechanics twin: static equilibrium of the hose under gravity, and its inverse.

:class:`Twin` solves the equilibrium (``docs/twin.md``); :class:`TwinIK` finds the commanded
lengths whose equilibrium points the nozzle (``docs/twin_ik.md``).

>>> from hoseprint import Robot, Twin
>>> twin = Twin(Robot.prototype(), gravity_mps2=(9.81, 0.0, 0.0))  # horizontal mount
>>> result = twin.solve(tensions_n=[0.0] * 6)
>>> bool(result.converged), bool(result.position_b[0] > 0.1)  # sags along gravity
(True, True)
"""

from __future__ import annotations

from hoseprint.errors import UnreachableError  # the base every refusal subclasses
from hoseprint.twin.ik import REDUNDANCY, TwinIK
from hoseprint.twin.ik_result import TwinIKOptions, TwinIKResult, TwinIKUnreachableError
from hoseprint.twin.result import (
    TendonThroughHoseError,
    TwinConvergenceError,
    TwinResult,
    TwinUnreachableError,
)
from hoseprint.twin.solver import FILL_DIAMETER_M, Twin

__all__ = [
    "FILL_DIAMETER_M",
    "REDUNDANCY",
    "TendonThroughHoseError",
    "Twin",
    "TwinConvergenceError",
    "TwinIK",
    "TwinIKOptions",
    "TwinIKResult",
    "TwinIKUnreachableError",
    "TwinResult",
    "TwinUnreachableError",
    "UnreachableError",
]
