"""The ideal plant's hose bend (``Plant.bend_rad``, the pump's bend term, every control period
while the pump runs) works out its sections once at construction: against the formula as it
was written per call (kept here verbatim as the reference), bit for bit, on random capstan
positions of every robot of the examples; against the closed form of a constant-curvature
bend; and two boards, one with the reference, give the same record of a primed hold. It
also keeps its last value with the capstan positions it is of (a hose at rest has the same
bend period after period)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hoseprint import Robot
from hoseprint.drive import protocol as P
from hoseprint.drive.sim.board import SimBoard
from hoseprint.drive.sim.plant import Plant

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ROBOTS = {"prototype": Robot.prototype(),
          **{p.stem: Robot.from_file(p) for p in sorted(EXAMPLES.glob("robot_*.toml"))}}


def reference_bend_rad(plant: Plant) -> float:
    """``Plant.bend_rad`` without a twin as it was: the sections found on every call."""
    dl = (plant.position - plant.drive.zero_counts) * plant.drive.metres_per_count
    worst = 0.0
    for s in set(plant.section_of):
        idx = [i for i, k in enumerate(plant.section_of) if k == s]
        d = float(plant.offsets_m[idx[0]])
        worst = max(worst, math.sqrt(2.0 * float(np.sum(dl[idx] ** 2)) / len(idx)) / d)
    return worst


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_bend_is_the_per_call_formula_bit_for_bit(name: str) -> None:
    plant = SimBoard(ROBOTS[name]).plant
    rng = np.random.default_rng(7)
    zero = plant.drive.zero_counts.astype(np.float64)
    for scale in (0.0, 1e-3, 1.0, 300.0, 3e4):
        for _ in range(200):
            plant.position = zero + rng.normal(0.0, scale, zero.size)
            assert plant.bend_rad() == reference_bend_rad(plant)


def test_the_bend_follows_positions_changed_in_place_and_replaced() -> None:
    # the bend is kept with the positions it is of: a change in place, or a new array, is
    # a new bend; the same positions again the same
    plant = SimBoard(ROBOTS["prototype"]).plant
    straight = plant.bend_rad()
    assert straight == reference_bend_rad(plant) == 0.0
    plant.position += BENT_COUNTS
    bent = plant.bend_rad()
    assert bent == reference_bend_rad(plant) > 0.1
    assert plant.bend_rad() == bent
    plant.position[0] += 1.0
    assert plant.bend_rad() == reference_bend_rad(plant) != bent
    plant.position = plant.drive.zero_counts.astype(np.float64)
    assert plant.bend_rad() == 0.0


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_bend_of_a_constant_curvature_section_is_its_angle(name: str) -> None:
    # tendons evenly round a section at offset d: a bend theta towards phi shortens tendon i
    # by d theta cos(phi - psi_i), so sum dl^2 = d^2 theta^2 k / 2 and the formula is theta
    robot = ROBOTS[name]
    plant = SimBoard(robot).plant
    sec = np.asarray(plant.section_of)
    last = sec == sec.max()
    k = int(last.sum())
    assert k >= 3
    d = float(plant.offsets_m[np.flatnonzero(last)[0]])
    psi = 2.0 * math.pi * np.arange(k) / k
    for theta, phi in ((0.01, 0.3), (0.2, -1.0), (0.5, 2.5)):
        dl = np.zeros(plant.drive.n_tendons)
        dl[last] = -d * theta * np.cos(phi - psi)
        plant.position = plant.drive.zero_counts + dl / plant.drive.metres_per_count
        # the positions are ~2^25 counts as float64: ~4e-9 counts each, on displacements
        # of ~10^2 ... 10^4 counts
        assert plant.bend_rad() == pytest.approx(theta, rel=1e-9)


#: a bend of both sections, counts from the straight hose (a few tenths of a radian)
BENT_COUNTS = np.array([600.0, -300.0, -300.0, 400.0, -200.0, -200.0])


def _primed_hold(board: SimBoard) -> tuple[list[int], list[float], bytes]:
    """Configure, queue two set-points 0.5 s apart at a bent hose (``BENT_COUNTS``) with the
    pump at half, RUN, and step 0.8 s: the board's applied record, the line pressure each
    period, its bytes."""
    robot = ROBOTS["prototype"]
    cfg = P.config_from_robot(robot)
    plant = board.plant
    plant.position = plant.position + BENT_COUNTS  # the hose bent (the encoders read it)
    here = tuple(int(c) for c in plant.encoder_counts())
    frames = [P.Hello(), cfg,
              P.Setpoint(0, 0, here, pump_permille=500, flags=P.Setpoint.PUMP_ON),
              P.Setpoint(1, 500, here, pump_permille=500, flags=P.Setpoint.PUMP_ON), P.Run()]
    out = bytearray()
    for seq, msg in enumerate(frames):
        board.feed(P.encode(seq, msg.CMD, msg.pack()))
        for _ in range(5):
            board.step()
        out += board.take()
    pressure = []
    for i in range(800):
        if i % 50 == 0:
            board.feed(P.encode((len(frames) + i // 50) & 0xFF, P.Cmd.HEARTBEAT, b""))
        board.step()
        pressure.append(board.plant.pressure_bar)
        out += board.take()
    return board.applied.tolist(), pressure, bytes(out)


def test_a_primed_hold_gives_the_same_record_with_the_per_call_formula(
        monkeypatch: pytest.MonkeyPatch) -> None:
    board = SimBoard(ROBOTS["prototype"])
    fast = _primed_hold(board)
    assert board.plant.bend_rad() > 0.1 and not list(board.fault_events)  # bent, no fault
    monkeypatch.setattr(Plant, "bend_rad", reference_bend_rad)
    slow = _primed_hold(SimBoard(ROBOTS["prototype"]))
    assert fast[0] == slow[0] == [0, 1]  # both set-points applied, each once

    assert max(fast[1]) > 0.5  # the pump ran: the bend term was in every period's pressure
    assert fast == slow
