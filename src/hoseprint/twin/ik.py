"""Mechanics-based inverse kinematics: tendon lengths that point the *twin's* nozzle.

:class:`TwinIK` finds commanded tendon lengths whose twin equilibrium
(:class:`hoseprint.Twin`) has the nozzle axis (and, where reachable, the nozzle position)
asked for, in the base frame B; :class:`TwinIKOptions` holds the iteration's constants.
Method, redundancy choices and measurements: ``docs/twin_ik.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hoseprint._checks import finite_array, integer, positive, unit_vector, vector
from hoseprint._types import F64
from hoseprint.errors import UnreachableError
from hoseprint.models import model as get_model
from hoseprint.models.base import KinematicModel
from hoseprint.models.jacobian import axis_guess, nozzle_jacobian, shape_from_bending
from hoseprint.twin.result import TwinResult, stack_results
from hoseprint.twin.solver import Twin

__all__ = ["REDUNDANCY", "TwinIK", "TwinIKOptions", "TwinIKResult", "TwinIKUnreachableError"]

#: How :class:`TwinIK` resolves the free unknowns of an axis-only target.
REDUNDANCY: tuple[str, ...] = ("equal-split", "least-bending")

_UNIT_TOL = 1e-6  # |axis_b| must be within this of 1


@dataclass(frozen=True)
class TwinIKOptions:
    """Constants of :class:`TwinIK`'s iteration (``docs/twin_ik.md``, "Method").

    The defaults are what the published accuracy and speed were measured with.

    Attributes
    ----------
    fd_step_rad
        Forward-difference step of the bending vectors for the Jacobian, rad.
    max_step_rad
        Largest change of one section's bending vector per iteration, rad.
    rank_rtol
        Singular values below this fraction of the largest span the Jacobian's null space.
    lambda_start
        Levenberg damping at the start, relative to the largest singular value squared.
    lambda_min, lambda_max
        Smallest damping; the damping past which no step improves (the iteration stops
        there, a stationary point).
    lambda_stationary
        A tiny step at damping up to this counts as stationarity of the fit.
    stationary_fraction
        "Tiny": a Gauss–Newton step below this fraction of ``tol_rad``.
    lambda_constrained
        Least damping of a step held on the domain margins.
    gain_accept
        Accept a step that achieves this fraction of its predicted decrease.
    beta_min
        Smallest fraction of the least-bending step tried before more damping.
    null_tol_rad
        Least-bending step, rad, below which the least bending counts as stationary.
    margin_safety
        Steps keep the domain margins (curvature / limit - 1) below ``-margin_safety``.
    kinematic_iterations
        Gauss–Newton iterations of the kinematic start (a pose target).
    gain_tilt_min_rad
        Axis tilt, rad, below which the bending gain of a pose's extra start is 1.
    start_halvings
        Halvings of a cold start the twin refuses, toward the straight hose.
    """

    fd_step_rad: float = 1e-6
    max_step_rad: float = 0.3
    rank_rtol: float = 1e-8
    lambda_start: float = 1e-6
    lambda_min: float = 1e-12
    lambda_max: float = 1e6
    lambda_stationary: float = 1e-2
    stationary_fraction: float = 1e-3
    lambda_constrained: float = 1e-6
    gain_accept: float = 1e-4
    beta_min: float = 1e-4
    null_tol_rad: float = 1e-4
    margin_safety: float = 1e-3
    kinematic_iterations: int = 50
    gain_tilt_min_rad: float = 0.05
    start_halvings: int = 30

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "int":
                integer(f"TwinIKOptions.{f.name}", value, 0)
            else:
                positive(f"TwinIKOptions.{f.name}", value)
        if self.lambda_min > self.lambda_max:
            raise ValueError(
                f"TwinIKOptions.lambda_min must be <= lambda_max ({self.lambda_max!r}), "
                f"got {self.lambda_min!r}"
            )


@dataclass(frozen=True, eq=False)
class TwinIKResult:
    """Result of :meth:`TwinIK.solve`: a command, the twin's equilibrium at it, the errors.

    Every array carries the batch axes of the targets first (none for a single target; then
    the per-target scalars below are 0-d arrays, usable as ``bool``/``float``/``int``). All
    vectors are in the base frame B (``docs/conventions.md``).

    Attributes
    ----------
    tendon_lengths_m
        Commanded tendon lengths, m, ``(..., n_tendons)``, paper order: what the drives pay
        out.
    bending_rad
        The command's bending vectors ``(u, v)`` per section, rad, ``(..., n_sections, 2)``:
        the shape whose lengths under the IK's kinematic model, minus the pretension, are
        ``tendon_lengths_m``. Not the twin's shape (that is ``twin.shape``).
    twin
        The twin's equilibrium at ``tendon_lengths_m`` (a converged
        :class:`hoseprint.TwinResult` with the same batch axes). For an unreachable target
        it is the closest equilibrium found.
    target_axis_b
        The nozzle axis asked for, unit, ``(..., 3)``.
    target_position_b
        The nozzle position asked for, m, ``(..., 3)``; None when only the axis was asked for.
    axis_error_rad
        ``(...)``: angle between the twin's nozzle axis and the target axis, rad.
    position_error_m
        ``(...)``: distance between the twin's nozzle and the target position, m (0 when no
        position was asked for).
    iterations
        ``(...)``: Gauss–Newton iterations on the twin (the kinematic start not counted).
    twin_solves
        ``(...)``: twin equilibria computed, the finite-difference ones included.
    jacobian_evaluations
        ``(...)``: finite-difference Jacobians taken (each is one batched twin call of
        ``2K`` solves).
    converged
        ``(...)``: the iteration stopped at a solution: the target met within tolerance with
        the least bending stationary, or (an over-determined or unreachable target) a
        stationary point of the least-squares fit.
    reachable
        ``(...)``: the target is met: ``axis_error_rad <= tol_rad``,
        ``position_error_m <= tol_m``, and the tendon displacements are within the drive's
        travel.
    reason
        Why the target is not reachable, in words ("" when it is); for a batch, the first
        unreachable target's reason with its batch index.
    """

    tendon_lengths_m: F64
    bending_rad: F64
    twin: TwinResult
    target_axis_b: F64
    target_position_b: F64 | None
    axis_error_rad: NDArray[np.float64]
    position_error_m: NDArray[np.float64]
    iterations: NDArray[np.int64]
    twin_solves: NDArray[np.int64]
    jacobian_evaluations: NDArray[np.int64]
    converged: NDArray[np.bool_]
    reachable: NDArray[np.bool_]
    reason: str
    _jacobian: F64 = field(repr=False)
    _unknowns: str = field(repr=False)
    _owner: object = field(repr=False)
    _last: TwinIKResult | None = field(default=None, repr=False)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Batch axes of the targets (``()`` for a single one)."""
        return self.bending_rad.shape[:-2]

    @property
    def command_shape(self) -> F64:
        """The command as a shape ``(theta, phi)`` per section, rad, ``(n_sections, 2)``."""
        return shape_from_bending(self.bending_rad)

    @property
    def axis_b(self) -> F64:
        """The twin's nozzle axis (tip frame ``z``) in B, unit, ``(..., 3)``."""
        return self.twin.axis_b

    @property
    def position_b(self) -> F64:
        """The twin's nozzle position in B, m, ``(..., 3)``."""
        return self.twin.position_b

    def _last_single(self) -> TwinIKResult:
        """The last target's result on its own (a warm start for the next target)."""
        return self if self._last is None else self._last


class TwinIKUnreachableError(UnreachableError):
    """The twin cannot reach a target within tolerance.

    Attributes
    ----------
    result
        The :class:`TwinIKResult` of the whole batch, with the closest equilibrium found
        for each unreachable target (``reachable`` False there): ``result.twin`` holds the
        equilibria, ``result.tendon_lengths_m`` their commands.
    reason
        What is not met, in words.
    index
        Batch index of the first unreachable target (``()`` for a single one).
    """

    def __init__(
        self, message: str, result: TwinIKResult, index: tuple[int, ...] = ()
    ) -> None:
        super().__init__(message)
        self.result = result
        self.reason = result.reason
        self.index = index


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
    options
        The iteration's constants (:class:`TwinIKOptions`; default: its defaults).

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
    >>> bool(nxt.reachable), bool(nxt.twin_solves < res.twin_solves)
    (True, True)
    >>> track = ik.solve([[np.sin(a), 0.0, np.cos(a)] for a in (0.52, 0.53)], warm_start=nxt)
    >>> track.tendon_lengths_m.shape, bool(track.reachable.all())
    ((2, 6), True)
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
        options: TwinIKOptions | None = None,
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
        pre = finite_array("pretension_m", pretension_m)
        if pre.shape not in ((), (n_t,)):
            raise ValueError(
                f"pretension_m must be a number or ({n_t},) array in m, got shape {pre.shape}"
            )
        if (pre < 0.0).any():
            raise ValueError(f"pretension_m must be >= 0 m, got {pre.tolist()!r}")
        if redundancy not in REDUNDANCY:
            raise ValueError(
                f"redundancy must be one of {', '.join(REDUNDANCY)}, got {redundancy!r}"
            )
        if options is not None and not isinstance(options, TwinIKOptions):
            raise ValueError(f"options must be a TwinIKOptions, got {options!r}")
        self.options = TwinIKOptions() if options is None else options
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
        self.max_iterations = integer("max_iterations", max_iterations, 1)
        self.tol_rad = positive("tol_rad", tol_rad)
        self.tol_m = positive("tol_m", tol_m)
        self.position_scale_m = (
            robot.total_length_m
            if position_scale_m is None
            else positive("position_scale_m", position_scale_m)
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
        axis_b: ArrayLike,
        position_b: ArrayLike | None = None,
        *,
        warm_start: TwinIKResult | None = None,
        raise_on_unreachable: bool = True,
    ) -> TwinIKResult:
        """Commanded lengths whose twin equilibrium has the target nozzle axis (and position).

        Parameters
        ----------
        axis_b
            Nozzle axes (tip frame ``z``) in B, unit vectors ``(..., 3)``.
        position_b
            Nozzle positions in B, m, ``(..., 3)`` (broadcast against ``axis_b``); None
            (default) for axis-only targets.
        warm_start
            A previous result (a nearby target): its command, Jacobian and twin state start
            the iteration (for a batch result, its last target's). A result of another
            :class:`TwinIK` of the same twin discretisation is only a starting command
            (re-solved, new Jacobian). Default, and the fallback when a warm-started solve
            misses the target: the kinematic model's IK.
        raise_on_unreachable
            Raise :class:`TwinIKUnreachableError` (carrying the whole result, with the
            closest equilibrium for each missed target) when a target is not met; with
            False, return that result with ``reachable`` False there.

        Returns
        -------
        TwinIKResult
            With the batch axes of the targets first. A batch is solved in order, each
            target warm-started from the previous one's result: pass trajectories in order.

        Raises
        ------
        ValueError
            A target that is not a finite 3-vector, an axis that is not a unit vector, a
            ``warm_start`` that is not a result of this IK's twin.
        TwinIKUnreachableError
            A target is not met within ``tol_rad`` / ``tol_m`` or only past the drive's
            travel (with ``raise_on_unreachable``); the message names the first one.
        """
        axes, positions, batch = self._targets(axis_b, position_b)
        if warm_start is not None and not isinstance(warm_start, TwinIKResult):
            raise ValueError(f"warm_start must be a TwinIKResult, got {warm_start!r}")
        warm = None if warm_start is None else warm_start._last_single()
        results = []
        for i in range(axes.shape[0]):
            res = self._attempts(axes[i], None if positions is None else positions[i], warm)
            results.append(res)
            warm = res
        result = results[0] if not batch else _stack(results, batch)
        if raise_on_unreachable and not np.all(result.reachable):
            flat = int(np.flatnonzero(~np.asarray(result.reachable).reshape(-1))[0])
            index = tuple(int(j) for j in np.unravel_index(flat, batch)) if batch else ()
            one = results[flat]
            raise TwinIKUnreachableError(
                f"the twin cannot reach the target{f' at batch index {index}' if batch else ''}"
                f": {one.reason}. The closest equilibrium found (axis error "
                f"{float(one.axis_error_rad):.4g} rad, position error "
                f"{float(one.position_error_m):.4g} m, command tendon_lengths_m "
                f"{np.round(one.tendon_lengths_m, 6).tolist()}) is in the error's result",
                result,
                index,
            )
        return result

    def _targets(
        self, axis_b: ArrayLike, position_b: ArrayLike | None
    ) -> tuple[F64, F64 | None, tuple[int, ...]]:
        """Flat ``(N, 3)`` unit axes and positions (or None), and the batch shape."""
        frame = "the base frame B"
        axes = finite_array("axis_b", axis_b)  # numbers, finite (the first bad one named)
        if axes.ndim <= 1:
            axes = unit_vector("axis_b", axes, frame=frame, tol=_UNIT_TOL)
        else:
            axes = finite_array("axis_b", axes, shape=(3,))
            # per target, exactly as a single target is normalised (a batch equals the
            # chain of single solves bit for bit)
            norm = np.array([np.linalg.norm(a) for a in axes.reshape(-1, 3)]).reshape(
                axes.shape[:-1]
            )
            off = np.abs(norm - 1.0) > _UNIT_TOL
            if off.any():
                bad = tuple(int(i) for i in np.argwhere(off)[0])
                raise ValueError(
                    f"axis_b{list(bad)} must be a unit 3-vector in {frame} "
                    f"(|v| = 1 +- {_UNIT_TOL:g}), got {axes[bad].tolist()!r} "
                    f"(|v| = {float(norm[bad]):.6g})"
                )
            axes = axes / norm[..., None]
        if position_b is None:
            batch = axes.shape[:-1]
            return axes.reshape(-1, 3), None, batch
        positions = finite_array("position_b", position_b)
        if positions.ndim <= 1:
            positions = vector("position_b", positions, frame=frame)
        else:
            positions = finite_array("position_b", positions, shape=(3,))
        try:
            batch = np.broadcast_shapes(axes.shape[:-1], positions.shape[:-1])
        except ValueError:
            raise ValueError(
                f"axis_b {axes.shape} and position_b {positions.shape} do not broadcast"
            ) from None
        axes = np.broadcast_to(axes, batch + (3,)).reshape(-1, 3)
        positions = np.broadcast_to(positions, batch + (3,)).reshape(-1, 3)
        return axes, positions, batch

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
        totals = list(self._counts(kept))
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
                big = tilt > self.options.gain_tilt_min_rad
                gain = float(np.linalg.norm(w)) / tilt if big else 1.0
                kinematic = self._kinematic_start(axis, position)
                starts += [(None, gain * kinematic), (None, aim.bending_rad.reshape(-1))]
            res, cost = self._attempt(axis, position, *starts[k])
            totals = [t + n for t, n in zip(totals, self._counts(res), strict=True)]
            if (bool(res.reachable), -cost) > (bool(kept.reachable), -kept_cost):
                kept, kept_cost = res, cost
            k += 1
        return replace(
            kept,
            iterations=np.asarray(totals[0], dtype=np.int64),
            twin_solves=np.asarray(totals[1], dtype=np.int64),
            jacobian_evaluations=np.asarray(totals[2], dtype=np.int64),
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
        return int(res.iterations), int(res.twin_solves), int(res.jacobian_evaluations)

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
        for h in (self.options.fd_step_rad, -self.options.fd_step_rad):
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
        lam = self.options.lambda_start
        for _ in range(self.options.kinematic_iterations):
            step = _step(jac, r, c, n, opt=self.options, lam=lam)[0]
            if float(np.linalg.norm(step)) <= 1e-12:
                break
            trial = c + step
            phi_t, r_t, jac_t, n_t = evaluate(trial)
            if phi_t < phi:
                c, phi, r, jac, n = trial, phi_t, r_t, jac_t, n_t
                lam = max(lam / 3.0, self.options.lambda_min)
            else:
                lam *= 4.0
                if lam > self.options.lambda_max:
                    break
        return c


def _step(
    jac: F64,
    r: F64,
    c: F64,
    axis: F64,
    *,
    opt: TwinIKOptions,
    lam: float,
    null_factor: float = 0.0,
    margins: F64 | None = None,
    margin_jac: F64 | None = None,
    basis: F64 | None = None,
) -> tuple[F64, float, float]:
    """One damped Gauss–Newton step ``(2K,)`` of the bending vectors ``c``.

    Parameters
    ----------
    opt
        The iteration's constants.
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
        linearised margins put past ``-opt.margin_safety`` is replaced by the damped
        least-squares step with those margins held at ``-opt.margin_safety`` (an active set).

    basis
        ``(2K, m)``: the unknowns ``z`` move the bending vectors by ``basis @ dz`` (default:
        the identity, ``z = c``); ``c`` in the least-bending step is then ``z``.

    Returns
    -------
    step, range_norm, null_norm
        The step ``dz`` (limited to :attr:`TwinIKOptions.max_step_rad` per section of
        ``basis @ dz``), the length of its Gauss–Newton part and of the *full*
        least-bending step (before ``null_factor``; 0 when the domain margins replaced the
        step).
    """
    m = jac.shape[1]
    j = jac.copy()
    j[:3] -= np.outer(axis, axis @ jac[:3])
    u, s, vt = np.linalg.svd(j, full_matrices=False)
    smax = float(s[0])
    if not smax > 0.0:
        return np.zeros(m), 0.0, 0.0
    keep = s > opt.rank_rtol * smax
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
        if (predicted > -opt.margin_safety).any():
            hess = j.T @ j + max(lam, opt.lambda_constrained) * smax * smax * np.eye(m)
            grad = j.T @ r
            active: list[int] = []
            for _ in range(margins.size):
                add = np.flatnonzero(predicted > -opt.margin_safety + 1e-12)
                add = [int(k) for k in add if k not in active]
                if not add:
                    break
                active.append(add[int(np.argmax(predicted[add]))])
                g = margin_jac[active]  # (A, 2K)
                b = -opt.margin_safety - margins[active]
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
    if big > opt.max_step_rad:
        step = step * (opt.max_step_rad / big)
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
        for _ in range(ik.options.start_halvings):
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
        opt = ik.options
        if self.stuck:
            return
        lam, nu = opt.lambda_start, 2.0
        beta = 1.0 if self.redundant else 0.0  # fraction of the least-bending step taken
        r = self.f[: self.rows] - self.target
        phi = float(r @ r)
        while self.iterations < ik.max_iterations:
            dz, range_norm, null_norm = _step(
                self.jac[: self.rows], r, self.c, self.f[:3], opt=opt, lam=lam,
                null_factor=beta, margins=self.f[6:], margin_jac=self.jac[6:], basis=self.basis,
            )
            met = self._met(self.tw)
            if range_norm <= ik.tol_rad and met and beta * null_norm <= opt.null_tol_rad:
                # the target, with the least bending stationary (or, where a tendon switches
                # between slack and taut, no smaller least-bending step left)
                self.converged = True
                return
            if range_norm <= opt.stationary_fraction * ik.tol_rad and not met:
                if null_norm == 0.0 and lam <= opt.lambda_stationary:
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
                    ok = ratio >= opt.gain_accept
                else:
                    ok = phi_t < phi
            if ok:
                # Broyden's rank-one update along the accepted step
                self.jac = self.jac + np.outer(f - self.f - self.jac @ dz, dz) / (dz @ dz)
                self.fresh = False
                self._adopt(trial_c, tw)
                r, phi = r_t, phi_t
                # Nielsen's damping update
                lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3), opt.lambda_min)
                nu = 2.0
                beta = min(1.0, 2.0 * beta) if self.redundant else 0.0
                continue
            if self.redundant and beta > opt.beta_min and self._met(self.tw):
                beta *= 0.25  # at the target, only the least-bending part can have failed
                continue
            if not self.fresh and self._refresh_jacobian():
                continue
            if beta > opt.beta_min:
                beta *= 0.25  # the least-bending part overshot (e.g. a tendon going slack)
                continue
            lam *= nu
            nu *= 2.0
            if lam > opt.lambda_max:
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
            for s in np.flatnonzero(margins > -2.0 * ik.options.margin_safety):
                reasons.append(
                    f"section {s + 1} is at the twin's bending limit (curvature at "
                    f"{100 * (1 + margins[s]):.4g} % of it)"
                )
        return TwinIKResult(
            tendon_lengths_m=lengths,
            bending_rad=self.c.reshape(ik._k, 2).copy(),
            twin=self.tw,
            target_axis_b=self.axis.copy(),
            target_position_b=None if self.position is None else self.position.copy(),
            axis_error_rad=np.asarray(angle),
            position_error_m=np.asarray(dist),
            iterations=np.asarray(self.iterations, dtype=np.int64),
            twin_solves=np.asarray(self.solves, dtype=np.int64),
            jacobian_evaluations=np.asarray(self.jacobians, dtype=np.int64),
            converged=np.asarray(self.converged),
            reachable=np.asarray(not reasons),
            reason="; ".join(reasons),
            _jacobian=self.jac,
            _unknowns=self.kind,
            _owner=ik._token,
        )


def _stack(results: list[TwinIKResult], batch: tuple[int, ...]) -> TwinIKResult:
    """One batched :class:`TwinIKResult` from per-target results (flat, in order)."""
    def arr(name: str) -> NDArray[np.generic]:
        values = [getattr(r, name) for r in results]
        return np.stack(values).reshape(batch + np.shape(values[0]))

    last = results[-1]
    unreachable = [i for i, r in enumerate(results) if not bool(r.reachable)]
    reason = ""
    if unreachable:
        i = unreachable[0]
        index = tuple(int(j) for j in np.unravel_index(i, batch))
        reason = f"at batch index {index}: {results[i].reason}"
    return TwinIKResult(
        tendon_lengths_m=arr("tendon_lengths_m"),
        bending_rad=arr("bending_rad"),
        twin=stack_results([r.twin for r in results], batch),
        target_axis_b=arr("target_axis_b"),
        target_position_b=None if last.target_position_b is None else arr("target_position_b"),
        axis_error_rad=arr("axis_error_rad"),
        position_error_m=arr("position_error_m"),
        iterations=arr("iterations"),
        twin_solves=arr("twin_solves"),
        jacobian_evaluations=arr("jacobian_evaluations"),
        converged=arr("converged"),
        reachable=arr("reachable"),
        reason=reason,
        _jacobian=last._jacobian,
        _unknowns=last._unknowns,
        _owner=last._owner,
        _last=last,
    )
