"""Short programs for the runner's tests: a slow circle of the tip in shape space, in
layers with the platform stepping up, written with the program writer (not the planner, so
that the runner is tested independently of it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hoseprint.frames import R_WB
from hoseprint.models import model
from hoseprint.plan.pipeline.programfile import Program, write_program
from hoseprint.robot import Robot


def circle_program(path: Path, robot: Robot, seconds: float = 2.0, rate_hz: float = 50.0,
                   layers: int = 2, theta_rad: float = 0.05, flow_lpm: float = 10.0,
                   platform_step_m: float = 0.01, ramp_rows: int = 0) -> Program:
    """``seconds`` of set-points at ``rate_hz``: the last section's θ ramps in to
    ``theta_rad`` over the first quarter and φ turns once per layer; printing (at
    ``flow_lpm``) after the ramp; the platform z steps by ``platform_step_m`` per layer, or,
    with ``ramp_rows``, rises to it over the layer's first ``ramp_rows`` rows, not printing
    (as the planner times a layer change)."""
    m = round(seconds * rate_hz) + 1
    t = np.arange(m) / rate_hz
    k = robot.n_sections
    u = t / t[-1]
    ramp = np.clip(u / 0.25, 0.0, 1.0)
    ramp = ramp * ramp * (3 - 2 * ramp)  # smooth start: a gentle acceleration
    layer = np.minimum((u * layers).astype(np.int64), layers - 1)
    shape = np.zeros((m, k, 2))
    shape[:, -1, 0] = theta_rad * ramp
    shape[:, -1, 1] = 2 * np.pi * layers * u * u  # smooth in φ as well
    mdl = model("constant", robot)
    lengths = mdl.tendon_lengths(shape)
    tip = mdl.tip_pose(shape)[:, :3, 3]
    platform = np.zeros((m, 3))
    platform[:, 2] = 1.0 + platform_step_m * layer
    printing = ramp >= 1.0
    for k in range(1, layers) if ramp_rows else ():
        first = int(np.flatnonzero(layer == k)[0])
        rows = np.arange(first, min(m, first + ramp_rows))
        platform[rows, 2] = 1.0 + platform_step_m * (k - 1 + (rows - first + 1) / ramp_rows)
        printing[rows] = False
    nozzle = platform + tip @ R_WB.T
    prog = Program(t_s=t, shape=shape, tendon_lengths_m=lengths, nozzle_w=nozzle,
                   platform_w=platform, flow_lpm=np.where(printing, flow_lpm, 0.0),
                   printing=printing, layer=layer, speed_mps=np.zeros(m),
                   axes=np.zeros((m, 0)), axis_names=(),
                   meta={"robot": robot.name, "model": "constant", "mount": "gantry",
                         "rate_hz": f"{rate_hz:g}"})
    write_program(prog, path)
    return prog


def platform_ramp_program(path: Path, robot: Robot, seconds: float = 4.0, rate_hz: float = 50.0,
                          z0_m: float = 1.41, speed_mps: float = 0.025,
                          accel_mps2: float = 0.08, theta_rad: float = 0.05) -> Program:
    """``seconds`` of set-points at ``rate_hz`` for a robot with ``[drive.platform]``: the
    platform rises from ``z0_m`` at ``speed_mps`` (reached at ``accel_mps2``: the axis' full
    speed, its step generator busiest) while the tip circles as in :func:`circle_program`,
    printing throughout after the first second."""
    m = round(seconds * rate_hz) + 1
    t = np.arange(m) / rate_hz
    t_up = speed_mps / accel_mps2
    z = np.where(t < t_up, 0.5 * accel_mps2 * t * t,
                 0.5 * accel_mps2 * t_up * t_up + speed_mps * (t - t_up)) + z0_m
    k = robot.n_sections
    u = t / t[-1]
    ramp = np.clip(u / 0.25, 0.0, 1.0)
    ramp = ramp * ramp * (3 - 2 * ramp)
    shape = np.zeros((m, k, 2))
    shape[:, -1, 0] = theta_rad * ramp
    shape[:, -1, 1] = 2 * np.pi * u * u
    mdl = model("constant", robot)
    lengths = mdl.tendon_lengths(shape)
    tip = mdl.tip_pose(shape)[:, :3, 3]
    platform = np.zeros((m, 3))
    platform[:, 2] = z
    printing = t >= 1.0
    prog = Program(t_s=t, shape=shape, tendon_lengths_m=lengths, nozzle_w=platform + tip @ R_WB.T,
                   platform_w=platform, flow_lpm=np.where(printing, 10.0, 0.0),
                   printing=printing, layer=np.zeros(m, dtype=np.int64), speed_mps=np.zeros(m),
                   axes=np.zeros((m, 0)), axis_names=(),
                   meta={"robot": robot.name, "model": "constant", "mount": "vertical-axis",
                         "rate_hz": f"{rate_hz:g}"})
    write_program(prog, path)
    return prog
