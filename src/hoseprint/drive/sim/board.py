"""The ``sim`` link: the board's own C core, in process, driving a plant written in Python.

:class:`SimBoard` loads the firmware's C core, ``hoseprint/drive/sim/native/libhpcore.so`` (built
when the package is installed, or by ``make firmware-host-lib``), through ctypes, fills its HAL
with a
:class:`Plant` (six DC gearmotor capstans with quantised absolute encoders, unloaded or, with
``plant="twin"``, loaded by the mechanics twin's tendon tensions, and a pump whose line
pressure follows :class:`PumpModel`), and advances simulated time one control period at a
time. :class:`SimLink` is the byte link over it (real time, ``speedup`` × real time, or as
fast as possible). The plant is :mod:`hoseprint.drive.sim.plant`, the board's records
:mod:`hoseprint.drive.sim.records`. The models: ``docs/protocol.md`` ("The sim board") and
``docs/hardware.md`` ("The sim plant").
"""

from __future__ import annotations

import ctypes as C
import math
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from hoseprint._checks import nonnegative
from hoseprint.drive.link import LinkError
from hoseprint.drive.mapping import DriveMap
from hoseprint.drive.protocol.wire import ResetCause
from hoseprint.drive.sim.hose import LineFill, PlantSpec, SwayingHose
from hoseprint.drive.sim.plant import MotorModel, Plant, PumpModel, StepperPlant
from hoseprint.drive.sim.records import AppliedLog, HoseLog, NozzleRecord, Record
from hoseprint.process import PumpLine
from hoseprint.robot import Robot
from hoseprint.twin import Twin

#: The C core's shared library, built at install time (setup.py) with the Makefile's flags
#: (``firmware/host_flags.mk``), or by ``make firmware-host-lib`` in a checkout.
# in a folder that is not a package, so that no module walk (pkgutil) takes it for a module
CORE_LIB = Path(__file__).resolve().with_name("native") / "libhpcore.so"
#: The core's sources in a checkout (an editable install); absent in an installed package.
SOURCE_CORE = Path(__file__).resolve().parents[4] / "firmware" / "core"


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
_MICROS = C.CFUNCTYPE(C.c_uint32, C.c_void_p)
_UART_TXS = C.CFUNCTYPE(C.c_uint8, C.c_void_p, C.POINTER(C.c_uint8), C.c_uint8)
_WRITE_BRAKE = C.CFUNCTYPE(None, C.c_void_p, C.c_uint8)
_LOCK = C.CFUNCTYPE(None, C.c_void_p)  # NULL here: the sim steps between frames

#: ok[i] of the HAL's read_encoders (firmware/core/hal.h): a good full read, a bad word
ENC_FULL, ENC_BAD = 2, 0


class _Hal(C.Structure):
    """``hp_hal_t`` of ``firmware/core/hal.h``, field for field."""

    _fields_ = [
        ("ctx", C.c_void_p), ("n_channels", C.c_uint8), ("millis", _MILLIS),
        ("read_encoders", _READ_ENC), ("write_motors", _WRITE_MOT), ("write_pump", _WRITE_PUMP),
        ("write_vibrators", _WRITE_VIB), ("read_loop_current_ua", _READ_UA),
        ("read_estop", _READ_ESTOP), ("uart_tx_byte", _UART_TX),
        ("platform_steps", _PLAT_STEPS), ("read_platform_limit", _READ_LIMIT),
        ("applied", _APPLIED),  # optional hook: the sim's applied record (AppliedLog)
        ("encoder_bits", C.c_uint8), ("reset_cause", C.c_uint8), ("micros", _MICROS),
        ("uart_tx_bytes", _UART_TXS), ("write_brake", _WRITE_BRAKE),
        ("lock", _LOCK), ("unlock", _LOCK),
    ]


def core_library() -> Path:
    """The C core's shared library the sim board loads."""
    return CORE_LIB


def _check_core(lib: Path) -> None:
    """A missing library, or one older than the checkout's sources, is an error that says how
    to build it (nothing is compiled at run time)."""
    if not lib.is_file():
        raise LinkError(
            f"the sim board runs the firmware's C core, and {lib} is missing: it is built when "
            f"hoseprint is installed (pip install needs gcc), or in a checkout by `make "
            f"firmware-host-lib`")
    sources = list(SOURCE_CORE.glob("*.[ch]")) if SOURCE_CORE.is_dir() else []
    if sources and lib == CORE_LIB:
        newest = max(sources, key=lambda p: p.stat().st_mtime)
        if newest.stat().st_mtime > lib.stat().st_mtime:
            raise LinkError(f"the sim board's C core {lib} is older than {newest}: rebuild it "
                            f"with `make firmware-host-lib` (or pip install again)")


_LIB_LOCK = threading.Lock()
_LIB: C.CDLL | None = None


def load_core(lib: Path = CORE_LIB) -> C.CDLL:
    """The core library (loaded once).

    Raises
    ------
    LinkError
        The library is missing, or older than the checkout's ``firmware/core`` sources.
    """
    global _LIB
    with _LIB_LOCK:
        if _LIB is not None and lib == CORE_LIB:
            return _LIB
        _check_core(lib)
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


FAULT_EVENTS = 256
"""Changes of the latched fault bits a :class:`SimBoard` keeps (``fault_events``)."""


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
        ``"dynamic"``: the hose sways by its dynamics (:class:`~hoseprint.drive.sim.hose.
        SwayingHose`), driven by the capstans' lengths every control period; its tensions
        load the motors. Or a :class:`~hoseprint.drive.sim.hose.PlantSpec` (the plant, its
        robot, whether the line starts full, the mortar). A plant with a hose has a line
        that the pump fills (priming) and :meth:`empty_hose` empties.
    twin
        The twin of the ``"twin"`` or ``"dynamic"`` plant (another mount's gravity ...); its
        fill is the line's once the pump or :meth:`empty_hose` changes it.
    platform_start_m
        With ``[drive.platform]``: where the carriage stands at power-up, m (default: the
        middle of the travel); the board does not know until it homes.
    plant_robot
        The simulated machine's own robot (``drive measure --plant-robot``), default
        ``robot``: the plant's drive map (capstans, ``zero_counts``) and its default twin
        come from it, while the host configures the board from ``robot``, so the machine
        can differ from the robot file (mechanics, zeroing). Needs a plant with a hose.
    """

    def __init__(self, robot: Robot, n_channels: int = 6, motor: MotorModel | None = None,
                 pump: PumpModel | None = None, plant: str | PlantSpec = "ideal",
                 twin: Twin | None = None, platform_start_m: float | None = None,
                 plant_robot: Robot | None = None) -> None:
        spec = PlantSpec.of(plant, plant_robot)
        self.plant_spec = spec
        if twin is not None and not spec.has_hose:
            raise LinkError(f"a twin is only used by a plant with a hose ('twin', 'dynamic'), "
                            f"got plant={spec.kind!r}")
        # -- the plant robot (drive measure): the machine itself may differ from `robot` --
        truth = robot if spec.robot is None else spec.robot
        if truth.n_tendons != robot.n_tendons:
            raise LinkError(f"a plant robot needs {robot.n_tendons} tendons, got "
                            f"{truth.n_tendons}")
        m = DriveMap.from_robot(truth)
        line = hose = None
        if spec.has_hose:
            line = LineFill(PumpLine.from_robot(truth), spec.mortar_density_kg_m3,
                            full=spec.hose_full)
            twin = Twin(truth) if twin is None else twin
            if spec.hose_full:
                twin = twin.with_fill(line.fill_density_kg_m3)
            if spec.kind == "dynamic":
                hose = SwayingHose(twin, m.straight_m, 1.0 / truth.drive.control_hz)
                twin = None
        # -- end plant robot --
        if m.n_tendons > n_channels:
            raise LinkError(f"the sim board has {n_channels} channels, the robot has "
                            f"{m.n_tendons} tendons")
        section_of = tuple(int(s) for s in robot.tendon_end_section)
        offsets = robot.offsets_m[np.asarray(section_of)]
        self.plant = Plant(m, offsets, section_of, motor or MotorModel.from_drive(truth.drive),
                           pump or PumpModel(), robot.drive.pressure_full_scale_bar * 1000.0,
                           twin=twin, hose=hose, line=line)
        self.n = m.n_tendons
        self.n_channels = n_channels
        self.platform = self._platform_plant(m, platform_start_m)
        self._lib = load_core()
        self._core = C.create_string_buffer(self._lib.hp_core_sizeof())
        self.t_s = 0.0
        self.ms = 0
        self._ms_base = 0  # the rig's ms at the firmware's start: its millis() count from it
        self._t_base = 0.0  # ... and its time, s: micros() counts from it
        self._boot_end: float | None = None  # in the bootloader until this time (reset)
        #: external resets (:meth:`reset`) and the bytes the bootloader swallowed
        self.resets = 0
        self.bytes_lost_booting = 0
        self._tx = bytearray()
        self.applied_log = AppliedLog(self.n)
        self.hose_log = HoseLog()  # the plant's nozzle and fill at each applied set-point
        self.nozzle_record = NozzleRecord()  # the plant's nozzle every control period
        self.fault_events: deque[tuple[int, int]] = deque(maxlen=FAULT_EVENTS)
        self._cb = (*self._callbacks(), self._applied_callback())
        self._cb2 = self._more_callbacks()
        per_rev = int(m.counts_per_rev)
        bits = per_rev.bit_length() - 1 if per_rev & (per_rev - 1) == 0 else 0
        #: why the board "reset": a power-on (the AVR's MCUSR PORF)
        self.reset_cause = 1
        self._hal = _Hal(None, n_channels, *self._cb, bits, self.reset_cause, *self._cb2)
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
            return (self.ms - self._ms_base) & 0xFFFFFFFF

        def read_encoders(_ctx: int, counts: C.Array[C.c_int32], ok: C.Array[C.c_uint8],
                          n: int) -> None:
            enc = p.encoder_counts().tolist()  # Python ints and bools, not numpy scalars
            good = p.encoder_ok.tolist()
            for i in range(n):
                if i < self.n:
                    counts[i] = enc[i]
                    ok[i] = ENC_FULL if good[i] else ENC_BAD
                else:  # a channel without a tendon: parked mid-range
                    counts[i] = int(p.drive.counts_range // 2)
                    ok[i] = ENC_FULL

        def write_motors(_ctx: int, permille: C.Array[C.c_int16], n: int) -> None:
            k = min(n, self.n)
            p.duty[:k] = [permille[i] / 1000.0 for i in range(k)]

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

    def _more_callbacks(self) -> tuple[object, object, object]:
        """The HAL's microsecond clock, runs of reply bytes and the brakes."""
        p = self.plant

        def micros(_ctx: int) -> int:
            return round((self.t_s - self._t_base) * 1e6) & 0xFFFFFFFF

        def uart_tx_bytes(_ctx: int, data: C._Pointer[C.c_uint8], n: int) -> int:
            self._tx += C.string_at(data, n)
            return n

        def write_brake(_ctx: int, engaged: int) -> None:
            p.brake = bool(engaged)

        return _MICROS(micros), _UART_TXS(uart_tx_bytes), _WRITE_BRAKE(write_brake)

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
            if p.line is not None:  # the fill its twin carries (the line's, in steps)
                self.hose_log.record(index, self.ms, p.nozzle_b(), p.line.level)

        return _APPLIED(applied)

    def _record_faults(self) -> None:
        f = self.faults
        if not self.fault_events or self.fault_events[-1][1] != f:
            if f or self.fault_events:
                self.fault_events.append((self.ms, f))

    # -- the hose's mortar --------------------------------------------------------------
    def empty_hose(self) -> None:
        """Empty the line (cleaned out after a print): the plant's hose carries no mortar."""
        self.plant.empty_hose()

    def fill_hose(self) -> None:
        """Fill the line (primed by hand): the plant's hose full of the spec's mortar."""
        self.plant.fill_hose()

    @property
    def period_s(self) -> float:
        """The control period, s (``1 / control_hz`` of the core)."""
        return 1.0 / self._lib.hp_core_control_hz(self._core)

    # -- an external reset (the reset button, or DTR on a stock Mega's USB bridge) --------------
    def reset(self, boot_s: float = 0.0, cause: int = 2) -> None:
        """Reset the board as its reset pin does: the outputs drop at once (motors at 0, pump
        and vibrators off, no step pulses), the bootloader runs for ``boot_s`` seconds of
        simulated time (bytes from the host are lost meanwhile, :attr:`bytes_lost_booting`),
        then the firmware starts from its beginning: unconfigured, no faults, an empty queue,
        no applied index, its millisecond clock from 0. The plant is not reset: the hose, the
        capstans and the absolute encoders are where they were (a loaded hose moves while the
        motors are off, as it would on the rig).

        Parameters
        ----------
        boot_s
            The bootloader's time before the firmware starts, s (≥ 0).
        cause
            What the AVR's ``MCUSR`` then says (``ResetCause`` bits; 2: ``EXTERNAL``, the
            reset pin), reported by the firmware in ``HELLO_REPLY`` and ``STATUS_REPLY``.
        """
        nonnegative("boot_s", boot_s, error=LinkError)
        p = self.plant
        p.duty[:] = 0.0
        p.pump_on, p.pump_permille, p.vibrators = False, 0, 0
        self._tx.clear()
        self.resets += 1
        self.reset_cause = int(cause)
        self._hal.reset_cause = self.reset_cause
        self._boot_end = self.t_s + float(boot_s)
        if boot_s == 0:
            self._start_firmware()

    @property
    def booting(self) -> bool:
        """In the bootloader after a :meth:`reset` (the firmware not yet started)."""
        return self._boot_end is not None

    def _start_firmware(self) -> None:
        self._boot_end = None
        self._ms_base = self.ms
        self._t_base = self.t_s
        self._last_applied = None
        self.reset_cause = int(ResetCause.EXTERNAL)  # MCUSR's EXTRF: the reset pin
        self._hal.reset_cause = self.reset_cause
        self._lib.hp_core_init(self._core, C.byref(self._hal))

    def feed(self, data: bytes) -> None:
        """Bytes from the host, as the UART receives them (transmission time neglected)."""
        if self._boot_end is not None:
            self.bytes_lost_booting += len(data)
            return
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
        nozzle = self.plant.nozzle_b()
        if nozzle is not None:
            self.nozzle_record.append(self.ms, nozzle)
        if self._boot_end is not None:  # the bootloader: the firmware is not running
            if self.t_s < self._boot_end - 1e-12:
                self.steps += 1
                return
            self._start_firmware()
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

    @property
    def last_applied_index(self) -> int | None:
        """The core's ``last_applied_index`` (None before the first, and while booting)."""
        k = int(self._lib.hp_core_last_applied_index(self._core))
        return None if k == 0xFFFFFFFF or self.booting else k

    @property
    def board_ms(self) -> int:
        """The firmware's millisecond clock (from 0 at power-up and after each reset)."""
        return (self.ms - self._ms_base) & 0xFFFFFFFF


#: The most simulated time a :class:`SimLink` runs the board without reading the host's bytes
#: when it is behind the wall clock, s (a quarter of the 200 ms watchdog).
CATCH_UP_S = 0.05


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
        """In paced mode the board runs on while the host is busy: step it towards the wall
        clock, at most :data:`CATCH_UP_S` at a time, between which the host's bytes are
        taken. A board that cannot keep the pace (a ``speedup`` beyond what this machine
        simulates) falls behind the wall clock instead of running blind past its watchdog:
        it runs as fast as it can, in step with the host (``docs/protocol.md``, "The sim
        board")."""
        if not math.isfinite(self.speedup):
            return
        b = self.board
        target = self._sim0 + (time.monotonic() - self._wall0) * self.speedup
        for _ in range(round(CATCH_UP_S / b.period_s)):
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

    @property
    def paced_by_host(self) -> bool:
        """True at ``"max"``: simulated time passes only while the host reads, in lock-step
        with it (a busy host cannot starve the board; no link thread is needed)."""
        return not math.isfinite(self.speedup)

    def close(self) -> None:
        """Nothing to release."""
