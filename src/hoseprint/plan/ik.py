"""Task-space inverse kinematics: nozzle pose in the world → hose shape and platform axes.

A print asks for the nozzle position ``p_W`` and the nozzle axis ``n_W`` (the tip frame's
``z``, usually straight down, ``(0, 0, -1)``) in the world frame W of
:mod:`hoseprint.plan.mount`. :class:`TaskIK` finds the hose shape ``(..., K, 2)`` and the
platform position that put the nozzle there, for any kinematic model and any mount:

=================  ==========================  ====================================
mount              unknowns                    with a direction (5 constraints)
=================  ==========================  ====================================
``fixed``          2K = 4 (hose only)          over-determined: least squares,
                                               :class:`WorkspaceError` unless exact
``vertical-axis``  4 + 1 (platform z)          exactly determined (the paper's case)
``gantry``         4 + 3 (platform x, y, z)    2 redundant: secondary objective
``cable``          4 + 3 (platform x, y, z)    2 redundant: secondary objective
=================  ==========================  ====================================

Without a direction only the position (3 constraints) is asked for and every mount is
redundant. The redundancy is resolved by a stated secondary objective, minimised on the set
of poses that meet the target (see ``docs/planning.md``):

``"least-bending"`` (default)
    ``sum_k theta_k^2``. For a straight-down nozzle under a gantry or a cable robot this is
    the straight hose (the platform straight above the nozzle).
``"travel-margin"``
    ``sum_i ((dl_i - c_i) / h_i)^2`` with ``dl_i`` tendon ``i``'s displacement from its
    straight length, ``c_i`` and ``h_i`` the centre and half-width of the drive's travel
    range: a smooth stand-in for "stay far from the travel limits".
``"vertical"``
    ``|n_W - (0, 0, -1)|^2``, the nozzle as close to vertical as the target allows, then
    (weight 1e-9) least bending for what that leaves free. When a direction is given it is
    already a constraint, so this objective acts as ``"least-bending"``.

Numerics. The shape is solved in the bending-vector coordinates ``(u, v) = theta (cos phi,
sin phi)`` per section, which are smooth through the straight hose (where ``(theta, phi)``
is singular). The analytic Jacobian (:func:`nozzle_jacobian`) chains, per section, the
derivative of the end point (from the model's :meth:`planar_tip` and
:meth:`planar_tip_derivative`) and the left Jacobian of the section rotation ``exp([w]x)``,
``w = (-v, u, 0)`` (which is ``Rz(phi) Ry(theta) Rz(-phi)`` of DESIGN.md §2). The direction
is matched in the tangent plane of the current nozzle axis (2 rows, the geodesic error). All
targets are solved at once, each with its own step length and damping: Levenberg–Marquardt
where the mount has no more unknowns than constraints; where it has more, a
sequential-quadratic-programming step (the KKT system of the secondary objective's quadratic
model under the linearised constraints, with Levenberg damping of the objective's part as a
trust region), switching for position-only targets near a solution to Newton on the KKT
conditions (the position constraints' curvature from forward differences of the analytic
gradient). The per-sample arithmetic is compiled (:mod:`hoseprint.plan._ik_kernels`); there
is no Python loop over samples. Details and measurements: ``docs/planning.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hoseprint.models.base import KinematicModel, check_shape
from hoseprint.plan._ik_kernels import (
    hose_chain,
    kkt_step,
    normal_step,
    task_residuals,
    task_system,
)
from hoseprint.plan.mount import Mount

__all__ = [
    "DOWN_W",
    "SECONDARY_OBJECTIVES",
    "IKResult",
    "TaskIK",
    "WorkspaceError",
    "bending_from_shape",
    "nozzle_jacobian",
    "shape_from_bending",
]

F64 = NDArray[np.float64]

#: Straight down in the world frame W (z up): the usual nozzle direction.
DOWN_W: F64 = np.array([0.0, 0.0, -1.0])
DOWN_W.setflags(write=False)

#: The secondary objectives :class:`TaskIK` knows.
SECONDARY_OBJECTIVES: tuple[str, ...] = ("least-bending", "travel-margin", "vertical")

_FLIP = np.array([1.0, -1.0, -1.0])  # R_WB = diag(1, -1, -1) as a row scaling
_ONES = np.ones(3)
_VERTICAL_TIE_BREAK = 1e-9  # weight of least bending under the "vertical" objective
_MAX_STEP_RAD = 0.5  # largest change of one section's bending vector per iteration
_KICK_RAD = 0.2  # bend of every section (toward x_B) that restarts a stalled target once
_UNIT_TOL = 1e-6  # |direction_w| must be within this of 1


# -- bending-vector coordinates -------------------------------------------------------------
def bending_from_shape(shape: ArrayLike) -> F64:
    """Bending vectors ``(u, v) = theta (cos phi, sin phi)`` of a shape.

    Parameters
    ----------
    shape
        ``(..., K, 2)`` of ``(theta, phi)`` per section, rad (any ``K``).

    Returns
    -------
    bending
        ``(..., K, 2)`` of ``(u, v)``, rad.
    """
    s = np.asarray(shape, dtype=np.float64)
    if s.ndim < 2 or s.shape[-1] != 2:
        raise ValueError(f"shape must have shape (..., n_sections, 2), got shape {s.shape}")
    return np.stack([s[..., 0] * np.cos(s[..., 1]), s[..., 0] * np.sin(s[..., 1])], axis=-1)


def shape_from_bending(bending: ArrayLike) -> F64:
    """Shape ``(theta, phi)`` from bending vectors ``(u, v)``, both ``(..., K, 2)``, rad.

    ``theta = |(u, v)| >= 0``, ``phi = atan2(v, u)`` in ``(-pi, pi]`` (0 for a straight
    section).
    """
    b = np.asarray(bending, dtype=np.float64)
    if b.ndim < 2 or b.shape[-1] != 2:
        raise ValueError(f"bending must have shape (..., n_sections, 2), got shape {b.shape}")
    return np.stack(
        [np.hypot(b[..., 0], b[..., 1]), np.arctan2(b[..., 1], b[..., 0])], axis=-1
    )


def _chain(
    model: KinematicModel, bending: F64, jac: bool, world: bool
) -> tuple[F64, F64, F64, F64]:
    """The compiled chain (:mod:`._ik_kernels`) for bending vectors ``(..., K, 2)``.

    The model supplies the planar end point and its derivative (numpy); the chain of section
    transforms and the Jacobian columns are one compiled loop. Rows in B, or with ``world``
    mapped to W by ``R_WB`` (the platform not added). Without ``jac`` the Jacobians are
    empty.
    """
    k = bending.shape[-2]
    flat = bending.reshape(-1, k, 2)
    u = np.ascontiguousarray(flat[..., 0])
    v = np.ascontiguousarray(flat[..., 1])
    theta = np.hypot(u, v)
    x, z = model.planar_tip(theta)
    if jac:
        dx, dz = model.planar_tip_derivative(theta)
    else:
        dx = dz = x
    return hose_chain(
        np.ascontiguousarray(model.lengths_m, dtype=np.float64),
        u,
        v,
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(z, dtype=np.float64),
        np.ascontiguousarray(dx, dtype=np.float64),
        np.ascontiguousarray(dz, dtype=np.float64),
        jac,
        _FLIP if world else _ONES,
    )


def _hose_pose(model: KinematicModel, bending: F64, world: bool = False) -> tuple[F64, F64]:
    """Nozzle position and axis ``(..., 3)`` for bending vectors ``(..., K, 2)``."""
    batch = bending.shape[:-2]
    p, n, _, _ = _chain(model, bending, False, world)
    return p.reshape(batch + (3,)), n.reshape(batch + (3,))


def _hose_jacobian(
    model: KinematicModel, bending: F64, world: bool = False
) -> tuple[F64, F64, F64, F64]:
    """Nozzle position, axis and their Jacobians ``(..., 3, 2K)`` wrt the bending vectors."""
    batch = bending.shape[:-2]
    k2 = 2 * bending.shape[-2]
    p, n, jp, jn = _chain(model, bending, True, world)
    return (
        p.reshape(batch + (3,)),
        n.reshape(batch + (3,)),
        jp.reshape(batch + (3, k2)),
        jn.reshape(batch + (3, k2)),
    )


def nozzle_jacobian(model: KinematicModel, bending: ArrayLike) -> tuple[F64, F64, F64, F64]:
    """Nozzle pose in the base frame B and its analytic Jacobian wrt the bending vectors.

    Parameters
    ----------
    model
        Any kinematic model (uses its section lengths, ``planar_tip`` and
        ``planar_tip_derivative``).
    bending
        ``(..., K, 2)`` bending vectors ``(u, v)`` per section, rad (:func:`bending_from_shape`).

    Returns
    -------
    position_b
        Nozzle position in B, m, ``(..., 3)``.
    direction_b
        Nozzle axis (tip frame ``z``) in B, unit, ``(..., 3)``.
    jac_position_b
        ``d position_b / d (u_1, v_1, ..., u_K, v_K)``, m/rad, ``(..., 3, 2K)``.
    jac_direction_b
        ``d direction_b / d (u_1, v_1, ...)``, 1/rad, ``(..., 3, 2K)``.

    Examples
    --------
    >>> from hoseprint import model
    >>> p, n, jp, jn = nozzle_jacobian(model("constant"), np.zeros((2, 2)))
    >>> p, jp[0]            # straight hose; tilting section 1 swings 0.35 + 0.7 m per rad
    (array([0. , 0. , 1.4]), array([1.05, 0.  , 0.35, 0.  ]))
    """
    b = np.asarray(bending, dtype=np.float64)
    k = model.robot.n_sections
    if b.ndim < 2 or b.shape[-2:] != (k, 2):
        raise ValueError(
            f"bending must have shape (..., {k}, 2) for this {k}-section robot, got {b.shape}"
        )
    if not np.isfinite(b).all():
        raise ValueError("bending must be finite, got a NaN or infinite entry")
    return _hose_jacobian(model, b)


# -- result and error ----------------------------------------------------------------------
@dataclass(frozen=True)
class IKResult:
    """Result of :meth:`TaskIK.solve`, batch axes first (``...`` is the target batch).

    Attributes
    ----------
    shape
        Hose shape ``(..., K, 2)`` of ``(theta, phi)``, rad.
    platform_m
        Platform position (origin of the hose base frame B) in W, m, ``(..., 3)``.
    axes
        The mount's own axis values ``(..., n_axes)`` (:meth:`Mount.axes`): empty for
        ``fixed``, ``z`` for ``vertical-axis``, ``x, y, z`` for ``gantry``, cable lengths for
        ``cable``; m. Column names: :attr:`Mount.axis_names`.
    tendon_lengths_m
        Tendon lengths of ``shape`` from the model, m, ``(..., n_tendons)``.
    position_w, direction_w
        The nozzle pose reached, in W, m and unit, ``(..., 3)``.
    converged
        ``(...)`` bool: the target is met within ``tol_m``/``tol_rad`` and, where the mount
        is redundant, the secondary objective is stationary within the same tolerances.
    iterations
        ``(...)`` int: solver iterations spent on each target.
    position_residual_m
        ``(...)``: distance between the reached and the target nozzle position, m.
    direction_residual_rad
        ``(...)``: angle between the reached and the target nozzle axis, rad (0 where no
        direction was asked for).
    within_limits
        ``(...)`` bool: tendon travel and platform workspace respected. Always True in a
        result :meth:`TaskIK.solve` returns; read it in :attr:`WorkspaceError.result`.
    """

    shape: F64
    platform_m: F64
    axes: F64
    tendon_lengths_m: F64
    position_w: F64
    direction_w: F64
    converged: NDArray[np.bool_]
    iterations: NDArray[np.int64]
    position_residual_m: F64
    direction_residual_rad: F64
    within_limits: NDArray[np.bool_]


class WorkspaceError(ValueError):
    """A nozzle target the hose and mount cannot reach (or only past a limit).

    Attributes
    ----------
    target_position_w, target_direction_w
        The offending target in W (``target_direction_w`` is None when none was asked for).
    index
        Its index in the batch (``()`` for a single target).
    closest_position_w, closest_direction_w
        The closest pose the solver reached for it (for a limit violation: the pose that
        violates the limit).
    reason
        What failed: the residual, or the tendon / platform axis and the limit.
    result
        The :class:`IKResult` of the whole batch, with :attr:`IKResult.converged` and
        :attr:`IKResult.within_limits` per target, to list every failing target.
    """

    def __init__(
        self,
        message: str,
        *,
        target_position_w: F64,
        target_direction_w: F64 | None,
        index: tuple[int, ...],
        closest_position_w: F64,
        closest_direction_w: F64,
        reason: str,
        result: IKResult,
    ) -> None:
        super().__init__(message)
        self.target_position_w = target_position_w
        self.target_direction_w = target_direction_w
        self.index = index
        self.closest_position_w = closest_position_w
        self.closest_direction_w = closest_direction_w
        self.reason = reason
        self.result = result


def _fmt(v: ArrayLike) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.atleast_1d(np.asarray(v))) + "]"


@dataclass
class _State:
    """Per-sample solver state at the current iterate (flat batch)."""

    p_w: F64
    n_w: F64
    jp: F64
    jn: F64


class TaskIK:
    """Task-space IK of a hose (any kinematic model) hanging from a mount.

    Parameters
    ----------
    model
        The kinematic model (``hoseprint.model(name, robot)``).
    mount
        The platform (:mod:`hoseprint.plan.mount`).
    secondary
        How redundancy is resolved: ``"least-bending"`` (default), ``"travel-margin"`` or
        ``"vertical"`` (module docstring).
    max_iterations
        Largest number of iterations per target.
    tol_m, tol_rad
        Largest accepted nozzle position error, m, and axis error, rad; also the step size
        below which the secondary objective counts as stationary.

    Examples
    --------
    >>> from hoseprint import model
    >>> from hoseprint.plan.mount import VerticalAxisMount
    >>> ik = TaskIK(model("euler"), VerticalAxisMount((0.0, 0.0, 2.5), (1.5, 3.5)))
    >>> res = ik.solve([0.1, 0.0, 1.0], DOWN_W)
    >>> bool(res.converged), round(float(res.position_residual_m), 12)
    (True, 0.0)
    """

    def __init__(
        self,
        model: KinematicModel,
        mount: Mount,
        *,
        secondary: str = "least-bending",
        max_iterations: int = 100,
        tol_m: float = 1e-9,
        tol_rad: float = 1e-9,
    ) -> None:
        if not isinstance(model, KinematicModel):
            raise TypeError(f"model must be a KinematicModel, got {type(model).__name__}")
        if not isinstance(mount, Mount):
            raise TypeError(f"mount must be a Mount, got {type(mount).__name__}")
        if secondary not in SECONDARY_OBJECTIVES:
            raise ValueError(
                f"secondary must be one of {', '.join(SECONDARY_OBJECTIVES)}, got {secondary!r}"
            )
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or (
            max_iterations < 1
        ):
            raise ValueError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
        for name, value in (("tol_m", tol_m), ("tol_rad", tol_rad)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        self.model = model
        self.mount = mount
        self.secondary = secondary
        self.max_iterations = int(max_iterations)
        self.tol_m = float(tol_m)
        self.tol_rad = float(tol_rad)
        robot = model.robot
        self._k = robot.n_sections
        self._ny = 2 * self._k
        self._nq = mount.n_dof
        #: metres per radian weighting the direction rows against the position rows
        self._scale_m = robot.total_length_m
        self._selection = mount.selection
        self._offset = mount.offset_m
        self._straight = robot.straight_tendon_lengths_m
        # tendon displacement is linear in the bending vectors (models/base.py): dl = y @ D
        eye = np.eye(self._ny).reshape(self._ny, self._k, 2)
        self._dl = model.tendon_lengths(shape_from_bending(eye)) - self._straight  # (2K, n_t)
        probe = np.linspace(0.1, 0.3, self._ny).reshape(self._k, 2)
        linear = model.tendon_lengths(shape_from_bending(probe)) - self._straight
        if secondary == "travel-margin" and not np.allclose(
            linear, probe.reshape(-1) @ self._dl, rtol=0.0, atol=1e-12
        ):
            raise ValueError(
                f"secondary='travel-margin' needs tendon lengths linear in the bending "
                f"vectors; model {model.name!r} is not"
            )
        lo, hi = robot.drive.travel_min_m, robot.drive.travel_max_m
        self._travel_centre = 0.5 * (lo + hi)
        self._travel_half = 0.5 * (hi - lo)

    # -- public ---------------------------------------------------------------------------
    @property
    def n_variables(self) -> int:
        """Unknowns: ``2 K`` bending-vector components and the mount's ``n_dof``."""
        return self._ny + self._nq

    def forward(self, shape: ArrayLike, platform_m: ArrayLike) -> tuple[F64, F64]:
        """Nozzle position and axis in W for a hose shape under a platform position.

        Parameters
        ----------
        shape
            ``(..., K, 2)``, rad.
        platform_m
            ``(..., 3)``, m in W (broadcast against the shape's batch).

        Returns
        -------
        position_w, direction_w
            ``(..., 3)``: ``platform_m + R_WB p_B`` and ``R_WB n_B``.
        """
        s = check_shape(shape, self._k)
        plat = np.asarray(platform_m, dtype=np.float64)
        if plat.ndim < 1 or plat.shape[-1] != 3 or not np.isfinite(plat).all():
            raise ValueError(f"platform_m must be a finite array (..., 3), got shape {plat.shape}")
        p_w, n_w = _hose_pose(self.model, bending_from_shape(s), world=True)
        p_w = p_w + plat
        return p_w, np.broadcast_to(n_w, p_w.shape).copy()

    def jacobian(self, shape: ArrayLike) -> F64:
        """Analytic Jacobian of ``(position_w, direction_w)`` wrt the unknowns.

        Parameters
        ----------
        shape
            ``(..., K, 2)``, rad.

        Returns
        -------
        jacobian
            ``(..., 6, 2K + n_dof)``: rows ``position_w`` (m) then ``direction_w``; columns
            ``u_1, v_1, ..., u_K, v_K`` (rad) then the mount coordinates (m).
        """
        s = check_shape(shape, self._k)
        _, _, jp, jn = _hose_jacobian(self.model, bending_from_shape(s), world=True)
        batch = s.shape[:-2]
        out = np.zeros(batch + (6, self.n_variables))
        out[..., :3, : self._ny] = jp
        out[..., 3:, : self._ny] = jn
        out[..., :3, self._ny :] = self._selection
        return out

    def solve(
        self,
        position_w: ArrayLike,
        direction_w: ArrayLike | None = None,
        *,
        initial: IKResult | ArrayLike | None = None,
    ) -> IKResult:
        """Shapes and platform positions that put the nozzle at the targets.

        Parameters
        ----------
        position_w
            Nozzle positions in W, m, ``(..., 3)``.
        direction_w
            Nozzle axes in W, unit vectors ``(..., 3)`` (broadcast against ``position_w``),
            e.g. :data:`DOWN_W`; None to leave the direction free.
        initial
            Start of the iteration: an :class:`IKResult` (its shape and platform) or a shape
            ``(..., K, 2)`` (broadcast). Default: the straight hose. The platform starts where
            the initial shape puts the nozzle on the target (projected on the mount's axes).

        Returns
        -------
        IKResult
            With the batch shape of the targets.

        Raises
        ------
        WorkspaceError
            A target not reached within ``tol_m``/``tol_rad``, a tendon displacement past
            the drive's ``travel_min_m``/``travel_max_m``, or a platform position outside
            the mount's workspace; the message names the first such target, its batch
            index and what failed, the exception carries the whole result.
        ValueError
            Malformed targets (wrong shape, NaN, a direction that is not a unit vector).
        """
        pos, dirn, batch = self._targets(position_w, direction_w)
        n = int(np.prod(batch, dtype=np.int64))
        pos = pos.reshape(n, 3)
        dirn = None if dirn is None else dirn.reshape(n, 3)
        y0, q0 = self._initial(initial, batch, pos)
        y, q, iterations, converged = self._iterate(pos, dirn, y0, q0)
        return self._finish(pos, dirn, batch, y, q, iterations, converged)

    # -- validation and set-up ------------------------------------------------------------
    def _targets(
        self, position_w: ArrayLike, direction_w: ArrayLike | None
    ) -> tuple[F64, F64 | None, tuple[int, ...]]:
        pos = np.asarray(position_w, dtype=np.float64)
        if pos.ndim < 1 or pos.shape[-1] != 3:
            raise ValueError(f"position_w must have shape (..., 3), got shape {pos.shape}")
        if not np.isfinite(pos).all():
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(pos))[0])
            raise ValueError(f"position_w must be finite, got {float(pos[bad])!r} at index {bad}")
        if direction_w is None:
            return pos, None, pos.shape[:-1]
        dirn = np.asarray(direction_w, dtype=np.float64)
        if dirn.ndim < 1 or dirn.shape[-1] != 3:
            raise ValueError(f"direction_w must have shape (..., 3), got shape {dirn.shape}")
        if not np.isfinite(dirn).all():
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(dirn))[0])
            raise ValueError(f"direction_w must be finite, got {float(dirn[bad])!r} at index {bad}")
        norm = np.linalg.norm(dirn, axis=-1)
        off = np.abs(norm - 1.0) > _UNIT_TOL
        if off.any():
            # batch index of the first offending vector (``()`` for a single one)
            bad = tuple(int(i) for i in np.argwhere(off)[0]) if dirn.ndim > 1 else ()
            raise ValueError(
                f"direction_w must be a unit vector (norm within {_UNIT_TOL:g} of 1), got "
                f"{_fmt(dirn[bad])} with norm {float(norm[bad]):.9g}"
                + (f" at index {bad}" if dirn.ndim > 1 else "")
            )
        try:
            batch = np.broadcast_shapes(pos.shape[:-1], dirn.shape[:-1])
        except ValueError:
            raise ValueError(
                f"position_w {pos.shape} and direction_w {dirn.shape} do not broadcast"
            ) from None
        pos = np.broadcast_to(pos, batch + (3,))
        dirn = np.broadcast_to(dirn / norm[..., None], batch + (3,))
        return pos, dirn, batch

    def _initial(
        self, initial: IKResult | ArrayLike | None, batch: tuple[int, ...], pos: F64
    ) -> tuple[F64, F64]:
        n = pos.shape[0]
        if initial is None:
            y0 = np.zeros((n, self._k, 2))
            plat = None
        else:
            shape = initial.shape if isinstance(initial, IKResult) else initial
            s = check_shape(shape, self._k)
            try:
                s = np.broadcast_to(s, batch + (self._k, 2))
            except ValueError:
                raise ValueError(
                    f"initial shape {s.shape} does not broadcast to the targets' batch {batch}"
                ) from None
            y0 = bending_from_shape(s).reshape(n, self._k, 2)
            plat = None
            if isinstance(initial, IKResult):
                plat = np.broadcast_to(initial.platform_m, batch + (3,)).reshape(n, 3)
        if plat is None:
            p_w, _ = _hose_pose(self.model, y0, world=True)
            plat = pos - p_w
        q0 = (plat - self._offset) @ self._selection
        return y0, q0

    # -- the solver ------------------------------------------------------------------------
    def _evaluate(self, y: F64, q: F64) -> _State:
        p_w, n_w, jp, jn = _hose_jacobian(self.model, y, world=True)
        p_w += self._offset + q @ self._selection.T
        return _State(p_w, n_w, jp, jn)

    def _system(
        self, st: _State, pos: F64, dirn: F64 | None
    ) -> tuple[F64, F64, F64, F64]:
        """Linearised constraints ``A dx = e`` and the residual norms (``_ik_kernels``)."""
        return task_system(
            st.p_w, st.n_w, st.jp, st.jn, pos, pos if dirn is None else dirn,
            np.ascontiguousarray(self._selection), self._scale_m, dirn is not None,
        )

    def _residuals(self, st: _State, pos: F64, dirn: F64 | None) -> tuple[F64, F64]:
        """Position error norm, m, and axis error, rad, ``(N,)``."""
        return task_residuals(st.p_w, st.n_w, pos, pos if dirn is None else dirn,
                              dirn is not None)

    def _objective(
        self, y: F64, st: _State, free_direction: bool, derivatives: bool = True
    ) -> tuple[F64, F64, F64]:
        """Secondary objective value ``(N,)``, gradient ``(N, n)`` and (Gauss–Newton) Hessian
        wrt the unknowns: ``(1, n, n)`` where it is the same for every sample (least bending,
        travel margin), else ``(N, n, n)``. Without ``derivatives`` only the value is
        computed (the others are empty)."""
        n = y.shape[0]
        nv = self.n_variables
        ny = self._ny
        yf = y.reshape(n, ny)
        vertical = self.secondary == "vertical" and free_direction
        if self.secondary == "travel-margin":
            r = (yf @ self._dl - self._travel_centre) / self._travel_half
            value = np.sum(r * r, axis=-1)
        elif vertical:
            d = st.n_w - DOWN_W
            value = np.sum(d * d, axis=-1) + _VERTICAL_TIE_BREAK * np.sum(yf * yf, axis=-1)
        else:
            value = np.sum(yf * yf, axis=-1)
        if not derivatives:
            return value, np.empty((0, nv)), np.empty((0, nv, nv))
        grad = np.zeros((n, nv))
        if self.secondary == "travel-margin":
            hess = np.zeros((1, nv, nv))
            grad[:, :ny] = 2.0 * (r / self._travel_half) @ self._dl.T
            hess[0, :ny, :ny] = 2.0 * (self._dl / self._travel_half**2) @ self._dl.T
        elif vertical:
            eps = _VERTICAL_TIE_BREAK
            hess = np.zeros((n, nv, nv))
            grad[:, :ny] = 2.0 * np.matmul(d[:, None, :], st.jn)[:, 0, :] + 2.0 * eps * yf
            hess[:, :ny, :ny] = 2.0 * np.matmul(np.swapaxes(st.jn, 1, 2), st.jn)
            hess[:, :ny, :ny] += 2.0 * eps * np.eye(ny)
        else:
            hess = np.zeros((1, nv, nv))
            grad[:, :ny] = 2.0 * yf
            hess[0, :ny, :ny] = 2.0 * np.eye(ny)
        return value, grad, hess

    def _lagrangian_hessian(self, y: F64, nu_p: F64) -> F64:
        """Hessian ``(M, 2K, 2K)`` of ``h + nu_p . p_W`` wrt the bending vectors.

        Forward differences (step 1e-7 rad) of the analytic gradient ``grad h + J_pW^T nu_p``:
        the curvature of the position constraints that the Gauss–Newton model leaves out.
        The platform coordinates enter linearly and add nothing.
        """
        m = y.shape[0]
        ny = self._ny
        eps = 1e-7
        base = y.reshape(m, 1, ny)
        pts = np.concatenate([base, base + eps * np.eye(ny)], axis=1)
        pts = pts.reshape(m * (ny + 1), self._k, 2)
        st = _State(*_hose_jacobian(self.model, pts, world=True))
        _, grad, _ = self._objective(pts, st, True)
        nu = np.repeat(nu_p, ny + 1, axis=0)
        g = grad[:, :ny] + np.einsum("mi,mij->mj", nu, st.jp)
        g = g.reshape(m, ny + 1, ny)
        h = (g[:, 1:, :] - g[:, :1, :]) / eps
        return 0.5 * (h + np.swapaxes(h, 1, 2))

    def _iterate(
        self, pos: F64, dirn: F64 | None, y: F64, q: F64
    ) -> tuple[F64, F64, NDArray[np.int64], NDArray[np.bool_]]:
        n = pos.shape[0]
        nv = self.n_variables
        ny = self._ny
        m = 3 if dirn is None else 5
        redundant = nv > m
        free_direction = dirn is None
        y = y.copy()
        q = q.copy()
        st = self._evaluate(y, q)
        alpha = np.ones(n)
        iterations = np.zeros(n, dtype=np.int64)
        converged = np.zeros(n, dtype=bool)
        done = np.zeros(n, dtype=bool)
        nu = np.zeros((n, m))  # multipliers of the linearised constraints
        newton = np.ones(n, dtype=bool)  # may use the exact Lagrangian curvature
        damp = np.zeros(n)  # Levenberg damping of the objective's model (trust region)
        kicked = np.zeros(n, dtype=bool)
        w = self._scale_m
        task_scale = max(self.tol_m, w * self.tol_rad)
        envelope = 1e-4 * w  # how far a step that improves the objective may leave the target
        near = 1e-2 * w  # task error below which the exact curvature is used
        for _ in range(self.max_iterations + 1):
            idx = np.flatnonzero(~done)
            if idx.size == 0:
                break
            full = idx.size == n  # no copies while every target is still iterating
            if full:
                sub = st
                psub, dsub, ysub, qsub = pos, dirn, y, q
            else:
                sub = _State(st.p_w[idx], st.n_w[idx], st.jp[idx], st.jn[idx])
                psub, dsub = pos[idx], None if dirn is None else dirn[idx]
                ysub, qsub = y[idx], q[idx]
            a_mat, e, pos_res, ang = self._system(sub, psub, dsub)
            task_ok = (pos_res <= self.tol_m) & (ang <= self.tol_rad)
            task_norm = np.sqrt(pos_res**2 + (w * ang) ** 2)
            if redundant:
                value, grad, hess = self._objective(ysub, sub, free_direction)
                exact = np.zeros(idx.size, dtype=bool)
                if free_direction:
                    # Newton on the KKT conditions: add the position constraints' curvature
                    exact = newton[idx] & (task_norm <= near) & (iterations[idx] > 0)
                    if exact.any():
                        hess = np.repeat(hess, idx.size, axis=0) if hess.shape[0] == 1 else hess
                        hess[exact, :ny, :ny] = self._lagrangian_hessian(
                            ysub[exact], nu[idx[exact], :3]
                        )
                scale = 1.0 + np.abs(hess).max(axis=(1, 2))
                reg = (1e-12 + damp[idx]) * scale
                # Newton/SQP step, multipliers, and the minimum-norm step onto the linearised
                # constraints; the rest of the step moves along them and is capped apart
                step, nu_new, feas = kkt_step(a_mat, e, grad, hess, reg, 1e-14)
                along = step - feas
            else:
                step = normal_step(a_mat, e, 1e-12)
            dy = step[:, :ny]
            dq = step[:, ny:]
            step_y = np.abs(dy).max(axis=1, initial=0.0)
            step_q = np.abs(dq).max(axis=1, initial=0.0)
            if redundant:
                # stationary: the step the objective still asks for is below tolerance
                now = task_ok & (step_y <= self.tol_rad) & (step_q <= self.tol_m)
            else:
                now = task_ok
            # no step at a residual: a least-squares point, or a symmetric singular start (a
            # straight hose under a fixed base, asked to raise the nozzle). Kick it once.
            stuck = ~task_ok & (step_y <= 1e-6 * self.tol_rad) & (step_q <= 1e-6 * self.tol_m)
            kick = stuck & ~kicked[idx]
            if kick.any():
                kicked[idx[kick]] = True
                step[kick] = 0.0
                step[kick, 0:ny:2] = _KICK_RAD
                if redundant:
                    feas[kick] = step[kick]
                    along[kick] = 0.0
                alpha[idx[kick]] = 1.0
                stuck &= ~kick
            converged[idx[now]] = True
            stop = now | stuck | (iterations[idx] >= self.max_iterations)
            done[idx[stop]] = True
            keep = ~stop
            if not keep.any():
                continue
            kick = kick[keep]
            if not keep.all():
                full = False
                idx = idx[keep]
                psub = psub[keep]
                dsub = None if dsub is None else dsub[keep]
                ysub, qsub = ysub[keep], qsub[keep]
            if redundant:
                parts = (feas[keep], along[keep])
            else:
                parts = (step[keep],)
            move = np.zeros((idx.size, nv))
            for part in parts:
                # cap the change of any section's bending vector
                sec = np.sqrt(np.sum(part[:, :ny].reshape(-1, self._k, 2) ** 2, axis=-1))
                cap = np.minimum(1.0, _MAX_STEP_RAD / np.maximum(sec.max(axis=1), 1e-300))
                move += cap[:, None] * part
            move *= alpha[idx][:, None]
            y_try = ysub + move[:, :ny].reshape(-1, self._k, 2)
            q_try = qsub + move[:, ny:]
            st_try = self._evaluate(y_try, q_try)
            pos_t, ang_t = self._residuals(st_try, psub, dsub)
            norm_t = np.sqrt(pos_t**2 + (w * ang_t) ** 2)
            norm_c = task_norm[keep]
            if redundant:
                val_t, _, _ = self._objective(y_try, st_try, free_direction, False)
                val_c = value[keep]
                accept = (
                    (norm_t < (1.0 - 1e-4) * norm_c)
                    | (
                        (val_t <= val_c + 1e-15 * (1.0 + np.abs(val_c)))
                        & (norm_t <= np.maximum(norm_c, envelope))
                    )
                    | ((norm_t <= task_scale) & (norm_c <= task_scale))
                    | kick
                )
                nu[idx] = nu_new[keep]
                # after a rejected exact-curvature step, take one Gauss–Newton step
                newton[idx] = accept | ~exact[keep]
                # a rejected step first shrinks the objective's trust region, then the step
                good = idx[accept]
                damp[good] = np.where(damp[good] > 1e-6, 0.1 * damp[good], 0.0)
                bad = idx[~accept]
                grow = damp[bad] < 1e6
                damp[bad[grow]] = np.maximum(10.0 * damp[bad[grow]], 1e-2)
                shrink = ~accept
                shrink[~accept] = ~grow
            else:
                accept = (norm_t < norm_c) | kick
                shrink = ~accept
                # a least-squares (or singular) stationary point: no measurable progress
                flat = (norm_t < norm_c) & (norm_c - norm_t <= 1e-9 * norm_c) & (
                    norm_t > task_scale
                )
                done[idx[flat & ~kick]] = True
            iterations[idx] += 1
            good = idx[accept]
            if full and accept.all():
                y, q, st = y_try, q_try, st_try
            else:
                y[good] = y_try[accept]
                q[good] = q_try[accept]
                st.p_w[good] = st_try.p_w[accept]
                st.n_w[good] = st_try.n_w[accept]
                st.jp[good] = st_try.jp[accept]
                st.jn[good] = st_try.jn[accept]
            alpha[good] = np.minimum(1.0, 2.0 * alpha[good])
            bad = idx[shrink]
            alpha[bad] *= 0.25
            done[bad[alpha[bad] < 1e-9]] = True
        return y, q, iterations, converged

    # -- results and limits ----------------------------------------------------------------
    def _finish(
        self,
        pos: F64,
        dirn: F64 | None,
        batch: tuple[int, ...],
        y: F64,
        q: F64,
        iterations: NDArray[np.int64],
        converged: NDArray[np.bool_],
    ) -> IKResult:
        n = pos.shape[0]
        shape = shape_from_bending(y)
        p_w, n_w = _hose_pose(self.model, y, world=True)
        plat = self._offset + q @ self._selection.T
        p_w = p_w + plat
        pos_res = np.linalg.norm(p_w - pos, axis=-1)
        if dirn is None:
            ang = np.zeros(n)
        else:
            cross = np.cross(n_w, dirn)
            ang = np.arctan2(np.linalg.norm(cross, axis=-1), np.sum(n_w * dirn, axis=-1))
        reached = (pos_res <= self.tol_m) & (ang <= self.tol_rad)
        lengths = self.model.tendon_lengths(shape)
        travel = lengths - self._straight
        drive = self.model.robot.drive
        travel_bad = (travel < drive.travel_min_m) | (travel > drive.travel_max_m)
        platform_bad = self.mount.outside(plat)
        within = ~(travel_bad.any(axis=-1) | platform_bad)
        axes = self.mount.axes(plat)
        result = IKResult(
            shape=shape.reshape(batch + (self._k, 2)),
            platform_m=plat.reshape(batch + (3,)),
            axes=axes.reshape(batch + axes.shape[-1:]),
            tendon_lengths_m=lengths.reshape(batch + lengths.shape[-1:]),
            position_w=p_w.reshape(batch + (3,)),
            direction_w=n_w.reshape(batch + (3,)),
            converged=(converged & reached).reshape(batch),
            iterations=iterations.reshape(batch),
            position_residual_m=pos_res.reshape(batch),
            direction_residual_rad=ang.reshape(batch),
            within_limits=within.reshape(batch),
        )
        if reached.all() and within.all():
            return result
        if not reached.all():
            i = int(np.flatnonzero(~reached)[0])
            reason = (
                f"closest reachable pose is {pos_res[i]:.6g} m and {ang[i]:.6g} rad away "
                f"(position_w {_fmt(p_w[i])} m, direction_w {_fmt(n_w[i])}) after "
                f"{iterations[i]} iterations; tolerance tol_m={self.tol_m:g} m, "
                f"tol_rad={self.tol_rad:g} rad"
            )
        elif travel_bad.any():
            i = int(np.flatnonzero(travel_bad.any(axis=-1))[0])
            t = int(np.flatnonzero(travel_bad[i])[0])
            if travel[i, t] < drive.travel_min_m:
                limit = f"below the drive's travel_min_m = {drive.travel_min_m:g} m"
            else:
                limit = f"above the drive's travel_max_m = {drive.travel_max_m:g} m"
            reason = (
                f"tendon {t + 1} would move {travel[i, t]:.6g} m from its straight length, "
                f"{limit}"
            )
        else:
            i = int(np.flatnonzero(platform_bad)[0])
            reason = f"the platform would leave the {self.mount.kind} mount's workspace: " + (
                self.mount.why_outside(plat[i])
            )
        index = tuple(int(j) for j in np.unravel_index(i, batch)) if batch else ()
        where = f" at batch index {index}" if batch else ""
        target = f"position_w {_fmt(pos[i])} m" + (
            "" if dirn is None else f", direction_w {_fmt(dirn[i])}"
        )
        raise WorkspaceError(
            f"nozzle target {target}{where} is unreachable with the {self.mount.kind!r} mount "
            f"and the {self.model.name!r} model: {reason}",
            target_position_w=pos[i].copy(),
            target_direction_w=None if dirn is None else dirn[i].copy(),
            index=index,
            closest_position_w=p_w[i].copy(),
            closest_direction_w=n_w[i].copy(),
            reason=reason,
            result=result,
        )
