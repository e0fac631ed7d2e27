"""The "calibrated" model family (curvature ∝ sⁿ, gain g) against independent references.

References: the "constant" and "euler" models at (n, g) = (0, 1) and (1, 2); the planar
integrals int_0^sigma sin/cos(theta u^(n+1)) du by ``scipy.integrate.quad``; tip poses
composed in the test from quad end points with T = Rz(phi) [Ry(theta), p] Rz(-phi); the
tendon-length formula l_i = sum_k r_ik [L_k - g_k d_k theta_k cos(beta_i - phi_k)] written out.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.spatial.transform import Rotation

import hoseprint as hp
from hoseprint.models import CalibratedModel

L, D = 0.7, 0.055  # prototype section length and tendon offset (docs/models.md)
EXPONENTS = (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 2.7, 3.0, 4.0)


def rz(a: float) -> np.ndarray:
    return Rotation.from_rotvec([0.0, 0.0, a]).as_matrix()


def ry(a: float) -> np.ndarray:
    return Rotation.from_rotvec([0.0, a, 0.0]).as_matrix()


def quad_xz(theta: float, n: float, sigma: float = 1.0) -> tuple[float, float]:
    """x/L and z/L of the power-law curve at sigma, by adaptive quadrature."""
    p = n + 1.0
    opts = {"epsabs": 0.0, "epsrel": 1e-12, "limit": 200}
    x = quad(lambda u: np.sin(theta * u**p), 0.0, sigma, **opts)[0]
    z = quad(lambda u: np.cos(theta * u**p), 0.0, sigma, **opts)[0]
    return x, z


def quad_tip_pose(shape: np.ndarray, exponents) -> np.ndarray:
    """Tip pose composed section by section from quad end points (docs/conventions.md)."""
    pose = np.eye(4)
    for (theta, phi), n in zip(shape, exponents, strict=True):
        x, z = quad_xz(theta, n)
        t = np.eye(4)
        t[:3, :3] = rz(phi) @ ry(theta) @ rz(-phi)
        t[:3, 3] = rz(phi) @ np.array([L * x, 0.0, L * z])
        pose = pose @ t
    return pose


def random_shapes(rng: np.random.Generator, count: int, theta_max: float = 3.0) -> np.ndarray:
    theta = rng.uniform(0.0, theta_max, size=(count, 2))
    theta[0] = 0.0  # one straight sample
    theta[1, 0] = 1e-7  # one nearly straight section
    phi = rng.uniform(-np.pi, np.pi, size=(count, 2))
    return np.stack([theta, phi], axis=-1)


@pytest.fixture(scope="module")
def shapes() -> np.ndarray:
    return random_shapes(np.random.default_rng(3), 40)


# -- the two published models are members of the family -------------------------------------
@pytest.mark.parametrize(
    ("reference", "n", "g"), [("constant", 0.0, 1.0), ("euler", 1.0, 2.0)]
)
def test_family_contains_cc_and_euler(prototype, shapes, reference, n, g):
    ref = hp.model(reference, prototype)
    cal = CalibratedModel(prototype, exponents=n, gains=g)
    np.testing.assert_allclose(cal.tip_pose(shapes), ref.tip_pose(shapes), rtol=0, atol=1e-10)
    np.testing.assert_allclose(
        cal.tendon_lengths(shapes), ref.tendon_lengths(shapes), rtol=0, atol=1e-10
    )
    pts, rots = cal.backbone(shapes, 9, frames=True)
    ref_pts, ref_rots = ref.backbone(shapes, 9, frames=True)
    np.testing.assert_allclose(pts, ref_pts, rtol=0, atol=1e-10)
    np.testing.assert_allclose(rots, ref_rots, rtol=0, atol=1e-10)
    theta = shapes[..., 0]
    for got, want in zip(
        cal.planar_tip_derivative(theta), ref.planar_tip_derivative(theta), strict=True
    ):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)


def test_uncalibrated_robot_is_constant_curvature(prototype, shapes):
    cal = hp.model("calibrated", prototype)
    cc = hp.model("constant", prototype)
    np.testing.assert_array_equal(cal.exponents, [0.0, 0.0])
    np.testing.assert_array_equal(cal.section_gains(), [1.0, 1.0])
    np.testing.assert_array_equal(cal.effective_offsets_m(), [D, D])
    np.testing.assert_allclose(cal.tip_pose(shapes), cc.tip_pose(shapes), rtol=0, atol=1e-10)


# -- quadrature against scipy.integrate.quad --------------------------------------------------
@pytest.mark.parametrize("n", EXPONENTS)
def test_quadrature_matches_quad(prototype, n):
    model = CalibratedModel(prototype, exponents=n)
    thetas = np.linspace(0.05, 3.0, 12)
    x, z = model.planar_tip(thetas)
    ref = np.array([quad_xz(t, n) for t in thetas])
    np.testing.assert_allclose(x, ref[:, 0], rtol=1e-10, atol=0)
    np.testing.assert_allclose(z, ref[:, 1], rtol=1e-10, atol=0)
    # d/dtheta int_0^1 sin(theta v^p) dv = int v^p cos(theta v^p), and -int v^p sin for z
    p = n + 1.0
    dx, dz = model.planar_tip_derivative(thetas)
    opts = {"epsabs": 0.0, "epsrel": 1e-12, "limit": 200}
    ref_dx = [quad(lambda v, t=t: v**p * np.cos(t * v**p), 0, 1, **opts)[0] for t in thetas]
    ref_dz = [-quad(lambda v, t=t: v**p * np.sin(t * v**p), 0, 1, **opts)[0] for t in thetas]
    np.testing.assert_allclose(dx, ref_dx, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(dz, ref_dz, rtol=1e-10, atol=0)


@pytest.mark.parametrize("n", (0.5, 2.7))
def test_planar_partial_section_matches_quad(prototype, n):
    model = CalibratedModel(prototype, exponents=n)
    theta, sigma = np.meshgrid([0.3, 1.7, 3.0], [0.1, 0.45, 0.8, 1.0], indexing="ij")
    x, z, ang = model.planar(theta, sigma)
    for idx in np.ndindex(theta.shape):
        rx, rz_ = quad_xz(theta[idx], n, sigma[idx])
        assert x[idx] == pytest.approx(rx, rel=1e-10)
        assert z[idx] == pytest.approx(rz_, rel=1e-10)
        assert ang[idx] == pytest.approx(theta[idx] * sigma[idx] ** (n + 1), rel=1e-14)


def test_straight_is_exact(prototype):
    model = CalibratedModel(prototype, exponents=[0.7, 2.3], gains=[1.4, 2.2])
    x, z = model.planar_tip(np.zeros(2))
    assert x.tolist() == [0.0, 0.0] and z.tolist() == [1.0, 1.0]
    pts = model.backbone(np.zeros((2, 2)), 4)
    want = np.zeros((9, 3))
    want[:, 2] = np.arange(9) * L / 4
    np.testing.assert_allclose(pts, want, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(model.tip_pose(np.zeros((2, 2)))[:3, :3], np.eye(3))


# -- per-section exponents: tip, backbone ------------------------------------------------------
def test_mixed_exponents_tip_pose_matches_quad_composition(prototype, shapes):
    exps = (0.6, 2.4)
    model = CalibratedModel(prototype, exponents=exps, gains=(1.3, 1.9))
    got = model.tip_pose(shapes[:12])
    for i in range(12):
        np.testing.assert_allclose(got[i], quad_tip_pose(shapes[i], exps), rtol=0, atol=1e-10)


def test_robot_file_values_are_read(prototype, shapes):
    s1, s2 = prototype.sections
    robot = replace(
        prototype,
        sections=(
            replace(s1, curvature_exponent=0.6, actuator_gain=1.3, effective_offset_m=0.05),
            replace(s2, curvature_exponent=2.4),
        ),
    )
    model = hp.model("calibrated", robot)
    np.testing.assert_array_equal(model.exponents, [0.6, 2.4])
    np.testing.assert_array_equal(model.section_gains(), [1.3, 1.0])
    np.testing.assert_array_equal(model.effective_offsets_m(), [0.05, D])
    np.testing.assert_allclose(
        model.tip_pose(shapes[5]), quad_tip_pose(shapes[5], (0.6, 2.4)), rtol=0, atol=1e-10
    )


def test_mixed_exponents_backbone_matches_quad(prototype):
    exps = (0.4, 3.2)
    model = CalibratedModel(prototype, exponents=exps)
    shape = np.array([[1.1, 0.4], [2.2, -1.9]])
    pts, rots = model.backbone(shape, 4, frames=True)
    # section 1 points at sigma = 1/4 .. 1 in B; section 2 from the end frame of section 1
    r0 = rz(0.4) @ ry(1.1) @ rz(-0.4)
    end0 = quad_tip_pose(shape[:1], exps[:1])
    for j, sigma in enumerate((0.25, 0.5, 0.75, 1.0)):
        x, z = quad_xz(1.1, exps[0], sigma)
        np.testing.assert_allclose(pts[1 + j], rz(0.4) @ [L * x, 0, L * z], atol=1e-10)
        x, z = quad_xz(2.2, exps[1], sigma)
        want = end0[:3, 3] + r0 @ rz(-1.9) @ [L * x, 0, L * z]
        np.testing.assert_allclose(pts[5 + j], want, rtol=0, atol=1e-10)
        a = 2.2 * sigma ** (exps[1] + 1)
        np.testing.assert_allclose(
            rots[5 + j], r0 @ rz(-1.9) @ ry(a) @ rz(1.9), rtol=0, atol=1e-12
        )
    np.testing.assert_allclose(pts[-1], model.tip_pose(shape)[:3, 3], rtol=0, atol=1e-12)


# -- tendon lengths ----------------------------------------------------------------------------
def test_tendon_lengths_formula(prototype, shapes):
    g, d = (1.6, 2.3), (0.05, 0.062)
    model = CalibratedModel(prototype, exponents=(0.5, 1.5), gains=g, offsets_m=d)
    beta = np.deg2rad([0, 120, 240, 60, 180, 300])
    ends = (0, 0, 0, 1, 1, 1)
    got = model.tendon_lengths(shapes)
    for s, row in zip(shapes, got, strict=True):
        want = [
            sum(L - g[k] * d[k] * s[k, 0] * np.cos(beta[i] - s[k, 1]) for k in range(ends[i] + 1))
            for i in range(6)
        ]
        np.testing.assert_allclose(row, want, rtol=0, atol=1e-13)


def test_only_gain_times_offset_matters(prototype, shapes):
    a = CalibratedModel(prototype, exponents=1.2, gains=(2.0, 1.0), offsets_m=(0.03, 0.06))
    b = CalibratedModel(prototype, exponents=1.2, gains=(1.0, 3.0), offsets_m=(0.06, 0.02))
    np.testing.assert_allclose(a.tendon_lengths(shapes), b.tendon_lengths(shapes), atol=1e-14)


@settings(derandomize=True, max_examples=100)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2),
    st.lists(st.floats(-3.1, 3.1), min_size=2, max_size=2),
    st.lists(st.floats(0.0, 6.0), min_size=2, max_size=2),
    st.lists(st.floats(0.2, 5.0), min_size=2, max_size=2),
)
def test_round_trip_shape_lengths_shape(fraction, phi, exps, gains):
    robot = hp.Robot.prototype()
    model = CalibratedModel(robot, exponents=exps, gains=gains)
    # theta up to 3 rad, but short of slack: 2 g d theta < L keeps every length > 0
    theta = np.asarray(fraction) * np.minimum(3.0, 0.45 * L / (np.asarray(gains) * D))
    shape = np.stack([theta, phi], axis=-1)
    back = model.shape_from_tendon_lengths(model.tendon_lengths(shape), tol_m=1e-9)
    # compare bending vectors: phi is undefined at theta = 0
    def vec(s):
        return np.stack([s[..., 0] * np.cos(s[..., 1]), s[..., 0] * np.sin(s[..., 1])], -1)

    np.testing.assert_allclose(vec(back.shape), vec(shape), rtol=0, atol=1e-10)
    assert float(back.residual_m) < 1e-12


# -- batches -----------------------------------------------------------------------------------
def test_batch_equals_per_sample_and_rank_kept(prototype, shapes):
    model = CalibratedModel(prototype, exponents=(0.3, 2.6), gains=(1.2, 1.7))
    batch = shapes[:12].reshape(3, 4, 2, 2)
    poses = model.tip_pose(batch)
    lengths = model.tendon_lengths(batch)
    pts = model.backbone(batch, 5)
    assert poses.shape == (3, 4, 4, 4) and lengths.shape == (3, 4, 6)
    assert pts.shape == (3, 4, 11, 3)
    for idx in np.ndindex(3, 4):
        np.testing.assert_allclose(model.tendon_lengths(batch[idx]), lengths[idx], atol=1e-14)
        np.testing.assert_allclose(model.tip_pose(batch[idx]), poses[idx], rtol=0, atol=1e-15)
        np.testing.assert_allclose(model.backbone(batch[idx], 5), pts[idx], rtol=0, atol=1e-15)
    theta = batch[..., 0]
    x, z = model.planar_tip(theta)
    assert x.shape == (3, 4, 2)
    for idx in np.ndindex(3, 4):
        xi, zi = model.planar_tip(theta[idx])
        np.testing.assert_allclose(x[idx], xi, rtol=0, atol=1e-16)
        np.testing.assert_allclose(z[idx], zi, rtol=0, atol=1e-16)


def test_frames_are_rotations(prototype, shapes):
    model = CalibratedModel(prototype, exponents=(1.7, 0.2), gains=(0.8, 3.0))
    _, rots = model.backbone(shapes, 6, frames=True)
    eye = np.broadcast_to(np.eye(3), rots.shape)
    np.testing.assert_allclose(np.swapaxes(rots, -1, -2) @ rots, eye, atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(rots), 1.0, atol=1e-13)


# -- bad input ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"exponents": -0.1}, r"exponents must be >= 0, got -0\.1"),
        ({"exponents": (0.0, np.nan)}, r"exponents\[1\] must be finite, got nan"),
        ({"exponents": (0.0, 1.0, 2.0)},
         r"exponents must be one value or 2 \(one per section\), got 3"),
        ({"gains": (1.0, 0.0)}, r"gains\[1\] must be > 0, got 0\.0"),
        ({"gains": np.inf}, r"gains must be finite, got inf"),
        ({"gains": "2"}, r"gains must be a number, got '2' \(str\)"),
        ({"offsets_m": (0.05, -0.01)}, r"offsets_m\[1\] must be > 0, got -0\.01"),
        ({"offsets_m": (0.7, 0.05)},
         r"offsets_m\[0\] must be smaller than section 1's length_m \(0\.7\), got 0\.7"),
    ],
)
def test_bad_parameters_rejected(prototype, kwargs, message):
    with pytest.raises(ValueError, match=message):
        CalibratedModel(prototype, **kwargs)


def test_mixed_exponents_need_the_section_axis(prototype):
    model = CalibratedModel(prototype, exponents=(0.5, 1.5))
    with pytest.raises(ValueError, match=r"planar_tip: .*last axis must be the 2 sections"):
        model.planar_tip(np.array([0.1, 0.2, 0.3]))
    with pytest.raises(ValueError, match=r"section must be in 0..1, got 2"):
        model.section_planar(2, np.array(0.1), np.array(0.5))
    x, z, _ = model.section_planar(1, np.array([0.9]), np.array([1.0]))
    rx, rz_ = quad_xz(0.9, 1.5)
    assert (x[0], z[0]) == (pytest.approx(rx, rel=1e-12), pytest.approx(rz_, rel=1e-12))


def test_bad_shape_rejected(prototype):
    model = hp.model("calibrated", prototype)
    with pytest.raises(ValueError, match=r"theta of section 2 must be >= 0"):
        model.tip_pose(np.array([[0.1, 0.0], [-0.2, 0.0]]))
