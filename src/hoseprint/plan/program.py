"""Planning a job end to end, and the program file the drive executes.

``plan(job)`` turns a validated job into a :class:`Plan`: the path becomes waypoints
(:mod:`~hoseprint.plan.paths`, :mod:`~hoseprint.plan.layers`), the task-space IK
(:class:`~hoseprint.plan.ik.TaskIK`) gives a shape and a platform position for each, the
waypoints are timed at constant nozzle speed within the drive's limits
(:mod:`~hoseprint.plan.timing`), and the set-points are sampled at the job's rate, with tendon
lengths from the model, the nozzle from its forward kinematics, flow from the bead and a final
check of every limit. ``plan_job(job, out_dir)`` also writes ``program.csv``, ``summary.json``
and preview figures.

Program format (``program.csv``, format 1; ``docs/planning.md``, "Program format")
----------------------------------------------------------------------------------
UTF-8 text. First, comment lines ``# key: value`` (``format``, ``robot``, ``model``, ``mount``,
``rate_hz``, ``units``, ``frame``, ``job``, ``columns``); then one header row of column names;
then one row per set-point, comma-separated, ``t_s = k / rate_hz``:

``t_s``, ``theta_1_rad``, ``phi_1_rad``, ... (per section), ``l_1_m`` ... ``l_n_m`` (tendon
lengths, paper order), ``nozzle_x_m``, ``nozzle_y_m``, ``nozzle_z_m``, ``platform_x_m``,
``platform_y_m``, ``platform_z_m`` (world frame W), ``flow_lpm``, ``printing`` (0/1),
``layer`` (0-based), ``speed_mps`` (planned nozzle speed), then for a cable mount
``cable_1_m`` ... (cable lengths). :func:`read_program` reads it back.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hoseprint.models import KinematicModel, model
from hoseprint.models.jacobian import bending_from_shape, shape_from_bending
from hoseprint.plan.ik import IKResult, TaskIK, WorkspaceError
from hoseprint.plan.job import Job, JobError, load_job
from hoseprint.plan.layers import LayerReport, layer_reports, stack_contour, stack_shape_sweep
from hoseprint.plan.paths import (
    Toolpath,
    circle,
    gcode_toolpath,
    line,
    polygon,
    polyline,
    read_polyline,
    shape_sweep,
)
from hoseprint.plan.timing import (
    ChannelLimits,
    LimitCheck,
    LimitError,
    Timing,
    TimingOptions,
    check_limits,
    interpolate_channels,
    plan_timing,
)
from hoseprint.process import LPM_PER_M3S

__all__ = [
    "FORMAT_VERSION",
    "OpenTimeError",
    "Plan",
    "PlanSummary",
    "Program",
    "ProgramFormatError",
    "plan",
    "plan_job",
    "read_program",
    "write_program",
]

F64 = NDArray[np.float64]

#: Version of the ``program.csv`` format written by :func:`write_program`.
FORMAT_VERSION = 1

_IK_CHUNK = 4096  # targets per IK call (keeps the batch in cache; same result as one call)
_MAX_REFINE = 8  # rounds of target bisection where the tip path strays from the target path


class OpenTimeError(ValueError):
    """A layer takes longer than the mortar's open time and ``strict_open_time`` is set."""


class ProgramFormatError(ValueError):
    """A program file that is not in the documented format (names the file and the line)."""


# --------------------------------------------------------------------------------------------
# The program
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Program:
    """A timed program: one row per set-point (``M`` rows).

    Attributes
    ----------
    t_s
        ``(M,)`` times ``k / rate_hz``, s.
    shape
        ``(M, K, 2)`` of ``(theta, phi)`` per section, rad (``phi`` unwrapped over time).
    lengths_m
        ``(M, n_tendons)`` tendon lengths, m (the model applied to ``shape``).
    nozzle_w, platform_w
        ``(M, 3)`` nozzle and platform positions in W, m.
    flow_lpm
        ``(M,)`` pump flow, L/min (0 on travel).
    printing
        ``(M,)`` bool.
    layer
        ``(M,)`` 0-based layer.
    speed_mps
        ``(M,)`` planned nozzle speed, m/s.
    axes
        ``(M, n_axes)`` extra mount axes (cable lengths, m), possibly ``(M, 0)``.
    axis_names
        Their column names.
    meta
        Header values (``robot``, ``model``, ``mount``, ``rate_hz``, ...).
    """

    t_s: F64
    shape: F64
    lengths_m: F64
    nozzle_w: F64
    platform_w: F64
    flow_lpm: F64
    printing: NDArray[np.bool_]
    layer: NDArray[np.int64]
    speed_mps: F64
    axes: F64
    axis_names: tuple[str, ...]
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def n_setpoints(self) -> int:
        """Number of rows ``M``."""
        return int(self.t_s.shape[0])

    @property
    def rate_hz(self) -> float:
        """Set-point rate from the header, Hz."""
        return float(self.meta["rate_hz"])

    @property
    def columns(self) -> tuple[str, ...]:
        """Column names in file order."""
        k = self.shape.shape[1]
        n = self.lengths_m.shape[1]
        return (
            ("t_s",)
            + tuple(f"{q}_{s + 1}_rad" for s in range(k) for q in ("theta", "phi"))
            + tuple(f"l_{i + 1}_m" for i in range(n))
            + ("nozzle_x_m", "nozzle_y_m", "nozzle_z_m")
            + ("platform_x_m", "platform_y_m", "platform_z_m")
            + ("flow_lpm", "printing", "layer", "speed_mps")
            + self.axis_names
        )

    def table(self) -> F64:
        """All columns as one ``(M, C)`` float array, in :attr:`columns` order."""
        m = self.n_setpoints
        return np.column_stack(
            [
                self.t_s,
                self.shape.reshape(m, -1),
                self.lengths_m,
                self.nozzle_w,
                self.platform_w,
                self.flow_lpm,
                self.printing.astype(np.float64),
                self.layer.astype(np.float64),
                self.speed_mps,
                self.axes.reshape(m, -1),
            ]
        )

    def column(self, name: str) -> F64:
        """One column by name.

        Raises
        ------
        KeyError
            For an unknown name (the message lists the columns).
        """
        cols = self.columns
        if name not in cols:
            raise KeyError(f"no column {name!r}; columns: {', '.join(cols)}")
        return self.table()[:, cols.index(name)]


def _header(program: Program) -> list[str]:
    meta = dict(program.meta)
    meta["format"] = str(FORMAT_VERSION)
    meta.setdefault(
        "units",
        "t_s s; theta/phi rad; l_i_m tendon length m; nozzle/platform m; flow_lpm L/min; "
        "printing 0/1; layer 0-based index; speed_mps m/s (planned nozzle speed)"
        + ("; cable_k_m cable length m" if program.axis_names else ""),
    )
    meta.setdefault("frame", "world W: z up, origin on the bed; hose base B: R_WB = diag(1,-1,-1)")
    order = ["format", "robot", "model", "mount", "rate_hz", "units", "frame", "job"]
    keys = [k for k in order if k in meta] + [k for k in meta if k not in order]
    lines = [f"# hoseprint program, format {FORMAT_VERSION}"]
    for k in keys:
        value = str(meta[k]).replace("\n", " ")
        lines.append(f"# {k}: {value}")
    lines.append(f"# columns: {len(program.columns)}")
    return lines


def write_program(program: Program, path: str | Path) -> Path:
    """Write ``program`` as ``program.csv`` format 1 (module docstring); returns the path.

    Floats are written with 10 significant digits (0.1 µm on a 1 m tendon), ``printing`` and
    ``layer`` as integers.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = program.columns
    ints = {cols.index("printing"), cols.index("layer")}
    fmt = ",".join("%d" if i in ints else "%.10g" for i in range(len(cols)))
    table = program.table()
    with path.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(_header(program)) + "\n")
        fh.write(",".join(cols) + "\n")
        rows = table.tolist()
        fh.write("\n".join([fmt % tuple(r) for r in rows]))
        fh.write("\n")
    return path


def read_program(path: str | Path) -> Program:
    """Read a ``program.csv`` (format 1) back into a :class:`Program`.

    Raises
    ------
    ProgramFormatError
        Missing header or columns, a format other than 1, or rows that are not numbers; the
        message names the file and what is wrong.
    """
    path = Path(path)
    meta: dict[str, str] = {}
    header: list[str] | None = None
    skip = 0
    with path.open("r", encoding="utf-8") as fh:
        for raw in fh:
            skip += 1
            line = raw.strip()
            if line.startswith("#"):
                body = line[1:].strip()
                if ":" in body:
                    key, value = body.split(":", 1)
                    meta[key.strip()] = value.strip()
                continue
            if line:
                header = [c.strip() for c in line.split(",")]
                break
    if header is None:
        raise ProgramFormatError(f"{path}: no header row of column names")
    if meta.get("format") != str(FORMAT_VERSION):
        raise ProgramFormatError(
            f"{path}: format must be {FORMAT_VERSION}, got {meta.get('format')!r}"
        )
    required = ["t_s", "flow_lpm", "printing", "layer", "speed_mps"] + [
        f"{q}_{a}_m" for q in ("nozzle", "platform") for a in "xyz"
    ]
    missing = [c for c in required if c not in header]
    if missing:
        raise ProgramFormatError(f"{path}: missing column {missing[0]!r}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            data = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2, dtype=np.float64)
    except (ValueError, UserWarning) as exc:
        raise ProgramFormatError(f"{path}: rows must be {len(header)} numbers: {exc}") from None
    if data.shape[1] != len(header):
        raise ProgramFormatError(
            f"{path}: rows have {data.shape[1]} values, the header names {len(header)}"
        )
    col = {name: data[:, i] for i, name in enumerate(header)}
    k = 0
    while f"theta_{k + 1}_rad" in col:
        k += 1
    n = 0
    while f"l_{n + 1}_m" in col:
        n += 1
    if k == 0 or n == 0:
        raise ProgramFormatError(f"{path}: no theta_1_rad/phi_1_rad or l_1_m columns")
    no_phi = [f"phi_{s + 1}_rad" for s in range(k) if f"phi_{s + 1}_rad" not in col]
    if no_phi:
        raise ProgramFormatError(f"{path}: missing column {no_phi[0]!r}")
    shape = np.stack(
        [np.stack([col[f"theta_{s + 1}_rad"], col[f"phi_{s + 1}_rad"]], axis=-1) for s in range(k)],
        axis=1,
    )
    axis_names = tuple(c for c in header if c.startswith("cable_"))
    m = data.shape[0]
    return Program(
        t_s=col["t_s"],
        shape=shape,
        lengths_m=np.column_stack([col[f"l_{i + 1}_m"] for i in range(n)]),
        nozzle_w=np.column_stack([col[f"nozzle_{a}_m"] for a in "xyz"]),
        platform_w=np.column_stack([col[f"platform_{a}_m"] for a in "xyz"]),
        flow_lpm=col["flow_lpm"],
        printing=col["printing"] != 0,
        layer=col["layer"].astype(np.int64),
        speed_mps=col["speed_mps"],
        axes=(np.column_stack([col[a] for a in axis_names]) if axis_names else np.zeros((m, 0))),
        axis_names=axis_names,
        meta=meta,
    )


# --------------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanSummary:
    """What a plan amounts to; :meth:`to_dict` is ``summary.json``.

    Attributes
    ----------
    data
        The summary as JSON-ready nested dicts (keys documented in ``docs/planning.md``).
    files
        Files written (empty for :func:`plan` without output).
    """

    data: dict[str, Any]
    files: tuple[str, ...] = ()

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    @property
    def duration_s(self) -> float:
        """Program duration, s."""
        return float(self.data["duration_s"])

    @property
    def n_setpoints(self) -> int:
        """Number of set-points."""
        return int(self.data["n_setpoints"])

    @property
    def warnings(self) -> list[str]:
        """Warnings raised while planning."""
        return list(self.data["warnings"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (with the list of files)."""
        return {**self.data, "files": list(self.files)}

    def to_text(self) -> str:
        """A few human-readable lines: duration, material, limits, warnings, files."""
        d = self.data
        lim = d["limits"]
        batch = d["mix"]["batch"]
        lines = [
            f"job {d['name']!r}: {d['path_kind']} path, {d['n_layers']} layer(s), "
            f"{d['robot']}, model {d['model']}, {d['mount']['kind']} mount",
            f"program: {d['n_setpoints']} set-points at {d['rate_hz']:g} Hz, "
            f"{d['duration_s']:.1f} s ({d['print_time_s']:.1f} s printing)",
            f"printed {d['printed_length_m']:.3f} m of bead, {d['volume_m3'] * 1e3:.2f} L; "
            f"flow {d['flow']['nominal_lpm']:.3g} L/min at {d['speed']['requested_mps']:.3g} m/s",
            f"tendon speed: max {lim['tendon_speed']['max_used_mps']:.4g} of "
            f"{lim['tendon_speed']['limit_mps']:.4g} m/s; tendon accel: max "
            f"{lim['tendon_accel']['max_used_mps2']:.4g} of "
            f"{lim['tendon_accel']['limit_mps2']:.4g} m/s^2",
            f"tendon travel margin {d['workspace']['tendon_travel_margin_m']:.4g} m",
        ]
        if batch is not None:
            lines.append(
                f"mix batch ({d['mix']['preset']}, +{d['mix']['waste_fraction']:.0%}): "
                f"cement {batch['cement_kg']:.2f} kg, metakaolin {batch['metakaolin_kg']:.2f} kg, "
                f"sand {batch['sand_kg']:.2f} kg, water {batch['water_kg']:.2f} kg, "
                f"HRWR {batch['hrwr_l']:.3f} L, VMA {batch['vma_l']:.3f} L"
            )
        if d["slowdowns"]:
            lines.append(f"slowed: {len(d['slowdowns'])} stretch(es) (see summary.json)")
        lines += [f"warning: {w}" for w in d["warnings"]]
        lines += [f"note: {n}" for n in d["notes"]]
        lines += [f"wrote {f}" for f in self.files]
        return "\n".join(lines)


@dataclass(frozen=True)
class Plan:
    """The result of :func:`plan`.

    Attributes
    ----------
    program
        The set-points.
    summary
        The summary.
    toolpath
        The waypoints the program was timed on (shapes and platforms solved).
    timing
        The time parametrisation.
    layers
        Per-layer report.
    """

    program: Program
    summary: PlanSummary
    toolpath: Toolpath
    timing: Timing
    layers: tuple[LayerReport, ...]


# --------------------------------------------------------------------------------------------
# Planning
# --------------------------------------------------------------------------------------------


def _toolpath(job: Job, kin: KinematicModel, ik: TaskIK) -> tuple[Toolpath, list[str]]:
    """Waypoints of the whole job (task-space targets or shapes with platforms)."""
    p = job.path.params
    proc = job.process
    step = job.path.step_m if job.path.step_m is not None else job.ik.step_m
    notes: list[str] = []
    if job.path.kind == "gcode":
        from hoseprint.plan.gcode import GcodeWarning, read_gcode

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", GcodeWarning)
            prog = read_gcode(p["file"], chord_tolerance_m=p["chord_tolerance_m"])
        for w in caught:
            if issubclass(w.category, GcodeWarning):
                notes.append(str(w.message))
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if prog.skipped:
            codes = sorted({s.code for s in prog.skipped})
            notes.append(
                f"G-code: {len(prog.skipped)} code(s) skipped as not applicable to a hose "
                f"printer: {', '.join(codes)}"
            )
        tp = gcode_toolpath(
            prog,
            print_speed_mps=proc.speed_mps,
            travel_speed_mps=proc.travel_speed_mps,
            step_m=step,
            offset_m=p["offset_m"],
            scale=p["scale"],
            center_xy_m=p["center_xy_m"],
            use_feed=p["use_feed"],
            corner_stop_rad=job.path.corner_stop_rad,
        )
        return tp, notes + list(tp.notes)
    spec = job.layers
    if spec is None:
        raise JobError(f"{job.source}: missing table [layers] (needed by kind {job.path.kind!r})")
    if job.path.kind == "shape-sweep":
        sweep = shape_sweep(
            kin.robot.n_sections,
            p["theta_rad"],
            p["sections"],
            phi_start_rad=p["phi_start_rad"],
            phi_end_rad=p["phi_end_rad"],
            step_rad=p["step_rad"],
        )
        mount = job.mount
        depth = float(kin.tip_pose(sweep.shapes)[:, 2, 3].max())  # lowest nozzle, in B
        z = spec.z_m + depth  # platform z that puts the lowest nozzle point on the layer
        if mount.kind == "fixed":
            plat = np.broadcast_to(mount.offset_m, (spec.count, 3)).copy()
            lift = np.zeros(3)
            if spec.count > 1:
                notes.append(
                    f"fixed mount: the nozzle cannot rise; lower the bed by {spec.height_m:g} m "
                    "after each layer by hand (as in the paper); the program's W is the bed at "
                    "layer 0"
                )
            if p["platform_xy_m"] is not None:
                raise JobError(f"{job.source}: [path] platform_xy_m is not used by a fixed mount")
        else:
            if mount.kind == "vertical-axis":
                if p["platform_xy_m"] is not None:
                    raise JobError(
                        f"{job.source}: [path] platform_xy_m is set by the vertical-axis "
                        "mount's base_m; remove it"
                    )
                xy = np.asarray(mount.base_m[:2])  # type: ignore[attr-defined]
            else:
                if p["platform_xy_m"] is None:
                    raise JobError(
                        f"{job.source}: [path] platform_xy_m is required for a shape sweep on a "
                        f"{mount.kind} mount (where the platform holds the hose base)"
                    )
                xy = np.asarray(p["platform_xy_m"])
            plat = np.column_stack([np.broadcast_to(xy, (spec.count, 2)), z])
            lift = np.array([0.0, 0.0, spec.travel_lift_m])
        tp = stack_shape_sweep(
            sweep,
            spec,
            plat,
            lift_w=lift,
            step_m=step,
            step_rad=p["step_rad"],
            print_speed_mps=proc.speed_mps,
            travel_speed_mps=proc.travel_speed_mps,
        )
        return tp, notes
    if job.path.kind == "circle":
        contour = circle(
            p["center_m"], p["radius_m"], step_m=step, start_angle_rad=p["start_angle_rad"],
            clockwise=p["clockwise"],
        )
    elif job.path.kind == "line":
        contour = line(p["start_m"], p["end_m"])
    elif job.path.kind == "polygon":
        contour = polygon(p["vertices_m"])
    else:
        contour = (
            read_polyline(p["file"], closed=p["closed"])
            if "file" in p
            else polyline(p["points_m"], closed=p["closed"])
        )
    tp = stack_contour(
        contour,
        spec,
        step_m=step,
        print_speed_mps=proc.speed_mps,
        travel_speed_mps=proc.travel_speed_mps,
        corner_stop_rad=job.path.corner_stop_rad,
    )
    return tp, notes


def _solve_chunked(ik: TaskIK, points: F64, direction: F64 | None) -> IKResult:
    """:meth:`TaskIK.solve` over ``(N, 3)`` targets in chunks; the results concatenated."""
    parts = []
    for i in range(0, points.shape[0], _IK_CHUNK):
        try:
            parts.append(ik.solve(points[i : i + _IK_CHUNK], direction))
        except WorkspaceError as exc:
            index = (exc.index[0] + i,) if exc.index else (i,)
            raise WorkspaceError(
                str(exc).replace(f"batch index {exc.index}", f"waypoint {index[0]}"),
                target_position_w=exc.target_position_w,
                target_axis_w=exc.target_axis_w,
                index=index,
                closest_position_w=exc.closest_position_w,
                closest_axis_w=exc.closest_axis_w,
                reason=exc.reason,
                result=exc.result,
            ) from None
    fields_ = IKResult.__dataclass_fields__
    return IKResult(**{f: np.concatenate([getattr(r, f) for r in parts]) for f in fields_})


def _split(tp: Toolpath, points: F64, mask: NDArray[np.bool_]) -> tuple[Toolpath, F64]:
    """Insert the midpoint of every segment where ``mask``.

    Returns the refined toolpath and ``is_new`` ``(N',)``: True at the inserted points.
    """
    seg = np.flatnonzero(mask)
    mid = 0.5 * (points[seg] + points[seg + 1])
    new_points = np.insert(points, seg + 1, mid, axis=0)
    rep = np.ones(points.shape[0] - 1, dtype=np.intp)
    rep[seg] = 2
    stop = np.insert(tp.stop, seg + 1, False)
    out = Toolpath(
        points_w=new_points,
        shapes=None,
        platform_w=None,
        printing=np.repeat(tp.printing, rep),
        speed_mps=np.repeat(tp.speed_mps, rep),
        layer=np.repeat(tp.layer, rep),
        stop=stop,
        source_line=np.repeat(tp.source_line, rep),
        layer_z_m=tp.layer_z_m,
        notes=tp.notes,
    )
    is_new = np.zeros(new_points.shape[0], dtype=bool)
    is_new[seg + np.arange(1, seg.size + 1)] = True
    return out, is_new


def _solve_task(
    job: Job, tp: Toolpath, ik: TaskIK
) -> tuple[Toolpath, F64, F64, dict[str, Any]]:
    """IK for every target, bisecting segments whose interpolated tip path strays too far."""
    direction = None if job.path.direction_w is None else np.asarray(job.path.direction_w)
    pts = np.asarray(tp.points_w, dtype=np.float64)
    try:
        res = _solve_chunked(ik, pts, direction)
    except WorkspaceError as exc:
        _raise_with_layer(exc, tp, job)
    shapes, plats = res.shape, res.platform_m
    pos_res = [float(res.position_error_m.max())]
    dir_res = [float(res.axis_error_rad.max())]
    tol = job.ik.max_deviation_m
    deviation = 0.0
    for round_ in range(_MAX_REFINE + 1):  # the last pass only measures the final deviation
        uv = bending_from_shape(shapes)
        mid_shape = shape_from_bending(0.5 * (uv[:-1] + uv[1:]))
        mid_plat = 0.5 * (plats[:-1] + plats[1:])
        mid_w, _ = ik.forward(mid_shape, mid_plat)
        target = 0.5 * (tp.points_w[:-1] + tp.points_w[1:])  # type: ignore[index]
        dev = np.linalg.norm(mid_w - target, axis=1)
        deviation = float(dev.max()) if dev.size else 0.0
        bad = dev > tol
        if not bad.any() or round_ == _MAX_REFINE:
            break
        tp, is_new = _split(tp, np.asarray(tp.points_w), bad)
        try:
            new = _solve_chunked(ik, np.asarray(tp.points_w)[is_new], direction)
        except WorkspaceError as exc:
            _raise_with_layer(exc, tp, job, mask=is_new)
        s = np.empty((is_new.size, *shapes.shape[1:]))
        q = np.empty((is_new.size, 3))
        s[~is_new], q[~is_new] = shapes, plats
        s[is_new], q[is_new] = new.shape, new.platform_m
        shapes, plats = s, q
        pos_res.append(float(new.position_error_m.max()))
        dir_res.append(float(new.axis_error_rad.max()))
    info = {
        "max_position_residual_m": max(pos_res),
        "max_direction_residual_rad": max(dir_res),
        "max_path_deviation_m": deviation,
        "path_deviation_tolerance_m": tol,
        "targets": int(shapes.shape[0]),
    }
    return tp, shapes, plats, info


def _raise_with_layer(
    exc: WorkspaceError, tp: Toolpath, job: Job, mask: NDArray[np.bool_] | None = None
) -> None:
    i = exc.index[0] if exc.index else 0
    if mask is not None:
        i = int(np.flatnonzero(mask)[i])
    seg = min(max(i - 1, 0), tp.layer.size - 1)
    where = f"layer {int(tp.layer[seg])}"
    if tp.source_line[seg]:
        where += f", G-code line {int(tp.source_line[seg])}"
    raise WorkspaceError(
        f"{job.source}: {where}: {exc}",
        target_position_w=exc.target_position_w,
        target_axis_w=exc.target_axis_w,
        index=(i,),
        closest_position_w=exc.closest_position_w,
        closest_axis_w=exc.closest_axis_w,
        reason=exc.reason,
        result=exc.result,
    ) from None


def _check_shape_path(job: Job, kin: KinematicModel, ik: TaskIK, tp: Toolpath) -> None:
    """Tendon travel and mount workspace of a shape path (no IK checks them)."""
    shapes = np.asarray(tp.shapes)
    plats = np.asarray(tp.platform_w)
    lengths = kin.tendon_lengths(shapes)
    drive = kin.robot.drive
    travel = lengths - kin.robot.straight_tendon_lengths_m
    bad_t = (travel < drive.travel_min_m) | (travel > drive.travel_max_m)
    bad_p = job.mount.outside(plats)
    if not (bad_t.any() or bad_p.any()):
        return
    pos, dirn = ik.forward(shapes, plats)
    if bad_t.any():
        i, t = (int(v) for v in np.argwhere(bad_t)[0])
        reason = (
            f"tendon {t + 1} would move {travel[i, t]:.6g} m from its straight length, outside "
            f"the drive's travel [{drive.travel_min_m:g}, {drive.travel_max_m:g}] m"
        )
    else:
        i = int(np.flatnonzero(bad_p)[0])
        reason = f"the platform would leave the {job.mount.kind} mount's workspace: " + (
            job.mount.why_outside(plats[i])
        )
    within = ~(bad_t.any(axis=1) | bad_p)
    n = shapes.shape[0]
    result = IKResult(
        shape=shapes, platform_m=plats, axes=job.mount.axes(plats), tendon_lengths_m=lengths,
        position_w=pos, axis_w=dirn, converged=np.ones(n, dtype=bool),
        iterations=np.zeros(n, dtype=np.int64), position_error_m=np.zeros(n),
        axis_error_rad=np.zeros(n), within_limits=within, reachable=within,
    )
    seg = min(max(i - 1, 0), tp.layer.size - 1)
    raise WorkspaceError(
        f"{job.source}: layer {int(tp.layer[seg])}, waypoint {i}: shape "
        f"{np.round(shapes[i], 6).tolist()} rad under platform {np.round(plats[i], 6).tolist()} m "
        f"is outside the workspace: {reason}",
        target_position_w=pos[i], target_axis_w=None, index=(i,),
        closest_position_w=pos[i], closest_axis_w=dirn[i], reason=reason, result=result,
    )


def _final_check_error(final: LimitCheck, limits: ChannelLimits, t_s: F64) -> LimitError:
    """The :class:`LimitError` of a failed final check: the worst speed violation, if any,
    else the worst acceleration violation (the channel always one that breaks that limit)."""
    bad_s = final.speed_ratio > 1 + 1e-9
    if bad_s.any():
        ch = int(np.argmax(np.where(bad_s, final.speed_ratio, -np.inf)))
        what, at = "speed", int(final.speed_at[ch])
        value, allowed = float(final.max_speed[ch]), float(limits.max_speed[ch])
    else:
        ch = int(np.argmax(final.accel_ratio))
        what, at = "acceleration", int(final.accel_at[ch])
        value, allowed = float(final.max_accel[ch]), float(limits.max_accel[ch])
    return LimitError(
        f"final check: tendon {what} {value:.6g} on {limits.names[ch]} at set-point {at} "
        f"exceeds the limit {allowed:.6g} of {limits.source}; no program written",
        limit=f"tendon {what}", channel=limits.names[ch], value=value, allowed=allowed,
        setpoint=at, t_s=float(t_s[at]),
    )


def _margins(job: Job, kin: KinematicModel, prog: Program) -> dict[str, Any]:
    drive = kin.robot.drive
    disp = prog.lengths_m - kin.robot.straight_tendon_lengths_m
    margin = np.minimum(disp - drive.travel_min_m, drive.travel_max_m - disp)
    i, t = np.unravel_index(int(np.argmin(margin)), margin.shape)
    out: dict[str, Any] = {
        "tendon_travel_margin_m": float(margin[i, t]),
        "tendon_travel_margin_tendon": int(t) + 1,
        "tendon_travel_margin_setpoint": int(i),
        "tendon_travel_range_m": [drive.travel_min_m, drive.travel_max_m],
        "tendon_displacement_range_m": [float(disp.min()), float(disp.max())],
    }
    table = job.mount.to_table()
    p = prog.platform_w
    axes_margin = {}
    for k, axis in enumerate("xyz"):
        key = f"{axis}_range_m"
        if key in table:
            lo, hi = table[key]
            axes_margin[f"platform_{axis}_m"] = float(np.minimum(p[:, k] - lo, hi - p[:, k]).min())
    if "cable_length_range_m" in table:
        lo, hi = table["cable_length_range_m"]
        axes_margin["cable_length_m"] = float(np.minimum(prog.axes - lo, hi - prog.axes).min())
    if axes_margin:
        out["mount_margin_m"] = axes_margin
        out["mount_margin_min_m"] = min(axes_margin.values())
    return out


def _mix_dict(props: Any) -> dict[str, float]:
    keys = ("volume_m3", "cement_kg", "metakaolin_kg", "sand_kg", "water_kg", "hrwr_l", "vma_l",
            "hrwr_kg", "vma_kg")
    out = {k: float(getattr(props, k)) for k in keys}
    out["total_mass_kg"] = float(props.total_mass_kg)
    out["fresh_density_kg_m3"] = float(props.fresh_density_kg_m3)
    return out


def plan(job: Job | str | Path) -> Plan:
    """Plan a job: waypoints, IK, timing within the drive's limits, set-points, summary.

    Parameters
    ----------
    job
        A validated :class:`~hoseprint.plan.job.Job` or the path of a job TOML file.

    Returns
    -------
    Plan

    Raises
    ------
    JobError
        An invalid job file (names the key).
    WorkspaceError
        A waypoint the hose and mount cannot reach, or only past a tendon travel or mount
        limit (names the layer, the waypoint and what failed).
    LimitError
        A drive limit the requested speed breaks, with ``on_limit = "refuse"``.
    ValueError
        A flow outside the pump's range (from ``Pump.check_flow``, naming the value).
    OpenTimeError
        A layer longer than the open time with ``strict_open_time = true``.
    """
    t_start = time.perf_counter()
    if not isinstance(job, Job):
        job = load_job(job)
    proc = job.process
    try:
        job.pump.check_flow(proc.flow_lpm)
    except ValueError as exc:
        given = "speed_mps x bead area" if proc.speed_given else "flow_lpm"
        raise ValueError(
            f"{job.source}: [process] flow ({given}): {exc}; change speed_mps, flow_lpm or "
            "the bead"
        ) from None
    kin = model(job.model, job.robot)
    ik = TaskIK(kin, job.mount, secondary=job.ik.secondary)
    tp, notes = _toolpath(job, kin, ik)
    if tp.printing.any():  # per-segment speeds (G-code feeds with use_feed) each need a flow
        requested = np.unique(tp.speed_mps[tp.printing]) * proc.bead.area_m2 * LPM_PER_M3S
        try:
            job.pump.check_flow(requested)
        except ValueError as exc:
            raise ValueError(
                f"{job.source}: a printing move's requested speed x bead area: {exc}"
            ) from None
    ik_info: dict[str, Any] = {}
    if tp.is_task_space:
        tp, shapes, plats, ik_info = _solve_task(job, tp, ik)
    else:
        _check_shape_path(job, kin, ik, tp)
        shapes, plats = np.asarray(tp.shapes), np.asarray(tp.platform_w)
    nozzle_dense, _ = ik.forward(shapes, plats)
    lengths_dense = kin.tendon_lengths(shapes)
    limits = ChannelLimits.tendons(kin.robot)
    options = TimingOptions(rate_hz=proc.rate_hz, accel_mps2=proc.accel_mps2,
                            on_limit=proc.on_limit)
    timing = plan_timing(nozzle_dense, lengths_dense, tp.speed_mps, tp.stop, limits, options,
                         layer=tp.layer)

    # -- set-points ---------------------------------------------------------------------
    seg, frac = timing.segment, timing.fraction
    uv = interpolate_channels(bending_from_shape(shapes), seg, frac)
    shape = shape_from_bending(uv)
    shape[..., 1] = np.unwrap(shape[..., 1], axis=0)
    platform = interpolate_channels(plats, seg, frac)
    lengths = kin.tendon_lengths(shape)
    final = check_limits(lengths, proc.rate_hz, limits)
    if not final.ok:
        raise _final_check_error(final, limits, timing.t_s)
    nozzle, _ = ik.forward(shape, platform)
    printing = tp.printing[seg]
    flow = np.where(printing, timing.speed_mps * proc.bead.area_m2 * LPM_PER_M3S, 0.0)
    axis_names: tuple[str, ...] = ()
    axes = np.zeros((timing.n_setpoints, 0))
    if job.mount.kind == "cable":
        axis_names = job.mount.axis_names
        axes = job.mount.axes(platform)
    program = Program(
        t_s=timing.t_s,
        shape=shape,
        lengths_m=lengths,
        nozzle_w=nozzle,
        platform_w=platform,
        flow_lpm=flow,
        printing=printing,
        layer=tp.layer[seg].astype(np.int64),
        speed_mps=timing.speed_mps,
        axes=axes,
        axis_names=axis_names,
        meta={
            "robot": job.robot.name,
            "model": job.model,
            "mount": job.mount.kind,
            "rate_hz": f"{proc.rate_hz:g}",
            "job": job.name,
        },
    )

    # -- summary ------------------------------------------------------------------------
    warn = list(job.warnings)
    if ik_info and ik_info["max_path_deviation_m"] > ik_info["path_deviation_tolerance_m"]:
        warn.append(
            f"the interpolated tip path strays up to {ik_info['max_path_deviation_m']:.3g} m "
            f"from the target path after {_MAX_REFINE} rounds of bisection, more than [ik] "
            f"max_deviation_m = {ik_info['path_deviation_tolerance_m']:g} m"
        )
    reports = layer_reports(program.t_s, program.layer, printing, nozzle, tp.layer_z_m,
                            job.material.open_time_s)
    late = [r for r in reports if not r.within_open_time]
    if late:
        worst = max(late, key=lambda r: r.duration_s)
        msg = (
            f"{len(late)} layer(s) take longer than the open time "
            f"{job.material.open_time_s:g} s (longest: layer {worst.index}, "
            f"{worst.duration_s:.1f} s)"
        )
        if job.material.strict_open_time:
            raise OpenTimeError(f"{job.source}: [material] strict_open_time: {msg}")
        warn.append(msg)
    dp = np.linalg.norm(np.diff(nozzle, axis=0), axis=1)
    printed_length = float(dp[printing[1:]].sum())
    area = proc.bead.area_m2
    volume = printed_length * area
    volume_flow = float(np.sum(0.5 * (flow[1:] + flow[:-1]) * np.diff(program.t_s))) / 60_000.0
    dt = 1.0 / proc.rate_hz
    low = printing & (flow > 0) & (flow < job.pump.min_flow_lpm)
    if any(sd.drive_limit for sd in timing.slowdowns):
        n_drive = sum(sd.drive_limit for sd in timing.slowdowns)
        warn.append(
            f"{n_drive} stretch(es) slowed below the requested speed by a drive limit "
            "(see slowdowns)"
        )
    cruise_flow = float(flow.max()) if flow.size else 0.0
    if cruise_flow < proc.flow_lpm * (1.0 - 1e-6):
        warn.append(
            f"the requested speed is never reached on a printing move (largest flow "
            f"{cruise_flow:.4g} L/min of the nominal {proc.flow_lpm:.4g} L/min)"
        )
    mix = job.material.mix
    batch = mix.batch(volume, job.material.waste_fraction) if volume > 0 else None
    max_speed_used = float(final.max_speed.max())
    max_accel_used = float(final.max_accel.max())
    data: dict[str, Any] = {
        "job": job.source,
        "name": job.name,
        "robot": job.robot.name,
        "robot_ref": job.robot_ref,
        "model": job.model,
        "mount": job.mount.to_table(),
        "path_kind": job.path.kind,
        "program_format": FORMAT_VERSION,
        "rate_hz": proc.rate_hz,
        "n_setpoints": program.n_setpoints,
        "duration_s": timing.duration_s,
        "print_time_s": float(np.count_nonzero(printing[1:]) * dt),
        "n_layers": int(tp.n_layers),
        "layer_z_m": [float(z) for z in tp.layer_z_m],
        "printed_length_m": printed_length,
        "volume_m3": volume,
        "volume_from_flow_m3": volume_flow,
        "bead": {
            "shape": proc.bead.shape,
            "width_m": proc.bead.width_m,
            "height_m": proc.bead.height_m,
            "area_m2": area,
        },
        "speed": {
            "requested_mps": proc.speed_mps,
            "given_as": "speed_mps" if proc.speed_given else "flow_lpm",
            "travel_mps": proc.travel_speed_mps,
            "ramp_accel_mps2": proc.accel_mps2,
            "max_planned_mps": float(timing.speed_mps.max()),
        },
        "flow": {
            "nominal_lpm": proc.flow_lpm,
            "max_lpm": cruise_flow,
            "pump_range_lpm": [job.pump.min_flow_lpm, job.pump.max_flow_lpm],
            "printing_rows_below_pump_min": int(np.count_nonzero(low)),
            "printing_time_below_pump_min_s": float(np.count_nonzero(low) * dt),
        },
        "mix": {
            "preset": job.material.preset,
            "waste_fraction": job.material.waste_fraction,
            "per_m3": _mix_dict(mix.per_cubic_metre()),
            "batch": None if batch is None else _mix_dict(batch),
        },
        "limits": {
            "tendon_speed": {
                "max_used_mps": max_speed_used,
                "limit_mps": float(limits.max_speed.max()),
                "ratio": max_speed_used / float(limits.max_speed.max()),
                "tendon": int(np.argmax(final.max_speed)) + 1,
                "setpoint": int(final.speed_at[int(np.argmax(final.max_speed))]),
            },
            "tendon_accel": {
                "max_used_mps2": max_accel_used,
                "limit_mps2": float(limits.max_accel.max()),
                "ratio": max_accel_used / float(limits.max_accel.max()),
                "tendon": int(np.argmax(final.max_accel)) + 1,
                "setpoint": int(final.accel_at[int(np.argmax(final.max_accel))]),
            },
            "on_limit": proc.on_limit,
            "timing_iterations": timing.iterations,
        },
        "slowdowns": [sd.to_dict() for sd in timing.slowdowns],
        "workspace": {**_margins(job, kin, program), **ik_info},
        "open_time_s": job.material.open_time_s,
        "layers": [r.to_dict() for r in reports],
        "warnings": warn,
        "notes": notes,
        "waypoints": int(tp.n_points),
    }
    data["planning_time_s"] = time.perf_counter() - t_start
    summary = PlanSummary(data)
    return Plan(program, summary, tp, timing, tuple(reports))


def plan_job(
    job: Job | str | Path, out_dir: str | Path, *, preview: bool = True
) -> PlanSummary:
    """Plan a job and write ``DIR/program.csv``, ``DIR/summary.json`` and preview figures.

    Parameters
    ----------
    job
        A :class:`~hoseprint.plan.job.Job` or the path of a job TOML file.
    out_dir
        Output directory (created).
    preview
        Also write ``path.png``, ``tendons.png`` and ``flow_speed.png``.

    Returns
    -------
    PlanSummary
        As written to ``summary.json``, with the files.

    Raises
    ------
    The errors of :func:`plan`; nothing is written when planning fails.
    """
    result = plan(job)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [write_program(result.program, out / "program.csv")]
    if preview:
        from hoseprint.view.preview import preview_figures

        pump = result.summary["flow"]["pump_range_lpm"]
        files += preview_figures(result.program, out, pump_range_lpm=tuple(pump))
    summary = PlanSummary(result.summary.data, tuple(str(f) for f in files))
    path = out / "summary.json"
    path.write_text(json.dumps(summary.to_dict() | {"files": [*summary.files, str(path)]},
                               indent=2, allow_nan=False), encoding="utf-8")
    return PlanSummary(summary.data, (*summary.files, str(path)))
