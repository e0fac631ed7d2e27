"""The swaying hose at a corner: twin plans shaped and not, as printed on the dynamic, filled
sim plant (and on the static one). Data: the runs' journals and programs
(``hoseprint.studies.as_printed.print_in_motion``); the table it belongs to:
``docs/dynamics.md``, "As printed, in motion".
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from hoseprint.report.path_error import LayerPolylines, path_error
from hoseprint.runner.journal import read_journal

__all__ = ["corner_sway_figure"]


def _errors(journal: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per journal row: time (s), planned and printed nozzle (W, m), path error (m, NaN off
    the printing rows)."""
    rows = read_journal(journal).rows
    planned = LayerPolylines()
    planned.add(rows.nozzle_w, rows.layer, rows.printing)
    planned.finish()
    err = path_error(planned, rows.row, rows.layer, rows.printing, rows.printed_w)
    d = np.full(len(rows.row), np.nan)
    where = {int(i): k for k, i in enumerate(rows.row)}
    for i, x in zip(err.row, err.distance_m, strict=True):
        d[where[int(i)]] = x
    return rows.t_s, rows.nozzle_w, rows.printed_w, d


def corner_sway_figure(corner_runs: Sequence[tuple[str, str | Path]],
                       seam_runs: Sequence[tuple[str, str | Path]], corner_xy: Sequence[float],
                       path: str | Path, zoom_m: float = 0.03) -> Path:
    """Write a PNG of three panels: (a) the top view at ``corner_xy`` (W, m) of the first
    layer, planned and as printed by each of ``corner_runs`` (``(label, journal)``); (b) their
    path error against time around that corner; (c) the path error of ``seam_runs`` along
    the print (the cylinder: a stop at each layer's seam).

    Returns
    -------
    Path
        ``path``.
    """
    fig = Figure(figsize=(13.0, 4.6))
    ax_xy, ax_c, ax_s = (fig.add_subplot(1, 3, k) for k in (1, 2, 3))
    cx, cy = corner_xy
    t_corner = None
    for i, (label, journal) in enumerate(corner_runs):
        t, planned, printed, d = _errors(Path(journal))
        near = np.linalg.norm(planned[:, :2] - (cx, cy), axis=1) <= zoom_m
        if not near.any():
            continue
        first = near & (t < t[near][0] + 10.0)  # the first pass, the first layer
        if t_corner is None:
            p = planned[first] * 1e3
            ax_xy.plot(p[:, 0], p[:, 1], color="black", lw=3, alpha=0.3, label="planned")
            t_corner = float(t[first][np.argmin(np.linalg.norm(planned[first, :2] - (cx, cy),
                                                               axis=1))])
        q = printed[first] * 1e3
        ax_xy.plot(q[:, 0], q[:, 1], color=f"C{i}", lw=1.3, label=label)
        if t_corner is None:
            continue
        win = np.abs(t - t_corner) <= 3.0
        ax_c.plot(t[win] - t_corner, d[win] * 1e3, color=f"C{i}", lw=1.2, label=label)
    ax_xy.set_aspect("equal")
    ax_xy.set(xlabel="x_W (mm)", ylabel="y_W (mm)",
              title=f"(a) corner ({cx * 1e3:.0f}, {cy * 1e3:.0f}) mm, layer 1")
    ax_c.axhline(1.0, color="grey", ls=":", lw=1)
    ax_c.set(xlabel="time from the corner (s)", ylabel="path error (mm)",
             title="(b) path error at that corner")
    for i, (label, journal) in enumerate(seam_runs):
        t, _, _, d = _errors(Path(journal))
        rows = read_journal(Path(journal)).rows
        seam = float(rows.t_s[np.flatnonzero(rows.printing & (rows.layer == 0))[-1]])
        win = np.abs(t - seam) <= 3.0
        ax_s.plot(t[win] - seam, d[win] * 1e3, color=f"C{i}", lw=1.2, label=label)
    ax_s.axhline(1.0, color="grey", ls=":", lw=1)
    ax_s.set(xlabel="time from the end of layer 1 (s)", ylabel="path error (mm)",
             title="(c) the cylinder at its seam (a stop)")
    for ax in (ax_xy, ax_c, ax_s):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle("Twin plans on the dynamic, filled sim plant: unshaped, EI-shaped, and with "
                 "the drive's following error compensated", fontsize=11)
    out = Path(path)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    return out
