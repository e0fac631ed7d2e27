"""Mechanics-based IK benchmark: cold and warm-started TwinIK solves, one core.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python bench/bench_twin_ik.py`` (results go in
docs/benchmarks.md, section "Mechanics-based IK"). The prototype under gravity on a vertical
mount, ``hoseprint.Twin`` defaults (20 elements). Threads are pinned to one before numpy
loads; the first solves (numba cache load) are not timed.

Cases
-----
cold
    200 axis targets, tilt uniform in [0, 1.5] rad from z_B, azimuth uniform, each solved
    from the kinematic start (no warm start).
track
    a printing-like path of the nozzle axis: tilt ``0.6 + 0.3 sin(3 t)``, azimuth ``t``,
    ``t`` over one turn in 600 steps (about 0.01 rad of axis motion per step, i.e. 0.5 rad/s
    at 50 Hz), each solve warm-started from the previous result.
pose track, pose cold
    axis and position along a path the twin reaches exactly (the twin's pose at commands
    moving along a CC path with the IK's own pretension), 300 steps, warm-started; and every
    tenth of those poses solved cold.

Then what the IK commands (the gain over CC, tensions, the smoothness of the two redundancy
choices along the track, and how close the twin gets to CC tip poses), for docs/twin_ik.md.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[var] = "1"

import math  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import hoseprint as hp  # noqa: E402
from hoseprint.twin import Twin, TwinIK  # noqa: E402


def unit(alpha: np.ndarray, phi: np.ndarray) -> np.ndarray:
    return np.stack(
        [np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi), np.cos(alpha)], axis=-1
    )


def stats(ms: list[float]) -> str:
    a = np.asarray(ms)
    return f"{np.median(a):8.2f} {np.percentile(a, 90):8.2f} {a.max():8.2f}"


def run_cold(
    ik: TwinIK, axes: np.ndarray, positions: np.ndarray | None = None
) -> tuple[list[float], list[int], int]:
    times, solves, missed = [], [], 0
    for k, a in enumerate(axes):
        p = None if positions is None else positions[k]
        t0 = time.perf_counter()
        res = ik.solve(a, p, raise_on_unreachable=False)
        times.append(1e3 * (time.perf_counter() - t0))
        solves.append(res.twin_solves)
        missed += not res.reachable
    return times, solves, missed


def run_track(
    ik: TwinIK, axes: np.ndarray, positions: np.ndarray | None = None
) -> tuple[list[float], list[int], int]:
    times, solves, missed, prev = [], [], 0, None
    for k, a in enumerate(axes):
        p = None if positions is None else positions[k]
        t0 = time.perf_counter()
        res = ik.solve(a, p, warm_start=prev, raise_on_unreachable=False)
        times.append(1e3 * (time.perf_counter() - t0))
        solves.append(res.twin_solves)
        missed += not res.reachable
        prev = res
    return times[1:], solves[1:], missed  # the first solve of a track is a cold one


def main() -> None:
    robot = hp.Robot.prototype()
    twin = Twin(robot, gravity_mps2=(0.0, 0.0, 9.81))
    rng = np.random.default_rng(0)
    cold_axes = unit(rng.uniform(0.0, 1.5, 200), rng.uniform(-math.pi, math.pi, 200))
    t = np.linspace(0.0, 2.0 * math.pi, 600)
    track_axes = unit(0.6 + 0.3 * np.sin(3.0 * t), t)

    # warm-up: numba cache load of the twin kernels
    TwinIK(twin).solve(cold_axes[0])

    # the twin alone: a warm-started solve at a nearby command (the IK's unit of work)
    cc = hp.model("constant", robot)
    shapes = np.stack([np.full(600, 0.3), t], axis=-1)[:, None, :].repeat(2, axis=1)
    lengths = cc.tendon_lengths(shapes)
    prev = twin.solve(lengths_m=lengths[0])
    twin_ms = []
    for ell in lengths[1:]:
        t0 = time.perf_counter()
        prev = twin.solve(lengths_m=ell, warm_start=prev)
        twin_ms.append(1e3 * (time.perf_counter() - t0))

    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"numpy {np.__version__}, one thread")
    print(f"twin warm solve alone (600-step path): median {np.median(twin_ms):.3f} ms\n")
    print(f"{'case':<38} {'median':>8} {'p90':>8} {'max':>8}   {'twin solves':>11} "
          f"{'missed':>6}")
    print(f"{'':<38} {'(ms)':>8} {'(ms)':>8} {'(ms)':>8}   {'median/max':>11}")
    for redundancy in ("equal-split", "least-bending"):
        for pretension in (0.0, 1e-3):
            ik = TwinIK(twin, pretension_m=pretension, redundancy=redundancy)
            label = f"{redundancy}, pretension {pretension * 1e3:g} mm"
            for name, (ms, n, missed) in (
                ("cold", run_cold(ik, cold_axes)),
                ("track", run_track(ik, track_axes)),
            ):
                print(f"{name + ', ' + label:<38} {stats(ms)}   "
                      f"{int(np.median(n)):>5}/{max(n):<5} {missed:>6}")

    # a pose path the twin reaches exactly: its poses at commands along a CC path
    ik = TwinIK(twin, pretension_m=1e-3)
    s = np.linspace(0.0, 2.0 * math.pi, 300)
    path = np.stack(
        [np.stack([0.4 + 0.1 * np.sin(2 * s), s], -1), np.stack([0.5 + 0.0 * s, s + 0.5], -1)],
        axis=1,
    )
    bend = np.stack([path[..., 0] * np.cos(path[..., 1]), path[..., 0] * np.sin(path[..., 1])],
                    axis=-1)
    poses = twin.solve(lengths_m=ik.lengths(bend)).tip_pose
    ms, n, missed = run_track(ik, poses[:, :3, 2], poses[:, :3, 3])
    print(f"{'pose track, pretension 1 mm':<38} {stats(ms)}   "
          f"{int(np.median(n)):>5}/{max(n):<5} {missed:>6}")
    ms, n, missed = run_cold(ik, poses[::10, :3, 2], poses[::10, :3, 3])
    print(f"{'pose cold (30 of them), pretension 1 mm':<38} {stats(ms)}   "
          f"{int(np.median(n)):>5}/{max(n):<5} {missed:>6}")
    report(robot, twin, track_axes)


def report(robot: hp.Robot, twin: Twin, track_axes: np.ndarray) -> None:
    """What the IK commands (docs/twin_ik.md): gain, azimuth shift, tensions, smoothness."""
    ik = TwinIK(twin)
    print("\nequal-split commands, no pretension: |w| / tilt, azimuth of w - target azimuth, "
          "largest tension, largest tendon displacement")
    for alpha in (0.1, 0.6, 1.5, 2.5, math.pi):
        for phi in (0.0, math.pi / 6, math.pi / 2):
            if alpha == math.pi and phi > 0.0:
                continue  # straight up: the azimuth means nothing
            res = ik.solve(unit(np.array(alpha), np.array(phi)))
            w = res.bending_rad.sum(axis=0)
            shift = math.degrees(math.atan2(w[1], w[0]) - phi)
            disp = res.tendon_lengths_m - robot.straight_tendon_lengths_m
            print(f"  tilt {alpha:4.2f} azimuth {math.degrees(phi):4.0f} deg: |w|/tilt "
                  f"{np.linalg.norm(w) / alpha:.3f}, shift {shift:+6.2f} deg, "
                  f"T max {res.twin.tensions_n.max():5.0f} N, |dl| max "
                  f"{1e3 * np.abs(disp).max():5.1f} mm")
    print("\nlargest change of a commanded length between consecutive track solves")
    for redundancy in ("equal-split", "least-bending"):
        ikr, prev, lengths = TwinIK(twin, redundancy=redundancy), None, []
        for a in track_axes:
            prev = ikr.solve(a, warm_start=prev)
            lengths.append(prev.tendon_lengths_m)
        step = np.abs(np.diff(np.array(lengths), axis=0)).max(axis=1)
        print(f"  {redundancy:<14} median {1e3 * np.median(step):.3f} mm, "
              f"max {1e3 * step.max():.3f} mm")
    print("\nCC tip poses (random shapes, theta in [0.1, 1] per section) fitted on the twin")
    cc = hp.model("constant", robot)
    rng = np.random.default_rng(1)
    shapes = np.stack([rng.uniform(0.1, 1.0, (8, 2)), rng.uniform(-math.pi, math.pi, (8, 2))],
                      axis=-1)
    for pose in cc.tip_pose(shapes):
        res = ik.solve(pose[:3, 2], pose[:3, 3], raise_on_unreachable=False)
        print(f"  axis {math.degrees(res.axis_error_rad):6.3f} deg, position "
              f"{1e3 * res.position_error_m:6.2f} mm")


if __name__ == "__main__":
    main()
