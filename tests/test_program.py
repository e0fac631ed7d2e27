"""End-to-end planning tests: job -> program.csv + summary.json, checked independently.

Every program written here is read back with the ``csv`` module (not the package's reader)
and checked against references computed in the tests: the model's tendon lengths of each
row's shape, the model's forward kinematics mapped to the world frame plus the platform,
finite-difference tendon speeds and accelerations against the drive's limits, least-squares
circle and line fits, the bead area written out, Euler-curve tip offsets by scipy quadrature,
hand arithmetic on G-code fixtures, and the absolute-volume closure of the mortar mix.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from hoseprint import Robot, model
from hoseprint.cli import main
from hoseprint.figures.preview import preview_figures
from hoseprint.plan import (
    OpenTimeError,
    PlanSummary,
    ProgramFormatError,
    iter_program,
    plan,
    plan_job,
    read_program,
    write_program,
)
from hoseprint.plan.pipeline.job import job_from_dict
from hoseprint.plan.pose.ik import WorkspaceError
from hoseprint.plan.timing.schedule import LimitError
from hoseprint.process import MixDesign

EXAMPLES = Path(__file__).parents[1] / "examples"
GCODE = Path(__file__).parent / "data" / "gcode"
R_WB = np.diag([1.0, -1.0, -1.0])
RATE = 50.0
V = 0.05
A = 0.25
W, H = 0.05, 0.015


def _job_dict(path: dict, layers: dict | None = None, *, process: dict | None = None,
              mount: dict | None = None, material: dict | None = None,
              robot: str = "prototype", shaper: str = "none") -> dict:
    data = {
        "robot": robot,
        "model": "euler",
        "mount": mount or {"kind": "vertical-axis", "base_m": [0.0, 0.0, 2.0],
                           "z_range_m": [1.2, 3.5]},
        "path": path,
        "process": {"bead_width_m": W, "bead_height_m": H, "speed_mps": V, "rate_hz": RATE,
                    "accel_mps2": A, **(process or {})},
        "material": material or {"preset": "paper", "open_time_s": 1200},
        # the references here are the trapezoid time law's (ramps of v / a); the shaped
        # programs every job gets by default are tested in test_shaped_plan.py
        "dynamics": {"shaper": shaper},
    }
    if layers is not None:
        data["layers"] = layers
    return data


def _job(path: dict, *, layers: dict | None = None, process: dict | None = None,
         mount: dict | None = None, material: dict | None = None, robot: str = "prototype",
         base_dir: Path = Path("."), shaper: str = "none"):
    data = _job_dict(path, layers, process=process, mount=mount, material=material, robot=robot,
                     shaper=shaper)
    return job_from_dict(data, source="test.toml", base_dir=base_dir)


def _read_csv(path: Path) -> tuple[dict[str, str], dict[str, np.ndarray]]:
    meta, rows, header = {}, [], None
    with path.open(encoding="utf-8") as fh:
        for line in csv.reader(fh):
            if not line:
                continue
            if line[0].startswith("#"):
                text = ",".join(line)[1:].strip()
                if ":" in text:
                    k, v = text.split(":", 1)
                    meta[k.strip()] = v.strip()
            elif header is None:
                header = line
            else:
                rows.append([float(x) for x in line])
    data = np.array(rows)
    return meta, {name: data[:, i] for i, name in enumerate(header)}


def _check_rows(cols: dict[str, np.ndarray], robot: Robot, name: str = "euler") -> None:
    """The per-row references every program must meet."""
    kin = model(name, robot)
    k, n = robot.n_sections, robot.n_tendons
    shape = np.stack([np.column_stack([cols[f"theta_{s + 1}_rad"], cols[f"phi_{s + 1}_rad"]])
                      for s in range(k)], axis=1)
    lengths = np.column_stack([cols[f"l_{i + 1}_m"] for i in range(n)])
    np.testing.assert_allclose(lengths, kin.tendon_lengths(shape), rtol=0, atol=2e-9)
    nozzle = np.column_stack([cols[f"nozzle_{a}_m"] for a in "xyz"])
    platform = np.column_stack([cols[f"platform_{a}_m"] for a in "xyz"])
    tip_b = kin.tip_pose(shape)[:, :3, 3]
    np.testing.assert_allclose(nozzle, platform + tip_b @ R_WB.T, rtol=0, atol=5e-9)
    t = cols["t_s"]
    np.testing.assert_allclose(np.diff(t), 1.0 / RATE, rtol=1e-6)
    # drive limits, by finite differences, at rest before the first and after the last row
    d = robot.drive
    speed = np.abs(np.diff(lengths, axis=0)) * RATE
    padded = np.concatenate([lengths[:1], lengths, lengths[-1:]])
    accel = np.abs(padded[2:] - 2 * padded[1:-1] + padded[:-2]) * RATE**2
    assert speed.max() <= d.motor_speed_rpm / 60 / d.gear_ratio * 2 * math.pi * \
        d.capstan_radius_m * (1 + 1e-6)
    assert accel.max() <= d.max_accel_mps2 * (1 + 1e-6) + 2e-9 * RATE**2
    assert set(np.unique(cols["printing"])) <= {0.0, 1.0}
    np.testing.assert_array_equal(cols["flow_lpm"][cols["printing"] == 0], 0.0)


def _cruise(cols: dict[str, np.ndarray], v: float = V, a: float = A) -> np.ndarray:
    """Row pairs (i, i+1) both printing and further than a ramp from any start or stop."""
    pr = cols["printing"] == 1
    nozzle = np.column_stack([cols[f"nozzle_{x}_m"] for x in "xyz"])
    speed = np.linalg.norm(np.diff(nozzle, axis=0), axis=1) * RATE
    ramp_rows = math.ceil(v / a * RATE) + 2
    edges = np.flatnonzero(np.diff(pr.astype(int)) != 0)
    near = np.zeros(pr.size, dtype=bool)
    for e in [0, pr.size - 1, *edges]:
        near[max(0, e - ramp_rows): e + ramp_rows + 1] = True
    ok = pr[:-1] & pr[1:] & ~near[:-1] & ~near[1:]
    return np.flatnonzero(ok), speed


def _kasa(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle x^2 + y^2 + D x + E y + F = 0 (Kasa fit)."""
    a = np.column_stack([xy, np.ones(len(xy))])
    b = -(xy**2).sum(axis=1)
    d, e, f = np.linalg.lstsq(a, b, rcond=None)[0]
    c = np.array([-d / 2, -e / 2])
    return c, float(math.sqrt(c @ c - f))


# -- a small cylinder, written and read back ------------------------------------------------
@pytest.fixture(scope="module")
def cylinder(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, dict]:
    out = tmp_path_factory.mktemp("cyl")
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 3, "height_m": H})
    returned = plan_job(job, out, preview=None)
    meta, cols = _read_csv(out / "program.csv")
    data = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    summary = PlanSummary.from_dict(data)
    # the JSON round trip is exact (allow_nan=False refuses NaN and infinity)
    assert summary == returned
    assert json.loads(json.dumps(summary.to_dict(), allow_nan=False)) == data
    return out, meta, cols, summary


def test_cylinder_rows_match_model_and_limits(cylinder) -> None:
    _, meta, cols, _ = cylinder
    assert meta["robot"] == Robot.prototype().name and meta["model"] == "euler"
    assert "units" in meta and meta["rate_hz"] == "50"
    _check_rows(cols, Robot.prototype())


def test_cylinder_speed_is_constant_and_round(cylinder) -> None:
    _, _, cols, _ = cylinder
    idx, speed = _cruise(cols)
    assert idx.size > 1000
    np.testing.assert_allclose(speed[idx], V, rtol=0.02)
    pr = cols["printing"] == 1
    for k in range(3):
        sel = pr & (cols["layer"] == k)
        xy = np.column_stack([cols["nozzle_x_m"][sel], cols["nozzle_y_m"][sel]])
        c, r = _kasa(xy)
        assert np.linalg.norm(c) < 1e-3 and abs(r - 0.2) < 1e-3
        assert np.abs(np.hypot(*(xy - c).T) - r).max() < 1e-3  # round to 1 mm
        # between IK targets the shape is interpolated: within the stated 0.1 mm deviation
        np.testing.assert_allclose(cols["nozzle_z_m"][sel], (k + 1) * H, atol=1e-4)


def test_cylinder_flow_is_speed_times_bead_area(cylinder) -> None:
    _, _, cols, summary = cylinder
    idx, speed = _cruise(cols)
    area = W * H  # rectangle
    np.testing.assert_allclose(cols["flow_lpm"][idx + 1], speed[idx] * area * 60_000, rtol=0.02)
    # volume: the flow integrated over time equals the bead area times the printed length
    pr = cols["printing"] == 1
    nozzle = np.column_stack([cols[f"nozzle_{x}_m"] for x in "xyz"])
    printed = np.linalg.norm(np.diff(nozzle, axis=0), axis=1)[pr[1:] & pr[:-1]].sum()
    assert printed == pytest.approx(3 * 2 * math.pi * 0.2, rel=2e-3)
    q = cols["flow_lpm"] / 60_000
    assert np.sum(0.5 * (q[1:] + q[:-1])) / RATE == pytest.approx(area * printed, rel=5e-3)
    assert summary.volume_m3 == pytest.approx(area * printed, rel=5e-3)


def test_cylinder_summary_mix_closes_to_one_cubic_metre(cylinder) -> None:
    _, _, cols, s = cylinder
    assert s.n_setpoints == cols["t_s"].size
    assert s.duration_s == pytest.approx(cols["t_s"][-1])
    m = s.mix["per_m3"]
    d = MixDesign()  # the paper's mix and its stated densities
    volume = (m["cement_kg"] / d.cement_density_kg_m3 + m["metakaolin_kg"] /
              d.metakaolin_density_kg_m3 + m["sand_kg"] / d.sand_density_kg_m3 +
              m["water_kg"] / d.water_density_kg_m3 + (m["hrwr_l"] + m["vma_l"]) / 1000 +
              d.air_content)
    assert volume == pytest.approx(1.0, abs=1e-12)
    assert m["water_kg"] / (m["cement_kg"] + m["metakaolin_kg"]) == pytest.approx(0.38)
    batch = s.mix["batch"]
    assert batch["cement_kg"] == pytest.approx(m["cement_kg"] * s.volume_m3 * 1.1)
    lim = s.limits["tendon_speed"]
    assert lim["limit_mps"] == pytest.approx(5300 / 60 / 100 * 2 * math.pi * 0.03)
    assert lim["max_used_mps"] <= lim["limit_mps"]
    assert s.slowdowns == []
    assert len(s.layers) == 3 and all(r["within_open_time"] for r in s.layers)
    assert s.workspace["tendon_travel_margin_m"] > 0


def _bad_copy(src: Path, dst: Path, row: int, column: str, value: str) -> int:
    """Copy a program with one cell replaced; returns the cell's 1-based line number."""
    lines = src.read_text(encoding="utf-8").splitlines()
    first = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    cells = lines[first + 1 + row].split(",")
    cells[lines[first].split(",").index(column)] = value
    lines[first + 1 + row] = ",".join(cells)
    dst.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return first + 2 + row


@pytest.mark.parametrize("column, value, message", [
    ("l_2_m", "nan", "column l_2_m is nan; every cell must be a finite number"),
    ("nozzle_z_m", "inf", "column nozzle_z_m is inf; every cell must be a finite number"),
    ("flow_lpm", "-inf", "column flow_lpm is -inf; every cell must be a finite number"),
    ("t_s", "0.001", r"t_s = 0\.001 s does not increase \(the row before has t_s = 1\.98 s\)"),
    ("speed_mps", "fast", "'fast' is not a number"),
])
def test_read_program_rejects_bad_cells_naming_the_line(cylinder, tmp_path: Path, column: str,
                                                        value: str, message: str) -> None:
    out, _, _, _ = cylinder
    row = 100  # t_s = 2.0 s at 50 Hz
    line = _bad_copy(out / "program.csv", tmp_path / "bad.csv", row, column, value)
    for read in (read_program, lambda p: list(iter_program(p, chunk_rows=7))):
        with pytest.raises(ProgramFormatError, match=rf"bad\.csv: line {line}: {message}"):
            read(tmp_path / "bad.csv")


def test_read_program_missing_file_or_folder_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(ProgramFormatError, match=r"nothere\.csv: no such program file"):
        read_program(tmp_path / "nothere.csv")
    with pytest.raises(ProgramFormatError, match=r": is a folder, not a program file"):
        read_program(tmp_path)
    latin = tmp_path / "latin1.csv"
    latin.write_bytes(b"# format: 1\n# robot: caf\xe9\n")
    with pytest.raises(ProgramFormatError, match=r"latin1\.csv: not UTF-8 text \(invalid "
                                                 r"continuation byte\)"):
        read_program(latin)
    assert issubclass(ProgramFormatError, ValueError)


def test_iter_program_chunks_are_the_file_in_order(cylinder) -> None:
    out, _, cols, _ = cylinder
    chunks = list(iter_program(out / "program.csv", chunk_rows=1000))
    m = cols["t_s"].size
    assert [c.n_setpoints for c in chunks] == [1000] * (m // 1000) + [m % 1000]
    whole = read_program(out / "program.csv")
    np.testing.assert_array_equal(np.concatenate([c.t_s for c in chunks]), cols["t_s"])
    np.testing.assert_array_equal(np.concatenate([c.tendon_lengths_m for c in chunks]),
                                  whole.tendon_lengths_m)
    with pytest.raises(ValueError, match="chunk_rows must be an integer >= 1, got 0"):
        next(iter_program(out / "program.csv", chunk_rows=0))


def test_streamed_program_is_the_in_memory_program(cylinder, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """plan_job (chunks of 333 rows, streamed) writes exactly what plan() holds in memory."""
    import hoseprint.plan.timing.schedule as timing_module

    out, _, cols, _ = cylinder
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 3, "height_m": H})
    monkeypatch.setattr(timing_module, "SAMPLE_CHUNK", 333)
    small = tmp_path / "small"
    plan_job(job, small, preview=None)
    assert (small / "program.csv").read_bytes() == (out / "program.csv").read_bytes()
    result = plan(job)
    write_program(result.program, tmp_path / "mem.csv")
    assert (tmp_path / "mem.csv").read_bytes() == (out / "program.csv").read_bytes()
    # phi is unwrapped across chunk boundaries (no 2 pi jumps between rows)
    phi = np.column_stack([cols["phi_1_rad"], cols["phi_2_rad"]])
    assert np.abs(np.diff(phi, axis=0)).max() < 0.5


def test_read_program_round_trip(cylinder) -> None:
    out, _, cols, _ = cylinder
    prog = read_program(out / "program.csv")
    np.testing.assert_allclose(prog.tendon_lengths_m[:, 3], cols["l_4_m"])
    np.testing.assert_allclose(prog.shape[:, 1, 1], cols["phi_2_rad"])
    np.testing.assert_array_equal(prog.printing, cols["printing"] == 1)
    assert prog.rate_hz == RATE and prog.columns[:5] == (
        "t_s", "theta_1_rad", "phi_1_rad", "theta_2_rad", "phi_2_rad")
    broken = out / "broken.csv"
    broken.write_text("# format: 1\nt_s,flow_lpm\n0,1\n", encoding="utf-8")
    with pytest.raises(ProgramFormatError, match=r"broken\.csv: missing column 'printing'"):
        read_program(broken)
    cols_no_phi = "t_s,theta_1_rad,l_1_m,nozzle_x_m,nozzle_y_m,nozzle_z_m,platform_x_m," \
        "platform_y_m,platform_z_m,flow_lpm,printing,layer,speed_mps"
    broken.write_text(f"# format: 1\n{cols_no_phi}\n" + ",".join(["0"] * 13) + "\n",
                      encoding="utf-8")
    with pytest.raises(ProgramFormatError, match="missing column 'phi_1_rad'"):
        read_program(broken)


# -- other paths --------------------------------------------------------------------------
def test_wall_is_straight(tmp_path: Path) -> None:
    job = _job({"kind": "line", "start_m": [-0.25, 0.05], "end_m": [0.25, -0.05]},
               layers={"count": 3, "height_m": H})
    plan_job(job, tmp_path, preview=None)
    _, cols = _read_csv(tmp_path / "program.csv")
    _check_rows(cols, Robot.prototype())
    pr = cols["printing"] == 1
    for k in range(3):
        sel = pr & (cols["layer"] == k)
        xy = np.column_stack([cols["nozzle_x_m"][sel], cols["nozzle_y_m"][sel]])
        centred = xy - xy.mean(axis=0)
        normal = np.linalg.svd(centred)[2][1]
        assert np.abs(centred @ normal).max() < 1e-3  # straight to 1 mm
        span = centred @ np.linalg.svd(centred)[2][0]
        assert span.max() - span.min() == pytest.approx(math.hypot(0.5, 0.1), abs=1e-3)
    idx, speed = _cruise(cols)
    np.testing.assert_allclose(speed[idx], V, rtol=0.02)


def test_paper_shape_sweep(tmp_path: Path) -> None:
    job = _job({"kind": "shape-sweep", "theta_rad": math.pi / 2, "section": 2,
                "step_deg": 0.5},
               layers={"count": 2, "height_m": H},
               mount={"kind": "vertical-axis", "base_m": [0.0, 0.0, 1.6],
                      "z_range_m": [1.0, 2.5]})
    plan_job(job, tmp_path, preview=None)
    _, cols = _read_csv(tmp_path / "program.csv")
    _check_rows(cols, Robot.prototype())
    pr = cols["printing"] == 1
    np.testing.assert_allclose(cols["theta_2_rad"][pr], math.pi / 2, atol=1e-4)
    np.testing.assert_allclose(cols["theta_1_rad"], 0.0, atol=1e-12)
    # Euler curve at theta = pi/2: the tip sits L * int_0^1 sin(theta s^2) ds off the axis
    offset = 0.7 * quad(lambda s: math.sin(math.pi / 2 * s * s), 0.0, 1.0)[0]
    for k in range(2):
        sel = pr & (cols["layer"] == k)
        r = np.hypot(cols["nozzle_x_m"][sel], cols["nozzle_y_m"][sel])
        # rows between the 0.5 degree set-points are interpolated in bending vectors: theta
        # dips by at most pi/2 (1 - cos 0.25 deg) = 1.5e-5 rad there (micrometres at the tip)
        np.testing.assert_allclose(r, offset, rtol=0, atol=1e-5)
        np.testing.assert_allclose(cols["nozzle_z_m"][sel], (k + 1) * H, atol=1e-5)
        phi = cols["phi_2_rad"][sel]
        assert phi.max() - phi.min() == pytest.approx(2 * math.pi, abs=0.02)
    idx, speed = _cruise(cols)
    np.testing.assert_allclose(speed[idx], V, rtol=0.02)


def test_fixed_mount_sweep_notes_the_manual_bed() -> None:
    tip_depth = 0.7 + 0.7 * quad(lambda s: math.cos(math.pi / 2 * s * s), 0.0, 1.0)[0]
    job = _job({"kind": "shape-sweep", "theta_deg": 90.0},
               layers={"count": 2, "height_m": H},
               mount={"kind": "fixed", "base_m": [0.0, 0.0, tip_depth + H]})
    result = plan(job)
    assert any("lower the bed" in n for n in result.summary.notes)
    pr = result.program.printing
    np.testing.assert_allclose(result.program.nozzle_w[pr, 2], H, atol=1e-5)
    platform = np.broadcast_to([0.0, 0.0, tip_depth + H], result.program.platform_w.shape)
    np.testing.assert_allclose(result.program.platform_w, platform)


def test_slicer_gcode_plans_as_it_is(tmp_path: Path) -> None:
    job = _job({"kind": "gcode", "file": str(GCODE / "slicer_sample.gcode"),
                "center_xy_m": [0.0, 0.0]})
    summary = plan_job(job, tmp_path, preview=preview_figures)
    _, cols = _read_csv(tmp_path / "program.csv")
    _check_rows(cols, Robot.prototype())
    assert {Path(f).name for f in summary.files} >= {"program.csv", "summary.json", "path.png",
                                                     "tendons.png", "flow_speed.png"}
    s = summary
    # layers: Z 0.2 mm and 0.4 mm (the intro line is on the first)
    np.testing.assert_allclose(s.layer_z_m, [0.0002, 0.0004])
    # printed: intro line 60 + 40 mm, then per layer 20 + 20 + 20 + 19.4 mm
    assert s.printed_length_m == pytest.approx(0.100 + 2 * 0.0794, abs=2e-4)
    skipped = " ".join(s.notes)
    for code in ("M104", "M140", "M106", "G28", "G80"):
        assert code in skipped
    pr = cols["printing"] == 1
    assert set(np.unique(cols["layer"][pr])) == {0.0, 1.0}


def test_real_slicer_output_plans_as_it_is(tmp_path: Path) -> None:
    """G-code written by a real FDM slicer (Debian's Slic3r 1.3.0, unedited; how it was made
    is in data/gcode/make_tube_stl.py): a tube of radii 25/30 mm, 6 mm tall, two perimeters.

    References: the slicer's own settings in the file's trailer (layer height) and the
    part's geometry (every printed point lies inside the tube wall)."""
    path = GCODE / "slic3r_tube.gcode"
    text = path.read_text(encoding="ascii")
    assert text.startswith("; generated by Slic3r")
    settings = dict(line[2:].split(" = ", 1) for line in text.splitlines()
                    if line.startswith("; ") and " = " in line)
    layer_h = float(settings["layer_height"]) * 1e-3
    assert float(settings["first_layer_height"]) * 1e-3 == layer_h
    summary = plan_job(_job({"kind": "gcode", "file": str(path)}), tmp_path, preview=None)
    _, cols = _read_csv(tmp_path / "program.csv")
    _check_rows(cols, Robot.prototype())
    s = summary
    n_layers = round(6.0e-3 / layer_h)  # 6 mm part
    np.testing.assert_allclose(s.layer_z_m, layer_h * np.arange(1, n_layers + 1), atol=1e-9)
    pr = cols["printing"] == 1
    radius = np.hypot(cols["nozzle_x_m"][pr], cols["nozzle_y_m"][pr])
    assert radius.min() > 25e-3 - 1e-4 and radius.max() < 30e-3 + 1e-4
    # both walls are printed: perimeters hug the inside and the outside of the wall
    assert radius.min() < 25.6e-3 and radius.max() > 29.4e-3
    skipped = " ".join(s.notes)
    for code in ("G28", "M104", "M109", "M106", "M107", "M140", "M84"):
        assert code in skipped


def test_gcode_fixtures_plan_alike_in_inches_and_mm(tmp_path: Path) -> None:
    progs = []
    for name, scale in (("square_abs_mm.gcode", 1.0), ("square_rel_inch.gcode", 1 / 25.4)):
        out = tmp_path / name
        plan_job(_job({"kind": "gcode", "file": str(GCODE / name), "scale": scale}), out,
                 preview=None)
        progs.append(_read_csv(out / "program.csv")[1])
    _check_rows(progs[0], Robot.prototype())
    for col in ("nozzle_x_m", "nozzle_y_m", "nozzle_z_m", "l_4_m", "printing", "flow_lpm"):
        np.testing.assert_allclose(progs[1][col], progs[0][col], atol=1e-9)
    pr = progs[0]["printing"] == 1
    nozzle = np.column_stack([progs[0][f"nozzle_{a}_m"] for a in "xyz"])
    printed = np.linalg.norm(np.diff(nozzle, axis=0), axis=1)[pr[1:] & pr[:-1]].sum()
    assert printed == pytest.approx(0.080, abs=1e-4)  # the 20 mm square


def test_arcs_fixture_plans_on_its_circles(tmp_path: Path) -> None:
    plan_job(_job({"kind": "gcode", "file": str(GCODE / "arcs.gcode")}), tmp_path,
             preview=None)
    _, cols = _read_csv(tmp_path / "program.csv")
    _check_rows(cols, Robot.prototype())
    xy = np.column_stack([cols["nozzle_x_m"], cols["nozzle_y_m"]])[cols["printing"] == 1] * 1e3
    # the fixture's arcs (mm): centres worked out from I/J, or from R and the chord
    h = math.sqrt(20**2 - 10**2)  # R = 20 over a 20 mm chord: centre 17.32 mm off its middle
    circles = [((0, 0), 10), ((0, 20), 10), ((-20, 20), 10), ((-30 + h, 30), 20),
               ((-30 + h, 50), 20), ((-20, 60), 10)]
    off = np.min([np.abs(np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) - r)
                  for (cx, cy), r in circles], axis=0)
    assert off.max() < 0.1 + 0.01  # chord tolerance 0.1 mm, IK interpolation 10 um


def test_malformed_gcode_names_the_line(tmp_path: Path) -> None:
    from hoseprint.plan.toolpath.gcode import GcodeError

    bad = tmp_path / "bad.gcode"
    bad.write_text("G21\nG90\nG1 X10 Y10 E1\nG1 X20 Q5 E2\n", encoding="utf-8")
    with pytest.raises(GcodeError, match=r"bad\.gcode, line 4: word Q is not allowed with G1"):
        plan(_job({"kind": "gcode", "file": str(bad)}))


def test_flow_given_instead_of_speed(tmp_path: Path) -> None:
    area = (0.06 - H) * H + math.pi * H * H / 4  # stadium: rectangle + two half discs
    job = job_from_dict({
        "mount": {"kind": "vertical-axis", "base_m": [0, 0, 2.0], "z_range_m": [1.2, 3.5]},
        "path": {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.15},
        "layers": {"count": 1, "height_m": H},
        "process": {"bead_width_m": 0.06, "bead_height_m": H, "bead_shape": "stadium",
                    "flow_lpm": 3.0, "rate_hz": RATE, "accel_mps2": A},
        "dynamics": {"shaper": "none"},  # the trapezoid's ramps (_cruise)
    })
    v = 3.0 / 60_000 / area
    result = plan(job)
    prog = result.program
    cols = {"printing": prog.printing.astype(float),
            **{f"nozzle_{x}_m": prog.nozzle_w[:, i] for i, x in enumerate("xyz")}}
    idx, speed = _cruise(cols, v=v)
    np.testing.assert_allclose(speed[idx], v, rtol=0.02)
    np.testing.assert_allclose(prog.flow_lpm[idx + 1], 3.0, rtol=0.02)


def test_cable_mount_columns_are_cable_lengths(tmp_path: Path) -> None:
    anchors = [[-2.0, -2.0, 4.0], [2.0, -2.0, 4.0], [0.0, 2.5, 4.0]]
    attach = [[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.0, 0.1, 0.0]]
    job = _job({"kind": "line", "start_m": [-0.1, 0.0], "end_m": [0.1, 0.0]},
               layers={"count": 1, "height_m": H},
               mount={"kind": "cable", "anchors_m": anchors, "attachments_m": attach,
                      "cable_length_range_m": [0.5, 6.0]})
    plan_job(job, tmp_path, preview=None)
    _, cols = _read_csv(tmp_path / "program.csv")
    _check_rows(cols, Robot.prototype())
    plat = np.column_stack([cols[f"platform_{a}_m"] for a in "xyz"])
    for k in range(3):
        expected = np.linalg.norm(np.array(anchors[k]) - (plat + np.array(attach[k])), axis=1)
        np.testing.assert_allclose(cols[f"cable_{k + 1}_m"], expected, rtol=0, atol=1e-8)


def test_path_deviation_is_measured_after_the_last_bisection_and_warned() -> None:
    # The tip's stray from the chord midpoint is quadratic in the target spacing: 8 rounds of
    # bisection divide it by 4^8. A tolerance nothing can meet keeps all 8 rounds, reports
    # the deviation of the final waypoints and warns.
    path = {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2, "step_m": 0.05}
    layers = {"count": 1, "height_m": H}
    loose = plan(job_from_dict({**_job_dict(path, layers), "ik": {"max_deviation_m": 1.0}}))
    tight = plan(job_from_dict({**_job_dict(path, layers), "ik": {"max_deviation_m": 1e-12}}))
    w0, w8 = loose.summary.workspace, tight.summary.workspace
    assert w8["targets"] == 256 * (w0["targets"] - 1) + 1
    assert w8["max_path_deviation_m"] == pytest.approx(w0["max_path_deviation_m"] / 4**8,
                                                       rel=0.01)
    assert not loose.summary.warnings
    assert any("strays up to" in w and "max_deviation_m = 1e-12" in w
               for w in tight.summary.warnings)


# -- errors -------------------------------------------------------------------------------
def test_unreachable_path_raises_workspace_error() -> None:
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 1.6},
               layers={"count": 2, "height_m": H})
    where = r"test\.toml: layer 0: nozzle target position_w \[1\.6, 0, "
    with pytest.raises(WorkspaceError, match=where) as info:
        plan(job)
    assert np.hypot(*info.value.target_position_w[:2]) == pytest.approx(1.6, rel=1e-6)


def test_final_check_error_names_a_channel_that_breaks_the_named_limit() -> None:
    from hoseprint.plan.pipeline.planner import _final_check_error
    from hoseprint.plan.timing.schedule import ChannelLimits, check_limits

    # at 1 Hz: l_1_m moves 1.01 m per row (speed 1.01 > 1 m/s, acceleration within 100);
    # l_2_m goes 0, 0.5, 0 (speed 0.5 within 1 m/s, acceleration |0 - 1 + 0| = 1 > 0.5)
    values = np.array([[0.0, 0.0], [1.01, 0.5], [2.02, 0.0]])
    limits = ChannelLimits(("l_1_m", "l_2_m"), np.array([1.0, 1.0]), np.array([100.0, 0.5]))
    err = _final_check_error(check_limits(values, 1.0, limits), limits, 1.0)
    assert (err.limit, err.channel) == ("tendon speed", "l_1_m")
    assert err.value == pytest.approx(1.01) and err.allowed == 1.0 and err.setpoint == 1
    # without a speed violation the worst acceleration is named
    values[:, 0] = [0.0, 0.5, 1.0]
    err = _final_check_error(check_limits(values, 1.0, limits), limits, 1.0)
    assert (err.limit, err.channel, err.value, err.allowed) == (
        "tendon acceleration", "l_2_m", 1.0, 0.5)


def _slow_robot(tmp_path: Path) -> Path:
    base = Robot.prototype()
    slow = replace(base, drive=replace(base.drive, motor_speed_rpm=200.0))
    path = tmp_path / "slow.toml"
    slow.to_file(path)
    return path


def test_drive_limit_slows_down_and_is_reported(tmp_path: Path) -> None:
    robot_file = _slow_robot(tmp_path)
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 1, "height_m": H}, robot=str(robot_file))
    out = tmp_path / "out"
    summary = plan_job(job, out, preview=None)
    _, cols = _read_csv(out / "program.csv")
    robot = Robot.from_file(robot_file)
    _check_rows(cols, robot)  # no row past the slow drive's limits
    vmax = 200 / 60 / 100 * 2 * math.pi * 0.03
    sd = summary.slowdowns
    assert sd and all(s["limit"] == "tendon speed" and s["drive_limit"] for s in sd)
    assert all(s["allowed"] == pytest.approx(vmax) for s in sd)
    assert max(s["value_at_requested"] for s in sd) > vmax
    assert any("drive limit" in w for w in summary.warnings)
    idx, speed = _cruise(cols)
    assert speed[idx].min() < 0.95 * V


def test_drive_limit_refused_when_asked(tmp_path: Path) -> None:
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 1, "height_m": H}, robot=str(_slow_robot(tmp_path)),
               process={"on_limit": "refuse"})
    out = tmp_path / "out"
    with pytest.raises(LimitError, match=r"needs tendon speed 0\.00792\d* m/s on l_3_m at "
                                         r"set-point 0 .*above the limit 0\.006283 m/s") as info:
        plan_job(job, out, preview=None)
    assert info.value.allowed == pytest.approx(200 / 60 / 100 * 2 * math.pi * 0.03)
    assert info.value.value > info.value.allowed
    assert "set-point" in str(info.value)
    assert not (out / "program.csv").exists()


def test_pump_range_is_checked() -> None:
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 1, "height_m": H}, process={"speed_mps": 0.02})
    # 0.02 m/s x 0.05 m x 0.015 m -> 0.9 L/min
    with pytest.raises(ValueError, match=r"\[process\] flow \(speed_mps x bead area\): flow_lpm "
                                         r"0\.9 is outside the pump's range 2–15 L/min"):
        plan(job)


def test_gcode_feeds_are_checked_against_the_pump() -> None:
    path = {"kind": "gcode", "file": str(GCODE / "square_abs_mm.gcode"), "use_feed": True}
    # F1200 mm/min = 0.02 m/s on the printing moves: 0.02 * 0.05 * 0.015 * 60000 = 0.9 L/min
    with pytest.raises(ValueError, match=r"flow_lpm 0\.9\d* is outside the pump's range"):
        plan(_job(path))


def test_open_time(tmp_path: Path) -> None:
    path = {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2}
    layers = {"count": 2, "height_m": H}
    warn = plan(_job(path, layers=layers, material={"open_time_s": 10.0}))
    assert any("open time" in w for w in warn.summary.warnings)
    assert not warn.summary.layers[0]["within_open_time"]
    with pytest.raises(OpenTimeError, match=r"strict_open_time: 2 layer\(s\) take longer than the "
                                            r"open time 10 s \(longest: layer 1, 25\.8 s\)"):
        plan(_job(path, layers=layers,
                  material={"open_time_s": 10.0, "strict_open_time": True}))


# -- examples and the command line ----------------------------------------------------------
@pytest.mark.parametrize("name", ["triangle.toml", "wall.toml", "gcode_tower.toml"])
def test_examples_plan(name: str, planned_example) -> None:
    summary, out = planned_example(name)  # plan_job(EXAMPLES / name, out, preview=None)
    _, cols = _read_csv(out / "program.csv")
    _check_rows(cols, Robot.prototype())
    assert summary.n_setpoints == cols["t_s"].size and summary.slowdowns == []


def test_cylinder_example_plans() -> None:
    result = plan(EXAMPLES / "cylinder.toml")
    assert result.program.n_setpoints >= 100_000
    assert result.summary.n_layers == 100


def test_cli_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "wall"
    assert main(["plan", str(EXAMPLES / "wall.toml"), "-o", str(out), "--no-preview"]) == 0
    assert (out / "program.csv").is_file() and (out / "summary.json").is_file()
    assert "set-points" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text((EXAMPLES / "wall.toml").read_text() + "\nspeed = 3\n", encoding="utf-8")
    assert main(["plan", str(bad), "-o", str(tmp_path / "bad")]) == 2
    assert "unknown key 'speed'" in capsys.readouterr().err


def test_summary_from_dict_names_a_wrong_key(cylinder) -> None:
    _, _, _, s = cylinder
    data = s.to_dict()
    with pytest.raises(ValueError, match=r"summary: unknown key 'extra'"):
        PlanSummary.from_dict({**data, "extra": 1})
    del data["volume_m3"]
    with pytest.raises(ValueError, match=r"summary: missing key 'volume_m3'"):
        PlanSummary.from_dict(data)


def test_plan_job_does_not_hold_the_program(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """5e4 set-points (8.5 MB as float64 columns) from 250 waypoints, streamed in chunks of
    2000 rows: the traced peak (3.2 MB when written) stays below half the program's size."""
    import tracemalloc

    import hoseprint.plan.timing.schedule as timing_module

    monkeypatch.setattr(timing_module, "SAMPLE_CHUNK", 2000)
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 1, "height_m": H}, process={"rate_hz": 2000.0})
    plan_job(job, tmp_path / "warm", preview=None)  # compiled kernels, caches
    tracemalloc.start()
    try:
        summary = plan_job(job, tmp_path / "out", preview=None)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    program_bytes = summary.n_setpoints * 21 * 8
    assert summary.n_setpoints > 50_000 and summary.waypoints < 300
    assert peak < program_bytes / 2  # holding the rows whole would take at least all of it


def test_a_circle_narrower_than_two_beads_plans_with_a_note() -> None:
    # radius 0.04 m, bead 0.05 m: the hole inside the wall is 2 * 0.04 - 0.05 = 0.03 m across
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.04},
               layers={"count": 1, "height_m": H})
    result = plan(job)
    (note,) = [n for n in result.summary.notes if "narrower than one bead" in n]
    assert "0.03 m across" in note
    r = np.hypot(*result.program.nozzle_w[result.program.printing, :2].T)
    np.testing.assert_allclose(r, 0.04, atol=1e-4)  # planned as asked, not changed


# -- windows (docs/planning.md, "Windows") ---------------------------------------------------
_WINDOW_JOBS = {
    "circle, seam": ({"kind": "circle", "center_m": [0.05, 0.0], "radius_m": 0.2},
                     {"count": 4, "height_m": H, "seam_rotation_deg": 50.0}, {}),
    "wall": ({"kind": "line", "start_m": [-0.25, 0.0], "end_m": [0.25, 0.1]},
             {"count": 4, "height_m": H}, {}),
    "polygon, corners": ({"kind": "polygon", "vertices_m": [[-0.2, -0.15], [0.2, -0.15],
                                                            [0.0, 0.2]]},
                         {"count": 3, "height_m": H}, {"rate_hz": 37.0}),
    "G-code": ({"kind": "gcode", "file": str(EXAMPLES / "tower.gcode")}, None, {}),
    "shape sweep": ({"kind": "shape-sweep", "theta_rad": math.pi / 2, "section": 2,
                     "step_deg": 1.0, "platform_xy_m": [0.1, 0.0]},
                    {"count": 3, "height_m": H, "seam_rotation_deg": 20.0}, None),
}


@pytest.mark.parametrize("shaper", ["none", "ei"])
@pytest.mark.parametrize("name", sorted(_WINDOW_JOBS))
def test_a_job_planned_in_small_windows_is_the_job_planned_whole(
        name: str, shaper: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """One window per layer (or per stretch between stops, G-code) against one window for
    the whole job: the same rows, printing and layer columns; every number within 1e-9 (the
    acceleration passes restart at the window edges: rounding, ~1e-13 here); shaped too
    (the stretches' shapers and the shaped starts carried across the edges)."""
    import hoseprint.plan.pipeline.waypoints as waypoints

    path, layers, process = _WINDOW_JOBS[name]
    mount = None
    if process is None:  # a shape sweep: the hose hangs from a gantry
        process, mount = {}, {"kind": "gantry", "x_range_m": [-1.0, 1.0],
                              "y_range_m": [-1.0, 1.0], "z_range_m": [1.0, 2.5]}
    job = _job(path, layers=layers, process=process, mount=mount, shaper=shaper)
    monkeypatch.setattr(waypoints, "WINDOW_WAYPOINTS", 10**9)
    whole = plan(job)
    monkeypatch.setattr(waypoints, "WINDOW_WAYPOINTS", 1)
    split = plan(job)
    assert len(whole.timings) == 1 and len(split.timings) > 2
    a, b = whole.program, split.program
    assert a.n_setpoints == b.n_setpoints == split.summary.n_setpoints
    np.testing.assert_array_equal(a.printing, b.printing)
    np.testing.assert_array_equal(a.layer, b.layer)
    for col in ("t_s", "shape", "tendon_lengths_m", "nozzle_w", "platform_w", "flow_lpm",
                "speed_mps"):
        np.testing.assert_allclose(getattr(b, col), getattr(a, col), rtol=0, atol=1e-9,
                                   err_msg=col)
    np.testing.assert_array_equal(a.t_s, np.arange(a.n_setpoints) / a.rate_hz)
    assert split.summary.waypoints == whole.summary.waypoints
    assert split.toolpath.n_points == whole.toolpath.n_points
    for key in ("printed_length_m", "volume_m3", "duration_s"):
        assert getattr(split.summary, key) == pytest.approx(getattr(whole.summary, key),
                                                            rel=1e-12)
    # the windows hold consecutive set-points
    ends = [(t.first_setpoint, t.end_setpoint) for t in split.timings]
    assert ends[0][0] == 0 and ends[-1][1] == a.n_setpoints
    assert all(e[1] == f[0] for e, f in itertools.pairwise(ends))


def test_a_slowed_stretch_across_windows_is_reported_once(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    """On the slow drive every layer is slowed; with a window per layer the slow-downs are
    those of the whole job (a stretch reaching across a window edge is joined)."""
    import hoseprint.plan.pipeline.waypoints as waypoints

    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 3, "height_m": H}, robot=str(_slow_robot(tmp_path)))
    monkeypatch.setattr(waypoints, "WINDOW_WAYPOINTS", 10**9)
    whole = plan(job).summary.slowdowns
    monkeypatch.setattr(waypoints, "WINDOW_WAYPOINTS", 1)
    split = plan(job).summary.slowdowns
    assert len(whole) >= 3 and len(split) == len(whole)
    for a, b in zip(whole, split, strict=True):
        assert (a["first_setpoint"], a["last_setpoint"], a["layer"], a["channel"]) == (
            b["first_setpoint"], b["last_setpoint"], b["layer"], b["channel"])
        assert b["planned_mps"] == pytest.approx(a["planned_mps"], rel=1e-9)


def test_plan_job_memory_does_not_grow_with_the_layers(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Windows of 2 layers, chunks of 2000 rows: the traced peak of a 24-layer cylinder is
    within 20 % of a 6-layer one's (the whole-path planner's grew about 4x)."""
    import tracemalloc

    import hoseprint.plan.pipeline.waypoints as waypoints
    import hoseprint.plan.timing.schedule as timing_module

    monkeypatch.setattr(timing_module, "SAMPLE_CHUNK", 2000)
    monkeypatch.setattr(waypoints, "WINDOW_WAYPOINTS", 500)
    peaks = []
    for count in (6, 24):
        job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
                   layers={"count": count, "height_m": H})
        plan_job(job, tmp_path / "warm", preview=None)  # compiled kernels, caches
        tracemalloc.start()
        try:
            summary = plan_job(job, tmp_path / f"out{count}", preview=None)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
        assert summary.n_layers == count
    assert peaks[1] < 1.2 * peaks[0]


def test_preview_rows_are_bounded_and_evenly_spread() -> None:
    """ProgramStats keeps every 2^j-th row (the fewest that fit) and the last one."""
    from hoseprint.plan.pipeline.programfile import Program
    from hoseprint.plan.pipeline.summary import ProgramStats

    robot = Robot.prototype()
    n = 12_345
    stats = ProgramStats(1, RATE, 0.0, robot.straight_tendon_lengths_m, (-1.0, 1.0), {},
                         preview_rows=1000)
    t = np.arange(n) / RATE
    for a in range(0, n, 777):
        b = min(a + 777, n)
        m = b - a
        k = robot.n_sections
        stats.add(Program(
            t_s=t[a:b], shape=np.zeros((m, k, 2)),
            tendon_lengths_m=np.broadcast_to(robot.straight_tendon_lengths_m, (m, robot.n_tendons)),
            nozzle_w=np.zeros((m, 3)), platform_w=np.zeros((m, 3)), flow_lpm=np.zeros(m),
            printing=np.zeros(m, dtype=bool), layer=np.zeros(m, dtype=np.int64),
            speed_mps=np.zeros(m), axes=np.zeros((m, 0)), axis_names=(), meta={}))
    rows = stats.preview()
    k = np.rint(rows.t_s * RATE).astype(int)
    assert rows.n_setpoints <= 1000
    assert k[0] == 0 and k[-1] == n - 1
    assert np.all(np.diff(k[:-1]) == 16)  # 12345 / 16 = 772 rows fit, / 8 = 1544 do not


def test_a_later_window_out_of_reach_leaves_nothing(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """With a window per layer, layer 2 (the platform up to z = 1.424 m) is out of the
    mount's z range [1.2, 1.42] m, found after layers 0 and 1 were written: the error names
    layer 2, and no program (nor the folder plan_job made) is left."""
    import hoseprint.plan.pipeline.waypoints as waypoints

    monkeypatch.setattr(waypoints, "WINDOW_WAYPOINTS", 1)
    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 4, "height_m": H},
               mount={"kind": "vertical-axis", "base_m": [0.0, 0.0, 1.4],
                      "z_range_m": [1.2, 1.42]})
    out = tmp_path / "out"
    with pytest.raises(WorkspaceError, match=r"test\.toml: layer 2: "):
        plan_job(job, out, preview=None)
    assert not out.exists()


def test_an_out_dir_that_is_a_file_is_a_named_output_error(tmp_path: Path) -> None:
    """``plan_job`` into a path that is a file: the system's words, as an OutputError (a
    HoseprintError, so the CLI prints one line), and the file is left as it was."""
    from hoseprint.errors import HoseprintError, OutputError

    job = _job({"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
               layers={"count": 1, "height_m": H})
    taken = tmp_path / "taken"
    taken.write_text("not a folder")
    with pytest.raises(OutputError, match=r"File exists: .*taken") as exc:
        plan_job(job, taken, preview=None)
    assert isinstance(exc.value, HoseprintError)
    assert taken.read_text() == "not a folder"
