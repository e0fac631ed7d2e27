"""Planning a job end to end: ``plan(job)`` in memory, ``plan_job(job, out_dir)`` streamed.

The steps (``docs/planning.md``, "Planning steps"): size the job and build its waypoints
(:mod:`~hoseprint.plan.waypoints`), solve the IK (:mod:`~hoseprint.plan.solve`), time them
within the drive's limits (:mod:`~hoseprint.plan.timing`), then sample the set-points chunk by
chunk, check the drive limits on them, gather the statistics (:mod:`~hoseprint.plan.summary`)
and write ``program.csv`` (:mod:`~hoseprint.plan.programfile`) without holding the program.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoseprint._types import F64
from hoseprint.models import KinematicModel, model
from hoseprint.models.jacobian import bending_from_shape, shape_from_bending
from hoseprint.plan.ik import TaskIK
from hoseprint.plan.job import Job, load_job
from hoseprint.plan.layers import LayerReport
from hoseprint.plan.limits import ChannelLimits, LimitCheck, LimitError, RateCheck
from hoseprint.plan.paths import Toolpath
from hoseprint.plan.programfile import FORMAT_VERSION, Program, ProgramWriter
from hoseprint.plan.sizing import SizeEstimate
from hoseprint.plan.solve import MAX_REFINE, check_shape_path, solve_toolpath
from hoseprint.plan.summary import PlanSummary, ProgramStats
from hoseprint.plan.timing import Timing, TimingOptions, interpolate_channels, plan_timing
from hoseprint.plan.waypoints import job_toolpath
from hoseprint.process import LPM_PER_M3S

__all__ = ["OpenTimeError", "Plan", "PreviewWriter", "plan", "plan_job"]

#: Draws preview figures of the decimated program into a folder; returns the files written
#: (e.g. ``hoseprint.view.preview.preview_figures``). Called as
#: ``preview(rows, out_dir, pump_range_lpm=(min, max))``.
PreviewWriter = Callable[..., list[Path]]


#: Rows of the program handed to ``preview`` at most (evenly spread, first and last included).
PREVIEW_ROWS = 20_000


class OpenTimeError(ValueError):
    """A layer takes longer than the mortar's open time and ``strict_open_time`` is set."""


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


@dataclass(frozen=True)
class _Solved:
    """Everything the set-point stream needs: waypoints, their shapes, the timing."""

    job: Job
    kin: KinematicModel
    ik: TaskIK
    toolpath: Toolpath
    uv: F64  # (N, K, 2) bending vectors at the waypoints
    platforms: F64  # (N, 3)
    timing: Timing
    limits: ChannelLimits
    notes: list[str]
    ik_info: dict[str, Any]
    estimate: SizeEstimate
    t_start: float


# -- steps --------------------------------------------------------------------------------
def _check_flow(job: Job) -> None:
    """The nominal flow within the pump's range."""
    proc = job.process
    try:
        job.pump.check_flow(proc.flow_lpm)
    except ValueError as exc:
        given = "speed_mps x bead area" if proc.speed_given else "flow_lpm"
        raise ValueError(
            f"{job.source}: [process] flow ({given}): {exc}; change speed_mps, flow_lpm or "
            "the bead"
        ) from None


def _check_move_flows(job: Job, tp: Toolpath) -> None:
    """Per-segment speeds (G-code feeds with use_feed) each need a flow the pump gives."""
    if tp.printing.any():
        requested = np.unique(tp.speed_mps[tp.printing]) * job.process.bead.area_m2 * LPM_PER_M3S
        try:
            job.pump.check_flow(requested)
        except ValueError as exc:
            raise ValueError(
                f"{job.source}: a printing move's requested speed x bead area: {exc}"
            ) from None


def _solve(job: Job | str | Path) -> _Solved:
    """Load, size, build the waypoints, solve the IK and time them."""
    t_start = time.perf_counter()
    if not isinstance(job, Job):
        job = load_job(job)
    _check_flow(job)
    kin = model(job.model, job.robot)
    ik = TaskIK(kin, job.mount, secondary=job.ik.secondary)
    tp, notes, estimate = job_toolpath(job, kin)
    _check_move_flows(job, tp)
    ik_info: dict[str, Any] = {}
    if tp.is_task_space:
        tp, shapes, plats, ik_info = solve_toolpath(job, tp, ik)
    else:
        check_shape_path(job, kin, ik, tp)
        shapes, plats = np.asarray(tp.shapes), np.asarray(tp.platform_w)
    nozzle_way, _ = ik.forward(shapes, plats)
    lengths_way = kin.tendon_lengths(shapes)
    limits = ChannelLimits.tendons(kin.robot)
    proc = job.process
    options = TimingOptions(rate_hz=proc.rate_hz, accel_mps2=proc.accel_mps2,
                            on_limit=proc.on_limit)
    timing = plan_timing(nozzle_way, lengths_way, tp.speed_mps, tp.stop, limits, options,
                         layer=tp.layer)
    del nozzle_way, lengths_way
    return _Solved(job, kin, ik, tp, bending_from_shape(shapes), plats, timing, limits, notes,
                   ik_info, estimate, t_start)


def _meta(job: Job) -> dict[str, str]:
    return {
        "robot": job.robot.name,
        "model": job.model,
        "mount": job.mount.kind,
        "rate_hz": f"{job.process.rate_hz:g}",
        "job": job.name,
    }


def _setpoints(s: _Solved) -> Iterator[Program]:
    """The program in chunks of rows: shapes, tendon lengths, nozzle, flow (bit for bit the
    rows of the whole-array computation; ``phi`` is unwrapped across chunks)."""
    job, kin, tp = s.job, s.kin, s.toolpath
    area = job.process.bead.area_m2
    cable = job.mount.kind == "cable"
    axis_names = job.mount.axis_names if cable else ()
    meta = _meta(job)
    prev_phi: F64 | None = None  # last raw phi row of the chunk before
    carry: F64 | None = None  # its cumulative unwrap correction
    for k0, k1 in s.timing.chunks():
        t, seg, frac, speed = s.timing.sample(k0, k1)
        shape = shape_from_bending(interpolate_channels(s.uv, seg, frac))
        shape[..., 1], prev_phi, carry = _unwrap(shape[..., 1], prev_phi, carry)
        platform = interpolate_channels(s.platforms, seg, frac)
        lengths = kin.tendon_lengths(shape)
        nozzle, _ = s.ik.forward(shape, platform)
        printing = tp.printing[seg]
        yield Program(
            t_s=t,
            shape=shape,
            lengths_m=lengths,
            nozzle_w=nozzle,
            platform_w=platform,
            flow_lpm=np.where(printing, speed * area * LPM_PER_M3S, 0.0),
            printing=printing,
            layer=tp.layer[seg].astype(np.int64),
            speed_mps=speed,
            axes=job.mount.axes(platform) if cable else np.zeros((t.size, 0)),
            axis_names=axis_names,
            meta=meta,
        )


def _unwrap(phi: F64, prev: F64 | None, carry: F64 | None) -> tuple[F64, F64, F64]:
    """``np.unwrap(phi, axis=0)`` continued from the chunk before (its last raw row and
    cumulative correction); the same floating-point operations as one call on the whole."""
    period = 2.0 * np.pi
    ext = phi if prev is None else np.concatenate([prev[None], phi])
    dd = np.diff(ext, axis=0)
    high = period / 2
    low = -high
    ddmod = np.mod(dd - low, period) + low
    np.copyto(ddmod, high, where=(ddmod == low) & (dd > 0))
    correct = ddmod - dd
    np.copyto(correct, 0, where=abs(dd) < high)
    if carry is None:
        cum = correct.cumsum(axis=0)
        out = np.array(phi, copy=True)
        out[1:] = phi[1:] + cum
        last = cum[-1] if cum.shape[0] else np.zeros(phi.shape[1:])
    else:
        cum = np.concatenate([carry[None], correct]).cumsum(axis=0)[1:]
        out = phi + cum
        last = cum[-1]
    return out, phi[-1].copy(), np.array(last, copy=True)


def _final_check_error(final: LimitCheck, limits: ChannelLimits, rate_hz: float) -> LimitError:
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
        setpoint=at, t_s=float(np.int64(at) / rate_hz),
    )


def _mix_dict(props: Any) -> dict[str, float]:
    keys = ("volume_m3", "cement_kg", "metakaolin_kg", "sand_kg", "water_kg", "hrwr_l", "vma_l",
            "hrwr_kg", "vma_kg")
    out = {k: float(getattr(props, k)) for k in keys}
    out["total_mass_kg"] = float(props.total_mass_kg)
    out["fresh_density_kg_m3"] = float(props.fresh_density_kg_m3)
    return out


def _stream(s: _Solved, sink: Callable[[Program], None], preview_rows: int = 0
            ) -> tuple[LimitCheck, ProgramStats]:
    """Sample every set-point chunk, check the drive limits, gather statistics, hand the rows
    to ``sink``; raises the final check's :class:`LimitError` at the end."""
    job, kin = s.job, s.kin
    drive = kin.robot.drive
    check = RateCheck(s.limits, job.process.rate_hz)
    stats = ProgramStats(
        s.timing.n_setpoints, int(s.toolpath.n_layers), job.process.rate_hz,
        job.pump.min_flow_lpm, kin.robot.straight_tendon_lengths_m,
        (drive.travel_min_m, drive.travel_max_m), job.mount.to_table(), preview_rows,
    )
    for chunk in _setpoints(s):
        check.feed(chunk.lengths_m)
        stats.add(chunk)
        sink(chunk)
    check.finish()
    final = check.check()
    if not final.ok:
        raise _final_check_error(final, s.limits, job.process.rate_hz)
    return final, stats


def _summary(s: _Solved, final: LimitCheck, stats: ProgramStats
             ) -> tuple[PlanSummary, list[LayerReport]]:
    """The summary from the streamed statistics; raises :class:`OpenTimeError` if strict."""
    job, tp, timing, limits = s.job, s.toolpath, s.timing, s.limits
    proc = job.process
    warn = list(job.warnings)
    info = s.ik_info
    if info and info["max_path_deviation_m"] > info["path_deviation_tolerance_m"]:
        warn.append(
            f"the interpolated tip path strays up to {info['max_path_deviation_m']:.3g} m "
            f"from the target path after {MAX_REFINE} rounds of bisection, more than [ik] "
            f"max_deviation_m = {info['path_deviation_tolerance_m']:g} m"
        )
    reports = stats.layer_reports(tp.layer_z_m, job.material.open_time_s)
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
    printed_length = stats.printed_length_m
    area = proc.bead.area_m2
    volume = printed_length * area
    dt = 1.0 / proc.rate_hz
    if any(sd.drive_limit for sd in timing.slowdowns):
        n_drive = sum(sd.drive_limit for sd in timing.slowdowns)
        warn.append(
            f"{n_drive} stretch(es) slowed below the requested speed by a drive limit "
            "(see slowdowns)"
        )
    cruise_flow = stats.max_flow
    if cruise_flow < proc.flow_lpm * (1.0 - 1e-6):
        warn.append(
            f"the requested speed is never reached on a printing move (largest flow "
            f"{cruise_flow:.4g} L/min of the nominal {proc.flow_lpm:.4g} L/min)"
        )
    mix = job.material.mix
    batch = mix.batch(volume, job.material.waste_fraction) if volume > 0 else None
    max_speed_used = float(final.max_speed.max())
    max_accel_used = float(final.max_accel.max())
    summary = PlanSummary(
        job=job.source,
        name=job.name,
        robot=job.robot.name,
        robot_ref=job.robot_ref,
        model=job.model,
        mount=job.mount.to_table(),
        path_kind=job.path.kind,
        program_format=FORMAT_VERSION,
        rate_hz=proc.rate_hz,
        n_setpoints=timing.n_setpoints,
        duration_s=timing.duration_s,
        print_time_s=float(stats.print_rows * dt),
        n_layers=int(tp.n_layers),
        layer_z_m=[float(z) for z in tp.layer_z_m],
        printed_length_m=printed_length,
        volume_m3=volume,
        volume_from_flow_m3=stats.volume_from_flow_m3,
        bead={"shape": proc.bead.shape, "width_m": proc.bead.width_m,
              "height_m": proc.bead.height_m, "area_m2": area},
        speed={
            "requested_mps": proc.speed_mps,
            "given_as": "speed_mps" if proc.speed_given else "flow_lpm",
            "travel_mps": proc.travel_speed_mps,
            "ramp_accel_mps2": proc.accel_mps2,
            "max_planned_mps": stats.max_speed,
        },
        flow={
            "nominal_lpm": proc.flow_lpm,
            "max_lpm": cruise_flow,
            "pump_range_lpm": [job.pump.min_flow_lpm, job.pump.max_flow_lpm],
            "printing_rows_below_pump_min": stats.low_rows,
            "printing_time_below_pump_min_s": float(stats.low_rows * dt),
        },
        mix={
            "preset": job.material.preset,
            "waste_fraction": job.material.waste_fraction,
            "per_m3": _mix_dict(mix.per_cubic_metre()),
            "batch": None if batch is None else _mix_dict(batch),
        },
        limits={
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
            "max_setpoints": job.limits.max_setpoints,
        },
        slowdowns=[sd.to_dict() for sd in timing.slowdowns],
        workspace={**stats.workspace(), **info},
        open_time_s=job.material.open_time_s,
        layers=[r.to_dict() for r in reports],
        warnings=warn,
        notes=s.notes,
        waypoints=int(tp.n_points),
        estimated_setpoints=float(s.estimate.setpoints),
        planning_time_s=time.perf_counter() - s.t_start,
    )
    return summary, reports


# -- entry points ---------------------------------------------------------------------------
def plan(job: Job | str | Path) -> Plan:
    """Plan a job in memory: waypoints, IK, timing within the drive's limits, set-points,
    summary. For a long job prefer :func:`plan_job`, which streams the program to disk.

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
        An invalid job file (names the key), or a job above ``[plan] max_setpoints``
        (:class:`~hoseprint.plan.sizing.JobSizeError`, with the estimate and the limit).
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
    s = _solve(job)
    parts: list[Program] = []
    final, stats = _stream(s, parts.append)
    summary, reports = _summary(s, final, stats)
    return Plan(Program.concatenate(parts), summary, s.toolpath, s.timing, tuple(reports))


def plan_job(
    job: Job | str | Path, out_dir: str | Path, *, preview: PreviewWriter | None = None
) -> PlanSummary:
    """Plan a job and stream ``DIR/program.csv``, then write ``DIR/summary.json``.

    The program is written chunk by chunk as it is sampled: memory does not grow with the
    number of set-points (``docs/planning.md``, "Streaming").

    Parameters
    ----------
    job
        A :class:`~hoseprint.plan.job.Job` or the path of a job TOML file.
    out_dir
        Output directory (created).
    preview
        Draws figures of the decimated program (at most 20 000 evenly spread rows), called
        as ``preview(rows, out_dir, pump_range_lpm=(min, max))`` and returning the files it
        wrote, e.g. ``hoseprint.view.preview.preview_figures``; None: no figures.

    Returns
    -------
    PlanSummary
        As written to ``summary.json``, with the files.

    Raises
    ------
    The errors of :func:`plan`; nothing is left in ``out_dir`` when planning fails.
    """
    if preview is not None and not callable(preview):
        raise TypeError(
            "preview must be a function drawing the figures (e.g. "
            f"hoseprint.view.preview.preview_figures) or None, got {preview!r}"
        )
    s = _solve(job)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    k, n = s.kin.robot.n_sections, s.kin.robot.n_tendons
    axis_names = s.job.mount.axis_names if s.job.mount.kind == "cable" else ()
    with ProgramWriter(out / "program.csv", _meta(s.job), k, n, axis_names) as writer:
        final, stats = _stream(s, writer.write, PREVIEW_ROWS if preview is not None else 0)
        summary, _ = _summary(s, final, stats)
    files: list[str] = [str(writer.path)]
    if preview is not None:
        pump = summary.flow["pump_range_lpm"]
        files += [str(f) for f in preview(stats.preview(), out, pump_range_lpm=tuple(pump))]
    path = out / "summary.json"
    files.append(str(path))
    summary = summary.with_files(tuple(files))
    summary.write_json(path)
    return summary
