"""The command line: arguments reach the library, output is right, errors are clean."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import quad

from hoseprint.cli import main

D = 0.055


def run_json(capsys, *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_ik_degrees_equals_paper_equations(capsys) -> None:
    out = run_json(capsys, "ik", "0", "0", "90", "60", "--deg")
    expected_l4 = 1.4 - 2 * (np.pi / 2) * D  # eq. (17) with theta_d = pi/2 in tendon 4's plane
    assert out["model"] == "euler"
    assert out["tendon_lengths_m"][3] == pytest.approx(expected_l4, abs=1e-12)
    out = run_json(capsys, "ik", "0", "0", "1.5707963267948966", "1.0471975511965976",
                   "--model", "constant")
    assert out["tendon_lengths_m"][3] == pytest.approx(1.4 - (np.pi / 2) * D, abs=1e-12)


def test_fk_straight_and_shape_round_trip(capsys) -> None:
    out = run_json(capsys, "fk", "0", "0", "0", "0")
    assert out["position_m"] == pytest.approx([0.0, 0.0, 1.4], abs=1e-15)
    # CC at Fig. 7 (theta = pi/2 in phi = 0, then pi/2 in phi = pi): proximal tendons
    # 0.7 - (pi/2) d cos(beta); the distal ones' two sections cancel (cos(b) = -cos(b - pi))
    beta = np.deg2rad([0.0, 120.0, 240.0])
    lengths = [*(0.7 - np.pi / 2 * D * np.cos(beta)), 1.4, 1.4, 1.4]
    out = run_json(capsys, "shape", *(f"{v:.7f}" for v in lengths), "--model", "constant")
    got = np.array(out["shape_rad"])  # as bending vectors: phi = pi and -pi are one plane
    vectors = got[:, :1] * np.stack([np.cos(got[:, 1]), np.sin(got[:, 1])], axis=-1)
    np.testing.assert_allclose(vectors, [[np.pi / 2, 0.0], [-np.pi / 2, 0.0]], atol=3e-6)
    assert out["residual_m"] < 1e-6


def test_compare_writes_png_and_reports_difference(capsys, tmp_path: Path) -> None:
    png = tmp_path / "cmp.png"
    out = run_json(capsys, "compare", "90", "0", "90", "180", "--deg", "--png", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cc = np.array(out["models"]["constant"]["nozzle_position_m"])
    # Fig. 7 with CC: two quarter arcs of radius 0.7/(pi/2), the second bending back
    r = 0.7 / (np.pi / 2)
    np.testing.assert_allclose(cc, [2 * r, 0.0, 2 * r], atol=1e-12)
    eu = np.array(out["models"]["euler"]["nozzle_position_m"])
    # Euler, the same S-bend: each section ends at L (int sin, int cos)(pi/2 u^2) du in its
    # plane; the second, turned by the first's pi/2 and bending back, adds (z, 0, x)
    x = 0.7 * quad(lambda u: np.sin(np.pi / 2 * u * u), 0.0, 1.0, epsabs=1e-15)[0]
    z = 0.7 * quad(lambda u: np.cos(np.pi / 2 * u * u), 0.0, 1.0, epsabs=1e-15)[0]
    np.testing.assert_allclose(eu, [x + z, 0.0, z + x], atol=1e-12)
    assert out["nozzle_position_difference_m"] == pytest.approx(np.linalg.norm(cc - eu))


def test_compare_needs_two_models(prototype) -> None:
    from hoseprint.studies.compare import compare_models

    with pytest.raises(ValueError, match=r"at least 2 model names, got \('euler',\)"):
        compare_models(prototype, np.zeros((2, 2)), names=("euler",))


def test_user_errors_exit_2_with_message(capsys, tmp_path: Path) -> None:
    assert main(["ik", "0.1", "0.2", "0.3"]) == 2
    assert "expected 4 angles" in capsys.readouterr().err
    assert main(["fk", "0", "0", "-1", "0"]) == 2
    assert "theta of section 2 must be >= 0" in capsys.readouterr().err
    assert main(["ik", "0", "0", "0", "0", "--model", "nope"]) == 2
    assert "known models: " in (err := capsys.readouterr().err) and "constant" in err
    assert main(["shape", "0.7", "0.7", "0.7", "1.5", "1.5", "1.5"]) == 2
    assert "from any shape" in capsys.readouterr().err
    assert main(["fk", "0", "0", "0", "0", "--robot", str(tmp_path / "none.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_writes_the_paper_experiments(tmp_path: Path) -> None:
    """Through the installed console script, as a user runs it."""
    exe = Path(sys.executable).with_name("hoseprint")
    proc = subprocess.run([str(exe), "demo", "-o", str(tmp_path)], capture_output=True,
                          text=True, check=True)
    assert "fig6_distal_bend" in proc.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    fig6 = summary["fig6_distal_bend"]["models"]
    # CC, Fig. 6: the distal quarter arc in the pi/3 plane below a straight proximal section
    r = 0.7 / (np.pi / 2)
    expected = [r * np.cos(np.pi / 3), r * np.sin(np.pi / 3), 0.7 + r]
    np.testing.assert_allclose(fig6["constant"]["nozzle_position_m"], expected, atol=1e-12)
    for name in ("fig6_distal_bend", "fig7_both_sections"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    # the twin replay: data and figures (figures.experiment_report), the rows of docs/twin.md
    twin_dir = tmp_path / "twin_experiment"
    for name in ("experiment.txt", "experiment.json", "robot.toml", "fig6_distal_bend.png",
                 "fig7_both_sections.png", "sweep_pretension.png"):
        assert (twin_dir / name).stat().st_size > 0
    errors = [row["orientation_error_deg"] for row in summary["twin_experiment"]["rows"]]
    np.testing.assert_allclose(errors, [15.9, 58.4, 16.5, 39.2], atol=0.05)
    # the planned print: every row's tendon lengths are eqs. (14)-(19) of its shape columns
    import csv

    with (tmp_path / "print_cylinder" / "program.csv").open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    assert len(rows) > 10_000
    beta = np.deg2rad([0, 120, 240, 60, 180, 300])
    for row in rows[::997]:
        tp, pp, td, pd = (float(row[k]) for k in ("theta_1_rad", "phi_1_rad", "theta_2_rad",
                                                    "phi_2_rad"))
        expected = 0.7 - 2 * tp * D * np.cos(beta - pp)
        expected[3:] += 0.7 - 2 * td * D * np.cos(beta[3:] - pd)
        got = [float(row[f"l_{i}_m"]) for i in range(1, 7)]
        np.testing.assert_allclose(got, expected, atol=2e-9)
    # the main print: planned with the twin, run on the sim drive with the twin as plant,
    # every set-point of the program journaled once, and the report of the run
    from hoseprint.runner.journal import read_journal

    run_dir = tmp_path / "print_cylinder_twin"
    with (run_dir / "program.csv").open() as fh:
        n_rows = sum(1 for line in fh if line and not line.startswith("#")) - 1
    data = read_journal(run_dir / "journal.sqlite")
    assert data.state == "done"
    np.testing.assert_array_equal(data.rows.row, np.arange(n_rows))
    rep = json.loads((run_dir / "report.json").read_text())
    assert rep["executed"] and rep["path_error_rms_m"] < 1e-3
    assert (run_dir / "report.html").stat().st_size > 50_000
    assert (run_dir / "run.mcap").stat().st_size > 0
    assert "hoseprint view --program" in proc.stdout
    # the brief comparison: the kinematic plans miss by what the twin predicted from their
    # lengths (an independent route: the plan's own twin solve vs the drive and the plant)
    runs = {r["model"]: r for r in json.loads(
        (tmp_path / "as_printed" / "as_printed.json").read_text())}
    assert runs["twin"]["path_error_rms_m"] < 1e-3
    for m in ("constant", "euler"):
        assert runs[m]["path_error_rms_m"] > 10e-3
        assert runs[m]["path_error_rms_m"] == pytest.approx(runs[m]["predicted_rms_m"], rel=0.1)
    assert (tmp_path / "as_printed" / "as_printed.png").stat().st_size > 20_000


def _subcommands(parser: Any) -> list[tuple[tuple[str, ...], Any]]:
    import argparse

    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out.append(((name,), sub))
                out += [((name, *k), p) for k, p in _subcommands(sub)]
    return out


def test_every_command_has_an_example_in_its_help(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 11: every command's --help shows an example; the examples on the built-in
    prototype (no board, no file of the user's) run as written and exit 0 (in a fresh
    folder: ``hoseprint compare`` writes compare.png where it runs, not into the checkout)."""
    import shlex

    monkeypatch.chdir(tmp_path)

    from hoseprint.cli import build_parser

    commands = _subcommands(build_parser())
    assert len(commands) >= 20
    runnable = []
    for names, p in commands:
        epilog = p.epilog or ""
        assert "example" in epilog, f"hoseprint {' '.join(names)} --help has no example"
        for line in epilog.splitlines():
            line = line.strip()
            if line.startswith(("hoseprint ik ", "hoseprint fk ", "hoseprint shape ",
                                "hoseprint compare ")):
                runnable.append(line)
    assert len(runnable) == 4
    for line in runnable:
        assert main(shlex.split(line)[1:]) == 0, line
    assert (tmp_path / "compare.png").stat().st_size > 0  # there, not in the checkout
