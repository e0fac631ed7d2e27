"""The link a ``--port`` names: the in-process sim, the firmware in simavr, or a serial device."""

from __future__ import annotations

from typing import Any

from hoseprint.drive.link import Link
from hoseprint.robot import Robot

__all__ = ["open_link"]


def open_link(port: str, robot: Robot, speedup: float | str = 1.0,
              plant: Any = "ideal", plant_robot: Robot | None = None) -> Link:
    """The link named by ``--port``: ``"sim"`` (an in-process board for ``robot``, running
    ``speedup`` × real time, ``"max"``: as fast as it can, with the ``plant`` ``"ideal"``,
    ``"twin"`` or ``"dynamic"`` of :class:`~hoseprint.drive.sim.board.SimBoard`, or a
    :class:`~hoseprint.drive.sim.hose.PlantSpec`; ``plant_robot``: the simulated machine's
    own robot, see ``SimBoard``), ``"simavr"`` (the firmware's ELF in simavr, real time) or a
    serial device path."""
    if (plant_robot is not None or getattr(plant, "robot", None) is not None) and port != "sim":
        from hoseprint.drive.link import LinkError

        raise LinkError(f"a plant robot is only simulated with port 'sim', got port {port!r}")
    if port == "sim":
        from hoseprint.drive.sim.board import SimBoard, SimLink

        return SimLink(SimBoard(robot, plant=plant, plant_robot=plant_robot), speedup=speedup)
    if port == "simavr":
        from hoseprint.drive.mapping import DriveMap
        from hoseprint.drive.sim.simavr import SimavrLink

        return SimavrLink(platform=DriveMap.from_robot(robot).platform)
    from hoseprint.drive.link import SerialLink

    return SerialLink(port)
