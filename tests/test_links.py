"""The host against the REAL C core: the sim link (lossy byte streams), limits on both
sides, the plant's step response, and the serial link over a pseudo-terminal pair."""

from __future__ import annotations

import itertools
import math
import os
import random
import select
import threading
import time
import tty
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hoseprint.drive.client.board import Board, BoardError, ConfigMismatchError
from hoseprint.drive.link import LinkError, SerialLink
from hoseprint.drive.mapping import DriveLimitError, DriveMap
from hoseprint.drive.protocol import (
    Ack,
    AckCode,
    Cmd,
    Fault,
    Hello,
    HelloReply,
    Nak,
    NakReason,
    Parser,
    Run,
    Setpoint,
)
from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.drive.sim.plant import MotorModel
from hoseprint.robot import Robot
from hoseprint.twin import Twin

ROOT = Path(__file__).resolve().parents[1]


class FaultyLink:
    """A link that loses, corrupts, duplicates and reorders whole writes and reads."""

    def __init__(self, inner: SimLink, seed: int, p: float) -> None:
        self.inner = inner
        self.rng = random.Random(seed)
        self.p = p
        self.held_out: bytes | None = None
        self.held_in: bytes | None = None
        self.counts = {"drop": 0, "flip": 0, "dup": 0, "swap": 0}

    def _mangle(self, data: bytes, direction: str) -> bytes:
        r = self.rng
        if not data:
            return data
        if r.random() < self.p:
            self.counts["drop"] += 1
            return b""
        b = bytearray(data)
        if r.random() < self.p:
            self.counts["flip"] += 1
            b[r.randrange(len(b))] ^= 1 << r.randrange(8)
        if r.random() < self.p:
            self.counts["dup"] += 1
            b = b + b
        held = self.held_out if direction == "out" else self.held_in
        if held is not None:  # release the held piece after this one: a reordering
            b += held
            held = None
        elif r.random() < self.p:
            self.counts["swap"] += 1
            held, b = bytes(b), bytearray()
        if direction == "out":
            self.held_out = held
        else:
            self.held_in = held
        return bytes(b)

    def write(self, data: bytes) -> None:
        self.inner.write(self._mangle(data, "out"))

    def read(self, timeout_s: float) -> bytes:
        return self._mangle(self.inner.read(timeout_s), "in")

    def now(self) -> float:
        return self.inner.now()

    def close(self) -> None:
        self.inner.close()


def sim(robot: Robot | None = None) -> tuple[Robot, SimBoard, SimLink]:
    robot = robot or Robot.prototype()
    board = SimBoard(robot)
    return robot, board, SimLink(board, speedup="max")


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_window_against_the_c_core_over_a_lossy_link_applies_each_setpoint_once(
        seed: int) -> None:
    """3 % of the writes and reads lost, 3 % with a flipped bit, 3 % duplicated, 3 % swapped
    with the next one; a 0.5 m move of ~200 set-points (more than the queue's 64, so the
    board answers QUEUE_FULL)."""
    robot, sb, link = sim()
    faulty = FaultyLink(link, seed, 0.03)
    board = Board(faulty, robot, timeout_s=5.0)
    board.connect()
    start = np.array(board.status().tendon_lengths_m)
    goal = start + np.array([-0.5, 0.25, 0.0, 0.05, -0.05, 0.0])
    sb.applied.clear()
    st = board.move_to_lengths(goal, tol_m=5e-4)
    n_sp = sb.applied[-1] + 1
    assert n_sp > 64
    # read back from the core: every index applied once, in order, none skipped
    assert sb.applied.tolist() == list(range(n_sp))
    assert np.max(np.abs(np.array(st.tendon_lengths_m) - goal)) <= 5e-4
    assert st.faults == []
    assert all(v > 0 for v in faulty.counts.values()), faulty.counts
    ws = board.window.stats
    assert ws.resent > 0 and ws.queue_full > 0 and ws.sent_again >= ws.queue_full


def test_a_clean_sim_link_needs_no_resend_and_refused_setpoints_are_sent_again() -> None:
    robot, sb, link = sim()
    board = Board(link, robot)
    board.connect()
    start = np.array(board.status().tendon_lengths_m)
    sb.applied.clear()
    board.move_to_lengths(start + np.array([0.2, 0, 0, 0, 0, 0]))
    assert sb.applied.tolist() == list(range(sb.applied[-1] + 1))
    ws = board.window.stats
    assert ws.resent == 0 and ws.unexpected_duplicates == 0
    assert ws.queue_full > 0 and ws.sent_again == ws.queue_full


class _Recording:
    """A link that keeps every write (the bytes the board got, in order)."""

    def __init__(self, inner: SimLink) -> None:
        self.inner, self.writes = inner, []

    def write(self, data: bytes) -> None:
        self.writes.append(bytes(data))
        self.inner.write(data)

    def read(self, timeout_s: float) -> bytes:
        return self.inner.read(timeout_s)

    def now(self) -> float:
        return self.inner.now()

    @property
    def paced_by_host(self) -> bool:
        return self.inner.paced_by_host

    def close(self) -> None:
        self.inner.close()


def test_a_corrupted_len_is_flushed_by_the_resend_round_and_zeros_up_to_206_bytes() -> None:
    """A ``SYNC`` and a ``LEN`` of 200 on the line (a corrupted header) bury the next frame
    in a false frame that the C core's parser holds until 206 bytes have come. The timeout's
    go-back round completes it: zeros first, as many as bring the round to 206 bytes (not a
    whole 206 more), then the resent frame, which the core finds by hunting through the
    false frame's bytes and answers."""
    robot, _, inner = sim()
    link = _Recording(inner)
    board = Board(link, robot)
    board.connect()
    crc_errors = board.stats().crc_errors
    link.writes.clear()
    link.write(bytes([0xA5, 200]))
    st = board.status()  # answered, after one go-back
    assert st.state is not None
    assert board.window.stats.go_backs == 1
    zeros = [k for k, w in enumerate(link.writes) if w and not any(w)]
    assert len(zeros) == 1
    k = zeros[0]
    status_frame = link.writes[1]  # the STATUS first sent, swallowed by the false frame
    assert link.writes[k + 1] == status_frame  # the round: the STATUS again
    assert len(link.writes[k]) == 206 - len(status_frame)
    # the false frame ended in a CRC error; the parser went on to the resent STATUS
    assert board.stats().crc_errors == crc_errors + 1


def test_a_tendon_past_its_limit_is_refused_on_the_host_before_any_frame() -> None:
    robot, _, link = sim()
    board = Board(link, robot)
    board.connect()
    lengths = np.array(board.status().tendon_lengths_m)
    before = board.frames_written
    lengths[3] += 0.31  # tendon 4: straight 1.4 m, travel_max_m 0.3
    with pytest.raises(DriveLimitError, match=r"tendon 4: length 1\.71 m is outside its travel "
                       r"\[0\.8, 1\.7\] m") as e:
        board.move_to_lengths(lengths)
    assert e.value.tendon == 4 and e.value.value == pytest.approx(1.71)
    assert e.value.limit == pytest.approx((0.8, 1.7))
    assert board.frames_written == before


def test_a_raw_setpoint_past_the_limit_is_naked_and_latches_limit_on_the_board() -> None:
    robot, sb, link = sim()
    board = Board(link, robot)
    board.connect()
    here = board.status().encoder_counts
    too_far = int(board.map.max_counts[2]) + 1
    counts = list(here)
    counts[2] = too_far
    answer = board.request(Setpoint(0, 0, tuple(counts)))  # the host's check bypassed
    assert isinstance(answer, Nak) and answer.reason == NakReason.LIMIT
    st = board.status()
    assert st.faults == ["LIMIT"] and st.state == "faulted"
    assert sb.faults == int(Fault.LIMIT) and sb.plant.duty.tolist() == [0.0] * 6
    with pytest.raises(BoardError, match=r"latched faults LIMIT: clear them first"):
        board.move_to_lengths(st.tendon_lengths_m)
    board.clear()  # a commanded LIMIT leaves no condition behind
    assert board.status().faults == []


def test_a_board_of_another_robot_is_refused_naming_both_crcs() -> None:
    robot, _, link = sim()
    other = replace(robot, drive=replace(robot.drive, kp_permille_per_count=3.0))
    Board(link, other).connect()  # the board now holds the other robot's CONFIG
    board = Board(link, robot)
    ours = board.config.crc32
    theirs = Board(link, other).config.crc32
    with pytest.raises(ConfigMismatchError, match=rf"configured for another robot: its CONFIG "
                       rf"CRC-32 is 0x{theirs:08x}, this robot's is 0x{ours:08x}"):
        board.connect()
    assert board.connect(configure=True).config_crc == ours


def test_a_payload_length_nak_stops_the_host_and_a_new_hello_recovers() -> None:
    robot, _, link = sim()
    board = Board(link, robot)
    board.connect()
    with pytest.raises(BoardError, match=r"SETPOINT, 31 payload bytes\) with NAK "
                       r"PAYLOAD_LENGTH: host and board disagree on the protocol"):
        board.request(Setpoint(0, 0, (0,) * 5))  # 5 tendons to a 6-tendon board
    assert board.window.in_flight == 0
    board.connect()
    assert board.status().state == "idle"


def test_step_response_through_the_core_matches_the_first_order_closed_form() -> None:
    """Saturated PID (kp 1000 per mille per count, output limit 400): the duty is a constant
    u = -0.4 from the first control step of the move; the capstan then follows

        w(t) = u w_nl (1 - e^{-t/tau})               (counts/s, from rest)
        x(t) = x_0 + u w_nl (t - tau (1 - e^{-t/tau}))

    (the integral of w), read by the encoder in whole counts (floor)."""
    base = Robot.prototype()
    robot = replace(base, drive=replace(base.drive, kp_permille_per_count=1000.0,
                                        ki_permille_per_count_s=0.0,
                                        output_limit_permille=400))
    _, sb, link = sim(robot)
    board = Board(link, robot)
    board.connect()
    x0 = board.status().encoder_counts[0]
    vmax = board.map.max_speed_cps
    # a ramp at the speed limit that the motor at 40 % cannot follow: saturated throughout
    sp0 = Setpoint(0, 1000, (x0,) * 6)
    sp1 = Setpoint(1, 3000, (x0 - (2 * vmax - 1),) * 6)  # hauling in: within the travel
    assert board.request(sp0) == Ack(board.window.next_seq - 1, AckCode.APPLIED)
    assert board.request(sp1) == Ack(board.window.next_seq - 1, AckCode.APPLIED)
    board.request(Run())
    # from here the test steps the board itself, one control period at a time, for 150 ms
    # (7.5 tau; the watchdog would stop the motors 200 ms after the last frame)
    times, counts, duty = [], [], []
    for _ in range(150):
        sb.step()
        times.append(sb.t_s)
        counts.append(int(sb.plant.encoder_counts()[0]))
        duty.append(float(sb.plant.duty[0]))
    duty_a = np.array(duty)
    k0 = int(np.argmax(duty_a != 0))
    assert np.all(duty_a[k0:] == -0.4)  # saturated from its first step
    m = MotorModel()
    w_nl = m.no_load_rpm / 60.0 / m.gear_ratio * robot.drive.encoder_counts_per_rev
    tau, u = m.tau_s, -0.4
    t = np.array(times[k0 + 1:]) - times[k0]  # the duty written at step k0 acts from then
    x_start = sb.plant.drive.zero_counts[0]  # the plant's exact (float) start
    assert counts[k0] == x0 == x_start
    x = x_start + u * w_nl * (t - tau * (1.0 - np.exp(-t / tau)))
    err = np.array(counts[k0 + 1:]) - np.floor(x + 1e-9)
    assert np.max(np.abs(err)) == 0  # whole counts: the encoder's floor of the closed form
    # and the speed at 5 tau is within 1 % of u w_nl (the first-order time constant)
    v = np.diff(np.array(counts[k0 + 1:], dtype=float)) / np.diff(t)
    late = v[int(5 * tau / 0.001):]
    assert abs(late.mean() / (u * w_nl) - 1.0) < 0.01
    print(f"step response: {len(t)} steps, max |encoder - floor(closed form)| = "
          f"{np.max(np.abs(err)):.0f} counts, speed after 5 tau {late.mean():.1f} of "
          f"{u * w_nl:.1f} cps")
    assert math.isclose(float(sb.plant.speed_cps[0]), u * w_nl * (1 - math.exp(-t[-1] / tau)),
                        rel_tol=1e-9)


def test_pump_pressure_follows_the_model_and_barely_depends_on_the_bend() -> None:
    _, sb, _ = sim()
    p = sb.plant
    model = p.pump
    # friction loss rising with flow, 8 bar at full flow on a straight hose
    assert model.steady_bar(1000) == pytest.approx(8.0)
    assert model.steady_bar(500) == pytest.approx(1.5 * 1.0 + 1.5**2 * 5 / 9)
    assert model.steady_bar(1000, bend_rad=math.pi / 2) / model.steady_bar(1000) == (
        pytest.approx(1.015))
    # the plant: first order towards the steady value with tau 2 s
    p.pump_on, p.pump_permille = True, 500
    for _ in range(1000):
        p.advance(0.001)
    want = model.steady_bar(500) * (1 - math.exp(-1.0 / model.tau_s))
    assert p.pressure_bar == pytest.approx(want, rel=1e-9)
    assert p.loop_current_ua() == round(4000 + want * 1000 * 16000 / 25000)


# -- serial over a pseudo-terminal pair ------------------------------------------------------
class PtyBoard(threading.Thread):
    """The sim board on the master side of a pty, in real time, speaking bytes."""

    def __init__(self, robot: Robot) -> None:
        super().__init__(daemon=True)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.board = SimBoard(robot)
        self.stop = threading.Event()

    def run(self) -> None:
        t0 = time.monotonic()
        b = self.board
        while not self.stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.001)
            if r:
                try:
                    b.feed(os.read(self.master, 4096))
                except OSError:
                    return
            for _ in range(5):  # behind the wall clock: catch up, but read between
                if b.t_s >= time.monotonic() - t0:
                    break
                b.step()
            out = b.take()
            if out:
                os.write(self.master, out)

    def close(self) -> None:
        self.stop.set()
        self.join(2.0)
        os.close(self.master)
        os.close(self.slave)


def test_serial_link_over_a_pty_pair_handshake_move_status() -> None:
    robot = Robot.prototype()
    far = PtyBoard(robot)
    far.start()
    link = SerialLink(far.path)
    try:
        board = Board(link, robot, timeout_s=2.0)
        hr = board.connect()
        assert (hr.protocol_version, hr.n_tendons, hr.config_crc) == (2, 6, board.config.crc32)
        st = board.status()
        assert st.firmware_version == "0.2.0" and st.state == "idle"
        goal = np.array(st.tendon_lengths_m)
        goal[4] -= 0.02
        st = board.move_to_lengths(goal, tol_m=5e-4)
        assert abs(st.tendon_lengths_m[4] - goal[4]) <= 5e-4
        assert far.board.applied.tolist() == list(range(far.board.applied[-1] + 1))
        assert board.status().faults == []
    finally:
        link.close()
        far.close()


class ScriptedLink:
    """A 'board' that answers every HELLO with a given HELLO_REPLY (and nothing else)."""

    def __init__(self, reply: HelloReply | None) -> None:
        self.reply = reply
        self.t = 0.0
        self.parser = Parser("commands")
        self.out = b""

    def write(self, data: bytes) -> None:
        for f in self.parser.feed(data):
            if self.reply is not None and f.cmd == Cmd.HELLO:
                self.out += replace(self.reply, seq=f.seq).frame(0)

    def read(self, timeout_s: float) -> bytes:
        self.t += timeout_s
        out, self.out = self.out, b""
        return out

    def now(self) -> float:
        return self.t

    def close(self) -> None:
        pass


@pytest.mark.parametrize(("reply", "message"), [
    (HelloReply(0, 1, 0, 1, 0, 6, 64, 0), r"the board speaks protocol version 1 \(firmware "
     r"0\.1\.0\), this host version 2"),
    (HelloReply(0, 2, 1, 0, 0, 6, 64, 0), r"the board runs firmware 1\.0\.0; this host speaks "
     r"to firmware 0\.x"),
    (HelloReply(0, 2, 0, 2, 0, 6, 64, 0, 14), r"the board's encoders count 2\^14 = 16384 a "
     r"turn, the robot file's \[drive\] encoder_counts_per_rev is 4096"),
    (None, r"no answer to HELLO within 0\.5 s of link time: is a board on the link\?"),
])
def test_wrong_firmware_or_no_board_is_a_clear_error(reply: HelloReply | None,
                                                     message: str) -> None:
    link = ScriptedLink(reply)
    with pytest.raises(BoardError, match=message):
        Board(link, Robot.prototype(), timeout_s=0.5).connect()
    assert link.t < 0.6  # gave up at its deadline


def test_a_minor_version_mismatch_is_reported_not_refused() -> None:
    link = ScriptedLink(HelloReply(0, 2, 0, 3, 1, 6, 64, 0, 12, 1, 100))
    board = Board(link, Robot.prototype(), timeout_s=0.5)
    with pytest.raises(BoardError, match=r"no answer to CONFIG"):
        board.connect()  # the scripted board answers HELLO only: it got as far as CONFIG
    assert board.warnings == ["the board runs firmware 0.3.1, this host was written for 0.2: "
                              "newer, features this host does not know may be there"]


def test_the_real_core_sends_the_golden_hello_reply_of_docs_protocol() -> None:
    """docs/golden_frames.tsv: a fresh board's answer to HELLO SEQ 9 (the sim's encoders:
    12 bits, a power-on reset)."""
    _, sb, _ = sim()
    sb.feed(Hello().frame(9))
    want = next(line.split("\t")[1] for line in (ROOT / "docs" / "golden_frames.tsv")
                .read_text(encoding="utf-8").splitlines() if line.startswith("hello_reply\t"))
    assert sb.take() == bytes.fromhex(want)


# -- the twin plant: tendon loads from the mechanics twin -------------------------------------
def twin_sim(robot: Robot | None = None) -> tuple[Robot, SimBoard, SimLink]:
    robot = robot or Robot.prototype()
    board = SimBoard(robot, plant="twin")
    return robot, board, SimLink(board, speedup="max")


def test_the_twin_plant_tensions_are_the_twins_at_the_encoder_lengths() -> None:
    """An independent, cold Twin.solve at the lengths the encoders read gives the plant's
    (warm-started) tensions; the load duty is T r / (N tau_stall) with r from the drive."""
    robot, sb, link = twin_sim()
    board = Board(link, robot)
    board.connect()
    here = np.array(board.status().tendon_lengths_m)
    board.move_to_lengths(here + np.array([-0.004, 0.0, 0.0, -0.002, 0.0, 0.0]))
    p = sb.plant
    p.solve_twin()
    lengths = DriveMap.from_robot(robot).counts_to_lengths(p.encoder_counts())
    ref = Twin(robot).solve(lengths_m=lengths)
    assert bool(ref.converged) and p.twin_failures == 0
    np.testing.assert_allclose(p.tensions_n, ref.tensions_n, rtol=1e-7, atol=1e-6)
    assert p.tensions_n[0] > 100.0  # the hauled-in tendon carries a real load
    m = p.motor
    r = robot.drive.capstan_radius_m
    np.testing.assert_allclose(p.load_duty(), -ref.tensions_n * r / (m.gear_ratio
                                                                     * m.stall_torque_nm),
                               rtol=1e-7, atol=1e-9)
    # the pump's bend: the sum of the section bends of the equilibrium (hose axis at the ends)
    z = ref.rotations[:, :, 2]
    ends = (0, *ref.section_end_index)
    bends = [math.acos(min(1.0, float(z[i] @ z[j]))) for i, j in itertools.pairwise(ends)]
    assert p.bend_rad() == pytest.approx(sum(bends), rel=1e-6)
    assert p.bend_rad() > 0.01


def test_a_loaded_tendon_held_by_the_pi_loop_settles_at_the_load_duty() -> None:
    """Tendon 1 hauled in 60 counts and held (RUNNING, the last set-point held) against the
    twin's tensions. The loop is u = kp e + ki/f Σe (the robot's gains: kp 10 per mille/count,
    ki 10 per mille/(count s)): with a P term alone a constant load duty l would leave
    e = l / kp counts (about 17 counts here); the integral drives e to 0, up to the encoder's
    whole count (the floor of a position that creeps by less than a count). At rest the duty
    therefore equals the load duty on average, within the 1 per mille PWM quantisation."""
    robot, sb, link = twin_sim()
    board = Board(link, robot)
    board.connect()
    x0 = np.array(board.status().encoder_counts[:6])
    goal = x0.copy()
    goal[0] -= 60
    for sp in (Setpoint(0, 1000, tuple(int(v) for v in x0)),
               Setpoint(1, 1500, tuple(int(v) for v in goal))):
        assert isinstance(board.request(sp), Ack)
    board.request(Run())
    t, u, load, err = [], [], [], []
    for _ in range(80):  # 8 s; a STATUS every 100 ms keeps the watchdog fed
        board.status_reply()
        for _ in range(100):
            sb.step()
            t.append(sb.t_s)
            u.append(sb.plant.duty.copy())
            load.append(sb.plant.load_duty())
            err.append(sb.plant.encoder_counts() - goal)
    assert sb.faults == 0 and sb.plant.twin_failures == 0
    t_a, u_a, l_a, e_a = np.array(t), np.array(u), np.array(load), np.array(err)
    rest = t_a >= t_a[0] + 6.0  # the last 2 s
    kp = robot.drive.kp_permille_per_count
    l_rest = l_a[rest].mean(axis=0)
    assert l_rest[0] < -0.1  # a large load: P alone would sit |l| / kp counts off
    assert abs(l_rest[0]) * 1000.0 / kp > 10.0
    assert np.abs(e_a[rest]).max() <= 1  # the integral settled, to the encoder's count
    np.testing.assert_array_less(np.abs((u_a[rest] - l_a[rest]).mean(axis=0)), 1e-3)
    print(f"held: tensions {np.round(sb.plant.tensions_n, 1).tolist()} N, load duty "
          f"{np.round(l_rest * 1000, 1).tolist()} per mille, mean duty "
          f"{np.round(u_a[rest].mean(axis=0) * 1000, 1).tolist()} per mille")


@pytest.mark.parametrize("plant", ["ideal", "twin"])
def test_a_move_reaches_its_target_with_either_plant(plant: str) -> None:
    robot = Robot.prototype()
    sb = SimBoard(robot, plant=plant)
    board = Board(SimLink(sb, speedup="max"), robot)
    board.connect()
    goal = np.array(board.status().tendon_lengths_m) + np.array(
        [-0.01, 0.004, 0.004, -0.006, 0.002, 0.002])
    st = board.move_to_lengths(goal, tol_m=5e-4)
    assert np.max(np.abs(np.array(st.tendon_lengths_m) - goal)) <= 5e-4
    assert st.faults == []
    loaded = np.abs(sb.plant.tensions_n).max() > 10.0
    assert loaded == (plant == "twin")


def test_a_bad_plant_is_refused_naming_the_choices() -> None:
    robot = Robot.prototype()
    with pytest.raises(LinkError, match=r"plant must be one of 'ideal', 'twin', 'dynamic', "
                                        r"got 'stiff'"):
        SimBoard(robot, plant="stiff")
    with pytest.raises(LinkError, match=r"a twin is only used by a plant with a hose \('twin', "
                                        r"'dynamic'\), got plant='ideal'"):
        SimBoard(robot, twin=Twin(robot))


def test_a_constant_tension_slows_the_motor_as_the_torque_term_says() -> None:
    """Duty u and a tension T held for 0.1 s from rest: the speed is the closed form of
    tau w' = w_nl (u - l) - w with the load duty l = -T r / (N tau_stall) (T pays out)."""
    robot, sb, _ = sim()
    p = sb.plant
    m = p.motor
    w_nl = m.no_load_rpm / 60.0 / m.gear_ratio * robot.drive.encoder_counts_per_rev
    p.brake = False  # the brakes released (an unconfigured board has them engaged)
    p.duty[:] = -0.5
    p.tensions_n[:] = [0.0, 500.0, 1000.0, 1500.0, 0.0, 0.0]
    x0 = p.position.copy()
    for _ in range(100):
        p.advance(0.001)
    ell = -p.tensions_n * robot.drive.capstan_radius_m / (m.gear_ratio * m.stall_torque_nm)
    wf = w_nl * (-0.5 - ell)
    t = 0.1
    np.testing.assert_allclose(p.speed_cps, wf * (1 - math.exp(-t / m.tau_s)), rtol=1e-9)
    np.testing.assert_allclose(p.position - x0, wf * (t - m.tau_s * (1 - math.exp(-t / m.tau_s))),
                               rtol=1e-9)
    assert m.stall_torque_nm == robot.drive.motor_stall_torque_Nm  # the robot file's motor
    assert ell[3] == pytest.approx(-0.15)  # 1500 N x 0.03 m / 100 / 3 N m


# -- real-time commands ahead of a stuck window (docs/safety.md, "Real-time commands") --------
class _AnswersLost:
    """A sim link whose board → host direction is down until link time :attr:`back_s` (the
    host's window fills with frames the board took but could not answer); every frame that
    reaches the board is logged with the link time and the board's faults just after it."""

    def __init__(self, inner: SimLink) -> None:
        self.inner = inner
        self.back_s = -1.0
        self.parser = Parser("commands")
        self.delivered: list[tuple[float, int, int]] = []  # (t, cmd, faults after it)

    def write(self, data: bytes) -> None:
        self.inner.write(data)
        for f in self.parser.feed(data):
            self.delivered.append((self.inner.now(), f.cmd, self.inner.board.faults))

    def read(self, timeout_s: float) -> bytes:
        data = self.inner.read(timeout_s)
        return b"" if self.inner.now() < self.back_s else data

    def now(self) -> float:
        return self.inner.now()

    def close(self) -> None:
        self.inner.close()


def _serve(board: Board, seconds: float) -> None:
    """The client serving the link (answers, resends, heartbeats) for ``seconds`` of link
    time."""
    end = board.link.now() + seconds
    while board.link.now() < end:
        board.service(0.005)


def _stuck_window(outage_s: float) -> tuple[SimBoard, _AnswersLost, Board, float]:
    """A running job (0 → +750 counts over 3 s on every tendon), then the board's answers
    lost for ``outage_s`` while set-points fill the host's window; the board, the line, the
    client and the link time the job started."""
    robot, sb, link = sim()
    line = _AnswersLost(link)
    board = Board(line, robot)
    board.connect()
    here = np.array(board.status_reply().encoder_counts)
    for index, t_ms, c in ((0, 0, here), (1, 3000, here + 750)):
        assert board.send_setpoint(board.make_setpoint(index, t_ms, c), wait=True)
    assert isinstance(board.request(Run()), Ack)
    t_run = link.now()
    _serve(board, 0.2)
    assert sb.faults == 0 and sb.last_applied_index == 0
    line.back_s = link.now() + outage_s
    k = 2
    while board.send_setpoint(board.make_setpoint(k, 3000 + 20 * k, here + 750 + k)):
        k += 1
    assert board.window.in_flight == board.window.size  # full, nothing answered
    assert not board.window.can_send_cmd(Cmd.SETPOINT)
    return sb, line, board, t_run


def test_hold_reaches_the_board_ahead_of_a_full_window() -> None:
    """``Board.hold()`` with 16 frames unanswered: its frame goes out at once, outside the
    window, and the board stops its job there, not when the line comes back 0.3 s later
    (a command that waited for room in the window would)."""
    _, line, board, t_run = _stuck_window(0.3)
    t_call = line.now()
    board.hold()
    assert line.now() >= line.back_s  # answered only once the line came back
    t_hold = next(t for t, cmd, _ in line.delivered if cmd == Cmd.HOLD)
    assert t_hold - t_call < 0.005 and t_hold < line.back_s - 0.25
    _serve(board, 0.3)
    st = board.status_reply()
    assert st.state == 2 and st.faults == 0  # holding, no fault
    # the job clock stopped within the hold's slow-down (250 counts/s at 10 864 counts/s²:
    # 23 ms, 12 job ms) of when hold() was called, not of when the window had room again
    job_at_call = (t_call - t_run) * 1000.0
    assert job_at_call - 5 <= st.job_ms <= job_at_call + 25, (st.job_ms, job_at_call)
    assert st.last_applied_index == 0  # nothing queued behind it was reached


def test_estop_reaches_the_board_ahead_of_a_full_window() -> None:
    sb, line, board, _ = _stuck_window(0.3)
    t_call = line.now()
    board.estop()
    t, _, faults = next(d for d in line.delivered if d[1] == Cmd.ESTOP)
    assert t - t_call < 0.005 and t < line.back_s - 0.25
    assert faults & Fault.ESTOP  # latched as its frame was parsed
    assert sb.faults & Fault.ESTOP and sb.state == 3
