"""Type aliases shared by the package (one home each)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
"""A float64 array; shapes and units are stated where it is used."""

__all__ = ["F64"]
