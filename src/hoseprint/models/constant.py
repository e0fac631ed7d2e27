"""Constant-curvature kinematics (Webster & Jones, 2010).

Each section bends along a circular arc: curvature ``theta / L`` everywhere. In the bending
plane the arc ends at ``(x, z) = L ((1 - cos theta) / theta, sin theta / theta)``, written
here with ``sinc`` so that ``theta = 0`` is exact. Tendon ``i`` at azimuth ``beta_i`` and
offset ``d`` has length ``L - theta d cos(beta_i - phi)`` in each section it runs through.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from hoseprint._types import F64
from hoseprint.models._series import horner
from hoseprint.models.base import KinematicModel

__all__ = ["ConstantCurvature"]

_SMALL = 1e-2
# d/dtheta of (1 - cos t)/t and of sin(t)/t as series in t (lowest order first)
_DX = (0.5, 0.0, -1.0 / 8.0, 0.0, 1.0 / 144.0, 0.0, -1.0 / 5760.0)
_DZ = (0.0, -1.0 / 3.0, 0.0, 1.0 / 30.0, 0.0, -1.0 / 840.0, 0.0, 1.0 / 45360.0)


class ConstantCurvature(KinematicModel):
    """Constant curvature in every section (gain 1 on the tendon displacement).

    Examples
    --------
    >>> import numpy as np
    >>> from hoseprint import Robot, model
    >>> cc = model("constant", Robot.prototype())
    >>> straight = np.zeros((2, 2))
    >>> cc.tip_pose(straight)[:3, 3]
    array([0. , 0. , 1.4])
    """

    name: ClassVar[str] = "constant"

    def planar(self, theta: F64, sigma: F64) -> tuple[F64, F64, F64]:
        a = np.asarray(theta) * np.asarray(sigma)
        half = np.sinc(a / (2.0 * np.pi))  # sin(a/2) / (a/2)
        x = sigma * (0.5 * a) * half * half  # sigma (1 - cos a) / a
        z = sigma * np.sinc(a / np.pi)  # sigma sin(a) / a
        return x, z, a

    def planar_tip(self, theta: F64) -> tuple[F64, F64]:
        half = np.sinc(theta / (2.0 * np.pi))
        return 0.5 * theta * half * half, np.sinc(theta / np.pi)

    def planar_tip_derivative(self, theta: F64) -> tuple[F64, F64]:
        theta = np.asarray(theta, dtype=np.float64)
        small = theta < _SMALL
        t = np.where(small, 1.0, theta)
        ct, st = np.cos(t), np.sin(t)
        sh = np.sin(0.5 * t)
        dx = (t * st - 2.0 * sh * sh) / (t * t)  # 1 - cos t without its cancellation
        dz = (t * ct - st) / (t * t)
        return (
            np.where(small, horner(theta, _DX), dx),
            np.where(small, horner(theta, _DZ), dz),
        )
