"""Compiled kernels for the batched actuator-space IK (numba).

The IK of every model is ``l = l0 + u @ M_u + v @ M_v`` with ``(u, v) = theta (cos phi,
sin phi)`` per section. numpy spends most of its time in ``cos``/``sin`` (scalar libm here), so
the bending vectors are computed here with a branch-free ``sincos`` (the fdlibm kernels after
a Cody–Waite reduction by pi/2, < 1 ulp) that LLVM vectorises, written as rows of a
``(2K + 1, N)`` matrix whose last row is ones; one BLAS product with ``[M_u; M_v; l0]`` then
gives all lengths.

Inputs that need care (NaN, inf, theta < 0, |phi| > 2^19 pi/2 where the reduction loses
digits) are flagged and the caller falls back to the numpy path, which checks and reports.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# fdlibm __kernel_sin / __kernel_cos coefficients
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
# pi/2 split in three (fdlibm's pio2_1, pio2_2, pio2_3): q * pio2_1 is exact for |q| < 2^20
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_INV_PIO2 = 6.36619772367581382433e-01
_MAX_PHI = 8.0e5  # |phi| beyond this: let numpy's libm do the reduction


@njit(cache=True, nogil=True, inline="always")
def _sincos(x):  # pragma: no cover - compiled
    """(sin x, cos x) for |x| <= _MAX_PHI, branch-free (fdlibm kernels, < 1 ulp)."""
    q = np.floor(x * _INV_PIO2 + 0.5)
    r = ((x - q * _PIO2_1) - q * _PIO2_2) - q * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (
        _C5 + z * _C6))))))
    n = np.int64(q) & 3
    swap = (n & 1) == 1
    sin_x = c if swap else s
    cos_x = s if swap else c
    sin_x = -sin_x if (n & 2) == 2 else sin_x
    cos_x = -cos_x if ((n + 1) & 2) == 2 else cos_x
    return sin_x, cos_x


@njit(cache=True, nogil=True)
def fill_bending_vectors(shape, y):  # pragma: no cover - compiled
    """Rows ``y[k] = theta_k cos phi_k`` and ``y[K + k] = theta_k sin phi_k``.

    ``shape`` is (N, K, 2), ``y`` at least (2K, N). Returns the number of entries that need
    the checked path (NaN, inf, theta < 0, |phi| > _MAX_PHI); ``y`` is then incomplete.
    """
    n = shape.shape[0]
    n_sections = shape.shape[1]
    bad = 0
    for k in range(n_sections):
        for j in range(n):
            t = shape[j, k, 0]
            x = shape[j, k, 1]
            ok = (t >= 0.0) & (t < np.inf) & (abs(x) <= _MAX_PHI)  # False for NaN
            bad += 0 if ok else 1
            sin_x, cos_x = _sincos(x if ok else 0.0)
            y[k, j] = t * cos_x
            y[n_sections + k, j] = t * sin_x
    return bad
