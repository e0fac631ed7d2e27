"""The mechanics twin against PyElastica (an independent Cosserat rod, relaxed to rest).

PyElastica integrates the dynamics of an extensible, shearable Cosserat rod; with strong
damping (``AnalyticalLinearDamper``) and Position Verlet it comes to rest at the static
equilibrium. Its rod has the hose's EI (E from a 0.034 m solid radius), 2.6 kg/m and is
clamped at s = 0 (position of node 0 and the first element's directors). Collars, the tip
mass and the tendons are forces written here: weights at the collar nodes and the tip,
and tendons as straight chords between bearings at offset d in the director frame of the
element ending at each collar node. PyElastica's clamp converges at first order in the
element length; the runs below use two meshes and also compare the extrapolation.
"""

from __future__ import annotations

import numpy as np
import pytest

import hoseprint as hp

pytestmark = pytest.mark.slow

RADIUS_M = 0.034


def relax(robot: hp.Robot, gravity: np.ndarray, per_span: int, lengths_m=None):
    """Tip position of the PyElastica rod at rest."""
    import elastica as ea

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping,
              ea.CallBacks):
        pass

    sec = robot.sections[0]
    n_elem = sum(s.collars for s in robot.sections) * per_span
    ei = sec.bending_stiffness_Nm2
    youngs = 4.0 * ei / (np.pi * RADIUS_M**4)
    rod = ea.CosseratRod.straight_rod(
        n_elem, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
        robot.total_length_m, RADIUS_M, sec.mass_per_length_kg_m / (np.pi * RADIUS_M**2),
        youngs_modulus=youngs, shear_modulus=youngs * sec.torsional_stiffness_Nm2 / (2 * ei),
    )
    collar_nodes = np.arange(per_span, n_elem + 1, per_span)
    elems = collar_nodes - 1
    weights = np.zeros((3, n_elem + 1))
    weights[:, collar_nodes] += sec.collar_mass_kg * gravity[:, None]
    weights[:, -1] += robot.tip_mass_kg * gravity
    n_t = robot.n_tendons
    beta = robot.tendon_angles_rad
    ends = robot.tendon_end_section
    local = sec.tendon_offset_m * np.stack([np.cos(beta), np.sin(beta), np.zeros(n_t)], -1)
    uses = np.arange(collar_nodes.size)[None, :] < ((ends + 1) * sec.collars)[:, None]
    last = (ends + 1) * sec.collars - 1
    ea_cable = robot.tendon.stiffness_N

    class Loads(ea.NoForces):
        def apply_forces(self, system, time=0.0):
            system.external_forces += weights
            if lengths_m is None:
                return
            x = system.position_collection
            q = system.director_collection[:, :, elems]
            bear = x[:, collar_nodes].T[None, :, :] + np.einsum("jkc,ij->ick", q, local)
            bear = np.concatenate([np.broadcast_to(local[:, None, :], (n_t, 1, 3)), bear], 1)
            chord = np.diff(bear, axis=1)
            length = np.linalg.norm(chord, axis=-1)
            path = np.where(uses, length, 0.0).sum(axis=1)
            tension = ea_cable * np.maximum(path - lengths_m, 0.0) / lengths_m
            unit = chord / length[..., None] * (tension[:, None] * uses)[..., None]
            ahead = np.concatenate([unit[:, 1:], np.zeros((n_t, 1, 3))], axis=1)
            ahead[np.arange(n_t), last] = 0.0
            force = ahead - unit
            system.external_forces[:, collar_nodes] += force.sum(axis=0).T
            torque = np.cross(local[:, None, :], np.einsum("jkc,ick->icj", q, force))
            system.external_torques[:, elems] += torque.sum(axis=0).T

    sim = Sim()
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=gravity)
    sim.add_forcing_to(rod).using(Loads)
    dt = 5e-4 / n_elem
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=20.0,
                          time_step=dt)
    sim.finalize()
    stepper = ea.PositionVerlet()
    t = 0.0
    while t < 10.0:
        for _ in range(500):
            t = stepper.step(sim, t, dt)
        if np.abs(rod.velocity_collection).max() < 1e-5:
            return rod.position_collection[:, -1].copy()
    raise AssertionError("PyElastica did not come to rest in 10 s of simulated time")


def test_horizontal_cantilever_under_self_weight_collars_and_tip_mass() -> None:
    robot = hp.Robot.prototype()
    gravity = np.array([9.81, 0.0, 0.0])
    twin = hp.Twin(robot, gravity_mps2=gravity).solve(tensions_n=np.zeros(6)).position_b
    coarse, fine = relax(robot, gravity, 3), relax(robot, gravity, 6)
    length = robot.total_length_m
    assert twin[0] > 0.1  # a real sag
    # measured 0.24 % L (60 elements) and 0.013 % L extrapolated; PyElastica is deterministic
    assert np.linalg.norm(fine - twin) < 0.005 * length
    assert np.linalg.norm(2 * fine - coarse - twin) < 5e-4 * length


def test_length_controlled_tendons_and_gravity_with_the_same_hose_extension() -> None:
    """The prototype hanging, bent by length-controlled tendons (kN tensions). PyElastica's
    rod stretches with EA = 4 EI / r^2; the twin is given the same axial stiffness."""
    robot = hp.Robot.prototype()
    gravity = np.array([0.0, 0.0, 9.81])
    lengths = hp.model("constant", robot).tendon_lengths(np.array([[0.6, 0.0], [0.6, 0.0]]))
    lengths = lengths - 5e-4
    twin = hp.Twin(robot, gravity_mps2=gravity, axial_stiffness_N=4 * 250.0 / RADIUS_M**2)
    res = twin.solve(lengths_m=lengths)
    assert res.tensions_n.max() > 1000.0
    assert res.axial_strain.min() < -1e-3  # compressed by the tendons
    tip = relax(robot, gravity, 3, lengths)
    assert np.linalg.norm(tip - res.position_b) < 0.003 * robot.total_length_m  # 0.145 %
