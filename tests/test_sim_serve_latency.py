"""The virtual rig behind a slow line (``hoseprint sim serve --latency-ms MS``): every byte,
each way, reaches the other end MS ms of the rig's time after it was sent — a USB-serial
adapter's latency timer, a long line.

Judged by the board's own clock (the ``board_ms`` of its replies) and the rig's record of
what it applied, read apart from the host commands under test.
"""

from __future__ import annotations

import collections
import json
import math
import sys
from pathlib import Path

import pytest

from hoseprint import cli
from hoseprint.drive.link import LinkError
from hoseprint.drive.sim.serve import LineLatency, VirtualRig
from hoseprint.robot import Robot
from hoseprint.runner.check import INDEX_STRIDE

sys.path.insert(0, str(Path(__file__).parent))
from rigs import hoseprint, virtual_rig
from runner_programs import circle_program


@pytest.mark.parametrize(("value", "message"), [
    (-1.0, r"latency_ms must be >= 0, got -1.0"),
    (math.inf, r"latency_ms must be finite, got inf"),
    (math.nan, r"latency_ms must be finite, got nan"),
    ("20", r"latency_ms must be a number, got '20'"),
])
def test_a_bad_latency_is_a_named_error(value: object, message: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(LinkError, match=message):
        LineLatency(value)  # type: ignore[arg-type]
    with pytest.raises(LinkError, match=message):
        VirtualRig(Robot.prototype(), latency_ms=value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", ["-5", "inf", "nan"])
def test_a_bad_latency_option_is_a_usage_error(value: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["sim", "serve", f"--latency-ms={value}"]) == 2
    err = capsys.readouterr().err
    assert f"--latency-ms must be {'>= 0' if value == '-5' else 'finite'}, got" in err


def test_each_byte_arrives_the_latency_later_each_way_in_order() -> None:
    """30 ms: bytes sent at 0 and 5 ms of the rig's time reach the board at 30 and 35 ms,
    not a step before, in the order sent; the board's reply taken at 40 ms reaches the host
    at 70 ms; a host that closes the port loses what was still on its way to it."""
    line = LineLatency(30.0)
    line.to_board(0.000, b"ab")
    line.to_board(0.005, b"c")
    assert line.at_board(0.0299) == b""
    assert line.at_board(0.030) == b"ab"
    assert line.at_board(0.0349) == b""
    assert line.at_board(0.035) == b"c" and line.at_board(1.0) == b""
    assert line.to_host(0.040, b"xy") == b""
    assert line.to_host(0.0699, b"") == b""
    assert line.to_host(0.070, b"z") == b"xy"  # z sent at 70 ms arrives at 100 ms
    line.host_gone()
    assert line.to_host(1.0, b"") == b""
    assert LineLatency(0.0).to_host(0.5, b"now") == b"now"  # none: at once


@pytest.mark.slow
def test_a_status_round_trip_takes_twice_the_latency_of_the_boards_clock() -> None:
    """``drive status`` asks STATUS, then STATS once STATUS is answered: the board's clock
    between its two replies is a round trip (the reply's way out, the host, the request's
    way in), at least 2 × 30 ms behind a 30 ms line. (A Mega without the auto-reset: the
    round trip, not the host's patience with the 1 s bootloader, is what is measured.)"""
    with virtual_rig("--latency-ms", "30", "--no-reset-on-open") as rig:
        assert rig.state()["latency_ms"] == 30.0
        r = hoseprint("drive", "status", "--port", rig.path, "--json")
        assert r.returncode == 0, r.stderr
        st = json.loads(r.stdout)
    assert st["faults"] == []
    assert st["stats"]["board_ms"] - st["board_ms"] >= 60, st


def test_a_stock_megas_first_open_behind_a_slow_line_is_waited_for() -> None:
    """A stock Mega resets when its port is opened and its bootloader listens ~1 s before the
    firmware answers; behind a 150 ms line each way the first HELLO's answer comes ~1.3 s
    after the open, later than one window's resends (21 × 50 ms) last. The host keeps
    sending HELLO for ``BOOT_PATIENCE_S`` of the link's clock: ``drive status`` works the
    first time, and the rig's log shows the reset the open made."""
    with virtual_rig("--latency-ms", "150") as rig:
        r = hoseprint("drive", "status", "--port", rig.path, "--json")
        assert r.returncode == 0, r.stderr
        st = json.loads(r.stdout)
        assert rig.state()["resets"] >= 1  # the open reset it, as a stock Mega's does
    assert st["faults"] == [] and st["state"] == "idle"


@pytest.mark.slow
def test_a_run_behind_a_20_ms_line_applies_each_row_once_in_order(tmp_path: Path) -> None:
    """``hoseprint run`` of a 2 s program on the rig behind a 20 ms line each way: done,
    every row applied once, in order, by the rig's record. (Without the auto-reset, as
    above.)"""
    prog = circle_program(tmp_path / "program.csv", Robot.prototype(), seconds=2.0,
                          layers=1)
    log = tmp_path / "rig.log"
    with virtual_rig("--latency-ms", "20", "--no-reset-on-open", "--log", str(log)) as rig:
        r = hoseprint("run", str(tmp_path / "program.csv"), "--port", rig.path, "--no-prime",
                      "--journal", str(tmp_path / "journal.sqlite"), "--json")
        assert r.returncode == 0, r.stderr
        assert rig.state()["faults"] == []
    assert json.loads(r.stdout)["state"] == "done"
    applied = [int(ln.split()[1]) for ln in log.read_text().splitlines()
               if ln.startswith("applied ")]
    rows = [k // INDEX_STRIDE - 1 for k in applied if k % INDEX_STRIDE == 0]
    twice = [k for k, n in collections.Counter(rows).items() if n > 1]
    assert not twice, f"rows applied twice by the board: {twice[:10]}"
    assert rows == list(range(len(prog.t_s)))
