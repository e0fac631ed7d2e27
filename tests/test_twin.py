"""The mechanics twin against independent references.

References, all written here: the kinematics rebuilt with scipy's rotation exponential and
Gauss-Legendre quadrature; the twin's potential energy rebuilt from those frames and the
robot's masses; the statics of every cross-section (the moment of every load beyond it);
a closed-form fixed point for one tendon's chords; scipy ``solve_bvp`` elasticas for a
cantilever under a tip load and under self-weight; hand arithmetic for weights, fill mass
and chord bounds. PyElastica is in ``test_twin_pyelastica.py``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_bvp
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

import hoseprint as hp
from hoseprint.twin import (
    TendonThroughHoseError,
    Twin,
    TwinConvergenceError,
    TwinResult,
    TwinUnreachableError,
)

G = 9.81
VERTICAL = (0.0, 0.0, G)
HORIZONTAL = (G, 0.0, 0.0)
GAUSS_X, GAUSS_W = np.polynomial.legendre.leggauss(12)


@pytest.fixture(scope="module")
def robot() -> hp.Robot:
    return hp.Robot.prototype()


def tip_load_robot(robot: hp.Robot, tip_mass_kg: float, mu: float = 0.0) -> hp.Robot:
    """The prototype with only a tip mass (and optionally the hose weight)."""
    bare = robot.with_sections(mass_per_length_kg_m=mu, collar_mass_kg=0.0)
    return replace(bare, tip_mass_kg=tip_mass_kg)


# ----------------------------------------------------------------------- references
def element_lengths(robot: hp.Robot, per_span: int) -> tuple[np.ndarray, np.ndarray]:
    """Element lengths and section of each element for ``per_span`` elements per span."""
    h, sec = [], []
    for k, s in enumerate(robot.sections):
        n = s.collars * per_span
        h += [s.length_m / n] * n
        sec += [k] * n
    return np.array(h), np.array(sec)


def chain(h: np.ndarray, k: np.ndarray, eps=None) -> tuple[np.ndarray, np.ndarray]:
    """Node frames from element curvatures (and axial strains): scipy's exponential map,
    and the position by Gauss-Legendre quadrature of the tangent ``R(s) z`` over each
    element, stretched by ``1 + eps``."""
    rots = [np.eye(3)]
    pts = [np.zeros(3)]
    eps = np.zeros(h.size) if eps is None else eps
    for he, ke, ee in zip(h, k, eps, strict=True):
        s = 0.5 * he * (GAUSS_X + 1.0)
        tangents = Rotation.from_rotvec(np.outer(s, ke)).as_matrix()[:, :, 2]
        pts.append(pts[-1] + rots[-1] @ ((1.0 + ee) * 0.5 * he * GAUSS_W @ tangents))
        rots.append(rots[-1] @ Rotation.from_rotvec(he * ke).as_matrix())
    return np.array(rots), np.array(pts)


def lumped_masses(robot: hp.Robot, per_span: int, fill: float = 0.0) -> np.ndarray:
    """Hose weight lumped half to each end of its element, collars, tip (trapezoid rule)."""
    h, sec = element_lengths(robot, per_span)
    mu = np.array([s.mass_per_length_kg_m for s in robot.sections])[sec] + fill
    m = np.zeros(h.size + 1)
    m[:-1] += 0.5 * mu * h
    m[1:] += 0.5 * mu * h
    node = 0
    for s in robot.sections:
        for c in range(1, s.collars + 1):
            m[node + c * per_span] += s.collar_mass_kg
        node += s.collars * per_span
    m[-1] += robot.tip_mass_kg
    return m


def bearings(robot: hp.Robot, rots: np.ndarray, pts: np.ndarray, per_span: int):
    """Per tendon: list of (node index, bearing point in B), starting at the drive exit."""
    out = []
    for beta, end in zip(robot.tendon_angles_rad, robot.tendon_end_section, strict=True):
        u = np.array([math.cos(beta), math.sin(beta), 0.0])
        points = [(0, robot.sections[0].tendon_offset_m * u)]
        node = 0
        for k in range(end + 1):
            sec = robot.sections[k]
            for _ in range(sec.collars):
                node += per_span
                points.append((node, pts[node] + rots[node] @ (sec.tendon_offset_m * u)))
        out.append(points)
    return out


def paths(bearing_lists) -> np.ndarray:
    return np.array(
        [sum(np.linalg.norm(b[1] - a[1]) for a, b in pairwise(bl)) for bl in bearing_lists]
    )


def tendon_loads(bearing_lists, tensions):
    """Point forces of the tendons on the collars: (node, point, force) triples."""
    loads = []
    for bl, t in zip(bearing_lists, tensions, strict=True):
        for j in range(1, len(bl)):
            back = bl[j - 1][1] - bl[j][1]
            f = t * back / np.linalg.norm(back)
            if j + 1 < len(bl):
                ahead = bl[j + 1][1] - bl[j][1]
                f = f + t * ahead / np.linalg.norm(ahead)
            loads.append((bl[j][0], bl[j][1], f))
    return loads


def reference_energy(
    robot, per_span, gravity, k, tensions_n=None, lengths_m=None, eps=None, ea_hose=0.0
) -> float:
    """The twin's potential energy rebuilt from scratch."""
    h, sec = element_lengths(robot, per_span)
    stiff = np.array(
        [[s.bending_stiffness_Nm2] * 2 + [s.torsional_stiffness_Nm2] for s in robot.sections]
    )[sec]
    rots, pts = chain(h, k, eps)
    m = lumped_masses(robot, per_span)
    energy = 0.5 * np.sum(h[:, None] * stiff * k**2) - np.sum(m * (pts @ np.asarray(gravity)))
    if eps is not None:
        energy += 0.5 * ea_hose * np.sum(h * eps**2)
    p = paths(bearings(robot, rots, pts, per_span))
    if tensions_n is not None:
        return energy + float(np.dot(tensions_n, p))
    stretch = np.maximum(p - lengths_m, 0.0)
    return energy + float(np.sum(0.5 * robot.tendon.stiffness_N / lengths_m * stretch**2))


def average_section_moment(robot, per_span, gravity, res: TwinResult, fill=0.0, axial=False):
    """For each element, the body-frame moment of every load beyond it, averaged over the
    element (the exact stationarity condition of a constant-curvature element), N·m; with
    ``axial``, also the average tangential component of their resultant force, N."""
    h, _ = element_lengths(robot, per_span)
    k = res.curvature_per_m
    eps = res.axial_strain
    rots, pts = chain(h, k, eps)
    g = np.asarray(gravity, dtype=float)
    m = lumped_masses(robot, per_span, fill)
    loads = [(n, pts[n], m[n] * g) for n in range(1, h.size + 1)]
    loads += tendon_loads(bearings(robot, rots, pts, per_span), res.tensions_n)
    nodes = np.array([n for n, _, _ in loads])
    x = np.array([p for _, p, _ in loads])
    f = np.array([ff for _, _, ff in loads])
    out = np.empty((h.size, 3))
    tangential = np.empty(h.size)
    for e in range(h.size):
        distal = nodes >= e + 1
        s = 0.5 * h[e] * (GAUSS_X + 1.0)
        acc = np.zeros(3)
        along = 0.0
        for s_i, w_i in zip(s, GAUSS_W, strict=True):
            r_loc = Rotation.from_rotvec(s_i * k[e]).as_matrix()
            ss = 0.5 * s_i * (GAUSS_X + 1.0)
            tang = Rotation.from_rotvec(np.outer(ss, k[e])).as_matrix()[:, :, 2]
            p = pts[e] + rots[e] @ ((1.0 + eps[e]) * 0.5 * s_i * GAUSS_W @ tang)
            moment = np.cross(x[distal] - p, f[distal]).sum(axis=0)
            acc += 0.5 * w_i * (rots[e] @ r_loc).T @ moment
            along += 0.5 * w_i * (rots[e] @ r_loc[:, 2]) @ f[distal].sum(axis=0)
        out[e] = acc
        tangential[e] = along
    return (out, tangential) if axial else out


def stiffness(robot, per_span):
    _, sec = element_lengths(robot, per_span)
    return np.array(
        [[s.bending_stiffness_Nm2] * 2 + [s.torsional_stiffness_Nm2] for s in robot.sections]
    )[sec]


# ----------------------------------------------------------------- formulation checks
def test_energy_matches_a_rebuilt_energy_and_its_gradient(robot: hp.Robot) -> None:
    rng = np.random.default_rng(7)
    twin = Twin(robot, gravity_mps2=(3.0, -2.0, G))
    k = rng.normal(scale=0.8, size=(twin.n_elements, 3))
    commands = (
        {"tensions_n": np.array([300.0, 0.0, 50.0, 800.0, 0.0, 10.0])},
        {"lengths_m": robot.straight_tendon_lengths_m - 0.05},
    )
    for command in commands:
        energy, grad = twin.energy_and_gradient(k, **command)
        ref = reference_energy(robot, 2, twin.gravity_mps2, k, **command)
        assert energy == pytest.approx(ref, rel=1e-11, abs=1e-9)
        step = 1e-5
        for e, j in [(0, 0), (3, 1), (9, 2), (10, 0), (19, 1)]:
            kp, km = k.copy(), k.copy()
            kp[e, j] += step
            km[e, j] -= step
            fd = (
                reference_energy(robot, 2, twin.gravity_mps2, kp, **command)
                - reference_energy(robot, 2, twin.gravity_mps2, km, **command)
            ) / (2 * step)
            assert grad[e, j] == pytest.approx(fd, rel=1e-6, abs=1e-6)


def test_energy_and_gradient_at_large_element_rotations(robot: hp.Robot) -> None:
    """One element per span (h = 0.14 m) and curvatures of order 10/m: element rotations of
    0.9-5.6 rad, past the series branch of the kernel's Rodrigues functions (|w| >= 1)."""
    rng = np.random.default_rng(11)
    twin = Twin(robot, gravity_mps2=(3.0, -2.0, G), elements_per_span=1)
    k = rng.normal(scale=12.0, size=(twin.n_elements, 3))
    assert np.linalg.norm(0.14 * k, axis=1).min() > 0.5
    assert (np.linalg.norm(0.14 * k, axis=1) > 1.0).sum() >= 5
    command = {"tensions_n": np.array([300.0, 0.0, 50.0, 800.0, 0.0, 10.0])}
    energy, grad = twin.energy_and_gradient(k, **command)
    ref = reference_energy(robot, 1, twin.gravity_mps2, k, **command)
    assert energy == pytest.approx(ref, rel=1e-11)
    step = 1e-6
    big = np.flatnonzero(np.linalg.norm(0.14 * k, axis=1) > 1.0)
    for e in big[:5]:
        for j in range(3):
            kp, km = k.copy(), k.copy()
            kp[e, j] += step
            km[e, j] -= step
            fd = (
                reference_energy(robot, 1, twin.gravity_mps2, kp, **command)
                - reference_energy(robot, 1, twin.gravity_mps2, km, **command)
            ) / (2 * step)
            assert grad[e, j] == pytest.approx(fd, rel=1e-5, abs=1e-4)


def test_energy_and_gradient_take_one_command_only(robot: hp.Robot) -> None:
    twin = Twin(robot)
    with pytest.raises(ValueError, match=r"tensions_n must be one command of shape \(6,\)"):
        twin.energy_and_gradient(np.zeros((twin.n_elements, 3)), tensions_n=np.ones((2, 6)))


def test_empty_batches_keep_their_shape(robot: hp.Robot) -> None:
    res = Twin(robot).solve(lengths_m=np.zeros((0, 6)))
    assert res.points_m.shape == (0, 21, 3) and res.shape.shape == (0, 2, 2)
    s, pts = res.backbone(3)
    assert s.shape == (61,) and pts.shape == (0, 61, 3)


def test_result_geometry_matches_the_rebuilt_chain(robot: hp.Robot) -> None:
    twin = Twin(robot, gravity_mps2=(2.0, 1.0, G))
    res = twin.solve(tensions_n=[400.0, 0.0, 0.0, 0.0, 900.0, 0.0])
    h, _ = element_lengths(robot, 2)
    rots, pts = chain(h, res.curvature_per_m)
    np.testing.assert_allclose(res.points_m, pts, atol=1e-12)
    np.testing.assert_allclose(res.rotations, rots, atol=1e-12)
    np.testing.assert_allclose(res.tip_pose[:3, 3], pts[-1], atol=1e-12)
    np.testing.assert_allclose(res.tip_pose[:3, :3], rots[-1], atol=1e-12)
    np.testing.assert_allclose(res.s_m, np.concatenate([[0.0], np.cumsum(h)]), atol=1e-15)
    np.testing.assert_allclose(
        res.tendon_path_m, paths(bearings(robot, rots, pts, 2)), rtol=1e-12
    )
    # the finer backbone: same nodes, and its polyline length tends to the hose length
    s, fine = res.backbone(16)
    np.testing.assert_allclose(fine[::16], res.points_m, atol=1e-12)
    assert s[-1] == pytest.approx(robot.total_length_m, rel=1e-14)
    chord = np.linalg.norm(np.diff(fine, axis=0), axis=1).sum()
    assert robot.total_length_m - 1e-5 < chord <= robot.total_length_m + 1e-12


# --------------------------------------------------------------------- the validation
def test_gravity_only_vertical_mount_hangs_straight(robot: hp.Robot) -> None:
    twin = Twin(robot, gravity_mps2=VERTICAL)
    res = twin.solve(lengths_m=robot.straight_tendon_lengths_m)
    assert res.converged
    np.testing.assert_allclose(res.position_b, [0.0, 0.0, 1.4], atol=1e-12)
    np.testing.assert_allclose(res.curvature_per_m, 0.0, atol=1e-12)
    np.testing.assert_allclose(res.tensions_n, 0.0, atol=0.0)
    # the mount carries the whole weight: 2.6 kg/m x 1.4 m + 10 collars x 0.15 kg + 1.5 kg
    weight = (2.6 * 1.4 + 10 * 0.15 + 1.5) * G
    np.testing.assert_allclose(res.internal_force_n[0], [0.0, 0.0, weight], rtol=1e-12)
    np.testing.assert_allclose(res.internal_moment_nm[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("tension", [100.0, 1000.0, 4000.0])
def test_one_tendon_bends_at_td_over_ei_allowing_for_chords(robot, tension) -> None:
    """No gravity, tendon 1 pulled: every collar span bends alike; in a span of arc length
    ``a`` and curvature ``k`` the tendon's chord lies on average
    ``(2/(k^2 a)) sin(k a/2) - (1/k - d) cos(k a/2)`` from the backbone, so
    ``EI k = T * that``: a scalar fixed point solved here with brentq."""
    ei, d, span = 250.0, 0.055, 0.14

    def mean_arm(k: float) -> float:
        return 2.0 / (k * k * span) * math.sin(k * span / 2) - (1 / k - d) * math.cos(k * span / 2)

    k_ref = brentq(lambda k: ei * k - tension * mean_arm(k), 1e-9, 0.99 / d)
    twin = Twin(robot, gravity_mps2=(0.0, 0.0, 0.0))
    res = twin.solve(tensions_n=[tension, 0, 0, 0, 0, 0])
    k = res.curvature_per_m
    section1 = slice(0, twin.n_elements // 2)
    per_span = k[section1, 1].reshape(5, -1).mean(axis=1)
    np.testing.assert_allclose(per_span, k_ref, rtol=1e-9)  # the span average is exact
    np.testing.assert_allclose(k[section1, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(k[section1, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(k[twin.n_elements // 2 :], 0.0, atol=1e-9)  # section 2 free
    if tension <= 100.0:  # small bends: the chord correction is below the tolerance
        np.testing.assert_allclose(per_span, tension * d / ei, rtol=5e-3)
    # the end-tangent summary: theta = sum of h k over section 1, in the plane phi = 0
    theta, phi = res.shape[0]
    assert theta == pytest.approx(0.7 * float(per_span.mean()), rel=1e-9)
    assert phi == pytest.approx(0.0, abs=1e-9)


def test_a_distal_tendon_bends_both_sections_toward_its_azimuth(robot: hp.Robot) -> None:
    twin = Twin(robot, gravity_mps2=(0.0, 0.0, 0.0))
    res = twin.solve(tensions_n=[0, 0, 0, 500.0, 0, 0])  # tendon 4, azimuth 60°
    k = res.curvature_per_m
    beta = math.radians(60.0)
    bend = np.hypot(k[:, 0], k[:, 1])
    # bending toward azimuth beta: (ky, -kx) = |k| (cos beta, sin beta)
    np.testing.assert_allclose(k[:, 1], bend * math.cos(beta), atol=1e-9)
    np.testing.assert_allclose(-k[:, 0], bend * math.sin(beta), atol=1e-9)
    assert bend.min() > 0.9 * 500.0 * 0.055 / 250.0


def elastica(load_n: float, mu: float, length: float, ei: float) -> tuple[float, float]:
    """Planar inextensible cantilever along z, gravity along x: tip weight ``load_n`` and
    distributed weight ``mu g``. ``EI theta'' = -(F + mu g (L - s)) cos theta``,
    ``theta(0) = 0``, ``theta'(L) = 0``; returns the tip (x, z)."""

    def rhs(s, y):
        return np.vstack(
            [y[1], -(load_n + mu * G * (length - s)) / ei * np.cos(y[0]), np.sin(y[0]),
             np.cos(y[0])]
        )

    def bc(a, b):
        return np.array([a[0], b[1], a[2], a[3]])

    s = np.linspace(0.0, length, 101)
    y0 = np.zeros((4, s.size))
    y0[3] = s
    sol = solve_bvp(rhs, bc, s, y0, tol=1e-10, max_nodes=100000)
    assert sol.status == 0
    return float(sol.y[2, -1]), float(sol.y[3, -1])


def test_large_deflection_cantilever_matches_the_elastica(robot: hp.Robot) -> None:
    """Horizontal mount, tip load only (F L^2 / EI = 2.3: the tip turns by ~0.85 rad)."""
    x_ref, z_ref = elastica(30.0 * G, 0.0, 1.4, 250.0)
    assert x_ref > 0.7  # a large deflection
    errors = []
    for per_span in (2, 4):
        twin = Twin(tip_load_robot(robot, 30.0), HORIZONTAL, elements_per_span=per_span)
        tip = twin.solve(tensions_n=np.zeros(6)).position_b
        assert tip[1] == pytest.approx(0.0, abs=1e-12)
        errors.append(math.hypot(tip[0] - x_ref, tip[2] - z_ref))
    assert errors[0] < 5e-4 * 1.4
    assert errors[1] < errors[0] / 3.5  # second-order convergence


def test_self_weight_and_tip_mass_cantilever_matches_the_elastica(robot: hp.Robot) -> None:
    x_ref, z_ref = elastica(1.5 * G, 2.6, 1.4, 250.0)
    twin = Twin(tip_load_robot(robot, 1.5, mu=2.6), HORIZONTAL)
    tip = twin.solve(tensions_n=np.zeros(6)).position_b
    assert math.hypot(tip[0] - x_ref, tip[2] - z_ref) < 1e-4 * 1.4


def test_tilted_mount_is_the_same_sag_turned(robot: hp.Robot) -> None:
    """Zero tensions: gravity turned by 90° about z_B turns the whole solution with it."""
    a = math.radians(35.0)
    g1 = (G * math.sin(a), 0.0, G * math.cos(a))
    g2 = (0.0, G * math.sin(a), G * math.cos(a))
    r1 = Twin(robot, g1).solve(tensions_n=np.zeros(6))
    r2 = Twin(robot, g2).solve(tensions_n=np.zeros(6))
    turn = Rotation.from_rotvec([0.0, 0.0, math.pi / 2]).as_matrix()
    np.testing.assert_allclose(r2.points_m, r1.points_m @ turn.T, atol=1e-10)
    assert r1.position_b[0] > 0.02  # it does sag


def test_stiff_tendons_reproduce_the_commanded_lengths(robot: hp.Robot) -> None:
    """Commands that a real bend satisfies (the chord paths of constant-curvature sections,
    built here) with a little pretension; with EA = 1e8 N the twin meets them to within the
    cable stretch, a fraction of a millimetre."""
    stiff = replace(robot, tendon=hp.TendonSpec(stiffness_N=1e8))
    twin = Twin(stiff, gravity_mps2=VERTICAL, elements_per_span=4)
    h, sec = element_lengths(stiff, 4)
    bend = np.array([[0.0, 0.9, 0.0], [-0.5, 0.3, 0.0]])  # (kx, ky, tau) per section, 1/m
    target_rots, target_pts = chain(h, bend[sec])
    commanded = paths(bearings(stiff, target_rots, target_pts, 4)) - 1e-4
    res = twin.solve(lengths_m=commanded)
    rots, pts = chain(h, res.curvature_per_m)
    path = paths(bearings(stiff, rots, pts, 4))
    stretch = path - commanded
    assert (stretch > 0).all()  # all six taut
    # EA (P - L)/L is each tendon's tension, and the paths meet the commands
    np.testing.assert_allclose(res.tensions_n, 1e8 * stretch / commanded, rtol=1e-6)
    assert np.abs(stretch).max() < 3e-4
    # six lengths do not pin how the curvature is spread along a section: gravity moves it
    # toward the section ends, so the tip is only near the constant-curvature target
    assert np.linalg.norm(res.position_b - target_pts[-1]) < 1e-2
    # ... and the tensions balance the loads at every cross-section
    moment = average_section_moment(stiff, 4, VERTICAL, res)
    c = stiffness(stiff, 4) * res.curvature_per_m
    np.testing.assert_allclose(c, moment, atol=1e-8 * np.abs(moment).max())


def test_whole_hose_wrench_balance(robot: hp.Robot) -> None:
    """What the mount carries (rod reaction at s = 0 plus the tendon pulls on the drive-exit
    bearings) equals the weight of everything, forces and moments about the base; and the
    bending moment of every element is the moment of every load beyond it."""
    gravity = (4.0, -1.5, G)
    twin = Twin(robot, gravity_mps2=gravity)
    cc = hp.model("constant", robot)
    res = twin.solve(lengths_m=cc.tendon_lengths(np.array([[0.6, 0.3], [0.5, -1.0]])) - 0.002)
    g = np.asarray(gravity)
    h, _ = element_lengths(robot, 2)
    rots, pts = chain(h, res.curvature_per_m)
    bl = bearings(robot, rots, pts, 2)
    free = res.tendon_lengths_m
    tension = robot.tendon.stiffness_N * np.maximum(paths(bl) - free, 0.0) / free
    np.testing.assert_allclose(res.tensions_n, tension, rtol=1e-9)
    # weight of hose, collars and tip, with moments about the base: the hose weight by the
    # trapezoid rule on the nodes (as the twin lumps it) and, for scale, on a finer grid
    weight = (2.6 * 1.4 + 10 * 0.15 + 1.5) * g
    moment = np.cross(pts, lumped_masses(robot, 2)[:, None] * g).sum(axis=0)
    s_f, p_f = res.backbone(8)
    w_s = np.full(s_f.size, 2.6 * (s_f[1] - s_f[0]))
    w_s[[0, -1]] *= 0.5
    fine = np.cross(p_f, w_s[:, None] * g).sum(axis=0)
    fine += sum(np.cross(pts[n], 0.15 * g) for n, _ in bl[3][1:])  # tendon 4: every collar
    fine += np.cross(pts[-1], 1.5 * g)
    # tendon pulls on the drive: T toward the first collar, at the drive-exit bearing
    pull = [t * (b[1][1] - b[0][1]) / np.linalg.norm(b[1][1] - b[0][1]) for t, b in
            zip(tension, bl, strict=True)]
    force_on_mount = res.internal_force_n[0] + np.sum(pull, axis=0)
    moment_on_mount = res.internal_moment_nm[0] + sum(
        np.cross(b[0][1], p) for b, p in zip(bl, pull, strict=True)
    )
    assert tension.max() > 100.0  # the tendons do carry load here
    np.testing.assert_allclose(force_on_mount, weight, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(moment_on_mount, moment, rtol=1e-10, atol=1e-9)
    # lumping the hose weight on the nodes moves that moment by O(h^2): here < 0.2 %
    np.testing.assert_allclose(moment_on_mount, fine, atol=2e-3 * np.abs(fine).max())
    section = average_section_moment(robot, 2, gravity, res)
    c = stiffness(robot, 2) * res.curvature_per_m
    np.testing.assert_allclose(c, section, atol=1e-8 * np.abs(section).max() + 1e-7)


@settings(derandomize=True, max_examples=12, deadline=None)
@given(
    tensions=st.lists(st.floats(0.0, 1500.0), min_size=6, max_size=6),
    tilt=st.floats(0.0, math.pi),
    azimuth=st.floats(-math.pi, math.pi),
)
def test_equilibrium_holds_at_every_cross_section(tensions, tilt, azimuth) -> None:
    robot = hp.Robot.prototype()
    g = G * np.array(
        [math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)]
    )
    res = Twin(robot, gravity_mps2=g).solve(tensions_n=tensions)
    section = average_section_moment(robot, 2, g, res)
    c = stiffness(robot, 2) * res.curvature_per_m
    np.testing.assert_allclose(c, section, atol=1e-8 * np.abs(section).max() + 1e-7)
    rot = res.rotations
    np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3),
                               rot.shape), atol=1e-12)


def test_mortar_fill_adds_the_column_weight(robot: hp.Robot) -> None:
    twin = Twin(robot, VERTICAL, fill_density_kg_m3=2100.0)
    fill = 2100.0 * math.pi * 0.0254**2  # 2" bore: 4.256 kg/m
    np.testing.assert_allclose(twin.mass_per_length_kg_m, 2.6 + fill, rtol=1e-12)
    res = twin.solve(lengths_m=robot.straight_tendon_lengths_m)
    weight = ((2.6 + fill) * 1.4 + 1.5 + 1.5) * G
    assert res.internal_force_n[0, 2] == pytest.approx(weight, rel=1e-12)
    # full of mortar, the horizontal cantilever sags more
    empty = Twin(robot, HORIZONTAL).solve(tensions_n=np.zeros(6)).position_b[0]
    full = Twin(robot, HORIZONTAL, fill_density_kg_m3=2100.0).solve(tensions_n=np.zeros(6))
    section = average_section_moment(robot, 2, HORIZONTAL, full, fill=fill)
    c = stiffness(robot, 2) * full.curvature_per_m
    np.testing.assert_allclose(c, section, atol=1e-8 * np.abs(section).max())
    assert full.position_b[0] > 1.5 * empty


def test_extensible_hose_stretches_as_its_axial_force_says(robot: hp.Robot) -> None:
    ea_hose = 8.65e5
    # hanging straight: the tip drops by int N(s)/EA ds, N the weight below s
    hang = Twin(robot, VERTICAL, axial_stiffness_N=ea_hose)
    res = hang.solve(lengths_m=robot.straight_tendon_lengths_m + 0.01)  # tendons slack
    below = 2.6 * G * 1.4**2 / 2 + sum(0.15 * G * 0.14 * j for j in range(1, 11)) + 1.5 * G * 1.4
    assert res.position_b[2] == pytest.approx(1.4 + below / ea_hose, rel=1e-13)
    # bent by tendons: energy rebuilt, then every element's moment and axial balance
    twin = Twin(robot, (3.0, 1.0, G), axial_stiffness_N=ea_hose)
    rng = np.random.default_rng(3)
    k = rng.normal(scale=0.5, size=(twin.n_elements, 3))
    eps = rng.normal(scale=1e-3, size=twin.n_elements)
    command = {"tensions_n": np.array([900.0, 0.0, 300.0, 0.0, 1200.0, 0.0])}
    energy, grad = twin.energy_and_gradient(k, axial_strain=eps, **command)
    assert grad.shape == (twin.n_elements, 4)
    ref = reference_energy(robot, 2, twin.gravity_mps2, k, eps=eps, ea_hose=ea_hose, **command)
    assert energy == pytest.approx(ref, rel=1e-11)
    res = twin.solve(**command)
    assert res.axial_strain.min() < -1e-3  # the tendons squeeze the hose
    moment, along = average_section_moment(robot, 2, twin.gravity_mps2, res, axial=True)
    np.testing.assert_allclose(stiffness(robot, 2) * res.curvature_per_m, moment,
                               atol=1e-8 * np.abs(moment).max())
    np.testing.assert_allclose(ea_hose * res.axial_strain, along, atol=1e-7 * np.abs(along).max())
    inextensible = Twin(robot, (3.0, 1.0, G)).solve(**command)
    assert np.linalg.norm(res.position_b - inextensible.position_b) > 1e-3


# ----------------------------------------------------------------- solver behaviour
def test_warm_start_converges_in_fewer_iterations(robot: hp.Robot) -> None:
    twin = Twin(robot, VERTICAL)
    cc = hp.model("constant", robot)
    a = cc.tendon_lengths(np.array([[0.5, 0.2], [0.4, 0.2]])) - 0.001
    b = cc.tendon_lengths(np.array([[0.51, 0.21], [0.41, 0.21]])) - 0.001
    first = twin.solve(lengths_m=a)
    cold = twin.solve(lengths_m=b)
    warm = twin.solve(lengths_m=b, warm_start=first)
    assert warm.converged and cold.converged
    assert warm.iterations < cold.iterations
    assert warm.hessian_evaluations < cold.hessian_evaluations
    np.testing.assert_allclose(warm.points_m, cold.points_m, atol=1e-9)


def test_iteration_limit_reports_non_convergence(robot: hp.Robot) -> None:
    twin = Twin(robot, HORIZONTAL)
    message = (r"did not converge: iteration limit reached after 1 iterations, "
               r"residual [0-9.]+ N·m \(tolerance 1e-08 N·m\)")
    with pytest.raises(TwinConvergenceError, match=message) as info:
        twin.solve(tensions_n=np.zeros(6), max_iterations=1)
    flagged = info.value.result
    assert not flagged.converged and flagged.iterations == 1
    assert flagged.residual_nm > twin.tol_nm
    quiet = twin.solve(tensions_n=np.zeros(6), max_iterations=1, raise_on_failure=False)
    assert not quiet.converged and quiet.status == "iteration limit reached"


def test_batches_keep_rank_and_match_single_solves(robot: hp.Robot) -> None:
    twin = Twin(robot, VERTICAL)
    cc = hp.model("constant", robot)
    shapes = np.zeros((2, 3, 2, 2))
    shapes[..., 0] = np.linspace(0.1, 0.6, 6).reshape(2, 3, 1)
    shapes[..., 1] = np.linspace(-1.0, 1.0, 6).reshape(2, 3, 1)
    lengths = cc.tendon_lengths(shapes) - 0.001
    batch = twin.solve(lengths_m=lengths)
    assert batch.points_m.shape == (2, 3, twin.n_elements + 1, 3)
    assert batch.tip_pose.shape == (2, 3, 4, 4)
    assert batch.converged.shape == (2, 3) and batch.converged.all()
    assert batch.shape.shape == (2, 3, 2, 2)
    single = twin.solve(lengths_m=lengths[1, 2])
    np.testing.assert_allclose(batch.points_m[1, 2], single.points_m, atol=1e-9)
    np.testing.assert_allclose(batch.tensions_n[1, 2], single.tensions_n, rtol=1e-6, atol=1e-6)


# --------------------------------------------------------------------------- bad input
def hacked(robot: hp.Robot, **changes) -> hp.Robot:
    """A robot whose first section bypasses its own validation (to reach the twin's)."""
    sec = replace(robot.sections[0])
    for key, value in changes.items():
        object.__setattr__(sec, key, value)
    return replace(robot, sections=(sec, *robot.sections[1:]))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"bending_stiffness_Nm2": 0.0}, r"section 1: bending_stiffness_Nm2 must be > 0, got 0\.0"),
        ({"bending_stiffness_Nm2": -5.0}, r"bending_stiffness_Nm2 must be > 0, got -5\.0"),
        ({"torsional_stiffness_Nm2": math.nan}, r"torsional_stiffness_Nm2 must be finite, got nan"),
        ({"mass_per_length_kg_m": -1.0}, r"mass_per_length_kg_m must be >= 0, got -1\.0"),
        ({"collar_mass_kg": -0.1}, r"collar_mass_kg must be >= 0, got -0\.1"),
    ],
)
def test_non_physical_robot_parameters_are_named(robot, changes, message) -> None:
    with pytest.raises(ValueError, match=message):
        Twin(hacked(robot, **changes))


def test_the_robot_itself_refuses_non_physical_stiffness(robot: hp.Robot) -> None:
    with pytest.raises(ValueError, match="bending_stiffness_Nm2 must be > 0"):
        Twin(robot.with_sections(bending_stiffness_Nm2=-1.0))
    with pytest.raises(ValueError, match="tip_mass_kg must be >= 0"):
        Twin(replace(robot, tip_mass_kg=-2.0))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gravity_mps2": (0.0, math.nan, 9.81)}, r"gravity_mps2\[1\] must be finite, got nan"),
        ({"gravity_mps2": (0.0, 9.81)}, r"gravity_mps2 must be a 3-vector"),
        ({"gravity_mps2": "down"}, r"gravity_mps2 must be numbers, got 'down'"),
        ({"fill_density_kg_m3": -2100.0}, r"fill_density_kg_m3 must be >= 0, got -2100\.0"),
        ({"fill_density_kg_m3": math.inf}, r"fill_density_kg_m3 must be finite"),
        ({"elements_per_span": 0}, r"elements_per_span must be an integer >= 1, got 0"),
        ({"min_bend_radius_m": 0.03}, r"min_bend_radius_m must be >= the largest tendon offset"),
        ({"tol_nm": -1.0}, r"tol_nm must be > 0, got -1\.0"),
    ],
)
def test_bad_twin_arguments_are_named(robot, kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        Twin(robot, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"tensions_n": [10.0, -3.0, 0, 0, 0, 0]}, r"tensions_n: tendon 2 must be >= 0 .*-3\.0"),
        ({"tensions_n": [10.0, 0, 0, 0, 0, math.nan]}, r"tensions_n: tendon 6 must be finite"),
        ({"tensions_n": [1.0, 2.0]}, r"tensions_n must have shape \(\.\.\., 6\)"),
        ({"lengths_m": [0.7, 0.7, 0.7, 1.4, 1.4, math.inf]}, r"lengths_m: tendon 6 must be fin"),
        ({}, r"exactly one of tensions_n= .* or lengths_m="),
        ({"tensions_n": np.zeros(6), "lengths_m": np.ones(6)}, r"exactly one of"),
        ({"tensions_n": np.zeros(6), "max_iterations": -1}, r"max_iterations must be an integer"),
        ({"tensions_n": np.zeros(6), "warm_start": "x"}, r"warm_start must be a TwinResult"),
    ],
)
def test_bad_solve_arguments_are_named(robot, kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        Twin(robot).solve(**kwargs)


def test_warm_start_from_another_discretisation_is_refused(robot: hp.Robot) -> None:
    other = Twin(robot, elements_per_span=1).solve(tensions_n=np.zeros(6))
    with pytest.raises(ValueError, match="warm_start has 10 elements, this twin has 20"):
        Twin(robot).solve(tensions_n=np.zeros(6), warm_start=other)


def test_lengths_below_the_chord_bound_would_pass_through_the_hose(robot: hp.Robot) -> None:
    """With a rated bend radius R, the shortest chord path of a proximal tendon is five
    spans bent toward it at R: each chord is 2 (R - d) sin(a / 2R)."""
    radius, d, span = 0.2, 0.055, 0.14
    bound = 5 * 2 * (radius - d) * math.sin(span / (2 * radius))
    twin = Twin(robot, VERTICAL, min_bend_radius_m=radius)
    np.testing.assert_allclose(twin.chord_lower_bound_m[:3], bound, rtol=1e-12)
    np.testing.assert_allclose(twin.chord_lower_bound_m[3:], 2 * bound, rtol=1e-12)
    lengths = robot.straight_tendon_lengths_m.copy()
    lengths[1] = 0.45
    with pytest.raises(TendonThroughHoseError, match=r"tendon 2 commanded 0\.45 m .* 0\.497") as e:
        twin.solve(lengths_m=lengths)
    assert e.value.tendon == 2 and e.value.length_m == 0.45
    assert e.value.bound_m == pytest.approx(bound, rel=1e-12)
    closest = e.value.result
    assert closest.converged
    assert closest.bending_curvature_per_m.max() < 1.0 / radius
    assert closest.tendon_lengths_m[1] > bound  # a length the twin accepts


def test_non_positive_lengths_are_refused_with_the_default_limit(robot: hp.Robot) -> None:
    twin = Twin(robot)
    np.testing.assert_array_equal(twin.chord_lower_bound_m, 0.0)  # bend radius d: chords 0
    for bad in (0.0, -0.2):
        lengths = robot.straight_tendon_lengths_m.copy()
        lengths[4] = bad
        with pytest.raises(TendonThroughHoseError, match=f"tendon 5 commanded {bad!r} m"):
            twin.solve(lengths_m=lengths)


def test_an_unreachable_tension_is_reported_with_the_closest_equilibrium(robot) -> None:
    """2e5 N would curl section 1 until its collar arms reach the centre of curvature."""
    twin = Twin(robot, VERTICAL)
    with pytest.raises(TwinUnreachableError, match="toward taut tendon 1") as e:
        twin.solve(tensions_n=[2e5, 0, 0, 0, 0, 0])
    closest = e.value.result
    assert closest.converged
    assert 0.3 < closest.tensions_n[0] / 2e5 < 1.0
    k = closest.curvature_per_m
    # on the rim of the domain: curled to just short of the collar-arm radius d
    assert 0.99 / 0.055 < k[:, 1].max() < 1.0 / 0.055
    section = average_section_moment(robot, 2, VERTICAL, closest)
    np.testing.assert_allclose(stiffness(robot, 2) * k, section,
                               atol=1e-8 * np.abs(section).max())


def test_closest_false_refuses_without_searching(robot: hp.Robot) -> None:
    """The same refusals as above, told apart from the searched ones only by the result."""
    twin = Twin(robot, VERTICAL, min_bend_radius_m=0.2)
    with pytest.raises(TwinUnreachableError, match=r"toward taut tendon 1.*closest=False") as e:
        twin.solve(tensions_n=[2e5, 0, 0, 0, 0, 0], closest=False)
    assert e.value.result is None
    lengths = robot.straight_tendon_lengths_m.copy()
    lengths[1] = 0.45  # below the chord bound 0.497 m of the previous test
    with pytest.raises(TendonThroughHoseError, match=r"tendon 2 .*closest=False") as e:
        twin.solve(lengths_m=lengths, closest=False)
    assert e.value.result is None and e.value.tendon == 2


def test_raise_on_unreachable_false_flags_the_states_outside_the_domain(robot) -> None:
    """A batch with one bend past a rated 20 m radius: returned, that sample flagged."""
    twin = Twin(robot, VERTICAL, min_bend_radius_m=20.0)
    tensions = np.array([[50.0, 0, 0, 0, 0, 0], [400.0, 0, 0, 0, 0, 0], [0, 80.0, 0, 0, 0, 0]])
    with pytest.raises(TwinUnreachableError, match=r"at batch index \(1,\).*min_bend_radius_m"):
        twin.solve(tensions_n=tensions)
    res = twin.solve(tensions_n=tensions, raise_on_unreachable=False)
    np.testing.assert_array_equal(res.reachable, [True, False, True])
    assert res.converged.all()
    # the flag is the rating, read off the curvature independently
    bend = np.hypot(res.curvature_per_m[..., 0], res.curvature_per_m[..., 1]).max(axis=-1)
    np.testing.assert_array_equal(bend * 20.0 < 1.0 - 1e-6, res.reachable)
    single = twin.solve(tensions_n=tensions[0])
    assert single.reachable.shape == () and bool(single.reachable)
    np.testing.assert_allclose(res.position_b[0], single.position_b, atol=1e-9)
    np.testing.assert_allclose(res.axis_b, res.tip_pose[:, :3, 2], rtol=0, atol=0)
