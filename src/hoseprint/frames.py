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
    "compose",
    "rot_y",
    "rot_z",
    "section_rotation",
    "transform",
]


def rot_z(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Rotation about ``z`` by ``angle_rad``, shape ``(..., 3, 3)``."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape(a.shape + (3, 3))


def rot_y(angle_rad: ArrayLike) -> NDArray[np.float64]:
    """Rotation about ``y`` by ``angle_rad``, shape ``(..., 3, 3)``."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape(a.shape + (3, 3))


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


def compose(
    r_a2b: NDArray[np.float64],
    p_a2b: NDArray[np.float64],
    r_b2c: NDArray[np.float64],
    p_b2c: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Chain two rigid transforms given as rotation ``(..., 3, 3)`` and translation ``(..., 3)``.

    Returns the rotation and translation of ``c`` in ``a``: ``R = R_ab R_bc``,
    ``p = p_ab + R_ab p_bc``.
    """
    r = np.matmul(r_a2b, r_b2c)
    p = p_a2b + np.einsum("...ij,...j->...i", r_a2b, p_b2c)
    return r, p
