"""``hoseprint run --plant dynamic`` from the command line (issue 19 item 3): a tiny planned
twin program (one corner, unshaped) run on the sim's swaying hose and on its static twin
plant. The journal's as-printed nozzle is the plant's: on the static plant the twin at the
measured lengths, on the dynamic one where the board's swaying hose had it, which after the
corner's stop rings at the hose's first mode about where the static plant rests."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hoseprint import cli
from hoseprint.runner.journal import read_journal

ROOT = Path(__file__).resolve().parents[1]
GCODE = """G21
G90
M83
G1 Z15 F600
G1 X0 Y0 F3000
;LAYER_CHANGE
;Z:15
G1 F3000
G1 X80 Y0 E1.0
G1 X80 Y60 E1.0
"""


def _plan(tmp: Path) -> Path:
    """examples/square_twin.toml on an 80 mm leg and a 60 mm one, unshaped."""
    (tmp / "corner.gcode").write_text(GCODE)
    table = tomllib.loads((ROOT / "examples" / "square_twin.toml").read_text())
    lines = ['name = "corner"', 'robot = "prototype"', 'model = "twin"',
             "[mount]", 'kind = "vertical-axis"', "base_m = [0.0, 0.0, 2.0]",
             "z_range_m = [1.2, 3.5]",
             "[path]", 'kind = "gcode"', f'file = "{tmp / "corner.gcode"}"',
             "[process]", *(f"{k} = {v}" for k, v in table["process"].items()),
             "[material]", 'preset = "paper"', "open_time_s = 1200",
             "[twin]", "pretension_m = 0.003", "[dynamics]", 'shaper = "none"']
    job = tmp / "corner.toml"
    job.write_text("\n".join(lines) + "\n")
    assert cli.main(["plan", str(job), "-o", str(tmp / "plan"), "--no-preview", "-q"]) == 0
    return tmp / "plan" / "program.csv"


@pytest.mark.slow
def test_run_plant_dynamic_journals_the_swaying_hose(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    program = _plan(tmp_path)
    capsys.readouterr()
    rows = {}
    for plant in ("dynamic", "twin"):
        journal = tmp_path / f"{plant}.sqlite"
        assert cli.main(["run", str(program), "--speedup", "max", "--plant", plant,
                         "--journal", str(journal), "--json", "-q"]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["state"] == "done"
        rows[plant] = read_journal(journal).rows
    dyn, static = rows["dynamic"], rows["twin"]
    np.testing.assert_array_equal(dyn.row, static.row)
    np.testing.assert_array_equal(dyn.nozzle_w, static.nozzle_w)  # one program
    assert np.isfinite(dyn.printed_w).all() and np.isfinite(static.printed_w).all()
    # both follow the planned nozzle (the drive's lag along the path: a few mm)
    for r in (dyn, static):
        assert np.linalg.norm(r.printed_w - r.nozzle_w, axis=1).max() < 6e-3
    # after the corner's stop the swaying hose rings across the second leg (along x, the
    # first leg's direction) about where the static plant rests: the 0.2 s stop from
    # 0.05 m/s leaves ~1 mm at the 3.3 Hz first mode (tests/test_in_motion.py); the static
    # plant's own count hunting is ~0.3 mm
    corner = int(np.argmin(np.linalg.norm(dyn.nozzle_w[:, :2] - [0.08, 0.0], axis=1)))
    after = (dyn.t_s >= dyn.t_s[corner]) & (dyn.t_s <= dyn.t_s[corner] + 0.6)
    sway_x = dyn.printed_w[after, 0] - static.printed_w[after, 0]
    assert np.abs(sway_x).max() > 0.6e-3
    # ... and a half period apart the sway has changed sign: a ring, not an offset
    assert sway_x.max() > 0.3e-3 and sway_x.min() < -0.3e-3
