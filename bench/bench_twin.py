"""Mechanics-twin benchmark: cold and warm equilibrium solves, and PyElastica on the same case.

Run: ``.venv/bin/python bench/bench_twin.py`` (results go in docs/benchmarks.md, section
"Mechanics twin"). Threads are pinned to one before numpy loads, so the numbers are
single-core. ``--no-elastica`` skips the (slow, ~3 min) PyElastica relaxations.

The case: the prototype (2 sections, 6 length-controlled tendons with EA = 7e5 N, gravity
along the hanging hose, 10 collars, the 1.5 kg tip), commanded with the constant-curvature
tendon lengths of a shape minus 0.5 mm of pretension. Cold: from the straight hose.
Warm: a shape-space trajectory (theta = pi/4 per section, phi swept once around in 2000
steps, ~0.3 mm of tendon travel per step), each solve warm-started from the previous one.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import hoseprint as hp  # noqa: E402

GRAVITY = np.array([0.0, 0.0, 9.81])
PRETENSION_M = 5e-4


def commands(robot: hp.Robot, shapes: np.ndarray) -> np.ndarray:
    return hp.model("constant", robot).tendon_lengths(shapes) - PRETENSION_M


def stats_ms(times_s: np.ndarray) -> str:
    t = np.asarray(times_s) * 1e3
    return (
        f"median {np.median(t):8.3f}  p90 {np.percentile(t, 90):8.3f}  "
        f"max {t.max():8.3f}"
    )


RADIUS_M = 0.034  # the hose OD / 2: sets PyElastica's E from EI, and its EA = E pi r^2


def solid_rod_ea(robot: hp.Robot) -> float:
    """PyElastica's axial stiffness for the prototype's EI at RADIUS_M: 4 EI / r^2, N."""
    return 4.0 * robot.sections[0].bending_stiffness_Nm2 / RADIUS_M**2


def pyelastica_equilibrium(robot: hp.Robot, lengths_m: np.ndarray, per_span: int,
                           axial_scale: float = 1.0, damping: float = 20.0,
                           v_rest: float = 1e-5, t_max: float = 20.0,
                           ) -> tuple[np.ndarray, float, int]:
    """Relax a damped PyElastica Cosserat rod with the same loads to rest.

    EI from E with a 0.034 m radius (the hose OD/2), 2.6 kg/m by density, the collars and
    the tip as point forces (weight) at their nodes, and the tendons as a custom forcing:
    straight chords between bearings at offset d in the director frame of the element
    ending at each collar node, tension EA (P - L)/L when taut. Returns the tip position,
    the wall time and the steps.
    """
    import elastica as ea

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping,
              ea.CallBacks):
        pass

    sec = robot.sections[0]
    n_span = sum(s.collars for s in robot.sections)
    n_elem = n_span * per_span
    radius = RADIUS_M
    ei = sec.bending_stiffness_Nm2
    youngs = 4.0 * ei / (np.pi * radius**4)
    density = sec.mass_per_length_kg_m / (np.pi * radius**2)
    rod = ea.CosseratRod.straight_rod(
        n_elem, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
        robot.total_length_m, radius, density, youngs_modulus=youngs,
        shear_modulus=youngs * sec.torsional_stiffness_Nm2 / (2.0 * ei),  # GJ = G (2 I)
    )
    # shear and extension stiffness times axial_scale (1: the solid rod's EA = E A)
    rod.shear_matrix *= axial_scale
    collar_nodes = np.arange(per_span, n_elem + 1, per_span)
    beta = robot.tendon_angles_rad
    ends = robot.tendon_end_section
    d = sec.tendon_offset_m
    ea_cable = robot.tendon.stiffness_N

    n_t = robot.n_tendons
    local = d * np.stack([np.cos(beta), np.sin(beta), np.zeros(n_t)], axis=-1)  # (n_t, 3)
    uses = np.arange(collar_nodes.size)[None, :] < ((ends + 1) * sec.collars)[:, None]
    last = (ends + 1) * sec.collars - 1  # index of each tendon's last collar
    elems = collar_nodes - 1  # the element ending at each collar node
    weights = np.zeros((3, n_elem + 1))
    weights[:, collar_nodes] += sec.collar_mass_kg * GRAVITY[:, None]
    weights[:, -1] += robot.tip_mass_kg * GRAVITY

    class Loads(ea.NoForces):
        def apply_forces(self, system, time=0.0):
            x = system.position_collection
            q = system.director_collection[:, :, elems]  # (3, 3, C): the element before
            system.external_forces += weights
            # bearings (n_t, C + 1, 3): the drive exit, then every collar
            bear = x[:, collar_nodes].T[None, :, :] + np.einsum("jkc,ij->ick", q, local)
            bear = np.concatenate([np.broadcast_to(local[:, None, :], (n_t, 1, 3)), bear], 1)
            chord = np.diff(bear, axis=1)  # (n_t, C, 3)
            length = np.linalg.norm(chord, axis=-1)
            path = np.where(uses, length, 0.0).sum(axis=1)
            tension = ea_cable * np.maximum(path - lengths_m, 0.0) / lengths_m
            unit = chord / length[..., None] * (tension[:, None] * uses)[..., None]
            ahead = np.concatenate([unit[:, 1:], np.zeros((n_t, 1, 3))], axis=1)
            ahead[np.arange(n_t), last] = 0.0
            force = ahead - unit  # (n_t, C, 3), zero past each tendon's end
            system.external_forces[:, collar_nodes] += force.sum(axis=0).T
            torque = np.cross(local[:, None, :], np.einsum("jkc,ick->icj", q, force))
            system.external_torques[:, elems] += torque.sum(axis=0).T

    sim = Sim()
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=GRAVITY)
    sim.add_forcing_to(rod).using(Loads)
    dt = 1e-5 * 50 / n_elem / np.sqrt(axial_scale)
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=damping,
                          time_step=dt)
    sim.finalize()
    stepper = ea.PositionVerlet()
    t, steps = 0.0, 0
    t0 = time.perf_counter()
    while t < t_max:
        for _ in range(500):
            t = stepper.step(sim, t, dt)
        steps += 500
        if np.abs(rod.velocity_collection).max() < v_rest:
            break
    return rod.position_collection[:, -1].copy(), time.perf_counter() - t0, steps


def main(run_elastica: bool = True) -> None:
    robot = hp.Robot.prototype()
    cache = Path(hp.twin.rod.__file__).parent / "__pycache__"
    cached = any(cache.glob("rod.solve_batch*.nbi")) if cache.exists() else False
    twin = hp.Twin(robot, gravity_mps2=GRAVITY)
    rng = np.random.default_rng(0)
    shapes = np.stack([rng.uniform(0.0, 1.2, (200, 2)), rng.uniform(-np.pi, np.pi, (200, 2))],
                      axis=-1)
    cold_cmd = commands(robot, shapes)

    print(f"machine: {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}, numpy {np.__version__}, one thread")
    print(f"twin: {twin.n_elements} elements ({twin.elements_per_span} per collar span), "
          f"{3 * twin.n_elements} unknowns")
    t0 = time.perf_counter()
    twin.solve(lengths_m=cold_cmd[0])
    first = time.perf_counter() - t0
    print(f"first call (numba {'cache load' if cached else 'compile'}): {first:.2f} s")

    cold = np.empty(len(cold_cmd))
    cold_it = np.empty(len(cold_cmd))
    for k, cmd in enumerate(cold_cmd):
        t0 = time.perf_counter()
        res = twin.solve(lengths_m=cmd)
        cold[k] = time.perf_counter() - t0
        cold_it[k] = res.iterations
    print(f"cold solve (200 random shapes, theta in [0, 1.2]) ms: {stats_ms(cold)}  "
          f"iterations {cold_it.mean():.1f}")

    n = 2000
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    traj = np.zeros((n, 2, 2))
    traj[..., 0] = np.pi / 4
    traj[..., 1] = phi[:, None]
    traj_cmd = commands(robot, traj)
    step_m = np.abs(np.diff(traj_cmd, axis=0)).max()
    prev = twin.solve(lengths_m=traj_cmd[0])
    warm = np.empty(n - 1)
    its = np.empty(n - 1)
    hess = np.empty(n - 1)
    for k in range(1, n):
        t0 = time.perf_counter()
        res = twin.solve(lengths_m=traj_cmd[k], warm_start=prev)
        warm[k - 1] = time.perf_counter() - t0
        its[k - 1] = res.iterations
        hess[k - 1] = res.hessian_evaluations
        prev = res
    print(f"warm solve (trajectory, <= {step_m * 1e3:.2f} mm/step) ms: {stats_ms(warm)}  "
          f"iterations {its.mean():.2f}  Hessians {hess.mean():.3f}")
    coarse = traj_cmd[::10]
    prev = twin.solve(lengths_m=coarse[0])
    warm10 = np.empty(len(coarse) - 1)
    for k in range(1, len(coarse)):
        t0 = time.perf_counter()
        prev = twin.solve(lengths_m=coarse[k], warm_start=prev)
        warm10[k - 1] = time.perf_counter() - t0
    print(f"warm solve (10x larger steps, <= {step_m * 1e4:.1f} mm/step) ms: "
          f"{stats_ms(warm10)}")
    t0 = time.perf_counter()
    batch = twin.solve(lengths_m=traj_cmd)
    t_batch = time.perf_counter() - t0
    print(f"batch solve of the trajectory: {t_batch * 1e3 / n:.3f} ms per sample "
          f"(all converged: {bool(batch.converged.all())})")

    if not run_elastica:
        return
    case = commands(robot, np.array([[0.6, 0.0], [0.6, 0.0]]))
    near = commands(robot, np.array([[0.6, 0.005], [0.6, 0.005]]))
    ea_rod = solid_rod_ea(robot)
    stiff = twin.solve(lengths_m=case)
    for scale in (1.0, 16.0):
        twin_case = hp.Twin(robot, gravity_mps2=GRAVITY, axial_stiffness_N=scale * ea_rod)
        t0 = time.perf_counter()
        ref = twin_case.solve(lengths_m=case)
        t_cold = time.perf_counter() - t0
        start = twin_case.solve(lengths_m=near)
        t0 = time.perf_counter()
        twin_case.solve(lengths_m=case, warm_start=start)
        t_warm = time.perf_counter() - t0
        print(f"\nhose EA = {scale:g} x {ea_rod:.3g} N (PyElastica's solid rod x {scale:g}); "
              "theta = (0.6, 0.6) rad, phi = 0:")
        print(f"  twin cold {t_cold * 1e3:.3f} ms, warm {t_warm * 1e3:.3f} ms, tip "
              f"{np.round(ref.position_b, 4).tolist()} m, tensions "
              f"{np.round(ref.tensions_n).astype(int).tolist()} N; the inextensible twin's "
              f"tip is {np.linalg.norm(stiff.position_b - ref.position_b) / 1.4:.2e} "
              "L away")
        tips = []
        for per_span in (3, 6):
            tip, wall, steps = pyelastica_equilibrium(robot, case, per_span, scale)
            tips.append(tip)
            print(f"  pyelastica {per_span * 10:3d} elements: {wall:7.2f} s ({steps} steps), tip "
                  f"{np.round(tip, 4).tolist()} m, |tip - twin| / L = "
                  f"{np.linalg.norm(tip - ref.position_b) / robot.total_length_m:.2e}, "
                  f"{wall / t_cold:.0f}x the twin's cold solve, {wall / t_warm:.0f}x warm")
        limit = 2.0 * tips[1] - tips[0]  # PyElastica's clamp converges at first order in h
        print(f"  pyelastica extrapolated to h -> 0 (first order): |tip - twin| / L = "
              f"{np.linalg.norm(limit - ref.position_b) / robot.total_length_m:.2e}")

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-elastica", action="store_true", help="skip PyElastica")
    main(not parser.parse_args().no_elastica)
