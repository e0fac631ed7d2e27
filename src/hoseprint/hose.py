"""The hose's cross-section and damping: the robot file's optional ``[hose]`` table
(``docs/robot.md``), one for every section (the per-section mass and stiffnesses are in
:class:`~hoseprint.robot.Section`)."""

from __future__ import annotations

from dataclasses import dataclass

from hoseprint import _checks
from hoseprint.errors import HoseprintError

__all__ = ["DAMPING_SOURCES", "Hose", "HoseError"]

#: Where a ``[hose] damping_ratio`` comes from: ``"assumed"`` (the default: a value written
#: in, not measured) or ``"ring-down"`` (identified by ``hoseprint calibrate --model ringdown``).
DAMPING_SOURCES = ("assumed", "ring-down")


class HoseError(HoseprintError):
    """A bad ``[hose]`` value; the message names the key, the value and what is allowed (a
    robot file re-raises it as a :class:`~hoseprint.robot.RobotFileError` naming the file)."""


@dataclass(frozen=True)
class Hose:
    """The hose's cross-section and damping, one for every section (the ``[hose]`` table).

    Optional in a robot file; a file without it loads with these defaults, and
    :meth:`Robot.to_dict` writes the table only when a value differs from them.

    Parameters
    ----------
    bore_diameter_m
        Inner diameter, m: the mortar column a filled hose carries (default 0.0508, the
        paper's 2" hose).
    outer_diameter_m
        Outer diameter, m, ``> bore_diameter_m`` (default 0.068; assumed: the tendon offset
        ``d`` less a bearing offset). It sets the rotary inertia of the
        cross-sections in the hose's dynamics (``docs/dynamics.md``).
    damping_ratio
        Modal damping ratio of every vibration mode, ``[0, 1)`` (default 0.05; assumed: a
        reinforced rubber hose, to be identified from a ring-down).
    damping_source
        Where ``damping_ratio`` comes from, one of :data:`DAMPING_SOURCES` (default
        ``"assumed"``; ``hoseprint calibrate --model ringdown`` writes ``"ring-down"``).
        ``hoseprint modes`` says which.
    """

    bore_diameter_m: float = 0.0508
    outer_diameter_m: float = 0.068
    damping_ratio: float = 0.05
    damping_source: str = "assumed"

    def __post_init__(self) -> None:
        bore = _checks.positive("hose: bore_diameter_m", self.bore_diameter_m, error=HoseError)
        outer = _checks.positive("hose: outer_diameter_m", self.outer_diameter_m,
                                 error=HoseError)
        if not outer > bore:
            raise HoseError(
                f"hose: outer_diameter_m must be > bore_diameter_m ({bore!r}), got {outer!r}"
            )
        zeta = _checks.in_range("hose: damping_ratio", self.damping_ratio, 0.0, 1.0,
                                high_open=True, error=HoseError)
        _checks.one_of("hose: damping_source", self.damping_source, DAMPING_SOURCES,
                       error=HoseError)
        for key, v in (("bore_diameter_m", bore), ("outer_diameter_m", outer),
                       ("damping_ratio", zeta)):
            object.__setattr__(self, key, v)
