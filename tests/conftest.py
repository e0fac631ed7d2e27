"""Shared fixtures and the hypothesis profile (derandomized: the same examples every run)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from hypothesis import settings

from hoseprint import Robot

if TYPE_CHECKING:
    from hoseprint.plan import PlanSummary

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

settings.register_profile("hoseprint", derandomize=True, deadline=None, max_examples=200)
settings.load_profile("hoseprint")


@pytest.fixture(scope="session")
def prototype() -> Robot:
    return Robot.prototype()


def _plan_example_cylinder(out: Path, layers: int, rate_hz: int) -> Path:
    """``examples/cylinder.toml`` with ``layers`` layers at ``rate_hz``, planned into
    ``out/plan`` (no preview figures); returns its ``program.csv``."""
    from hoseprint.plan import plan_job

    text = (Path(__file__).resolve().parents[1] / "examples" / "cylinder.toml").read_text()
    assert "count = 100" in text and "rate_hz = 50" in text  # what is replaced below
    text = text.replace("count = 100", f"count = {layers}").replace(
        "rate_hz = 50", f"rate_hz = {rate_hz}")
    (out / "job.toml").write_text(text)
    plan_job(out / "job.toml", out / "plan", preview=None)
    return out / "plan" / "program.csv"


@pytest.fixture(scope="session")
def plan_example_cylinder() -> Callable[[Path, int, int], Path]:
    """Plans a small ``examples/cylinder.toml``: ``plan_example_cylinder(out, layers,
    rate_hz)`` → its ``program.csv``."""
    return _plan_example_cylinder


@pytest.fixture(scope="session")
def planned_example(tmp_path_factory: pytest.TempPathFactory
                    ) -> Callable[[str], tuple[PlanSummary, Path]]:
    """``planned_example(name)`` → ``(summary, folder)``: ``plan_job(examples/NAME, folder,
    preview=None)`` (the defaults), once per session, whichever test asks first; later asks
    get the same folder. The planner is deterministic (its inputs are the file), so a second
    plan of the same example would write the same program: each test still reads and checks
    the program and summary itself. The folder is read-only by agreement: a test that writes
    (a run's journal) writes into its own ``tmp_path``."""
    from hoseprint.plan import plan_job

    done: dict[str, tuple[PlanSummary, Path]] = {}

    def get(name: str) -> tuple[PlanSummary, Path]:
        if name not in done:
            out = tmp_path_factory.mktemp(f"plan-{Path(name).stem}")
            done[name] = (plan_job(EXAMPLES / name, out, preview=None), out)
        return done[name]
    return get


# A rig's settings (HOSEPRINT_PORT, HOSEPRINT_ROBOT, the user's config file) must not reach
# the tests, nor the commands they start in subprocesses: the config file is an empty one in
# a fresh folder, unless a test names another.
def _isolate_settings() -> None:
    import os
    import tempfile

    for name in ("HOSEPRINT_PORT", "HOSEPRINT_ROBOT"):
        os.environ.pop(name, None)
    config = Path(tempfile.mkdtemp(prefix="hoseprint-cfg-")) / "config.toml"
    config.write_text("")
    os.environ["HOSEPRINT_CONFIG"] = str(config)


_isolate_settings()


def pytest_sessionstart(session: pytest.Session) -> None:
    """The sim board's C core built from the checkout's sources before any test loads it
    (``make firmware-host-lib``: up to date in a blink; the package never compiles at run
    time). One process at a time (xdist workers share the file)."""
    import fcntl
    import subprocess

    root = Path(__file__).resolve().parents[1]
    if not (root / "Makefile").is_file():
        return
    with open(root / "firmware" / "host_flags.mk") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        r = subprocess.run(["make", "-s", "-C", str(root), "firmware-host-lib"],
                           capture_output=True, text=True)
    if r.returncode != 0:
        raise pytest.UsageError(f"make firmware-host-lib failed:\n{r.stdout}\n{r.stderr}")


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):
    """Keep each phase's report on its test item (``item.rep_setup``, ``item.rep_call``), so
    that a fixture's teardown can tell that its test failed and save what it knows."""
    report = yield
    setattr(item, f"rep_{report.when}", report)
    return report
