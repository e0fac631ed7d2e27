"""The two facts behind docs/models.md's factor-2 note, recorded numerically.

1. A tendon at constant offset ``d`` along *any* planar curvature profile has length
   ``L - theta d cos(beta - phi)``: the constant-curvature formula, whatever the profile.
   Reference: the tendon curve r(s) = p(s) + R(s) d (cos beta, sin beta, 0) integrated with
   scipy.integrate.quad, |r'(s)| = |1 - d kappa(s) cos(beta - phi)|.
2. With discrete collars the tendon runs in straight chords; for a circular arc of radius
   rho cut into n equal chords the path is n * 2 rho sin(theta / 2n) (closed form).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

import hoseprint as hp
from hoseprint.models.tendons import chord_tendon_lengths

L, D = 0.7, 0.055


PROFILES = {
    "constant": lambda s: 1.0,
    "euler (linear)": lambda s: s,
    "quadratic": lambda s: s**2,
    "wavy": lambda s: 1.0 + 0.8 * np.sin(9.0 * s),
    "tip-heavy": lambda s: np.exp(5.0 * s),
}


@pytest.mark.parametrize("profile", list(PROFILES))
@pytest.mark.parametrize("beta_deg", [0.0, 60.0, 120.0, 200.0])
def test_tendon_length_is_the_cc_formula_for_any_profile(profile: str, beta_deg: float) -> None:
    theta, phi = 1.4, 0.5
    shape_fn = PROFILES[profile]
    norm = quad(shape_fn, 0.0, L, epsabs=1e-14)[0]

    def kappa(s: float) -> float:
        return theta * shape_fn(s) / norm  # integrates to theta over the section

    beta = np.deg2rad(beta_deg)
    axis = np.array([-np.sin(phi), np.cos(phi), 0.0])
    offset = D * np.array([np.cos(beta), np.sin(beta), 0.0])

    def rhs(s, y):
        r = y[:9].reshape(3, 3)
        w = kappa(s) * axis
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        rdot = r @ wx
        # tendon tangent r'(s) = R e_z + R' offset; integrate its norm as state 13
        return np.concatenate([rdot.ravel(), r[:, 2], [np.linalg.norm(r[:, 2] + rdot @ offset)]])

    sol = solve_ivp(rhs, (0.0, L), np.concatenate([np.eye(3).ravel(), np.zeros(4)]),
                    rtol=1e-12, atol=1e-14, method="DOP853")
    length = sol.y[-1, -1]
    # one section whose first tendon sits at beta: the code's CC length is the integral, and
    # the paper's published model differs from it by exactly -theta d cos(beta - phi)
    base = hp.Robot.prototype()
    section = base.sections[0]
    robot = hp.Robot("one section", (replace(
        section, tendon_angles_deg=(beta_deg, beta_deg + 120.0, beta_deg + 240.0)),),
        base.tip_mass_kg, base.tendon, base.drive)
    shape = np.array([[theta, phi]])
    cc = hp.model("constant", robot).tendon_lengths(shape)[0]
    euler = hp.model("euler", robot).tendon_lengths(shape)[0]
    assert cc == pytest.approx(length, abs=1e-9)
    assert euler - length == pytest.approx(-theta * D * np.cos(beta - phi), abs=1e-9)


def arc_chords(theta: float, phi: float, beta: float, n: int) -> float:
    if theta == 0.0:
        return L
    rho = L / theta - D * np.cos(beta - phi)
    return n * 2.0 * rho * np.sin(theta / (2 * n))


@pytest.mark.parametrize("shape", [
    [[np.pi / 2, 0.0], [np.pi / 2, np.pi]],
    [[0.0, 0.0], [np.pi / 2, np.pi / 3]],
    [[2.5, -1.0], [0.3, 2.0]],
])
def test_chord_lengths_on_arcs_equal_closed_form(prototype, shape) -> None:
    shape = np.array(shape)
    m = hp.model("constant", prototype)
    got = chord_tendon_lengths(m, shape)
    beta = prototype.tendon_angles_rad
    expected = []
    for i in range(6):
        sections = range(1 if i < 3 else 2)
        expected.append(sum(arc_chords(*shape[k], beta[i], 5) for k in sections))
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_chord_correction_for_the_prototype_is_millimetres(prototype) -> None:
    """Recorded for docs/models.md: at the paper's Fig. 7 shape the chords shorten the
    proximal tendons by 2.5–3.1 mm and the distal ones by 5.8 mm (mostly common mode),
    against the 86 mm by which the factor 2 changes tendon 1."""
    shape = np.array([[np.pi / 2, 0.0], [np.pi / 2, np.pi]])
    cc = hp.model("constant", prototype)
    continuous = cc.tendon_lengths(shape)
    chords = chord_tendon_lengths(cc, shape)
    correction = continuous - chords
    # second-order estimate for an arc: rho theta^3 / (24 n^2) per section
    beta = prototype.tendon_angles_rad
    rho1 = L / (np.pi / 2) - D * np.cos(beta - 0.0)
    rho2 = L / (np.pi / 2) - D * np.cos(beta - np.pi)
    estimate = rho1 * (np.pi / 2) ** 3 / 600 + np.where(np.arange(6) >= 3, rho2, 0.0) * (
        np.pi / 2) ** 3 / 600
    np.testing.assert_allclose(correction, estimate, rtol=2e-3)
    assert 2.0e-3 < correction.min() and correction.max() < 6.0e-3
    factor2_effect = cc.tendon_lengths(shape)[0] - hp.model("euler", prototype).tendon_lengths(
        shape)[0]
    assert factor2_effect == pytest.approx(np.pi / 2 * D, abs=1e-15)  # 86.4 mm
