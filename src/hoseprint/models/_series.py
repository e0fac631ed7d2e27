"""Power series used where a closed form reads ``0/0`` at ``theta = 0``."""

from __future__ import annotations

from math import factorial
from typing import Any


def horner(t: Any, coeffs: tuple[float, ...]) -> Any:
    """``sum_k coeffs[k] * t**k`` by Horner's rule (``coeffs`` lowest order first).

    ``t`` is a float64 array or a float; the same code runs under numba (the twin compiles
    it into its kernels), so it uses only indexing and arithmetic.
    """
    out = t * 0.0 + coeffs[len(coeffs) - 1]
    for i in range(len(coeffs) - 2, -1, -1):
        out = out * t + coeffs[i]
    return out


def fresnel_sin_coeffs(terms: int) -> tuple[float, ...]:
    """``int_0^1 sin(theta t^2) dt = theta * sum_k c_k theta^(2k)``: the ``c_k``."""
    return tuple((-1) ** k / (factorial(2 * k + 1) * (4 * k + 3)) for k in range(terms))


def fresnel_cos_coeffs(terms: int) -> tuple[float, ...]:
    """``int_0^1 cos(theta t^2) dt = sum_k c_k theta^(2k)``: the ``c_k``."""
    return tuple((-1) ** k / (factorial(2 * k) * (4 * k + 1)) for k in range(terms))
