"""Tendon paths with discrete collars: straight chords between collar bearings.

The kinematic models integrate a tendon as a continuous curve at offset ``d``; on the
hardware a tendon runs in straight chords from bearing to bearing. This module measures the
difference for any model, using that model's backbone frames at the collar positions
(``docs/models.md``, "Discrete collars").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hoseprint._types import F64
from hoseprint.models.base import KinematicModel

__all__ = ["bearing_points", "chord_tendon_lengths"]


def bearing_points(m: KinematicModel, shape: ArrayLike) -> F64:
    """Positions of every tendon's bearing at every collar, in the base frame B.

    Parameters
    ----------
    m
        The kinematic model whose backbone places the collars.
    shape
        ``(..., n_sections, 2)``, rad.

    Returns
    -------
    points
        ``(..., n_tendons, 1 + total_collars, 3)``, m: the drive exit at ``s = 0`` followed by
        every collar (all sections, base to tip). Entries past a tendon's last collar are
        where the tendon *would* pass; :func:`chord_tendon_lengths` ignores them.
    """
    robot = m.robot
    centres, frames = m.backbone(
        shape, [sec.collars for sec in robot.sections], frames=True
    )  # (..., C, 3), (..., C, 3, 3): the drive exit, then every collar
    # offset of each tendon in the collar frame; the section offset of the collar's section
    offsets = np.concatenate(
        [[robot.sections[0].tendon_offset_m]]
        + [np.full(sec.collars, sec.tendon_offset_m) for sec in robot.sections]
    )  # (C,)
    beta = robot.tendon_angles_rad
    local_b = np.stack([np.cos(beta), np.sin(beta), np.zeros_like(beta)], axis=-1)  # (T, 3)
    local_b = local_b[:, None, :] * offsets[None, :, None]  # (T, C, 3)
    return centres[..., None, :, :] + np.einsum("...cij,tcj->...tci", frames, local_b)


def chord_tendon_lengths(m: KinematicModel, shape: ArrayLike) -> F64:
    """Tendon lengths along straight chords between collar bearings, ``(..., n_tendons)``, m.

    Each tendon runs from the drive exit (``s = 0``) through every collar up to the last
    collar of its section. Compare with ``m.tendon_lengths(shape)``, the continuous-curve
    lengths (with the model's own gain).
    """
    robot = m.robot
    pts = bearing_points(m, shape)
    chords = np.linalg.norm(np.diff(pts, axis=-2), axis=-1)  # (..., T, C-1)
    last = np.cumsum([sec.collars for sec in robot.sections])[robot.tendon_end_section]
    mask = np.arange(chords.shape[-1])[None, :] < last[:, None]  # (T, C-1)
    return np.sum(chords * mask, axis=-1)
