"""The simavr harness's own record of what the firmware applied, and the runner judged by it.

``hoseprint_sim --applied FILE`` reads the core's ``last_applied_index`` in the AVR's memory
at each control step (the ELF's symbol ``core``; the field's offset as avr-gcc lays it out)
and writes each new value (``applied INDEX T``) and each reset (``reset T``): the board's
record, apart from anything the host keeps. Here it is checked against the board's own
STATUS and set-point times, and then used to judge ``run_program`` on a lossy line with an
outage: each program row applied by the firmware once, in order — where the journal, which
the runner writes, would pass a runner that prints rows twice.
"""

from __future__ import annotations

import collections
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from hoseprint.drive import protocol as P
from hoseprint.drive.link import LinkError
from hoseprint.drive.sim.simavr import SimavrLink, read_applied
from hoseprint.robot import Robot
from hoseprint.runner.check import INDEX_STRIDE
from test_simavr import ELF, HARNESS, Board, make_firmware

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", autouse=True)
def built() -> None:
    make_firmware()


def _status_until(b: Board, what: str, match: object, timeout_s: float = 5.0) -> P.StatusReply:
    """STATUS after STATUS (each waits for its reply) until ``match(reply)``."""
    import time

    t0 = time.monotonic()
    while True:
        s = b.status()
        if match(s):  # type: ignore[operator]
            return s
        assert time.monotonic() - t0 < timeout_s, f"no STATUS with {what} in {timeout_s} s: {s}"


def _queue(b: Board, plan: list[tuple[int, int, tuple[int, ...]]]) -> None:
    for index, t_ms, counts in plan:
        assert b.ack(P.Setpoint(index, t_ms, counts)).code == P.AckCode.APPLIED


def test_the_record_is_what_the_board_applied_in_its_own_time(tmp_path: Path) -> None:
    """Set-points 3, 7, 12 and 20 at 0, 150, 400 and 1000 ms of job time: the record has
    each index once, in order, the last one the one STATUS reports, and the first three 150
    and 250 ms apart (simulated time: the job clock runs at one ms per board ms), within a
    step. (The last comes later: the board slows its clock towards the end of its queue,
    to stop along the path if no more set-points arrive.)"""
    log = tmp_path / "applied.log"
    b = Board("--applied", str(log))
    try:
        b.configure()
        here = b.status().encoder_counts
        plan = [(3, 0, here), (7, 150, tuple(c + 200 for c in here)),
                (12, 400, tuple(c + 300 for c in here)),
                (20, 1000, tuple(c + 300 for c in here))]
        _queue(b, plan)
        assert read_applied(log).indices == ()  # queued, not applied: the job is not running
        assert isinstance(b.ack(P.Run()), P.Ack)
        s = _status_until(b, "index 20 applied", lambda s: s.last_applied_index == 20)
        assert s.faults == 0
        # the harness writes a control step after the core applied it: the next STATUS
        # (answered after more steps) finds the line in the file
        b.status()
    finally:
        b.close()
    rec = read_applied(log)
    assert rec.indices == (3, 7, 12, 20) and rec.resets == ()
    np.testing.assert_allclose(np.diff(rec.t_s[:3]), [0.150, 0.250], atol=0.0015)
    assert rec.t_s[3] - rec.t_s[2] >= 0.600 - 0.0015


def test_a_reset_is_recorded_and_the_index_is_new_again(tmp_path: Path) -> None:
    """Indices 0, 1, 2; the bus hangs and the watchdog resets the board; after it index 2
    again (a new job after a reset starts its index rule afresh): the record has the reset
    between them and the second 2 (the core's stale memory across the reset is not read as
    an application)."""
    log = tmp_path / "applied.log"
    b = Board("--applied", str(log))
    try:
        b.configure()
        here = b.status().encoder_counts
        _queue(b, [(0, 0, here), (1, 50, here), (2, 100, here)])
        assert isinstance(b.ack(P.Run()), P.Ack)
        _status_until(b, "index 2 applied", lambda s: s.last_applied_index == 2)
        steps = b.state()["steps"]
        b.sim("spihang 1")  # the encoder read's busy-wait never ends: the watchdog resets it
        while b.state()["resets"] == 0:
            pass  # each state is a console round trip (the harness's time runs meanwhile)
        b.sim("spihang 0")
        while b.state()["steps"] <= steps + 50:
            pass  # the rebooted firmware runs its control steps again
        b.seq = 0  # a new session with the rebooted board
        b.parser = P.Parser()
        b.configure()
        s = b.status()
        assert s.reset_cause & P.ResetCause.WATCHDOG and s.last_applied_index == 0xFFFFFFFF
        _queue(b, [(2, 0, s.encoder_counts)])
        assert isinstance(b.ack(P.Run()), P.Ack)
        _status_until(b, "index 2 applied", lambda s: s.last_applied_index == 2)
        b.status()
        resets = b.state()["resets"]
    finally:
        b.close()
    rec = read_applied(log)
    assert rec.indices == (0, 1, 2, 2)
    # every reset the harness counted (the hang lasts until "spihang 0": one or more), each
    # between the two runs
    assert len(rec.resets) == resets >= 1
    assert rec.t_s[2] < min(rec.resets) and max(rec.resets) < rec.t_s[3]


def test_an_elf_without_the_core_symbol_is_a_named_error(tmp_path: Path) -> None:
    """An image whose symbols are stripped: the harness cannot find ``core``, says so and
    exits 2; the link raises it as a LinkError naming the image."""
    stripped = tmp_path / "stripped.elf"
    subprocess.run(["avr-objcopy", "--strip-all", str(ELF), str(stripped)], check=True)
    r = subprocess.run([str(HARNESS), "--applied", str(tmp_path / "a.log"), str(stripped)],
                       capture_output=True, text=True, timeout=10)
    assert r.returncode == 2
    assert f'no object "core" in {stripped}' in r.stderr
    with pytest.raises(LinkError, match=r"printed no pty .*exit 2.*no object \"core\""):
        SimavrLink(elf=stripped)


def _rows(indices: tuple[int, ...]) -> list[int]:
    """Program rows in the order the firmware applied them (approach set-points, whose
    indices lie between two rows', left out)."""
    return [k // INDEX_STRIDE - 1 for k in indices if k % INDEX_STRIDE == 0]


def test_each_row_once_in_order_by_the_firmwares_record_through_loss_and_an_outage(
        tmp_path: Path) -> None:
    """``run_program`` on the firmware in simavr through 10 % dropped and 10 % corrupted
    frames each way, 5 ms of latency, and after row 40 an outage of the board's replies for
    2.5 s (the board still hears the host, so its watchdog does not fire: "a link that comes
    back before the watchdog fires", issue 18): the runner loses the link, reconnects to a
    board that was running meanwhile, reconciles what it applied unjournaled and finishes.
    Judged by the harness's record: every row applied once, in order. (With the reconcile
    taken out, the runner re-sends the rows the board applied during the outage, 64 of them
    twice by this record, while its journal still lists each row once.)"""
    from hoseprint.drive.sim.faults import FaultSpec, FaultyLink
    from hoseprint.runner import RunOptions, RunProgress, run_program
    from hoseprint.runner.journal import read_journal
    from runner_programs import circle_program

    robot = Robot.prototype()
    prog = circle_program(tmp_path / "p.csv", robot, seconds=3.0)
    m = len(prog.t_s)
    inner = SimavrLink(applied_log=tmp_path / "applied.log")
    link = FaultyLink(inner, FaultSpec(drop=0.1, corrupt=0.1, delay_ms=5.0, disconnect_s=2.5,
                                       disconnect_at_s=1e6, disconnect_dir="in", seed=1))
    cut: list[int] = []

    def outage(p: RunProgress) -> None:
        if p.last_row >= 40 and not cut:
            cut.append(p.last_row)
            link.disconnect_at_s = link.now()  # the board's replies stop from now

    try:
        s = run_program(tmp_path / "p.csv", robot, link, tmp_path / "j.sqlite",
                        options=RunOptions(prime=False, manual_platform=False),
                        progress=outage)
    finally:
        link.close()
    assert cut and s.state == "done" and s.reconnects >= 1, s.to_text()
    assert s.window["resent"] > 0  # the loss was real: frames went again
    j = read_journal(tmp_path / "j.sqlite")
    kinds = [e.kind for e in j.events]
    assert kinds.index("disconnect") < kinds.index("reconnect") < kinds.index("done")
    rec = inner.applied_record()
    rows = _rows(rec.indices)
    twice = sorted(r for r, n in collections.Counter(rows).items() if n > 1)
    assert not twice, f"rows the firmware applied more than once: {twice[:10]} ({len(twice)})"
    assert rows == list(range(m))
    assert rec.resets == ()  # no watchdog reset of the AVR: the board ran throughout
    # the board applied rows the host had not journaled when it lost the link: the
    # reconcile path ran, with a positive count
    assert s.reconciled > 0 and "reconcile" in kinds
    np.testing.assert_array_equal(j.rows.row, np.arange(m))
    # the record's times are the firmware's: consecutive rows 20 ms apart (50 Hz) wherever
    # the board did not wait for set-points (an underrun) or hold
    dt = np.diff([t for k, t in zip(rec.indices, rec.t_s, strict=True)
                  if k % INDEX_STRIDE == 0])
    assert np.median(dt) == pytest.approx(1.0 / 50.0, abs=0.0015)
