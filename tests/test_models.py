"""Kinematic models against independent references.

References: the circular arc in closed form (CC); direct numerical integration of the
backbone frame ODE dR/ds = R [w(s)]x, dp/ds = R e_z with scipy's solve_ivp for the Euler
curve; the paper's equations (14)-(19) written out term by term.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import quad, solve_ivp
from scipy.spatial.transform import Rotation

import hoseprint as hp
from hoseprint.models import InconsistentLengthsError

L, D = 0.7, 0.055  # the prototype's section length and tendon offset (docs/models.md)
MODELS = ("constant", "euler")


def rz(a: float) -> np.ndarray:
    return Rotation.from_rotvec([0.0, 0.0, a]).as_matrix()


def ry(a: float) -> np.ndarray:
    return Rotation.from_rotvec([0.0, a, 0.0]).as_matrix()


def arc_tip(shape: np.ndarray) -> np.ndarray:
    """CC tip pose: closed-form arcs composed by T = Rz(phi) [Ry(theta), p] Rz(-phi)."""
    pose = np.eye(4)
    for theta, phi in shape:
        if theta == 0.0:
            x, z = 0.0, L
        else:
            # 2 sin^2(t/2) is 1 - cos t without the cancellation at small t
            x, z = L * 2 * np.sin(theta / 2) ** 2 / theta, L * np.sin(theta) / theta
        t = np.eye(4)
        t[:3, :3] = rz(phi) @ ry(theta) @ rz(-phi)
        t[:3, 3] = rz(phi) @ np.array([x, 0.0, z])
        pose = pose @ t
    return pose


def integrate_backbone(shape: np.ndarray, kappa, samples: np.ndarray | None = None):
    """Integrate the frame ODE through every section; curvature kappa(s, theta) in plane phi.

    Returns the tip pose and, if ``samples`` (fractions of a section) is given, the points
    at those fractions of every section.
    """
    r, p = np.eye(3), np.zeros(3)
    points = [p.copy()]
    for theta, phi in shape:
        axis = np.array([-np.sin(phi), np.cos(phi), 0.0])  # Rz(phi) e_y

        def rhs(s, y, theta=theta, axis=axis):
            rm = y[:9].reshape(3, 3)
            w = kappa(s, theta) * axis
            wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
            return np.concatenate([(rm @ wx).ravel(), rm[:, 2]])

        t_eval = None if samples is None else samples * L
        sol = solve_ivp(rhs, (0.0, L), np.concatenate([r.ravel(), p]), rtol=1e-12,
                        atol=1e-14, method="DOP853", t_eval=t_eval)
        if samples is not None:
            points.extend(sol.y[9:].T)
        r, p = sol.y[:9, -1].reshape(3, 3), sol.y[9:, -1]
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = r, p
    return pose, np.array(points)


def cc_kappa(s: float, theta: float) -> float:
    return theta / L


def euler_kappa(s: float, theta: float) -> float:
    return 2.0 * theta * s / L**2  # d/ds of theta (s/L)^2: k = 2 a^2 s, a = sqrt(theta)/L


PAPER_SHAPES = {
    "fig6": np.array([[0.0, 0.0], [np.pi / 2, np.pi / 3]]),
    "fig7": np.array([[np.pi / 2, 0.0], [np.pi / 2, np.pi]]),
    "oblique": np.array([[0.8, 2.0], [1.9, -0.7]]),
    "tiny": np.array([[1e-9, 0.3], [3e-5, 4.0]]),
}


@pytest.mark.parametrize("name", list(PAPER_SHAPES))
def test_cc_tip_pose_is_the_closed_form_arc(name: str) -> None:
    shape = PAPER_SHAPES[name]
    got = hp.model("constant").tip_pose(shape)
    np.testing.assert_allclose(got, arc_tip(shape), atol=1e-12, rtol=0)


@pytest.mark.parametrize("name", list(PAPER_SHAPES))
@pytest.mark.parametrize("model_name,kappa", [("constant", cc_kappa), ("euler", euler_kappa)])
def test_tip_pose_and_backbone_equal_ode_quadrature(name, model_name, kappa) -> None:
    shape = PAPER_SHAPES[name]
    m = hp.model(model_name)
    n = 8
    ref_pose, ref_points = integrate_backbone(shape, kappa, samples=np.arange(1, n + 1) / n)
    np.testing.assert_allclose(m.tip_pose(shape), ref_pose, atol=1e-9, rtol=0)
    points, frames = m.backbone(shape, points_per_section=n, frames=True)
    np.testing.assert_allclose(points, ref_points, atol=1e-9, rtol=0)
    np.testing.assert_allclose(frames[-1], ref_pose[:3, :3], atol=1e-9, rtol=0)


def test_straight_hose_is_exact(prototype) -> None:
    for name in MODELS:
        m = hp.model(name, prototype)
        pose = m.tip_pose(np.zeros((2, 2)))
        expected = np.eye(4)
        expected[2, 3] = 1.4
        assert np.array_equal(pose, expected)
        np.testing.assert_array_equal(m.tendon_lengths(np.zeros((2, 2))),
                                      [0.7, 0.7, 0.7, 1.4, 1.4, 1.4])


@pytest.mark.parametrize("name", MODELS)
def test_theta_to_zero_is_continuous(name: str) -> None:
    """Positions at tiny theta agree with the first-order expansion (no 0/0 noise)."""
    m = hp.model(name)
    # x/L = c1 theta - c3 theta^3 + O(theta^5): CC (1-cos t)/t, Euler int_0^1 sin(t u^2) du
    c1, c3 = (1 / 2, 1 / 24) if name == "constant" else (1 / 3, 1 / 42)
    for theta in (1e-14, 1e-10, 1e-6, 5e-3, 1.5e-2):
        p = m.tip_pose(np.array([[theta, 0.0], [0.0, 0.0]]))[:3, 3]
        # x of the proximal tip, then the straight distal section tilted by theta
        x_expected = L * (c1 * theta - c3 * theta**3) + L * np.sin(theta)
        assert abs(p[0] - x_expected) <= 1e-15 + theta**5


def paper_lengths(shape: np.ndarray, factor: float) -> np.ndarray:
    """Eqs. (14)-(19) of the paper written out (factor 2 as published; 1 for CC)."""
    (tp, pp), (td, pd) = shape
    sp = sd = L
    d = D
    pi = np.pi
    return np.array([
        sp - factor * tp * d * np.cos(pp),  # (14)
        sp - factor * tp * d * np.cos(2 * pi / 3 - pp),  # (15)
        sp - factor * tp * d * np.cos(4 * pi / 3 - pp),  # (16)
        sp - factor * tp * d * np.cos(pi / 3 - pp) + sd - factor * td * d * np.cos(pi / 3 - pd),
        sp - factor * tp * d * np.cos(pi - pp) + sd - factor * td * d * np.cos(pi - pd),
        sp - factor * tp * d * np.cos(5 * pi / 3 - pp)
        + sd - factor * td * d * np.cos(5 * pi / 3 - pd),  # (19)
    ])


@pytest.mark.parametrize("name", list(PAPER_SHAPES))
def test_paper_equations(name: str) -> None:
    shape = PAPER_SHAPES[name]
    np.testing.assert_allclose(hp.model("euler").tendon_lengths(shape),
                               paper_lengths(shape, 2.0), atol=1e-15, rtol=0)
    np.testing.assert_allclose(hp.model("constant").tendon_lengths(shape),
                               paper_lengths(shape, 1.0), atol=1e-15, rtol=0)


def test_paper_fig6_values_by_hand() -> None:
    """Fig. 6: only the distal tendons change; tendon 4 lies in the bending plane."""
    lengths = hp.model("euler").tendon_lengths(PAPER_SHAPES["fig6"])
    assert lengths[3] == pytest.approx(1.4 - 2 * (np.pi / 2) * 0.055, abs=1e-15)
    assert lengths[4] == pytest.approx(1.4 - 2 * (np.pi / 2) * 0.055 * np.cos(2 * np.pi / 3))


def bending_vectors(shape: np.ndarray) -> np.ndarray:
    return shape[..., 0, None] * np.stack([np.cos(shape[..., 1]), np.sin(shape[..., 1])], -1)


angles = st.one_of(st.just(0.0), st.floats(0.0, 2.5))
phis = st.floats(-3 * np.pi, 3 * np.pi)


@pytest.mark.parametrize("name", MODELS)
@given(t1=angles, p1=phis, t2=angles, p2=phis)
def test_round_trip_shape_lengths_shape(name, t1, p1, t2, p2) -> None:
    m = hp.model(name)
    shape = np.array([[t1, p1], [t2, p2]])
    back = m.shape_from_tendon_lengths(m.tendon_lengths(shape), tol_m=1e-9)
    np.testing.assert_allclose(back.shape[..., 0], shape[..., 0], atol=1e-9)
    np.testing.assert_allclose(bending_vectors(back.shape), bending_vectors(shape), atol=1e-9)
    for k in range(2):  # phi agrees modulo 2 pi wherever it is defined
        if shape[k, 0] > 1e-6:
            gap = np.angle(np.exp(1j * (back.shape[k, 1] - shape[k, 1])))
            assert abs(gap) < 1e-9 / shape[k, 0] + 1e-12
    assert back.residual_m < 1e-12


@pytest.mark.parametrize("name", MODELS)
def test_batches_equal_samples_and_keep_rank(name: str) -> None:
    rng = np.random.default_rng(7)
    m = hp.model(name)
    shapes = np.stack([rng.uniform(0, 2.5, (3, 4, 2)), rng.uniform(-np.pi, np.pi, (3, 4, 2))],
                      axis=-1)  # (3, 4, 2 sections, 2)
    lengths = m.tendon_lengths(shapes)
    poses = m.tip_pose(shapes)
    pts = m.backbone(shapes, 5)
    assert lengths.shape == (3, 4, 6) and poses.shape == (3, 4, 4, 4) and pts.shape == (3, 4, 11, 3)
    back = m.shape_from_tendon_lengths(lengths)
    assert back.shape.shape == (3, 4, 2, 2) and back.residual_m.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            np.testing.assert_allclose(lengths[i, j], m.tendon_lengths(shapes[i, j]), atol=1e-14)
            np.testing.assert_allclose(poses[i, j], m.tip_pose(shapes[i, j]), atol=1e-15)
            np.testing.assert_allclose(pts[i, j], m.backbone(shapes[i, j], 5), atol=1e-15)
    assert m.tendon_lengths(shapes[0, 0]).shape == (6,)
    assert m.tip_pose(shapes[0, 0]).shape == (4, 4)


def test_frames_are_orthonormal_and_tangent() -> None:
    m = hp.model("euler")
    shape = PAPER_SHAPES["oblique"]
    pts, rots = m.backbone(shape, 200, frames=True)
    eye = np.broadcast_to(np.eye(3), rots.shape)
    np.testing.assert_allclose(rots @ np.swapaxes(rots, -1, -2), eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rots), 1.0, atol=1e-12)
    # the frame z axis is the tangent: compare with finite differences of the points
    tangent = np.diff(pts, axis=0) / np.linalg.norm(np.diff(pts, axis=0), axis=1)[:, None]
    mid = 0.5 * (rots[1:, :, 2] + rots[:-1, :, 2])
    mid /= np.linalg.norm(mid, axis=1)[:, None]
    np.testing.assert_allclose(tangent, mid, atol=1e-5)
    # inextensible: the polyline length approaches 2 L from below
    length = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    assert length <= 1.4 and length > 1.4 - 1e-4


def test_more_than_three_tendons_least_squares() -> None:
    """4 tendons per section, three sections: consistent lengths invert exactly."""
    sec = hp.Section(0.5, 0.04, (0.0, 90.0, 180.0, 270.0), 200.0, 150.0, 2.0, 4, 0.1)
    sec2 = hp.Section(0.4, 0.03, (45.0, 135.0, 225.0, 315.0), 200.0, 150.0, 2.0, 4, 0.1)
    base = hp.Robot.prototype()
    robot = hp.Robot("3x4", (sec, sec2, sec), 1.0, base.tendon, base.drive)
    shape = np.array([[0.4, 0.2], [1.1, -2.0], [0.7, 3.0]])
    for name in MODELS:
        m = hp.model(name, robot)
        lengths = m.tendon_lengths(shape)
        # tendon 5 (45 deg, ends at section 2) by hand: sections 1 and 2
        g = 1.0 if name == "constant" else 2.0
        expected5 = (0.5 - g * 0.4 * 0.04 * np.cos(np.pi / 4 - 0.2)
                     + 0.4 - g * 1.1 * 0.03 * np.cos(np.pi / 4 + 2.0))
        assert lengths[4] == pytest.approx(expected5, abs=1e-15)
        back = m.shape_from_tendon_lengths(lengths)
        np.testing.assert_allclose(bending_vectors(back.shape), bending_vectors(shape), atol=1e-12)


# d/dtheta of the end point (x, z) / L written as integrals over u = s / L of the tangent
# angle a(u, theta): x = int sin a du, z = int cos a du, so dx = int a_theta cos a du and
# dz = -int a_theta sin a du. CC: a = theta u; Euler: a = theta u^2.
TANGENT = {"constant": (lambda u, t: t * u, lambda u: u),
           "euler": (lambda u, t: t * u * u, lambda u: u * u)}


@pytest.mark.parametrize("name", MODELS)
def test_planar_tip_derivative_equals_quadrature(name: str) -> None:
    """Both sides of the series/closed-form switches (1e-2 for CC, 1e-2 and 0.1 for Euler)."""
    angle, d_angle = TANGENT[name]
    m = hp.model(name)
    thetas = np.array([0.0, 1e-9, 3e-3, 0.0099, 0.0101, 0.05, 0.099, 0.101, 0.7, 2.5, 3.1])
    dx, dz = m.planar_tip_derivative(thetas)
    x, z = m.planar_tip(thetas)
    for i, t in enumerate(thetas):
        ref_x = quad(lambda u, t=t: np.sin(angle(u, t)), 0.0, 1.0, epsabs=1e-15)[0]
        ref_z = quad(lambda u, t=t: np.cos(angle(u, t)), 0.0, 1.0, epsabs=1e-15)[0]
        ref_dx = quad(lambda u, t=t: d_angle(u) * np.cos(angle(u, t)), 0.0, 1.0,
                      epsabs=1e-15)[0]
        ref_dz = -quad(lambda u, t=t: d_angle(u) * np.sin(angle(u, t)), 0.0, 1.0,
                       epsabs=1e-15)[0]
        np.testing.assert_allclose([x[i], z[i], dx[i], dz[i]], [ref_x, ref_z, ref_dx, ref_dz],
                                   atol=1e-13, rtol=0)


def test_frames_helpers_match_scipy() -> None:
    from hoseprint import frames

    rng = np.random.default_rng(11)
    a, b = rng.uniform(-4, 4, (2, 5, 3))
    theta, phi = np.abs(a), b
    got = frames.section_rotation(np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi))
    want = np.array([rz(p) @ ry(t) @ rz(-p) for t, p in zip(theta.ravel(), phi.ravel(),
                                                             strict=True)]).reshape(got.shape)
    np.testing.assert_allclose(got, want, atol=1e-15)
    r1, r2 = Rotation.random(2, random_state=3).as_matrix()
    p1, p2 = rng.normal(size=(2, 3))
    t = frames.transform(np.stack([r1, r2]), np.stack([p1, p2]))
    assert t.shape == (2, 4, 4)
    np.testing.assert_array_equal(t[:, :3, :3], [r1, r2])
    np.testing.assert_array_equal(t[:, :3, 3], [p1, p2])
    np.testing.assert_array_equal(t[:, 3], [[0, 0, 0, 1]] * 2)
    # R_WB: a rotation by pi about x (scipy), its own inverse, and read-only
    np.testing.assert_allclose(frames.R_WB, Rotation.from_rotvec([np.pi, 0, 0]).as_matrix(),
                               atol=1e-15)
    assert not frames.R_WB.flags.writeable
    # axis_angle_rad against arccos where arccos is well conditioned, and exact at 0 and pi
    u = Rotation.random(50, random_state=5).apply([0.0, 0.0, 1.0])
    v = Rotation.random(50, random_state=6).apply([0.0, 0.0, 2.0])
    cos = np.sum(u * v, axis=-1) / 2.0
    ok = np.abs(cos) < 0.9
    np.testing.assert_allclose(frames.axis_angle_rad(u, v)[ok], np.arccos(cos[ok]), atol=1e-14)
    assert frames.axis_angle_rad(u[0], 3 * u[0]) == 0.0
    assert frames.axis_angle_rad(u[0], -u[0]) == np.pi
    tiny = 1e-9
    assert frames.axis_angle_rad([0, 0, 1], [np.sin(tiny), 0, np.cos(tiny)]) == pytest.approx(
        tiny, rel=1e-12)


def _calibrated_mixed() -> hp.KinematicModel:
    from hoseprint.models import CalibratedModel

    return CalibratedModel(hp.Robot.prototype(), exponents=(0.6, 2.4), gains=(1.3, 1.0))


def _scipy_chain(m: hp.KinematicModel, shape: np.ndarray) -> np.ndarray:
    """Tip pose composed with scipy rotations from the model's planar end points only:
    section k is ``[Rz(phi) Ry(theta) Rz(-phi), L_k (X cos phi, X sin phi, Z)]``."""
    theta = shape[:, 0]
    x, z = m.planar_tip(theta)  # (K,) per section (any model, mixed exponents included)
    pose = np.eye(4)
    for k, (t, phi) in enumerate(shape):
        rot = (Rotation.from_rotvec([0.0, 0.0, phi]) * Rotation.from_rotvec([0.0, t, 0.0])
               * Rotation.from_rotvec([0.0, 0.0, -phi])).as_matrix()
        step = np.eye(4)
        step[:3, :3] = rot
        length = m.robot.sections[k].length_m
        step[:3, 3] = length * np.array([x[k] * np.cos(phi), x[k] * np.sin(phi), z[k]])
        pose = pose @ step
    return pose


@pytest.mark.parametrize("name", ["constant", "euler", "calibrated", "calibrated-mixed"])
def test_one_fk_chain_for_tip_pose_backbone_and_the_jacobian(name: str) -> None:
    """The compiled FK chain (tip_pose, the planner, the twin IK) against a scipy chain and
    the backbone's own numpy chain, to 1e-12 on random shapes, the straight hose included."""
    from hoseprint.models.jacobian import bending_from_shape, nozzle_jacobian, nozzle_pose

    m = _calibrated_mixed() if name == "calibrated-mixed" else hp.model(name)
    rng = np.random.default_rng(2024)
    shapes = np.stack([rng.uniform(0.0, 2.5, (40, 2)), rng.uniform(-np.pi, np.pi, (40, 2))], -1)
    shapes[0] = 0.0
    shapes[1, 0] = [1e-9, 0.3]
    poses = m.tip_pose(shapes)
    for i, shape in enumerate(shapes):
        np.testing.assert_allclose(poses[i], _scipy_chain(m, shape), rtol=0, atol=1e-12)
    pts, rots = m.backbone(shapes, 3, frames=True)
    np.testing.assert_allclose(pts[:, -1], poses[:, :3, 3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rots[:, -1], poses[:, :3, :3], rtol=0, atol=1e-12)
    bend = bending_from_shape(shapes)
    p, n = nozzle_pose(m, bend)
    p_j, n_j, _, _ = nozzle_jacobian(m, bend)
    np.testing.assert_array_equal(p, p_j)
    np.testing.assert_array_equal(n, n_j)
    np.testing.assert_allclose(p, poses[:, :3, 3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(n, poses[:, :3, 2], rtol=0, atol=1e-12)
    p_w, n_w = nozzle_pose(m, bend, world=True)
    r_wb = np.diag([1.0, -1.0, -1.0])
    np.testing.assert_allclose(p_w, p @ r_wb.T, rtol=0, atol=0)
    np.testing.assert_allclose(n_w, n @ r_wb.T, rtol=0, atol=0)


@pytest.mark.parametrize(
    "bending, match",
    [
        (np.zeros((3, 2)), r"bending must have shape \(\.\.\., 2, 2\) .* got \(3, 2\)"),
        (np.array([[0.0, np.nan], [0.0, 0.0]]), r"bending\[0, 1\] must be finite, got nan"),
    ],
)
def test_nozzle_pose_names_bad_bending(bending, match) -> None:
    from hoseprint.models.jacobian import nozzle_jacobian, nozzle_pose

    for fn in (nozzle_pose, nozzle_jacobian):
        with pytest.raises(ValueError, match=match):
            fn(hp.model("constant"), bending)


def test_inconsistent_lengths_are_reported(prototype) -> None:
    m = hp.model("euler", prototype)
    lengths = m.tendon_lengths(PAPER_SHAPES["fig7"])
    bad = lengths + np.array([0.01, 0.01, 0.01, 0.0, 0.0, 0.0])  # all proximal tendons slack
    with pytest.raises(InconsistentLengthsError, match=r"0\.017.* m from any shape") as info:
        m.shape_from_tendon_lengths(bad)
    assert "batch index" not in str(info.value)  # one sample: no index to name
    # an equal pay-out of tendons 1-3 is orthogonal to every shape change (sum of cos and of
    # sin over 0/120/240 and over 60/180/300 vanish), so all of it is residual: 0.01 sqrt(3)
    assert float(info.value.result.residual_m) == pytest.approx(0.01 * np.sqrt(3), rel=1e-12)
    res = m.shape_from_tendon_lengths(bad, tol_m=np.inf)
    assert res.residual_m > 0.005 and not res.consistent
    batch = np.stack([lengths, lengths, bad])
    with pytest.raises(InconsistentLengthsError, match=r"at batch index \(2,\)"):
        m.shape_from_tendon_lengths(batch)


@pytest.mark.parametrize(
    "shape,match",
    [
        (np.zeros(4), r"shape \(\.\.\., 2, 2\).*got shape \(4,\)"),
        (np.zeros((3, 2)), r"got shape \(3, 2\)"),
        (np.array([[np.nan, 0.0], [0.0, 0.0]]), r"theta of section 1 must be finite, got nan"),
        (np.array([[0.0, 0.0], [0.1, np.inf]]), r"phi of section 2 must be finite, got inf"),
        (np.array([[0.0, 0.0], [-0.1, 0.0]]), r"theta of section 2 must be >= 0.*got -0\.1"),
    ],
)
def test_bad_shapes_are_rejected(shape, match) -> None:
    for name in MODELS:
        m = hp.model(name)
        for method in (m.tendon_lengths, m.tip_pose, m.backbone):
            with pytest.raises(ValueError, match=match):
                method(shape)


def test_bad_batch_names_the_sample() -> None:
    shapes = np.zeros((5, 2, 2))
    shapes[3, 1, 0] = -1.0
    with pytest.raises(ValueError, match=r"at batch index \(3,\)"):
        hp.model("constant").tendon_lengths(shapes)


@pytest.mark.parametrize(
    "lengths,match",
    [
        (np.ones(5), r"shape \(\.\.\., 6\).*got shape \(5,\)"),
        (np.array([0.7, 0.7, -0.7, 1.4, 1.4, 1.4]), r"l_3_m must be finite and > 0, got -0\.7"),
        (np.array([0.7, 0.7, 0.7, np.nan, 1.4, 1.4]), r"l_4_m must be finite and > 0, got nan"),
    ],
)
def test_bad_lengths_are_rejected(lengths, match) -> None:
    with pytest.raises(ValueError, match=match):
        hp.model("euler").shape_from_tendon_lengths(lengths)


def test_unknown_model_lists_known_names() -> None:
    known = r"unknown kinematic model 'pcc'; known models: .*constant.*euler"
    with pytest.raises(ValueError, match=known):
        hp.model("pcc")


def test_backbone_points_per_section_validated() -> None:
    with pytest.raises(ValueError, match=r"points_per_section must be an integer >= 1, got 0"):
        hp.model("euler").backbone(np.zeros((2, 2)), 0)


def test_compiled_sincos_matches_libm() -> None:
    """The IK's vectorised sincos (fdlibm kernels) against numpy's libm, quadrant edges too."""
    from hoseprint.models._kernels import fill_bending_vectors

    edges = np.pi / 4 * np.arange(-400, 401)
    x = np.concatenate([
        np.random.default_rng(3).uniform(-8e5, 8e5, 100_000),
        np.linspace(-7.0, 7.0, 100_001),
        edges, np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf),
    ])
    shape = np.stack([np.ones_like(x), x], axis=-1)[:, None, :]  # (N, 1, 2)
    y = np.empty((3, x.size))
    assert fill_bending_vectors(shape, y) == 0
    np.testing.assert_allclose(y[0], np.cos(x), atol=2.3e-16, rtol=0)
    np.testing.assert_allclose(y[1], np.sin(x), atol=2.3e-16, rtol=0)


def test_huge_phi_takes_the_checked_path() -> None:
    """phi far outside the kernel's reduction range still follows eqs. (14)-(19).

    The reference expands cos(beta - phi) = cos beta cos phi + sin beta sin phi, since
    ``beta - 1e7`` in floating point would itself lose 1e-9 rad."""
    shape = np.array([[0.3, 1.0e7], [1.2, -3.0e9]])
    beta = np.deg2rad([0, 120, 240, 60, 180, 300])
    expected = np.full(6, L) + np.array([0, 0, 0, 1, 1, 1]) * L
    for k, (theta, phi) in enumerate(shape):
        through = np.arange(6) >= 3 * k
        cos_diff = np.cos(beta) * np.cos(phi) + np.sin(beta) * np.sin(phi)
        expected -= through * 2 * theta * D * cos_diff
    np.testing.assert_allclose(hp.model("euler").tendon_lengths(shape), expected, atol=1e-15)


def test_register_adds_a_model_and_refuses_to_replace_one() -> None:
    from hoseprint.models import _REGISTRY, ConstantCurvature, register

    class Doubled(ConstantCurvature):
        name = "test-doubled-gain"

        def section_gains(self) -> np.ndarray:
            return np.full(self.robot.n_sections, 2.0)

    try:
        register(Doubled)
        shape = np.array([[0.5, 0.3], [0.2, -1.0]])
        # the doubled-gain CC law is eqs. (14)-(19) with the published factor 2
        np.testing.assert_allclose(hp.model("test-doubled-gain").tendon_lengths(shape),
                                   paper_lengths(shape, 2.0), atol=1e-15)
        assert "test-doubled-gain" in hp.known_models()

        class Impostor(ConstantCurvature):
            name = "euler"

        with pytest.raises(ValueError, match=r"'euler' is already registered \(EulerCurve\)"):
            register(Impostor)
        assert hp.model("euler").name == "euler" and type(hp.model("euler")).__name__ == (
            "EulerCurve")
    finally:
        _REGISTRY.pop("test-doubled-gain", None)


def test_backbone_points_per_section_may_differ_by_section() -> None:
    """[2, 3] points are the sigma = 1/2, 1 and 1/3, 2/3, 1 points of a 6-per-section
    backbone (validated against the frame ODE above)."""
    m = hp.model("euler")
    shape = PAPER_SHAPES["oblique"]
    fine, fine_r = m.backbone(shape, 6, frames=True)
    pts, rots = m.backbone(shape, [2, 3], frames=True)
    pick = [0, 3, 6, 6 + 2, 6 + 4, 6 + 6]
    np.testing.assert_allclose(pts, fine[pick], atol=1e-15)
    np.testing.assert_allclose(rots, fine_r[pick], atol=1e-15)
    with pytest.raises(ValueError, match=r"one such integer per section: 2 of them"):
        m.backbone(shape, [2, 3, 4])
