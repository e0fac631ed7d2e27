"""As printed, in motion (issue 19 item 5, docs/dynamics.md): one layer of the sharp-cornered
square (``examples/square_twin.toml``) planned with the twin for the full hose, unshaped and
EI-shaped, printed on the sim's dynamic, filled plant and on its static twin plant
(``studies.as_printed.print_in_motion``), and measured at the corners.

References, none of them the planner's own prediction:

- **the residual vibration of a stop** at the hose's first mode, in closed form: a nozzle
  decelerated at ``a`` for ``T = v / a`` to rest leaves an undamped oscillator of angular
  frequency ``w`` ringing by ``(2 a / w**2) |sin(w T / 2)|`` about its rest. ``w`` is the
  first bending mode of the full twin linearised at the corner's commanded lengths
  (``twin.linearise``, validated against the beam references in tests/test_dynamics.py), the
  one whose nozzle moves along the incoming leg. The sway is the dynamic plant's as-printed
  nozzle less the static plant's at the same row (same program, same drive: what is left is
  the hose's motion), along the incoming leg, i.e. across the outgoing one;
- **the static twin plant** (a hose that cannot sway): the drive's own floor at the corners;
- **the square's geometry**: each corner's error recomputed here as the distance of the
  printed points to the square's four sides (the G-code's corners at the layer's height).

The first test leaves the drive's following error in (``[dynamics] following = "none"``: the
shaping's own effect); the second commands it away (``"compensated"``, the twin plans'
default) and holds issue 19's target: shaped, the largest error at a corner ≤ 1 mm on the
dynamic, filled plant with the prototype's encoders.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from hoseprint import Robot, Twin
from hoseprint.frames import R_WB
from hoseprint.process import PAPER_MIX
from hoseprint.runner.journal import AppliedRows, read_journal
from hoseprint.studies.as_printed import CORNER_RADIUS_M, MotionRun, print_in_motion
from hoseprint.twin import linearise

ROOT = Path(__file__).resolve().parents[1]
#: The mortar the job plans for and the sim's line is primed with: the paper mix's.
MORTAR = PAPER_MIX.per_cubic_metre().fresh_density_kg_m3
#: The square's corners in W (square.gcode, offset 0, scale 1), in the order printed: the
#: layer starts and ends at the last one.
CORNERS = np.array([[0.15, -0.15], [0.15, 0.15], [-0.15, 0.15], [-0.15, -0.15]])
SPEED_MPS, ACCEL_MPS2 = 0.05, 0.25
#: The tendon length of one encoder count on the prototype, m (46 µm).
PROTO_COUNT_M = Robot.prototype().drive.metres_per_count
#: How long after a stop the ringing is fitted, s (about 5 periods; it decays by ~4).
WINDOW_S = 1.5


def _one_layer(tmp: Path) -> dict:
    """examples/square_twin.toml with its G-code cut to the first layer."""
    lines = (ROOT / "examples" / "square.gcode").read_text().splitlines()
    second = [i for i, line in enumerate(lines) if line.startswith(";LAYER_CHANGE")][1]
    (tmp / "one_layer.gcode").write_text("\n".join(lines[:second]) + "\n")
    table = tomllib.loads((ROOT / "examples" / "square_twin.toml").read_text())
    table["path"]["file"] = str(tmp / "one_layer.gcode")
    assert table["process"]["speed_mps"] == SPEED_MPS
    table["process"]["accel_mps2"] = ACCEL_MPS2  # the default, written out for the reference
    return table


def _rows(run: MotionRun) -> AppliedRows:
    return read_journal(Path(run.run.plan_dir) / "journal.sqlite").rows


def _stops(rows: AppliedRows) -> list[tuple[int, np.ndarray]]:
    """The row at which the planned nozzle stands at each turning corner, and the incoming
    leg's direction there."""
    out = []
    for c in range(3):
        k = int(np.argmin(np.linalg.norm(rows.nozzle_w[:, :2] - CORNERS[c], axis=1)))
        assert np.linalg.norm(rows.nozzle_w[k, :2] - CORNERS[c]) < 1e-5
        leg = CORNERS[c] - CORNERS[c - 1]
        out.append((k, leg / np.linalg.norm(leg)))
    return out


def _sway_windows(dyn: AppliedRows, static: AppliedRows) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per turning corner: time since the stop (s) and the sway across the outgoing leg (m)
    over :data:`WINDOW_S`."""
    np.testing.assert_array_equal(dyn.row, static.row)  # the same program, every row run
    out = []
    for k, u in _stops(dyn):
        t = dyn.t_s - dyn.t_s[k]
        w = (t >= 0.0) & (t <= WINDOW_S)
        out.append((t[w], (dyn.printed_w[w, :2] - static.printed_w[w, :2]) @ u))
    return out


def _basis(t: np.ndarray, sigma: float, omega: float) -> np.ndarray:
    e = np.exp(-sigma * t)
    return np.column_stack([e * np.cos(omega * t), e * np.sin(omega * t), np.ones_like(t), t])


def _ringing(windows: list[tuple[np.ndarray, np.ndarray]], sigma: float, omega: float
             ) -> np.ndarray:
    """Each corner's complex amplitude of a ring ``e^(-sigma t) cos(omega t + phase)`` (plus an
    offset and a drift: the drive's lag), least squares, m."""
    amps = []
    for t, y in windows:
        c = np.linalg.lstsq(_basis(t, sigma, omega), y, rcond=None)[0]
        amps.append(complex(c[0], c[1]))
    return np.array(amps)


def _fit_ring(windows: list[tuple[np.ndarray, np.ndarray]], omega0: float
              ) -> tuple[float, float]:
    """One decay rate (1/s) and angular frequency (rad/s) for every corner's ring."""
    def residual(x: np.ndarray) -> np.ndarray:
        out = []
        for t, y in windows:
            b = _basis(t, *x)
            out.append(b @ np.linalg.lstsq(b, y, rcond=None)[0] - y)
        return np.concatenate(out)
    sol = least_squares(residual, [2.0, omega0])
    assert sol.success
    return float(sol.x[0]), float(sol.x[1])


def _first_modes(rows: AppliedRows) -> list[float]:
    """At each turning corner, the full twin's first bending mode (Hz) along the incoming leg,
    linearised at the corner's commanded lengths (the drives holding them through their
    gains)."""
    twin = Twin(Robot.prototype(), R_WB.T @ np.array([0.0, 0.0, -9.81]),
                fill_density_kg_m3=MORTAR)
    out = []
    for k, u in _stops(rows):
        modes = linearise(twin, twin.solve(lengths_m=rows.commanded_m[k])).modes
        pair = modes.nozzle_direction_b[:2] @ R_WB.T
        out.append(float(modes.frequencies_hz[int(np.argmax(np.abs(pair[:, :2] @ u)))]))
    return out


def _square_corner_errors(rows: AppliedRows) -> np.ndarray:
    """Each corner's largest distance of a printed point to the square's sides (at the
    layer's height), over the points planned within CORNER_RADIUS_M of it."""
    z = float(np.median(rows.nozzle_w[rows.printing, 2]))
    a = np.column_stack([CORNERS, np.full(4, z)])
    b = np.roll(a, -1, axis=0)
    p = rows.printed_w[rows.printing]
    d = b - a
    s = np.clip(np.einsum("pci,ci->pc", p[:, None, :] - a, d) / np.sum(d * d, axis=1), 0, 1)
    dist = np.linalg.norm(p[:, None, :] - (a + s[..., None] * d), axis=2).min(axis=1)
    near = np.linalg.norm(rows.nozzle_w[rows.printing, None, :2] - CORNERS, axis=2)
    return np.array([dist[near[:, c] <= CORNER_RADIUS_M].max() for c in range(4)])


@pytest.mark.slow
def test_shaping_takes_the_hoses_sway_out_of_the_corners(tmp_path: Path) -> None:
    jobs = {"square": (_one_layer(tmp_path), CORNERS)}
    runs = {(r.plant, r.shaper): r
            for plant in ("dynamic", "twin")
            for r in print_in_motion(jobs, tmp_path / plant, shapers=("none", "ei"),
                                     plant=plant, following="none")}
    rows = {key: _rows(r) for key, r in runs.items()}

    # corner_errors is the as-printed distance to the square's own sides, near each corner
    for key, r in runs.items():
        np.testing.assert_allclose(r.corner_errors_m, _square_corner_errors(rows[key]),
                                   atol=1e-5, err_msg=str(key))

    # unshaped, the dynamic plant rings after every stop at the hose's first mode, by what a
    # mode of that frequency is left with after the nozzle's deceleration
    f1 = np.array(_first_modes(rows["dynamic", "none"]))
    w1 = 2.0 * np.pi * f1
    t_stop = SPEED_MPS / ACCEL_MPS2
    predicted = 2.0 * ACCEL_MPS2 / w1**2 * np.abs(np.sin(w1 * t_stop / 2.0))
    unshaped = _sway_windows(rows["dynamic", "none"], rows["twin", "none"])
    sigma, omega = _fit_ring(unshaped, float(w1.mean()))
    assert omega / (2.0 * np.pi) == pytest.approx(f1.mean(), rel=0.05)
    # the loaded motors' back-EMF damps the held hose more than its assumed 5 %
    # (docs/dynamics.md: the coupled eigenvalue's zeta 0.087 full)
    assert 0.04 <= sigma / omega <= 0.15
    ring = _ringing(unshaped, sigma, omega)
    # the stop's ring is the same at every corner (the same deceleration, nearly the same
    # mode): averaged over the corners it is kept, the drive's count hunting is not
    assert abs(ring.mean()) == pytest.approx(predicted.mean(), rel=0.2)
    assert np.all(np.abs(ring) == pytest.approx(predicted, rel=0.35))

    # shaped, that ring is gone
    shaped = _ringing(_sway_windows(rows["dynamic", "ei"], rows["twin", "ei"]), sigma, omega)
    assert abs(shaped.mean()) <= 0.3 * abs(ring.mean())

    # at the corners: unshaped the sway adds to the drive's floor (the static plant's error at
    # the same corners); shaped the corner error is that floor
    worst = {key: max(r.corner_errors_m) for key, r in runs.items()}
    assert worst["dynamic", "none"] >= worst["twin", "none"] + 0.3e-3
    assert worst["dynamic", "ei"] <= worst["twin", "ei"] + 0.15e-3


@pytest.mark.slow
def test_compensating_the_drives_following_error_meets_a_millimetre_at_the_corners(
        tmp_path: Path) -> None:
    """EI-shaped, one layer: the set-points carrying the board's predicted following error
    print within 1 mm of the square at every corner on the dynamic, filled plant, and on the
    static twin plant (the drive's floor) well inside the uncompensated plan's error."""
    jobs = {"square": (_one_layer(tmp_path), CORNERS)}
    runs = {(plant, following): print_in_motion(jobs, tmp_path / plant, shapers=("ei",),
                                                plant=plant, following=following)[0]
            for plant, following in (("dynamic", "compensated"), ("twin", "compensated"),
                                     ("twin", "none"))}
    for key, r in runs.items():
        assert r.following == key[1]
        np.testing.assert_allclose(r.corner_errors_m, _square_corner_errors(_rows(r)),
                                   atol=1e-5, err_msg=str(key))
    # the tendons follow the plan: the uncompensated run's commands are the planned lengths
    # (the same plan unshifted); the encoders' lengths lag them by counts uncompensated and
    # by less than a count compensated (46 µm a count)
    planned = _rows(runs["twin", "none"]).commanded_m
    lag = {key: np.sqrt(np.mean((_rows(runs[key]).measured_m - planned) ** 2, axis=0))
           for key in (("twin", "none"), ("twin", "compensated"))}
    assert np.all(lag["twin", "none"] >= 1.5 * PROTO_COUNT_M)
    assert np.all(lag["twin", "compensated"] <= 0.3 * lag["twin", "none"])
    assert np.all(lag["twin", "compensated"] <= 0.6 * PROTO_COUNT_M)
    worst = {key: max(r.corner_errors_m) for key, r in runs.items()}
    assert worst["dynamic", "compensated"] <= 1.0e-3  # issue 19's target (0.94 mm measured)
    # the drive's floor: 1.08 mm uncompensated, 0.54 mm compensated
    assert worst["twin", "compensated"] <= 0.7 * worst["twin", "none"]
    assert worst["twin", "compensated"] <= 0.7e-3
    # the whole layer too
    assert (runs["twin", "compensated"].run.path_error_rms_m
            <= 0.7 * runs["twin", "none"].run.path_error_rms_m)
