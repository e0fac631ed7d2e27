"""The faults of docs/safety.md on the firmware ELF itself in simavr, each injected in the
harness: the turn count, a set-point too fast, a pressure that rises too fast, the measured
travel, the following error on its own, an underrun, and the tension estimate under a load.

The harness, its plant and the host side are those of ``tests/test_simavr.py`` (its
:class:`Board`); docs/hardware.md ("simavr") lists the injections. Every check reads the
board's own record (``STATUS``, ``STATS``) or the harness's pins, never the host's idea.
"""

from __future__ import annotations

import dataclasses
import struct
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
    t0 = time.monotonic()
    while board.state()["turns_pending"] and time.monotonic() - t0 < 1.0:
        time.sleep(0.005)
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
