"""The hose itself for the run log: its backbone and frames at the applied set-points.

At a sample of the journal's rows (``hose_hz`` of program time) the hose as the run measured
it: the program's kinematic model at the **measured** tendon lengths
(``shape_from_tendon_lengths``, then ``backbone`` and ``tip_pose``, frame B), and, when the
run journaled the as-printed nozzle or was planned with the twin, the mechanics twin's
equilibrium at the same lengths (warm-started from sample to sample, as the runner's
as-printed record is). B sits at the program's platform position in W with ``R_WB``
(``docs/conventions.md``). :mod:`hoseprint.report.runlog` writes them as
``foxglove.SceneUpdate`` and ``foxglove.FrameTransform`` messages.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hoseprint._types import F64
from hoseprint.models import known_models, model
from hoseprint.plan.pipeline.programfile import iter_program
from hoseprint.robot import Robot
from hoseprint.twin import Twin, TwinResult, TwinUnreachableError

__all__ = ["HOSE_HZ", "HoseSample", "hose_samples", "sample_rows"]

HOSE_HZ = 10.0
"""Hose samples per second of program time (the 3D panel shows the latest)."""

POINTS_PER_SECTION = 20  # the kinematic backbone's points per section


@dataclass(frozen=True)
class HoseSample:
    """The hose at one applied row: ``k`` (its position in the journal's rows), ``row`` (the
    program row), ``base_w`` (the origin of B in W, m), the model's backbone ``model_b``
    ``(P, 3)`` and tip pose ``model_tip_b`` ``(4, 4)`` in B (None without a kinematic model),
    the twin's ``twin_b`` ``(Q, 3)`` and ``twin_tip_b`` (None without the twin, or where it
    found no equilibrium)."""

    k: int
    row: int
    base_w: F64
    model_b: F64 | None
    model_tip_b: F64 | None
    twin_b: F64 | None
    twin_tip_b: F64 | None


def sample_rows(t_s: F64, hz: float = HOSE_HZ) -> F64:
    """The positions of the rows sampled: the first, each first row of a new ``1 / hz``
    slot of program time, and the last."""
    if t_s.size == 0:
        return np.zeros(0, dtype=np.int64)
    slot = np.floor(np.asarray(t_s) * hz + 1e-9).astype(np.int64)
    keep = np.flatnonzero(np.diff(slot, prepend=slot[0] - 1) != 0)
    return np.unique(np.append(keep, t_s.size - 1))


def _platform_at(program: Path, rows: np.ndarray) -> F64:
    """The program's platform positions (W, m) at the (sorted) program ``rows``."""
    out = np.full((rows.size, 3), np.nan)
    start = 0
    j = 0
    for chunk in iter_program(program):
        stop = start + chunk.t_s.size
        while j < rows.size and rows[j] < stop:
            out[j] = chunk.platform_w[rows[j] - start]
            j += 1
        start = stop
        if j == rows.size:
            break
    return out


def _twin_at(twin: Twin, lengths: F64) -> Iterator[tuple[F64, F64] | None]:
    warm: TwinResult | None = None
    for row_lengths in lengths:
        try:
            res = twin.solve(lengths_m=row_lengths, warm_start=warm, raise_on_failure=False,
                             raise_on_unreachable=False, closest=False)
        except TwinUnreachableError:
            yield None
            continue
        if not bool(np.all(res.converged)):
            yield None
            continue
        warm = res
        _, points = res.backbone(points_per_element=1)
        yield np.asarray(points, dtype=np.float64), np.asarray(res.tip_pose, dtype=np.float64)


def hose_samples(robot: Robot, program: Path, model_name: str, row: np.ndarray,
                 t_s: F64, measured_m: F64, *, twin: bool, hz: float = HOSE_HZ
                 ) -> list[HoseSample]:
    """The hose at the sampled rows of a journal (``row``, ``t_s``, ``measured_m`` its
    columns); ``model_name`` the program's model (a name that is not a kinematic model,
    ``twin``, gives the twin's hose only); ``twin``: the twin's hose too."""
    ks = sample_rows(np.asarray(t_s, dtype=np.float64), hz)
    if ks.size == 0:
        return []
    base_w = _platform_at(program, np.asarray(row)[ks])
    lengths = np.asarray(measured_m, dtype=np.float64)[ks]
    kin = model(model_name, robot) if model_name in known_models() else None
    if kin is not None:
        shape = kin.shape_from_tendon_lengths(lengths, tol_m=np.inf).shape
        points = kin.backbone(shape, POINTS_PER_SECTION)
        tips = kin.tip_pose(shape)
    twins = _twin_at(Twin(robot), lengths) if (twin or kin is None) else None
    out = []
    for i, k in enumerate(ks):
        tw = next(twins) if twins is not None else None
        out.append(HoseSample(
            k=int(k), row=int(row[k]), base_w=base_w[i],
            model_b=None if kin is None else points[i],
            model_tip_b=None if kin is None else tips[i],
            twin_b=None if tw is None else tw[0], twin_tip_b=None if tw is None else tw[1]))
    return out
