"""The firmware ELF itself in simavr: handshake, a move, the faults and what each does.

``firmware/sim/hoseprint_sim`` runs ``firmware/build/hoseprint.elf`` (``make firmware
simavr-harness`` builds both; this module runs that make first and fails, never skips,
when it cannot) with UART0 on a pseudo-terminal and a plant on the pins: PWM + direction →
first-order motor/gearbox → capstan angle → AMT22 words on the SPI bus; a loop current on
A0; the e-stop contact on D38. The host side talks to it with pyserial and
:mod:`hoseprint.drive.protocol`. Replies are matched by their type and content, never by
the header ``SEQ``. docs/hardware.md ("simavr") has the plant and the timing.
"""

from __future__ import annotations

import os
import select
import struct
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import serial

from hoseprint.drive import protocol as P
from hoseprint.robot import Robot

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
ELF = Path(os.environ.get("HOSEPRINT_SIMAVR_ELF", ROOT / "firmware/build/hoseprint.elf"))
HARNESS = ROOT / "firmware/build/sim/hoseprint_sim"
ROBOT = Robot.prototype()
CONFIG = P.config_from_robot(ROBOT)
MID = 1 << 25  # the encoder's own zero: the middle of the 2^26 counts (docs/hardware.md)
#: The wall-clock time a wait on the harness's simulated clock may take at most, s: the
#: harness paces simulated time to wall time and lags (never leads) on a loaded host, so a
#: wait of a few simulated seconds that takes this long means a stalled harness: it fails.
WALL_TIMEOUT_S = 60.0


def make_firmware() -> None:
    """``make firmware simavr-harness``: fails (never skips) when it cannot build them."""
    r = subprocess.run(["make", "-s", "firmware", "simavr-harness"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, f"make firmware simavr-harness failed:\n{r.stdout}\n{r.stderr}"
    assert ELF.is_file() and HARNESS.is_file()


@pytest.fixture(scope="module")
def built() -> None:
    make_firmware()


class Board:
    """The harness process, its pty opened with pyserial, and a host-side sequence counter."""

    def __init__(self, *harness_args: str) -> None:
        self.proc = subprocess.Popen([str(HARNESS), *harness_args, str(ELF)],
                                     stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, bufsize=1)
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("pty "):
                break
        else:
            raise AssertionError(f"the harness ended without a pty (rc {self.proc.wait()})")
        self.port = serial.Serial(line.split()[1], 250000, timeout=0)
        self.parser = P.Parser()
        self.seq = 0
        self.rt_seq = 0  # real-time commands' own SEQs: outside the window
        self.replies: list[Any] = []

    def close(self) -> None:
        self.port.close()
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.write("quit\n")
            self.proc.stdin.flush()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def raw(self, cmd: int, payload: bytes) -> int:
        seq = self.seq
        self.port.write(P.encode(seq, cmd, payload))
        self.seq = (self.seq + 1) & 0xFF
        return seq

    def send(self, msg: Any) -> int:
        return self.raw(msg.CMD, msg.pack())

    def _read(self) -> list[Any]:
        got = [P.decode(f) for f in self.parser.feed(self.port.read(4096))]
        self.replies += got
        return got

    def wait_for(self, match: Callable[[Any], bool], timeout_s: float = 2.0,
                 heartbeat: bool = True) -> Any:
        """The first reply that ``match`` accepts; HEARTBEATs every 50 ms while waiting.
        Between reads it waits for the pty to have bytes (``select``), at most until the next
        heartbeat is due."""
        t0 = last = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            for r in self._read():
                if match(r):
                    return r
            now = time.monotonic()
            if heartbeat and now - last > 0.05:
                self.send(P.Heartbeat())
                last = now
            due = min(t0 + timeout_s, last + 0.05 if heartbeat else t0 + timeout_s)
            select.select([self.port.fileno()], [], [], max(0.0, due - now))
        raise AssertionError(f"no matching reply in {timeout_s} s; got {self.replies[-5:]}")

    def ack(self, msg: Any) -> Any:
        """Send ``msg``; its ACK or NAK (matched by the ``seq`` field of the payload)."""
        seq = self.send(msg)
        return self.wait_for(lambda r: isinstance(r, (P.Ack, P.Nak)) and r.seq == seq)

    def rt(self, msg: Any) -> Any:
        """A real-time command (ESTOP, HOLD, CLEAR): its RT_REPLY, matched by SEQ and command.
        It takes no window SEQ (its own counter)."""
        seq = self.rt_seq
        self.rt_seq = (seq + 1) & 0xFF
        self.port.write(P.encode(seq, msg.CMD, msg.pack()))
        return self.wait_for(lambda r: isinstance(r, P.RtReply) and r.seq == seq
                             and r.cmd == msg.CMD)

    def hello(self) -> Any:
        self.send(P.Hello())
        return self.wait_for(lambda r: isinstance(r, P.HelloReply))

    def status(self) -> Any:
        self.replies.clear()
        self.send(P.Status())
        return self.wait_for(lambda r: isinstance(r, P.StatusReply))

    def status_until(self, match: Callable[[Any], bool], timeout_s: float = 1.0) -> Any:
        """STATUS every 5 ms of simulated time until a reply ``match`` accepts (an input is
        sampled once per control step, the pressure every 10 ms); the last reply if none did
        by ``timeout_s`` of simulated time (the harness's clock: a loaded host slows it, not
        the check)."""
        end_us = self.state()["t_us"] + round(timeout_s * 1e6)
        s = self.status()
        while not match(s):
            if self.wait_sim_us(5000)["t_us"] >= end_us:
                return self.status()
            s = self.status()
        return s

    def sim(self, line: str) -> str:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return self.proc.stdout.readline().strip()

    def state(self) -> dict[str, Any]:
        """The harness's view: simulated µs, the plant's counts and duties (per mille)."""
        words = self.sim("state").split()
        assert words[0] == "state", words
        kv = dict(w.split("=") for w in words[1:])
        return {"t_us": int(kv["t_us"]), "last_rx_us": int(kv["last_rx_us"]),
                "last_tx_us": int(kv["last_tx_us"]),
                "zero_since_us": int(kv["zero_since_us"]),
                "counts": [int(v) for v in kv["counts"].split(",")],
                "duty": [int(v) for v in kv["duty"].split(",")],
                "pump": [int(v) for v in kv["pump"].split(",")],
                "steps": int(kv["enc_reads"]), "max_step_us": int(kv["max_step_us"]),
                "brake": int(kv["brake"]), "resets": int(kv["resets"]), "vib": int(kv["vib"]),
                "turns_pending": int(kv["turns_pending"])}

    def wait_state(self, match: Callable[[dict[str, Any]], bool], what: str,
                   heartbeat_us: int | None = None,
                   timeout_s: float = WALL_TIMEOUT_S) -> dict[str, Any]:
        """The harness's :meth:`state` until ``match`` accepts it: the state then. Each
        ``state`` is answered at the harness's next simulated millisecond (it reads its
        commands once a simulated ms), so the loop runs on the simulated clock, not on
        sleeps. With ``heartbeat_us``, a HEARTBEAT each that many simulated µs (the board's
        watchdog fed). Fails, saying ``what`` it waited for, after ``timeout_s`` of wall time."""
        t0 = time.monotonic()
        st = self.state()
        beat = st["t_us"]
        while not match(st):
            if time.monotonic() - t0 > timeout_s:
                raise AssertionError(f"{what}: not in {timeout_s} s of wall time; {st}")
            if heartbeat_us is not None and st["t_us"] - beat >= heartbeat_us:
                self.send(P.Heartbeat())
                beat = st["t_us"]
            st = self.state()
        return st

    def wait_sim_us(self, us: int, heartbeat_us: int | None = None) -> dict[str, Any]:
        """Until the harness's simulated clock has run ``us`` µs from now (``state``'s
        ``t_us``): the state then (:meth:`wait_state`)."""
        t_end = self.state()["t_us"] + us
        return self.wait_state(lambda st: st["t_us"] >= t_end, f"{us} us of simulated time",
                               heartbeat_us)

    def configure(self) -> None:
        self.hello()
        assert self.ack(CONFIG) == P.Ack(seq=self.seq - 1, code=P.AckCode.APPLIED)


@pytest.fixture
def board(built: None) -> Iterator[Board]:
    b = Board()
    try:
        yield b
    finally:
        b.close()


def start_move(b: Board, deltas: tuple[int, ...], duration_ms: int,
               pump_permille: int = 0) -> tuple[int, ...]:
    """Queue a move from the measured counts by ``deltas`` over ``duration_ms``, RUN it."""
    here = b.status().encoder_counts
    target = tuple(c + d for c, d in zip(here, deltas, strict=True))
    flags = P.Setpoint.PUMP_ON if pump_permille else 0
    for index, t_ms, counts in ((0, 0, here), (1, duration_ms, target)):
        sp = P.Setpoint(index, t_ms, counts, pump_permille=pump_permille, flags=flags)
        assert b.ack(sp).code == P.AckCode.APPLIED
    assert isinstance(b.ack(P.Run()), P.Ack)
    return target


def test_handshake_and_config_crc(board: Board) -> None:
    h = board.hello()
    assert (h.protocol_version, h.fw_major, h.fw_minor, h.fw_patch) == (2, 0, 2, 0)
    assert h.n_tendons == 6 and h.queue_capacity == 64
    # the encoder's bits, why it last reset (the harness powers it on), the set-point rate
    assert h.encoder_bits == 12 and h.reset_cause == P.ResetCause.POWER_ON
    assert h.max_setpoint_hz == 100
    assert h.config_crc == 0  # fresh board: not configured
    assert board.ack(CONFIG) == P.Ack(seq=board.seq - 1, code=P.AckCode.APPLIED)
    h = board.hello()
    assert h.config_crc == P.config_crc(ROBOT) == CONFIG.crc32
    assert h.n_tendons == ROBOT.n_tendons
    # the encoders were read over SPI: the plant starts at the encoder's zero (turn 0,
    # position 0), which the board maps to the middle of the range
    s = board.status()
    assert s.faults == 0 and s.encoder_counts == (MID,) * 6
    assert list(s.encoder_counts) == board.state()["counts"]


# Tolerance of the move: the plant has no friction or load, so the PI loop (kp 2 per mille
# per count, ki 10 per mille per count-second, the prototype's) settles to the resolution
# of its output: one OCR step is 1000/400 = 2.5 per mille, i.e. 1.25 counts of error at
# kp 2 (below that the duty truncates to 0), plus one count of encoder quantisation.
TOL_COUNTS = 3


def settle(board: Board, target: tuple[int, ...], end_ms: int,
           timeout_s: float = 8.0) -> tuple[Any, int]:
    """STATUS until the job clock passed ``end_ms`` and every tendon stayed within
    TOL_COUNTS of ``target`` for 300 ms of board time; the last reply and its error."""
    since = None
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        s = board.status()
        err = max(abs(e - t) for e, t in zip(s.encoder_counts, target, strict=True))
        if s.job_ms >= end_ms and err <= TOL_COUNTS:
            since = s.board_ms if since is None else since
            if s.board_ms - since >= 300:
                return s, err
        else:
            since = None
        board.wait_sim_us(20_000)
    raise AssertionError(f"not settled in {timeout_s} s: {s.encoder_counts} vs {target}")


def test_short_move_reaches_targets(board: Board) -> None:
    board.configure()
    here = board.status().encoder_counts
    deltas = (1000, -1000, 500, 0, 200, -50)  # at most 2500 counts/s < 3618 (speed limit)
    plan = [(0, 0, here)] + [
        (k, 200 * k, tuple(c + d * k // 2 for c, d in zip(here, deltas, strict=True)))
        for k in (1, 2)
    ]
    for index, t_ms, counts in plan:
        assert board.ack(P.Setpoint(index, t_ms, counts)).code == P.AckCode.APPLIED
    assert isinstance(board.ack(P.Run()), P.Ack)
    target = plan[-1][2]
    s, err = settle(board, target, 400)
    assert s.faults == 0 and s.last_applied_index == 2
    assert err <= TOL_COUNTS, (s.encoder_counts, target)
    # the board's SPI reading is the plant's angle (same counts when at rest)
    st = board.state()
    assert max(abs(a - b) for a, b in zip(st["counts"], s.encoder_counts, strict=True)) <= 1


def test_turns_counted_across_revolutions(board: Board) -> None:
    # 4500 counts is more than a revolution (4096) each way: five of six encoders are read
    # as a 2-byte position each step and their turns counted from its wrap, one in full
    # (round robin), so both wraps and both kinds of read are crossed
    board.configure()
    deltas = (4500, -4500, 0, 0, 0, 0)  # 3000 counts/s over 1.5 s, < 3618
    target = start_move(board, deltas, 1500)
    s, err = settle(board, target, 1500)
    assert s.faults == 0 and err <= TOL_COUNTS, (s.encoder_counts, target)
    assert s.encoder_counts[0] // 4096 == MID // 4096 + 1  # one turn up (position 404)
    assert s.encoder_counts[1] // 4096 == MID // 4096 - 2  # two turns down (position 3692)
    st = board.state()
    assert max(abs(a - b) for a, b in zip(st["counts"], s.encoder_counts, strict=True)) <= 1


def test_control_rate_holds_1_khz_during_a_six_tendon_move(board: Board) -> None:
    # Issue 8: six position loops at >= 1 kHz. A set-point every 30 ms (33 per second, near
    # the job runner's 50) on all six tendons, so that the count includes the steps that
    # apply a set-point (a new segment on six ramps). Steps are counted by the harness as
    # chip-select 0 falls (one per step) against simulated time, over > 1 s of the move.
    board.configure()
    here = board.status().encoder_counts
    sign = (1, -1, 1, -1, 1, -1)
    # 1.8 s (61 set-points fill the queue), 667 counts/s on every tendon (< 3618, the speed
    # limit): the count needs 1.05 s of it, the rest is margin for a loaded host (the
    # harness keeps simulated time near wall time; the waits and reads around the count can
    # take longer than they say)
    for k in range(61):
        counts = tuple(c + s_ * 20 * k for c, s_ in zip(here, sign, strict=True))
        assert board.ack(P.Setpoint(k, 30 * k, counts)).code == P.AckCode.APPLIED
    assert isinstance(board.ack(P.Run()), P.Ack)
    board.wait_sim_us(100_000, heartbeat_us=50_000)  # the move under way
    board.sim("resetmax")
    a = board.state()
    # heartbeats only, each 50 ms of simulated time (no STATUS polling, which adds its own
    # parse cost)
    board.send(P.Heartbeat())
    b = board.wait_state(lambda st: st["t_us"] - a["t_us"] >= 1_050_000,
                         "1.05 s of the move", heartbeat_us=50_000)
    assert all(d != 0 for d in b["duty"]), b  # still moving at the end of the count
    rate = (b["steps"] - a["steps"]) / ((b["t_us"] - a["t_us"]) / 1e6)
    assert rate >= 990.0, (rate, b["max_step_us"])
    # and no tick lost: a lost one shows as an interval of 2 ms. A step can start late by
    # the frame parsed before it (bytes are handled between steps), so one interval is
    # up to a frame's handling longer than 1 ms and the next as much shorter.
    assert b["max_step_us"] < 2000, b


def test_lost_host_stops_the_pump_within_200_ms_and_holds_the_hose(board: Board) -> None:
    board.configure()
    start_move(board, (3000,) * 6, 3000, pump_permille=500)  # 1000 counts/s, pump at half
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.3:  # moving, STATUS polled, heartbeats flowing
        board.status()
    assert board.sim("resetmax") == "ok resetmax"  # the step intervals from here on
    board.send(P.Heartbeat())
    st = board.wait_sim_us(200_000, heartbeat_us=50_000)
    assert all(d != 0 for d in st["duty"]), st
    assert st["pump"] == [1, 500 * 255 // 1000], st  # enable pin high, OCR2B = 127
    # silence: no byte from now on, for 1.5 s of simulated time
    st = board.wait_state(lambda st: st["t_us"] - st["last_rx_us"] > 1_500_000,
                          "1.5 s of silence")
    # the pump went off with the fault (docs/safety.md: a lost host stops the pump at once
    # and the tendons along their path); the motors stay powered and hold the hose where
    # the stop ended: the brakes released, the counts still (no duty is 0 needed: the
    # loops hold against the plant's zero load with little output)
    assert st["pump"][0] == 0 and st["brake"] == 0, st
    a = board.state()["counts"]
    b = board.wait_sim_us(300_000)["counts"]
    assert max(abs(x - y) for x, y in zip(a, b, strict=True)) <= 2, (a, b)
    s = board.status()
    assert s.faults & P.Fault.WATCHDOG and s.state == P.State.FAULTED
    assert not s.flags & P.StatusFlag.DEENERGISED
    assert board.rt(P.Clear()).done
    s = board.status()
    assert s.faults == 0 and not s.flags & P.StatusFlag.DEENERGISED


def test_estop_pin_faults_and_stops(board: Board) -> None:
    board.configure()
    start_move(board, (3000,) * 6, 3000)
    board.status()
    assert all(d != 0 for d in board.state()["duty"])
    assert board.sim("estop 1") == "ok estop 1"
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults == P.Fault.ESTOP and s.state == P.State.FAULTED
    assert s.motor_permille == (0,) * 6 and board.state()["duty"] == [0] * 6
    assert s.flags & P.StatusFlag.DEENERGISED and board.state()["brake"] == 1  # brakes on
    # CLEAR is refused while the contact is open, accepted once it is closed again
    assert board.rt(P.Clear()).reason == P.NakReason.FAULTED
    board.sim("estop 0")
    assert board.rt(P.Clear()).done
    assert board.state()["brake"] == 0  # energised again, holding where the hose is


def test_setpoint_past_travel_naks_limit_and_latches(board: Board) -> None:
    board.configure()
    here = board.status().encoder_counts
    start_move(board, (2000,) * 6, 3000)
    board.status()
    assert any(d != 0 for d in board.state()["duty"])
    counts = list(here)
    counts[2] = CONFIG.max_counts[2] + 1  # tendon 3, one count past its travel
    payload = struct.pack("<II6iHB", 2, 3500, *counts, 0, 0)  # the raw frame, no host check
    seq = board.raw(P.Cmd.SETPOINT, payload)
    r = board.wait_for(lambda r: isinstance(r, (P.Ack, P.Nak)) and r.seq == seq)
    assert r == P.Nak(seq=seq, reason=P.NakReason.LIMIT)
    s = board.status()
    assert s.faults == P.Fault.LIMIT and s.state == P.State.FAULTED
    # a refused target holds: the job stops along its path, the motors stay powered
    assert not s.flags & P.StatusFlag.DEENERGISED and board.state()["brake"] == 0


def test_loop_current_and_encoder_faults(board: Board) -> None:
    board.configure()
    s = board.status()
    # 12 mA is mid-scale: 12.5 bar of 25. One ADC step is 625/32 = 19.5 uA = 30.5 mbar; the
    # board truncates (ADC * 625 / 32), and simavr converts with 1023 where the datasheet
    # has 1024 (3.0 V -> 613, not 614): two steps of tolerance
    step = 625 / 32 * 25000 / 16000
    assert abs(s.pressure_mbar - 12500) <= 2 * step, s.pressure_mbar
    board.sim("current 3000")  # 3 mA < 3.6 mA: a broken loop
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults & P.Fault.PRESSURE_SIGNAL and s.pressure_mbar == 0
    assert not s.flags & P.StatusFlag.DEENERGISED  # a pressure fault holds
    board.sim("current 12000")
    board.status_until(lambda s: s.pressure_mbar > 0)
    assert board.rt(P.Clear()).done
    board.sim("encfail 4 1")  # encoder 5 answers 0xFF: its parity check fails
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults == P.Fault.ENCODER
    assert s.flags & P.StatusFlag.DEENERGISED and board.state()["brake"] == 1


# -- the platform axis (docs/hardware.md, "simavr": the stepper plant) -----------------------
PLATFORM_ROBOT = Robot.from_file(ROOT / "examples/robot_platform.toml")
PLATFORM_CONFIG = P.config_from_robot(PLATFORM_ROBOT)
PM = PLATFORM_CONFIG.platform
assert PM is not None


def platform(b: Board) -> dict[str, float]:
    """The harness's stepper plant: the carriage (steps), the switch, pulses, shortest pulse."""
    words = b.sim("platform").split()
    assert words[0] == "platform", words
    kv = dict(w.split("=") for w in words[1:])
    return {"pos": int(kv["pos"]), "switch": int(kv["switch"]), "pulses": int(kv["pulses"]),
            "min_pulse_us": float(kv["min_pulse_us"])}


def home(b: Board, start_steps: int) -> Any:
    """CONFIG with the axis, the carriage ``start_steps`` above the switch's trip point,
    HOME, and the STATUS once homed."""
    b.hello()
    assert b.ack(PLATFORM_CONFIG) == P.Ack(seq=b.seq - 1, code=P.AckCode.APPLIED)
    assert b.sim(f"platform {PM.home_steps + start_steps} {PM.home_steps} min").startswith("ok")
    assert b.ack(P.Home()).code == P.AckCode.APPLIED
    done = P.PlatformFlag.HOMED

    def homed(s: Any) -> bool:
        return s.platform_flags is not None and s.platform_flags & 3 == done
    # at the 0.005 m/s homing speed (1600 steps/s) and back by 1600 steps: ~2 s
    s = b.status_until(homed, timeout_s=4.0 + start_steps / PM.homing_speed_sps)
    assert homed(s), s
    return s


def test_platform_homes_to_the_switch(board: Board) -> None:
    s = home(board, 1600)
    assert s.faults == 0 and s.platform_steps == PM.min_steps == 0
    p = platform(board)
    # the board took the switch's position when its debounced input (3 reads, 1 ms apart)
    # saw it: up to 4 ms at 1.6 steps/ms past the trip point
    assert -8 <= p["pos"] <= 1 and p["switch"] == 0
    # the pulses from timer 1: 5 µs wide (the robot file's step_pulse_us), one per step
    assert p["min_pulse_us"] >= 5.0 and p["pulses"] >= 1600 + 1600


def test_platform_follows_a_move(board: Board) -> None:
    home(board, 800)
    before = platform(board)["pos"]
    here = board.status().encoder_counts
    # 0.01 m (3200 steps) in 1 s: 3200 steps/s, within 0.025 m/s (8000 steps/s); the board
    # ramps up and down within 0.1 m/s² (32 000 steps/s²)
    for index, t_ms, steps in ((0, 0, 0), (1, 1000, 3200)):
        assert board.ack(P.Setpoint(index, t_ms, here, platform_steps=steps)).code == 0
    assert isinstance(board.ack(P.Run()), P.Ack)

    def there(s: Any) -> bool:
        return s.platform_steps == 3200 and not s.platform_flags & P.PlatformFlag.MOVING
    s = board.status_until(there, timeout_s=4.0)
    assert there(s) and s.faults == 0
    assert platform(board)["pos"] - before == 3200  # every pulse on the pin, signed by DIR


def test_platform_limit_switch_and_travel_faults(board: Board) -> None:
    home(board, 400)
    here = board.status().encoder_counts
    # a platform target past the travel, as a raw frame (the host would refuse it)
    payload = P.Setpoint(0, 0, here).pack() + struct.pack("<i", PM.max_steps + 1)
    seq = board.raw(P.Cmd.SETPOINT, payload)
    r = board.wait_for(lambda r: isinstance(r, (P.Ack, P.Nak)) and r.seq == seq)
    assert r == P.Nak(seq, P.NakReason.LIMIT)
    assert board.status().faults == P.Fault.PLATFORM
    assert board.rt(P.Clear()).done
    s = board.status()
    assert s.faults == 0 and s.platform_flags & P.PlatformFlag.HOMED
    # the switch hit outside homing (the harness moves it onto the carriage)
    pos = platform(board)["pos"]
    assert board.sim(f"platform {pos} {pos + 10} min").startswith("ok")
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults == P.Fault.PLATFORM
    assert not s.platform_flags & P.PlatformFlag.HOMED and s.platform_flags & P.PlatformFlag.SWITCH
    # refused until homed again
    payload = P.Setpoint(5, 0, here).pack() + struct.pack("<i", 0)
    assert board.rt(P.Clear()).done
    seq = board.raw(P.Cmd.SETPOINT, payload)
    r = board.wait_for(lambda r: isinstance(r, (P.Ack, P.Nak)) and r.seq == seq)
    assert r == P.Nak(seq, P.NakReason.NOT_HOMED)


def control_rate_with_the_platform(board: Board, sps: int) -> tuple[float, dict, int]:
    """The six-tendon move of the test above with the platform moving at ``sps`` steps/s
    (after a ramp at 80 % of its acceleration): the control steps per second, the last
    harness state and the platform's pulses, over one second of simulated time."""
    home(board, 200)
    here = board.status().encoder_counts
    sign = (1, -1, 1, -1, 1, -1)
    acc = 0.8 * PM.max_accel_sps2
    t_up = sps / acc if sps else 0.0
    for k in range(61):  # 1.8 s (a set-point every 30 ms: 61 fill the queue), 667 counts/s
        counts = tuple(c + s_ * 20 * k for c, s_ in zip(here, sign, strict=True))
        t = 0.03 * k
        plat = round(0.5 * acc * min(t, t_up) ** 2 + sps * max(0.0, t - t_up))
        assert board.ack(P.Setpoint(k, 30 * k, counts, platform_steps=plat)).code == 0
    assert isinstance(board.ack(P.Run()), P.Ack)
    board.wait_sim_us(100_000, heartbeat_us=50_000)  # the move under way
    board.sim("resetmax")
    a, pa = board.state(), platform(board)
    board.send(P.Heartbeat())
    b = board.wait_state(lambda st: st["t_us"] - a["t_us"] >= 1_000_000, "1 s of the move",
                         heartbeat_us=50_000)
    pb = platform(board)
    assert all(d != 0 for d in b["duty"]), b
    assert board.status().faults == 0
    rate = (b["steps"] - a["steps"]) / ((b["t_us"] - a["t_us"]) / 1e6)
    return rate, b, pb["pulses"] - pa["pulses"]


# The control rate with the platform axis configured (simulated cycles), standing and moving
# at half and full speed: the 1 kHz of the six loops, as in the tendon-only test. The
# step generator (a root only inside the speed window, 16-bit integration) and the board's
# step timer (two interrupts a platform step, ~75 cycles) fit beside the loops since the
# encoder reads (~3 050 cycles, from ~3 800) and the ramps were made cheaper: measured 1000.0
# steps a second at 0, 4000 and 8000 steps/s (927 and 863 before; docs/hardware.md, "Timing
# with the platform axis").
RATE_FLOOR = {0: 990.0, 4000: 990.0, 8000: 990.0}


@pytest.mark.parametrize("sps", sorted(RATE_FLOOR))
def test_control_rate_with_the_platform(board: Board, sps: int) -> None:
    rate, b, pulses = control_rate_with_the_platform(board, sps)
    if sps:
        assert pulses > 0.6 * sps  # the stepper ran most of the second
    else:
        assert pulses == 0
    assert rate >= RATE_FLOOR[sps], (rate, b["max_step_us"])
    assert b["max_step_us"] < 2000, b


# -- the faults the board finds itself (docs/safety.md), each injected in the harness -------
def amt_word(data14: int) -> int:
    """An AMT22 word with good check bits (K1 odd parity of the odd bits, K0 of the even):
    a word the line corrupted into another valid one."""
    v = data14 & 0x3FFF
    even = odd = 0
    for b in range(0, 14, 2):
        even ^= (v >> b) & 1
        odd ^= (v >> (b + 1)) & 1
    return v | (1 - odd) << 15 | (1 - even) << 14


def test_one_noisy_pressure_sample_is_no_fault_a_sustained_one_holds(board: Board) -> None:
    board.configure()
    assert board.sim("adcspike 21000") == "ok adcspike 21000"  # 26 bar in one conversion
    s = board.status_until(lambda s: s.faults != 0, timeout_s=0.3)
    assert s.faults == 0, s  # the median of three readings drops it
    board.sim("current 21000")  # over the full scale, for good
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults & P.Fault.OVER_PRESSURE, s
    # a pressure fault holds the hose: powered, brakes released
    assert not s.flags & P.StatusFlag.DEENERGISED and board.state()["brake"] == 0


def test_a_corrupted_encoder_word_is_not_used_three_in_a_row_de_energise(board: Board) -> None:
    board.configure()
    here = board.status().encoder_counts
    pos = (here[0] - MID) % 4096
    # one word with good check bits 1000 counts from the truth: not used (the rate limit),
    # no fault, no kick of the motor
    board.sim(f"encword 0 {amt_word(((pos + 1000) % 4096) << 2):x}")
    for _ in range(10):
        s = board.status()
        assert s.faults == 0 and abs(s.encoder_counts[0] - here[0]) <= 2, s
        assert abs(board.state()["duty"][0]) <= 50
    # a noisy line: every word random for 20 reads: ENCODER, motors off, brakes on
    board.sim("encnoise 0 20")
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults & P.Fault.ENCODER and s.flags & P.StatusFlag.DEENERGISED, s
    assert board.state()["brake"] == 1 and board.state()["duty"] == [0] * 6


def test_a_stuck_encoder_or_a_jammed_capstan_de_energise(board: Board) -> None:
    for inject in ("encstuck 1 1", "jam 1 1"):
        b = Board()
        try:
            b.configure()
            assert b.sim(inject).startswith("ok")
            start_move(b, (0, 2000, 0, 0, 0, 0), 1000)
            s = b.status_until(lambda s: s.faults != 0, timeout_s=3.0)
            # the loop saturates and nothing moves: STALL (or FOLLOWING, whichever is first)
            assert s.faults & (P.Fault.STALL | P.Fault.FOLLOWING), (inject, s)
            assert s.flags & P.StatusFlag.DEENERGISED and b.state()["brake"] == 1, inject
        finally:
            b.close()


def test_an_inverted_motor_or_a_load_beyond_it_runs_away(board: Board) -> None:
    for inject in ("invert 2 1", "load 2 1500"):
        b = Board()
        try:
            b.configure()
            here = b.status().encoder_counts[2]
            assert b.sim(inject).startswith("ok")
            if inject.startswith("invert"):
                start_move(b, (0, 0, 2000, 0, 0, 0), 1000)
            s = b.status_until(lambda s: s.faults != 0, timeout_s=3.0)
            assert s.faults & P.Fault.RUNAWAY, (inject, s)
            assert s.flags & P.StatusFlag.DEENERGISED and b.state()["brake"] == 1, inject
            # caught early: the tendon went a little way the wrong way, not to its limit
            assert abs(s.encoder_counts[2] - here) < 2000, (inject, s.encoder_counts[2], here)
        finally:
            b.close()


def test_the_estop_input_is_debounced_and_cuts_at_once(board: Board) -> None:
    board.configure()
    board.sim("estopblip 1500")  # 1.5 ms open: less than the three reads of the debounce
    s = board.status_until(lambda s: s.faults != 0, timeout_s=0.2)
    assert s.faults == 0, s
    board.sim("estopblip 5000")
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults == P.Fault.ESTOP and s.flags & P.StatusFlag.DEENERGISED
    assert board.state()["brake"] == 1


def test_a_hung_bus_resets_the_board_by_its_watchdog(board: Board) -> None:
    board.configure()
    assert board.hello().reset_cause == P.ResetCause.POWER_ON
    board.sim("spihang 1")  # the encoder read's busy-wait never ends
    t_hang = board.state()["t_us"]
    # the watchdog's reset, within 2 s of simulated time
    board.wait_state(lambda st: st["resets"] > 0 or st["t_us"] - t_hang > 2_000_000,
                     "a reset by the watchdog")
    board.sim("spihang 0")
    st = board.state()
    assert st["resets"] >= 1 and st["duty"] == [0] * 6 and st["brake"] == 1, st
    board.wait_sim_us(100_000)  # the reboot (the board's start-up) before anyone talks to it
    board.seq = 0  # a new session with the rebooted board
    h = board.hello()
    assert h.reset_cause & P.ResetCause.WATCHDOG and h.config_crc == 0, h
    s = board.status()
    assert s.reset_cause & P.ResetCause.WATCHDOG


def test_hold_and_estop_act_ahead_of_a_lost_frame_and_the_queue(board: Board) -> None:
    board.configure()
    start_move(board, (3000,) * 6, 3000)
    board.status()
    board.seq = (board.seq + 1) & 0xFF  # this SEQ is lost on the line: the window waits
    nak = board.ack(P.Heartbeat())
    assert nak == P.Nak(nak.seq, P.NakReason.OUT_OF_WINDOW)
    r = board.rt(P.Hold())  # still answered, and done, though the window is stuck
    assert r.done
    # the job clock slows to a stop along the path (STATUS is stuck behind the window too:
    # the plant's counts say it): still within 0.1 s of simulated time, well before the
    # move's end (3 s), powered
    def still() -> bool:
        a = board.state()
        b = board.wait_sim_us(100_000)
        return max(abs(x - y) for x, y in zip(a["counts"], b["counts"], strict=True)) <= 2
    t0 = time.monotonic()
    while not still() and time.monotonic() - t0 < 2.0:
        pass
    st = board.state()
    assert still() and st["brake"] == 0, st
    assert max(abs(c - MID) for c in st["counts"]) < 2900, st  # stopped short of the end
    assert board.rt(P.Estop()).done
    st = board.state()
    assert st["duty"] == [0] * 6 and st["brake"] == 1, st
