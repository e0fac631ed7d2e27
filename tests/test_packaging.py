"""The wheel as a user gets it: built from the checkout, installed in a fresh virtual
environment outside the repository, and run there without a network.

The wheel must hold the firmware's C core built at install time with the Makefile's flags
(``firmware/host_flags.mk``: read from the library's own DWARF producer string) and the
demo's example files; the installed ``hoseprint`` must run the default sim board and a short
``hoseprint run`` with nothing from the checkout (its cwd elsewhere, no ``firmware/``), in a
network namespace of its own (``unshare -n``: nothing can download at run time). The
journal is read back with ``sqlite3``.
"""

from __future__ import annotations

import json
import os
import re
import sqlite3
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from hoseprint.robot import Robot

sys.path.insert(0, str(Path(__file__).parent))
from rigs import firmware_version
from runner_programs import circle_program

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _run(cmd: list[str], **kw: object) -> subprocess.CompletedProcess[str]:
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, **kw)  # type: ignore[call-overload]
    assert r.returncode == 0, f"{' '.join(cmd)}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def _flags() -> list[str]:
    text = (ROOT / "firmware" / "host_flags.mk").read_text()
    return [f for name in ("FW_CFLAGS", "FW_LIB_FLAGS")
            for f in re.search(rf"^{name} := (.*)$", text, re.M).group(1).split()]  # type: ignore[union-attr]


def test_the_wheel_installs_and_runs_the_sim_board_outside_the_checkout(tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels),
          str(ROOT)])
    (wheel,) = wheels.glob("hoseprint-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "hoseprint/drive/sim/native/libhpcore.so" in names
    assert {f"hoseprint/examples/{f}" for f in ("cylinder.toml", "cylinder_twin.toml",
                                                "triangle.toml")} <= names
    assert not any(n.startswith("firmware/") for n in names)
    # the core was compiled with the Makefile's flags: gcc records them (-g) in the library
    lib = tmp_path / "libhpcore.so"
    lib.write_bytes(zipfile.ZipFile(wheel).read("hoseprint/drive/sim/native/libhpcore.so"))
    producer = _run(["strings", "-a", str(lib)]).stdout
    line = next(s for s in producer.splitlines() if s.startswith("GNU C"))
    for flag in _flags():
        if flag not in ("-Wall", "-Wextra", "-Werror", "-pedantic", "-shared"):  # not recorded
            assert flag in line, (flag, line)
    assert "-O3" not in line and "-fwrapv" not in line  # not Python's own build flags

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q"]
    _run([*pip, str(wheel)], cwd=tmp_path)  # its dependencies from the registry
    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["HOSEPRINT_CONFIG"] = str(work / "config.toml")
    (work / "config.toml").write_text("")
    offline = ["unshare", "-n"]
    hoseprint = [*offline, str(venv / "bin" / "hoseprint")]
    where = _run([*offline, str(venv / "bin" / "python"), "-c",
                  "import hoseprint, hoseprint.demo as d; print(hoseprint.__file__); "
                  "print(d.EXAMPLES); print(d.demo_job('print_cylinder')['layers']['count'])"],
                 cwd=work, env=env).stdout.split()
    assert where[0].startswith(str(venv)) and where[1].startswith(str(venv))
    assert where[2] == "20"  # the demo's job from the packaged example file
    st = json.loads(_run([*hoseprint, "drive", "status", "--port", "sim", "--json"], cwd=work,
                         env=env).stdout)
    robot = Robot.prototype()
    assert st["firmware_version"] == firmware_version() and st["faults"] == []
    assert st["tendon_lengths_m"] == pytest.approx(list(robot.straight_tendon_lengths_m),
                                                   abs=1e-12)
    prog = circle_program(work / "program.csv", robot, seconds=2.0, layers=1)
    r = _run([*hoseprint, "run", "program.csv", "--speedup", "max", "--no-prime", "--json"],
             cwd=work, env=env)
    assert json.loads(r.stdout)["state"] == "done"
    con = sqlite3.connect(work / "journal.sqlite")
    try:
        rows = [i for (i,) in con.execute("SELECT idx FROM applied ORDER BY idx")]
    finally:
        con.close()
    assert rows == list(range(len(prog.t_s)))
