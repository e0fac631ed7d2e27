"""How far a model's predicted nozzle poses are from measured ones (fit and held-out sets).

See ``docs/calibration.md`` ("The fit"). Angles are exact (``atan2(|a x b|, a . b)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hoseprint._types import F64
from hoseprint.calibrate.measurements import MeasurementFileError, Measurements
from hoseprint.frames import axis_angle_rad
from hoseprint.models.base import KinematicModel
from hoseprint.robot import Robot

__all__ = ["PredictionErrors", "prediction_errors"]


@dataclass(frozen=True)
class PredictionErrors:
    """How far a model's predicted nozzle poses are from the measured ones.

    Attributes
    ----------
    position_m
        Distance between predicted and measured nozzle position per sample, m, ``(N,)``;
        None when the measurements have no positions.
    axis_rad
        Angle between predicted and measured nozzle axis per sample, rad, ``(N,)``; None when
        the measurements have no axes.
    """

    position_m: F64 | None
    axis_rad: F64 | None

    @property
    def rms_position_m(self) -> float | None:
        """Root-mean-square position error, m (None without positions)."""
        return None if self.position_m is None else float(np.sqrt(np.mean(self.position_m**2)))

    @property
    def rms_axis_rad(self) -> float | None:
        """Root-mean-square axis angle error, rad (None without axes)."""
        return None if self.axis_rad is None else float(np.sqrt(np.mean(self.axis_rad**2)))

    def to_dict(self) -> dict[str, float | None]:
        """RMS and largest errors (m, deg) as plain floats."""
        def mx(a: F64 | None) -> float | None:
            return None if a is None else float(np.max(a))

        rms_ax = self.rms_axis_rad
        max_ax = mx(self.axis_rad)
        return {
            "rms_position_m": self.rms_position_m,
            "max_position_m": mx(self.position_m),
            "rms_axis_deg": None if rms_ax is None else math.degrees(rms_ax),
            "max_axis_deg": None if max_ax is None else math.degrees(max_ax),
        }


def _predict(model: KinematicModel, lengths_m: F64) -> F64:
    """Nozzle poses ``(N, 4, 4)`` for commanded lengths (least-squares shape, any residual)."""
    shape = model.shape_from_tendon_lengths(lengths_m, tol_m=np.inf).shape
    return model.tip_pose(shape)


def prediction_errors(model: KinematicModel, measurements: Measurements) -> PredictionErrors:
    """Errors of ``model`` (any registered model) on ``measurements``.

    The model maps each row's commanded lengths to a shape (least squares, so slack or
    stretched sets are accepted) and the shape to a nozzle pose in B.
    """
    _check_tendons(model.robot, measurements)
    pose = _predict(model, measurements.lengths_m)
    pos = axis = None
    if measurements.tip_position_m is not None:
        pos = np.linalg.norm(pose[:, :3, 3] - measurements.tip_position_m, axis=-1)
    if measurements.tip_axis is not None:
        axis = axis_angle_rad(pose[:, :3, 2], measurements.tip_axis)
    return PredictionErrors(pos, axis)


def _check_tendons(robot: Robot, measurements: Measurements) -> None:
    if measurements.n_tendons != robot.n_tendons:
        raise MeasurementFileError(
            f"measurements have {measurements.n_tendons} tendon-length columns, the robot "
            f"{robot.name!r} has {robot.n_tendons} tendons"
        )
