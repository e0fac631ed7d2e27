"""The faults of docs/safety.md on the firmware ELF itself in simavr, each injected in the
harness: the turn count, a set-point too fast, a pressure that rises too fast, the measured
travel, the following error on its own, an underrun, and the tension estimate under a load.

The harness, its plant and the host side are those of ``tests/test_simavr.py`` (its
:class:`Board`); docs/hardware.md ("simavr") lists the injections. Every check reads the
board's own record (``STATUS``, ``STATS``) or the harness's pins, never the host's idea.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hoseprint.drive import protocol as P

sys.path.insert(0, str(Path(__file__).parent))
import test_simavr as sim
from test_simavr import CONFIG, TOL_COUNTS, Board, settle, start_move

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def built() -> None:
    sim.make_firmware()


@pytest.fixture
def board(built: None) -> Iterator[Board]:
    b = Board()
    try:
        yield b
    finally:
        b.close()


def configure(b: Board, config: P.Config = CONFIG) -> None:
    """HELLO and ``config`` (CONFIG by default), APPLIED."""
    b.hello()
    assert b.ack(config) == P.Ack(seq=b.seq - 1, code=P.AckCode.APPLIED)


def with_safety(**kw: Any) -> P.Config:
    """The prototype's CONFIG with safety keys changed."""
    return dataclasses.replace(CONFIG, safety=dataclasses.replace(CONFIG.safety, **kw))


def holding(b: Board, s: Any) -> bool:
    """Powered (not de-energised), the brakes released."""
    return not s.flags & P.StatusFlag.DEENERGISED and b.state()["brake"] == 0


def deenergised(b: Board, s: Any) -> bool:
    """Motors off and brakes engaged, by the STATUS flag and on the pins."""
    st = b.state()
    return bool(s.flags & P.StatusFlag.DEENERGISED) and st["brake"] == 1 and st["duty"] == [0] * 6


# -- the turn count (board.c's amt_count, the core's watch: two in a row) ---------------------
def test_one_full_read_whose_turns_disagree_is_no_fault(board: Board) -> None:
    configure(board)
    here = board.status().encoder_counts
    assert board.sim("encturnsonce 1 1") == "ok encturnsonce 1 1"
    t_us = board.state()["t_us"]
    board.wait_state(lambda st: not st["turns_pending"] or st["t_us"] - t_us > 1_000_000,
                     "the one-shot read, within 1 s of simulated time")
    assert board.state()["turns_pending"] == 0  # the board read it (a full read of channel 1)
    for _ in range(10):  # ~60 ms: every channel read in full again, several times
        s = board.status()
        assert s.faults == 0, s
        # the counted turns kept: no jump of a revolution (4096 counts)
        assert abs(s.encoder_counts[1] - here[1]) <= 2, (s.encoder_counts, here)
    assert holding(board, s)


def test_a_turn_counter_that_lost_its_count_de_energises(board: Board) -> None:
    configure(board)
    here = board.status().encoder_counts
    board.sim("encturns 1 1")  # every full read of encoder 2 from now on a turn off
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults == P.Fault.TURNS, s
    assert deenergised(board, s), (s, board.state())
    assert abs(s.encoder_counts[1] - here[1]) <= 2  # the counted turns, not the encoder's
    # CLEAR is refused while its reads disagree, accepted after one that agrees
    assert board.rt(P.Clear()).reason == P.NakReason.FAULTED
    board.sim("encturns 1 0")
    t0 = time.monotonic()
    while not board.rt(P.Clear()).done:
        assert time.monotonic() - t0 < 1.0, "CLEAR not accepted after the turns agree"
    s = board.status()
    assert s.faults == 0 and holding(board, s)


# -- a set-point too fast from the one before: SPEED, and the job stops along its path -------
def test_a_setpoint_too_fast_naks_speed_and_holds(board: Board) -> None:
    configure(board)
    here = board.status().encoder_counts
    end = start_move(board, (1000,) * 6, 2000)  # 500 counts/s
    # 300 counts in 100 ms (3000 counts/s) is within 3618 counts/s: applied
    near = tuple(c + 300 for c in end)
    assert board.ack(P.Setpoint(2, 2100, near)).code == P.AckCode.APPLIED
    # 1000 counts in the next 100 ms (10 000 counts/s) is not
    far = tuple(c + 1000 for c in near)
    seq = board.send(P.Setpoint(3, 2200, far))
    r = board.wait_for(lambda r: isinstance(r, (P.Ack, P.Nak)) and r.seq == seq)
    assert r == P.Nak(seq=seq, reason=P.NakReason.LIMIT)
    s = board.status_until(lambda s: s.state == P.State.FAULTED and not s.flags
                           & P.StatusFlag.STOPPING, timeout_s=2.0)
    assert s.faults == P.Fault.SPEED and s.state == P.State.FAULTED, s
    assert holding(board, s)
    # stopped along the path, well short of the move's end, and held there
    assert all(0 < c - h < 900 for c, h in zip(s.encoder_counts, here, strict=True)), s
    a = board.state()["counts"]
    b = board.wait_sim_us(200_000)["counts"]
    assert max(abs(x - y) for x, y in zip(a, b, strict=True)) <= TOL_COUNTS, (a, b)


# -- the pressure: a rise faster than runaway_bar_per_s over 100 ms --------------------------
UA_PER_BAR = 16000 / (CONFIG.pressure_full_scale_mbar / 1000)  # 640 uA a bar (4-20 mA)


def ramp_current(b: Board, ua0: float, bar_per_s: float, seconds: float) -> Any:
    """The loop current from ``ua0`` up at ``bar_per_s``, in the harness's simulated time,
    STATUS polled; the first STATUS with a fault, or the last after ``seconds``."""
    t0 = b.state()["t_us"]
    while True:
        dt = (b.state()["t_us"] - t0) / 1e6
        b.sim(f"current {round(ua0 + bar_per_s * UA_PER_BAR * min(dt, seconds))}")
        s = b.status()
        if s.faults or dt >= seconds:
            return s
        b.wait_sim_us(5000)


def test_a_pressure_rising_too_fast_stops_the_pump_and_holds(board: Board) -> None:
    configure(board)
    rate = CONFIG.runaway_mbar_per_s / 1000  # 5 bar/s
    assert CONFIG.over_pressure_mbar == 15000
    board.sim("current 6000")  # 3.1 bar
    board.status_until(lambda s: abs(s.pressure_mbar - 3125) < 100)
    board.wait_sim_us(150_000)  # the rate's 100 ms window filled at the new level
    start_move(board, (0,) * 6, 5000, pump_permille=500)
    assert board.status().faults == 0 and board.state()["pump"][0] == 1
    # a rise at 0.4 of the limit for 0.6 s (2.4 bar): no fault
    s = ramp_current(board, 6000, 0.4 * rate, 0.6)
    assert s.faults == 0, s
    p0 = s.pressure_mbar
    # at twice the limit: PRESSURE_RUNAWAY once a 100 ms window holds it, long before the
    # over-pressure (15 bar); the pump off at once, the hose held
    s = ramp_current(board, 6000 + 0.4 * rate * 0.6 * UA_PER_BAR, 2 * rate, 1.0)
    assert s.faults == P.Fault.PRESSURE_RUNAWAY, s
    assert p0 + 400 < s.pressure_mbar < CONFIG.over_pressure_mbar, (p0, s.pressure_mbar)
    assert board.state()["pump"][0] == 0 and holding(board, s)


# -- the measured travel: an encoder reading outside [min, max] ------------------------------
def test_a_tendon_pulled_past_its_travel_latches_limit_and_holds(board: Board) -> None:
    top = list(CONFIG.max_counts)
    top[3] = sim.MID + 15  # tendon 4's travel ends 15 counts above where it is
    configure(board, dataclasses.replace(CONFIG, max_counts=tuple(top)))
    # a tension worth 300 per mille pays it out (the counts grow): the loop (kp 10 per mille
    # a count) lets it go ~30 counts before it holds it, and pulls it back
    board.sim("load 3 300")
    s = board.status_until(lambda s: s.faults != 0)
    assert s.faults == P.Fault.LIMIT, s
    assert s.encoder_counts[3] > top[3], s.encoder_counts
    assert holding(board, s)  # a limit holds: the loop keeps pulling it back
    # still outside (the integral takes about a second to pull it back against the load)
    assert board.rt(P.Clear()).reason == P.NakReason.FAULTED
    assert board.state()["counts"][3] > top[3]
    board.sim("load 3 0")
    t0 = time.monotonic()
    while not board.rt(P.Clear()).done:  # once it reads inside its travel again
        assert time.monotonic() - t0 < 2.0, board.status()
    s = board.status()
    assert s.faults == 0 and s.encoder_counts[3] <= top[3] and holding(board, s)


# -- the following error on its own (the stall's time relaxed) ------------------------------
def test_a_tendon_that_does_not_follow_latches_following(board: Board) -> None:
    safety = CONFIG.safety
    configure(board, with_safety(stall_ms=60000))  # a jam is a STALL first by default
    here = board.status().encoder_counts
    board.sim("jam 1 1")
    start_move(board, (0, 2000, 0, 0, 0, 0), 1000)  # 2000 counts/s on tendon 2
    last_ok = s = board.status()
    t0 = time.monotonic()
    while s.faults == 0 and time.monotonic() - t0 < 3.0:
        last_ok = s
        s = board.status()
    assert s.faults == P.Fault.FOLLOWING, s
    assert deenergised(board, s)
    assert s.encoder_counts[1] == here[1]  # jammed: it never moved
    # the error passed following_counts (435) at the earliest when the path did (435 counts
    # at 2 counts per job ms), and the fault waits following_ms (500) after that, within the
    # six steps the detectors take to come round to a tendon
    earliest = safety.following_counts / 2 + safety.following_ms - 6
    assert last_ok.job_ms < s.job_ms and s.job_ms >= earliest, (last_ok.job_ms, s.job_ms)


# -- an underrun: the board slows along the path, holds at its last set-point, pump off -------
def stats(b: Board) -> Any:
    b.send(P.Stats())
    return b.wait_for(lambda r: isinstance(r, P.StatsReply))


def test_an_underrun_slows_along_the_path_holds_and_is_counted(board: Board) -> None:
    configure(board)
    assert stats(board).underruns == 0
    here = board.status().encoder_counts
    plan = [(k, 500 * k, tuple(c + 1000 * k for c in here)) for k in range(3)]  # 2000 c/s
    for index, t_ms, counts in plan:
        sp = P.Setpoint(index, t_ms, counts, pump_permille=500, flags=P.Setpoint.PUMP_ON)
        assert board.ack(sp).code == P.AckCode.APPLIED
    assert isinstance(board.ack(P.Run()), P.Ack)
    # STATUS until the last set-point is applied: the board's clock against the job's
    samples = [board.status()]
    while samples[-1].last_applied_index != 2:
        assert samples[-1].board_ms - samples[0].board_ms < 5000, samples[-1]
        samples.append(board.status())
        if len(samples) == 5:
            assert board.state()["pump"] == [1, 500 * 255 // 1000]  # running, pump on
    moving = [s for s in samples if 50 <= s.job_ms < 1000 and s.faults == 0]
    offset = min(s.board_ms - s.job_ms for s in moving)  # the clock at full rate
    lag = max(s.board_ms - s.job_ms for s in moving) - offset
    # planned ahead: slowing (the UNDERRUN flag) while still on the path, and the last
    # set-point reached late by the slowing: from 2000 c/s at 10 864 c/s^2 the clock falls to
    # 1/32 over the last ~92 job ms, which takes ~178 ms (86 ms late; a dead stop: 0)
    assert any(s.flags & P.StatusFlag.UNDERRUN for s in moving), moving
    assert lag > 50, (lag, [(s.board_ms, s.job_ms) for s in moving[-5:]])
    # then held at the last set-point, the motors powered, the pump off; no fault; counted
    s, _ = settle(board, plan[-1][2], 1000)
    assert s.faults == 0 and s.state == P.State.RUNNING and s.flags & P.StatusFlag.UNDERRUN
    assert holding(board, s) and board.state()["pump"][0] == 0
    assert stats(board).underruns == 1
    # a set-point again: the job goes on (and runs into its next underrun at the end)
    target = tuple(c + 500 for c in plan[-1][2])
    assert board.ack(P.Setpoint(3, 1500, target)).code == P.AckCode.APPLIED
    s, _ = settle(board, target, 1500)
    assert s.faults == 0 and s.last_applied_index == 3
    assert stats(board).underruns == 2


# -- the tension estimate: the duty that holds a load, times tension_full_N -------------------
def test_the_tension_estimate_under_a_load_and_its_flag(board: Board) -> None:
    full = CONFIG.safety.tension_full_n  # 10 000 N at 1000 per mille (the prototype)
    configure(board, with_safety(tension_limit_n=2500))
    board.sim("load 2 300")  # a tension worth 300 per mille pays tendon 3 out

    def held(s: Any) -> bool:  # the integral took the load: the duty holds it
        return abs(s.motor_permille[2] + 300) <= 5 and s.tension_n[2] > 0
    s = board.status_until(held, timeout_s=4.0)
    assert held(s) and s.faults == 0, s
    # the board's estimate is its own duty times tension_full_N / 1000 (hauling in: the
    # duty's sign against the load's), the other tendons at ~0
    assert s.tension_n[2] == round(-s.motor_permille[2] * full / 1000), s
    assert abs(s.tension_n[2] - 3000) <= 50
    assert max(t for i, t in enumerate(s.tension_n) if i != 2) <= 100, s.tension_n
    assert s.flags & P.StatusFlag.TENSION  # 3000 N at or over the 2500 N limit
    board.sim("load 2 100")
    s = board.status_until(lambda s: abs(s.motor_permille[2] + 100) <= 5, timeout_s=4.0)
    assert abs(s.tension_n[2] - 1000) <= 50 and not s.flags & P.StatusFlag.TENSION, s
    assert s.faults == 0 and holding(board, s)  # a report, not a fault
