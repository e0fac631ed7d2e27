"""Robot description: sections, tendons, collars, masses and drive.

The description is a set of frozen dataclasses loaded from (and written back to) the TOML
format of ``docs/robot.md``. Every value is SI except where the key names another unit
(``_deg``, ``_rpm``, the drive's ``_bar``, ``_mA``, ``_ms``, ``_hz``, ``_permille``).
:meth:`Robot.prototype` is the paper's two-section, six-tendon hose; values the paper does
not publish are marked *assumed* below and in ``docs/robot.md``.

Tendons are numbered in section order: the tendons listed in section 1's
``tendon_angles_deg`` come first (ending at section 1's end), then section 2's, and so on.
A tendon runs from the drive through every section up to the one where it ends, at the same
azimuth in every section frame (the no-torsion convention of ``docs/conventions.md``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hoseprint import _checks
from hoseprint._toml import check_keys, read_toml
from hoseprint._types import F64
from hoseprint.errors import RobotFileError
from hoseprint.hose import Hose, HoseError
from hoseprint.robot_platform import (
    _PLATFORM_KEYS,
    _PLATFORM_OPTIONAL,
    PLATFORM_SWITCH_ENDS,
    Platform,
)

__all__ = ["ENCODER_KINDS", "PLATFORM_SWITCH_ENDS", "Drive", "Hose", "Platform", "Robot",
           "RobotFileError", "Section", "TendonSpec"]


_E = RobotFileError

#: The check of each section number (the angles and the offsets' bound are checked apart).
_SECTION_NUMBERS: tuple[tuple[str, Callable[..., float]], ...] = (
    ("length_m", _checks.positive),
    ("tendon_offset_m", _checks.positive),
    ("bending_stiffness_Nm2", _checks.positive),
    ("torsional_stiffness_Nm2", _checks.positive),
    ("mass_per_length_kg_m", _checks.nonnegative),
    ("collar_mass_kg", _checks.nonnegative),
    ("curvature_exponent", _checks.nonnegative),
    ("actuator_gain", _checks.positive),
    ("effective_offset_m", _checks.positive),
)


def _where(context: str, key: str) -> str:
    return f"{context}: {key}" if context else key


def _validate_section(values: dict[str, Any], context: str) -> None:
    """Check every section field; raise :class:`RobotFileError` naming ``context`` and the key."""
    get = values.get  # optional keys read as None
    angles = get("tendon_angles_deg")
    if not isinstance(angles, (tuple, list)) or len(angles) < 3:
        shown = list(angles) if isinstance(angles, tuple) else angles
        raise RobotFileError(
            f"{_where(context, 'tendon_angles_deg')} must list at least 3 azimuths, "
            f"got {shown!r}"
        )
    wrapped = [
        _checks.number(_where(context, f"tendon_angles_deg[{i}]"), a, error=_E) % 360.0
        for i, a in enumerate(angles)
    ]
    for i in range(len(wrapped)):
        for j in range(i):
            gap = abs(wrapped[i] - wrapped[j])
            if min(gap, 360.0 - gap) < 1e-9:
                raise RobotFileError(
                    f"{_where(context, 'tendon_angles_deg')} must be distinct modulo "
                    f"360°, got {angles[j]!r} and {angles[i]!r} in {list(angles)!r}"
                )
    num = {}
    for key, check in _SECTION_NUMBERS:
        if key in _SECTION_OPTIONAL and get(key) is None:
            continue
        num[key] = check(_where(context, key), get(key), error=_E)
    _checks.integer(_where(context, "collars"), get("collars"), 1, error=_E)
    for key in ("tendon_offset_m", "effective_offset_m"):
        if key in num and num[key] >= num["length_m"]:
            raise RobotFileError(
                f"{_where(context, key)} must be smaller than length_m "
                f"({num['length_m']!r}), got {num[key]!r}"
            )


_SECTION_OPTIONAL = ("curvature_exponent", "actuator_gain", "effective_offset_m")


@dataclass(frozen=True)
class Section:
    """One continuum section of the hose, base to tip.

    Parameters
    ----------
    length_m
        Backbone arc length of the section, m (inextensible).
    tendon_offset_m
        Distance from the backbone axis to the tendons routed through this section, m (the
        paper's "half the section thickness" ``d``). Must be smaller than ``length_m``.
    tendon_angles_deg
        Azimuths, in degrees about the section's base ``z`` from its base ``x``, of the tendons
        that *end* at this section's end (at least 3, all distinct modulo 360°).
    bending_stiffness_Nm2
        Flexural rigidity ``EI``, N·m².
    torsional_stiffness_Nm2
        Torsional rigidity ``GJ``, N·m².
    mass_per_length_kg_m
        Mass of the (empty) hose per unit length, kg/m.
    collars
        Number of tendon collars, evenly spaced, the last one at the section end.
    collar_mass_kg
        Mass of one collar with its bearings, kg.
    curvature_exponent, actuator_gain, effective_offset_m
        Optional parameters of the ``"calibrated"`` kinematic model (curvature ∝ sⁿ, gain g on
        the tendon displacement, effective offset); ``None`` when not calibrated.
    """

    length_m: float
    tendon_offset_m: float
    tendon_angles_deg: tuple[float, ...]
    bending_stiffness_Nm2: float
    torsional_stiffness_Nm2: float
    mass_per_length_kg_m: float
    collars: int
    collar_mass_kg: float
    curvature_exponent: float | None = None
    actuator_gain: float | None = None
    effective_offset_m: float | None = None

    def __post_init__(self) -> None:
        _validate_section({f.name: getattr(self, f.name) for f in fields(self)}, "section")
        object.__setattr__(
            self, "tendon_angles_deg", tuple(float(a) for a in self.tendon_angles_deg)
        )

    @property
    def tendon_angles_rad(self) -> F64:
        """Azimuths of the tendons ending at this section, rad, shape ``(n,)``."""
        return np.deg2rad(np.asarray(self.tendon_angles_deg, dtype=np.float64))

    @property
    def collar_positions_m(self) -> F64:
        """Arc length of each collar from the section base, m, shape ``(collars,)``."""
        return self.length_m * np.arange(1, self.collars + 1) / self.collars


@dataclass(frozen=True)
class TendonSpec:
    """The tendon cables (one spec for all).

    Parameters
    ----------
    stiffness_N
        Axial stiffness ``EA`` of the cable, N (strain = tension / EA).
    """

    stiffness_N: float

    def __post_init__(self) -> None:
        _checks.positive(_where("tendon", "stiffness_N"), self.stiffness_N, error=_E)


#: Encoder kinds the drive knows (the firmware's board layer reads them).
ENCODER_KINDS = ("amt22",)


@dataclass(frozen=True)
class Drive:
    """Tendon drive: motor, gearbox, capstan, encoder, limits, controller and pump safety.

    One drive per tendon, all alike; only ``zero_counts`` is per tendon. The first seven
    fields are required in a robot file; the others are optional with the defaults below (a
    file that omits them loads unchanged, and :meth:`Robot.to_dict` omits a value equal to
    its default). The mapping that uses them is :mod:`hoseprint.drive.mapping`
    (``docs/hardware.md``); the board receives them in the ``CONFIG`` frame
    (``docs/protocol.md``).

    Parameters
    ----------
    capstan_radius_m
        Effective winding radius of the capstan, m.
    gear_ratio
        Motor revolutions per capstan revolution.
    encoder_counts_per_rev
        Counts of the absolute encoder per capstan-shaft revolution (the encoder sits on the
        capstan shaft, after the gearbox; an AMT22 gives 2^12 or 2^14).
    motor_speed_rpm
        Motor no-load speed, rev/min.
    travel_min_m, travel_max_m
        Allowed tendon displacement from its straight-hose length, m (negative: hauled in).
    max_accel_mps2
        Largest tendon acceleration the drive may be commanded, m/s².
    encoder_kind
        The absolute encoder's kind, one of :data:`ENCODER_KINDS` (default ``"amt22"``: an
        AMT22-class multi-turn encoder read over SPI).
    encoder_turn_bits
        Bits of the encoder's turn counter (default 14; 0 for a single-turn encoder). The
        counts run over ``[0, encoder_counts_per_rev · 2^encoder_turn_bits)``, at most 2^31.
    encoder_direction
        +1 (default): the counts grow when the tendon is paid out (lengthens); -1: they grow
        when it is hauled in.
    zero_counts
        Per tendon (paper order), the absolute counts at the straight, pretensioned hose, as
        written by zeroing (``hoseprint.drive.mapping.zero``). ``None`` (default): not zeroed,
        and the straight length maps to the middle of the encoder's range (:attr:`zeroed`
        tells; a real hose is zeroed before it moves).
    kp_permille_per_count, ki_permille_per_count_s, kd_permille_s_per_count
        Board PID gains on the error ``target − encoder`` in counts: motor duty in per mille
        per count, per count·s and per count/s (defaults 10.0, 10.0, 0.0; assumed, to be tuned
        on the rig). Each in ``[0, 32768)`` (sent as Q16.16).
    motor_stall_torque_Nm
        The motor's stall torque at full voltage, N·m, motor shaft (default 3.0; assumed: the
        paper gives speed and ratio only). With the gear ratio, the capstan radius and the
        hold output limit it sets the tension a motor can hold (:attr:`hold_tension_N`),
        which the twin's planning checks; the sim plant uses it at the duty in force.
    output_limit_permille
        Largest motor duty, 1 … 1000 ‰ (default 1000).
    control_hz
        Position-loop rate, 1000 … 65535 Hz (default 1000).
    watchdog_ms
        No valid frame for this long stops the motors and the pump, 1 … 65535 ms (default
        200).
    pressure_full_scale_bar
        Pressure transducer range: 4 mA = 0 bar, 20 mA = full scale, bar (default 25.0;
        assumed), at most 65.535 bar.
    over_pressure_bar
        Line pressure that stops the pump, bar, at most the full scale (default 15.0: the
        paper's pump maximum).
    pressure_runaway_bar_per_s
        A pressure rise faster than this stops the pump, bar/s, at most 65.535 (default 5.0;
        assumed).
    signal_loss_mA
        A loop current below this is a lost sensor signal, mA, in ``(0, 4)`` (default 3.6, the
        NAMUR NE 43 limit).
    platform
        The motorised vertical platform axis (``[drive.platform]``, :class:`Platform`), or
        ``None`` (default): the paper's manual platform, no axis.
    pump_full_flow_lpm
        The pump's flow at 1000 ‰ speed, L/min (default 50: the sim's ``PumpModel`` q_max of
        3 m³/h; set it from the real pump's curve). ``DriveMap.pump_permille`` maps a
        program's ``flow_lpm`` through it.
    hold_output_limit_permille
        Largest motor duty while the board holds (idle, paused, stopped by a fault that
        holds), 1 … ``output_limit_permille`` ‰; ``None`` (default): the output limit. A DC
        motor held still draws its current in proportion: the motors' continuous rating. It
        sets :attr:`hold_tension_N`, what the planner warns against.
    following_error_m, following_error_ms
        A tendon whose ``|target − encoder|`` stays over ``following_error_m`` (m, default
        0.02) for ``following_error_ms`` (default 500) latches ``FOLLOWING``: the motors are
        de-energised (``docs/safety.md``).
    stall_m, stall_ms
        A motor whose output is saturated while its tendon moves less than ``stall_m`` (m,
        default 0.0005) for ``stall_ms`` (default 300) latches ``STALL``.
    runaway_m
        A tendon that moves this far (m, default 0.01) against the drive of its motor (an
        inverted motor, a load the motor cannot hold) latches ``RUNAWAY``.
    encoder_max_speed_mps
        The encoder's rate limit, m/s of tendon (default 0.5, three times the motors' speed):
        a read that moved further from the last good one than this allows is a bad read.
    encoder_bad_reads
        Bad encoder reads in a row that latch ``ENCODER`` (default 3, 1 … 255).
    tension_limit_N
        The tension estimate (the duty times the motor's stall torque through the gearbox
        onto the capstan) the board reports as over the limit (``STATUS`` flag ``TENSION``),
        N; ``None`` (default): :attr:`hold_tension_N`, what the planner's warning uses.
    """

    capstan_radius_m: float
    gear_ratio: float
    encoder_counts_per_rev: int
    motor_speed_rpm: float
    travel_min_m: float
    travel_max_m: float
    max_accel_mps2: float
    encoder_kind: str = "amt22"
    encoder_turn_bits: int = 14
    encoder_direction: int = 1
    zero_counts: tuple[int, ...] | None = None
    kp_permille_per_count: float = 10.0
    ki_permille_per_count_s: float = 10.0
    kd_permille_s_per_count: float = 0.0
    motor_stall_torque_Nm: float = 3.0
    output_limit_permille: int = 1000
    control_hz: int = 1000
    watchdog_ms: int = 200
    pressure_full_scale_bar: float = 25.0
    over_pressure_bar: float = 15.0
    pressure_runaway_bar_per_s: float = 5.0
    signal_loss_mA: float = 3.6
    platform: Platform | None = None
    pump_full_flow_lpm: float = 50.0
    hold_output_limit_permille: int | None = None
    following_error_m: float = 0.02
    following_error_ms: int = 500
    stall_m: float = 0.0005
    stall_ms: int = 300
    runaway_m: float = 0.01
    encoder_max_speed_mps: float = 0.5
    encoder_bad_reads: int = 3
    tension_limit_N: float | None = None

    def __post_init__(self) -> None:
        def at(key: str) -> str:
            return _where("drive", key)

        if self.platform is not None and not isinstance(self.platform, Platform):
            raise RobotFileError(f"drive: platform must be a Platform or None, got "
                                 f"{self.platform!r}")

        _checks.positive(at("capstan_radius_m"), self.capstan_radius_m, error=_E)
        _checks.positive(at("gear_ratio"), self.gear_ratio, error=_E)
        _checks.integer(at("encoder_counts_per_rev"), self.encoder_counts_per_rev, 1, error=_E)
        _checks.positive(at("motor_speed_rpm"), self.motor_speed_rpm, error=_E)
        lo = _checks.number(at("travel_min_m"), self.travel_min_m, error=_E)
        hi = _checks.number(at("travel_max_m"), self.travel_max_m, error=_E)
        if not lo < 0.0 < hi:
            raise RobotFileError(
                f"drive: travel_min_m < 0 < travel_max_m is required, got "
                f"travel_min_m={lo!r}, travel_max_m={hi!r}"
            )
        _checks.positive(at("max_accel_mps2"), self.max_accel_mps2, error=_E)
        # the encoder
        _checks.one_of(at("encoder_kind"), self.encoder_kind, ENCODER_KINDS, error=_E)
        _checks.integer(at("encoder_turn_bits"), self.encoder_turn_bits, 0, error=_E)
        if self.encoder_counts_range > 2**31:
            raise RobotFileError(
                f"drive: encoder_counts_per_rev · 2^encoder_turn_bits must be <= 2^31 (the "
                f"counts are i32 on the wire), got {self.encoder_counts_per_rev} · "
                f"2^{self.encoder_turn_bits} = {self.encoder_counts_range}"
            )
        _checks.sign(at("encoder_direction"), self.encoder_direction, error=RobotFileError)
        if self.zero_counts is not None:
            zeros = self.zero_counts
            if not isinstance(zeros, (tuple, list)) or not zeros:
                raise RobotFileError(
                    f"drive: zero_counts must be a list of integer counts (one per tendon), "
                    f"got {zeros!r}"
                )
            top = self.encoder_counts_range - 1
            for i, z in enumerate(zeros):
                name = at(f"zero_counts[{i}] (tendon {i + 1})")
                _checks.integer(name, z, 0, error=_E)
                if z > top:
                    raise RobotFileError(
                        f"{name} must be in [0, {top}] (the encoder's counts), got {z!r}"
                    )
            object.__setattr__(self, "zero_counts", tuple(int(z) for z in zeros))
        # the board's controller
        for key in ("kp_permille_per_count", "ki_permille_per_count_s",
                    "kd_permille_s_per_count"):
            v = _checks.in_range(at(key), getattr(self, key), 0.0, 32768.0, high_open=True,
                                 error=_E)
            object.__setattr__(self, key, v)
        object.__setattr__(self, "motor_stall_torque_Nm", _checks.positive(
            at("motor_stall_torque_Nm"), self.motor_stall_torque_Nm, error=_E))
        for key, low, high in (("output_limit_permille", 1, 1000), ("control_hz", 1000, 65535),
                               ("watchdog_ms", 1, 65535)):
            v = _checks.integer(at(key), getattr(self, key), low, error=_E)
            if v > high:
                raise RobotFileError(f"{at(key)} must be an integer in [{low}, {high}], got {v!r}")
        # the pump's pressure safety
        fs = _checks.in_range(at("pressure_full_scale_bar"), self.pressure_full_scale_bar,
                              0.0, 65.535, low_open=True, unit="bar", error=_E)
        over = _checks.in_range(at("over_pressure_bar"), self.over_pressure_bar, 0.0, fs,
                                low_open=True, unit="bar", error=_E)
        rate = _checks.in_range(at("pressure_runaway_bar_per_s"),
                                self.pressure_runaway_bar_per_s, 0.0, 65.535, low_open=True,
                                unit="bar/s", error=_E)
        loss = _checks.in_range(at("signal_loss_mA"), self.signal_loss_mA, 0.0, 4.0,
                                low_open=True, high_open=True, unit="mA", error=_E)
        for key, v in (("pressure_full_scale_bar", fs), ("over_pressure_bar", over),
                       ("pressure_runaway_bar_per_s", rate), ("signal_loss_mA", loss)):
            object.__setattr__(self, key, v)
        object.__setattr__(self, "pump_full_flow_lpm", _checks.positive(
            at("pump_full_flow_lpm"), self.pump_full_flow_lpm, error=_E))
        self._check_safety(at)

    def _check_safety(self, at: Callable[[str], str]) -> None:
        """The board's detectors and hold (docs/safety.md): each key checked and named."""
        if self.hold_output_limit_permille is not None:
            _checks.integer(at("hold_output_limit_permille"), self.hold_output_limit_permille,
                            1, self.output_limit_permille, error=_E)
        for key in ("following_error_m", "stall_m", "runaway_m", "encoder_max_speed_mps"):
            object.__setattr__(self, key, _checks.positive(at(key), getattr(self, key), error=_E))
        for key, hi in (("following_error_ms", 65535), ("stall_ms", 65535),
                        ("encoder_bad_reads", 255)):
            _checks.integer(at(key), getattr(self, key), 1, hi, error=_E)
        if self.tension_limit_N is not None:
            object.__setattr__(self, "tension_limit_N", _checks.positive(
                at("tension_limit_N"), self.tension_limit_N, error=_E))

    @property
    def max_tendon_speed_mps(self) -> float:
        """Largest tendon speed, m/s: motor speed through the gearbox onto the capstan."""
        return self.motor_speed_rpm / 60.0 / self.gear_ratio * 2.0 * math.pi * self.capstan_radius_m

    @property
    def hold_limit_permille(self) -> int:
        """The largest duty while the board holds (idle, paused, stopped by a fault that
        holds), ‰: ``hold_output_limit_permille``, or the output limit when it is unset."""
        return (self.output_limit_permille if self.hold_output_limit_permille is None
                else self.hold_output_limit_permille)

    @property
    def hold_tension_N(self) -> float:
        """Largest tendon tension a motor can hold still while the board holds, N: the stall
        torque at the hold output limit (:attr:`hold_limit_permille`) through the gearbox
        (taken as lossless) onto the capstan. A pose the planner passes must be one the
        board can keep when it pauses or a fault stops it along the path, so this, not the
        output limit of a running job, is what the planner warns against and the board's
        ``TENSION`` flag reports by default (``docs/safety.md``)."""
        return (self.motor_stall_torque_Nm * self.hold_limit_permille / 1000.0
                * self.gear_ratio / self.capstan_radius_m)

    @property
    def metres_per_count(self) -> float:
        """Tendon length per encoder count, m."""
        return 2.0 * math.pi * self.capstan_radius_m / self.encoder_counts_per_rev

    @property
    def encoder_counts_range(self) -> int:
        """Number of distinct absolute counts: ``encoder_counts_per_rev · 2^encoder_turn_bits``."""
        return int(self.encoder_counts_per_rev) << int(self.encoder_turn_bits)

    @property
    def zeroed(self) -> bool:
        """True when the robot file records measured ``zero_counts``."""
        return self.zero_counts is not None

    def zero_counts_for(self, n_tendons: int) -> tuple[int, ...]:
        """The zero counts of ``n_tendons`` tendons: ``zero_counts``, or mid-range when unset."""
        if self.zero_counts is None:
            return (self.encoder_counts_range // 2,) * n_tendons
        return self.zero_counts


_SECTION_KEYS = tuple(f.name for f in fields(Section))
_TENDON_KEYS = tuple(f.name for f in fields(TendonSpec))
_DRIVE_KEYS = tuple(f.name for f in fields(Drive))
#: Drive keys a robot file may omit, with their defaults (docs/robot.md).
_DRIVE_DEFAULTS = {f.name: f.default for f in fields(Drive) if f.name not in _DRIVE_KEYS[:7]}
_HOSE_KEYS = tuple(f.name for f in fields(Hose))
_TOP_KEYS = ("name", "tip_mass_kg", "section", "tendon", "drive", "hose")


#: Unknown and missing keys of a table, named (``_toml.check_keys``).
_check_keys = partial(check_keys, error=RobotFileError)


@dataclass(frozen=True)
class Robot:
    """A tendon-actuated continuum hose: sections base to tip, tendons, tip mass and drive.

    Parameters
    ----------
    name
        Human-readable name.
    sections
        The sections, base (at the drive) to tip (at the nozzle).
    tip_mass_kg
        Mass of the metal end and nozzle at the tip of the last section, kg.
    tendon
        Cable properties.
    drive
        Drive properties (the same for every tendon).
    hose
        The hose's bore, outer diameter and damping (:class:`Hose`; default: its defaults).

    Examples
    --------
    >>> robot = Robot.prototype()
    >>> robot.n_sections, robot.n_tendons
    (2, 6)
    >>> robot.tendon_angles_deg
    (0.0, 120.0, 240.0, 60.0, 180.0, 300.0)
    """

    name: str
    sections: tuple[Section, ...]
    tip_mass_kg: float
    tendon: TendonSpec
    drive: Drive
    hose: Hose = field(default_factory=Hose)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise RobotFileError(f"name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.sections, tuple):
            object.__setattr__(self, "sections", tuple(self.sections))
        if len(self.sections) < 1:
            raise RobotFileError("section: at least one [[section]] is required, got 0")
        for k, sec in enumerate(self.sections):
            if not isinstance(sec, Section):
                raise RobotFileError(f"section {k + 1} must be a Section, got {sec!r}")
        _checks.nonnegative(_where("", "tip_mass_kg"), self.tip_mass_kg, error=_E)
        if not isinstance(self.tendon, TendonSpec):
            raise RobotFileError(f"tendon must be a TendonSpec, got {self.tendon!r}")
        if not isinstance(self.drive, Drive):
            raise RobotFileError(f"drive must be a Drive, got {self.drive!r}")
        if not isinstance(self.hose, Hose):
            raise RobotFileError(f"hose must be a Hose, got {self.hose!r}")
        zeros = self.drive.zero_counts
        if zeros is not None and len(zeros) != self.n_tendons:
            raise RobotFileError(
                f"drive: zero_counts must list one count per tendon ({self.n_tendons}), got "
                f"{len(zeros)}: {list(zeros)!r}"
            )

    # -- derived quantities -------------------------------------------------------------
    @property
    def n_sections(self) -> int:
        """Number of sections."""
        return len(self.sections)

    @property
    def n_tendons(self) -> int:
        """Number of tendons over all sections."""
        return sum(len(s.tendon_angles_deg) for s in self.sections)

    @property
    def tendon_angles_deg(self) -> tuple[float, ...]:
        """Azimuth of every tendon in paper order, degrees."""
        return tuple(float(a) for s in self.sections for a in s.tendon_angles_deg)

    @property
    def tendon_angles_rad(self) -> F64:
        """Azimuth of every tendon in paper order, rad, shape ``(n_tendons,)``."""
        return np.deg2rad(np.asarray(self.tendon_angles_deg, dtype=np.float64))

    @property
    def tendon_end_section(self) -> NDArray[np.intp]:
        """Index (0-based) of the section at whose end each tendon ends, ``(n_tendons,)``."""
        return np.repeat(
            np.arange(self.n_sections), [len(s.tendon_angles_deg) for s in self.sections]
        )

    @property
    def routing(self) -> NDArray[np.bool_]:
        """``routing[i, k]`` is True when tendon ``i`` runs through section ``k``."""
        return self.tendon_end_section[:, None] >= np.arange(self.n_sections)[None, :]

    @property
    def lengths_m(self) -> F64:
        """Section lengths, m, shape ``(n_sections,)``."""
        return np.array([s.length_m for s in self.sections], dtype=np.float64)

    @property
    def offsets_m(self) -> F64:
        """Tendon offsets ``d`` per section, m, shape ``(n_sections,)``."""
        return np.array([s.tendon_offset_m for s in self.sections], dtype=np.float64)

    @property
    def total_length_m(self) -> float:
        """Backbone length from the base to the tip, m."""
        return float(sum(s.length_m for s in self.sections))

    @property
    def straight_tendon_lengths_m(self) -> F64:
        """Length of each tendon along the straight hose, m, shape ``(n_tendons,)``."""
        return self.routing.astype(np.float64) @ self.lengths_m

    def with_sections(self, **changes: Any) -> Robot:
        """Return a copy with the given :class:`Section` fields changed in every section."""
        return replace(self, sections=tuple(replace(s, **changes) for s in self.sections))

    # -- construction -------------------------------------------------------------------
    @classmethod
    def prototype(cls) -> Robot:
        """The paper's prototype: 2 × 0.7 m sections, 6 tendons, 5 collars per section.

        Published: section count and length, tendon layout (120°, distal +60°), five collars
        per section, 5300 rpm motors with 100:1 gearboxes. Assumed (not in the paper; see
        ``docs/robot.md``): tendon offset 0.055 m (OD/2 + bearing offset), EI = 250 N·m²
        (inside the 80–600 N·m² span of vendor-based estimates, to be identified), GJ, the
        empty-hose mass 2.6 kg/m (vendor table, typical 2" ID hose), collar mass 0.15 kg,
        metal end 1.5 kg, cable EA, capstan radius, encoder resolution, travel and
        acceleration limits, the hose's outer diameter (0.068 m) and its damping ratio (0.05).
        """
        def section(angles: tuple[float, ...]) -> Section:
            return Section(
                length_m=0.7,  # paper
                tendon_offset_m=0.055,  # assumed: OD/2 (~0.034 m) + bearing offset
                tendon_angles_deg=angles,  # paper: 120° apart, distal +60°
                bending_stiffness_Nm2=250.0,  # assumed: to be identified (80–600 span)
                torsional_stiffness_Nm2=190.0,  # assumed: GJ ≈ EI/1.3 (ν ≈ 0.3)
                mass_per_length_kg_m=2.6,  # assumed: vendor table, empty 2" ID hose
                collars=5,  # paper
                collar_mass_kg=0.15,  # assumed: 3D-printed collar with bearings
            )

        return cls(
            name="paper prototype (2 sections, 6 tendons)",
            sections=(section((0.0, 120.0, 240.0)), section((60.0, 180.0, 300.0))),
            tip_mass_kg=1.5,  # assumed: standard metal hose end
            tendon=TendonSpec(stiffness_N=7.0e5),  # assumed: ~3 mm steel wire rope
            hose=Hose(0.0508, 0.068, 0.05),  # 2" bore: paper; outer diameter, damping: assumed
            drive=Drive(
                capstan_radius_m=0.03,  # assumed
                gear_ratio=100.0,  # paper
                encoder_counts_per_rev=4096,  # assumed: 12-bit multi-turn absolute
                motor_speed_rpm=5300.0,  # paper
                travel_min_m=-0.6,  # assumed
                travel_max_m=0.3,  # assumed
                max_accel_mps2=0.5,  # assumed
            ),
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "robot") -> Robot:
        """Build a robot from the parsed TOML tables; errors name ``source``."""
        if isinstance(data, dict) and not data.get("section", None):
            # no [[section]] at all, or "section = []": a hose needs at least one section
            got = "none" if "section" not in data else repr(data["section"])
            raise RobotFileError(
                f"{source}: section must be one or more [[section]] tables (a robot has at "
                f"least 1 section), got {got}"
            )
        _check_keys(source, data, _TOP_KEYS, ("hose",))
        sections_data = data["section"]
        if not isinstance(sections_data, list):
            raise RobotFileError(
                f"{source}: section must be one or more [[section]] tables, got {sections_data!r}"
            )
        sections = []
        for k, table in enumerate(sections_data):
            context = f"{source}: section {k + 1}"
            _check_keys(context, table, _SECTION_KEYS, _SECTION_OPTIONAL)
            angles = table["tendon_angles_deg"]
            if not isinstance(angles, list):
                raise RobotFileError(
                    f"{context}: tendon_angles_deg must be a list of numbers, got {angles!r}"
                )
            values = {**table, "tendon_angles_deg": tuple(angles)}
            _validate_section(values, context)
            values["tendon_angles_deg"] = tuple(float(a) for a in angles)
            sections.append(Section(**values))
        _check_keys(f"{source}: tendon", data["tendon"], _TENDON_KEYS, ())
        if "hose" in data:
            _check_keys(f"{source}: hose", data["hose"], _HOSE_KEYS, _HOSE_KEYS)
        _check_keys(f"{source}: drive", data["drive"], _DRIVE_KEYS, tuple(_DRIVE_DEFAULTS))
        drive_data = dict(data["drive"])
        if "platform" in drive_data:
            _check_keys(f"{source}: drive.platform", drive_data["platform"], _PLATFORM_KEYS,
                        _PLATFORM_OPTIONAL)
        try:
            if "platform" in drive_data:
                drive_data["platform"] = Platform(**drive_data["platform"])
            tendon = TendonSpec(**data["tendon"])
            drive = Drive(**drive_data)
            hose = Hose(**data.get("hose", {}))
            return cls(
                name=data["name"],
                sections=tuple(sections),
                tip_mass_kg=data["tip_mass_kg"],
                tendon=tendon,
                drive=drive,
                hose=hose,
            )
        except (RobotFileError, HoseError) as exc:
            raise RobotFileError(f"{source}: {exc}") from None

    @classmethod
    def from_file(cls, path: str | Path) -> Robot:
        """Load a robot TOML file (``docs/robot.md``). Unknown or missing keys are errors."""
        path = Path(path)
        data = read_toml(path, RobotFileError, "robot file")
        return cls.from_dict(data, source=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The TOML tables of this robot (the inverse of :meth:`from_dict`)."""
        sections = []
        for s in self.sections:
            table: dict[str, Any] = {}
            for name in _SECTION_KEYS:
                value = getattr(s, name)
                if value is None:
                    continue
                table[name] = list(value) if name == "tendon_angles_deg" else value
            sections.append(table)
        return {
            "name": self.name,
            "tip_mass_kg": self.tip_mass_kg,
            "section": sections,
            "tendon": {k: getattr(self.tendon, k) for k in _TENDON_KEYS},
            "drive": self._drive_table(),
            # written when not at its defaults: older files round-trip unchanged
            **({"hose": asdict(self.hose)} if self.hose != Hose() else {}),
        }

    def _drive_table(self) -> dict[str, Any]:
        """The ``[drive]`` table: the required keys, and the optional ones not at default."""
        table: dict[str, Any] = {}
        for k in _DRIVE_KEYS:
            value = getattr(self.drive, k)
            if k in _DRIVE_DEFAULTS and value == _DRIVE_DEFAULTS[k]:
                continue
            if k == "platform":
                table[k] = {f: getattr(value, f) for f in _PLATFORM_KEYS}
                continue
            table[k] = list(value) if k == "zero_counts" else value
        return table

    def to_file(self, path: str | Path) -> None:
        """Write this robot as TOML; :meth:`from_file` reads back an equal robot."""
        import tomli_w

        Path(path).write_text(tomli_w.dumps(self.to_dict()), encoding="utf-8")
