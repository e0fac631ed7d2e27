"""The paper's shape-space sweep on the twin: the triangle it printed, the circle it meant.

:func:`shape_sweep_on_twin` runs the sweep (θ fixed on one section, φ over a turn) three
ways on the mechanics twin: open loop with the Euler and the constant-curvature tendon
lengths, and planned with ``model = "twin"`` so that the twin's nozzle follows the path the
kinematic model meant. ``docs/compensation.md``; the figure: ``docs/figures/make_fig8.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hoseprint._types import F64
from hoseprint.frames import R_WB
from hoseprint.models import model as get_model
from hoseprint.plan.pipeline.job import job_from_dict
from hoseprint.plan.pipeline.planner import plan
from hoseprint.plan.pipeline.summary import PlanSummary
from hoseprint.robot import Robot
from hoseprint.twin.solver import Twin

__all__ = ["SweepOnTwin", "radius_maxima", "shape_sweep_on_twin"]


@dataclass(frozen=True)
class SweepOnTwin:
    """The sweep's nozzle paths, relative to the platform, in W axes (m; ``z`` up).

    Attributes
    ----------
    phi_rad
        ``(n,)`` the commanded φ of the open-loop sweeps.
    open_loop
        Model name → ``(n, 3)``: the twin's nozzle at that model's tendon lengths (minus the
        pretension) for the sweep's shapes.
    meant
        ``(n, 3)``: the nozzle path the intent model (Euler, the paper's) predicts.
    planned
        ``(m, 3)``: the twin's nozzle at every set-point of the ``model = "twin"`` program
        of the same sweep (printing rows).
    planned_lengths_m
        ``(m, n_tendons)``: that program's lengths on those rows, m (as planned: the
        program is planned with ``[dynamics] following = "none"``, there is no drive).
    summary
        That plan's summary.
    """

    phi_rad: F64
    open_loop: dict[str, F64]
    meant: F64
    planned: F64
    planned_lengths_m: F64
    summary: PlanSummary


def radius_maxima(xy: F64) -> tuple[F64, F64]:
    """Local maxima of the radius along a closed path ``(n, 2)``: their azimuths (rad, in
    ``[0, 2π)``) and radii (m), in path order."""
    r = np.hypot(xy[:, 0], xy[:, 1])
    i = np.flatnonzero((r > np.roll(r, 1)) & (r >= np.roll(r, -1)))
    return np.mod(np.arctan2(xy[i, 1], xy[i, 0]), 2 * np.pi), r[i]


def shape_sweep_on_twin(
    *,
    theta_rad: float = np.pi / 2,
    section: int = 2,
    pretension_m: float = 1e-3,
    step_deg: float = 0.5,
    robot: Robot | None = None,
) -> SweepOnTwin:
    """The paper's sweep (Fig. 8) open loop on the twin and planned with the twin.

    Parameters
    ----------
    theta_rad
        Bending angle of the swept section, rad (the paper: π/2).
    section
        The swept section, 1-based (the paper: 2, the distal; the others straight).
    pretension_m
        Subtracted from every commanded length, m (open loop and planned alike).
    step_deg
        φ step, deg, of the open-loop sweeps and of the planned sweep's waypoints.
    robot
        The robot (default: the prototype); the hose hangs from a vertical-axis mount.

    Returns
    -------
    SweepOnTwin
    """
    robot = Robot.prototype() if robot is None else robot
    k = robot.n_sections
    twin = Twin(robot, gravity_mps2=R_WB.T @ np.array([0.0, 0.0, -9.81]))
    phi = np.radians(np.arange(0.0, 360.0, step_deg))
    shape = np.zeros((phi.size, k, 2))
    shape[:, section - 1, 0] = theta_rad
    shape[:, section - 1, 1] = phi
    open_loop = {}
    for name in ("euler", "constant"):
        lengths = get_model(name, robot).tendon_lengths(shape) - pretension_m
        res = twin.solve(lengths_m=lengths)
        open_loop[name] = res.position_b @ R_WB.T
    euler = get_model("euler", robot)
    meant = np.array([euler.tip_pose(s)[:3, 3] for s in shape]) @ R_WB.T
    job = job_from_dict({
        "name": "paper-sweep-twin", "robot": "prototype", "model": "twin",
        "mount": {"kind": "vertical-axis", "base_m": [0.0, 0.0, 1.6], "z_range_m": [1.0, 2.5]},
        "path": {"kind": "shape-sweep", "theta_rad": float(theta_rad), "section": section,
                 "step_deg": float(step_deg)},
        "layers": {"count": 1, "height_m": 0.015},
        "process": {"bead_width_m": 0.05, "bead_height_m": 0.015, "speed_mps": 0.05,
                    "rate_hz": 50},
        "material": {"preset": "paper", "open_time_s": 1200},
        # the empty hose, as the open-loop twins above (the paper's Fig. 8)
        "twin": {"pretension_m": float(pretension_m), "intent_model": "euler",
                 "fill_density_kg_m3": 0.0},
        # no drive here: the twin's nozzle at the lengths as planned, not shifted by a
        # board's predicted following error
        "dynamics": {"following": "none"},
    })
    p = plan(replace(job, robot=robot))
    rows = p.program.printing
    planned = (p.program.nozzle_w - p.program.platform_w)[rows]
    return SweepOnTwin(phi, open_loop, meant, planned, p.program.tendon_lengths_m[rows],
                       p.summary)
