"""Planning with the mechanics twin (``model = "twin"``): tendon lengths for the twin's nozzle.

:class:`TwinPath` solves a window of waypoints with the mechanics IK
(:class:`hoseprint.twin.ik.TwinIK`), warm-started along the path, with the platform taking up
the position along the mount's axes; it checks every segment's interpolated lengths with a
twin solve at its midpoint (quarter points too where the taut tendons switch) and bisects
where the twin's nozzle strays; :class:`TwinPredictor` gives the twin's nozzle at every
set-point (of a twin plan, or of a kinematic plan with ``predict="twin"``).
``docs/planning.md``, "Planning with the twin".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hoseprint._types import F64
from hoseprint.errors import UnreachableError
from hoseprint.frames import R_WB
from hoseprint.models import model as get_model
from hoseprint.plan.pose.ik import TaskIK
from hoseprint.plan.pose.mount import Mount
from hoseprint.plan.toolpath.paths import Toolpath
from hoseprint.robot import Robot
from hoseprint.twin.ik import TwinIK, TwinIKResult
from hoseprint.twin.result import TwinResult
from hoseprint.twin.snug import DEFAULT_MIN_TENSION_N
from hoseprint.twin.solver import Twin

__all__ = [
    "MAX_REFINE", "TWIN_TOL_M", "TWIN_TOL_RAD", "TwinPath", "TwinPathError", "TwinPredictor",
    "TwinSpec", "TwinStats", "axis_errors", "hanging_twin",
]

MAX_REFINE = 8  # bisection depth per segment where the interpolated lengths stray
TWIN_TOL_M = 1e-5  # the IK's position tolerance at a waypoint, m
TWIN_TOL_RAD = 1e-5  # the IK's axis tolerance at a waypoint, rad
#: Turns, deg, of the warm command about the hose axis tried as starts where the warm-started
#: solve misses (a crease: the taut tendons switch; docs/planning.md).
CREASE_TURNS_DEG = (10.0, -10.0, 20.0, -20.0, 30.0, -30.0)
#: Where a segment's interpolated lengths are checked on the twin: its midpoint, or, where
#: the set of taut tendons differs between its ends (a crease), these fractions.
CREASE_FRACTIONS = (0.25, 0.5, 0.75)
PREDICT_CHUNK = 1024  # set-points per batched twin solve (bounds the twin results' memory)
_G_W = np.array([0.0, 0.0, -9.81])  # gravity in W, m/s²


@dataclass(frozen=True)
class TwinSpec:
    """The optional ``[twin]`` table of a ``model = "twin"`` job (``docs/planning.md``,
    "Planning with the twin").

    Attributes
    ----------
    pretension_m
        Subtracted from every commanded tendon length, m (keeps the antagonists taut).
    fill_density_kg_m3
        Mortar in the hose bore, kg/m³ (0: the empty hose).
    elements_per_span
        The twin's elements between collars.
    min_bend_radius_m
        The hose's rated minimum bend radius, m (None: the collar-arm limit only).
    max_axis_deviation_rad
        Largest nozzle axis deviation between waypoints, rad (the position's is
        ``[ik] max_deviation_m``).
    intent_model
        The kinematic model whose nozzle path a shape-space path (``shape-sweep``) means.
    min_tension_n
        The snug law's minimum tension, N (:class:`~hoseprint.twin.snug.SnugLaw`): where the
        CC law and the pretension would leave a tendon below it, the tendons of its section
        are hauled in together until the least-tensioned carries it (0: the CC law alone,
        slack tendons paid out as it says).
    """

    pretension_m: float = 3e-3
    fill_density_kg_m3: float = 0.0
    elements_per_span: int = 2
    min_bend_radius_m: float | None = None
    max_axis_deviation_rad: float = 1e-3
    intent_model: str = "euler"
    min_tension_n: float = DEFAULT_MIN_TENSION_N


class TwinPathError(UnreachableError):
    """A waypoint the twin's nozzle cannot reach (or only past a drive or mount limit).

    Attributes
    ----------
    waypoint
        Its index in the job (counted over the windows, as built, before any bisection; a
        bisection point is named by the waypoint that ends its segment).
    layer
        Its layer.
    target_position_w, target_axis_w
        The target in W (m; unit).
    reason
        What is missed, in words.
    """

    def __init__(self, message: str, *, waypoint: int, layer: int, target_position_w: F64,
                 target_axis_w: F64, reason: str) -> None:
        super().__init__(message)
        self.waypoint = waypoint
        self.layer = layer
        self.target_position_w = target_position_w
        self.target_axis_w = target_axis_w
        self.reason = reason


@dataclass
class TwinStats:
    """What the summary reports of a twin plan, gathered over the windows and set-points."""

    waypoints: int = 0
    refined_segments: int = 0
    inserted: int = 0
    twin_solves: int = 0
    max_ik_position_error_m: float = 0.0
    max_ik_axis_error_rad: float = 0.0
    max_mid_position_m: float = 0.0
    max_mid_axis_rad: float = 0.0
    crease_restarts: int = 0  # waypoints solved from a turned start (a crease)
    unrefined: int = 0  # segments still above the tolerance after MAX_REFINE bisections
    rows: int = 0
    max_position_m: float = 0.0
    sum_position2: float = 0.0
    max_axis_rad: float = 0.0
    sum_axis2: float = 0.0
    worst_setpoint: int = 0
    max_tension_n: F64 | None = None  # per tendon, over the predicted set-points
    extra: dict[str, Any] = field(default_factory=dict)

    def add_tensions(self, tensions_n: F64) -> None:
        """Fold ``(n, n_tendons)`` tendon tensions (N) into the per-tendon maxima."""
        if tensions_n.size == 0:
            return
        top = np.asarray(tensions_n, dtype=np.float64).max(axis=0)
        self.max_tension_n = top if self.max_tension_n is None else np.maximum(
            self.max_tension_n, top)

    def tensions(self, hold_tension_n: float) -> dict[str, Any] | None:
        """The largest tension per tendon against what a motor can hold (N)."""
        if self.max_tension_n is None:
            return None
        top = self.max_tension_n
        return {"max_tension_N": [float(v) for v in top], "hold_tension_N": hold_tension_n,
                "within_hold": bool(np.all(top <= hold_tension_n))}

    def add_rows(self, first: int, pos_err: F64, axis_err: F64) -> None:
        if pos_err.size == 0:
            return
        self.rows += int(pos_err.size)
        i = int(np.argmax(pos_err))
        if pos_err[i] > self.max_position_m:
            self.max_position_m = float(pos_err[i])
            self.worst_setpoint = first + i
        self.sum_position2 += float(pos_err @ pos_err)
        self.max_axis_rad = max(self.max_axis_rad, float(axis_err.max()))
        self.sum_axis2 += float(axis_err @ axis_err)

    def predicted(self) -> dict[str, Any]:
        """The predicted nozzle error over the set-points fed to :meth:`add_rows`."""
        n = max(self.rows, 1)
        return {
            "setpoints": self.rows,
            "max_position_m": self.max_position_m,
            "rms_position_m": float(np.sqrt(self.sum_position2 / n)),
            "max_axis_rad": self.max_axis_rad,
            "rms_axis_rad": float(np.sqrt(self.sum_axis2 / n)),
            "worst_setpoint": self.worst_setpoint,
        }

    def to_dict(self, spec: TwinSpec, tol_m: float) -> dict[str, Any]:
        return {
            "pretension_m": spec.pretension_m,
            "min_tension_n": spec.min_tension_n,
            "fill_density_kg_m3": spec.fill_density_kg_m3,
            "shape_columns": "constant-curvature shape whose CC tendon lengths minus the "
                             "pretension (and, where the snug law hauls them in, minus its "
                             "per-section haul-in) are the program's lengths",
            "predicted_nozzle_error": self.predicted(),
            "waypoints": {
                "solved": self.waypoints,
                "inserted_by_bisection": self.inserted,
                "segments_refined": self.refined_segments,
                "segments_above_tolerance": self.unrefined,
                "crease_restarts": self.crease_restarts,
                "max_ik_position_error_m": self.max_ik_position_error_m,
                "max_ik_axis_error_rad": self.max_ik_axis_error_rad,
                "max_midpoint_position_deviation_m": self.max_mid_position_m,
                "max_midpoint_axis_deviation_rad": self.max_mid_axis_rad,
            },
            "tolerance": {"position_m": tol_m,
                          "axis_rad": spec.max_axis_deviation_rad},
            "twin_solves": self.twin_solves,
        }


@dataclass(frozen=True)
class _Point:
    """One solved waypoint: target, command, platform, the twin's equilibrium there."""

    target: F64  # (3,) W
    axis: F64  # (3,) W, unit
    res: TwinIKResult
    platform: F64  # (3,) W
    nozzle: F64  # (3,) W, the twin's


class TwinPredictor:
    """The twin's nozzle at a program's lengths, set-point after set-point (warm-started
    along the program): what the twin predicts a plan prints.

    Parameters
    ----------
    twin
        The twin (the hose hanging from the platform: gravity ``R_WB^T (0, 0, -9.81)``).
    """

    def __init__(self, twin: Twin) -> None:
        self.twin = twin
        self.stats = TwinStats()
        self._warm: TwinResult | None = None
        #: the tendon tensions at the last call's set-points, ``(n, n_tendons)`` N
        self.last_tensions_n: F64 = np.zeros((0, twin.robot.n_tendons))

    def predict(self, lengths: F64, platforms: F64) -> tuple[F64, F64]:
        """The twin's nozzle position and axis in W at set-points, in order (each solve
        warm-started from the one before, across calls).

        Parameters
        ----------
        lengths
            Commanded lengths ``(n, n_tendons)``, m.
        platforms
            Platform positions ``(n, 3)`` in W, m.

        Returns
        -------
        position_w, axis_w
            ``(n, 3)`` each (m; unit).
        """
        pos = np.empty((lengths.shape[0], 3))
        ax = np.empty((lengths.shape[0], 3))
        tensions = np.empty(lengths.shape)
        for i in range(0, lengths.shape[0], PREDICT_CHUNK):
            j = min(i + PREDICT_CHUNK, lengths.shape[0])
            tw = self.twin.solve(lengths_m=lengths[i:j], warm_start=self._warm)
            self.stats.twin_solves += j - i
            tensions[i:j] = np.asarray(tw.tensions_n).reshape(j - i, -1)
            self.stats.add_tensions(tensions[i:j])
            pos[i:j] = platforms[i:j] + tw.position_b @ R_WB.T
            ax[i:j] = tw.axis_b @ R_WB.T
            self._warm = tw
        self.last_tensions_n = tensions
        return pos, ax


def hanging_twin(robot: Robot, spec: TwinSpec | None = None) -> Twin:
    """The twin of ``robot`` hanging from its platform, with a job's ``[twin]`` table (None:
    its defaults, as for a kinematic job)."""
    spec = TwinSpec() if spec is None else spec
    return Twin(robot, gravity_mps2=R_WB.T @ _G_W,
                fill_density_kg_m3=spec.fill_density_kg_m3,
                elements_per_span=spec.elements_per_span,
                min_bend_radius_m=spec.min_bend_radius_m)


class TwinPath:
    """The twin, its IK and the mount of a ``model = "twin"`` job; solves windows in order.

    Parameters
    ----------
    robot, mount
        The job's robot and mount.
    spec
        Its ``[twin]`` table (None: the defaults).
    source
        The job's name in messages (its file).
    axis_w
        The nozzle axis of a task-space path in W (unit).
    tol_m
        ``[ik] max_deviation_m``: the nozzle's largest distance from the path between
        waypoints, m.
    """

    def __init__(self, robot: Robot, mount: Mount, spec: TwinSpec | None = None, *,
                 source: str, axis_w: ArrayLike, tol_m: float) -> None:
        spec = TwinSpec() if spec is None else spec
        self.spec = spec
        self.mount = mount
        self.source = source
        self.axis_w = np.asarray(axis_w, dtype=np.float64)
        self.twin = hanging_twin(robot, spec)
        self.ik = TwinIK(self.twin, model="constant", pretension_m=spec.pretension_m,
                         tol_m=TWIN_TOL_M, tol_rad=TWIN_TOL_RAD,
                         min_tension_n=spec.min_tension_n)
        self.intent = TaskIK(get_model(spec.intent_model, robot), mount)
        self.sel = np.asarray(mount.selection, dtype=np.float64)  # (3, m) unit columns, W
        self.offset = np.asarray(mount.offset_m, dtype=np.float64)
        m = self.sel.shape[1]
        self.free_b: F64 | None = (R_WB.T @ self.sel).T if 0 < m < 3 else None
        self.axis_only = m >= 3  # the platform takes up the whole position
        self.tol_m = tol_m
        self.tol_rad = spec.max_axis_deviation_rad
        self._predictor = TwinPredictor(self.twin)
        self.stats = self._predictor.stats
        self._last: _Point | None = None  # the last waypoint solved (a window's first)

    # -- one waypoint ---------------------------------------------------------------------
    def _solve(self, target: F64, axis: F64, warm: TwinIKResult | None,
               where: tuple[int, int]) -> _Point:
        a_b = R_WB.T @ axis
        p_b = None if self.axis_only else R_WB.T @ (target - self.offset)
        free = self.free_b if p_b is not None else None
        res = self.ik.solve(a_b, p_b, warm_start=warm, raise_on_unreachable=False, free_b=free)
        self.stats.twin_solves += int(res.twin_solves)
        if not bool(res.reachable) and warm is not None:
            # a crease: the taut tendons switch and the command jumps to another branch;
            # start from the warm command turned about the hose axis, both ways
            for deg in CREASE_TURNS_DEG:
                a = np.radians(deg)
                turn = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
                trial = self.ik.solve(a_b, p_b, raise_on_unreachable=False, free_b=free,
                                      start_bending_rad=warm.bending_rad @ turn)
                self.stats.twin_solves += int(trial.twin_solves)
                if bool(trial.reachable):
                    res = trial
                    self.stats.crease_restarts += 1
                    break
        nozzle_rel = R_WB @ res.position_b
        platform = self.offset + self.sel @ (self.sel.T @ (target - self.offset - nozzle_rel))
        reason = "" if bool(res.reachable) else str(res.reason)
        if not reason and bool(self.mount.outside(platform)):
            reason = ("the platform would leave the mount's workspace: "
                      + self.mount.why_outside(platform))
        if reason:
            self._refuse(target, axis, where, reason)
        self.stats.max_ik_position_error_m = max(self.stats.max_ik_position_error_m,
                                                 float(res.position_error_m))
        self.stats.max_ik_axis_error_rad = max(self.stats.max_ik_axis_error_rad,
                                               float(res.axis_error_rad))
        return _Point(target, axis, res, platform, platform + nozzle_rel)

    def _refuse(self, target: F64, axis: F64, where: tuple[int, int], reason: str) -> NoReturn:
        waypoint, layer = where
        hint = ""
        if "error" in reason:
            hint = (f" (with [twin] pretension_m = {self.spec.pretension_m:g} m; more keeps "
                    "the antagonist tendons taut)")
        raise TwinPathError(
            f"{self.source}: layer {layer}, waypoint {waypoint}: the twin's nozzle cannot "
            f"reach {np.round(target, 6).tolist()} m with axis {np.round(axis, 6).tolist()} "
            f"(W): {reason}{hint}; no program written",
            waypoint=waypoint, layer=layer, target_position_w=target.copy(),
            target_axis_w=axis.copy(), reason=reason,
        )

    # -- a segment, bisected where the interpolated lengths stray -----------------------------
    def _segment(self, a: _Point, b: _Point, where: tuple[int, int], depth: int,
                 out: list[_Point]) -> bool:
        """Append the points after ``a`` up to ``b`` (bisection points, then ``b``); True
        when the segment was split."""
        dev_p, dev_a = 0.0, 0.0
        crease = not np.array_equal(a.res.twin.tensions_n > 0.0, b.res.twin.tensions_n > 0.0)
        for f in CREASE_FRACTIONS if crease else (0.5,):
            lengths = a.res.tendon_lengths_m + f * (b.res.tendon_lengths_m - a.res.tendon_lengths_m)
            tw = self.twin.solve(lengths_m=lengths, warm_start=a.res.twin)
            self.stats.twin_solves += 1
            plat = a.platform + f * (b.platform - a.platform)
            aim = a.axis + f * (b.axis - a.axis)
            dev_p = max(dev_p, float(np.linalg.norm(
                plat + R_WB @ tw.position_b - (a.target + f * (b.target - a.target)))))
            dev_a = max(dev_a, _angle(R_WB @ tw.axis_b, aim / np.linalg.norm(aim)))
        target = 0.5 * (a.target + b.target)
        axis = a.axis + b.axis
        axis = axis / np.linalg.norm(axis)
        if (dev_p <= self.tol_m and dev_a <= self.tol_rad) or depth >= MAX_REFINE:
            if dev_p > self.tol_m or dev_a > self.tol_rad:
                self.stats.unrefined += 1
            self.stats.max_mid_position_m = max(self.stats.max_mid_position_m, dev_p)
            self.stats.max_mid_axis_rad = max(self.stats.max_mid_axis_rad, dev_a)
            out.append(b)
            return False
        mid = self._solve(target, axis, a.res, where)
        self.stats.inserted += 1
        self._segment(a, mid, where, depth + 1, out)
        self._segment(mid, b, where, depth + 1, out)
        return True

    # -- a window -----------------------------------------------------------------------
    def solve_window(self, tp: Toolpath, first_waypoint: int = 0
                     ) -> tuple[Toolpath, F64, F64, F64, F64, F64]:
        """Solve a window's waypoints in order, warm-started (from the window before too).

        Parameters
        ----------
        tp
            The window (task-space, or a shape path whose nozzle path under
            ``[twin] intent_model`` is the target).
        first_waypoint
            Index of the window's first waypoint in the job (for messages).

        Returns
        -------
        toolpath, bending, platforms, nozzle_w, axes_w, lengths
            The refined task-space toolpath (N' waypoints), the commands as CC bending
            vectors ``(N', K, 2)`` rad, the platform positions ``(N', 3)`` m in W, the twin's
            nozzle there ``(N', 3)`` m in W, the target axes ``(N', 3)`` (W, unit), the
            commanded lengths ``(N', n_tendons)`` m.

        Raises
        ------
        TwinPathError
            A waypoint out of reach (names it, its layer, the target and why).
        """
        if tp.is_task_space:
            points = np.asarray(tp.points_w, dtype=np.float64)
            axis_w = self.axis_w
            axes = np.broadcast_to(axis_w, points.shape).copy()
        else:
            points, axes = self.intent.forward(np.asarray(tp.shapes), np.asarray(tp.platform_w))
        n = points.shape[0]
        layer = tp.layer

        def where(i: int) -> tuple[int, int]:
            return first_waypoint + i, int(layer[min(max(i - 1, 0), layer.size - 1)])

        last = self._last
        if last is not None and np.array_equal(last.target, points[0]) and np.array_equal(
                last.axis, axes[0]):
            first = last
        else:
            first = self._solve(points[0], axes[0], None if last is None else last.res, where(0))
            self.stats.waypoints += 1
        solved: list[_Point] = [first]
        counts = np.ones(max(n - 1, 0), dtype=np.intp)
        for i in range(1, n):
            b = self._solve(points[i], axes[i], solved[-1].res, where(i))
            self.stats.waypoints += 1
            before = len(solved)
            if self._segment(solved[-1], b, where(i), 0, solved):
                self.stats.refined_segments += 1
            counts[i - 1] = len(solved) - before
        self._last = solved[-1]
        new_points = np.array([p.target for p in solved])
        out = _refined(tp, new_points, counts)
        bending = np.array([p.res.bending_rad for p in solved])
        plats = np.array([p.platform for p in solved])
        nozzle = np.array([p.nozzle for p in solved])
        axes_out = np.array([p.axis for p in solved])
        lengths = np.array([p.res.tendon_lengths_m for p in solved])
        return out, bending, plats, nozzle, axes_out, lengths

    # -- set-points -----------------------------------------------------------------------
    def predict(self, lengths: F64, platforms: F64) -> tuple[F64, F64]:
        """The twin's nozzle at set-points (:meth:`TwinPredictor.predict`)."""
        return self._predictor.predict(lengths, platforms)

    @property
    def last_tensions_n(self) -> F64:
        """The tendon tensions at the last :meth:`predict`'s set-points, ``(n, n_tendons)`` N."""
        return self._predictor.last_tensions_n


def _angle(a: F64, b: F64) -> float:
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), float(a @ b)))


def axis_errors(a: F64, b: F64) -> F64:
    """Angles between unit vectors ``(n, 3)``, rad."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("ij,ij->i", a, b))


def _refined(tp: Toolpath, points: F64, counts: NDArray[np.intp]) -> Toolpath:
    """The toolpath with ``counts[j]`` sub-segments in place of segment ``j`` (inserted points
    are not stops)."""
    stop = np.zeros(points.shape[0], dtype=bool)
    ends = np.concatenate([[0], np.cumsum(counts)])
    stop[ends] = tp.stop
    return tp.with_points(points, counts, stop)
