"""Power series used where a closed form reads ``0/0`` at ``theta = 0``."""

from __future__ import annotations

from math import factorial

import numpy as np
from numpy.typing import NDArray


def horner(t: NDArray[np.float64], coeffs: tuple[float, ...]) -> NDArray[np.float64]:
    """``sum_k coeffs[k] * t**k`` by Horner's rule (``coeffs`` lowest order first)."""
    out = np.full_like(t, coeffs[-1])
    for c in coeffs[-2::-1]:
        out = out * t + c
    return out


def fresnel_sin_coeffs(terms: int) -> tuple[float, ...]:
    """``int_0^1 sin(theta t^2) dt = theta * sum_k c_k theta^(2k)``: the ``c_k``."""
    return tuple((-1) ** k / (factorial(2 * k + 1) * (4 * k + 3)) for k in range(terms))


def fresnel_cos_coeffs(terms: int) -> tuple[float, ...]:
    """``int_0^1 cos(theta t^2) dt = sum_k c_k theta^(2k)``: the ``c_k``."""
    return tuple((-1) ** k / (factorial(2 * k) * (4 * k + 1)) for k in range(terms))
