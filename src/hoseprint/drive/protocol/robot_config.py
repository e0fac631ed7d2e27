"""A robot file's ``[drive]`` table as the board's ``CONFIG`` (``docs/protocol.md``): the
per-tendon limits and gains, the safety block (``docs/safety.md``) and the platform block,
in the board's units, and their CRC (``HELLO_REPLY.config_crc``)."""

from __future__ import annotations

import math

from hoseprint.drive.mapping import DriveMap, PlatformMap
from hoseprint.drive.protocol.messages import Config, PlatformConfig, SafetyConfig
from hoseprint.drive.protocol.wire import MAX_TENDONS, ProtocolError, check_field
from hoseprint.robot import Robot

__all__ = ["config_crc", "config_from_robot", "platform_config", "safety_config"]


def _q16(name: str, v: float) -> int:
    q = round(v * 65536.0)
    return check_field(f"[drive] {name} (Q16.16)", q, 0, 0x7FFFFFFF)


def config_from_robot(robot: Robot) -> Config:
    """The ``CONFIG`` payload of ``robot``'s ``[drive]`` table (``docs/protocol.md``), with the
    platform block when the robot file has ``[drive.platform]``.

    Travel limits are the inward-rounded counts of :class:`~hoseprint.drive.mapping.DriveMap`,
    speeds and accelerations rounded down to whole counts/s and counts/s², gains rounded to
    Q16.16, pressures to whole millibar, the signal-loss current to whole µA.
    """
    if robot.n_tendons > MAX_TENDONS:
        raise ProtocolError(
            f"the protocol carries at most {MAX_TENDONS} tendons, the robot has {robot.n_tendons}"
        )
    m = DriveMap.from_robot(robot)
    d = robot.drive
    n = robot.n_tendons
    if m.platform is not None and n > MAX_TENDONS - 1:
        raise ProtocolError(
            f"with the platform axis the CONFIG payload carries at most {MAX_TENDONS - 1} "
            f"tendons (200 bytes), the robot has {n}")
    return Config(
        min_counts=tuple(int(c) for c in m.min_counts),
        max_counts=tuple(int(c) for c in m.max_counts),
        max_speed_cps=(m.max_speed_cps,) * n,
        max_accel_cps2=(m.max_accel_cps2,) * n,
        kp_q16=_q16("kp_permille_per_count", d.kp_permille_per_count),
        ki_q16=_q16("ki_permille_per_count_s", d.ki_permille_per_count_s),
        kd_q16=_q16("kd_permille_s_per_count", d.kd_permille_s_per_count),
        output_limit_permille=d.output_limit_permille,
        control_hz=d.control_hz,
        watchdog_ms=d.watchdog_ms,
        pressure_full_scale_mbar=round(d.pressure_full_scale_bar * 1000.0),
        over_pressure_mbar=round(d.over_pressure_bar * 1000.0),
        runaway_mbar_per_s=round(d.pressure_runaway_bar_per_s * 1000.0),
        signal_loss_ua=round(d.signal_loss_mA * 1000.0),
        platform=None if m.platform is None else platform_config(m.platform),
        safety=safety_config(robot, m),
    )


def _counts(key: str, metres: float, per_count: float, hi: int, round_up: bool = False) -> int:
    """A length of ``[drive] key`` in whole counts (rounded to the nearest, or up), within
    ``[1, hi]``: a :class:`ProtocolError` naming the key otherwise."""
    c = math.ceil(metres / per_count - 1e-9) if round_up else round(metres / per_count)
    if not 1 <= c <= hi:
        raise ProtocolError(
            f"[drive] {key} {metres:g} m is {c} counts of {per_count * 1e6:.4g} µm; the board "
            f"takes 1 … {hi} counts ({per_count:.4g} … {hi * per_count:.4g} m)")
    return c


def safety_config(robot: Robot, m: DriveMap | None = None) -> SafetyConfig:
    """The ``CONFIG`` safety block of ``robot``'s ``[drive]`` table (``docs/protocol.md``):
    lengths in whole counts (nearest; the encoder's rate limit rounded up, per ms), times in
    ms, tensions in whole N.

    Raises
    ------
    ProtocolError
        A value the board's fields cannot carry, naming the key, the value and the range.
    """
    m = m or DriveMap.from_robot(robot)
    d = robot.drive
    mpc = m.metres_per_count
    # the tension a motor holds still at full duty: the stall torque through the gearbox
    # onto the capstan (the board's estimate is the duty times it); the limit reported, by
    # default what the motors hold at the hold output limit (what the planner warns against)
    full = round(d.motor_stall_torque_Nm * d.gear_ratio / d.capstan_radius_m)
    limit = round(d.hold_tension_N if d.tension_limit_N is None else d.tension_limit_N)
    for key, v in (("the tension at full duty (motor_stall_torque_Nm · gear_ratio / "
                    "capstan_radius_m)", full), ("tension_limit_N", limit)):
        if not 1 <= v <= 0xFFFF:
            raise ProtocolError(f"[drive] {key} is {v} N; the board carries 1 … 65535 N")
    nm = round(mpc * 1e9)
    flow = round(d.pump_full_flow_lpm * 10.0)
    if not 1 <= flow <= 0xFFFF:
        raise ProtocolError(f"[drive] pump_full_flow_lpm {d.pump_full_flow_lpm:g} must be "
                            f"0.1 … 6553.5 L/min on the wire")
    return SafetyConfig(
        counts_per_rev=check_field("[drive] encoder_counts_per_rev", d.encoder_counts_per_rev, 1,
                                    0xFFFFFFFF),
        turn_bits=check_field("[drive] encoder_turn_bits", d.encoder_turn_bits, 0, 0xFF),
        flags=SafetyConfig.HAUL_UP if d.encoder_direction == -1 else 0,
        nm_per_count=check_field("[drive] the length of a count (nm)", nm, 1, 0xFFFFFFFF),
        pump_full_flow_dlpm=flow,
        hold_limit_permille=d.hold_limit_permille,
        following_counts=_counts("following_error_m", d.following_error_m, mpc, 0xFFFF),
        following_ms=d.following_error_ms,
        stall_counts=_counts("stall_m", d.stall_m, mpc, 0x7FFF),
        stall_ms=d.stall_ms,
        runaway_counts=_counts("runaway_m", d.runaway_m, mpc, 0x7FFE),
        encoder_step_counts=_counts("encoder_max_speed_mps", d.encoder_max_speed_mps / 1000.0,
                                    mpc, 0xFFFF, round_up=True),
        encoder_bad_reads=d.encoder_bad_reads,
        tension_full_n=full,
        tension_limit_n=limit,
    )


def platform_config(p: PlatformMap) -> PlatformConfig:
    """The ``CONFIG`` platform block of a platform map (steps, steps/s, steps/s², µs)."""
    return PlatformConfig(
        flags=(PlatformConfig.SWITCH_AT_MAX if p.switch_at_max else 0)
        | (PlatformConfig.INVERT_DIR if p.invert_direction else 0),
        min_steps=p.min_steps, max_steps=p.max_steps, home_steps=p.home_steps,
        max_speed_sps=p.max_speed_sps, max_accel_sps2=p.max_accel_sps2,
        homing_speed_sps=p.homing_speed_sps, pulse_us=p.pulse_us,
    )


def config_crc(robot: Robot) -> int:
    """CRC-32 of ``robot``'s ``CONFIG`` payload (compare with ``HelloReply.config_crc``)."""
    return config_from_robot(robot).crc32
