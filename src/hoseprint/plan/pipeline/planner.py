"""Planning a job end to end: ``plan(job)`` in memory, ``plan_job(job, out_dir)`` streamed.

The steps (``docs/planning.md``, "Planning steps"): size the job and build its waypoints
(:mod:`~hoseprint.plan.pipeline.waypoints`), solve the IK
(:mod:`~hoseprint.plan.pose.solve`), time them within the drive's limits
(:mod:`~hoseprint.plan.timing.schedule`), then sample the set-points chunk by chunk, check the
drive limits on them, gather the statistics (:mod:`~hoseprint.plan.pipeline.summary`) and write
``program.csv`` (:mod:`~hoseprint.plan.pipeline.programfile`). All of it runs window by window
(whole layers, or stretches between stops; ``docs/planning.md``, "Windows"), so that neither
the program nor the waypoints are held whole.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hoseprint._types import F64, Progress
from hoseprint.errors import ArgumentError, HoseprintError, OutputError
from hoseprint.models import KinematicModel, model
from hoseprint.models.jacobian import bending_from_shape, shape_from_bending
from hoseprint.plan.pipeline.dynamics import HoseShaping, StretchModes, SwayPredictor
from hoseprint.plan.pipeline.job import TWIN_MODEL, Job, JobError, load_job
from hoseprint.plan.pipeline.programfile import Program, ProgramWriter
from hoseprint.plan.pipeline.summary import PlanSummary, ProgramStats
from hoseprint.plan.pipeline.waypoints import Waypoints, concatenate, job_waypoints
from hoseprint.plan.pose.ik import TaskIK
from hoseprint.plan.pose.solve import MAX_REFINE, check_shape_path, solve_toolpath
from hoseprint.plan.pose.twinpath import (
    TwinPath,
    TwinPredictor,
    TwinSpec,
    axis_errors,
    hanging_twin,
)
from hoseprint.plan.timing.following import FollowingCompensation, FollowingLoop
from hoseprint.plan.timing.limits import ChannelLimits, LimitCheck, LimitError, RateCheck
from hoseprint.plan.timing.schedule import (
    SlowDown,
    Timing,
    TimingOptions,
    TimingStart,
    interpolate_channels,
    plan_timing,
)
from hoseprint.plan.toolpath.layers import LayerReport
from hoseprint.plan.toolpath.paths import Toolpath
from hoseprint.process import LPM_PER_M3S

__all__ = ["OpenTimeError", "Plan", "PreviewWriter", "Progress", "plan", "plan_job"]

#: Draws preview figures of the decimated program into a folder; returns the files written
#: (e.g. ``hoseprint.figures.preview.preview_figures``). Called as
#: ``preview(rows, out_dir, pump_range_lpm=(min, max))``.
PreviewWriter = Callable[..., list[Path]]


#: What ``predict=`` can ask for: the twin's nozzle at the program's lengths.
PREDICTORS: tuple[str, ...] = ("twin",)


#: Rows of the program handed to ``preview`` at most (evenly spread, first and last included).
PREVIEW_ROWS = 20_000


class OpenTimeError(HoseprintError):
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
        The waypoints the program was timed on (task-space targets refined where the IK
        bisected them; the windows joined).
    timings
        The time parametrisation of each window (``docs/planning.md``, "Windows"), in order;
        window ``i`` holds the set-points ``timings[i].first_setpoint ..
        timings[i].end_setpoint - 1``.
    layers
        Per-layer report.
    """

    program: Program
    summary: PlanSummary
    toolpath: Toolpath
    timings: tuple[Timing, ...]
    layers: tuple[LayerReport, ...]


@dataclass(frozen=True)
class _Setup:
    """What every window needs: the job, the models, the limits, the waypoint windows."""

    job: Job
    kin: KinematicModel
    ik: TaskIK
    waypoints: Waypoints
    limits: ChannelLimits
    options: TimingOptions
    t_start: float
    twin: TwinPath | None = None  # model = "twin": the mechanics planner
    progress: Progress | None = None
    predictor: TwinPredictor | None = None  # predict="twin" for a kinematic plan
    predict: str | None = None
    shaping: HoseShaping | None = None  # the hose's modes per stretch, the shapers
    sway: SwayPredictor | None = None
    following: FollowingCompensation | None = None  # [dynamics] following = "compensated"


@dataclass(frozen=True)
class _Window:
    """One window solved and timed: what its set-points are sampled from."""

    toolpath: Toolpath
    uv: F64  # (N, K, 2) bending vectors at the waypoints
    platforms: F64  # (N, 3)
    timing: Timing
    axes: F64 | None = None  # (N, 3) target axes in W (model = "twin")
    stretches: list[StretchModes] = field(default_factory=list)  # modes, shaper per stretch
    lengths: F64 | None = None  # (N, n_tendons) commanded lengths (model = "twin")


@dataclass
class _Totals:
    """What the summary needs of the windows, gathered as they pass (bounded: numbers, and
    the slow-downs, one per slowed stretch)."""

    n_setpoints: int = 0
    duration_s: float = 0.0
    waypoints: int = 1
    windows: int = 0
    iterations: int = 0
    slowdowns: list[SlowDown] = field(default_factory=list)
    open_end: bool = False  # the last slow-down reaches the end of its window
    ik_info: dict[str, Any] = field(default_factory=dict)

    def add(self, w: _Window, info: dict[str, Any]) -> None:
        tm = w.timing
        self.n_setpoints = tm.end_setpoint
        self.duration_s = tm.duration_s
        self.waypoints += w.toolpath.n_points - 1
        self.windows += 1
        self.iterations = max(self.iterations, tm.iterations)
        sds = list(tm.slowdowns)
        if sds and self.open_end and tm.stretches[0][0] == 0:
            # one stretch across the stop between the windows, as the whole path has it
            sds[0] = _join(self.slowdowns.pop(), sds[0])
        self.slowdowns.extend(sds)
        self.open_end = bool(sds) and tm.stretches[-1][1] == w.toolpath.n_points - 2
        if info:
            acc = self.ik_info
            if not acc:
                acc.update(info)
            else:
                for key in ("max_position_error_m", "max_axis_error_rad",
                            "max_path_deviation_m"):
                    acc[key] = max(acc[key], info[key])
                acc["targets"] += info["targets"] - 1  # the shared first waypoint


def _join(a: SlowDown, b: SlowDown) -> SlowDown:
    """The slow-down of one stretch reported as ``a`` then ``b`` by two windows: its slowest
    point's values (the first on a tie), its first and last set-points."""
    keep = a if a.planned_mps <= b.planned_mps else b
    return replace(keep, first_setpoint=a.first_setpoint, start_s=a.start_s, layer=a.layer,
                   last_setpoint=b.last_setpoint, end_s=b.end_s)


# -- steps --------------------------------------------------------------------------------
def _check_flow(job: Job) -> None:
    """The nominal flow within the pump's range."""
    proc = job.process
    try:
        job.pump.check_flow(proc.flow_lpm)
    except ValueError as exc:
        given = "speed_mps x bead area" if proc.speed_given else "flow_lpm"
        raise JobError(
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
            raise JobError(
                f"{job.source}: a printing move's requested speed x bead area: {exc}"
            ) from None


def _setup(job: Job | str | Path, progress: Progress | None = None,
           predict: str | None = None) -> _Setup:
    """Load, check the flow, size the job and prepare its waypoint windows."""
    t_start = time.perf_counter()
    if not isinstance(job, Job):
        job = load_job(job)
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a function (step, fraction) or None, got {progress!r}")
    if predict is not None and predict not in PREDICTORS:
        raise ArgumentError(
            f"predict must be one of {', '.join(map(repr, PREDICTORS))} or None, got {predict!r}"
        )
    _check_flow(job)
    twin = job.model == TWIN_MODEL
    # a twin plan's commands are CC shapes (lengths: CC law − pretension)
    kin = model("constant" if twin else job.model, job.robot)
    ik = TaskIK(kin, job.mount, secondary=job.ik.secondary)
    waypoints = job_waypoints(job, kin)
    proc = job.process
    options = TimingOptions(rate_hz=proc.rate_hz, accel_mps2=proc.accel_mps2,
                            on_limit=proc.on_limit)
    twin_path = _twin_path(job) if twin else None
    hanging = twin_path.twin if twin_path is not None else hanging_twin(
        job.robot, TwinSpec(fill_density_kg_m3=_fill_density(job)))
    predictor = TwinPredictor(hanging) if predict and not twin else None
    try:
        limits = ChannelLimits.drive(kin.robot, proc.rate_hz)
    except ValueError as exc:
        raise JobError(f"{job.source}: {exc}") from None
    return _Setup(job, kin, ik, waypoints, limits, options, t_start, twin_path, progress,
                  predictor, predict, HoseShaping(hanging, job.dynamics.shaper),
                  SwayPredictor(proc.rate_hz), _following(job, limits))


def _following(job: Job, limits: ChannelLimits) -> FollowingCompensation | None:
    """The following-error compensation of a ``[dynamics] following = "compensated"`` job
    (the job refuses it without the twin's tensions), its commands held to the tendons'
    limits of the final check."""
    if job.dynamics.following != "compensated":
        return None
    n = job.robot.n_tendons
    try:
        return FollowingCompensation(FollowingLoop.from_robot(job.robot), (
            limits.max_speed[:n], limits.max_accel[:n], job.process.rate_hz))
    except ValueError as exc:
        raise JobError(f"{job.source}: [dynamics] following = \"compensated\": {exc}; "
                       "allowed: \"none\"") from None


def _fill_density(job: Job) -> float:
    """The mortar's density in the hose while the job runs, kg/m³ (``Job.fill``)."""
    return 0.0 if job.fill is None else job.fill.density_kg_m3


def _twin_path(job: Job) -> TwinPath:
    """The mechanics planner of a ``model = "twin"`` job."""
    return TwinPath(job.robot, job.mount, job.twin, source=job.source, axis_w=job.path.axis_w,
                    tol_m=job.ik.max_deviation_m)


def _channels(s: _Setup, lengths: F64, platforms: F64) -> F64:
    """The channels timed and checked against ``s.limits``: the tendon lengths ``(N, n)``,
    then the platform height (m) where the robot has a motorised axis."""
    if len(s.limits.names) == lengths.shape[1]:
        return lengths
    return np.column_stack([lengths, np.asarray(platforms)[:, 2]])


def _windows(s: _Setup, totals: _Totals) -> Iterator[_Window]:
    """Each window solved (IK, bisection) and timed from where the one before ended."""
    start = TimingStart()
    first_waypoint = 0
    pieces = s.waypoints.windows()
    tp = next(pieces)
    while tp is not None:
        nxt = next(pieces, None)
        built = tp.n_points  # the window's waypoints as built (before any bisection)
        _check_move_flows(s.job, tp)
        tp, uv, plats, nozzle_way, channels, axes, info = _solve_window(s, tp, first_waypoint)
        n = s.job.robot.n_tendons
        stretches = ([] if s.shaping is None
                     else s.shaping.design(tp.stop, channels[:, :n], first_waypoint))
        timing = plan_timing(nozzle_way, channels, tp.speed_mps, tp.stop, s.limits, s.options,
                             layer=tp.layer, start=replace(start, last=nxt is None),
                             printing=tp.printing,
                             shapers=[m.shaper for m in stretches] if stretches else None)
        # a twin plan's set-points interpolate its commands (linear between waypoints)
        lengths = channels[:, :n].copy() if s.twin is not None else None
        del nozzle_way, channels
        window = _Window(tp, uv, plats, timing, axes, stretches, lengths)
        totals.add(window, info)
        yield window
        assert timing.next_start is not None
        start = timing.next_start
        first_waypoint += built - 1
        tp = nxt


def _solve_window(s: _Setup, tp: Toolpath, first_waypoint: int
                  ) -> tuple[Toolpath, F64, F64, F64, F64, F64 | None, dict[str, Any]]:
    """One window's poses: the refined toolpath, the bending vectors ``(N, K, 2)``, the
    platforms ``(N, 3)`` and the nozzle ``(N, 3)`` in W, the channels to time, the target
    axes (a twin plan's, else None) and the IK's numbers for the summary (task space)."""
    job, kin, ik = s.job, s.kin, s.ik
    if s.twin is not None:
        tp, uv, plats, nozzle_way, axes, lengths = s.twin.solve_window(tp, first_waypoint)
        return tp, uv, plats, nozzle_way, _channels(s, lengths, plats), axes, {}
    info: dict[str, Any] = {}
    if tp.is_task_space:
        tp, shapes, plats, info = solve_toolpath(
            tp, ik, axis_w=job.path.axis_w, tol_m=job.ik.max_deviation_m, source=job.source,
            first_waypoint=first_waypoint)
    else:
        check_shape_path(kin, ik, tp, source=job.source, first_waypoint=first_waypoint)
        shapes, plats = np.asarray(tp.shapes), np.asarray(tp.platform_w)
    nozzle_way, _ = ik.forward(shapes, plats)
    channels = _channels(s, kin.tendon_lengths(shapes), plats)
    return tp, bending_from_shape(shapes), plats, nozzle_way, channels, None, info


def _meta(job: Job) -> dict[str, str]:
    return {
        "robot": job.robot.name,
        "model": job.model,
        "mount": job.mount.kind,
        "rate_hz": f"{job.process.rate_hz:g}",
        "job": job.name,
        "fill_density_kg_m3": f"{_fill_density(job):.6g}",
        "shaper": job.dynamics.shaper,
    }


def _setpoints(s: _Setup, windows: Iterator[_Window]) -> Iterator[Program]:
    """The program in chunks of rows, window after window: shapes, tendon lengths, nozzle,
    flow (bit for bit the rows of the whole-array computation on the windows' timing;
    ``phi`` is unwrapped across chunks and windows)."""
    job, kin = s.job, s.kin
    area = job.process.bead.area_m2
    cable = job.mount.kind == "cable"
    axis_names = job.mount.axis_names if cable else ()
    meta = _meta(job)
    prev_phi: F64 | None = None  # last raw phi row of the chunk before
    carry: F64 | None = None  # its cumulative unwrap correction
    for w in windows:
        tp = w.toolpath
        for k0, k1 in w.timing.chunks():
            t, seg, frac, speed = w.timing.sample(k0, k1)
            shape = shape_from_bending(interpolate_channels(w.uv, seg, frac))
            shape[..., 1], prev_phi, carry = _unwrap(shape[..., 1], prev_phi, carry)
            platform = interpolate_channels(w.platforms, seg, frac)
            commanded: F64 | None = None
            if s.twin is None:
                lengths = kin.tendon_lengths(shape)
                nozzle, axis_k = s.ik.forward(shape, platform)
                if s.predictor is not None:  # what the twin makes of the model's lengths
                    pos, ax = s.predictor.predict(lengths, platform)
                    s.predictor.stats.add_rows(k0, np.linalg.norm(pos - nozzle, axis=1),
                                               axis_errors(ax, axis_k))
            else:
                assert w.lengths is not None
                lengths = interpolate_channels(w.lengths, seg, frac)
                nozzle, axis = s.twin.predict(lengths, platform)
                if s.following is not None:  # the drive's lag commanded away
                    commanded = s.following.shift(t, lengths, s.twin.last_tensions_n)
                    _check_travel(s, commanded, k0)
                target = interpolate_channels(np.asarray(tp.points_w), seg, frac)
                assert w.axes is not None
                aim = interpolate_channels(w.axes, seg, frac)
                aim /= np.linalg.norm(aim, axis=1, keepdims=True)
                s.twin.stats.add_rows(k0, np.linalg.norm(nozzle - target, axis=1),
                                      axis_errors(axis, aim))
            if s.sway is not None and w.stretches:  # the hose moves by the lengths followed
                s.sway.add(k0, t, lengths, w.stretches, w.timing.stop_times_s)
            printing = tp.printing[seg]
            yield Program(
                t_s=t,
                shape=shape,
                tendon_lengths_m=lengths if commanded is None else commanded,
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


def _check_travel(s: _Setup, commanded: F64, first: int) -> None:
    """The compensated lengths within the tendons' travel (the planned ones are): else the
    :class:`LimitError` naming the tendon, the set-point and the travel."""
    robot = s.job.robot
    d = robot.drive
    disp = commanded - robot.straight_tendon_lengths_m
    bad = (disp < d.travel_min_m) | (disp > d.travel_max_m)
    if not bad.any():
        return
    k, i = (int(v) for v in np.argwhere(bad)[0])
    value = float(disp[k, i])
    allowed = d.travel_min_m if value < d.travel_min_m else d.travel_max_m
    raise LimitError(
        f"{s.job.source}: [dynamics] following = \"compensated\" shifts tendon {i + 1} to "
        f"{value:.6g} m from straight at set-point {first + k}, past its travel "
        f"[{d.travel_min_m:g}, {d.travel_max_m:g}] m; plan within the travel or set "
        f"following = \"none\"; no program written",
        limit="tendon travel", channel=f"l_{i + 1}_m", value=value, allowed=allowed,
        setpoint=first + k, t_s=float((first + k) / s.job.process.rate_hz))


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
    kind = limits.kind_of(ch)
    return LimitError(
        f"final check: {kind} {what} {value:.6g} on {limits.names[ch]} at set-point {at} "
        f"exceeds the limit {allowed:.6g} of {limits.source}; no program written",
        limit=f"{kind} {what}", channel=limits.names[ch], value=value, allowed=allowed,
        setpoint=at, t_s=float(np.int64(at) / rate_hz),
    )


def _stream(s: _Setup, totals: _Totals, sink: Callable[[Program], None],
            preview_rows: int = 0, keep: Callable[[_Window], None] | None = None
            ) -> tuple[LimitCheck, ProgramStats]:
    """Solve and time the windows, sample every set-point chunk, check the drive limits
    across the windows, gather statistics, hand the rows to ``sink`` (and each window to
    ``keep``); raises the final check's :class:`LimitError` at the end."""
    job, kin = s.job, s.kin
    drive = kin.robot.drive
    check = RateCheck(s.limits, job.process.rate_hz)
    stats = ProgramStats(
        int(s.waypoints.layer_z_m.size), job.process.rate_hz,
        job.pump.min_flow_lpm, kin.robot.straight_tendon_lengths_m,
        (drive.travel_min_m, drive.travel_max_m), job.mount.to_table(), preview_rows,
    )
    windows = _windows(s, totals)
    if keep is not None:
        windows = _tee(windows, keep)
    for chunk in _setpoints(s, windows):
        check.feed(_channels(s, chunk.tendon_lengths_m, chunk.platform_w))
        stats.add(chunk)
        sink(chunk)
        if s.progress is not None:  # the size estimate's count: the rows may pass it
            s.progress("plan", min(stats.rows / max(int(s.waypoints.estimate.setpoints), 1),
                                   1.0))
    check.finish()
    final = check.check()
    if not final.ok:
        raise _final_check_error(final, s.limits, job.process.rate_hz)
    if s.progress is not None:
        s.progress("plan", 1.0)
    return final, stats


def _twin_predicted(s: _Setup, twin_info: dict[str, Any] | None) -> dict[str, Any] | None:
    """``summary.json`` ``twin_predicted``: the twin's nozzle against the plan's own."""
    if s.predictor is not None:
        out = s.predictor.stats.predicted()
        out["against"] = f"the {s.job.model} model's nozzle at each set-point (its FK)"
        return out
    if twin_info is not None and s.predict is not None:
        return {**twin_info["predicted_nozzle_error"], "against": "the path"}
    return None


def _with(d: dict[str, Any] | None, **more: Any) -> dict[str, Any] | None:
    return None if d is None else {**d, **{k: v for k, v in more.items() if v is not None}}


def _tee(windows: Iterator[_Window], keep: Callable[[_Window], None]) -> Iterator[_Window]:
    for w in windows:
        keep(w)
        yield w


def _twin_tables(s: _Setup) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """``summary.json`` ``twin`` (a twin plan's) and the twin's tendon tensions against what
    the motors hold (a twin plan's, or a prediction's), the tensions inside ``twin`` too."""
    twin_info = s.twin.stats.to_dict(s.twin.spec, s.twin.tol_m) if s.twin is not None else None
    twin_stats = s.twin.stats if s.twin is not None else (
        s.predictor.stats if s.predictor is not None else None)
    tensions = (twin_stats.tensions(s.job.robot.drive.hold_tension_N)
                if twin_stats is not None else None)
    if tensions is not None and twin_info is not None:
        twin_info["tensions"] = tensions
    return twin_info, tensions


# -- the warning policy: what a plan warns of, in summary.json's order -----------------------
def _ik_warning(info: dict[str, Any]) -> str | None:
    if info and info["max_path_deviation_m"] > info["path_deviation_tolerance_m"]:
        return (
            f"the interpolated tip path strays up to {info['max_path_deviation_m']:.3g} m "
            f"from the target path after {MAX_REFINE} rounds of bisection, more than [ik] "
            f"max_deviation_m = {info['path_deviation_tolerance_m']:g} m"
        )
    return None


def _twin_warnings(twin: TwinPath | None, twin_info: dict[str, Any] | None) -> list[str]:
    if twin is None or twin_info is None:
        return []
    out = []
    ts = twin.stats
    if ts.unrefined:
        out.append(
            f"{ts.unrefined} segment(s) still stray from the path on the twin after "
            f"{MAX_REFINE} bisections (midpoint deviation up to "
            f"{ts.max_mid_position_m:.3g} m, {ts.max_mid_axis_rad:.3g} rad)"
        )
    err = twin_info["predicted_nozzle_error"]
    if err["max_position_m"] > twin.tol_m or err["max_axis_rad"] > twin.tol_rad:
        out.append(
            f"the twin-predicted nozzle strays up to {err['max_position_m']:.3g} m / "
            f"{err['max_axis_rad']:.3g} rad from the path at a set-point (set-point "
            f"{err['worst_setpoint']}), more than the tolerance {twin.tol_m:g} m / "
            f"{twin.tol_rad:g} rad"
        )
    return out


def _tension_warning(tensions: dict[str, Any] | None) -> str | None:
    if tensions is None or tensions["within_hold"]:
        return None
    top = np.asarray(tensions["max_tension_N"])
    i = int(np.argmax(top))
    return (
        f"the twin puts up to {top[i]:.0f} N on tendon {i + 1}, more than the "
        f"{tensions['hold_tension_N']:.0f} N its motor can hold while the board holds "
        f"([drive] motor_stall_torque_Nm, gear_ratio, capstan_radius_m, "
        f"hold_output_limit_permille): paused or stopped there, the tendon would pay out and "
        f"the nozzle miss the path (docs/compensation.md)"
    )


def _open_time_warning(job: Job, reports: list[LayerReport]) -> str | None:
    """Layers longer than the open time: a warning, or with ``strict_open_time`` the error."""
    late = [r for r in reports if not r.within_open_time]
    if not late:
        return None
    worst = max(late, key=lambda r: r.duration_s)
    msg = (
        f"{len(late)} layer(s) take longer than the open time "
        f"{job.material.open_time_s:g} s (longest: layer {worst.index}, "
        f"{worst.duration_s:.1f} s)"
    )
    if job.material.strict_open_time:
        raise OpenTimeError(f"{job.source}: [material] strict_open_time: {msg}")
    return msg


def _shaping_warning(s: _Setup) -> str | None:
    st = None if s.shaping is None else s.shaping.stats
    if st is None or not st.unshaped or s.shaping is None or s.shaping.name == "none":
        return None
    return (f"{st.unshaped} of {st.stretches} stretch(es) not shaped: the twin found no "
            f"stable equilibrium at their ends (first at waypoint(s) "
            f"{', '.join(map(str, st.failed_at))})")


def _slowdown_warning(slowdowns: list[SlowDown]) -> str | None:
    n_drive = sum(sd.drive_limit for sd in slowdowns)
    if not n_drive:
        return None
    return (f"{n_drive} stretch(es) slowed below the requested speed by a drive limit "
            "(see slowdowns)")


def _flow_warning(job: Job, stats: ProgramStats) -> str | None:
    proc = job.process
    if stats.max_flow < proc.flow_lpm * (1.0 - 1e-6):
        return (
            f"the requested speed is never reached on a printing move (largest flow "
            f"{stats.max_flow:.4g} L/min of the nominal {proc.flow_lpm:.4g} L/min)"
        )
    return None


def _warnings(s: _Setup, totals: _Totals, stats: ProgramStats,
              twin_info: dict[str, Any] | None, tensions: dict[str, Any] | None,
              reports: list[LayerReport]) -> list[str]:
    """The job's own warnings, then the plan's; raises :class:`OpenTimeError` if strict."""
    found = [
        _ik_warning(totals.ik_info),
        *_twin_warnings(s.twin, twin_info),
        _tension_warning(tensions),
        _open_time_warning(s.job, reports),
        _shaping_warning(s),
        _slowdown_warning(totals.slowdowns),
        _flow_warning(s.job, stats),
    ]
    return [*s.job.warnings, *(w for w in found if w is not None)]


def _summary(s: _Setup, totals: _Totals, final: LimitCheck, stats: ProgramStats
             ) -> tuple[PlanSummary, list[LayerReport]]:
    """The summary from the streamed statistics; raises :class:`OpenTimeError` if strict."""
    job = s.job
    twin_info, tensions = _twin_tables(s)
    layer_z = s.waypoints.layer_z_m
    reports = stats.layer_reports(layer_z, job.material.open_time_s)
    warnings = _warnings(s, totals, stats, twin_info, tensions, reports)
    summary = PlanSummary.of_plan(
        job, stats, final, s.limits, layer_z_m=layer_z, reports=reports,
        n_setpoints=totals.n_setpoints, duration_s=totals.duration_s,
        timing_iterations=totals.iterations, slowdowns=totals.slowdowns,
        waypoints=totals.waypoints, estimated_setpoints=float(s.waypoints.estimate.setpoints),
        ik_info=totals.ik_info, warnings=warnings, notes=s.waypoints.notes,
        planning_time_s=time.perf_counter() - s.t_start, twin=twin_info,
        twin_predicted=_with(_twin_predicted(s, twin_info), tensions=tensions),
        dynamics=_dynamics(s),
    )
    return summary, reports


def _dynamics(s: _Setup) -> dict[str, Any] | None:
    """``summary.json`` ``dynamics``: the shapers and the predicted sway."""
    if s.shaping is None:
        return None
    out = s.shaping.to_dict()
    if s.sway is not None:
        out["predicted_sway"] = s.sway.to_dict()
    out["following"] = ({"following": "none", "applied": False} if s.following is None
                        else s.following.to_dict())
    return out


# -- entry points ---------------------------------------------------------------------------
def plan(job: Job | str | Path, *, progress: Progress | None = None,
         predict: str | None = None) -> Plan:
    """Plan a job in memory: waypoints, IK, timing within the drive's limits, set-points,
    summary. For a long job prefer :func:`plan_job`, which streams the program to disk.

    Parameters
    ----------
    job
        A validated :class:`~hoseprint.plan.pipeline.job.Job` or the path of a job TOML file.
    progress
        Called as ``progress("plan", fraction)`` after every chunk of set-points (the
        fraction of the size estimate's count) and at the end (None: not reported).
    predict
        ``"twin"``: also report what the mechanics twin (the job's robot hanging from the
        platform, ``[twin]`` defaults) predicts the program prints — its nozzle at every
        set-point's lengths against the plan's own nozzle — as ``summary.twin_predicted``
        (for a ``model = "twin"`` plan, its own predicted error). None: not computed.

    Returns
    -------
    Plan

    Raises
    ------
    JobError
        An invalid job file (names the key), or a job above ``[plan] max_setpoints``
        (:class:`~hoseprint.plan.pipeline.sizing.JobSizeError`, with the estimate and the limit).
    WorkspaceError
        A waypoint the hose and mount cannot reach, or only past a tendon travel or mount
        limit (names the layer, the waypoint and what failed).
    TwinPathError
        ``model = "twin"``: a waypoint the twin's nozzle cannot reach (names the layer, the
        waypoint, the target and why).
    LimitError
        A drive limit the requested speed breaks, with ``on_limit = "refuse"``.
    JobError
        A flow outside the pump's range (from ``Pump.check_flow``, naming the value).
    OpenTimeError
        A layer longer than the open time with ``strict_open_time = true``.
    """
    s = _setup(job, progress, predict)
    totals = _Totals()
    parts: list[Program] = []
    kept: list[_Window] = []
    final, stats = _stream(s, totals, parts.append, keep=kept.append)
    summary, reports = _summary(s, totals, final, stats)
    return Plan(Program.concatenate(parts), summary, concatenate([w.toolpath for w in kept]),
                tuple(w.timing for w in kept), tuple(reports))


def plan_job(
    job: Job | str | Path, out_dir: str | Path, *, preview: PreviewWriter | None = None,
    progress: Progress | None = None, predict: str | None = None,
) -> PlanSummary:
    """Plan a job and stream ``DIR/program.csv``, then write ``DIR/summary.json``.

    The job is planned window by window and the program written chunk by chunk as it is
    sampled: memory does not grow with the number of set-points or layers
    (``docs/planning.md``, "Windows" and "Streaming").

    Parameters
    ----------
    job
        A :class:`~hoseprint.plan.pipeline.job.Job` or the path of a job TOML file.
    out_dir
        Output directory (created).
    preview
        Draws figures of the decimated program (at most 20 000 evenly spread rows), called
        as ``preview(rows, out_dir, pump_range_lpm=(min, max))`` and returning the files it
        wrote, e.g. ``hoseprint.figures.preview.preview_figures``; None: no figures.
    progress
        Called as ``progress("plan", fraction)`` after every chunk of set-points written and
        at the end (the CLI draws a bar with it); None: not reported.
    predict
        ``"twin"``: ``summary.json`` ``twin_predicted``, as in :func:`plan`.

    Returns
    -------
    PlanSummary
        As written to ``summary.json``, with the files.

    Raises
    ------
    OutputError
        ``out_dir`` cannot be created (a file of that name, no permission).
    The errors of :func:`plan`; nothing is left in ``out_dir`` when planning fails.
    """
    if preview is not None and not callable(preview):
        raise TypeError(
            "preview must be a function drawing the figures (e.g. "
            f"hoseprint.figures.preview.preview_figures) or None, got {preview!r}"
        )
    s = _setup(job, progress, predict)
    out = Path(out_dir)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file of that name, no permission: said as the system says it
        raise OutputError(str(exc)) from None
    k, n = s.kin.robot.n_sections, s.kin.robot.n_tendons
    axis_names = s.job.mount.axis_names if s.job.mount.kind == "cable" else ()
    totals = _Totals()
    try:
        with ProgramWriter(out / "program.csv", _meta(s.job), k, n, axis_names) as writer:
            final, stats = _stream(s, totals, writer.write,
                                   PREVIEW_ROWS if preview is not None else 0)
            summary, _ = _summary(s, totals, final, stats)
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()  # nothing is left of a failed plan
        raise
    files: list[str] = [str(writer.path)]
    if preview is not None:
        pump = summary.flow["pump_range_lpm"]
        files += [str(f) for f in preview(stats.preview(), out, pump_range_lpm=tuple(pump))]
    path = out / "summary.json"
    files.append(str(path))
    summary = summary.with_files(tuple(files))
    summary.write_json(path)
    return summary
