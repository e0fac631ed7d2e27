"""Fit the ``"calibrated"`` model's per-section parameters to measured tip poses.

A measurement is one set of *commanded* tendon lengths and what was observed at the nozzle:
its position in the base frame B (motion capture) and/or its axis, the unit vector
``z_tip`` in B (an IMU on the nozzle). :func:`fit` finds, per section, the curvature exponent
``n`` (curvature ∝ sⁿ) and the actuator gain ``g`` (or, with ``fit_offset=True``, the effective
tendon offset ``d`` in place of the gain) that make :class:`CalibratedModel` predict the
observations best, by bounded nonlinear least squares (``scipy.optimize.least_squares``).

What the data can identify (see ``docs/calibration.md``):

- Only the product ``g_k d_k`` enters the tendon lengths, so gain and offset are one
  parameter; ``fit_offset=True`` fits ``d`` with ``g`` held at the robot's value.
- The tip *orientation* is ``prod_k Rz(phi_k) Ry(theta_k) Rz(-phi_k)`` whatever the curvature
  profile, so orientation-only data identify the gains but not the exponents; those are then
  held at the robot's values.

The measurement file format is CSV, described in :func:`read_measurements`.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from hoseprint.models.base import KinematicModel
from hoseprint.models.calibrated import CalibratedModel
from hoseprint.robot import Robot

__all__ = [
    "CalibrationResult",
    "HoldoutRow",
    "MeasurementFileError",
    "Measurements",
    "PredictionErrors",
    "TwinCalibrationReport",
    "TwinSamples",
    "calibrate_file",
    "fit",
    "generate_twin_measurements",
    "prediction_errors",
    "read_measurements",
    "twin_calibration_demo",
    "write_measurements",
]

F64 = NDArray[np.float64]

POSITION_COLUMNS = ("tip_x_m", "tip_y_m", "tip_z_m")
AXIS_COLUMNS = ("tip_zx", "tip_zy", "tip_zz")
ID_COLUMN = "id"
#: Largest accepted deviation of a measured nozzle axis from unit length (then normalised).
AXIS_NORM_TOLERANCE = 1e-2


class MeasurementFileError(ValueError):
    """A measurement file (or array) is invalid; the message names the line and column."""


# -- measurements ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Measurements:
    """Commanded tendon lengths and the observed nozzle position and/or axis.

    Parameters
    ----------
    lengths_m
        Commanded tendon lengths, m, ``(N, n_tendons)``, tendons in the paper's order.
    tip_position_m
        Observed nozzle position in the base frame B, m, ``(N, 3)``, or None.
    tip_axis
        Observed nozzle axis (unit vector ``z_tip`` in B), ``(N, 3)``, or None. Vectors
        within :data:`AXIS_NORM_TOLERANCE` of unit length are normalised; others are errors.
    ids
        Optional label per row (the CSV ``id`` column).

    Raises
    ------
    MeasurementFileError
        Wrong shapes, no observation at all, non-finite values, non-positive lengths or an
        axis that is not a unit vector; the message names the row and the field.
    """

    lengths_m: F64
    tip_position_m: F64 | None = None
    tip_axis: F64 | None = None
    ids: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        lengths = np.array(self.lengths_m, dtype=np.float64)
        if lengths.ndim != 2 or lengths.shape[0] < 1 or lengths.shape[1] < 1:
            raise MeasurementFileError(
                f"lengths_m must have shape (N, n_tendons) with N >= 1, got {lengths.shape}"
            )
        n = lengths.shape[0]
        _check_finite("lengths_m", lengths, positive=True)
        object.__setattr__(self, "lengths_m", lengths)
        if self.tip_position_m is None and self.tip_axis is None:
            raise MeasurementFileError(
                "measurements need tip_position_m (tip_x_m, tip_y_m, tip_z_m) and/or "
                "tip_axis (tip_zx, tip_zy, tip_zz); got neither"
            )
        if self.tip_position_m is not None:
            pos = np.array(self.tip_position_m, dtype=np.float64)
            if pos.shape != (n, 3):
                raise MeasurementFileError(
                    f"tip_position_m must have shape ({n}, 3), got {pos.shape}"
                )
            _check_finite("tip_position_m", pos, positive=False)
            object.__setattr__(self, "tip_position_m", pos)
        if self.tip_axis is not None:
            axis = np.array(self.tip_axis, dtype=np.float64)
            if axis.shape != (n, 3):
                raise MeasurementFileError(f"tip_axis must have shape ({n}, 3), got {axis.shape}")
            _check_finite("tip_axis", axis, positive=False)
            norm = np.linalg.norm(axis, axis=-1)
            bad = np.abs(norm - 1.0) > AXIS_NORM_TOLERANCE
            if bad.any():
                i = int(np.argmax(bad))
                raise MeasurementFileError(
                    f"tip_axis row {i + 1} must be a unit vector (norm within "
                    f"{AXIS_NORM_TOLERANCE:g} of 1), got norm {float(norm[i])!r}"
                )
            object.__setattr__(self, "tip_axis", axis / norm[:, None])
        if self.ids is not None:
            ids = tuple(str(i) for i in self.ids)
            if len(ids) != n:
                raise MeasurementFileError(f"ids must have {n} entries, got {len(ids)}")
            object.__setattr__(self, "ids", ids)

    def __len__(self) -> int:
        return int(self.lengths_m.shape[0])

    @property
    def n_tendons(self) -> int:
        """Number of tendon-length columns."""
        return int(self.lengths_m.shape[1])

    def subset(self, index: ArrayLike) -> Measurements:
        """The rows ``index`` (an integer array or a boolean mask) as new measurements."""
        idx = np.asarray(index)
        return Measurements(
            lengths_m=self.lengths_m[idx],
            tip_position_m=None if self.tip_position_m is None else self.tip_position_m[idx],
            tip_axis=None if self.tip_axis is None else self.tip_axis[idx],
            ids=None if self.ids is None else tuple(np.asarray(self.ids, dtype=object)[idx]),
        )


def _check_finite(name: str, arr: F64, *, positive: bool) -> None:
    ok = np.isfinite(arr) & (arr > 0.0) if positive else np.isfinite(arr)
    if not ok.all():
        row, col = (int(i) for i in np.argwhere(~ok)[0])
        what = "finite and > 0" if positive else "finite"
        raise MeasurementFileError(
            f"{name} row {row + 1}, column {col + 1} must be {what}, got {float(arr[row, col])!r}"
        )


def _length_columns(n: int) -> tuple[str, ...]:
    return tuple(f"l_{i + 1}_m" for i in range(n))


def read_measurements(path: str | Path, *, n_tendons: int | None = None) -> Measurements:
    """Read a measurement CSV file.

    Format (UTF-8, comma-separated, CSV quoting within a line): lines starting with ``#``
    and blank lines are ignored; the first other line is the header; every later line is
    one pose. Columns, in any order:

    - ``l_1_m`` … ``l_N_m`` (required): commanded tendon lengths, m, paper order;
    - ``tip_x_m, tip_y_m, tip_z_m`` (all three or none): nozzle position in B, m;
    - ``tip_zx, tip_zy, tip_zz`` (all three or none): nozzle axis in B, a unit vector
      (norm within :data:`AXIS_NORM_TOLERANCE` of 1; it is normalised);
    - ``id`` (optional): a free label.

    At least one of the position and axis groups is required, every cell of a present
    column must hold a number, and other columns are errors.

    Parameters
    ----------
    path
        The CSV file.
    n_tendons
        If given, the file must have exactly ``l_1_m`` … ``l_<n_tendons>_m``.

    Returns
    -------
    Measurements

    Raises
    ------
    MeasurementFileError
        Naming the file, the line and the column.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MeasurementFileError(f"measurement file {str(path)!r} does not exist") from None
    # comments and blank lines are dropped before CSV parsing, so a quote in a comment cannot
    # open a field that swallows later lines; each remaining line is one record
    rows = [
        (lineno, next(csv.reader([line])))
        for lineno, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    rows = [(lineno, row) for lineno, row in rows if any(c.strip() for c in row)]
    if not rows:
        raise MeasurementFileError(f"{path}: no header line (the file is empty)")
    head_line, header = rows[0]
    header = [h.strip() for h in header]
    where = f"{path}, line {head_line}"
    seen: set[str] = set()
    for h in header:
        if h in seen:
            raise MeasurementFileError(f"{where}: column {h!r} appears twice")
        seen.add(h)
    n_len = sum(1 for h in header if h.startswith("l_") and h.endswith("_m"))
    if n_tendons is not None and n_len != n_tendons:
        raise MeasurementFileError(
            f"{where}: expected {n_tendons} tendon-length columns l_1_m ... l_{n_tendons}_m "
            f"for this robot, got {n_len}"
        )
    length_cols = _length_columns(n_len)
    allowed = (*length_cols, *POSITION_COLUMNS, *AXIS_COLUMNS, ID_COLUMN)
    for h in header:
        if h not in allowed:
            raise MeasurementFileError(
                f"{where}: unknown column {h!r}; allowed columns are l_1_m ... l_N_m, "
                f"{', '.join(POSITION_COLUMNS)}, {', '.join(AXIS_COLUMNS)}, {ID_COLUMN}"
            )
    if n_len == 0 or any(c not in seen for c in length_cols):
        missing = next((c for c in length_cols if c not in seen), "l_1_m")
        raise MeasurementFileError(f"{where}: missing column {missing!r}")
    groups = {}
    for name, cols in (("position", POSITION_COLUMNS), ("axis", AXIS_COLUMNS)):
        present = [c for c in cols if c in seen]
        if present and len(present) != 3:
            missing = next(c for c in cols if c not in seen)
            raise MeasurementFileError(
                f"{where}: column {present[0]!r} needs {', '.join(cols)}; missing {missing!r}"
            )
        groups[name] = bool(present)
    if not (groups["position"] or groups["axis"]):
        raise MeasurementFileError(
            f"{where}: need the nozzle position ({', '.join(POSITION_COLUMNS)}) and/or the "
            f"nozzle axis ({', '.join(AXIS_COLUMNS)}) columns"
        )
    if len(rows) < 2:
        raise MeasurementFileError(f"{path}: no measurement lines after the header")
    col = {h: j for j, h in enumerate(header)}
    numeric = [h for h in header if h != ID_COLUMN]
    values = np.empty((len(rows) - 1, len(header)))
    ids: list[str] = []
    for r, (lineno, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise MeasurementFileError(
                f"{path}, line {lineno}: expected {len(header)} cells, got {len(row)}"
            )
        for h in numeric:
            cell = row[col[h]].strip()
            try:
                v = float(cell)
            except ValueError:
                raise MeasurementFileError(
                    f"{path}, line {lineno}, column {h}: expected a number, got {cell!r}"
                ) from None
            if not math.isfinite(v):
                raise MeasurementFileError(
                    f"{path}, line {lineno}, column {h}: must be finite, got {cell!r}"
                )
            if h in length_cols and v <= 0.0:
                raise MeasurementFileError(
                    f"{path}, line {lineno}, column {h}: a tendon length must be > 0 m, "
                    f"got {v!r}"
                )
            values[r, col[h]] = v
        if groups["axis"]:
            norm = math.sqrt(sum(values[r, col[c]] ** 2 for c in AXIS_COLUMNS))
            if abs(norm - 1.0) > AXIS_NORM_TOLERANCE:
                raise MeasurementFileError(
                    f"{path}, line {lineno}, columns tip_zx, tip_zy, tip_zz: the nozzle axis "
                    f"must be a unit vector (norm within {AXIS_NORM_TOLERANCE:g} of 1), got "
                    f"norm {norm:.6g}"
                )
        if ID_COLUMN in col:
            ids.append(row[col[ID_COLUMN]].strip())

    def take(cols: Sequence[str]) -> F64:
        return values[:, [col[c] for c in cols]]

    return Measurements(
        lengths_m=take(length_cols),
        tip_position_m=take(POSITION_COLUMNS) if groups["position"] else None,
        tip_axis=take(AXIS_COLUMNS) if groups["axis"] else None,
        ids=tuple(ids) if ID_COLUMN in col else None,
    )


def write_measurements(path: str | Path, measurements: Measurements, *, comment: str = "") -> None:
    """Write measurements in the CSV format of :func:`read_measurements` (``repr`` floats).

    The ``id`` column, if any, comes last (so no line starts with a label that reads as a
    comment) and is quoted where it needs to be (commas, quotes).

    Raises
    ------
    ValueError
        An id with a line break (one line per pose is the format).
    """
    m = measurements
    header = list(_length_columns(m.n_tendons))
    blocks = [m.lengths_m]
    if m.tip_position_m is not None:
        header += POSITION_COLUMNS
        blocks.append(m.tip_position_m)
    if m.tip_axis is not None:
        header += AXIS_COLUMNS
        blocks.append(m.tip_axis)
    data = np.concatenate(blocks, axis=1)
    if m.ids is not None:
        for i, label in enumerate(m.ids):
            if "\n" in label or "\r" in label:
                raise ValueError(f"ids[{i}] must not contain a line break, got {label!r}")
        header.append(ID_COLUMN)
    out = io.StringIO()
    for c in comment.splitlines():
        out.write(f"# {c}\n")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    for i, row in enumerate(data):
        cells = [repr(float(v)) for v in row]
        if m.ids is not None:
            cells.append(m.ids[i])
        writer.writerow(cells)
    Path(path).write_text(out.getvalue(), encoding="utf-8")


# -- prediction errors -------------------------------------------------------------------------
@dataclass(frozen=True)
class PredictionErrors:
    """How far a model's predicted nozzle poses are from the measured ones.

    Attributes
    ----------
    position_m
        Distance between predicted and measured nozzle position per sample, m, ``(N,)``;
        None when the measurements have no positions.
    axis_rad
        Angle between predicted and measured nozzle axis per sample, rad, ``(N,)``; None when
        the measurements have no axes.
    """

    position_m: F64 | None
    axis_rad: F64 | None

    @property
    def rms_position_m(self) -> float | None:
        """Root-mean-square position error, m (None without positions)."""
        return None if self.position_m is None else float(np.sqrt(np.mean(self.position_m**2)))

    @property
    def rms_axis_rad(self) -> float | None:
        """Root-mean-square axis angle error, rad (None without axes)."""
        return None if self.axis_rad is None else float(np.sqrt(np.mean(self.axis_rad**2)))

    def to_dict(self) -> dict[str, float | None]:
        """RMS and largest errors (m, deg) as plain floats."""
        def mx(a: F64 | None) -> float | None:
            return None if a is None else float(np.max(a))

        rms_ax = self.rms_axis_rad
        max_ax = mx(self.axis_rad)
        return {
            "rms_position_m": self.rms_position_m,
            "max_position_m": mx(self.position_m),
            "rms_axis_deg": None if rms_ax is None else math.degrees(rms_ax),
            "max_axis_deg": None if max_ax is None else math.degrees(max_ax),
        }


def _predict(model: KinematicModel, lengths_m: F64) -> F64:
    """Nozzle poses ``(N, 4, 4)`` for commanded lengths (least-squares shape, any residual)."""
    shape = model.shape_from_tendon_lengths(lengths_m, tol_m=np.inf).shape
    return model.tip_pose(shape)


def _angle(a: F64, b: F64) -> F64:
    """Angle between unit vectors along the last axis, rad, accurate at small angles."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def prediction_errors(model: KinematicModel, measurements: Measurements) -> PredictionErrors:
    """Errors of ``model`` (any registered model) on ``measurements``.

    The model maps each row's commanded lengths to a shape (least squares, so slack or
    stretched sets are accepted) and the shape to a nozzle pose in B.
    """
    _check_tendons(model.robot, measurements)
    pose = _predict(model, measurements.lengths_m)
    pos = axis = None
    if measurements.tip_position_m is not None:
        pos = np.linalg.norm(pose[:, :3, 3] - measurements.tip_position_m, axis=-1)
    if measurements.tip_axis is not None:
        axis = _angle(pose[:, :3, 2], measurements.tip_axis)
    return PredictionErrors(pos, axis)


def _check_tendons(robot: Robot, measurements: Measurements) -> None:
    if measurements.n_tendons != robot.n_tendons:
        raise MeasurementFileError(
            f"measurements have {measurements.n_tendons} tendon-length columns, the robot "
            f"{robot.name!r} has {robot.n_tendons} tendons"
        )


# -- fitting ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of :func:`fit`.

    Attributes
    ----------
    robot
        The input robot with the fitted values stored in its sections
        (``curvature_exponent``, ``actuator_gain`` and/or ``effective_offset_m``);
        ``robot.to_file(path)`` writes them.
    exponents, gains, offsets_m
        The calibrated model's parameters per section, ``(n_sections,)`` (fitted or held).
    fitted
        Names of the fitted section keys, e.g. ``("curvature_exponent", "actuator_gain")``.
    std_errors
        One-sigma uncertainty per fitted key, ``(n_sections,)`` each, from the Jacobian at
        the solution scaled by the residual variance (a local, linearised estimate).
    before, after
        Errors on the fitting data with the robot as given (constant curvature where it has
        no calibrated values) and with the fitted values.
    iterations
        Jacobian evaluations of the winning least-squares run (its iterations).
    function_evaluations
        Residual evaluations over all starts.
    converged
        True when the winning run met a tolerance (``least_squares`` status > 0).
    message
        The solver's message.
    cost
        Final ``0.5 * sum(r**2)`` of the normalised residuals.
    """

    robot: Robot
    exponents: F64
    gains: F64
    offsets_m: F64
    fitted: tuple[str, ...]
    std_errors: dict[str, F64]
    before: PredictionErrors
    after: PredictionErrors
    iterations: int
    function_evaluations: int
    converged: bool
    message: str
    cost: float

    @property
    def model(self) -> CalibratedModel:
        """The calibrated model with the fitted parameters."""
        return CalibratedModel(self.robot)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data summary (JSON-ready)."""
        return {
            "fitted": list(self.fitted),
            "curvature_exponent": self.exponents.tolist(),
            "actuator_gain": self.gains.tolist(),
            "effective_offset_m": self.offsets_m.tolist(),
            "std_errors": {k: v.tolist() for k, v in self.std_errors.items()},
            "before": self.before.to_dict(),
            "after": self.after.to_dict(),
            "iterations": self.iterations,
            "function_evaluations": self.function_evaluations,
            "converged": self.converged,
            "message": self.message,
        }

    def to_text(self) -> str:
        """A short human-readable report."""
        lines = []
        for k in range(self.exponents.size):
            parts = [f"n = {self.exponents[k]:.4f}", f"g = {self.gains[k]:.4f}",
                     f"d = {self.offsets_m[k]:.5f} m"]
            lines.append(f"section {k + 1}: " + ", ".join(parts))
        for key, err in self.std_errors.items():
            lines.append(f"  ±1σ {key}: " + ", ".join(f"{e:.3g}" for e in err))

        def row(label: str, e: PredictionErrors) -> str:
            d = e.to_dict()
            out = [f"{label:>6}:"]
            if d["rms_position_m"] is not None:
                out.append(f"rms position {1e3 * d['rms_position_m']:.3f} mm "
                           f"(max {1e3 * d['max_position_m']:.3f})")
            if d["rms_axis_deg"] is not None:
                out.append(f"rms axis {d['rms_axis_deg']:.3f} deg (max {d['max_axis_deg']:.3f})")
            return "  ".join(out)

        lines.append(row("before", self.before))
        lines.append(row("after", self.after))
        lines.append(
            f"{'converged' if self.converged else 'NOT converged'} after {self.iterations} "
            f"iterations ({self.function_evaluations} evaluations): {self.message}"
        )
        return "\n".join(lines)


def _bounds_pair(name: str, bounds: tuple[float, float]) -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high), got {bounds!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{name} must be finite with low < high, got {bounds!r}")
    return lo, hi


def _positive_float(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def fit(
    robot: Robot,
    measurements: Measurements,
    *,
    fit_offset: bool = False,
    fit_exponents: bool | None = None,
    position_sigma_m: float = 1e-3,
    axis_sigma_rad: float = math.radians(0.5),
    exponent_bounds: tuple[float, float] = (0.0, 6.0),
    gain_bounds: tuple[float, float] = (0.2, 5.0),
    offset_bounds_m: tuple[float, float] | None = None,
    max_nfev: int = 200,
) -> CalibrationResult:
    """Fit the calibrated model's per-section parameters to measurements.

    Parameters
    ----------
    robot
        The robot; its calibrated values (if any) are the starting point and the "before".
    measurements
        Commanded tendon lengths with observed nozzle positions and/or axes.
    fit_offset
        Fit the effective offset ``d`` per section instead of the gain ``g`` (held at the
        robot's value, 1 if none). Only ``g d`` is identifiable, so fitting both is refused
        by construction.
    fit_exponents
        Fit the curvature exponents. Default: when positions are measured. Orientation-only
        data cannot identify them (the tip rotation does not depend on the profile), so
        ``True`` without positions is an error.
    position_sigma_m, axis_sigma_rad
        Residual scales: a position error of ``position_sigma_m`` (per coordinate, m) weighs
        as much as an axis error of ``axis_sigma_rad`` (per tangent component, rad). Set
        them to the measurement noise.
    exponent_bounds, gain_bounds
        Bounds of ``n`` and ``g``, the same for every section.
    offset_bounds_m
        Bounds of ``d``, m; default per section ``(0.2 d0, min(5 d0, 0.99 L))`` with ``d0``
        the section's ``tendon_offset_m``.
    max_nfev
        Largest number of residual evaluations per start.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    ValueError
        Bad options, fewer residuals than parameters, a tendon count that does not match the
        robot, or starting values from the robot outside the bounds.

    Notes
    -----
    The residual of each row is ``(p_pred - p_meas) / position_sigma_m`` and
    ``(a_pred - a_meas) / axis_sigma_rad`` (nozzle axes). Three starts are tried, the
    robot's values, constant curvature ``(0, 1)`` and the Euler model ``(1, 2)`` (those inside
    the bounds), and the lowest cost wins.

    Examples
    --------
    >>> import numpy as np
    >>> from hoseprint import Robot, model
    >>> robot = Robot.prototype()
    >>> rng = np.random.default_rng(0)
    >>> shapes = np.stack([rng.uniform(0, 1.5, (30, 2)), rng.uniform(-3, 3, (30, 2))], -1)
    >>> euler = model("euler", robot)
    >>> poses = euler.tip_pose(shapes)
    >>> data = Measurements(euler.tendon_lengths(shapes), poses[:, :3, 3], poses[:, :3, 2])
    >>> result = fit(robot, data)
    >>> np.round(result.exponents, 6), np.round(result.gains, 6)
    (array([1., 1.]), array([2., 2.]))
    """
    _check_tendons(robot, measurements)
    k = robot.n_sections
    has_pos = measurements.tip_position_m is not None
    has_axis = measurements.tip_axis is not None
    if fit_exponents is None:
        fit_exponents = has_pos
    if fit_exponents and not has_pos:
        raise ValueError(
            "fit_exponents=True needs measured positions (tip_x_m, tip_y_m, tip_z_m): the "
            "nozzle orientation does not depend on the curvature exponent"
        )
    pos_sigma = _positive_float("position_sigma_m", position_sigma_m)
    ax_sigma = _positive_float("axis_sigma_rad", axis_sigma_rad)
    if isinstance(max_nfev, bool) or not isinstance(max_nfev, int) or max_nfev < 1:
        raise ValueError(f"max_nfev must be an integer >= 1, got {max_nfev!r}")
    e_lo, e_hi = _bounds_pair("exponent_bounds", exponent_bounds)
    g_lo, g_hi = _bounds_pair("gain_bounds", gain_bounds)
    if e_lo < 0.0:
        raise ValueError(f"exponent_bounds must be >= 0, got {exponent_bounds!r}")
    if g_lo <= 0.0:
        raise ValueError(f"gain_bounds must be > 0, got {gain_bounds!r}")
    given = CalibratedModel(robot)
    n0, g0, d0 = given.exponents, given.section_gains(), given.effective_offsets_m()
    nominal = robot.offsets_m
    lengths = robot.lengths_m
    if fit_offset:
        if offset_bounds_m is None:
            lo2 = 0.2 * nominal
            hi2 = np.minimum(5.0 * nominal, 0.99 * lengths)
        else:
            lo, hi = _bounds_pair("offset_bounds_m", offset_bounds_m)
            if lo <= 0.0 or np.any(hi >= lengths):
                raise ValueError(
                    f"offset_bounds_m must be > 0 and below every section length "
                    f"({lengths.tolist()}), got {offset_bounds_m!r}"
                )
            lo2, hi2 = np.full(k, lo), np.full(k, hi)
        second0, second_name = d0, "effective_offset_m"
    else:
        lo2, hi2 = np.full(k, g_lo), np.full(k, g_hi)
        second0, second_name = g0, "actuator_gain"
    exp_lo, exp_hi = ([np.full(k, e_lo)], [np.full(k, e_hi)]) if fit_exponents else ([], [])
    lower = np.concatenate([*exp_lo, lo2])
    upper = np.concatenate([*exp_hi, hi2])
    n_res = 3 * len(measurements) * (int(has_pos) + int(has_axis))
    if n_res < lower.size:
        raise ValueError(
            f"{len(measurements)} measurement rows give {n_res} residuals, fewer than the "
            f"{lower.size} parameters to fit"
        )

    def unpack(x: F64) -> tuple[F64, F64, F64]:
        n = x[:k] if fit_exponents else n0
        second = x[k:] if fit_exponents else x
        if fit_offset:
            return n, g0, second
        return n, second, d0

    def residuals(x: F64) -> F64:
        n, g, d = unpack(x)
        pose = _predict(CalibratedModel(robot, exponents=n, gains=g, offsets_m=d),
                        measurements.lengths_m)
        parts = []
        if has_pos:
            parts.append(((pose[:, :3, 3] - measurements.tip_position_m) / pos_sigma).ravel())
        if has_axis:
            parts.append(((pose[:, :3, 2] - measurements.tip_axis) / ax_sigma).ravel())
        return np.concatenate(parts)

    x_given = np.concatenate([n0, second0] if fit_exponents else [second0])
    if np.any(x_given < lower) or np.any(x_given > upper):
        raise ValueError(
            f"the robot's starting values {x_given.tolist()} lie outside the bounds "
            f"[{lower.tolist()}, {upper.tolist()}]; widen the bounds or fix the robot file"
        )
    starts = [x_given]
    for n_s, gd_s in ((0.0, 1.0), (1.0, 2.0)):  # constant curvature, the paper's Euler
        second = gd_s * nominal / g0 if fit_offset else np.full(k, gd_s)
        x = np.concatenate([np.full(k, n_s), second] if fit_exponents else [second])
        if np.all(x >= lower) and np.all(x <= upper) and not any(
            np.array_equal(x, s) for s in starts
        ):
            starts.append(x)
    runs = [
        least_squares(
            residuals, x_start, bounds=(lower, upper), method="trf", x_scale="jac",
            max_nfev=max_nfev,
        )
        for x_start in starts
    ]
    nfev = sum(int(r.nfev) for r in runs)
    best = min(runs, key=lambda r: float(r.cost))
    n, g, d = unpack(best.x)
    jac = best.jac
    dof = max(n_res - best.x.size, 1)
    cov = np.linalg.pinv(jac.T @ jac) * (2.0 * best.cost / dof)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    std_errors: dict[str, F64] = {}
    fitted: list[str] = []
    if fit_exponents:
        fitted.append("curvature_exponent")
        std_errors["curvature_exponent"] = std[:k]
    fitted.append(second_name)
    std_errors[second_name] = std[k:] if fit_exponents else std
    sections = []
    for j, s in enumerate(robot.sections):
        changes: dict[str, float] = {}
        if fit_exponents:
            changes["curvature_exponent"] = float(n[j])
        if fit_offset:
            changes["effective_offset_m"] = float(d[j])
        else:
            changes["actuator_gain"] = float(g[j])
        sections.append(replace(s, **changes))
    fitted_robot = replace(robot, sections=tuple(sections))
    after_model = CalibratedModel(fitted_robot)
    return CalibrationResult(
        robot=fitted_robot,
        exponents=after_model.exponents.copy(),
        gains=after_model.section_gains(),
        offsets_m=after_model.effective_offsets_m(),
        fitted=tuple(fitted),
        std_errors=std_errors,
        before=prediction_errors(given, measurements),
        after=prediction_errors(after_model, measurements),
        iterations=int(best.njev) if best.njev is not None else int(best.nfev),
        function_evaluations=nfev,
        converged=bool(best.status > 0),
        message=str(best.message),
        cost=float(best.cost),
    )


def calibrate_file(
    measurements_path: str | Path,
    out_path: str | Path,
    *,
    robot_path: str | Path | None = None,
    fit_offset: bool = False,
    **options: Any,
) -> CalibrationResult:
    """Read measurements, fit, and write the robot with the fitted values as TOML.

    Parameters
    ----------
    measurements_path
        CSV file (:func:`read_measurements`).
    out_path
        Where the calibrated robot TOML is written.
    robot_path
        Robot TOML file; default :meth:`Robot.prototype`.
    fit_offset, **options
        Passed to :func:`fit`.
    """
    robot = Robot.prototype() if robot_path is None else Robot.from_file(robot_path)
    data = read_measurements(measurements_path, n_tendons=robot.n_tendons)
    result = fit(robot, data, fit_offset=fit_offset, **options)
    result.robot.to_file(out_path)
    return result


# -- the demonstration with the mechanics twin ---------------------------------------------------
@dataclass(frozen=True)
class TwinSamples:
    """Measurements generated with the mechanics twin (:func:`generate_twin_measurements`).

    Attributes
    ----------
    measured
        Commanded lengths with the twin's nozzle poses plus noise (what a sensor reports).
    exact
        The same rows without noise (the twin's poses).
    shapes
        The shapes the lengths were commanded for, ``(N, n_sections, 2)``, rad.
    failed
        Sampled poses dropped because the twin did not converge or the command left its
        validity domain (:class:`hoseprint.twin.UnreachableError`).
    """

    measured: Measurements
    exact: Measurements
    shapes: F64
    failed: int


def generate_twin_measurements(
    robot: Robot,
    n_poses: int,
    *,
    rng: np.random.Generator | int | None = None,
    position_noise_m: float = 1e-3,
    axis_noise_rad: float = math.radians(0.5),
    command_model: str = "euler",
    theta_max_rad: float = math.pi / 4,
    pretension_m: float = 0.0,
    gravity_mps2: ArrayLike = (0.0, 0.0, 9.81),
) -> TwinSamples:
    """Command random shapes through a model's IK, solve the twin, add sensor noise.

    Parameters
    ----------
    robot
        The robot (the twin's mechanics come from it).
    n_poses
        Number of shapes sampled; poses where the twin does not converge, or that leave its
        validity domain, are dropped and counted in :attr:`TwinSamples.failed`.
    rng
        Random generator or seed.
    position_noise_m
        Standard deviation of the Gaussian noise on each nozzle coordinate, m.
    axis_noise_rad
        Standard deviation of the Gaussian noise on each component of the nozzle axis before
        it is renormalised, rad (each of the two tangent directions gets this much).
    command_model
        Registered model whose IK turns the sampled shapes into commanded lengths.
    theta_max_rad
        Per-section bending angles are sampled uniformly in ``[0, theta_max_rad]``, bending
        planes uniformly in ``[-pi, pi)``. (Commanded through the Euler model, whose gain is 2,
        the twin bends about twice as far: the default π/4 reaches about π/2, the paper's
        printing trajectory.)
    pretension_m
        Subtracted from every commanded length, m (the drive hauls each tendon in by this
        much more, so fewer tendons go slack).
    gravity_mps2
        Gravity in the base frame B, m/s² (``+z_B`` down for the vertical mount).
    """
    from hoseprint.models import model as get_model
    from hoseprint.twin import Twin, UnreachableError

    if isinstance(n_poses, bool) or not isinstance(n_poses, int) or n_poses < 1:
        raise ValueError(f"n_poses must be an integer >= 1, got {n_poses!r}")
    if not (math.isfinite(position_noise_m) and position_noise_m >= 0.0):
        raise ValueError(f"position_noise_m must be finite and >= 0, got {position_noise_m!r}")
    if not (math.isfinite(axis_noise_rad) and axis_noise_rad >= 0.0):
        raise ValueError(f"axis_noise_rad must be finite and >= 0, got {axis_noise_rad!r}")
    if not (math.isfinite(theta_max_rad) and theta_max_rad > 0.0):
        raise ValueError(f"theta_max_rad must be finite and > 0, got {theta_max_rad!r}")
    if not (math.isfinite(pretension_m) and pretension_m >= 0.0):
        raise ValueError(f"pretension_m must be finite and >= 0, got {pretension_m!r}")
    rng = np.random.default_rng(rng)
    k = robot.n_sections
    shapes = np.stack(
        [rng.uniform(0.0, theta_max_rad, (n_poses, k)), rng.uniform(-np.pi, np.pi, (n_poses, k))],
        axis=-1,
    )
    lengths = get_model(command_model, robot).tendon_lengths(shapes) - pretension_m
    twin = Twin(robot, gravity_mps2=gravity_mps2)
    try:  # the twin solves a batch in order, warm-starting each sample from the previous
        result = twin.solve(lengths_m=lengths, raise_on_failure=False)
        poses = result.tip_pose
        ok = np.asarray(result.converged, dtype=bool)
    except UnreachableError:
        # one command outside the twin's domain stops a batch: solve one by one, drop those
        poses = np.empty((n_poses, 4, 4))
        ok = np.zeros(n_poses, dtype=bool)
        for i in range(n_poses):
            try:
                one = twin.solve(lengths_m=lengths[i], raise_on_failure=False)
            except UnreachableError:
                continue
            ok[i] = bool(one.converged)
            poses[i] = one.tip_pose
    if not ok.any():
        raise RuntimeError(f"the twin converged for none of the {n_poses} sampled poses")
    poses, lengths, shapes = poses[ok], lengths[ok], shapes[ok]
    n = int(ok.sum())
    pos = poses[:, :3, 3]
    axis = poses[:, :3, 2]
    noisy_axis = axis + rng.normal(0.0, axis_noise_rad, (n, 3))
    noisy_axis /= np.linalg.norm(noisy_axis, axis=1, keepdims=True)
    return TwinSamples(
        measured=Measurements(lengths, pos + rng.normal(0.0, position_noise_m, (n, 3)),
                              noisy_axis),
        exact=Measurements(lengths, pos, axis),
        shapes=shapes,
        failed=n_poses - n,
    )


@dataclass(frozen=True)
class HoldoutRow:
    """Held-out errors of one model: against the noisy measurements and the exact twin."""

    name: str
    measured: PredictionErrors
    exact: PredictionErrors


@dataclass(frozen=True)
class TwinCalibrationReport:
    """Outcome of :func:`twin_calibration_demo`.

    Attributes
    ----------
    result
        The fit on the training rows.
    rows
        Held-out errors of the robot as given, the published models and the fitted model.
    n_train, n_test, failed
        Rows used for fitting and for testing; sampled poses the twin dropped.
    position_floor_m, axis_floor_rad
        RMS error a perfect model would show against the noisy rows: ``sqrt(3) sigma_p`` and
        ``sqrt(2) sigma_a``.
    """

    result: CalibrationResult
    rows: tuple[HoldoutRow, ...]
    n_train: int
    n_test: int
    failed: int
    position_floor_m: float
    axis_floor_rad: float

    def row(self, name: str) -> HoldoutRow:
        """The row called ``name``."""
        for r in self.rows:
            if r.name == name:
                return r
        raise KeyError(f"no row {name!r}; rows are {[r.name for r in self.rows]}")

    def to_text(self) -> str:
        """A Markdown table of held-out errors (mm, deg) and the fitted parameters."""
        lines = [
            f"{self.n_train} training and {self.n_test} held-out poses "
            f"({self.failed} sampled poses dropped by the twin); noise floor "
            f"{1e3 * self.position_floor_m:.3f} mm, {math.degrees(self.axis_floor_rad):.3f} deg",
            "",
            "| model | rms position vs measured (mm) | rms axis vs measured (deg) "
            "| rms position vs twin (mm) | rms axis vs twin (deg) |",
            "|---|---:|---:|---:|---:|",
        ]
        for r in self.rows:
            cells = [
                1e3 * (r.measured.rms_position_m or 0.0),
                math.degrees(r.measured.rms_axis_rad or 0.0),
                1e3 * (r.exact.rms_position_m or 0.0),
                math.degrees(r.exact.rms_axis_rad or 0.0),
            ]
            lines.append(f"| {r.name} | " + " | ".join(f"{c:.3f}" for c in cells) + " |")
        lines += ["", "Fit (training rows):", "", self.result.to_text()]
        return "\n".join(lines)


def twin_calibration_demo(
    robot: Robot | None = None,
    *,
    n_train: int = 40,
    n_test: int = 20,
    seed: int = 0,
    fit_offset: bool = False,
    **sample_options: Any,
) -> TwinCalibrationReport:
    """Generate noisy twin measurements, fit on a training set, report held-out errors.

    Parameters
    ----------
    robot
        The robot; default :meth:`Robot.prototype` (uncalibrated, so "before" is CC).
    n_train, n_test
        Poses sampled for fitting and for the held-out test, integers >= 1; poses the twin
        drops shorten the held-out set (the training set keeps ``n_train`` rows while at
        least one row is left to test).
    seed
        Seed of the random generator (shapes and noise).
    fit_offset
        Passed to :func:`fit`.
    **sample_options
        Passed to :func:`generate_twin_measurements` (noise levels, command model, ...).
    """
    from hoseprint.models import model as get_model

    for name, value in (("n_train", n_train), ("n_test", n_test)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    robot = Robot.prototype() if robot is None else robot
    sigma_p = float(sample_options.get("position_noise_m", 1e-3))
    sigma_a = float(sample_options.get("axis_noise_rad", math.radians(0.5)))
    samples = generate_twin_measurements(
        robot, n_train + n_test, rng=np.random.default_rng(seed), **sample_options
    )
    n = len(samples.measured)
    if n < 2:
        raise RuntimeError(
            f"the twin kept {n} of the {n_train + n_test} sampled poses; a fit and a held-out "
            "test need at least 2"
        )
    n_fit = min(n_train, n - 1)  # dropped poses shorten the held-out set first
    train = samples.measured.subset(np.arange(n_fit))
    test_idx = np.arange(n_fit, n)
    result = fit(
        robot, train, fit_offset=fit_offset, position_sigma_m=max(sigma_p, 1e-6),
        axis_sigma_rad=max(sigma_a, 1e-6),
    )
    models = [
        ("robot as given", CalibratedModel(robot)),
        ("constant", get_model("constant", robot)),
        ("euler", get_model("euler", robot)),
        ("calibrated (fitted)", result.model),
    ]
    rows = tuple(
        HoldoutRow(
            name,
            prediction_errors(m, samples.measured.subset(test_idx)),
            prediction_errors(m, samples.exact.subset(test_idx)),
        )
        for name, m in models
    )
    return TwinCalibrationReport(
        result=result,
        rows=rows,
        n_train=n_fit,
        n_test=int(test_idx.size),
        failed=samples.failed,
        position_floor_m=math.sqrt(3.0) * sigma_p,
        axis_floor_rad=math.sqrt(2.0) * sigma_a,
    )
