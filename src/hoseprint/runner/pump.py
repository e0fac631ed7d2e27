"""The pump command of each set-point: on/off and per mille from the program's flow.

One function, :func:`pump_command`, so that the pump's scheduling (dead-time lead, the
drive's own flow map) can replace it in one place. ``docs/runner.md``, "Pump".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["PUMP_FULL_SCALE_LPM", "pump_command"]

#: Flow at 1000 ‰, L/min: the sim's pump (3 m³/h, ``docs/protocol.md``, "The sim board");
#: **assumed** for a real pump until the drive maps flow itself.
PUMP_FULL_SCALE_LPM = 50.0


def pump_command(flow_lpm: ArrayLike, printing: ArrayLike,
                 full_scale_lpm: float = PUMP_FULL_SCALE_LPM
                 ) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
    """Pump bit and ``pump_permille`` per set-point.

    Parameters
    ----------
    flow_lpm
        ``(M,)`` the program's flow, L/min (checked ``0 … full_scale_lpm`` before the run).
    printing
        ``(M,)`` the program's printing flag.
    full_scale_lpm
        Flow at 1000 ‰, L/min.

    Returns
    -------
    on, permille
        ``(M,)`` pump on where printing with a positive flow; ``round(1000 Q / Q_full)`` ‰
        there, 0 elsewhere.
    """
    q = np.asarray(flow_lpm, dtype=np.float64)
    on = np.asarray(printing, dtype=bool) & (q > 0.0)
    permille = np.where(on, np.rint(1000.0 * q / full_scale_lpm), 0).astype(np.int64)
    return on, np.clip(permille, 0, 1000)
