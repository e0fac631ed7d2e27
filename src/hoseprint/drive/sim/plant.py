"""The sim board's plant: what its C core drives through the HAL.

:class:`Plant` holds six DC gearmotor capstans (:class:`MotorModel`) with quantised absolute
encoders, unloaded or, with ``plant="twin"``, loaded by the mechanics twin's tendon tensions,
or, with ``plant="dynamic"``, by the swaying hose's (:class:`~hoseprint.drive.sim.hose.
SwayingHose`), a line that priming fills with mortar (:class:`~hoseprint.drive.sim.hose.
LineFill`), and a pump whose line pressure follows :class:`PumpModel` (with
:class:`PressureFaults` injected on request); :class:`StepperPlant` is the platform axis'
stepper driver and limit switch. :class:`~hoseprint.drive.sim.board.SimBoard` advances them one
control period at a time. The models: ``docs/hardware.md`` ("The sim plant") and
``docs/dynamics.md`` ("The dynamic plant").
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from hoseprint._checks import integer, nonnegative, positive
from hoseprint._types import F64
from hoseprint.drive.link import LinkError
from hoseprint.drive.mapping import DriveMap, PlatformMap
from hoseprint.drive.sim.hose import PLANTS, LineFill, SwayingHose
from hoseprint.drive.sim.records import Record
from hoseprint.robot import Drive
from hoseprint.twin import Twin, TwinResult, TwinUnreachableError

__all__ = ["PLANTS", "MotorModel", "Plant", "PressureFaults", "PumpModel", "StepperPlant"]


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
            if getattr(self, key) is not None:
                nonnegative(key, getattr(self, key), error=LinkError)
        for key in ("blocked_bar", "blocked_tau_s", "overpressure_rate_bar_per_s"):
            positive(key, getattr(self, key), error=LinkError)
        integer("lost_signal_ua", self.lost_signal_ua, 0, 3999, error=LinkError)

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
    the tensions are held. With a ``hose`` (``plant="dynamic"``) they carry the swaying
    hose's, stepped every period with the capstans' lengths. Without either (``"ideal"``)
    the tendons carry no load. With a ``line``, the pump fills it (and the hose, whose twin
    is then refilled, :class:`~hoseprint.drive.sim.hose.LineFill`).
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
    hose: SwayingHose | None = None
    line: LineFill | None = None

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
        #: the brake output (the board's write_brake): engaged, the capstans of a drive with
        #: brakes (``brakes``) do not turn whatever the load
        self.brake = True
        self.brakes = True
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
        # bend_rad's sections without a twin, worked out once (it runs every control period
        # while the pump runs): per section its tendons, their offset and their number
        self._bend_sections = tuple(
            (tuple(idx), float(self.offsets_m[idx[0]]), len(idx))
            for idx in ([i for i, k in enumerate(self.section_of) if k == s]
                        for s in set(self.section_of)))
        # ... and its last value, with the capstan positions it is of (their bytes): a hose
        # at rest (the priming's hold, minutes of it) has the same bend period after period
        self._bend_last: tuple[bytes, float] = (b"", 0.0)
        if self.hose is not None:
            self.tensions_n = self.hose.tensions_n.copy()
        if self.twin is not None:
            self.solve_twin()  # compiles the solver now, not while a host waits on the link

    def tendon_lengths_m(self) -> F64:
        """The tendon lengths the encoders read, m."""
        return self.drive.counts_to_lengths(self.encoder_counts())

    def capstan_lengths_m(self) -> F64:
        """The tendon lengths the capstans hold now (their float positions), m."""
        d = self.drive
        return d.straight_m + (self.position - d.zero_counts) * (d.direction
                                                                 * d.metres_per_count)

    # -- the hose: its nozzle, its fill --------------------------------------------------
    def nozzle_b(self) -> F64 | None:
        """Where the plant's nozzle is, m in B: the swaying hose's now, or the twin's last
        equilibrium; None for the ideal plant."""
        if self.hose is not None:
            return self.hose.nozzle_b
        if self.twin_state is not None:
            return np.asarray(self.twin_state.position_b, dtype=np.float64)
        return None

    @property
    def fill_fraction(self) -> float | None:
        """How full the hose is, 0 … 1 (None: the plant has no line)."""
        return None if self.line is None else self.line.hose_fraction

    def empty_hose(self) -> None:
        """The line cleaned out: the hose empty (its twin refilled with nothing)."""
        if self.line is not None and self.line.empty():
            self._refill()

    def fill_hose(self) -> None:
        """The line primed by hand: the hose full."""
        if self.line is not None and self.line.fill():
            self._refill()

    def _refill(self) -> None:
        assert self.line is not None
        rho = self.line.fill_density_kg_m3
        if self.hose is not None:
            self.hose.refill(rho)
        if self.twin is not None:
            self.twin = self.twin.with_fill(rho)
            self.solve_twin()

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
        key = self.position.tobytes()
        if key == self._bend_last[0]:  # the same positions: the same bend
            return self._bend_last[1]
        # in Python floats, element by element, as numpy would: (position - zero) * mpc, its
        # square, summed left to right from 0 (numpy's sum of fewer than 8 values)
        mpc = self.drive.metres_per_count
        dl = [(x - z) * mpc for x, z in zip(self.position.tolist(),
                                            self.drive.zero_counts.tolist(), strict=True)]
        worst = 0.0
        for idx, d, k in self._bend_sections:
            sq = 0.0
            for i in idx:
                sq += dl[i] * dl[i]
            worst = max(worst, math.sqrt(2.0 * sq / k) / d)
        self._bend_last = (key, worst)
        return worst

    def advance(self, h: float) -> None:
        """Advance ``h`` seconds with the duties and the tensions held (exact for the
        first-order model); then, with a twin, solve it again when it is due."""
        tau = self.motor.tau_s
        if self.brake and self.brakes:  # held by the brakes: nothing turns
            self.speed_cps[:] = 0.0
        else:
            target = (self.duty - self.load_duty()) * self._w_nl
            e = math.exp(-h / tau)
            dv = self.speed_cps - target
            self.position += target * h + dv * tau * (1.0 - e)
            self.speed_cps = target + dv * e
        if self.hose is not None:
            self.hose.step(self.capstan_lengths_m(), h)
            self.tensions_n = self.hose.tensions_n
        elif self.twin is not None:
            self._since_solve_s += h
            moved = float(np.max(np.abs(self.encoder_counts() - self._solved_counts)))
            if (self._since_solve_s >= self.twin_period_s - 1e-12
                    or moved > self.twin_threshold_counts):
                self.solve_twin()
        if self.line is not None and self.pump_on:
            flow = self.pump.q_max_m3_h / 3600.0 * self.pump_permille / 1000.0
            if self.line.pump(flow, h):
                self._refill()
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


