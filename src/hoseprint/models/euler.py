"""The paper's Euler-curve (clothoid) kinematics, eqs. (1)–(20), exactly as published.

Curvature grows linearly along each section, ``k = 2 a^2 s``, so the tangent angle is
``theta(s) = (a s)^2`` with ``a = sqrt(theta) / L`` (eq. 3). The backbone in the bending plane
is, with ``sigma = s / L`` and the Fresnel integrals ``S``, ``C`` of ``scipy.special.fresnel``
(argument convention ``pi t^2 / 2``)::

    x(sigma) = L sqrt(pi / (2 theta)) S(sigma sqrt(2 theta / pi))
    z(sigma) = L sqrt(pi / (2 theta)) C(sigma sqrt(2 theta / pi))

and, for ``theta`` below 1e-2, the power series of the same integrals (exact at 0).

The tendon lengths are eqs. (14)–(19): ``l_i = sum_k [L_k - 2 theta_k d_k cos(beta_i - phi_k)]``
— the published factor 2, kept on purpose (see ``docs/models.md``: geometry alone gives 1).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from scipy.special import fresnel

from hoseprint._types import F64
from hoseprint.models._series import fresnel_cos_coeffs, fresnel_sin_coeffs, horner
from hoseprint.models.base import KinematicModel

__all__ = ["EulerCurve"]

_SMALL = 1e-2
_SIN = fresnel_sin_coeffs(6)
_COS = fresnel_cos_coeffs(6)
# derivatives of the series above, in powers of theta (lowest order first)
_DSIN = tuple(c * (2 * k + 1) for k, c in enumerate(_SIN))  # in theta^(2k)
_DCOS = tuple(c * (2 * k) for k, c in enumerate(_COS))[1:]  # in theta^(2k-1)


class EulerCurve(KinematicModel):
    """Euler-curve variable curvature with the paper's tendon equations (gain 2).

    Examples
    --------
    >>> import numpy as np
    >>> from hoseprint import Robot, model
    >>> euler = model("euler", Robot.prototype())
    >>> shape = np.array([[0.0, 0.0], [np.pi / 2, np.pi / 3]])  # the paper's Fig. 6
    >>> np.round(euler.tendon_lengths(shape), 4)
    array([0.7   , 0.7   , 0.7   , 1.2272, 1.4864, 1.4864])
    """

    name: ClassVar[str] = "euler"

    def section_gains(self) -> F64:
        return np.full(self.robot.n_sections, 2.0)

    def planar(self, theta: F64, sigma: F64) -> tuple[F64, F64, F64]:
        theta = np.asarray(theta, dtype=np.float64)
        sigma = np.asarray(sigma, dtype=np.float64)
        theta, sigma = np.broadcast_arrays(theta, sigma)
        small = theta < _SMALL
        t = np.where(small, 1.0, theta)
        k = np.sqrt(2.0 * t / np.pi)
        s_int, c_int = fresnel(sigma * k)
        x = s_int / k
        z = c_int / k
        if small.any():
            # int_0^sigma sin(theta u^2) du = sigma * X(theta sigma^2), same for cos
            a = theta * sigma * sigma
            x = np.where(small, sigma * a * horner(a * a, _SIN), x)
            z = np.where(small, sigma * horner(a * a, _COS), z)
        return x, z, theta * sigma * sigma

    def planar_tip(self, theta: F64) -> tuple[F64, F64]:
        theta = np.asarray(theta, dtype=np.float64)
        small = theta < _SMALL
        t = np.where(small, 1.0, theta)
        k = np.sqrt(2.0 * t / np.pi)
        s_int, c_int = fresnel(k)
        x = s_int / k
        z = c_int / k
        if small.any():
            t2 = theta * theta
            x = np.where(small, theta * horner(t2, _SIN), x)
            z = np.where(small, horner(t2, _COS), z)
        return x, z

    def planar_tip_derivative(self, theta: F64) -> tuple[F64, F64]:
        # By parts: d/dth int_0^1 sin(th t^2) dt = (sin th - X) / (2 th),
        #           d/dth int_0^1 cos(th t^2) dt = (cos th - Z) / (2 th).
        theta = np.asarray(theta, dtype=np.float64)
        small = theta < 0.1
        t = np.where(small, 1.0, theta)
        x, z = self.planar_tip(t)
        dx = (np.sin(t) - x) / (2.0 * t)
        dz = (np.cos(t) - z) / (2.0 * t)
        t2 = theta * theta
        return (
            np.where(small, horner(t2, _DSIN), dx),
            np.where(small, theta * horner(t2, _DCOS), dz),
        )
