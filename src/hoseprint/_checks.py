"""Scalar checks shared by the library's boundaries: named, never silent.

Each returns the value as a Python number or raises ``ValueError`` naming the field, the
value and what is allowed, e.g. ``"tol_nm must be > 0, got -1.0"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["integer", "nonnegative", "number", "positive"]


def number(name: str, value: Any) -> float:
    """A finite real number (bool is not a number here)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return v


def positive(name: str, value: Any) -> float:
    """A finite number > 0."""
    v = number(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {v!r}")
    return v


def nonnegative(name: str, value: Any) -> float:
    """A finite number >= 0."""
    v = number(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {v!r}")
    return v


def integer(name: str, value: Any, minimum: int) -> int:
    """An integer (not bool) >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
