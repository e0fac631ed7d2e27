"""The live viewer's server side, in process (no browser): what it draws for a pose, a program
and a journal written by the real journal writer while it is followed; the twin at the drawn
tendon lengths; `hoseprint view`'s one-line errors."""

from __future__ import annotations

import itertools
import math
import queue
import re
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hoseprint.cli import build_parser, main
from hoseprint.models import model
from hoseprint.robot import Robot
from hoseprint.runner.journal import Journal, RunIdentity, rows_from_arrays
from hoseprint.view.live import LiveViewer, PortInUseError, default_speed
from hoseprint.view.live_geometry import to_world

R_WB = np.diag([1.0, -1.0, -1.0])
OFFSET = np.array([0.0, 0.02, -0.005])  # the as-printed bead's known perturbation, m


@pytest.fixture(scope="module")
def program(tmp_path_factory, plan_example_cylinder) -> Path:
    return plan_example_cylinder(tmp_path_factory.mktemp("live_job"), layers=2, rate_hz=10)


def _record(j: Journal, prog, lo: int, hi: int) -> None:
    idx = np.arange(lo, hi)
    sl = slice(lo, hi)
    j.record(rows_from_arrays(
        idx, 6, t_s=prog.t_s[sl], host_time_s=1.7e9 + prog.t_s[sl], layer=prog.layer[sl],
        printing=prog.printing[sl], flow_lpm=prog.flow_lpm[sl],
        pressure_bar=np.linspace(1.0, 2.0, hi - lo), commanded_m=prog.tendon_lengths_m[sl],
        measured_m=prog.tendon_lengths_m[sl], nozzle_w=prog.nozzle_w[sl],
        printed_w=prog.nozzle_w[sl] + OFFSET, platform_z_m=prog.platform_w[sl, 2]))


def _until(cond, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _printed_by_loop(prog, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    p = prog.nozzle_w[:n] + OFFSET
    return [(p[i], p[i + 1]) for i in range(n - 1)
            if prog.printing[i] and prog.printing[i + 1] and prog.layer[i] == prog.layer[i + 1]]


def test_journal_followed_while_written(program, tmp_path):
    from hoseprint.plan.pipeline.programfile import read_program

    prog = read_program(program)
    half = prog.n_setpoints // 2
    path = tmp_path / "journal.sqlite"
    ident = RunIdentity(program_sha256="ab" * 32, robot_sha256="cd" * 32,
                        firmware_version="0.1.0", n_tendons=6, program_path=str(program))
    j = Journal.create(path, ident)
    _record(j, prog, 0, half)
    viewer = LiveViewer(Robot.prototype(), program=program, journal=path, http_port=0, twin=False,
                        journal_poll_s=0.05)
    try:
        assert viewer.journal is not None and viewer.journal.n_rows == half
        expected = _printed_by_loop(prog, half)
        got = viewer.drawn["/journal/printed"]
        assert got.shape == (len(expected), 2, 3) and len(expected) > 100
        np.testing.assert_allclose(got, np.array(expected), atol=1e-12)
        assert "faults: 0" in viewer.gui_job.content
        # the job goes on: more rows and a fault, picked up by polling the file
        _record(j, prog, half, prog.n_setpoints)
        j.event("fault", "over-pressure 15.2 bar")
        j.set_state("faulted")
        _until(lambda: "over-pressure 15.2 bar" in viewer.gui_job.content)
        assert viewer.journal.n_rows == prog.n_setpoints
        expected = _printed_by_loop(prog, prog.n_setpoints)
        np.testing.assert_allclose(viewer.drawn["/journal/printed"], np.array(expected),
                                   atol=1e-12)
        text = viewer.gui_job.content
        assert "state **faulted**" in text and "pressure 2.00 bar (max 2.00)" in text
        err_mm = 1e3 * np.linalg.norm(OFFSET)
        assert f"RMS {err_mm:.1f} mm, max {err_mm:.1f} mm" in text
        # the hose follows the journal: its last commanded lengths, through the model
        viewer.gui_source.value = "journal"
        np.testing.assert_allclose(viewer.pose_lengths_m, prog.tendon_lengths_m[-1])
    finally:
        viewer.close()
        j.close()


def test_program_bead_grows_and_platform_moves(program):
    viewer = LiveViewer(Robot.prototype(), program=program, http_port=0, twin=False)
    try:
        tr = viewer.track
        assert tr is not None and tr.platform_moves
        counts = []
        for t in np.linspace(0.0, tr.duration_s, 5):
            viewer.gui_time.value = float(t)
            counts.append(viewer.drawn["/bead/planned"].shape[0])
        assert counts[0] == 0 and all(b > a for a, b in itertools.pairwise(counts))
        m = model(tr.meta["model"], viewer.robot)
        f = tr.row.size - 1
        np.testing.assert_allclose(viewer.drawn["/hose/backbone"][-1], tr.nozzle_w[f], atol=2e-6)
        top = viewer.drawn["/hose/backbone"][0]
        np.testing.assert_allclose(top, tr.platform_w[f])
        assert tr.platform_w[f, 2] != tr.platform_w[0, 2]
        assert m.name == "euler"
        assert default_speed(77.0) == "5" and default_speed(60.0) == "2"
        assert default_speed(10.0) == "0.5"
        assert default_speed(1e9) == "500"
    finally:
        viewer.close()


@pytest.mark.slow
def test_sliders_pose_the_models_and_the_twin_solves_at_their_lengths():
    from hoseprint.twin import Twin

    robot = Robot.prototype()
    viewer = LiveViewer(robot, http_port=0)
    try:
        viewer.gui_theta[1].value = 60.0
        viewer.gui_phi[1].value = -45.0
        shape = np.array([[math.radians(30.0), 0.0], [math.radians(60.0), math.radians(-45.0)]])
        platform = np.array([0.0, 0.0, robot.total_length_m])
        cc = model("constant", robot)
        np.testing.assert_allclose(viewer.pose_lengths_m, cc.tendon_lengths(shape))
        np.testing.assert_allclose(viewer.drawn["/hose/backbone"],
                                   platform + cc.backbone(shape, 24) @ R_WB.T, atol=1e-12)
        eu = model("euler", robot).backbone(shape, 24)
        np.testing.assert_allclose(viewer.drawn["/backbone/euler"][:, 0],
                                   to_world(eu[:-1], platform), atol=1e-12)
        try:
            _until(lambda: viewer.twin_result is not None and np.allclose(
                viewer.twin_result.tendon_lengths_m, cc.tendon_lengths(shape)), timeout_s=300)
        except AssertionError:
            raise AssertionError(f"no twin result: {viewer.gui_readout.content}") from None
        ref = Twin(robot).solve(lengths_m=cc.tendon_lengths(shape), raise_on_unreachable=False)
        np.testing.assert_allclose(viewer.twin_result.position_b, ref.position_b, atol=1e-6)
        np.testing.assert_allclose(viewer.twin_result.tensions_n, ref.tensions_n,
                                   rtol=1e-5, atol=1e-3)
        _until(lambda: "twin: equilibrium" in viewer.gui_readout.content)
        assert f"| 4 | {1e3 * cc.tendon_lengths(shape)[3]:.2f} |" in viewer.gui_readout.content
        # The read-out rounds each tension to the newton; the viewer's warm-started solve and the
        # fresh one agree to rtol 1e-5, so a value near a half-newton may round either way.
        rows = re.findall(r"^\| (\d) \| [-\d.]+ \| [-+\d.]+ \| (-?\d+) \|$",
                          viewer.gui_readout.content, flags=re.M)
        assert [int(i) for i, _ in rows] == list(range(1, robot.n_tendons + 1))
        np.testing.assert_allclose([float(t) for _, t in rows], ref.tensions_n, atol=0.51)
    finally:
        viewer.close()


class _GatedTwin:
    """A real twin whose every solve waits for the test: ``started`` gets the lengths of each
    solve as it begins, ``release`` lets one solve run."""

    started: queue.Queue = queue.Queue()
    release = threading.Semaphore(0)

    def __init__(self, robot: Robot) -> None:
        from hoseprint.twin import Twin

        self._twin = Twin(robot)

    def solve(self, *, lengths_m, **kwargs):
        type(self).started.put(np.array(lengths_m))
        assert type(self).release.acquire(timeout=300), "the test never released the solve"
        return self._twin.solve(lengths_m=lengths_m, **kwargs)


@pytest.fixture()
def gated_twin(monkeypatch):
    import hoseprint.view.live_twin as live_twin

    monkeypatch.setattr(_GatedTwin, "started", queue.Queue())
    monkeypatch.setattr(_GatedTwin, "release", threading.Semaphore(0))
    monkeypatch.setattr(live_twin, "Twin", _GatedTwin)
    return _GatedTwin


def _readout_tensions(content: str) -> list[str]:
    return re.findall(r"^\| \d \| [-\d.]+ \| [-+\d.]+ \| (\S+) \|$", content, flags=re.M)


def test_readout_never_shows_another_poses_tensions(gated_twin):
    from hoseprint.twin import Twin
    from hoseprint.view.live_twin import TwinSolve

    robot = Robot.prototype()
    cc = model("constant", robot)
    viewer = LiveViewer(robot, http_port=0)
    try:
        first = gated_twin.started.get(timeout=300)  # the drawn pose's solve has begun
        np.testing.assert_array_equal(first, viewer.pose_lengths_m)
        assert _readout_tensions(viewer.gui_readout.content) == ["–"] * robot.n_tendons
        gated_twin.release.release()
        _until(lambda: "twin: equilibrium" in viewer.gui_readout.content, timeout_s=300)
        ref1 = Twin(robot).solve(lengths_m=first, raise_on_unreachable=False)
        np.testing.assert_allclose([float(t) for t in _readout_tensions(
            viewer.gui_readout.content)], ref1.tensions_n, atol=0.51)

        viewer.gui_theta[0].value = 50.0  # a new pose: its solve waits at the gate
        second = gated_twin.started.get(timeout=60)
        shape = np.array([[math.radians(50.0), 0.0], [math.radians(20.0), math.radians(90.0)]])
        np.testing.assert_allclose(second, cc.tendon_lengths(shape))
        content = viewer.gui_readout.content
        assert "twin: solving this pose" in content and "equilibrium" not in content
        assert _readout_tensions(content) == ["–"] * robot.n_tendons
        # A solve of the previous pose arriving now (the race CI saw) is not shown either.
        viewer._on_twin_solve(TwinSolve(first, ref1, "twin: equilibrium, 1.0 ms"))
        content = viewer.gui_readout.content
        assert "twin: solving this pose" in content
        assert _readout_tensions(content) == ["–"] * robot.n_tendons

        gated_twin.release.release()
        _until(lambda: "twin: equilibrium" in viewer.gui_readout.content, timeout_s=60)
        ref2 = Twin(robot).solve(lengths_m=second, raise_on_unreachable=False)
        got = [float(t) for t in _readout_tensions(viewer.gui_readout.content)]
        np.testing.assert_allclose(got, ref2.tensions_n, atol=0.51)
        assert np.max(np.abs(ref2.tensions_n - ref1.tensions_n)) > 5.0  # two poses told apart
    finally:
        gated_twin.release.release(10)
        viewer.close()


def test_twin_worker_solves_only_the_latest_request(gated_twin):
    from hoseprint.view.live_twin import TwinWorker

    robot = Robot.prototype()
    straight = robot.straight_tendon_lengths_m
    done: queue.Queue = queue.Queue()
    worker = TwinWorker(robot, done.put)
    worker.start()
    try:
        a, b, c = (straight - d for d in (0.001, 0.002, 0.003))
        worker.request(a)
        np.testing.assert_array_equal(gated_twin.started.get(timeout=300), a)
        worker.request(b)  # both arrive while a is solved: b is overtaken by c
        worker.request(c)
        gated_twin.release.release()
        np.testing.assert_array_equal(gated_twin.started.get(timeout=60), c)
        gated_twin.release.release()
        solve = done.get(timeout=60)
        assert solve.is_for(c) and not solve.is_for(a)
        assert solve.result is not None and solve.message.startswith("twin: ")
        np.testing.assert_allclose(solve.result.tendon_lengths_m, c, atol=1e-9)
        assert done.empty() and gated_twin.started.empty()  # a was never handed on, b never solved
    finally:
        worker.stop()
        gated_twin.release.release(10)


def test_port_in_use_is_refused():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(PortInUseError,
                           match=f"--http-port {port}: already in use on 127.0.0.1"):
            LiveViewer(Robot.prototype(), http_port=port, twin=False)


def test_cli_errors_are_one_line_exit_2_or_1(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    cases = [
        (["--program", str(tmp_path / "none.csv")], "--program .*none.csv: no such file"),
        (["--journal", str(tmp_path / "none.sqlite")], "--journal .*none.sqlite: no such file"),
        (["--robot", str(tmp_path / "none.toml")], "--robot .*none.toml: no such file"),
        (["--robot", str(bad)], "bad.toml"),
        (["--http-port", "70000"], r"--http-port must be an integer in \[0, 65535\], got 70000"),
    ]
    for extra, pattern in cases:
        assert main(["view", *extra]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("hoseprint view: error: ")
        assert re.search(pattern, err), err
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["view", "--http-port", str(port)]) == 1  # the machine's state: exit 1
        err = capsys.readouterr().err
        assert err == f"hoseprint view: error: --http-port {port}: already in use on 127.0.0.1\n"


def test_view_help_has_an_example():
    sub = build_parser()._subparsers._group_actions[0].choices["view"]  # type: ignore[union-attr]
    text = sub.format_help()
    assert "example: hoseprint view --program" in text and "--host" in text


def test_journal_without_program(program, tmp_path):
    from hoseprint.plan.pipeline.programfile import read_program

    prog = read_program(program)
    path = tmp_path / "journal.sqlite"
    ident = RunIdentity(program_sha256="ab" * 32, robot_sha256="cd" * 32,
                        firmware_version="0.1.0", n_tendons=6)
    with Journal.create(path, ident) as j:
        _record(j, prog, 0, 120)
    viewer = LiveViewer(Robot.prototype(), journal=path, http_port=0, twin=False)
    try:
        assert viewer.gui_source.value == "journal" and viewer.track is None
        np.testing.assert_allclose(viewer.drawn["/journal/printed"],
                                   np.array(_printed_by_loop(prog, 120)), atol=1e-12)
        np.testing.assert_allclose(viewer.pose_lengths_m, prog.tendon_lengths_m[119])
        # the hose hangs from the journalled platform height
        np.testing.assert_allclose(viewer.drawn["/hose/backbone"][0],
                                   [0.0, 0.0, prog.platform_w[119, 2]])
    finally:
        viewer.close()


def test_the_ticker_plays_to_the_end_and_polls_the_journal_when_due():
    from hoseprint.view.live_ticker import Playback, Ticker

    class Follower:  # a journal that changes at its second poll
        polls = 0

        def poll(self):
            self.polls += 1
            return f"journal at poll {self.polls}" if self.polls == 2 else None

    playback, follower = Playback(duration_s=10.0), Follower()
    shown, journals = [], []

    def on_time(t_s, at_end):  # as the viewer's slider does: the time shown moves
        playback.seek(t_s)
        shown.append((t_s, at_end))

    ticker = Ticker(playback=playback, speed=lambda: 4.0, on_time=on_time, follower=follower,
                    poll_s=1.5, on_journal=journals.append)
    ticker.step(100.0)  # paused: no time; the first step polls
    assert shown == [] and follower.polls == 1
    assert playback.toggle(now=100.0) is True
    for now in (101.0, 102.0, 103.0):  # 4 s of program per second, up to its end at 10 s
        ticker.step(now)
    assert shown == [(4.0, False), (8.0, False), (10.0, True)]
    assert follower.polls == 2 and journals == ["journal at poll 2"]  # at 100 and 102
    assert playback.toggle(now=104.0) is False and playback.toggle(now=105.0) is True
    assert playback.t_s == 0.0  # played again from the start
