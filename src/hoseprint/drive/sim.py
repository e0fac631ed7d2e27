"""The ``sim`` link: the board's own C core, in process, driving a plant written in Python.

:class:`SimBoard` loads ``firmware/build/host/libhpcore.so`` (built by ``make
firmware-host-lib``, or here on demand with gcc) through ctypes, fills its HAL with a
:class:`Plant` (six DC gearmotor capstans with quantised absolute encoders, unloaded or, with
``plant="twin"``, loaded by the mechanics twin's tendon tensions, and a pump whose line
pressure follows :class:`PumpModel`), and advances simulated time one control period at a
time. :class:`SimLink` is the byte link over it (real time, ``speedup`` × real time, or as
fast as possible). The models: ``docs/protocol.md`` ("The sim board") and
``docs/hardware.md`` ("The sim plant").
"""

from __future__ import annotations

import ctypes as C
import itertools
import math
import os
import shutil
import subprocess
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hoseprint._types import F64
from hoseprint.drive.link import LinkError
from hoseprint.drive.mapping import DriveMap, PlatformMap
from hoseprint.robot import Drive, Robot
from hoseprint.twin import Twin, TwinResult, TwinUnreachableError

_ROOT = Path(__file__).resolve().parents[3]
FIRMWARE_CORE = _ROOT / "firmware" / "core"
CORE_LIB = _ROOT / "firmware" / "build" / "host" / "libhpcore.so"


# -- the C core through ctypes --------------------------------------------------------------
_MILLIS = C.CFUNCTYPE(C.c_uint32, C.c_void_p)
_READ_ENC = C.CFUNCTYPE(None, C.c_void_p, C.POINTER(C.c_int32), C.POINTER(C.c_uint8), C.c_uint8)
_WRITE_MOT = C.CFUNCTYPE(None, C.c_void_p, C.POINTER(C.c_int16), C.c_uint8)
_WRITE_PUMP = C.CFUNCTYPE(None, C.c_void_p, C.c_uint8, C.c_uint16)
_WRITE_VIB = C.CFUNCTYPE(None, C.c_void_p, C.c_uint8)
_READ_UA = C.CFUNCTYPE(C.c_uint16, C.c_void_p)
_READ_ESTOP = C.CFUNCTYPE(C.c_uint8, C.c_void_p)
_UART_TX = C.CFUNCTYPE(C.c_uint8, C.c_void_p, C.c_uint8)
_PLAT_STEPS = C.CFUNCTYPE(None, C.c_void_p, C.c_int16, C.c_uint8)  # the platform axis
_READ_LIMIT = C.CFUNCTYPE(C.c_uint8, C.c_void_p)
_APPLIED = C.CFUNCTYPE(None, C.c_void_p, C.c_uint32)


class _Hal(C.Structure):
    """``hp_hal_t`` of ``firmware/core/hal.h``, field for field."""

    _fields_ = [
        ("ctx", C.c_void_p), ("n_channels", C.c_uint8), ("millis", _MILLIS),
        ("read_encoders", _READ_ENC), ("write_motors", _WRITE_MOT), ("write_pump", _WRITE_PUMP),
        ("write_vibrators", _WRITE_VIB), ("read_loop_current_ua", _READ_UA),
        ("read_estop", _READ_ESTOP), ("uart_tx_byte", _UART_TX),
        ("platform_steps", _PLAT_STEPS), ("read_platform_limit", _READ_LIMIT),
        ("applied", _APPLIED),  # optional hook: the sim's applied record (AppliedLog)
    ]


def build_core(lib: Path = CORE_LIB) -> Path:
    """Build the core's shared library with gcc (what ``make firmware-host-lib`` does).

    Raises
    ------
    LinkError
        When there is no C compiler, no ``firmware/core``, or the build fails.
    """
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise LinkError(
            f"the sim board runs the firmware's C core, and {lib} is missing: building it needs "
            f"a C compiler, and {cc!r} was not found (install gcc, or run `make "
            f"firmware-host-lib` where one is)"
        )
    sources = sorted(FIRMWARE_CORE.glob("*.c"))
    if not sources:
        raise LinkError(f"the sim board needs the firmware sources in {FIRMWARE_CORE}: none found")
    lib.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cc, "-std=c99", "-Wall", "-Wextra", "-O2", "-fPIC", "-shared",
           f"-I{FIRMWARE_CORE}", *map(str, sources), "-o", str(lib)]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise LinkError(f"building {lib} failed ({cc} exit {r.returncode}): {r.stderr.strip()}")
    return lib


_LIB_LOCK = threading.Lock()
_LIB: C.CDLL | None = None


def load_core(lib: Path = CORE_LIB) -> C.CDLL:
    """The core library, built first when missing or older than a source file."""
    global _LIB
    with _LIB_LOCK:
        if _LIB is not None and lib == CORE_LIB:
            return _LIB
        newest = max((p.stat().st_mtime for p in FIRMWARE_CORE.glob("*.[ch]")), default=0.0)
        if not lib.exists() or lib.stat().st_mtime < newest:
            build_core(lib)
        dll = C.CDLL(str(lib))
        dll.hp_core_sizeof.restype = C.c_size_t
        dll.hp_core_init.argtypes = [C.c_void_p, C.POINTER(_Hal)]
        dll.hp_core_rx_byte.argtypes = [C.c_void_p, C.c_uint8]
        for f in ("hp_core_control_step", "hp_core_poll"):
            getattr(dll, f).argtypes = [C.c_void_p]
        dll.hp_core_control_hz.argtypes = [C.c_void_p]
        dll.hp_core_control_hz.restype = C.c_uint16
        dll.hp_core_state.argtypes = [C.c_void_p]
        dll.hp_core_state.restype = C.c_uint8
        dll.hp_core_faults.argtypes = [C.c_void_p]
        dll.hp_core_faults.restype = C.c_uint32
        dll.hp_core_last_applied_index.argtypes = [C.c_void_p]
        dll.hp_core_last_applied_index.restype = C.c_uint32
        dll.hp_core_platform_steps.argtypes = [C.c_void_p]
        dll.hp_core_platform_steps.restype = C.c_int32
        dll.hp_core_platform_flags.argtypes = [C.c_void_p]
        dll.hp_core_platform_flags.restype = C.c_uint8
        dll.hp_core_job_ms.argtypes = [C.c_void_p]
        dll.hp_core_job_ms.restype = C.c_uint32
        if lib == CORE_LIB:
            _LIB = dll
        return dll


# -- the plant -------------------------------------------------------------------------------
@dataclass(frozen=True)
class MotorModel:
    """A DC gearmotor driving a capstan, first order in speed, with a load torque.

    Duty ``u`` (−1 … 1) sets the armature voltage ``u · supply_v``; the motor speed follows
    ``τ dω/dt = ω_nl u − ω − ω_nl τ_load / τ_stall`` (no-load speed ``ω_nl`` at full voltage,
    the linear torque–speed line of a DC motor through the stall torque ``τ_stall``), so under
    a constant duty and load ``ω(t) = ω_f − (ω_f − ω_0) e^{−t/τ}`` with
    ``ω_f = ω_nl (u − τ_load / τ_stall)``. ``τ_load`` is the motor-shaft torque opposing
    ``u > 0``: a tendon tension ``T`` on the capstan gives ``T · capstan_radius / gear_ratio``
    (the gearbox taken as lossless). The capstan turns at ``ω / gear_ratio``; the absolute
    encoder on it reads whole counts.

    ``no_load_rpm`` (5300) and ``gear_ratio`` (100:1) are the paper's; ``tau_s`` and
    ``supply_v`` are **assumed**, and so is ``stall_torque_nm``, which a sim board takes from
    the robot file's ``[drive] motor_stall_torque_Nm`` (:meth:`from_drive`).
    """

    no_load_rpm: float = 5300.0
    gear_ratio: float = 100.0
    tau_s: float = 0.02  # assumed: mechanical time constant incl. the reflected capstan
    supply_v: float = 24.0  # assumed
    stall_torque_nm: float = 1.0  # assumed: motor shaft, at full voltage

    @classmethod
    def from_drive(cls, drive: Drive) -> MotorModel:
        """The motor of a robot file's ``[drive]`` table (speed, ratio, stall torque)."""
        return cls(no_load_rpm=drive.motor_speed_rpm, gear_ratio=drive.gear_ratio,
                   stall_torque_nm=drive.motor_stall_torque_Nm)

    def capstan_speed_cps(self, duty: float, counts_per_rev: int) -> float:
        """Steady capstan speed at ``duty`` (−1 … 1) without load, counts/s."""
        return duty * self.no_load_rpm / 60.0 / self.gear_ratio * counts_per_rev

    def load_duty(self, tension_n: F64 | float, capstan_radius_m: float) -> F64:
        """The duty that holds a tendon tension still: ``T r / (gear_ratio · τ_stall)``."""
        return np.asarray(tension_n, dtype=np.float64) * (
            capstan_radius_m / self.gear_ratio / self.stall_torque_nm)


@dataclass(frozen=True)
class PumpModel:
    """Line pressure of the concrete pump (a simple model, all constants **assumed**).

    Flow ``Q = q_max · permille / 1000`` while the pump runs. The steady pressure is the
    friction loss along the 2" line, rising with flow, ``Δp_f = a Q + b Q²`` (``a``, ``b``
    put 8 bar at ``q_max``), plus a small bend term ``bend_fraction · (θ / π) · Δp_f`` for a
    hose bent by ``θ`` (the paper saw that moving the hose barely changed the line
    pressure). The pressure follows it with the time constant ``tau_s``.
    """

    q_max_m3_h: float = 3.0
    a_bar_per_m3_h: float = 1.0
    b_bar_per_m3_h2: float = 5.0 / 9.0
    bend_fraction: float = 0.03
    tau_s: float = 2.0

    def steady_bar(self, permille: float, bend_rad: float = 0.0) -> float:
        """Steady line pressure, bar, at ``permille`` of full flow and a bend ``bend_rad``."""
        q = self.q_max_m3_h * permille / 1000.0
        friction = self.a_bar_per_m3_h * q + self.b_bar_per_m3_h2 * q * q
        return friction * (1.0 + self.bend_fraction * bend_rad / math.pi)


@dataclass(frozen=True)
class PressureFaults:
    """Pressure faults of the sim plant, each at a simulated time (``None``: not injected);
    the models and their **assumed** constants: ``docs/hardware.md``, "Pressure faults".

    - ``blockage_at_s``: the line blocks. While the pump runs, the pressure rises towards
      ``blocked_bar`` with the short time constant ``blocked_tau_s`` (a rise far faster than
      the runaway rate: ``PRESSURE_RUNAWAY``).
    - ``overpressure_at_s``: the line stiffens slowly (a setting mix, a kinking hose). While
      the pump runs, its steady pressure gains ``overpressure_rate_bar_per_s`` per second
      since then; the pressure follows with the pump's time constant, so it rises at most at
      that rate (below the runaway rate) and passes 15 bar: ``OVER_PRESSURE``.
    - ``signal_loss_at_s``: the transducer's loop breaks: the loop current reads
      ``lost_signal_ua`` (below 3.6 mA: ``PRESSURE_SIGNAL``).

    When the pump stops, the pressure falls towards 0 with the pump's time constant.
    """

    blockage_at_s: float | None = None
    overpressure_at_s: float | None = None
    signal_loss_at_s: float | None = None
    blocked_bar: float = 30.0  # assumed: what the pump pushes a blocked line to
    blocked_tau_s: float = 0.2  # assumed
    overpressure_rate_bar_per_s: float = 2.0  # assumed: under the 5 bar/s runaway default
    lost_signal_ua: int = 0  # a broken loop carries no current

    def __post_init__(self) -> None:
        for key in ("blockage_at_s", "overpressure_at_s", "signal_loss_at_s"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)
                                      and v >= 0):
                raise LinkError(f"{key} must be a time >= 0 s or None, got {v!r}")
        for key in ("blocked_bar", "blocked_tau_s", "overpressure_rate_bar_per_s"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise LinkError(f"{key} must be > 0, got {v!r}")
        if not (isinstance(self.lost_signal_ua, int) and 0 <= self.lost_signal_ua < 4000):
            raise LinkError(f"lost_signal_ua must be an integer in [0, 4000) µA, got "
                            f"{self.lost_signal_ua!r}")

    @staticmethod
    def _since(at: float | None, t: float) -> float | None:
        return None if at is None or t < at - 1e-9 else max(0.0, t - at)

    def signal_lost(self, t_s: float) -> bool:
        """Whether the loop is broken at simulated time ``t_s``."""
        return self._since(self.signal_loss_at_s, t_s) is not None

    def target(self, t_s: float, steady_bar: float, tau_s: float) -> tuple[float, float, float]:
        """While the pump runs, from ``t_s``: the pressure's target (bar), the target's slope
        (bar/s) and the time constant (s) of its first-order response."""
        if self._since(self.blockage_at_s, t_s) is not None:
            return self.blocked_bar, 0.0, self.blocked_tau_s
        u = self._since(self.overpressure_at_s, t_s)
        if u is not None:
            r = self.overpressure_rate_bar_per_s
            return steady_bar + r * u, r, tau_s
        return steady_bar, 0.0, tau_s


@dataclass
class Plant:
    """Six (``n``) capstans and the pump; positions in encoder counts (float), time in s.

    With a ``twin`` (``plant="twin"`` of :class:`SimBoard`) the tendons carry the tensions of
    its length-controlled equilibrium at the lengths the encoders read, warm-started from the
    previous one and solved again every ``twin_period_s`` of simulated time, or sooner when
    a tendon moved more than ``twin_threshold_counts`` since the last solve; between solves
    the tensions are held. Without one (``"ideal"``) the tendons carry no load.
    """

    drive: DriveMap
    offsets_m: F64
    section_of: tuple[int, ...]
    motor: MotorModel = field(default_factory=MotorModel)
    pump: PumpModel = field(default_factory=PumpModel)
    full_scale_mbar: float = 25_000.0
    twin: Twin | None = None
    twin_period_s: float = 0.01
    twin_threshold_counts: float = 5.0
    pressure_faults: PressureFaults | None = None

    def __post_init__(self) -> None:
        n = self.drive.n_tendons
        self.position = self.drive.zero_counts.astype(np.float64)  # straight, pretensioned
        self.speed_cps = np.zeros(n)
        self.duty = np.zeros(n)
        self.pump_on = False
        self.pump_permille = 0
        self.pressure_bar = 0.0
        self.vibrators = 0
        self.estop = False
        self.encoder_ok = np.ones(n, dtype=bool)
        self._w_nl = self.motor.capstan_speed_cps(1.0, self.drive.counts_per_rev)
        self.capstan_radius_m = (self.drive.metres_per_count * self.drive.counts_per_rev
                                 / (2.0 * math.pi))
        self.tensions_n = np.zeros(n)
        self.twin_state: TwinResult | None = None
        self.twin_solves = 0
        self.twin_failures = 0
        self.twin_time_s = 0.0  # wall-clock time spent in the twin's solves
        self._since_solve_s = 0.0
        self._solved_counts = np.full(n, np.nan)
        if self.twin is not None:
            self.solve_twin()  # compiles the solver now, not while a host waits on the link

    def tendon_lengths_m(self) -> F64:
        """The tendon lengths the encoders read, m."""
        return self.drive.counts_to_lengths(self.encoder_counts())

    def solve_twin(self) -> None:
        """Tensions from the twin at the encoders' lengths (warm-started); a length the twin
        cannot hold (no equilibrium, a tendon through the hose) keeps the previous tensions
        and counts in :attr:`twin_failures`."""
        assert self.twin is not None
        counts = self.encoder_counts()
        t0 = time.perf_counter()
        try:
            res = self.twin.solve(lengths_m=self.drive.counts_to_lengths(counts),
                                  warm_start=self.twin_state, raise_on_failure=False,
                                  raise_on_unreachable=False, closest=False)
        except TwinUnreachableError:
            res = None
        self.twin_time_s += time.perf_counter() - t0
        self.twin_solves += 1
        self._since_solve_s = 0.0
        self._solved_counts = counts.astype(np.float64)
        if res is None or not bool(np.all(res.converged)):
            self.twin_failures += 1
            return
        self.twin_state = res
        self.tensions_n = np.asarray(res.tensions_n, dtype=np.float64).copy()

    def load_duty(self) -> F64:
        """Per tendon, the duty its tension takes off the motor, signed like the duty (a
        tension pays the tendon out: with ``encoder_direction`` +1 it pushes the counts up)."""
        return -self.drive.direction * self.motor.load_duty(self.tensions_n,
                                                           self.capstan_radius_m)

    def encoder_counts(self) -> np.ndarray:
        """What the absolute encoders read: whole counts (floor)."""
        return np.floor(self.position).astype(np.int64)

    def bend_rad(self) -> float:
        """The hose's bend for the pump's bend term, rad.

        With a twin: the sum over the sections of the angle between the hose axis at the
        section's two ends, in the last equilibrium. Without: the largest section bend implied
        by the tendon displacements (approximate: ``θ ≈ sqrt(2 Σ Δl² / k) / d`` for the ``k``
        tendons of a section at offset ``d``).
        """
        if self.twin_state is not None:
            z = np.asarray(self.twin_state.rotations)[..., :, 2]
            ends = (0, *self.twin_state.section_end_index)
            total = 0.0
            for i, j in itertools.pairwise(ends):
                total += math.acos(min(1.0, max(-1.0, float(np.dot(z[i], z[j])))))
            return total
        dl = (self.position - self.drive.zero_counts) * self.drive.metres_per_count
        worst = 0.0
        for s in set(self.section_of):
            idx = [i for i, k in enumerate(self.section_of) if k == s]
            d = float(self.offsets_m[idx[0]])
            worst = max(worst, math.sqrt(2.0 * float(np.sum(dl[idx] ** 2)) / len(idx)) / d)
        return worst

    def advance(self, h: float) -> None:
        """Advance ``h`` seconds with the duties and the tensions held (exact for the
        first-order model); then, with a twin, solve it again when it is due."""
        tau = self.motor.tau_s
        target = (self.duty - self.load_duty()) * self._w_nl
        e = math.exp(-h / tau)
        dv = self.speed_cps - target
        self.position += target * h + dv * tau * (1.0 - e)
        self.speed_cps = target + dv * e
        if self.twin is not None:
            self._since_solve_s += h
            moved = float(np.max(np.abs(self.encoder_counts() - self._solved_counts)))
            if (self._since_solve_s >= self.twin_period_s - 1e-12
                    or moved > self.twin_threshold_counts):
                self.solve_twin()
        self._advance_pressure(h)

    def loop_current_ua(self) -> int:
        """The transducer's 4–20 mA loop current, µA."""
        pf = self.pressure_faults
        if pf is not None and pf.signal_lost(self.pressure_t_s):
            return pf.lost_signal_ua
        ua = 4000.0 + self.pressure_bar * 1000.0 * 16000.0 / self.full_scale_mbar
        return int(min(max(round(ua), 0), 0xFFFF))

    # -- pressure faults (PressureFaults) -------------------------------------------------
    @property
    def pressure_t_s(self) -> float:
        """Simulated time of the pressure model, s (the sum of the steps advanced)."""
        return getattr(self, "_pressure_t_s", 0.0)

    def _advance_pressure(self, h: float) -> None:
        """Line pressure over ``h`` s: first order towards the pump's steady value, or, with
        :attr:`pressure_faults` active, towards what they say (exact for each)."""
        t = self.pressure_t_s
        steady = self.pump.steady_bar(self.pump_permille, self.bend_rad()) if self.pump_on else 0.0
        pf = self.pressure_faults
        target, slope, tau = steady, 0.0, self.pump.tau_s
        if pf is not None and self.pump_on:
            target, slope, tau = pf.target(t, steady, tau)
        # x' = (target + slope·s − x) / tau over s in [0, h]
        e = math.exp(-h / tau)
        x0 = self.pressure_bar
        self.pressure_bar = target + slope * h - slope * tau + (x0 - target + slope * tau) * e
        self._pressure_t_s = t + h


# -- bounded records -----------------------------------------------------------------------------
RECORD_KEPT = 1 << 18
"""Values a :class:`Record` keeps by default: 262 144 (4.4 min of control periods, or of
set-points at 1 kHz), 2 MB."""


class Record:
    """An integer record of fixed memory: the last ``capacity`` values appended, and the
    count of all (:attr:`total`), so that a long simulated job does not grow the sim board.

    Iterating, ``len`` and indexing see the values kept, oldest first (an ``int`` index, from
    the end when negative; a slice gives an array); :meth:`since` the values appended after
    an earlier :attr:`total`.
    """

    def __init__(self, capacity: int = RECORD_KEPT) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
        self.capacity = capacity
        self._ring = np.zeros(capacity, dtype=np.int64)
        self.total = 0  # values ever appended
        self._first = 0  # total at the oldest value kept (clear() forgets up to here)

    def append(self, value: int) -> None:
        """Add one value (the oldest is forgotten once ``capacity`` are kept)."""
        self._ring[self.total % self.capacity] = value
        self.total += 1
        self._first = max(self._first, self.total - self.capacity)

    def clear(self) -> None:
        """Forget the values kept (:attr:`total` goes on counting)."""
        self._first = self.total

    def __len__(self) -> int:
        return self.total - self._first

    def _kept(self, start: int) -> np.ndarray:
        return self._ring[np.arange(start, self.total) % self.capacity]

    def since(self, total: int) -> np.ndarray:
        """The values appended after :attr:`total` was ``total``, oldest first (a copy).

        Raises
        ------
        ValueError
            When some of them are no longer kept (more than ``capacity`` since).
        """
        if not self._first <= total <= self.total:
            raise ValueError(f"Record.since({total}): the record keeps values "
                             f"{self._first}..{self.total - 1} (capacity {self.capacity})")
        return self._kept(total)

    def tolist(self) -> list[int]:
        """The values kept, oldest first."""
        return [int(v) for v in self._kept(self._first)]

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.tolist())

    def __getitem__(self, i: int | slice) -> int | np.ndarray:
        kept = self._kept(self._first)
        return kept[i] if isinstance(i, slice) else int(kept[i])

    def __repr__(self) -> str:
        return f"Record({len(self)} of {self.total} kept, capacity {self.capacity})"


# -- the platform axis' plant ------------------------------------------------------------------
@dataclass
class StepperPlant:
    """The platform axis: a stepper driver that moves the carriage one step per pulse, and
    the limit switch, closed (active) at and beyond ``home_steps`` on its side.

    Positions in the axis' steps (``z · steps_per_m``). The driver takes every pulse (no
    lost steps: the board keeps within the speed and acceleration the robot file gives);
    ``invert_direction`` is the wiring of ``direction = -1``, which the board's inverted DIR
    output undoes. :attr:`steps_per_ms` records the steps of every control period and
    :attr:`job_ms` the board's job clock at it (the last :data:`RECORD_KEPT` periods).
    """

    platform: PlatformMap
    position_steps: int = 0
    pulses: int = 0
    switch_forced: bool = False  # a test's stuck (or hit) switch
    steps_per_ms: Record = field(default_factory=Record)
    job_ms: Record = field(default_factory=Record)

    def take(self, steps: int, job_ms: int = 0) -> None:
        """The pulses of one control period on the STEP output, signed by DIR."""
        moved = -steps if self.platform.invert_direction else steps
        self.position_steps += moved
        self.pulses += abs(steps)
        self.steps_per_ms.append(moved)
        self.job_ms.append(job_ms)

    def switch(self) -> bool:
        """The limit switch's state (active = closed by the carriage, or forced)."""
        p = self.platform
        beyond = (self.position_steps >= p.home_steps if p.switch_at_max
                  else self.position_steps <= p.home_steps)
        return beyond or self.switch_forced

    @property
    def position_m(self) -> float:
        """The carriage, m (the mount's z)."""
        return self.position_steps / self.platform.steps_per_m


PLANTS = ("ideal", "twin")
"""The plants a :class:`SimBoard` can have (``--plant``)."""


# -- the board's applied record -------------------------------------------------------------
FAULT_EVENTS = 256
"""Changes of the latched fault bits a :class:`SimBoard` keeps (``fault_events``)."""


class AppliedLog:
    """What the sim board's core applied, as its ``applied`` HAL hook reports it: per
    set-point the index, the board's millisecond clock and the encoder counts at that instant.

    A ring of ``capacity`` rows (memory fixed whatever the job's length): :meth:`drain` takes
    the rows recorded since the last drain; rows not drained before the ring wraps are lost
    and counted in :attr:`lost`. :attr:`total` counts every set-point ever applied.
    """

    def __init__(self, n_tendons: int, capacity: int = 65536) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
        self.capacity = capacity
        self.index = np.zeros(capacity, dtype=np.int64)
        self.board_ms = np.zeros(capacity, dtype=np.int64)
        self.counts = np.zeros((capacity, n_tendons), dtype=np.int64)
        self.total = 0
        self.lost = 0
        self._drained = 0  # rows of total already taken

    def __len__(self) -> int:
        """Rows waiting to be drained."""
        return self.total - self._drained

    def record(self, index: int, board_ms: int, counts: np.ndarray) -> None:
        """One applied set-point (called by the core's hook)."""
        k = self.total % self.capacity
        if self.total - self._drained >= self.capacity:  # the oldest undrained row is lost
            self._drained += 1
            self.lost += 1
        self.index[k] = index
        self.board_ms[k] = board_ms
        self.counts[k] = counts
        self.total += 1

    def drain(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(index (m,), board_ms (m,), counts (m, n))`` of the rows since the last drain,
        oldest first (copies); the log is then empty."""
        rows = (np.arange(self._drained, self.total) % self.capacity)
        self._drained = self.total
        return self.index[rows], self.board_ms[rows], self.counts[rows]


# -- the board -------------------------------------------------------------------------------
class SimBoard:
    """The firmware's C core with a :class:`Plant` behind its HAL, in simulated time.

    Parameters
    ----------
    robot
        The robot whose drive the plant has (its tendons start at the straight hose, at the
        robot's zero counts). The board starts unconfigured, as after power-up.
    n_channels
        The board's motor/encoder channels (6 on the prototype's board).
    motor, pump
        The plant's models (defaults: :class:`MotorModel`, :class:`PumpModel`).
    plant
        ``"ideal"`` (default): the tendons carry no load. ``"twin"``: their tensions come
        from the mechanics twin (``twin``, default ``Twin(robot)``, the hose hanging along
        gravity) at the lengths the encoders read, and load the motors (:class:`Plant`).
    twin
        The twin of the ``"twin"`` plant (for another mount's gravity, a filled hose ...).
    platform_start_m
        With ``[drive.platform]``: where the carriage stands at power-up, m (default: the
        middle of the travel); the board does not know until it homes.
    plant_robot
        The simulated machine's own robot (``drive measure --plant-robot``), default
        ``robot``: the plant's drive map (capstans, ``zero_counts``) and its default twin
        come from it, while the host configures the board from ``robot``, so the machine
        can differ from the robot file (mechanics, zeroing). Needs ``plant="twin"``.
    """

    def __init__(self, robot: Robot, n_channels: int = 6, motor: MotorModel | None = None,
                 pump: PumpModel | None = None, plant: str = "ideal",
                 twin: Twin | None = None, platform_start_m: float | None = None,
                 plant_robot: Robot | None = None) -> None:
        if plant not in PLANTS:
            raise LinkError(f"plant must be one of {', '.join(map(repr, PLANTS))}, got {plant!r}")
        if twin is not None and plant != "twin":
            raise LinkError(f"a twin is only used by plant='twin', got plant={plant!r}")
        # -- plant_robot (drive measure): the machine itself may differ from `robot` --
        truth = robot if plant_robot is None else plant_robot
        if plant_robot is not None and (plant != "twin"
                                        or plant_robot.n_tendons != robot.n_tendons):
            raise LinkError(f"a plant robot needs plant='twin' and {robot.n_tendons} tendons, "
                            f"got plant={plant!r} and {plant_robot.n_tendons} tendons")
        if plant == "twin" and twin is None:
            twin = Twin(truth)
        m = DriveMap.from_robot(truth)
        # -- end plant_robot --
        if m.n_tendons > n_channels:
            raise LinkError(f"the sim board has {n_channels} channels, the robot has "
                            f"{m.n_tendons} tendons")
        section_of = tuple(int(s) for s in robot.tendon_end_section)
        offsets = robot.offsets_m[np.asarray(section_of)]
        self.plant = Plant(m, offsets, section_of, motor or MotorModel.from_drive(truth.drive),
                           pump or PumpModel(), robot.drive.pressure_full_scale_bar * 1000.0,
                           twin=twin)
        self.n = m.n_tendons
        self.n_channels = n_channels
        self.platform = self._platform_plant(m, platform_start_m)
        self._lib = load_core()
        self._core = C.create_string_buffer(self._lib.hp_core_sizeof())
        self.t_s = 0.0
        self.ms = 0
        self._tx = bytearray()
        self.applied_log = AppliedLog(self.n)
        self.fault_events: deque[tuple[int, int]] = deque(maxlen=FAULT_EVENTS)
        self._cb = (*self._callbacks(), self._applied_callback())
        self._hal = _Hal(None, n_channels, *self._cb)
        self._lib.hp_core_init(self._core, C.byref(self._hal))
        self.steps = 0
        # last_applied_index of the core, each new value once (the last RECORD_KEPT)
        self.applied = Record()
        self._last_applied: int | None = None
        for _ in range(5):  # power-up: the loops have read the encoders once
            self.step()

    def _callbacks(self) -> tuple[object, ...]:
        p = self.plant

        def millis(_ctx: int) -> int:
            return self.ms & 0xFFFFFFFF

        def read_encoders(_ctx: int, counts: C.Array[C.c_int32], ok: C.Array[C.c_uint8],
                          n: int) -> None:
            enc = p.encoder_counts()
            for i in range(n):
                if i < self.n:
                    counts[i] = int(enc[i])
                    ok[i] = int(p.encoder_ok[i])
                else:  # a channel without a tendon: parked mid-range
                    counts[i] = int(p.drive.counts_range // 2)
                    ok[i] = 1

        def write_motors(_ctx: int, permille: C.Array[C.c_int16], n: int) -> None:
            for i in range(min(n, self.n)):
                p.duty[i] = permille[i] / 1000.0

        def write_pump(_ctx: int, enable: int, permille: int) -> None:
            p.pump_on, p.pump_permille = bool(enable), int(permille)

        def write_vibrators(_ctx: int, mask: int) -> None:
            p.vibrators = int(mask)

        def read_ua(_ctx: int) -> int:
            return p.loop_current_ua()

        def read_estop(_ctx: int) -> int:
            return int(p.estop)

        def uart_tx(_ctx: int, byte: int) -> int:
            self._tx.append(byte)
            return 1

        return (_MILLIS(millis), _READ_ENC(read_encoders), _WRITE_MOT(write_motors),
                _WRITE_PUMP(write_pump), _WRITE_VIB(write_vibrators), _READ_UA(read_ua),
                _READ_ESTOP(read_estop), _UART_TX(uart_tx), *self._platform_callbacks())

    # -- the platform axis (its plant and HAL hooks) ------------------------------------------
    @staticmethod
    def _platform_plant(m: DriveMap, start_m: float | None) -> StepperPlant | None:
        if m.platform is None:
            if start_m is not None:
                raise LinkError(f"platform_start_m needs a robot with [drive.platform], got "
                                f"{start_m!r}")
            return None
        p = m.platform
        z = 0.5 * (p.travel_min_m + p.travel_max_m) if start_m is None else start_m
        return StepperPlant(p, position_steps=round(z * p.steps_per_m))

    def _platform_callbacks(self) -> tuple[object, object]:
        """The HAL's platform hooks: the board always has the outputs; without an axis in the
        robot file nothing is wired to them (the core calls them only with one configured)."""

        def platform_steps(_ctx: int, steps: int, _pulse_us: int) -> None:
            if self.platform is not None:
                self.platform.take(int(steps), int(self._lib.hp_core_job_ms(self._core)))

        def read_limit(_ctx: int) -> int:
            return int(self.platform is not None and self.platform.switch())

        return _PLAT_STEPS(platform_steps), _READ_LIMIT(read_limit)

    @property
    def platform_steps(self) -> int:
        """The core's platform position, steps (0 without the axis configured)."""
        return int(self._lib.hp_core_platform_steps(self._core))

    @property
    def platform_flags(self) -> int:
        """The core's platform flags (``PlatformFlag`` bits)."""
        return int(self._lib.hp_core_platform_flags(self._core))

    # -- the board's own records: applied set-points, fault changes -------------------------
    def _applied_callback(self) -> object:
        log = self.applied_log
        p = self.plant

        def applied(_ctx: int, index: int) -> None:
            log.record(index, self.ms, p.encoder_counts())

        return _APPLIED(applied)

    def _record_faults(self) -> None:
        f = self.faults
        if not self.fault_events or self.fault_events[-1][1] != f:
            if f or self.fault_events:
                self.fault_events.append((self.ms, f))

    @property
    def period_s(self) -> float:
        """The control period, s (``1 / control_hz`` of the core)."""
        return 1.0 / self._lib.hp_core_control_hz(self._core)

    def feed(self, data: bytes) -> None:
        """Bytes from the host, as the UART receives them (transmission time neglected)."""
        rx = self._lib.hp_core_rx_byte
        for b in data:
            rx(self._core, b)
        self._lib.hp_core_poll(self._core)

    def step(self) -> None:
        """One control period: the plant moves, the clock ticks, the core runs its loops."""
        h = self.period_s
        self.plant.advance(h)
        self.t_s += h
        self.ms = math.floor(self.t_s * 1000.0 + 1e-9)
        self._lib.hp_core_control_step(self._core)
        self._lib.hp_core_poll(self._core)
        self.steps += 1
        k = int(self._lib.hp_core_last_applied_index(self._core))
        if k != 0xFFFFFFFF and k != self._last_applied:
            self._last_applied = k
            self.applied.append(k)
        self._record_faults()

    def take(self) -> bytes:
        """The reply bytes the board has sent since the last call."""
        out = bytes(self._tx)
        self._tx.clear()
        return out

    @property
    def state(self) -> int:
        """The core's state byte (0 idle, 1 running, 2 holding, 3 faulted)."""
        return int(self._lib.hp_core_state(self._core))

    @property
    def faults(self) -> int:
        """The core's latched fault bits."""
        return int(self._lib.hp_core_faults(self._core))


class SimLink:
    """The byte link to a :class:`SimBoard`; its clock is the simulated time.

    Parameters
    ----------
    board
        The simulated board.
    speedup
        Simulated seconds per wall-clock second while the host waits in :meth:`read`
        (1: real time, the default); ``math.inf`` (or ``"max"``): as fast as possible.
    """

    def __init__(self, board: SimBoard, speedup: float | str = 1.0) -> None:
        if speedup == "max":
            speedup = math.inf
        if not isinstance(speedup, (int, float)) or not speedup > 0:
            raise LinkError(f"speedup must be > 0 or 'max', got {speedup!r}")
        self.board = board
        self.speedup = float(speedup)
        self._wall0 = time.monotonic()
        self._sim0 = board.t_s

    def write(self, data: bytes) -> None:
        """Bytes to the board, received at once."""
        self._catch_up()
        self.board.feed(data)

    def _catch_up(self) -> None:
        """In paced mode the board runs on while the host is busy: step it up to the wall
        clock (at most 1 s of steps at a time)."""
        if not math.isfinite(self.speedup):
            return
        b = self.board
        target = self._sim0 + (time.monotonic() - self._wall0) * self.speedup
        for _ in range(1000):
            if b.t_s >= target:
                break
            b.step()

    def read(self, timeout_s: float) -> bytes:
        """Run the board until it sends something or ``timeout_s`` of simulated time passed."""
        b = self.board
        self._catch_up()
        out = b.take()
        end = b.t_s + max(0.0, timeout_s)
        while not out and b.t_s < end - 1e-12:
            b.step()
            out = b.take()
            if math.isfinite(self.speedup):
                ahead = (b.t_s - self._sim0) / self.speedup - (time.monotonic() - self._wall0)
                if ahead > 0.002:
                    time.sleep(ahead)
        return out

    def now(self) -> float:
        """Simulated time, s."""
        return self.board.t_s

    def close(self) -> None:
        """Nothing to release."""
