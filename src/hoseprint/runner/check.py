"""Checks of a program against a robot before the runner sends its first frame.

The program is read in chunks (:func:`~hoseprint.plan.pipeline.programfile.iter_program`): every
set-point's tendon lengths inside the travel, the speeds and accelerations between them
within the drive's limits (as the planner checks them, and in whole counts as the board
checks them), the pump flow within the pump's range. ``docs/runner.md``, "Before the first
frame".
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoseprint.drive.mapping import DriveLimitError, DriveMap
from hoseprint.errors import HoseprintError
from hoseprint.plan.pipeline.programfile import iter_program
from hoseprint.robot import Robot

__all__ = ["BOARD_SETPOINT_HZ", "INDEX_STRIDE", "MAX_SETPOINTS", "RATE_WINDOW",
           "ProgramCheckError", "ProgramInfo", "check_program", "program_sha256",
           "robot_sha256"]

#: Board indices per program row: row ``k`` is sent as index ``(k + 1) · INDEX_STRIDE``; the
#: gap below it holds the approach set-points of a job that starts at row ``k``.
INDEX_STRIDE = 1024

#: The longest program the board's 32-bit index holds at :data:`INDEX_STRIDE`.
MAX_SETPOINTS = 0xFFFFFFFE // INDEX_STRIDE - 2

_TOL = 1.0 + 1e-9  # the planner's relative rounding allowance

#: The set-point rate the board carries beside its 1 kHz loop, set-points/s (the firmware's
#: ``HP_SETPOINT_HZ_MAX``, reported in ``HELLO_REPLY``; measured in simavr, docs/benchmarks.md).
BOARD_SETPOINT_HZ = 100

#: Set-points over which the rate is judged: the board's queue (64) absorbs a burst shorter.
RATE_WINDOW = 64


class ProgramCheckError(HoseprintError):
    """A program that this robot cannot run (names the file, the set-point and the limit)."""


@dataclass(frozen=True)
class ProgramInfo:
    """What the pre-flight check learnt of a program.

    Attributes
    ----------
    path
        The file.
    n_setpoints
        Rows.
    t_first_s, t_last_s
        Program time of the first and the last set-point, s.
    n_layers
        ``max(layer) + 1``.
    sha256
        SHA-256 (hex) of the file's bytes.
    first_printing_row, first_printing_flow_lpm
        The first row that prints with a positive flow and its flow, L/min (-1 and 0.0 when
        none does).
    meta
        The header's values.
    print_flow_lpm
        The print's flow: the largest flow of a printing row, L/min (the line is primed at it;
        0.0 when nothing prints).
    layer_print_z_m
        Per layer, the platform's height at its first printing row (at its last row when it
        does not print), m: where a manual platform must be for the layer.
    peak_setpoint_hz
        The highest set-point rate over any :data:`RATE_WINDOW` set-points.
    """

    path: Path
    n_setpoints: int
    t_first_s: float
    t_last_s: float
    n_layers: int
    sha256: str
    first_printing_row: int = -1
    first_printing_flow_lpm: float = 0.0
    meta: dict[str, str] = field(default_factory=dict)
    peak_setpoint_hz: float = 0.0
    print_flow_lpm: float = 0.0
    layer_print_z_m: dict[int, float] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Program time from the first to the last set-point, s."""
        return self.t_last_s - self.t_first_s


def program_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes (the program's identity in the journal)."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def robot_sha256(robot: Robot) -> str:
    """SHA-256 (hex) of the robot's canonical TOML (what :meth:`Robot.to_file` writes)."""
    import tomli_w

    return hashlib.sha256(tomli_w.dumps(robot.to_dict()).encode("utf-8")).hexdigest()


def _check_platform(p: Path, dmap: DriveMap, z_m: np.ndarray, offset: int,
                    tail: np.ndarray, t_ms: np.ndarray) -> np.ndarray:
    """The motorised axis' targets of one chunk within its travel and speed (the board's
    checks, before the first frame); returns the last step target, the next chunk's tail."""
    pm = dmap.platform
    assert pm is not None
    try:
        steps = np.concatenate([tail, pm.z_to_steps(z_m)])
    except DriveLimitError as e:
        raise ProgramCheckError(f"{p}: set-points {offset}…: {e}") from None
    try:
        pm.check_steps_motion(steps, t_ms)
    except DriveLimitError as e:
        row = offset - len(tail) + int(e.setpoint)
        raise ProgramCheckError(
            f"{p}: set-point {row}: the platform moves at {e.value:.6g} steps/s, more than "
            f"the axis' {e.limit} steps/s ([drive.platform] max_speed_mps "
            f"{pm.max_speed_mps:g}): the program was not planned for this axis; plan it "
            f"again with this robot file (the planner times the platform within its "
            f"limits)") from None
    return steps[-1:]


def _check_rate(p: Path, t_ms: np.ndarray, first: int, max_hz: float) -> float:
    """The highest set-point rate over :data:`RATE_WINDOW` consecutive set-points of
    ``t_ms`` (row ``first`` is ``t_ms[0]``), set-points/s; a :class:`ProgramCheckError`
    naming the set-point, the rate and the limit when it is over ``max_hz``."""
    k = RATE_WINDOW
    if len(t_ms) <= k:
        return 0.0
    span = t_ms[k:] - t_ms[:-k]  # ms for k set-points after each
    rate = k * 1000.0 / np.maximum(span, 1)
    j = int(np.argmax(rate))
    if rate[j] > max_hz * _TOL:
        raise ProgramCheckError(
            f"{p}: set-points {first + j}…{first + j + k}: {rate[j]:.1f} set-points/s over "
            f"{k} set-points ({int(span[j])} ms), more than the {max_hz:g} set-points/s the "
            f"board carries beside its 1 kHz loop: plan it with a longer set-point period "
            f"(docs/benchmarks.md, \"The board's CPU\")")
    return float(rate[j])


def check_program(path: str | Path, robot: Robot, chunk_rows: int = 8192,
                  max_setpoint_hz: float = BOARD_SETPOINT_HZ) -> ProgramInfo:
    """Check a whole program against ``robot`` (one pass over the file, in chunks).

    Raises
    ------
    ProgramFormatError
        A malformed or truncated file (from the reader: the line and the column named).
    ProgramCheckError
        A program for another robot (its name in the header, the tendon count), a length past
        a tendon's travel, a speed or acceleration past the drive's limits, a step shorter
        than the board's millisecond, a flow outside ``[0, pump_full_flow_lpm]`` L/min (the
        robot file's ``[drive]``), more
        set-points than :data:`MAX_SETPOINTS`, a set-point rate over ``max_setpoint_hz`` over
        any :data:`RATE_WINDOW` set-points (the board's CPU carries no more beside its loop).
    """
    p = Path(path)
    peak = 0.0
    tail_r = np.empty(0, dtype=np.int64)  # the last RATE_WINDOW times, for the rate
    dmap = DriveMap.from_robot(robot)
    n = dmap.n_tendons
    lo = dmap.straight_m + dmap.travel_min_m
    hi = dmap.straight_m + dmap.travel_max_m
    offset = 0
    tail_l = np.empty((0, n))
    tail_t = np.empty(0)
    tail_c = np.empty((0, n), dtype=np.int64)
    tail_ms = np.empty(0, dtype=np.int64)
    tail_p = np.empty(0, dtype=np.int64)  # platform steps (a motorised axis)
    t_first = math.nan
    t_last = math.nan
    layers = 0
    first_print = (-1, 0.0)
    print_flow = 0.0
    layer_z: dict[int, float] = {}
    layer_printed: set[int] = set()
    meta: dict[str, str] = {}
    for chunk in iter_program(p, chunk_rows):
        if offset == 0:
            meta = dict(chunk.meta)
            planned = meta.get("robot")
            if planned is not None and planned != robot.name:
                raise ProgramCheckError(
                    f"{p}: the program was planned for robot {planned!r}, this robot is "
                    f"{robot.name!r}")
        m = chunk.n_setpoints
        if m == 0:
            break
        L = chunk.tendon_lengths_m
        if L.shape[1] != n:
            raise ProgramCheckError(
                f"{p}: the program has {L.shape[1]} tendon lengths per set-point (l_1_m … "
                f"l_{L.shape[1]}_m), robot {robot.name!r} has {n} tendons: a program for "
                f"another robot")
        bad = (L < lo - 1e-12) | (L > hi + 1e-12)
        if bad.any():
            k, i = np.argwhere(bad)[0]
            raise ProgramCheckError(
                f"{p}: set-point {offset + k}, tendon {i + 1}: length {float(L[k, i])!r} m is "
                f"outside the travel [{lo[i]:.6f}, {hi[i]:.6f}] m of robot {robot.name!r}")
        flow = chunk.flow_lpm
        full = dmap.pump_full_flow_lpm
        fbad = (flow < 0) | (flow > full)
        if fbad.any():
            k = int(np.argmax(fbad))
            raise ProgramCheckError(
                f"{p}: set-point {offset + k}: flow_lpm {float(flow[k])!r} L/min is outside "
                f"the pump's [0, {full:g}] L/min ([drive] pump_full_flow_lpm)")
        printing = chunk.printing & (flow > 0)
        if first_print[0] < 0:
            pr = np.flatnonzero(printing)
            if pr.size:
                first_print = (offset + int(pr[0]), float(flow[pr[0]]))
        if printing.any():
            print_flow = max(print_flow, float(flow[printing].max()))
        _layer_heights(chunk.layer, printing, chunk.platform_w[:, 2], layer_z, layer_printed)
        t = chunk.t_s
        t_ms = np.rint(t * 1000.0).astype(np.int64)
        counts = dmap.lengths_to_counts(L)
        all_l = np.concatenate([tail_l, L])
        all_t = np.concatenate([tail_t, t])
        all_ms = np.concatenate([tail_ms, t_ms])
        all_c = np.concatenate([tail_c, counts])
        first = offset - len(tail_t)  # the row of all_*[0]
        _check_motion(p, dmap, all_l, all_t, all_ms, all_c, first)
        rate_ms = np.concatenate([tail_r, t_ms])
        peak = max(peak, _check_rate(p, rate_ms, offset - len(tail_r), max_setpoint_hz))
        tail_r = rate_ms[-RATE_WINDOW:]
        if dmap.platform is not None:  # the axis follows the program's platform_z_m
            tail_p = _check_platform(p, dmap, chunk.platform_w[:, 2], offset, tail_p,
                                     all_ms[len(tail_ms) - len(tail_p):])
        if offset == 0:
            t_first = float(t[0])
        t_last = float(t[-1])
        layers = max(layers, int(chunk.layer.max()) + 1)
        tail_l, tail_t, tail_ms, tail_c = all_l[-2:], all_t[-2:], all_ms[-2:], all_c[-2:]
        offset += m
    if offset == 0:
        raise ProgramCheckError(f"{p}: the program has no set-points")
    if offset > MAX_SETPOINTS:
        raise ProgramCheckError(f"{p}: {offset} set-points, more than the runner's "
                                f"{MAX_SETPOINTS} (the board's 32-bit index)")
    return ProgramInfo(path=p, n_setpoints=offset, t_first_s=t_first, t_last_s=t_last,
                       n_layers=layers, sha256=program_sha256(p),
                       first_printing_row=first_print[0], first_printing_flow_lpm=first_print[1],
                       meta=meta, peak_setpoint_hz=peak, print_flow_lpm=print_flow,
                       layer_print_z_m=layer_z)


def _layer_heights(layer: np.ndarray, printing: np.ndarray, z_m: np.ndarray,
                   out: dict[int, float], printed: set[int]) -> None:
    """Each layer's platform height at its first printing row (until one prints: at its last
    row so far), into ``out``; ``printed`` holds the layers whose printing row was seen."""
    for k in np.unique(layer):
        k = int(k)
        if k in printed:
            continue
        rows = layer == k
        pr = np.flatnonzero(rows & printing)
        if pr.size:
            out[k] = float(z_m[pr[0]])
            printed.add(k)
        else:
            out[k] = float(z_m[np.flatnonzero(rows)[-1]])


def _check_motion(p: Path, dmap: DriveMap, L: np.ndarray, t: np.ndarray, t_ms: np.ndarray,
                  counts: np.ndarray, first: int) -> None:
    if len(t) < 2:
        return
    dms = np.diff(t_ms)
    if (dms < 1).any():
        k = int(np.argmax(dms < 1)) + 1
        raise ProgramCheckError(
            f"{p}: set-point {first + k}: t_s {float(t[k])!r} s is less than 1 ms after the "
            f"set-point before it (the board's clock counts milliseconds)")
    v = np.diff(L, axis=0) / np.diff(t)[:, None]
    bad = np.abs(v) > dmap.max_speed_mps * _TOL
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise ProgramCheckError(
            f"{p}: set-point {first + k + 1}, tendon {i + 1}: speed {abs(float(v[k, i])):.6g} "
            f"m/s exceeds the robot's max_tendon_speed_mps {dmap.max_speed_mps:g} m/s")
    if len(t) >= 3:
        acc = 2.0 * np.diff(v, axis=0) / (t[2:] - t[:-2])[:, None]
        bad = np.abs(acc) > dmap.max_accel_mps2 * _TOL
        if bad.any():
            k, i = np.argwhere(bad)[0]
            raise ProgramCheckError(
                f"{p}: set-point {first + k + 1}, tendon {i + 1}: acceleration "
                f"{abs(float(acc[k, i])):.6g} m/s² exceeds the robot's max_accel_mps2 "
                f"{dmap.max_accel_mps2:g} m/s²")
    dc = np.abs(np.diff(counts, axis=0))
    bad = dc * 1000 > dmap.max_speed_cps * dms[:, None]
    if bad.any():
        k, i = np.argwhere(bad)[0]
        raise ProgramCheckError(
            f"{p}: set-point {first + k + 1}, tendon {i + 1}: {int(dc[k, i])} counts in "
            f"{int(dms[k])} ms exceed the board's {dmap.max_speed_cps} counts/s (the speed "
            f"after rounding to counts and milliseconds)")
