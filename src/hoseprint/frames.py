"""Batched rotations and homogeneous transforms (batch axes first, rank kept).

Naming: ``base2tip`` is the pose of the tip frame expressed in the base frame, so that
``p_in_base = base2tip @ p_in_tip`` (see ``docs/conventions.md``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

R_WB: NDArray[np.float64] = np.diag([1.0, -1.0, -1.0])
"""Orientation of the hose base frame B in the world frame W: the hose hangs down, so
``x_B = x_W``, ``y_B = -y_W``, ``z_B = -z_W`` (a rotation by pi about ``x_W``; see
``docs/conventions.md``). Being diagonal and its own inverse, it is also ``R_BW``."""
R_WB.flags.writeable = False

__all__ = [
    "R_WB",
    "axis_angle_rad",
    "section_rotation",
    "transform",
]


def section_rotation(
    cos_theta: NDArray[np.float64],
    sin_theta: NDArray[np.float64],
    cos_phi: NDArray[np.float64],
    sin_phi: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``Rz(phi) · Ry(theta) · Rz(-phi)`` from the sines and cosines, shape ``(..., 3, 3)``.

    Written out element by element (no matrix products), so a batch costs a few ufunc calls.
    """
    c1 = cos_theta - 1.0
    cc = cos_phi * cos_phi
    ss = sin_phi * sin_phi
    cs = cos_phi * sin_phi * c1
    out = np.empty(np.broadcast(cos_theta, cos_phi).shape + (3, 3))
    out[..., 0, 0] = 1.0 + cc * c1
    out[..., 0, 1] = cs
    out[..., 0, 2] = cos_phi * sin_theta
    out[..., 1, 0] = cs
    out[..., 1, 1] = 1.0 + ss * c1
    out[..., 1, 2] = sin_phi * sin_theta
    out[..., 2, 0] = -cos_phi * sin_theta
    out[..., 2, 1] = -sin_phi * sin_theta
    out[..., 2, 2] = cos_theta
    return out


def transform(rotation: ArrayLike, translation: ArrayLike) -> NDArray[np.float64]:
    """Homogeneous transforms ``(..., 4, 4)`` from rotations ``(..., 3, 3)`` and ``(..., 3)``."""
    r = np.asarray(rotation, dtype=np.float64)
    p = np.asarray(translation, dtype=np.float64)
    shape = np.broadcast_shapes(r.shape[:-2], p.shape[:-1])
    out = np.zeros(shape + (4, 4))
    out[..., :3, :3] = r
    out[..., :3, 3] = p
    out[..., 3, 3] = 1.0
    return out


def axis_angle_rad(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Angle between direction vectors ``a`` and ``b`` (any length), rad, shape ``(...)``.

    ``atan2(|a x b|, a . b)``: exact at 0 and pi, where ``arccos`` of the dot product loses
    half its digits. ``a`` and ``b`` broadcast, ``(..., 3)``, in one and the same frame.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))
