"""Mechanics-based inverse kinematics: tendon lengths that point the *twin's* nozzle.

The kinematic models answer "which tendon lengths give this shape" for an idealised hose.
Under gravity, with stretching tendons and chords between collars, the hose that the
mechanics twin (:class:`hoseprint.Twin`) computes bends differently. :class:`TwinIK` finds
commanded lengths whose *twin equilibrium* has the nozzle axis (and, where reachable, the
nozzle position) asked for, all in the base frame B.

Unknowns. Not the six lengths: the command is parametrised by bending vectors
``c = (u_k, v_k) = theta_k (cos phi_k, sin phi_k)`` per section, mapped to lengths by a
kinematic model's tendon law, minus a fixed pretension::

    lengths_m = model.tendon_lengths(shape_from_bending(c)) - pretension_m

(every model's law is linear in ``c``: ``lengths = l0 + c D``), so every command is an
antagonistic one: hauling a tendon in pays its opposite out.

Targets. An axis (2 equations) leaves 2 of the ``2K = 4`` unknowns free. ``redundancy=``

``"equal-split"`` (default)
    every section is commanded the same bending vector ``w / K``: the kinematic
    least-bending shape of a "virtual" axis, and the IK solves 2 equations for ``w``. The
    command moves smoothly with the target.
``"least-bending"``
    all ``2K`` bending vectors, with the smallest ``sum_k |c_k|^2`` that meets the target on
    the twin (the kinematic IK's "least-bending" choice, the twin in place of the model). Its
    optimum often sits where a tendon is just taut, and can jump along a trajectory.

An axis and a position (5 equations) over-determine the 4 unknowns: the result is the
weighted least-squares fit (``position_scale_m`` metres weigh as one radian), reachable when
both errors are within tolerance.

Solver. Gauss–Newton with Levenberg damping (Nielsen's update, gain-ratio acceptance) on
the residual ``(a - a*, (x - x*) / scale)`` (``a`` the nozzle axis, ``x`` its position);
under ``"least-bending"`` the step toward ``c = 0`` in the Jacobian's null space (SVD) is
added. The Jacobian with respect to the unknowns is taken by forward differences of
warm-started twin solves (one batched twin call), kept up to date by Broyden's rank-one
update after each accepted step, and re-taken when a step fails or the fit looks
stationary. The twin's validity domain enters as linearised per-section margins (the
tightest bend against the collar-arm or rated limit), held just inside by an active-set step,
so an unreachable target ends on the rim of the domain. A result keeps its Jacobian and
its twin state: ``warm_start=`` a previous result (a slowly moving target) typically costs
one to three warm twin solves. A cold solve starts from the kinematic model's own IK: the
closed-form least-bending shape for an axis (:func:`axis_guess`: exact for every model,
whose section rotations are all ``Rz(phi) Ry(theta) Rz(-phi)``), refined by Gauss–Newton on
the model's forward kinematics (:func:`hoseprint.plan.ik.nozzle_jacobian`) when a position
is asked for too.

Every iterate is a converged equilibrium of the twin (commands it refuses are rejected
steps). A target not met within tolerance is reported (``reachable`` False, or
:class:`TwinIKUnreachableError`) with the closest equilibrium found: the twin state at the
command that minimises the weighted residual (a local search). See ``docs/twin_ik.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hoseprint.models import model as get_model
from hoseprint.models.base import KinematicModel
from hoseprint.plan.ik import nozzle_jacobian, shape_from_bending
from hoseprint.twin import Twin, TwinResult, UnreachableError

__all__ = ["REDUNDANCY", "TwinIK", "TwinIKResult", "TwinIKUnreachableError", "axis_guess"]

F64 = NDArray[np.float64]

#: How :class:`TwinIK` resolves the free unknowns of an axis-only target.
REDUNDANCY: tuple[str, ...] = ("equal-split", "least-bending")

_UNIT_TOL = 1e-6  # |target_axis_b| must be within this of 1
_FD_STEP_RAD = 1e-6  # forward-difference step of the bending vectors, rad
_MAX_STEP_RAD = 0.3  # largest change of one section's bending vector per iteration, rad
_RANK_RTOL = 1e-8  # singular values below this fraction of the largest span the null space
_LAMBDA_START = 1e-6  # Levenberg damping, relative to the largest singular value squared
_LAMBDA_MIN = 1e-12
_LAMBDA_MAX = 1e6  # damping past which no step improves: the iteration stops there
_LAMBDA_STATIONARY = 1e-2  # a tiny step at damping up to this is stationarity of the fit
_STATIONARY_FRACTION = 1e-3  # "tiny": below this fraction of tol_rad
_LAMBDA_CONSTRAINED = 1e-6  # least damping of a step held on the domain margins
_GAIN_ACCEPT = 1e-4  # accept a step that achieves this fraction of its predicted decrease
_BETA_MIN = 1e-4  # smallest fraction of the least-bending step tried before more damping
_NULL_TOL_RAD = 1e-4  # least-bending step below which the least bending counts as stationary
_MARGIN_SAFETY = 1e-3  # steps keep the domain margins (curvature / limit - 1) below -this
_KINEMATIC_ITERATIONS = 50  # Gauss-Newton iterations of the kinematic start
_GAIN_TILT_MIN = 0.05  # axis tilt, rad, below which the bending gain of a pose start is 1
_START_HALVINGS = 30  # halvings of a cold start the twin refuses, toward the straight hose


@dataclass(frozen=True, eq=False)
class TwinIKResult:
    """Result of :meth:`TwinIK.solve`: a command, the twin's equilibrium at it, the errors.

    All vectors are in the base frame B (DESIGN.md §2).

    Attributes
    ----------
    lengths_m
        Commanded tendon lengths, m, ``(n_tendons,)``, paper order: what the drives pay out.
    bending_rad
        The command's bending vectors ``(u, v)`` per section, rad, ``(n_sections, 2)``: the
        shape whose lengths under the IK's kinematic model, minus the pretension, are
        ``lengths_m``. Not the twin's shape (that is ``twin.shape``).
    twin
        The twin's equilibrium at ``lengths_m`` (a converged :class:`hoseprint.TwinResult`).
        For an unreachable target it is the closest equilibrium found.
    target_axis_b
        The nozzle axis asked for, unit, ``(3,)``.
    target_position_b
        The nozzle position asked for, m, ``(3,)``; None when only the axis was asked for.
    axis_error_rad
        Angle between the twin's nozzle axis and the target axis, rad.
    position_error_m
        Distance between the twin's nozzle and the target position, m (0 when no position
        was asked for).
    iterations
        Gauss–Newton iterations on the twin (the kinematic start not counted).
    twin_solves
        Twin equilibria computed, the finite-difference ones included.
    jacobian_evaluations
        Finite-difference Jacobians taken (each is one batched twin call of ``2K`` solves).
    converged
        The iteration stopped at a solution: the target met within tolerance with the least
        bending stationary, or (an over-determined or unreachable target) a stationary point
        of the least-squares fit.
    reachable
        The target is met: ``axis_error_rad <= tol_rad``, ``position_error_m <= tol_m``, and
        the tendon displacements are within the drive's travel.
    reason
        Why the target is not reachable, in words ("" when it is).
    """

    lengths_m: F64
    bending_rad: F64
    twin: TwinResult
    target_axis_b: F64
    target_position_b: F64 | None
    axis_error_rad: float
    position_error_m: float
    iterations: int
    twin_solves: int
    jacobian_evaluations: int
    converged: bool
    reachable: bool
    reason: str
    _jacobian: F64 = field(repr=False)
    _unknowns: str = field(repr=False)
    _owner: object = field(repr=False)

    @property
    def command_shape(self) -> F64:
        """The command as a shape ``(theta, phi)`` per section, rad, ``(n_sections, 2)``."""
        return shape_from_bending(self.bending_rad)

    @property
    def axis_b(self) -> F64:
        """The twin's nozzle axis (tip frame ``z``) in B, unit, ``(3,)``."""
        return self.twin.tip_pose[:3, 2].copy()

    @property
    def position_b(self) -> F64:
        """The twin's nozzle position in B, m, ``(3,)``."""
        return self.twin.tip_pose[:3, 3].copy()


class TwinIKUnreachableError(ValueError):
    """The twin cannot reach the target within tolerance.

    Attributes
    ----------
    result
        The :class:`TwinIKResult` at the closest equilibrium found (``reachable`` False):
        ``result.twin`` is that equilibrium, ``result.lengths_m`` its command.
    reason
        What is not met, in words.
    """

    def __init__(self, message: str, result: TwinIKResult) -> None:
        super().__init__(message)
        self.result = result
        self.reason = result.reason


def _vector3(name: str, value: Any) -> F64:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 3-vector in the base frame B, got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(
            f"{name} must be a 3-vector in the base frame B, got shape {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number > 0, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    return v


def axis_guess(target_axis_b: ArrayLike, n_sections: int) -> F64:
    """The least-bending shape whose nozzle axis is ``target_axis_b``, for any model.

    Every section bent by ``alpha / K`` toward the target's azimuth ``phi``, with ``alpha``
    the angle between ``z_B`` and the target: ``prod_k Rz(phi) Ry(alpha/K) Rz(-phi)`` is
    ``Rz(phi) Ry(alpha) Rz(-phi)``, and no other split bends less (the axis turns by at most
    ``sum_k theta_k``, so ``sum_k theta_k^2 >= alpha^2 / K``).

    Parameters
    ----------
    target_axis_b
        Unit vector ``(3,)`` in B.
    n_sections
        ``K``.

    Returns
    -------
    bending
        ``(K, 2)`` bending vectors ``(u, v)``, rad.
    """
    if (
        isinstance(n_sections, bool)
        or not isinstance(n_sections, (int, np.integer))
        or n_sections < 1
    ):
        raise ValueError(f"n_sections must be an integer >= 1, got {n_sections!r}")
    t = _vector3("target_axis_b", target_axis_b)
    if not np.linalg.norm(t) > 0.0:
        raise ValueError(f"target_axis_b must be a non-zero direction, got {t.tolist()!r}")
    alpha = math.atan2(math.hypot(t[0], t[1]), t[2])
    phi = math.atan2(t[1], t[0])
    row = (alpha / n_sections) * np.array([math.cos(phi), math.sin(phi)])
    return np.tile(row, (n_sections, 1))


class TwinIK:
    """Tendon lengths that bring the twin's nozzle to a target axis (and position).

    Parameters
    ----------
    twin
        The mechanics twin (its robot, gravity and discretisation).
    model
        Kinematic model whose tendon law maps the bending-vector unknowns to lengths and
        whose IK starts a cold solve: a registered name (``"constant"``, ``"euler"``,
        ``"calibrated"``) or a :class:`~hoseprint.KinematicModel` of the twin's robot.
    pretension_m
        Fixed amount, m, subtracted from every commanded length (scalar, or one per tendon
        ``(n_tendons,)``), each ``>= 0``: it tensions the tendons of the straight hose
        (``EA * pretension / length``), so fewer go slack when the hose bends.
    max_iterations
        Largest number of Gauss–Newton iterations on the twin per solve.
    tol_rad
        Largest accepted nozzle axis error, rad. A fit that misses the target stops as
        stationary when its Gauss–Newton step falls below ``1e-3 * tol_rad`` (on a fresh
        Jacobian), or when no damped step improves it.
    tol_m
        Largest accepted nozzle position error, m (position targets only).
    position_scale_m
        Metres of position error that weigh as much as one radian of axis error in the
        least-squares fit of an axis-and-position target. Default: the hose length.
    redundancy
        How the 2 free unknowns of an axis-only target are fixed: ``"equal-split"``
        (default) commands every section the same bending vector, the kinematic
        least-bending shape of some "virtual" axis, and solves for that axis (2 unknowns,
        2 equations: smooth along a trajectory); ``"least-bending"`` takes all ``2K``
        bending vectors and the smallest ``sum |c_k|^2`` that meets the target on the twin
        (which can jump where tendons go slack; see ``docs/twin_ik.md``).

    Examples
    --------
    >>> import numpy as np
    >>> from hoseprint import Robot, Twin
    >>> ik = TwinIK(Twin(Robot.prototype(), gravity_mps2=(0.0, 0.0, 9.81)))
    >>> axis = np.array([np.sin(0.5), 0.0, np.cos(0.5)])   # tilted 0.5 rad toward x_B
    >>> res = ik.solve(axis)
    >>> bool(res.reachable), bool(res.axis_error_rad <= 1e-6)
    (True, True)
    >>> nxt = ik.solve([np.sin(0.51), 0.0, np.cos(0.51)], warm_start=res)
    >>> bool(nxt.reachable), nxt.twin_solves < res.twin_solves
    (True, True)
    """

    def __init__(
        self,
        twin: Twin,
        *,
        model: str | KinematicModel = "constant",
        pretension_m: ArrayLike = 0.0,
        max_iterations: int = 50,
        tol_rad: float = 1e-6,
        tol_m: float = 1e-5,
        position_scale_m: float | None = None,
        redundancy: str = "equal-split",
    ) -> None:
        if not isinstance(twin, Twin):
            raise ValueError(f"twin must be a hoseprint.Twin, got {twin!r}")
        robot = twin.robot
        if isinstance(model, KinematicModel):
            if model.robot != robot:
                raise ValueError(
                    f"model must describe the twin's robot {robot.name!r}, got a model of "
                    f"{model.robot.name!r}"
                )
            kin = model
        elif isinstance(model, str):
            kin = get_model(model, robot)
        else:
            raise ValueError(
                f"model must be a model name or a KinematicModel, got {model!r}"
            )
        n_t = robot.n_tendons
        try:
            pre = np.array(pretension_m, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"pretension_m must be a number or ({n_t},) array in m, got {pretension_m!r}"
            ) from None
        if pre.shape not in ((), (n_t,)):
            raise ValueError(
                f"pretension_m must be a number or ({n_t},) array in m, got shape {pre.shape}"
            )
        if not np.isfinite(pre).all() or (pre < 0.0).any():
            raise ValueError(f"pretension_m must be finite and >= 0 m, got {pre.tolist()!r}")
        if (
            isinstance(max_iterations, bool)
            or not isinstance(max_iterations, (int, np.integer))
            or max_iterations < 1
        ):
            raise ValueError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
        if redundancy not in REDUNDANCY:
            raise ValueError(
                f"redundancy must be one of {', '.join(REDUNDANCY)}, got {redundancy!r}"
            )
        self.redundancy = redundancy
        self.twin = twin
        self.model = kin
        self.pretension_m = np.broadcast_to(pre, (n_t,)).copy()
        straight = robot.straight_tendon_lengths_m
        if (self.pretension_m >= straight).any():
            i = int(np.argmax(self.pretension_m >= straight))
            raise ValueError(
                f"pretension_m of tendon {i + 1} must be shorter than its straight length "
                f"{float(straight[i])!r} m, got {float(self.pretension_m[i])!r} m"
            )
        self.max_iterations = int(max_iterations)
        self.tol_rad = _positive("tol_rad", tol_rad)
        self.tol_m = _positive("tol_m", tol_m)
        self.position_scale_m = (
            robot.total_length_m
            if position_scale_m is None
            else _positive("position_scale_m", position_scale_m)
        )
        self._k = robot.n_sections
        self._n = 2 * self._k
        # the tendon law, linear in the bending vectors: lengths = l0 + c @ D - pretension
        eye = np.eye(self._n).reshape(self._n, self._k, 2)
        l0 = kin.tendon_lengths(np.zeros((self._k, 2)))
        self._dl = kin.tendon_lengths(shape_from_bending(eye)) - l0  # (2K, n_t)
        probe = np.linspace(-0.3, 0.4, self._n)
        if not np.allclose(
            kin.tendon_lengths(shape_from_bending(probe.reshape(self._k, 2))),
            l0 + probe @ self._dl,
            rtol=0.0,
            atol=1e-12,
        ):
            raise ValueError(
                f"model {kin.name!r} has tendon lengths that are not linear in the bending "
                "vectors; TwinIK needs a linear tendon law"
            )
        self._l0 = l0 - self.pretension_m
        self._lower = twin.chord_lower_bound_m
        self._straight = robot.straight_tendon_lengths_m
        self._travel = (robot.drive.travel_min_m, robot.drive.travel_max_m)
        self._token = object()  # identifies this IK's results for warm starts
        # "equal-split": every section's bending vector is w / K
        self._equal_split = np.tile(np.eye(2) / self._k, (self._k, 1))  # (2K, 2)
        # domain margins (see _features): per element, the tendons running through it
        beta = robot.tendon_angles_rad
        self._cos_beta, self._sin_beta = np.cos(beta), np.sin(beta)
        sec = twin.element_section
        self._runs = robot.routing[:, sec].T  # (N, n_t)
        self._elem_d = robot.offsets_m[sec]  # (N,)
        self._rated = twin.rated_bend_radius_m
        self._section_starts = np.searchsorted(sec, np.arange(self._k))

    def __repr__(self) -> str:
        return (
            f"TwinIK({self.twin!r}, model={self.model.name!r}, "
            f"pretension_m={self.pretension_m.tolist()}, redundancy={self.redundancy!r})"
        )

    # -- public ---------------------------------------------------------------------------
    def lengths(self, bending_rad: ArrayLike) -> F64:
        """Commanded lengths of bending vectors, m: ``l0 + c D - pretension``.

        Parameters
        ----------
        bending_rad
            ``(..., n_sections, 2)`` bending vectors ``(u, v)``, rad.

        Returns
        -------
        lengths_m
            ``(..., n_tendons)``, m.
        """
        b = np.asarray(bending_rad, dtype=np.float64)
        if b.ndim < 2 or b.shape[-2:] != (self._k, 2) or not np.isfinite(b).all():
            raise ValueError(
                f"bending_rad must be a finite (..., {self._k}, 2) array, got shape {b.shape}"
            )
        return self._l0 + b.reshape(*b.shape[:-2], self._n) @ self._dl

    def solve(
        self,
        target_axis_b: ArrayLike,
        target_position_b: ArrayLike | None = None,
        *,
        warm_start: TwinIKResult | None = None,
        raise_on_unreachable: bool = True,
    ) -> TwinIKResult:
        """Commanded lengths whose twin equilibrium has the target nozzle axis (and position).

        Parameters
        ----------
        target_axis_b
            Nozzle axis (tip frame ``z``) in B, a unit vector ``(3,)``.
        target_position_b
            Nozzle position in B, m, ``(3,)``; None (default) for an axis-only target.
        warm_start
            A previous result (a nearby target): its command, Jacobian and twin state start
            the iteration. A result of another :class:`TwinIK` of the same twin
            discretisation is only a starting command (re-solved, new Jacobian). Default,
            and the fallback when a warm-started solve misses the target: the kinematic
            model's IK.
        raise_on_unreachable
            Raise :class:`TwinIKUnreachableError` (carrying the closest equilibrium) when the
            target is not met; with False, return that result with ``reachable`` False.

        Returns
        -------
        TwinIKResult

        Raises
        ------
        ValueError
            A target that is not a finite 3-vector, an axis that is not a unit vector, a
            ``warm_start`` that is not a result of this IK's twin.
        TwinIKUnreachableError
            The target is not met within ``tol_rad`` / ``tol_m`` or only past the drive's
            travel (with ``raise_on_unreachable``).
        """
        axis = _vector3("target_axis_b", target_axis_b)
        norm = float(np.linalg.norm(axis))
        if abs(norm - 1.0) > _UNIT_TOL:
            raise ValueError(
                f"target_axis_b must be a unit vector (|a| within {_UNIT_TOL:g} of 1), got "
                f"{axis.tolist()!r} with |a| = {norm:.9g}"
            )
        axis = axis / norm
        position = (
            None if target_position_b is None
            else _vector3("target_position_b", target_position_b)
        )
        if warm_start is not None and not isinstance(warm_start, TwinIKResult):
            raise ValueError(f"warm_start must be a TwinIKResult, got {warm_start!r}")
        result = self._attempts(axis, position, warm_start)
        if raise_on_unreachable and not result.reachable:
            raise TwinIKUnreachableError(
                f"the twin cannot reach the target: {result.reason}. The closest equilibrium "
                f"found (axis error {result.axis_error_rad:.4g} rad, position error "
                f"{result.position_error_m:.4g} m, command lengths_m "
                f"{np.round(result.lengths_m, 6).tolist()}) is the error's result",
                result,
            )
        return result

    # -- internals used by _Run -------------------------------------------------------------
    def _attempts(
        self, axis: F64, position: F64 | None, warm_start: TwinIKResult | None
    ) -> TwinIKResult:
        """Solve from the warm start, then, while the target is missed, from the other
        starts; keep the closest (the fit is local: where tendons switch between slack and
        taut it has creases, and a start can end in one)."""
        starts: list[tuple[TwinIKResult | None, F64 | None]] = []
        if warm_start is not None:
            starts.append((warm_start, None))
        starts.append((None, None))  # the kinematic model's IK
        kept, kept_cost = self._attempt(axis, position, *starts[0])
        totals = [kept.iterations, kept.twin_solves, kept.jacobian_evaluations]
        k = 1
        while not kept.reachable and k <= len(starts):
            if k == len(starts):
                if position is None or len(starts) > 2 + (warm_start is not None):
                    break
                # a pose: also start from the kinematic IK scaled by the twin's bending gain
                # for this axis, and from the axis-only solution
                aim, _ = self._attempt(axis, None, None, None)
                totals = [t + n for t, n in zip(totals, self._counts(aim), strict=True)]
                w = aim.bending_rad.sum(axis=0)
                tilt = math.atan2(math.hypot(axis[0], axis[1]), axis[2])
                gain = float(np.linalg.norm(w)) / tilt if tilt > _GAIN_TILT_MIN else 1.0
                kinematic = self._kinematic_start(axis, position)
                starts += [(None, gain * kinematic), (None, aim.bending_rad.reshape(-1))]
            res, cost = self._attempt(axis, position, *starts[k])
            totals = [t + n for t, n in zip(totals, self._counts(res), strict=True)]
            if (res.reachable, -cost) > (kept.reachable, -kept_cost):
                kept, kept_cost = res, cost
            k += 1
        return replace(
            kept, iterations=totals[0], twin_solves=totals[1], jacobian_evaluations=totals[2]
        )

    def _attempt(
        self,
        axis: F64,
        position: F64 | None,
        warm: TwinIKResult | None,
        command: F64 | None,
    ) -> tuple[TwinIKResult, float]:
        """One run from one start: its result and its weighted squared residual."""
        run = _Run(self, axis, position)
        run.start(warm, command)
        run.iterate()
        return run.finish(), run.cost

    @staticmethod
    def _counts(res: TwinIKResult) -> tuple[int, int, int]:
        return res.iterations, res.twin_solves, res.jacobian_evaluations

    def _features(self, tw: TwinResult) -> F64:
        """Nozzle axis, nozzle position / scale and per-section domain margins,
        ``(..., 6 + K)`` for an equilibrium of batch shape ``(...)``.

        The margin of section ``k`` is ``max_e kappa_e R_e - 1`` over its elements: ``kappa_e``
        the bending curvature toward any tendon running through the element (against the
        collar-arm limit ``R = d``) or, with a rated ``min_bend_radius_m``, the bending
        curvature itself against the rating. The twin refuses states with a margin ``>= 0``
        (toward *taut* tendons only: counting every tendon is conservative and continuous).
        """
        pose = tw.tip_pose
        kap = tw.curvature_per_m  # (..., N, 3)
        toward = kap[..., 1, None] * self._cos_beta - kap[..., 0, None] * self._sin_beta
        cross = np.where(self._runs, toward * self._elem_d[:, None], -np.inf).max(axis=-1) - 1.0
        if self._rated is not None:
            cross = np.maximum(cross, np.hypot(kap[..., 0], kap[..., 1]) * self._rated - 1.0)
        margins = np.maximum.reduceat(cross, self._section_starts, axis=-1)
        return np.concatenate(
            [pose[..., :3, 2], pose[..., :3, 3] / self.position_scale_m, margins], axis=-1
        )

    def _solve_twin(self, c: F64, warm: TwinResult | None) -> TwinResult | None:
        """The twin's equilibrium at command ``c`` ``(2K,)``, or None where it has none."""
        lengths = self._l0 + c @ self._dl
        if (lengths <= self._lower).any():
            return None
        try:
            res = self.twin.solve(
                lengths_m=lengths, warm_start=warm, raise_on_failure=False, closest=False
            )
        except UnreachableError:
            return None
        return res if bool(res.converged) else None

    def _fd_jacobian(self, c: F64, basis: F64, tw: TwinResult) -> tuple[F64 | None, int]:
        """Forward (else backward) differences of the features along the columns of
        ``basis`` ``(2K, m)``: ``(6 + K, m)``, and the twin solves spent (one batched call
        per try)."""
        f0 = self._features(tw)
        solves = 0
        for h in (_FD_STEP_RAD, -_FD_STEP_RAD):
            lengths = self._l0 + (c[None, :] + h * basis.T) @ self._dl
            if (lengths <= self._lower).any():
                continue
            solves += basis.shape[1]
            try:
                res = self.twin.solve(
                    lengths_m=lengths, warm_start=tw, raise_on_failure=False, closest=False
                )
            except UnreachableError:
                continue
            if not bool(res.converged.all()):
                continue
            return ((self._features(res) - f0) / h).T, solves
        return None, solves

    def _kinematic_start(self, axis: F64, position: F64 | None) -> F64:
        """The kinematic model's IK of the target, as bending vectors ``(2K,)``.

        An axis alone: :func:`axis_guess`. With a position: damped Gauss–Newton on the
        model's nozzle pose (analytic Jacobian), from that guess.
        """
        c = axis_guess(axis, self._k).reshape(-1)
        if position is None:
            return c
        scale = self.position_scale_m
        target = np.concatenate([axis, position / scale])

        def evaluate(b: F64) -> tuple[float, F64, F64, F64]:
            p, n, jp, jn = nozzle_jacobian(self.model, b.reshape(self._k, 2))
            r = np.concatenate([n, p / scale]) - target
            return float(r @ r), r, np.concatenate([jn, jp / scale]), n

        phi, r, jac, n = evaluate(c)
        lam = _LAMBDA_START
        for _ in range(_KINEMATIC_ITERATIONS):
            step = _step(jac, r, c, n, lam=lam)[0]
            if float(np.linalg.norm(step)) <= 1e-12:
                break
            trial = c + step
            phi_t, r_t, jac_t, n_t = evaluate(trial)
            if phi_t < phi:
                c, phi, r, jac, n = trial, phi_t, r_t, jac_t, n_t
                lam = max(lam / 3.0, _LAMBDA_MIN)
            else:
                lam *= 4.0
                if lam > _LAMBDA_MAX:
                    break
        return c


def _step(
    jac: F64,
    r: F64,
    c: F64,
    axis: F64,
    *,
    lam: float,
    null_factor: float = 0.0,
    margins: F64 | None = None,
    margin_jac: F64 | None = None,
    basis: F64 | None = None,
) -> tuple[F64, float, float]:
    """One damped Gauss–Newton step ``(2K,)`` of the bending vectors ``c``.

    Parameters
    ----------
    jac, r
        Jacobian ``(m, 2K)`` and residual ``(m,)``; rows 0–2 are the nozzle axis, projected
        here on the tangent plane of the current axis ``axis`` (a unit vector has no
        derivative along itself).
    lam
        Levenberg damping relative to the largest singular value squared.
    null_factor
        Fraction of the least-bending step (toward ``c = 0`` in the null space of ``jac``).
    margins, margin_jac
        Domain margins ``(K,)`` (``< 0`` inside) and their Jacobian ``(K, 2K)``: a step the
        linearised margins put past ``-_MARGIN_SAFETY`` is replaced by the damped
        least-squares step with those margins held at ``-_MARGIN_SAFETY`` (an active set).

    basis
        ``(2K, m)``: the unknowns ``z`` move the bending vectors by ``basis @ dz`` (default:
        the identity, ``z = c``); ``c`` in the least-bending step is then ``z``.

    Returns
    -------
    step, range_norm, null_norm
        The step ``dz`` (limited to :data:`_MAX_STEP_RAD` per section of ``basis @ dz``), the
        length of its
        Gauss–Newton part and of the *full* least-bending step (before ``null_factor``; 0
        when the domain margins replaced the step).
    """
    m = jac.shape[1]
    j = jac.copy()
    j[:3] -= np.outer(axis, axis @ jac[:3])
    u, s, vt = np.linalg.svd(j, full_matrices=False)
    smax = float(s[0])
    if not smax > 0.0:
        return np.zeros(m), 0.0, 0.0
    keep = s > _RANK_RTOL * smax
    sk = s[keep]
    step = -vt[keep].T @ ((sk / (sk * sk + lam * smax * smax)) * (u[:, keep].T @ r))
    range_norm = float(np.linalg.norm(step))
    null_norm = 0.0
    if null_factor > 0.0 and keep.sum() < m:
        v = vt[keep]
        null = c - v.T @ (v @ c)
        null_norm = float(np.linalg.norm(null))
        step -= null_factor * null
    if margins is not None and margin_jac is not None:
        predicted = margins + margin_jac @ step
        if (predicted > -_MARGIN_SAFETY).any():
            hess = j.T @ j + max(lam, _LAMBDA_CONSTRAINED) * smax * smax * np.eye(m)
            grad = j.T @ r
            active: list[int] = []
            for _ in range(margins.size):
                add = np.flatnonzero(predicted > -_MARGIN_SAFETY + 1e-12)
                add = [int(k) for k in add if k not in active]
                if not add:
                    break
                active.append(add[int(np.argmax(predicted[add]))])
                g = margin_jac[active]  # (A, 2K)
                b = -_MARGIN_SAFETY - margins[active]
                # min |r + j d|^2 + damping |d|^2  subject to  g d = b
                kkt = np.block([[hess, g.T], [g, np.zeros((len(active), len(active)))]])
                try:
                    sol = np.linalg.solve(kkt, np.concatenate([-grad, b]))
                except np.linalg.LinAlgError:
                    break
                step = sol[:m]
                range_norm, null_norm = float(np.linalg.norm(step)), 0.0
                predicted = margins + margin_jac @ step
    dc = step if basis is None else basis @ step
    per_section = np.hypot(dc[0::2], dc[1::2])
    big = float(per_section.max())
    if big > _MAX_STEP_RAD:
        step = step * (_MAX_STEP_RAD / big)
    return step, range_norm, null_norm


class _Run:
    """State and iteration of one :meth:`TwinIK.solve`.

    The unknowns are ``z`` with ``c = c_start + basis @ (z - z_start)``: the full bending
    vectors (``basis`` the identity) or, for an axis under ``"equal-split"``, the total
    bending vector shared equally by the sections.
    """

    def __init__(self, ik: TwinIK, axis: F64, position: F64 | None) -> None:
        self.ik = ik
        self.axis = axis
        self.position = position
        self.rows = 3 if position is None else 6
        self.target = (
            axis.copy()
            if position is None
            else np.concatenate([axis, position / ik.position_scale_m])
        )
        if position is None and ik.redundancy == "equal-split":
            self.kind = "equal-split"
            self.basis = ik._equal_split  # (2K, 2)
        else:
            self.kind = "pose" if position is not None else "least-bending"
            self.basis = np.eye(ik._n)
        # least bending resolves the 2 free unknowns of an axis over the full bending vectors
        self.redundant = self.kind == "least-bending"
        self.solves = 0
        self.jacobians = 0
        self.iterations = 0
        self.converged = False
        self.stuck = ""  # why the iteration could not start, if it could not

    def _errors(self, tw: TwinResult) -> tuple[float, float]:
        a, t = tw.tip_pose[:3, 2], self.axis
        sin = math.sqrt(
            (a[1] * t[2] - a[2] * t[1]) ** 2
            + (a[2] * t[0] - a[0] * t[2]) ** 2
            + (a[0] * t[1] - a[1] * t[0]) ** 2
        )
        angle = math.atan2(sin, float(a @ t))
        if self.position is None:
            return angle, 0.0
        return angle, float(np.linalg.norm(tw.tip_pose[:3, 3] - self.position))

    def _met(self, tw: TwinResult, fraction: float = 1.0) -> bool:
        angle, dist = self._errors(tw)
        return angle <= fraction * self.ik.tol_rad and dist <= fraction * self.ik.tol_m

    def _refresh_jacobian(self) -> bool:
        jac, n = self.ik._fd_jacobian(self.c, self.basis, self.tw)
        self.solves += n
        if jac is None:
            return False
        self.jacobians += 1
        self.jac = jac
        self.fresh = True
        return True

    def _adopt(self, c: F64, tw: TwinResult) -> None:
        self.c, self.tw = c, tw
        self.f = self.ik._features(tw)

    def _in_span(self, c: F64) -> F64:
        """``c`` projected on the span of the basis (the equal split of its total)."""
        return self.basis @ (self.basis.T @ c) * self.ik._k if self.kind == "equal-split" else c

    def start(self, warm: TwinIKResult | None, command: F64 | None = None) -> None:
        """Start from ``warm``, else from ``command`` (bending vectors ``(2K,)``), else from
        the kinematic model's IK."""
        ik = self.ik
        if warm is not None:
            if warm.bending_rad.shape != (ik._k, 2) or warm.twin.curvature_per_m.shape != (
                ik.twin.n_elements,
                3,
            ):
                raise ValueError(
                    "warm_start must come from a TwinIK of the same robot and twin "
                    f"discretisation, got bending_rad of shape {warm.bending_rad.shape}"
                )
            c = warm.bending_rad.reshape(-1).copy()
            projected = self._in_span(c)
            same = warm._owner is ik._token and float(np.abs(projected - c).max()) <= 1e-12
            if same:
                # this IK's own equilibrium: it holds as it is, and so may its Jacobian
                self._adopt(c, warm.twin)
                if warm._unknowns == self.kind:
                    self.jac = warm._jacobian.copy()
                    self.fresh = False
                    return
                if self._refresh_jacobian():
                    return
            else:
                tw = ik._solve_twin(projected, warm.twin)
                self.solves += 1
                if tw is not None:
                    self._adopt(projected, tw)
                    if self._refresh_jacobian():
                        return
        # cold: the kinematic model's IK, pulled toward the straight hose until the twin
        # has an equilibrium there (the straight command always has one)
        c = ik._kinematic_start(self.axis, self.position) if command is None else command
        c = self._in_span(c)
        for _ in range(_START_HALVINGS):
            tw = ik._solve_twin(c, None)
            self.solves += 1
            if tw is not None:
                break
            c = 0.5 * c
        else:
            c = np.zeros(ik._n)
            tw = ik.twin.solve(lengths_m=ik._l0.copy())
            self.solves += 1
        self._adopt(c, tw)
        if not self._refresh_jacobian():
            self.jac = np.zeros((6 + ik._k, self.basis.shape[1]))
            self.stuck = (
                "the twin has no equilibrium within a finite-difference step of the starting "
                f"command {np.round(c, 6).tolist()} (bending vectors, rad)"
            )

    def iterate(self) -> None:
        ik = self.ik
        if self.stuck:
            return
        lam, nu = _LAMBDA_START, 2.0
        beta = 1.0 if self.redundant else 0.0  # fraction of the least-bending step taken
        r = self.f[: self.rows] - self.target
        phi = float(r @ r)
        while self.iterations < ik.max_iterations:
            dz, range_norm, null_norm = _step(
                self.jac[: self.rows], r, self.c, self.f[:3], lam=lam, null_factor=beta,
                margins=self.f[6:], margin_jac=self.jac[6:], basis=self.basis,
            )
            met = self._met(self.tw)
            if range_norm <= ik.tol_rad and met and beta * null_norm <= _NULL_TOL_RAD:
                # the target, with the least bending stationary (or, where a tendon switches
                # between slack and taut, no smaller least-bending step left)
                self.converged = True
                return
            if range_norm <= _STATIONARY_FRACTION * ik.tol_rad and not met:
                if null_norm == 0.0 and lam <= _LAMBDA_STATIONARY:
                    # a stationary point of the fit: trust it on a fresh Jacobian only
                    if self.fresh or not self._refresh_jacobian():
                        self.converged = True
                        return
                    continue
            self.iterations += 1
            trial_c = self.c + self.basis @ dz
            tw = ik._solve_twin(trial_c, self.tw)
            self.solves += 1
            ok, ratio = False, 1.0
            if tw is not None:
                f = ik._features(tw)
                r_t = f[: self.rows] - self.target
                phi_t = float(r_t @ r_t)
                linear = r + self.jac[: self.rows] @ dz
                predicted = phi - float(linear @ linear)
                if self.redundant and self._met(tw, 0.5):
                    ok = True  # a least-bending move that keeps the target met
                elif predicted > 0.0:
                    ratio = (phi - phi_t) / predicted
                    ok = ratio >= _GAIN_ACCEPT
                else:
                    ok = phi_t < phi
            if ok:
                # Broyden's rank-one update along the accepted step
                self.jac = self.jac + np.outer(f - self.f - self.jac @ dz, dz) / (dz @ dz)
                self.fresh = False
                self._adopt(trial_c, tw)
                r, phi = r_t, phi_t
                # Nielsen's damping update
                lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3), _LAMBDA_MIN)
                nu = 2.0
                beta = min(1.0, 2.0 * beta) if self.redundant else 0.0
                continue
            if self.redundant and beta > _BETA_MIN and self._met(self.tw):
                beta *= 0.25  # at the target, only the least-bending part can have failed
                continue
            if not self.fresh and self._refresh_jacobian():
                continue
            if beta > _BETA_MIN:
                beta *= 0.25  # the least-bending part overshot (e.g. a tendon going slack)
                continue
            lam *= nu
            nu *= 2.0
            if lam > _LAMBDA_MAX:
                self.converged = True  # no step improves: a stationary point (a limit)
                return

    def finish(self) -> TwinIKResult:
        ik = self.ik
        r = self.f[: self.rows] - self.target
        self.cost = float(r @ r)
        angle, dist = self._errors(self.tw)
        lengths = ik._l0 + self.c @ ik._dl
        reasons = []
        if angle > ik.tol_rad:
            reasons.append(f"nozzle axis error {angle:.4g} rad > tol_rad = {ik.tol_rad:g}")
        if dist > ik.tol_m:
            reasons.append(f"nozzle position error {dist:.4g} m > tol_m = {ik.tol_m:g}")
        disp = lengths - ik._straight
        lo, hi = ik._travel
        for i in np.flatnonzero((disp < lo) | (disp > hi)):
            reasons.append(
                f"tendon {i + 1} displacement {disp[i]:.4g} m outside the drive travel "
                f"[{lo:g}, {hi:g}] m"
            )
        if self.stuck:
            reasons.append(self.stuck)
        margins = self.f[6:]
        if reasons:
            for s in np.flatnonzero(margins > -2.0 * _MARGIN_SAFETY):
                reasons.append(
                    f"section {s + 1} is at the twin's bending limit (curvature at "
                    f"{100 * (1 + margins[s]):.4g} % of it)"
                )
        return TwinIKResult(
            lengths_m=lengths,
            bending_rad=self.c.reshape(ik._k, 2).copy(),
            twin=self.tw,
            target_axis_b=self.axis.copy(),
            target_position_b=None if self.position is None else self.position.copy(),
            axis_error_rad=angle,
            position_error_m=dist,
            iterations=self.iterations,
            twin_solves=self.solves,
            jacobian_evaluations=self.jacobians,
            converged=self.converged,
            reachable=not reasons,
            reason="; ".join(reasons),
            _jacobian=self.jac,
            _unknowns=self.kind,
            _owner=ik._token,
        )
