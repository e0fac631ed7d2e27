"""The hose's first frequency and damping from a ring-down: a tracker's or an IMU's record of
the nozzle swinging freely after a push.

:class:`RingDown` is the record (``t_s`` and the nozzle position and/or axis columns of the
measurement file, optionally the held tendon lengths); :func:`read_ringdown` and
:func:`write_ringdown` read and write its CSV; :func:`fit_ringdown` fits damped sinusoids
to it (least squares, started from the spectrum's peak and the logarithmic decrement of the
swing's peaks); :func:`ringdown_file` is ``hoseprint calibrate RING.csv --model ringdown``
and writes the damping ratio into the robot file's ``[hose]`` table. Method, validation and
numbers: ``docs/calibration.md`` ("The damping and the first frequency from a ring-down").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from hoseprint._checks import finite_array, integer, output_file
from hoseprint._types import F64
from hoseprint.calibrate.measurements import (
    AXIS_COLUMNS,
    AXIS_NORM_TOLERANCE,
    POSITION_COLUMNS,
    MeasurementFileError,
    _read_text,
    _records,
    _write_csv,
)
from hoseprint.errors import HoseprintError
from hoseprint.robot import Robot

__all__ = [
    "TIME_COLUMN",
    "RingDown",
    "RingDownError",
    "RingDownFit",
    "fit_ringdown",
    "read_ringdown",
    "ringdown_file",
    "ringdown_text",
    "twin_frequencies",
    "write_ringdown",
]

TIME_COLUMN = "t_s"
_MIN_SAMPLES = 20
_MIN_CYCLES = 3.0  # the fitted window must hold at least this many periods


class RingDownError(HoseprintError):
    """A ring-down record that cannot be fitted (too short, no swing, ...), named."""


@dataclass(frozen=True)
class RingDown:
    """A ring-down record in the base frame B.

    Parameters
    ----------
    t_s
        Sample times, s, ``(N,)``, increasing.
    tip_position_m
        Nozzle positions, m, ``(N, 3)``, or None.
    tip_axis
        Nozzle axes (unit vectors), ``(N, 3)``, or None (at least one of the two).
    lengths_m
        The tendon lengths the drive held during the record, m, ``(n_tendons,)``, or None
        (then the twin's prediction is not compared).
    """

    t_s: F64
    tip_position_m: F64 | None = None
    tip_axis: F64 | None = None
    lengths_m: F64 | None = None

    def __post_init__(self) -> None:
        t = finite_array("t_s", self.t_s, error=RingDownError)
        if t.ndim != 1 or t.size < 2 or not np.all(np.diff(t) > 0.0):
            raise RingDownError("t_s must be at least 2 increasing times, s")
        object.__setattr__(self, "t_s", t)
        if self.tip_position_m is None and self.tip_axis is None:
            raise RingDownError("a ring-down needs tip_position_m and/or tip_axis")
        for name in ("tip_position_m", "tip_axis"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, finite_array(name, v, shape=(t.size, 3),
                                                            error=RingDownError))
        if self.lengths_m is not None:
            object.__setattr__(self, "lengths_m", finite_array(
                "lengths_m", self.lengths_m, shape=(None,), error=RingDownError))


def read_ringdown(path: str | Path, *, n_tendons: int | None = None) -> RingDown:
    """Read a ring-down CSV: ``t_s``, the position and/or axis columns of the measurement
    file, optionally ``l_1_m`` ... ``l_N_m`` (the held lengths: their mean is kept).

    Raises
    ------
    MeasurementFileError
        Naming the file, the line and the column.
    """
    path = Path(path)
    rows = _records(path, _read_text(path))
    if len(rows) < 2:
        raise MeasurementFileError(f"{path}: needs a header line and at least one sample")
    head_line, header = rows[0]
    header = [h.strip() for h in header]
    where = f"{path}, line {head_line}"
    n_len = sum(1 for h in header if h.startswith("l_") and h.endswith("_m"))
    lengths = [f"l_{i + 1}_m" for i in range(n_len)]
    allowed = (TIME_COLUMN, *POSITION_COLUMNS, *AXIS_COLUMNS, *lengths)
    for h in header:
        if h not in allowed or header.count(h) > 1:
            raise MeasurementFileError(
                f"{where}: {'repeated' if h in allowed else 'unknown'} column {h!r}; allowed "
                f"columns are {TIME_COLUMN}, {', '.join(POSITION_COLUMNS)}, "
                f"{', '.join(AXIS_COLUMNS)}, l_1_m ... l_N_m")
    if TIME_COLUMN not in header:
        raise MeasurementFileError(f"{where}: missing column {TIME_COLUMN!r}")
    if n_tendons is not None and n_len not in (0, n_tendons):
        raise MeasurementFileError(f"{where}: expected 0 or {n_tendons} tendon-length columns, "
                                   f"got {n_len}")
    groups = {}
    for name, cols in (("position", POSITION_COLUMNS), ("axis", AXIS_COLUMNS)):
        present = [c for c in cols if c in header]
        if present and len(present) != 3:
            raise MeasurementFileError(f"{where}: column {present[0]!r} needs "
                                       f"{', '.join(cols)}")
        groups[name] = bool(present)
    if not any(groups.values()):
        raise MeasurementFileError(f"{where}: need the nozzle position and/or axis columns")
    values = np.empty((len(rows) - 1, len(header)))
    for r, (lineno, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise MeasurementFileError(f"{path}, line {lineno}: expected {len(header)} cells, "
                                       f"got {len(row)}")
        for j, h in enumerate(header):
            try:
                values[r, j] = float(row[j])
            except ValueError:
                raise MeasurementFileError(f"{path}, line {lineno}, column {h}: expected a "
                                           f"number, got {row[j].strip()!r}") from None
            if not math.isfinite(values[r, j]):
                raise MeasurementFileError(f"{path}, line {lineno}, column {h}: must be "
                                           f"finite, got {row[j].strip()!r}")
    col = {h: j for j, h in enumerate(header)}
    t = values[:, col[TIME_COLUMN]]
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        raise MeasurementFileError(f"{path}, line {rows[bad[0] + 2][0]}, column {TIME_COLUMN}: "
                                   f"{float(t[bad[0] + 1])!r} s does not increase")
    axis = values[:, [col[c] for c in AXIS_COLUMNS]] if groups["axis"] else None
    if axis is not None:
        norm = np.linalg.norm(axis, axis=1)
        off = np.flatnonzero(np.abs(norm - 1.0) > AXIS_NORM_TOLERANCE)
        if off.size:
            raise MeasurementFileError(
                f"{path}, line {rows[off[0] + 1][0]}, columns tip_zx, tip_zy, tip_zz: the "
                f"nozzle axis must be a unit vector, got norm {norm[off[0]]:.6g}")
        axis = axis / norm[:, None]
    return RingDown(
        t_s=t,
        tip_position_m=values[:, [col[c] for c in POSITION_COLUMNS]] if groups["position"]
        else None,
        tip_axis=axis,
        lengths_m=values[:, [col[c] for c in lengths]].mean(axis=0) if n_len else None,
    )


def write_ringdown(path: str | Path, ringdown: RingDown, *, comment: str = "") -> None:
    """Write a ring-down in the format of :func:`read_ringdown` (``repr`` floats; the held
    lengths, if any, on every row)."""
    rd = ringdown
    header = [TIME_COLUMN]
    blocks = [rd.t_s[:, None]]
    if rd.tip_position_m is not None:
        header += POSITION_COLUMNS
        blocks.append(rd.tip_position_m)
    if rd.tip_axis is not None:
        header += AXIS_COLUMNS
        blocks.append(rd.tip_axis)
    if rd.lengths_m is not None:
        header += [f"l_{i + 1}_m" for i in range(rd.lengths_m.size)]
        blocks.append(np.broadcast_to(rd.lengths_m, (rd.t_s.size, rd.lengths_m.size)))
    data = np.concatenate(blocks, axis=1)
    _write_csv(path, comment, header, ([repr(float(v)) for v in row] for row in data))


# -- the fit -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class RingDownFit:
    """The damped modes fitted to a ring-down (the strongest first).

    Attributes
    ----------
    frequency_hz, damping_ratio
        Per mode: the undamped natural frequency ``sqrt(sigma^2 + omega_d^2) / 2 pi``, Hz, and
        the damping ratio ``sigma / sqrt(sigma^2 + omega_d^2)``, ``(n_modes,)``.
    frequency_std_hz, damping_ratio_std
        Their one-sigma standard errors (the least-squares covariance scaled by each
        channel's residual variance).
    damped_frequency_hz, decay_per_s
        ``omega_d / 2 pi`` and ``sigma``, ``(n_modes,)``.
    log_decrement_damping_ratio, log_decrement_frequency_hz
        The same from the swing's peaks alone (the logarithmic decrement
        ``delta = sigma T_d`` of successive peaks, ``zeta = delta / sqrt(4 pi^2 + delta^2)``,
        and their spacing): the fit's start, reported as a check; NaN where too few peaks.
    direction_b
        Per channel (``"position"``, ``"axis"``), the swing's direction in B (unit).
    amplitude
        Per channel, the first mode's amplitude at the window's start (m; rad).
    residual_rms
        Per channel, the fit's residual RMS (m; rad): the sensor's noise if the model holds.
    start_s, end_s, samples
        The window fitted.
    """

    frequency_hz: F64
    damping_ratio: F64
    frequency_std_hz: F64
    damping_ratio_std: F64
    damped_frequency_hz: F64
    decay_per_s: F64
    log_decrement_damping_ratio: float
    log_decrement_frequency_hz: float
    direction_b: dict[str, F64]
    amplitude: dict[str, float]
    residual_rms: dict[str, float]
    start_s: float
    end_s: float
    samples: int

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        return {
            "frequency_hz": self.frequency_hz.tolist(),
            "frequency_std_hz": self.frequency_std_hz.tolist(),
            "damping_ratio": self.damping_ratio.tolist(),
            "damping_ratio_std": self.damping_ratio_std.tolist(),
            "damped_frequency_hz": self.damped_frequency_hz.tolist(),
            "decay_per_s": self.decay_per_s.tolist(),
            "log_decrement": {"damping_ratio": _none(self.log_decrement_damping_ratio),
                              "frequency_hz": _none(self.log_decrement_frequency_hz)},
            "direction_b": {k: v.tolist() for k, v in self.direction_b.items()},
            "amplitude": dict(self.amplitude), "residual_rms": dict(self.residual_rms),
            "window_s": [self.start_s, self.end_s], "samples": self.samples,
        }


def _none(v: float) -> float | None:
    return None if not math.isfinite(v) else v


def _channels(rd: RingDown, keep: np.ndarray, components: int
              ) -> dict[str, tuple[F64, F64]]:
    """Per channel, the swing projected on its principal directions (centred): the first
    ``components`` of them (a mode pair swings in two directions), and those directions."""
    out = {}
    for name, data in (("position", rd.tip_position_m), ("axis", rd.tip_axis)):
        if data is None:
            continue
        x = data[keep] - data[keep].mean(axis=0)
        vt = np.linalg.svd(x, full_matrices=False)[2]
        for c in range(components):
            key = name if c == 0 else f"{name} {c + 1}"
            out[key] = (x @ vt[c], vt[c])
    return out


def _spectral_peak(t: F64, y: F64) -> float:
    """The frequency of the largest peak of the (zero-padded, Hann-windowed) spectrum, Hz,
    refined by a parabola through the peak and its neighbours."""
    dt = float(np.median(np.diff(t)))
    n = 8 * int(2 ** math.ceil(math.log2(y.size)))
    spec = np.abs(np.fft.rfft((y - y.mean()) * np.hanning(y.size), n))
    spec[0] = 0.0
    k = int(np.argmax(spec[1:-1])) + 1
    a, b, c = spec[k - 1], spec[k], spec[k + 1]
    shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    return (k + shift) / (n * dt)


def _log_decrement(t: F64, y: F64, frequency_hz: float) -> tuple[float, float]:
    """Damping ratio and damped frequency from the swing's peaks alone: the local maxima of
    the record smoothed over an eighth of a period (at least 0.6 periods apart, each refined
    by a parabola), while they stand above the noise; NaN if fewer than three."""
    dt = float(np.median(np.diff(t)))
    width = max(round(0.125 / (frequency_hz * dt)), 1)
    smooth = np.convolve(y, np.ones(width) / width, mode="same")
    noise = float(np.std(np.diff(y))) / math.sqrt(2.0)
    cand = np.flatnonzero((smooth[1:-1] > smooth[:-2]) & (smooth[1:-1] >= smooth[2:])) + 1
    cand = cand[(cand >= width) & (cand < y.size - width)]
    peaks_t: list[float] = []
    peaks_y: list[float] = []
    for j in cand:
        if smooth[j] <= 5.0 * noise / math.sqrt(width):
            break
        if peaks_t and t[j] - peaks_t[-1] < 0.6 / frequency_hz:
            continue
        a, b, c = smooth[j - 1], smooth[j], smooth[j + 1]
        den = a - 2.0 * b + c
        shift = 0.5 * (a - c) / den if den < 0.0 else 0.0
        peaks_t.append(float(t[j] + shift * dt))
        peaks_y.append(float(b - 0.25 * (a - c) * shift))
    if len(peaks_t) < 3:
        return math.nan, math.nan
    slope = np.polyfit(peaks_t, np.log(peaks_y), 1)[0]
    td = float(np.polyfit(np.arange(len(peaks_t)), peaks_t, 1)[0])  # the peaks' spacing
    delta = -slope * td
    return delta / math.sqrt(4 * math.pi**2 + delta**2), 1.0 / td


def _basis(t: F64, nonlinear: F64) -> F64:
    """``(N, 2 n_modes + 1)``: ``e^{-sigma t} cos(omega t)``, ``... sin``, per mode, and 1."""
    cols = []
    for sigma, omega in nonlinear.reshape(-1, 2):
        env = np.exp(-sigma * t)
        cols += [env * np.cos(omega * t), env * np.sin(omega * t)]
    cols.append(np.ones_like(t))
    return np.column_stack(cols)


def _model(t: F64, nonlinear: F64, linear: list[F64]) -> list[F64]:
    b = _basis(t, nonlinear)
    return [b @ c for c in linear]


def _projected(nonlinear: F64, t: F64, ys: list[F64], weights: list[float]) -> F64:
    """The residuals with each channel's amplitudes solved by linear least squares."""
    b = _basis(t, nonlinear)
    out = []
    for y, w in zip(ys, weights, strict=True):
        coef = np.linalg.lstsq(b, y, rcond=None)[0]
        out.append((y - b @ coef) / w)
    return np.concatenate(out)


def fit_ringdown(ringdown: RingDown, *, start_s: float | None = None,
                 end_s: float | None = None, n_modes: int = 1) -> RingDownFit:
    """Fit ``n_modes`` damped sinusoids to the ring-down's swing.

    Each channel (position, axis) is the record projected on its principal direction; the
    channels share each mode's decay ``sigma`` and damped frequency ``omega_d`` and have their
    own amplitudes, phases and offsets. The fit is bounded least squares on
    ``(sigma, omega_d)`` per mode with the amplitudes solved linearly (variable projection),
    started from the spectrum's peak and the logarithmic decrement; the standard errors come
    from the full problem's Jacobian at the solution, each channel weighed by its residual
    variance.

    Parameters
    ----------
    ringdown
        The record.
    start_s, end_s
        The window fitted, s (default: the whole record; start after the push).
    n_modes
        1 (default) or 2 (a split pair at a bent pose beats in one direction).

    Raises
    ------
    RingDownError
        Too few samples or periods in the window, no swing, or a fit that does not settle.
    """
    rd = ringdown
    n_modes = integer("n_modes", n_modes, 1, error=RingDownError)
    if n_modes > 2:
        raise RingDownError(f"n_modes must be 1 or 2, got {n_modes}")
    lo = rd.t_s[0] if start_s is None else float(start_s)
    hi = rd.t_s[-1] if end_s is None else float(end_s)
    keep = (rd.t_s >= lo) & (rd.t_s <= hi)
    if int(keep.sum()) < _MIN_SAMPLES:
        raise RingDownError(f"the window [{lo:g}, {hi:g}] s holds {int(keep.sum())} samples; "
                            f"a ring-down fit needs at least {_MIN_SAMPLES}")
    t = rd.t_s[keep] - rd.t_s[keep][0]
    chans = _channels(rd, keep, n_modes)
    names = list(chans)
    ys = [chans[k][0] for k in names]
    snr = [np.ptp(y) / max(np.std(np.diff(y)), 1e-300) for y in ys]
    main = int(np.argmax(snr))
    if np.ptp(ys[main]) == 0.0:
        raise RingDownError("the record does not move: nothing swings to fit")
    f0 = _spectral_peak(t, ys[main])
    if f0 * t[-1] < _MIN_CYCLES:
        raise RingDownError(f"the window holds {f0 * t[-1]:.2g} periods of the swing "
                            f"({f0:.3g} Hz over {t[-1]:.3g} s); record at least "
                            f"{_MIN_CYCLES:g}")
    zeta_ld, f_ld = _log_decrement(t, ys[main] - np.mean(ys[main]), f0)
    zeta0 = zeta_ld if math.isfinite(zeta_ld) and zeta_ld > 0 else 0.05
    start = [zeta0 * 2 * math.pi * f0, 2 * math.pi * f0]
    if n_modes == 2:  # the pair's other member: the peak of the other swing direction
        others = [j for j, k in enumerate(names) if k.endswith(" 2")]
        f1 = _spectral_peak(t, ys[max(others, key=lambda j: snr[j])]) if others else f0
        if abs(f1 / f0 - 1.0) < 0.01:
            f1 = 1.03 * f0
        start += [zeta0 * 2 * math.pi * f1, 2 * math.pi * f1]
    x0 = np.array(start)
    nyquist = math.pi / float(np.median(np.diff(t)))
    bounds = (np.zeros(x0.size), np.tile([np.inf, nyquist], n_modes))
    weights = [float(np.std(y)) or 1.0 for y in ys]
    for _ in range(2):  # unit weights, then each channel's residual RMS
        sol = least_squares(_projected, x0, bounds=bounds, args=(t, ys, weights),
                            x_scale=np.abs(x0) + 1e-3, method="trf")
        x0 = sol.x
        res = _projected(sol.x, t, ys, weights).reshape(len(ys), -1) * np.array(weights)[:, None]
        weights = [float(np.sqrt(np.mean(r**2))) or 1.0 for r in res]
    if not sol.success:
        raise RingDownError(f"the ring-down fit did not settle: {sol.message}")
    return _result(t, ys, weights, sol.x, names, chans, rd.t_s[keep], (zeta_ld, f_ld))


def _result(t: F64, ys: list[F64], weights: list[float], x: F64, names: list[str],
            chans: dict[str, tuple[F64, F64]], times: F64, ld: tuple[float, float]
            ) -> RingDownFit:
    """The fit's numbers and their standard errors (the full problem's Jacobian)."""
    b = _basis(t, x)
    coefs = [np.linalg.lstsq(b, y, rcond=None)[0] for y in ys]
    n_nl = x.size

    def full(p: F64) -> F64:
        nl, rest = p[:n_nl], p[n_nl:].reshape(len(ys), -1)
        pred = _model(t, nl, list(rest))
        return np.concatenate([(y - m) / w for y, m, w in zip(ys, pred, weights, strict=True)])

    p0 = np.concatenate([x, *coefs])
    r0 = full(p0)
    jac = np.empty((r0.size, p0.size))
    for j in range(p0.size):
        h = 1e-6 * max(abs(p0[j]), 1e-3)
        dp = p0.copy()
        dp[j] += h
        jac[:, j] = (full(dp) - r0) / h
    dof = max(r0.size - p0.size, 1)
    cov = np.linalg.pinv(jac.T @ jac)[:n_nl, :n_nl] * (float(r0 @ r0) / dof)
    sigma, omega = x[0::2], x[1::2]
    wn = np.hypot(sigma, omega)
    freq, zeta = wn / (2 * math.pi), sigma / wn
    f_sd, z_sd = np.empty(sigma.size), np.empty(sigma.size)
    for k in range(sigma.size):
        c = cov[2 * k: 2 * k + 2, 2 * k: 2 * k + 2]
        g_f = np.array([sigma[k], omega[k]]) / (2 * math.pi * wn[k])
        g_z = np.array([omega[k] ** 2, -sigma[k] * omega[k]]) / wn[k] ** 3
        f_sd[k] = math.sqrt(max(float(g_f @ c @ g_f), 0.0))
        z_sd[k] = math.sqrt(max(float(g_z @ c @ g_z), 0.0))
    order = np.argsort([-np.hypot(*coefs[0][2 * k: 2 * k + 2]) for k in range(sigma.size)])
    return RingDownFit(
        frequency_hz=freq[order], damping_ratio=zeta[order], frequency_std_hz=f_sd[order],
        damping_ratio_std=z_sd[order], damped_frequency_hz=omega[order] / (2 * math.pi),
        decay_per_s=sigma[order],
        log_decrement_damping_ratio=ld[0], log_decrement_frequency_hz=ld[1],
        direction_b={k: chans[k][1] for k in names},
        amplitude={k: float(np.hypot(*c[2 * order[0]: 2 * order[0] + 2]))
                   for k, c in zip(names, coefs, strict=True)},
        residual_rms=dict(zip(names, weights, strict=True)),
        start_s=float(times[0]), end_s=float(times[-1]), samples=int(t.size),
    )


def twin_frequencies(robot: Robot, lengths_m: F64, *, count: int = 2,
                     gravity_mps2: Any = (0.0, 0.0, 9.81)) -> F64:
    """The lowest natural frequencies, Hz, the twin of ``robot`` predicts for the hose held
    at ``lengths_m`` (hanging; tendons held through the servo gains, docs/dynamics.md)."""
    from hoseprint.twin import Twin, linearise

    twin = Twin(robot, gravity_mps2=gravity_mps2)
    lin = linearise(twin, twin.solve(lengths_m=lengths_m), n_modes=count)
    return np.asarray(lin.modes.frequencies_hz[:count], dtype=np.float64)


def ringdown_text(fit: RingDownFit, predicted_hz: F64 | None = None) -> str:
    """A short report of a ring-down fit (and of the twin's prediction, when given)."""
    lines = [f"ring-down {fit.start_s:.3f} .. {fit.end_s:.3f} s, {fit.samples} samples"]
    for k in range(fit.frequency_hz.size):
        lines.append(
            f"mode {k + 1}: natural frequency {fit.frequency_hz[k]:.4f} ± "
            f"{fit.frequency_std_hz[k]:.2g} Hz, damping ratio {fit.damping_ratio[k]:.4f} ± "
            f"{fit.damping_ratio_std[k]:.2g} (damped {fit.damped_frequency_hz[k]:.4f} Hz, "
            f"decay {fit.decay_per_s[k]:.4g} /s)")
    if math.isfinite(fit.log_decrement_damping_ratio):
        lines.append(f"logarithmic decrement of the peaks: damping ratio "
                     f"{fit.log_decrement_damping_ratio:.4f}, "
                     f"{fit.log_decrement_frequency_hz:.4f} Hz (a check)")
    for name, rms in fit.residual_rms.items():
        unit, scale = ("mm", 1e3) if name == "position" else ("deg", math.degrees(1.0))
        lines.append(f"{name}: amplitude {scale * fit.amplitude[name]:.4g} {unit}, residual "
                     f"rms {scale * rms:.3g} {unit}, along {np.round(fit.direction_b[name], 3)}"
                     " (B)")
    if predicted_hz is not None:
        lines.append("the robot file's twin at these lengths (held through the servos): "
                     + ", ".join(f"{f:.4f}" for f in predicted_hz) + " Hz")
    return "\n".join(lines)


def ringdown_file(path: str | Path, out_path: str | Path | None = None, *,
                  robot_path: str | Path | None = None, start_s: float | None = None,
                  end_s: float | None = None, n_modes: int = 1) -> tuple[RingDownFit, Robot]:
    """Read a ring-down CSV, fit it, and (with ``out_path``) write the robot file with the
    first mode's damping ratio in its ``[hose] damping_ratio``.

    Returns
    -------
    fit, robot
        The fit and the robot with the identified damping ratio.

    Raises
    ------
    OutputError, MeasurementFileError, RingDownError
    """
    out = None if out_path is None else output_file("out_path", out_path, "the robot TOML file")
    robot = Robot.prototype() if robot_path is None else Robot.from_file(robot_path)
    rd = read_ringdown(path, n_tendons=robot.n_tendons)
    fit = fit_ringdown(rd, start_s=start_s, end_s=end_s, n_modes=n_modes)
    identified = replace(robot, hose=replace(robot.hose, damping_ratio=float(fit.damping_ratio[0]),
                                             damping_source="ring-down"))
    if out is not None:
        identified.to_file(out)
    return fit, identified
