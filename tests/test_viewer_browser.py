"""`hoseprint view` in a real browser: headless Chromium (WebGL on SwiftShader) driven over the
DevTools protocol opens the page the command serves; the screenshots must show the hose, change
when a slider moves, and show the bead growing while a program plays."""

from __future__ import annotations

import csv
import queue
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hoseprint.runner.journal import Journal, RunIdentity, read_journal, rows_from_arrays

sys.path.insert(0, str(Path(__file__).parent))
from live_browser import Browser  # the DevTools driver beside the tests

pytestmark = pytest.mark.slow

PANEL_X = 930  # the GUI panel's left edge at 1280 px; the canvas is left of it
NOTE = (320, 160)  # viser's "software WebGL" notice, top left
GIZMO = 90  # the axes gizmo, bottom left


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Viewer:
    """``hoseprint view`` on a free port; its output (stdout and stderr) is read on a thread
    of its own, so that a full pipe never blocks it and a failing test can show it."""

    def __init__(self, *args: str) -> None:
        self.port = _free_port()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "hoseprint.cli", "view", "--http-port", str(self.port), *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.output: list[str] = []
        self._url = queue.SimpleQueue[str | None]()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        # the URL line, after any other (e.g. numba's cold-cache notice); None: it exited
        url = self._url.get(timeout=300)
        assert url, f"no URL printed: {''.join(self.output)!r}"
        self.url = url

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.output.append(line)
            m = re.search(r"serving on (http://127\.0\.0\.1:(\d+)/)", line)
            if m and int(m.group(2)) == self.port:
                self._url.put(m.group(1))
        self._url.put(None)

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(10)
        print(f"--- the viewer's output ---\n{''.join(self.output)}")  # shown when a test fails


def _canvas(img: np.ndarray) -> np.ndarray:
    """The 3D canvas part of a screenshot, less the GUI panel and viser's notice."""
    out = img[:, :PANEL_X].astype(int).copy()
    out[: NOTE[1], : NOTE[0]] = 255
    out[-GIZMO:, :GIZMO] = 255
    return out


def tube_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the hose tube's blue (lit, so shaded): blue well above red and green."""
    c = _canvas(img)
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    return (b > r + 60) & (b > g + 40)


def bead_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the planned bead's orange (240, 120, 20), drawn unlit."""
    c = _canvas(img)
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    return (r > 190) & (g > 70) & (g < 170) & (b < 90)


def printed_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the as-printed bead's red (200, 30, 30)."""
    c = _canvas(img)
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    return (r > 150) & (g < 80) & (b < 80)


def _wait_shot(browser: Browser, ok, timeout_s: float = 90.0) -> np.ndarray:
    deadline = time.monotonic() + timeout_s
    while True:
        img = browser.screenshot()
        if ok(img):
            return img
        if time.monotonic() > deadline:
            raise AssertionError("the page never showed what was expected")
        time.sleep(0.5)


def _click_until(browser: Browser, label: str, selector: str, done) -> np.ndarray:
    """Click a control until the page shows its effect (``done(screenshot)``); a click that
    lands while the page is busy may be lost, so up to three tries of 20 s."""
    for _ in range(3):
        browser.click_control(label, selector)
        try:
            return _wait_shot(browser, done, timeout_s=20)
        except AssertionError:
            continue
    raise AssertionError(f"clicking {label!r} never had its effect")


@pytest.fixture(scope="module")
def browser():
    with Browser(1280, 800) as b:
        yield b


@pytest.fixture(autouse=True)
def _page_on_failure(request, browser, tmp_path):
    """When a test fails: its page's text and a screenshot, saved beside its tmp_path and
    printed (pytest shows a failed test's teardown output)."""
    yield
    reports = [getattr(request.node, f"rep_{when}", None) for when in ("setup", "call")]
    if not any(r is not None and r.failed for r in reports):
        return
    try:
        text = browser.evaluate("document.body ? document.body.innerText : ''")
        Image.fromarray(browser.screenshot()).save(tmp_path / "failed.png")
    except Exception as exc:  # the page itself may be what failed
        text = f"(page unavailable: {exc})"
    print(f"--- page text ---\n{text}\n--- screenshot: {tmp_path / 'failed.png'}")


@pytest.fixture(scope="module")
def program(tmp_path_factory, plan_example_cylinder) -> Path:
    return plan_example_cylinder(tmp_path_factory.mktemp("viewer_job"), layers=3, rate_hz=20)


def test_hose_drawn_and_slider_changes_it(browser):
    viewer = _Viewer()
    try:
        browser.open(viewer.url)
        browser.wait_for("document.body.innerText.includes('Connected')")
        with_hose = _wait_shot(browser, lambda im: tube_mask(im).sum() > 1000)
        n_tube = int(tube_mask(with_hose).sum())

        # hide the hose: the background-only frame
        background = _click_until(browser, "hose", "input[type=checkbox]",
                                  lambda im: tube_mask(im).sum() < 20)
        assert tube_mask(background).sum() < 20 < n_tube
        # the hose is what differs: many pixels change, all where the tube was
        diff = np.abs(_canvas(with_hose) - _canvas(background)).max(axis=-1) > 40
        assert diff.sum() > 0.8 * n_tube
        ys, xs = np.nonzero(tube_mask(with_hose))
        box = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
        assert diff[box].sum() > 0.9 * diff.sum() - 2000  # the backbone lines may poke out

        before = _click_until(browser, "hose", "input[type=checkbox]",
                              lambda im: tube_mask(im).sum() > 0.9 * n_tube)
        browser.slider_to_end("θ2 (deg)")
        browser.wait_for(
            "[...document.querySelectorAll('[role=slider]')]"
            ".some(e => e.getAttribute('aria-valuenow') === '150')", timeout_s=20)
        m0 = tube_mask(before)
        after = _wait_shot(browser, lambda im: (tube_mask(im) ^ m0).sum() > 1500)
        moved = tube_mask(after) ^ m0
        assert moved.sum() > 0.2 * m0.sum()
    finally:
        viewer.close()


_T_SHOWN = ("(() => { const m = document.body.innerText.match(/t = ([0-9.]+) s of/);"
            " return m ? parseFloat(m[1]) : null; })()")


def _steady_shot(browser: Browser, mask) -> np.ndarray:
    """A screenshot once the drawing has settled: two in a row with the same ``mask`` count
    (the scene's last update may still be on its way when the playback stops)."""
    last = -1
    for _ in range(40):
        img = browser.screenshot()
        n = int(mask(img).sum())
        if n == last:
            return img
        last = n
    raise AssertionError("the drawing never settled")


def test_program_plays_bead_grows(browser, program):
    """Play, pause at about a third and two thirds of the program, play to its end: the time
    shown is where it stopped, and the bead grows from each stop to the next. The screenshots
    are taken paused, so a slow browser cannot miss the playback (it did, under load, when
    they were taken while it played)."""
    with program.open() as fh:  # the duration, by the csv module
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    duration = float(rows[-1]["t_s"])
    playing = "document.body.innerText.includes('Pause')"
    viewer = _Viewer("--program", str(program))
    try:
        browser.open(viewer.url)
        browser.wait_for("document.body.innerText.includes('Connected')")
        _wait_shot(browser, lambda im: tube_mask(im).sum() > 500)
        start = int(bead_mask(_steady_shot(browser, bead_mask)).sum())
        assert browser.evaluate(f"document.body.innerText.includes('of {duration:.1f} s')")
        assert browser.evaluate(_T_SHOWN) == 0.0
        stops = []
        for frac in (0.3, 0.6):
            _click_until(browser, "Play", "button", lambda im: browser.evaluate(playing))
            browser.wait_for(f"{_T_SHOWN} >= {frac * duration:.3f}", timeout_s=120, poll_s=0.1)
            _click_until(browser, "Pause", "button", lambda im: not browser.evaluate(playing))
            img = _steady_shot(browser, bead_mask)
            stops.append((browser.evaluate(_T_SHOWN), int(bead_mask(img).sum())))
        _click_until(browser, "Play", "button", lambda im: browser.evaluate(playing))
        end = f"t = {duration:.1f} s of {duration:.1f} s"
        browser.wait_for(f"document.body.innerText.includes({end!r})", timeout_s=120)
        final = int(bead_mask(_steady_shot(browser, bead_mask)).sum())
        (t1, n1), (t2, n2) = stops
        # paused where it was stopped: past each mark, before the end
        assert 0.3 * duration <= t1 < t2 < duration, (stops, duration)
        assert start < 50
        assert final > 1000
        assert start < n1 < n2 < final, (start, stops, final)
    finally:
        viewer.close()


def test_journal_shows_printed_bead(browser, program, tmp_path):
    from hoseprint.plan.pipeline.programfile import read_program

    prog = read_program(program)
    n = prog.n_setpoints // 2
    idx = np.arange(n)
    offset = np.array([0.03, 0.0, 0.0])  # a known perturbation: 30 mm along x
    path = tmp_path / "journal.sqlite"
    ident = RunIdentity(program_sha256="ab" * 32, robot_sha256="cd" * 32,
                        firmware_version="0.1.0", n_tendons=6, program_path=str(program))
    with Journal.create(path, ident) as j:
        j.record(rows_from_arrays(
            idx, 6, t_s=prog.t_s[:n], host_time_s=1.7e9 + prog.t_s[:n], layer=prog.layer[:n],
            printing=prog.printing[:n], flow_lpm=prog.flow_lpm[:n],
            pressure_bar=np.full(n, 3.5), commanded_m=prog.tendon_lengths_m[:n],
            measured_m=prog.tendon_lengths_m[:n], nozzle_w=prog.nozzle_w[:n],
            printed_w=prog.nozzle_w[:n] + offset, platform_z_m=prog.platform_w[:n, 2]))
        j.event("fault", "over-pressure 15.2 bar")
    assert read_journal(path).rows.row.size == n
    viewer = _Viewer("--program", str(program), "--journal", str(path))
    try:
        browser.open(viewer.url)
        browser.wait_for("document.body.innerText.includes('over-pressure 15.2 bar')")
        img = _wait_shot(browser, lambda im: printed_mask(im).sum() > 1000)
        assert printed_mask(img).sum() > 1000
        assert browser.evaluate("document.body.innerText.includes('3.50 bar')")
    finally:
        viewer.close()
