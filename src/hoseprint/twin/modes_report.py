"""The hose's modes at a pose, as ``hoseprint modes`` prints them.

:func:`hose_modes` commands the pose the way the planner's twin programs do (the
constant-curvature tendon lengths of the shape minus ``pretension_m``, ``docs/planning.md``),
solves the twin's equilibrium there, linearises it (:func:`~hoseprint.twin.linear.linearise`)
and reports the lowest modes (:class:`ModesReport`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hoseprint._checks import finite_array, integer, nonnegative, vector
from hoseprint._types import F64
from hoseprint.models import model
from hoseprint.robot import Robot
from hoseprint.twin.linear import HoseModes, linearise
from hoseprint.twin.solver import Twin

__all__ = ["ModesReport", "hose_modes"]


@dataclass(frozen=True, eq=False)
class ModesReport:
    """The lowest modes of the hose at one pose and fill, with the equilibrium they are of.

    Attributes
    ----------
    robot_name, fill_density_kg_m3, tendons, servo, pretension_m, gravity_mps2
        What was asked (``tendons``/``servo``: :func:`~hoseprint.twin.linear.linearise`).
    shape_rad
        The commanded constant-curvature shape, ``(n_sections, 2)``.
    tendon_lengths_m, tensions_n
        The commanded lengths and the equilibrium's tensions, ``(n_tendons,)``.
    position_b, axis_b
        The nozzle at the equilibrium, in B.
    modes
        The modes (:class:`~hoseprint.twin.linear.HoseModes`), lowest first.
    damping_source
        Where their damping ratio comes from: the robot file's ``[hose] damping_source``
        (``"assumed"``, the default, or ``"ring-down"``), or ``"given"`` when the caller gave
        it.
    count
        How many of them the report shows.
    """

    robot_name: str
    fill_density_kg_m3: float
    tendons: str
    servo: str
    pretension_m: float
    gravity_mps2: F64
    shape_rad: F64
    tendon_lengths_m: F64
    tensions_n: F64
    position_b: F64
    axis_b: F64
    modes: HoseModes
    count: int
    damping_source: str = "assumed"

    @property
    def damping_assumed(self) -> bool:
        """True when the damping ratio is an assumed value, not identified or given."""
        return self.damping_source == "assumed"

    def to_dict(self, shapes: bool = False) -> dict[str, Any]:
        """JSON-ready: the set-up, the equilibrium and ``frequencies_hz`` (ascending),
        ``damping_ratios``, ``kinds``, ``nozzle_direction_b`` (and ``node_shapes``)."""
        return {
            "robot": self.robot_name,
            "fill_density_kg_m3": self.fill_density_kg_m3,
            "tendons": self.tendons,
            "servo": self.servo if self.tendons == "held" else None,
            "pretension_m": self.pretension_m,
            "gravity_mps2": self.gravity_mps2.tolist(),
            "shape_rad": self.shape_rad.tolist(),
            "tendon_lengths_m": self.tendon_lengths_m.tolist(),
            "tensions_n": self.tensions_n.tolist(),
            "position_b_m": self.position_b.tolist(),
            "axis_b": self.axis_b.tolist(),
            **self.modes.to_dict(shapes=shapes, count=self.count),
            "damping_source": self.damping_source,
            "damping_assumed": self.damping_assumed,
        }

    def to_text(self) -> str:
        """A table of the modes under a header naming the set-up."""
        fill = ("empty" if self.fill_density_kg_m3 == 0.0
                else f"full ({self.fill_density_kg_m3:g} kg/m³)")
        how = (f"held (servo {self.servo})" if self.tendons == "held"
               else "free (tensions held constant)")
        taut = [str(i + 1) for i, t in enumerate(self.tensions_n) if t > 0.0]
        lines = [
            f"modes of {self.robot_name}, {fill}, tendons {how}",
            "shape (theta, phi) per section, rad: "
            + "  ".join(f"({t:.4f}, {p:.4f})" for t, p in self.shape_rad),
            f"pretension {self.pretension_m * 1e3:g} mm; tensions, N: "
            + " ".join(f"{t:.0f}" for t in self.tensions_n)
            + f" (taut: {', '.join(taut) if taut else 'none'})",
            "damping ratio: " + _DAMPING_NOTES.get(self.damping_source, self.damping_source),
            "mode  frequency_hz  damping_ratio  kind      nozzle moves along (B)",
        ]
        m = self.modes
        for k in range(min(self.count, len(m))):
            d = m.nozzle_direction_b[k]
            lines.append(f"{k + 1:4d}  {m.frequencies_hz[k]:12.4f}  {m.damping_ratios[k]:13.4f}"
                         f"  {m.kinds[k]:8s}  [{d[0]:+.3f} {d[1]:+.3f} {d[2]:+.3f}]")
        return "\n".join(lines)


#: The text output's line on the damping, by its source.
_DAMPING_NOTES = {
    "assumed": "ASSUMED (the robot file's [hose] damping_ratio, not measured; identify it "
               "from a ring-down: hoseprint calibrate --model ringdown)",
    "ring-down": "identified from a ring-down (the robot file's [hose] damping_ratio)",
    "given": "given by the caller",
}


def hose_modes(
    robot: Robot,
    shape_rad: ArrayLike | None = None,
    *,
    fill_density_kg_m3: float = 0.0,
    tendons: str = "held",
    servo: str = "gains",
    pretension_m: float = 3e-3,
    gravity_mps2: ArrayLike = (0.0, 0.0, 9.81),
    count: int = 8,
    damping_ratio: float | None = None,
) -> ModesReport:
    """The lowest modes of ``robot``'s hose at a pose (module docstring).

    Parameters
    ----------
    robot
        The robot.
    shape_rad
        ``(theta, phi)`` per section, rad, ``(n_sections, 2)`` (default: straight).
    fill_density_kg_m3
        Mortar in the bore, kg/m³ (0: empty).
    tendons, servo
        :func:`~hoseprint.twin.linear.linearise`'s choices (default: held by the drives'
        gains).
    pretension_m
        Subtracted from every commanded length, m (default 3 mm: the planner's ``[twin]``
        default).
    gravity_mps2
        Gravity in B (default: hanging, ``(0, 0, 9.81)``).
    count
        Modes to report, ``>= 1``.
    damping_ratio
        Modal damping ratio (default: the robot's ``[hose] damping_ratio``).
    """
    n = robot.n_sections
    shape = (np.zeros((n, 2)) if shape_rad is None
             else finite_array("shape_rad", shape_rad, shape=(n, 2)))
    if shape.shape != (n, 2):
        raise ValueError(f"shape_rad must have shape ({n}, 2), got {shape.shape}")
    pre = nonnegative("pretension_m", pretension_m)
    shown = integer("count", count, 1)
    gravity = vector("gravity_mps2", gravity_mps2, frame="the base frame B, m/s²")
    twin = Twin(robot, gravity, fill_density_kg_m3=fill_density_kg_m3)
    lengths = model("constant", robot).tendon_lengths(shape) - pre
    eq = twin.solve(lengths_m=lengths)
    lin = linearise(twin, eq, tendons=tendons, servo=servo, damping_ratio=damping_ratio)
    return ModesReport(
        robot_name=robot.name, fill_density_kg_m3=twin.fill_density_kg_m3, tendons=tendons,
        servo=servo, pretension_m=pre, gravity_mps2=gravity, shape_rad=shape,
        tendon_lengths_m=lengths, tensions_n=eq.tensions_n.copy(),
        position_b=eq.position_b.copy(), axis_b=eq.axis_b.copy(), modes=lin.modes,
        count=min(shown, len(lin.modes)),
        damping_source="given" if damping_ratio is not None else robot.hose.damping_source,
    )
