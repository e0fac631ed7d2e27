"""The paper's validation experiments (Figs. 6 and 7) run on the mechanics twin.

The paper commands the tendon lengths of a kinematic model's inverse kinematics into the
hose and looks at the nozzle orientation it reaches. Here the hose is :class:`hoseprint.Twin`
(static Kirchhoff rod under gravity, collars, tip mass, stretching tendons in chords):

1. for each figure's target shape and each model (``"constant"``, ``"euler"``), command
   ``model.tendon_lengths(target)`` shortened by the pretension into the twin;
2. compare the twin's nozzle axis and position with the model's own forward kinematics of
   the target (:class:`ExperimentRow`);
3. sweep pretension, cable stiffness ``EA`` and bending stiffness ``EI`` (:class:`Sweep`).

**Pretension** is defined by tension: ``pretension_n`` is the tension ``T0`` every tendon
carries in the straight hose. Its commanded lengths are the straight lengths shortened by
``delta_i = L_i T0 / (EA + T0)`` (the twin's law ``T = EA (P - l) / l`` with the straight path
``P = L_i`` solved for ``l``), so a tendon running through both sections is shortened twice as
much as one ending at the first. The same ``delta`` is subtracted from every commanded shape's
lengths (the drive zeroes its encoders on the pretensioned straight hose).

Everything here is math: no plotting (:mod:`hoseprint.view.experiment_plots` draws the
figures; :func:`write_outputs` imports it only when asked for figures).

Examples
--------
>>> from hoseprint.experiment import run_paper_experiment
>>> report = run_paper_experiment(sweeps=False)
>>> row = report.row("fig6_distal_bend", "constant")
>>> row.outcome, bool(row.orientation_error_rad > 0.0)
('converged', True)
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hoseprint._checks import nonnegative as _nonnegative
from hoseprint.models import model as get_model
from hoseprint.models.base import check_shape
from hoseprint.robot import Robot, TendonSpec
from hoseprint.twin import (
    TendonThroughHoseError,
    Twin,
    TwinResult,
    UnreachableError,
)

__all__ = [
    "DEFAULT_PRETENSION_N",
    "ExperimentReport",
    "ExperimentRow",
    "Sweep",
    "axis_angle_rad",
    "commanded_lengths_m",
    "pretension_shortening_m",
    "run_paper_experiment",
    "stretch_numbers",
    "sweep_bending_stiffness",
    "sweep_pretension",
    "sweep_tendon_stiffness",
    "write_outputs",
]

F64 = NDArray[np.float64]

DEFAULT_PRETENSION_N = 100.0
"""Default straight-hose tendon tension, N (hand pretension; 0.1 mm of cable on the prototype)."""

DEFAULT_MODELS = ("constant", "euler")

#: Sweep grids (full, quick). Pretension in N, cable EA in N, EI in N·m² (DESIGN.md §4 span).
PRETENSION_GRID_N = (np.linspace(0.0, 2000.0, 9), np.array([0.0, 500.0, 1000.0, 2000.0]))
TENDON_STIFFNESS_GRID_N = (np.logspace(4.0, 7.0, 13), np.logspace(4.0, 7.0, 4))
BENDING_STIFFNESS_GRID_NM2 = (np.linspace(80.0, 600.0, 9), np.array([80.0, 250.0, 600.0]))

#: Outcome words of one commanded solve.
OUTCOMES = ("converged", "not converged", "unreachable", "tendon through hose")

_POINTS_PER_SECTION = 40  # model backbones in the report (figures)
_POINTS_PER_ELEMENT = 4  # twin backbones in the report


# -- small helpers ------------------------------------------------------------------------
def _grid(name: str, values: ArrayLike, *, positive: bool) -> F64:
    try:
        arr = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D array of numbers, got {values!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {arr.shape}")
    bad = ~np.isfinite(arr) | ((arr <= 0.0) if positive else (arr < 0.0))
    if bad.any():
        i = int(np.argmax(bad))
        rule = "finite and > 0" if positive else "finite and >= 0"
        raise ValueError(f"{name}[{i}] must be {rule}, got {float(arr[i])!r}")
    return arr


def _figures(figures: Mapping[str, ArrayLike] | None, robot: Robot) -> dict[str, F64]:
    # imported here: hoseprint.demo may import this module (no cycle at import time)
    from hoseprint.demo import PAPER_EXPERIMENTS

    figs = PAPER_EXPERIMENTS if figures is None else figures
    if not isinstance(figs, Mapping) or not figs:
        raise ValueError(f"figures must be a non-empty mapping name -> shape, got {figs!r}")
    out = {}
    for name, shape in figs.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"figures: names must be non-empty strings, got {name!r}")
        try:
            s = check_shape(shape, robot.n_sections)
        except ValueError as exc:
            raise ValueError(f"figures[{name!r}]: {exc}") from None
        if s.ndim != 2:
            raise ValueError(
                f"figures[{name!r}] must be one shape ({robot.n_sections}, 2), got {s.shape}"
            )
        out[name] = s
    return out


_TWIN_KEYWORDS = (
    "fill_diameter_m", "elements_per_span", "min_bend_radius_m", "axial_stiffness_N",
    "max_iterations", "tol_nm",
)


def _twin_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    """Extra :class:`Twin` keywords, checked by name (gravity and fill have their own
    arguments here)."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"twin_options must be a mapping of Twin keywords, got {options!r}")
    for key in options:
        if key not in _TWIN_KEYWORDS:
            raise ValueError(
                f"twin_options: unknown key {key!r}; allowed: {', '.join(_TWIN_KEYWORDS)} "
                "(gravity_mps2 and fill_density_kg_m3 are arguments of their own)"
            )
    return dict(options)


def _models(models: Sequence[str]) -> tuple[str, ...]:
    if isinstance(models, str) or not models:
        raise ValueError(f"models must be a non-empty sequence of model names, got {models!r}")
    return tuple(models)


def axis_angle_rad(a: ArrayLike, b: ArrayLike) -> F64:
    """Angle between direction vectors, rad, ``(...)``: ``atan2(|a x b|, a . b)``.

    Exact at 0 and π (no ``arccos`` rounding); ``a`` and ``b`` broadcast, ``(..., 3)``.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def pretension_shortening_m(robot: Robot, pretension_n: float) -> F64:
    """Shortening of each tendon that gives tension ``pretension_n`` in the straight hose.

    Parameters
    ----------
    robot
        The robot (straight tendon lengths ``L_i`` and cable stiffness ``EA``).
    pretension_n
        Tension ``T0`` in every tendon of the straight hose, N, ``>= 0``.

    Returns
    -------
    delta_m
        ``(n_tendons,)``, m: ``L_i T0 / (EA + T0)``, from the twin's cable law
        ``T = EA (P - l) / l`` with path ``P = L_i`` and free length ``l = L_i - delta_i``.

    Examples
    --------
    >>> from hoseprint import Robot
    >>> delta = pretension_shortening_m(Robot.prototype(), 100.0)
    >>> [round(1e3 * float(d), 4) for d in delta]  # mm: 0.7 m and 1.4 m of 7e5 N cable
    [0.1, 0.1, 0.1, 0.2, 0.2, 0.2]
    """
    t0 = _nonnegative("pretension_n", pretension_n)
    ea = float(robot.tendon.stiffness_N)
    return robot.straight_tendon_lengths_m * t0 / (ea + t0)


def commanded_lengths_m(
    robot: Robot, model_name: str, shape: ArrayLike, pretension_n: float
) -> F64:
    """The lengths commanded for ``shape``: ``model.tendon_lengths(shape) - delta``.

    ``shape`` is ``(..., n_sections, 2)``, rad; the result ``(..., n_tendons)``, m, with
    ``delta`` from :func:`pretension_shortening_m`.
    """
    delta = pretension_shortening_m(robot, pretension_n)
    return get_model(model_name, robot).tendon_lengths(shape) - delta


def stretch_numbers(robot: Robot) -> F64:
    """``Pi_k = EI_k / (d_k**2 EA)`` per section, ``(n_sections,)`` (dimensionless).

    For one section bent by its own tendon of free length ``l`` without gravity, the twin's
    equilibrium is (up to the chord correction) ``theta = theta_cc / (1 + Pi l / L)`` for the
    CC command of ``theta_cc``: the cable's stretch is ``Pi l / L`` times the geometric
    displacement ``theta d``. The paper's factor 2 matches when ``Pi l / L`` is about 1.
    """
    ea = float(robot.tendon.stiffness_N)
    ei = np.array([s.bending_stiffness_Nm2 for s in robot.sections], dtype=np.float64)
    return ei / (robot.offsets_m**2 * ea)


def _json(value: Any) -> Any:
    """JSON-ready copy: arrays to lists, non-finite floats to None."""
    if isinstance(value, dict):
        return {k: _json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


# -- solving commands ---------------------------------------------------------------------
@dataclass(frozen=True)
class _Outcome:
    """One commanded solve: words, and the state (None when the twin refused)."""

    outcome: str
    message: str
    tip_pose: F64 | None = None
    shape: F64 | None = None
    tensions_n: F64 | None = None
    section_axes: F64 | None = None  # (n_sections, 3): tangents at the section ends, in B
    residual_nm: float = math.nan
    result: TwinResult | None = None  # the full result (single solves only)


def _refusal(exc: UnreachableError) -> _Outcome:
    word = "tendon through hose" if isinstance(exc, TendonThroughHoseError) else "unreachable"
    return _Outcome(word, str(exc))


def _section_axes(res: TwinResult) -> F64:
    """Backbone tangents at the section ends, in B, ``(..., n_sections, 3)``."""
    ends = np.asarray(res.rotations)[..., list(res.section_end_index), :, :]
    return np.array(ends[..., :, 2])


def _single(twin: Twin, lengths: F64, warm: TwinResult | None) -> _Outcome:
    try:
        res = twin.solve(lengths_m=lengths, warm_start=warm, raise_on_failure=False)
    except UnreachableError as exc:
        return _refusal(exc)
    ok = bool(res.converged)
    words = "converged" if ok else f"{res.status}, residual {float(res.residual_nm):.3g} N·m"
    return _Outcome(
        "converged" if ok else "not converged", words, np.array(res.tip_pose),
        np.array(res.shape), np.array(res.tensions_n), _section_axes(res),
        float(res.residual_nm), res,
    )


def _solve_in_order(twin: Twin, lengths: F64) -> list[_Outcome]:
    """Solve a ``(B, n_tendons)`` batch in order, warm-started; a refusal stops only itself.

    One batched call first; if the twin refuses any command of the batch (which stops the
    whole call), the samples are solved one at a time, each warm-started from the previous
    converged one, so the refused ones are reported and the rest solved.
    """
    try:
        res = twin.solve(lengths_m=lengths, raise_on_failure=False)
    except UnreachableError:
        out: list[_Outcome] = []
        warm = None
        for row in lengths:
            one = _single(twin, row, warm)
            out.append(one)
            if one.outcome == "converged":
                warm = one.result
        return out
    shapes = res.shape
    axes = _section_axes(res)
    outs = []
    for i in range(lengths.shape[0]):
        ok = bool(res.converged[i])
        r = float(res.residual_nm[i])
        outs.append(_Outcome(
            "converged" if ok else "not converged",
            "converged" if ok else f"residual {r:.3g} N·m",
            res.tip_pose[i], shapes[i], res.tensions_n[i], axes[i], r,
        ))
    return outs


# -- the experiment rows ------------------------------------------------------------------
@dataclass(frozen=True)
class ExperimentRow:
    """One figure commanded through one model's IK into the twin.

    All positions and directions are in the base frame B (DESIGN.md §2), m.

    Attributes
    ----------
    figure, model
        Figure name (e.g. ``"fig6_distal_bend"``) and model name.
    target_shape
        ``(n_sections, 2)``, rad.
    commanded_lengths_m
        ``(n_tendons,)``: the model's IK of the target minus the pretension shortening, m.
    target_tip_pose
        ``(4, 4)``: the model's FK of the target (``base2tip``). CC and Euler targets share
        the orientation (both end each section at tangent angle ``theta``) but not the
        position (their backbones differ).
    target_section_axes
        ``(n_sections, 3)``: the model's backbone tangent at each section's end.
    target_backbone_m
        ``(P, 3)``: the model's backbone of the target (for figures).
    outcome, message
        One of ``"converged"``, ``"not converged"`` (last iterate reported), ``"unreachable"``
        or ``"tendon through hose"`` (the twin refused the command; the achieved fields are
        None and the errors NaN), and the twin's words.
    achieved_tip_pose, achieved_shape, achieved_section_axes, achieved_backbone_m
        The twin's nozzle pose ``(4, 4)``, end-tangent shape summary ``(n_sections, 2)``,
        tangents at the section ends ``(n_sections, 3)`` and backbone ``(Q, 3)``.
    tensions_n
        ``(n_tendons,)``, N (0: slack).
    curvature_per_m, element_s_m
        The twin's bending curvature of each element, 1/m, ``(n_elements,)``, and the
        elements' midpoints, m (the curvature profile the models assume: constant for CC,
        growing linearly from 0 for Euler).
    residual_nm
        The twin's equilibrium residual, N·m.
    orientation_error_rad
        Angle between the achieved and target nozzle axes, rad (the paper's measure).
    section_orientation_error_rad
        ``(n_sections,)``: the same at each section's end.
    position_error_m
        Distance between the achieved and target (this model's FK) nozzle positions, m.
    """

    figure: str
    model: str
    target_shape: F64
    commanded_lengths_m: F64
    target_tip_pose: F64
    target_section_axes: F64
    target_backbone_m: F64
    outcome: str
    message: str
    achieved_tip_pose: F64 | None
    achieved_shape: F64 | None
    achieved_section_axes: F64 | None
    achieved_backbone_m: F64 | None
    tensions_n: F64 | None
    curvature_per_m: F64 | None
    element_s_m: F64 | None
    residual_nm: float
    orientation_error_rad: float
    section_orientation_error_rad: F64
    position_error_m: float

    @property
    def solved(self) -> bool:
        """Whether the twin returned a state (converged or not) for this command."""
        return self.achieved_tip_pose is not None

    def curvature_ratio(self, section_end_s_m: ArrayLike) -> F64:
        """Curvature at each section's last element over that at its first, ``(n_sections,)``.

        ``section_end_s_m`` is the arc length of each section's end, m (1 for a CC arc,
        unbounded for the Euler curve, whose curvature starts at 0). ``inf`` where the
        curvature grows from zero, NaN where the section is straight (0/0) or not solved.
        """
        ends = np.asarray(section_end_s_m, dtype=np.float64)
        if self.curvature_per_m is None or self.element_s_m is None:
            return np.full(ends.shape, np.nan)
        sec = np.searchsorted(ends, self.element_s_m)
        first = np.array([self.curvature_per_m[sec == k][0] for k in range(ends.size)])
        last = np.array([self.curvature_per_m[sec == k][-1] for k in range(ends.size)])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = last / np.where(first > 0.0, first, 1.0)
            return np.where(first > 0.0, ratio, np.where(last > 0.0, np.inf, np.nan))

    @property
    def slack_tendons(self) -> tuple[int, ...]:
        """1-based numbers (paper order) of the tendons carrying no tension."""
        if self.tensions_n is None:
            return ()
        return tuple(int(i) + 1 for i in np.flatnonzero(self.tensions_n <= 0.0))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (angles in rad and deg, lengths in m and mm)."""
        solved = self.solved
        return _json({
            "figure": self.figure,
            "model": self.model,
            "target_shape_rad": self.target_shape,
            "commanded_lengths_m": self.commanded_lengths_m,
            "target_nozzle_position_m": self.target_tip_pose[:3, 3],
            "target_nozzle_axis": self.target_tip_pose[:3, 2],
            "outcome": self.outcome,
            "message": self.message,
            "achieved_nozzle_position_m": self.achieved_tip_pose[:3, 3] if solved else None,
            "achieved_nozzle_axis": self.achieved_tip_pose[:3, 2] if solved else None,
            "achieved_shape_rad": self.achieved_shape,
            "tensions_n": self.tensions_n,
            "slack_tendons": list(self.slack_tendons),
            "residual_nm": self.residual_nm,
            "orientation_error_rad": self.orientation_error_rad,
            "orientation_error_deg": math.degrees(self.orientation_error_rad),
            "section_orientation_error_deg": np.degrees(self.section_orientation_error_rad),
            "position_error_m": self.position_error_m,
            "position_error_mm": 1e3 * self.position_error_m,
        })


def _row(
    figure: str,
    model_name: str,
    robot: Robot,
    shape: F64,
    lengths: F64,
    solved: _Outcome,
) -> ExperimentRow:
    k = robot.n_sections
    target, target_axes, pts = _target(robot, model_name, shape)
    res = solved.result
    nan_k = np.full(k, np.nan)
    if res is None:
        return ExperimentRow(
            figure, model_name, shape, lengths, target, target_axes, pts, solved.outcome,
            solved.message, None, None, None, None, None, None, None, math.nan, math.nan, nan_k,
            math.nan,
        )
    tip = np.array(res.tip_pose)
    axes = _section_axes(res)
    _, twin_pts = res.backbone(_POINTS_PER_ELEMENT)
    return ExperimentRow(
        figure=figure,
        model=model_name,
        target_shape=shape,
        commanded_lengths_m=lengths,
        target_tip_pose=target,
        target_section_axes=target_axes,
        target_backbone_m=pts,
        outcome=solved.outcome,
        message=solved.message,
        achieved_tip_pose=tip,
        achieved_shape=np.array(res.shape),
        achieved_section_axes=axes,
        achieved_backbone_m=twin_pts,
        tensions_n=np.array(res.tensions_n),
        curvature_per_m=np.array(res.bending_curvature_per_m),
        element_s_m=np.array(res.element_s_m),
        residual_nm=float(res.residual_nm),
        orientation_error_rad=float(axis_angle_rad(tip[:3, 2], target[:3, 2])),
        section_orientation_error_rad=axis_angle_rad(axes, target_axes),
        position_error_m=float(np.linalg.norm(tip[:3, 3] - target[:3, 3])),
    )


# -- sweeps -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sweep:
    """Figures × models × parameter values, each commanded into the twin.

    Arrays are ``(n_figures, n_models, n_values)`` (plus trailing axes where stated); entries
    the twin did not converge on (or refused) are NaN in the float arrays, and ``outcome``
    says why.

    Attributes
    ----------
    parameter
        ``"pretension_n"`` (N), ``"tendon_stiffness_N"`` (cable EA, N) or
        ``"bending_stiffness_Nm2"`` (EI of every section, N·m²).
    values
        ``(n_values,)`` in the parameter's unit.
    figures, models
        Names along the first two axes.
    fixed
        The other settings (pretension, EA, EI, gravity, fill).
    orientation_error_rad, position_error_m
        Nozzle axis angle and nozzle distance to each model's FK of the target.
    section_orientation_error_rad
        ``(..., n_values, n_sections)``: the axis angle at each section's end (the last is
        the nozzle). For Fig. 7, whose target nozzle points straight down again, a hose that
        hardly bends has a small nozzle error; the proximal section's end shows it.
    achieved_shape
        ``(..., n_values, n_sections, 2)``: the twin's end-tangent shape summary, rad.
    tensions_n
        ``(..., n_values, n_tendons)``: tendon tensions, N (0: slack).
    stretch_numbers
        ``(n_values, n_sections)``: :func:`stretch_numbers` of the robot at each value.
    outcome
        ``(...)`` strings from ``OUTCOMES``.
    """

    parameter: str
    values: F64
    figures: tuple[str, ...]
    models: tuple[str, ...]
    fixed: dict[str, Any]
    orientation_error_rad: F64
    position_error_m: F64
    section_orientation_error_rad: F64
    achieved_shape: F64
    tensions_n: F64
    stretch_numbers: F64
    outcome: NDArray[np.str_]

    @property
    def max_tension_n(self) -> F64:
        """``(n_figures, n_models, n_values)``: the largest tendon tension, N."""
        return np.max(self.tensions_n, axis=-1)

    @property
    def converged(self) -> NDArray[np.bool_]:
        """``(n_figures, n_models, n_values)``: where the twin converged."""
        return self.outcome == "converged"

    def better_model(self) -> NDArray[np.str_]:
        """``(n_figures, n_values)``: the model with the smaller orientation error ("" where
        any model's solve failed)."""
        err = self.orientation_error_rad
        ok = np.isfinite(err).all(axis=1)
        best = np.argmin(np.where(np.isfinite(err), err, np.inf), axis=1)
        names = np.array(self.models)[best]
        return np.where(ok, names, "")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (errors in deg and mm too)."""
        return _json({
            "parameter": self.parameter,
            "values": self.values,
            "figures": list(self.figures),
            "models": list(self.models),
            "fixed": self.fixed,
            "orientation_error_deg": np.degrees(self.orientation_error_rad),
            "position_error_mm": 1e3 * self.position_error_m,
            "section_orientation_error_deg": np.degrees(self.section_orientation_error_rad),
            "achieved_shape_rad": self.achieved_shape,
            "tensions_n": self.tensions_n,
            "stretch_numbers": self.stretch_numbers,
            "outcome": self.outcome,
            "better_model": self.better_model(),
        })

    def to_text(self) -> str:
        """A plain-text table: orientation error (deg) per figure, model and value."""
        unit = {"pretension_n": "N", "tendon_stiffness_N": "N", "bending_stiffness_Nm2": "N·m²"}
        head = f"{self.parameter} ({unit.get(self.parameter, '')})"
        lines = [f"sweep of {self.parameter}: nozzle orientation error (deg) / position error (mm)"]
        best = self.better_model()
        for f, fig in enumerate(self.figures):
            lines.append(f"  {fig}")
            cols = "".join(f"{m:>22}" for m in self.models)
            lines.append(f"  {head:>26}{'EI/(d² EA)':>12}{cols}{'better':>11}")
            for j, v in enumerate(self.values):
                cells = ""
                for i in range(len(self.models)):
                    e = self.orientation_error_rad[f, i, j]
                    p = self.position_error_m[f, i, j]
                    cells += (
                        f"{math.degrees(e):>12.2f} /{1e3 * p:>7.1f}" if math.isfinite(e)
                        else f"{self.outcome[f, i, j]:>22}"
                    )
                pi = self.stretch_numbers[j, 0]
                lines.append(f"  {v:>26.4g}{pi:>12.3g}{cells}{best[f, j]:>11}")
        return "\n".join(lines)


def _empty_sweep_arrays(
    n_f: int, n_m: int, n_v: int, robot: Robot
) -> tuple[F64, F64, F64, F64, F64, NDArray[np.str_]]:
    k = robot.n_sections
    return (
        np.full((n_f, n_m, n_v), np.nan),
        np.full((n_f, n_m, n_v), np.nan),
        np.full((n_f, n_m, n_v, k), np.nan),
        np.full((n_f, n_m, n_v, k, 2), np.nan),
        np.full((n_f, n_m, n_v, robot.n_tendons), np.nan),
        np.full((n_f, n_m, n_v), "", dtype="<U20"),
    )


def _fill(
    arrays: tuple[F64, F64, F64, F64, F64, NDArray[np.str_]],
    idx: tuple[int, int, int],
    target: tuple[F64, F64],
    solved: _Outcome,
) -> None:
    ori, pos, sec, shp, ten, out = arrays
    out[idx] = solved.outcome
    tip = solved.tip_pose
    if tip is None or solved.outcome != "converged":
        return
    pose, axes = target
    ori[idx] = float(axis_angle_rad(tip[:3, 2], pose[:3, 2]))
    sec[idx] = axis_angle_rad(solved.section_axes, axes)
    pos[idx] = float(np.linalg.norm(tip[:3, 3] - pose[:3, 3]))
    shp[idx] = solved.shape
    ten[idx] = solved.tensions_n


def _setup(
    robot: Robot | None,
    figures: Mapping[str, ArrayLike] | None,
    models: Sequence[str],
    fill_density_kg_m3: float,
) -> tuple[Robot, dict[str, F64], tuple[str, ...], float]:
    robot = Robot.prototype() if robot is None else robot
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a hoseprint.Robot, got {robot!r}")
    names = _models(models)
    for n in names:
        get_model(n, robot)  # unknown names raise here, listing the known ones
    fill = _nonnegative("fill_density_kg_m3", fill_density_kg_m3)
    return robot, _figures(figures, robot), names, fill


def _target(robot: Robot, model_name: str, shape: F64) -> tuple[F64, F64, F64]:
    """A model's FK of a target: tip pose ``(4, 4)``, section-end tangents ``(K, 3)`` and
    backbone ``(P, 3)``, in B."""
    m = get_model(model_name, robot)
    pps = _POINTS_PER_SECTION
    pts, rots = m.backbone(shape, pps, frames=True)
    return m.tip_pose(shape), rots[pps::pps, :, 2], pts


def _targets(
    robot: Robot, figs: dict[str, F64], names: tuple[str, ...]
) -> list[list[tuple[F64, F64]]]:
    """``[figure][model]``: (tip pose, section-end tangents) of each model's FK."""
    return [[_target(robot, n, s)[:2] for n in names] for s in figs.values()]


def _fixed(robot: Robot, gravity: ArrayLike, fill: float, **extra: Any) -> dict[str, Any]:
    return {
        "tendon_stiffness_N": float(robot.tendon.stiffness_N),
        "bending_stiffness_Nm2": [s.bending_stiffness_Nm2 for s in robot.sections],
        "gravity_mps2": np.asarray(gravity, dtype=np.float64).tolist(),
        "fill_density_kg_m3": fill,
        **extra,
    }


def sweep_pretension(
    robot: Robot | None = None,
    pretensions_n: ArrayLike | None = None,
    *,
    gravity_mps2: ArrayLike = (0.0, 0.0, 9.81),
    fill_density_kg_m3: float = 0.0,
    figures: Mapping[str, ArrayLike] | None = None,
    models: Sequence[str] = DEFAULT_MODELS,
    quick: bool = False,
) -> Sweep:
    """Sweep the straight-hose pretension ``T0`` (N) with the robot's EA and EI.

    Each (figure, model) is one batched twin solve over the pretensions, in order, each
    warm-started from the previous one.

    Parameters
    ----------
    robot
        Default :meth:`Robot.prototype`.
    pretensions_n
        ``(n_values,)``, N, ``>= 0``; default ``PRETENSION_GRID_N`` (0 to 2000 N).
    gravity_mps2
        In B, m/s²; ``(0, 0, 9.81)`` is the paper's vertical mount.
    fill_density_kg_m3
        Mortar in the bore (0: the empty hose of the paper's validation experiments).
    figures
        Name -> target shape ``(n_sections, 2)``; default the paper's Figs. 6 and 7.
    models
        Model names whose IK is commanded.
    quick
        Fewer default values (for the demo).
    """
    robot, figs, names, fill = _setup(robot, figures, models, fill_density_kg_m3)
    values = _grid(
        "pretensions_n", PRETENSION_GRID_N[int(bool(quick))] if pretensions_n is None
        else pretensions_n, positive=False,
    )
    twin = Twin(robot, gravity_mps2=gravity_mps2, fill_density_kg_m3=fill)
    ea = float(robot.tendon.stiffness_N)
    deltas = robot.straight_tendon_lengths_m * (values / (ea + values))[:, None]  # (V, T)
    targets = _targets(robot, figs, names)
    arrays = _empty_sweep_arrays(len(figs), len(names), values.size, robot)
    for f, shape in enumerate(figs.values()):
        for i, n in enumerate(names):
            lengths = get_model(n, robot).tendon_lengths(shape)[None, :] - deltas
            for j, solved in enumerate(_solve_in_order(twin, lengths)):
                _fill(arrays, (f, i, j), targets[f][i], solved)
    ori, pos, sec, shp, ten, out = arrays
    pis = np.broadcast_to(stretch_numbers(robot), (values.size, robot.n_sections)).copy()
    return Sweep("pretension_n", values, tuple(figs), names, _fixed(robot, gravity_mps2, fill),
                 ori, pos, sec, shp, ten, pis, out)


def _sweep_robots(
    parameter: str,
    robots: list[Robot],
    values: F64,
    figs: dict[str, F64],
    names: tuple[str, ...],
    pretension_n: float,
    gravity_mps2: ArrayLike,
    fill: float,
    fixed: dict[str, Any],
) -> Sweep:
    """One twin per value; each (figure, model) continues from the previous value's state."""
    arrays = _empty_sweep_arrays(len(figs), len(names), values.size, robots[0])
    warm: dict[tuple[int, int], TwinResult] = {}
    for j, rob in enumerate(robots):
        twin = Twin(rob, gravity_mps2=gravity_mps2, fill_density_kg_m3=fill)
        targets = _targets(rob, figs, names)
        for f, shape in enumerate(figs.values()):
            for i, n in enumerate(names):
                lengths = commanded_lengths_m(rob, n, shape, pretension_n)
                solved = _single(twin, lengths, warm.get((f, i)))
                if solved.outcome == "converged":
                    warm[(f, i)] = solved.result  # type: ignore[assignment]
                _fill(arrays, (f, i, j), targets[f][i], solved)
    ori, pos, sec, shp, ten, out = arrays
    pis = np.stack([stretch_numbers(r) for r in robots])
    return Sweep(parameter, values, tuple(figs), names, fixed, ori, pos, sec, shp, ten, pis, out)


def sweep_tendon_stiffness(
    robot: Robot | None = None,
    stiffnesses_n: ArrayLike | None = None,
    *,
    pretension_n: float = DEFAULT_PRETENSION_N,
    gravity_mps2: ArrayLike = (0.0, 0.0, 9.81),
    fill_density_kg_m3: float = 0.0,
    figures: Mapping[str, ArrayLike] | None = None,
    models: Sequence[str] = DEFAULT_MODELS,
    quick: bool = False,
) -> Sweep:
    """Sweep the cable stiffness ``EA`` (N), the robot's EI, pretension ``pretension_n``.

    The pretension is a tension, so its shortening ``L T0 / (EA + T0)`` changes with EA.
    Each (figure, model) is continued along the sweep (warm start from the previous value).
    ``stiffnesses_n`` defaults to ``TENDON_STIFFNESS_GRID_N`` (1e4 to 1e7 N, log-spaced);
    the other arguments as in :func:`sweep_pretension`.
    """
    robot, figs, names, fill = _setup(robot, figures, models, fill_density_kg_m3)
    t0 = _nonnegative("pretension_n", pretension_n)
    values = _grid(
        "stiffnesses_n", TENDON_STIFFNESS_GRID_N[int(bool(quick))] if stiffnesses_n is None
        else stiffnesses_n, positive=True,
    )
    robots = [replace(robot, tendon=TendonSpec(stiffness_N=float(v))) for v in values]
    fixed = _fixed(robot, gravity_mps2, fill, pretension_n=t0)
    fixed.pop("tendon_stiffness_N")
    return _sweep_robots("tendon_stiffness_N", robots, values, figs, names, t0, gravity_mps2,
                         fill, fixed)


def sweep_bending_stiffness(
    robot: Robot | None = None,
    stiffnesses_nm2: ArrayLike | None = None,
    *,
    pretension_n: float = DEFAULT_PRETENSION_N,
    gravity_mps2: ArrayLike = (0.0, 0.0, 9.81),
    fill_density_kg_m3: float = 0.0,
    figures: Mapping[str, ArrayLike] | None = None,
    models: Sequence[str] = DEFAULT_MODELS,
    quick: bool = False,
) -> Sweep:
    """Sweep the bending stiffness ``EI`` of every section (N·m²), the robot's EA.

    The torsional stiffness keeps the robot's value. ``stiffnesses_nm2`` defaults to
    ``BENDING_STIFFNESS_GRID_NM2`` (80 to 600 N·m², DESIGN.md §4); the other arguments as in
    :func:`sweep_tendon_stiffness`.
    """
    robot, figs, names, fill = _setup(robot, figures, models, fill_density_kg_m3)
    t0 = _nonnegative("pretension_n", pretension_n)
    values = _grid(
        "stiffnesses_nm2", BENDING_STIFFNESS_GRID_NM2[int(bool(quick))]
        if stiffnesses_nm2 is None else stiffnesses_nm2, positive=True,
    )
    robots = [robot.with_sections(bending_stiffness_Nm2=float(v)) for v in values]
    fixed = _fixed(robot, gravity_mps2, fill, pretension_n=t0)
    fixed.pop("bending_stiffness_Nm2")
    return _sweep_robots("bending_stiffness_Nm2", robots, values, figs, names, t0,
                         gravity_mps2, fill, fixed)


# -- the report ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ExperimentReport:
    """The paper's experiments in the twin: one row per (figure, model), and the sweeps.

    Attributes
    ----------
    robot
        The robot simulated.
    gravity_mps2, fill_density_kg_m3
        Gravity in B (m/s²) and the mortar fill (kg/m³; 0 = empty hose).
    pretension_n
        Straight-hose tension, N.
    pretension_shortening_m
        ``(n_tendons,)``: the shortening that gives it, m.
    straight_tensions_n
        ``(n_tendons,)``: tensions the twin finds in the straight hose with that shortening
        (checks the definition: each equals ``pretension_n`` up to the solver tolerance).
    stretch_numbers
        ``(n_sections,)``: :func:`stretch_numbers` of the robot.
    rows
        :class:`ExperimentRow` per (figure, model), figures in order, models in order.
    sweeps
        Name -> :class:`Sweep` (``"pretension"``, ``"tendon_stiffness"``,
        ``"bending_stiffness"``); empty when not run.
    """

    robot: Robot
    gravity_mps2: F64
    fill_density_kg_m3: float
    pretension_n: float
    pretension_shortening_m: F64
    straight_tensions_n: F64
    stretch_numbers: F64
    rows: tuple[ExperimentRow, ...]
    sweeps: dict[str, Sweep] = field(default_factory=dict)

    @property
    def figures(self) -> tuple[str, ...]:
        """Figure names, in order."""
        return tuple(dict.fromkeys(r.figure for r in self.rows))

    @property
    def models(self) -> tuple[str, ...]:
        """Model names, in order."""
        return tuple(dict.fromkeys(r.model for r in self.rows))

    def row(self, figure: str, model: str) -> ExperimentRow:
        """The row of ``figure`` commanded through ``model``."""
        for r in self.rows:
            if r.figure == figure and r.model == model:
                return r
        raise KeyError(
            f"no row for figure {figure!r} and model {model!r}; figures: "
            f"{', '.join(self.figures)}; models: {', '.join(self.models)}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary of everything but the backbones."""
        return _json({
            "robot": self.robot.name,
            "gravity_mps2": self.gravity_mps2,
            "fill_density_kg_m3": self.fill_density_kg_m3,
            "pretension_n": self.pretension_n,
            "pretension_shortening_m": self.pretension_shortening_m,
            "straight_tensions_n": self.straight_tensions_n,
            "tendon_stiffness_N": self.robot.tendon.stiffness_N,
            "bending_stiffness_Nm2": [s.bending_stiffness_Nm2 for s in self.robot.sections],
            "stretch_numbers": self.stretch_numbers,
            "rows": [r.to_dict() for r in self.rows],
            "sweeps": {k: s.to_dict() for k, s in self.sweeps.items()},
        })

    def to_text(self) -> str:
        """Plain-text tables: the rows, then every sweep."""
        g = self.gravity_mps2
        fill = "empty hose" if self.fill_density_kg_m3 == 0 else "filled"
        delta = ", ".join(f"{1e3 * d:.3f}" for d in self.pretension_shortening_m)
        lines = [
            "The paper's experiments in the mechanics twin",
            f"robot: {self.robot.name}; EA = {self.robot.tendon.stiffness_N:.3g} N; EI = "
            + ", ".join(f"{s.bending_stiffness_Nm2:g}" for s in self.robot.sections)
            + " N·m²; stretch numbers EI/(d² EA) = "
            + ", ".join(f"{p:.3g}" for p in self.stretch_numbers),
            f"gravity ({g[0]:g}, {g[1]:g}, {g[2]:g}) m/s² in B; fill "
            f"{self.fill_density_kg_m3:g} kg/m³ ({fill})",
            f"pretension {self.pretension_n:g} N in the straight hose = shortening ({delta}) mm; "
            "twin's straight-hose tensions ("
            + ", ".join(f"{t:.1f}" for t in self.straight_tensions_n) + ") N",
            "",
            f"{'figure':<20}{'command':<10}{'outcome':<15}{'axis err':>9}{'pos err':>9}"
            f"  {'target theta (deg)':<19}{'twin theta (deg)':<18}{'tensions (N)':<40}slack",
            f"{'':<20}{'':<10}{'':<15}{'(deg)':>9}{'(mm)':>9}",
        ]
        for r in self.rows:
            tgt = "/".join(f"{math.degrees(t):.1f}" for t in r.target_shape[:, 0])
            if r.solved:
                ach = "/".join(f"{math.degrees(t):.1f}" for t in r.achieved_shape[:, 0])
                ten = " ".join(f"{t:.0f}" for t in r.tensions_n)
                slack = ",".join(str(i) for i in r.slack_tendons) or "-"
                lines.append(
                    f"{r.figure:<20}{r.model:<10}{r.outcome:<15}"
                    f"{math.degrees(r.orientation_error_rad):>9.2f}"
                    f"{1e3 * r.position_error_m:>9.1f}  {tgt:<19}{ach:<18}{ten:<40}{slack}"
                )
            else:
                lines.append(f"{r.figure:<20}{r.model:<10}{r.outcome:<15}{'-':>9}{'-':>9}  "
                             f"{tgt:<19}{r.message}")
        lines.append("")
        lines.append("nozzle axes and positions in B (target = that model's FK of the target):")
        for r in self.rows:
            tz, tp = r.target_tip_pose[:3, 2], r.target_tip_pose[:3, 3]
            lines.append(f"  {r.figure} / {r.model}: target axis ({_vec(tz)}) at ({_vec(tp)}) m")
            if r.solved:
                az, ap = r.achieved_tip_pose[:3, 2], r.achieved_tip_pose[:3, 3]
                sec = ", ".join(f"{math.degrees(e):.2f}" for e in r.section_orientation_error_rad)
                ratio = ", ".join(
                    f"{q:.2f}" for q in r.curvature_ratio(np.cumsum(self.robot.lengths_m))
                )
                lines.append(
                    f"  {'':<{len(r.figure) + len(r.model) + 3}}twin   axis ({_vec(az)}) at "
                    f"({_vec(ap)}) m; section-end axis errors ({sec}) deg; "
                    f"curvature end/start per section ({ratio})"
                )
        for s in self.sweeps.values():
            lines.append("")
            lines.append(s.to_text())
        return "\n".join(lines)


def _vec(v: F64) -> str:
    return ", ".join(f"{x:+.4f}" for x in v)


def run_paper_experiment(
    robot: Robot | None = None,
    *,
    pretension_n: float = DEFAULT_PRETENSION_N,
    gravity_mps2: ArrayLike = (0.0, 0.0, 9.81),
    fill_density_kg_m3: float = 0.0,
    figures: Mapping[str, ArrayLike] | None = None,
    models: Sequence[str] = DEFAULT_MODELS,
    sweeps: bool = True,
    quick: bool = False,
    twin_options: Mapping[str, Any] | None = None,
    out_dir: str | Path | None = None,
    write_figures: bool = True,
) -> ExperimentReport:
    """Command each figure's target through each model's IK into the twin and compare.

    Parameters
    ----------
    robot
        Default :meth:`Robot.prototype`.
    pretension_n
        Straight-hose tendon tension, N (see the module docstring); default 100 N.
    gravity_mps2
        In B, m/s²; default the paper's vertical mount ``(0, 0, 9.81)``.
    fill_density_kg_m3
        Mortar in the bore, kg/m³; default 0 (the validation experiments ran empty).
    figures
        Name -> target shape ``(n_sections, 2)``; default ``PAPER_EXPERIMENTS`` (Figs. 6, 7).
    models
        Models whose IK is commanded; default ``("constant", "euler")``.
    sweeps
        Also run :func:`sweep_pretension`, :func:`sweep_tendon_stiffness` and
        :func:`sweep_bending_stiffness` (with this pretension, gravity and fill).
    quick
        Fewer sweep values (the demo).
    twin_options
        Extra keyword arguments of :class:`hoseprint.Twin` (e.g. ``min_bend_radius_m``;
        not gravity or fill, which are arguments here) for the rows (not the sweeps).
    out_dir
        If given, :func:`write_outputs` writes the table, JSON and (``write_figures``) PNGs.

    Returns
    -------
    ExperimentReport
        A command the twin refuses or does not converge on is a row that says so.
    """
    robot, figs, names, fill = _setup(robot, figures, models, fill_density_kg_m3)
    t0 = _nonnegative("pretension_n", pretension_n)
    opts = _twin_options(twin_options)
    twin = Twin(robot, gravity_mps2=gravity_mps2, fill_density_kg_m3=fill, **opts)
    delta = pretension_shortening_m(robot, t0)
    straight = _single(twin, robot.straight_tendon_lengths_m - delta, None)
    straight_t = (
        straight.tensions_n if straight.tensions_n is not None
        else np.full(robot.n_tendons, np.nan)
    )
    rows = []
    for fig, shape in figs.items():
        for n in names:
            lengths = commanded_lengths_m(robot, n, shape, t0)
            rows.append(_row(fig, n, robot, shape, lengths, _single(twin, lengths, None)))
    sw: dict[str, Sweep] = {}
    if sweeps:
        common: dict[str, Any] = {
            "gravity_mps2": gravity_mps2, "fill_density_kg_m3": fill, "figures": figs,
            "models": names, "quick": quick,
        }
        sw["pretension"] = sweep_pretension(robot, **common)
        sw["tendon_stiffness"] = sweep_tendon_stiffness(robot, pretension_n=t0, **common)
        sw["bending_stiffness"] = sweep_bending_stiffness(robot, pretension_n=t0, **common)
    report = ExperimentReport(
        robot=robot,
        gravity_mps2=np.asarray(twin.gravity_mps2, dtype=np.float64),
        fill_density_kg_m3=fill,
        pretension_n=t0,
        pretension_shortening_m=delta,
        straight_tensions_n=straight_t,
        stretch_numbers=stretch_numbers(robot),
        rows=tuple(rows),
        sweeps=sw,
    )
    if out_dir is not None:
        write_outputs(report, out_dir, figures=write_figures)
    return report


def write_outputs(
    report: ExperimentReport,
    out_dir: str | Path,
    *,
    figures: bool = True,
    on_file: Callable[[Path], None] | None = None,
) -> list[Path]:
    """Write ``experiment.txt``, ``experiment.json``, ``robot.toml`` and the figures.

    Figures (``figures=True``): one backbone PNG per figure (target vs twin for every
    model's command) and one PNG per sweep, drawn by :mod:`hoseprint.view.experiment_plots`.
    Returns the paths written; ``on_file`` is called with each.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def done(p: Path) -> None:
        paths.append(p)
        if on_file is not None:
            on_file(p)

    p = out / "experiment.txt"
    p.write_text(report.to_text() + "\n", encoding="utf-8")
    done(p)
    p = out / "experiment.json"
    p.write_text(json.dumps(report.to_dict(), indent=2), encoding="utf-8")
    done(p)
    p = out / "robot.toml"
    report.robot.to_file(p)
    done(p)
    if figures:
        from hoseprint.view.experiment_plots import experiment_figure, sweep_figure

        for fig in report.figures:
            done(experiment_figure(report, fig, out / f"{fig}.png"))
        for name, sweep in report.sweeps.items():
            done(sweep_figure(sweep, out / f"sweep_{name}.png"))
    return paths
