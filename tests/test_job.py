"""Tests for hoseprint.plan.pipeline.job: job files are validated before planning, errors name keys.

References: the values written in each job (hand arithmetic for the derived speed and the
angle conversions) and the exact messages promised by the loader (file, table, key, value).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest

from hoseprint.plan.pipeline.job import JobError, job_from_dict, load_job

EXAMPLES = Path(__file__).parents[1] / "examples"

BASE = {
    "robot": "prototype",
    "model": "euler",
    "mount": {"kind": "vertical-axis", "base_m": [0.0, 0.0, 2.0], "z_range_m": [1.2, 3.0]},
    "path": {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": 0.2},
    "layers": {"count": 3, "height_m": 0.015},
    "process": {"bead_width_m": 0.05, "bead_height_m": 0.015, "speed_mps": 0.05},
}


def _with(replace: tuple[str, ...] = (), **tables: dict) -> dict:
    """BASE with tables merged (or, for names in ``replace``, replaced)."""
    data = copy.deepcopy(BASE)
    for name, change in tables.items():
        if change is None:
            data.pop(name)
        elif name not in replace and isinstance(data.get(name), dict):
            data[name] = {**data[name], **change}
        else:
            data[name] = change
    return data


def test_defaults_and_derived_values() -> None:
    job = job_from_dict(_with(), source="job.toml")
    assert job.model == "euler" and job.robot.n_tendons == 6 and job.mount.kind == "vertical-axis"
    assert job.process.flow_lpm == pytest.approx(0.05 * 0.05 * 0.015 * 60_000)  # 2.25 L/min
    assert job.process.rate_hz == 50.0 and job.process.on_limit == "slow"
    assert job.layers.z_m.tolist() == pytest.approx([0.015, 0.03, 0.045])
    assert job.path.axis_w == (0.0, 0.0, -1.0)
    assert job.material.preset == "paper" and job.material.waste_fraction == 0.1


def test_flow_gives_the_speed() -> None:
    proc = {"bead_width_m": 0.05, "bead_height_m": 0.015, "flow_lpm": 4.5}
    job = job_from_dict(_with(process=proc, replace=("process",)))
    assert job.process.speed_mps == pytest.approx(4.5 / 60_000 / (0.05 * 0.015))  # 0.1 m/s
    assert not job.process.speed_given


def test_angles_in_degrees_or_radians() -> None:
    job = job_from_dict(_with(layers={"seam_rotation_deg": 15.0},
                              path={"start_angle_rad": 0.5}))
    assert job.layers.seam_rotation_rad == pytest.approx(math.radians(15.0))
    assert job.path.params["start_angle_rad"] == 0.5
    with pytest.raises(JobError, match="seam_rotation_rad or seam_rotation_deg, not both"):
        job_from_dict(_with(layers={"seam_rotation_deg": 15.0, "seam_rotation_rad": 0.2}))


@pytest.mark.parametrize(
    ("tables", "message"),
    [
        ({"speed": 3}, "job.toml: unknown key 'speed'"),
        ({"path": {"radius": 0.2}}, r"\[path\]: unknown key 'radius'"),
        ({"layers": {"heigth_m": 0.01}}, r"\[layers\]: unknown key 'heigth_m'"),
        ({"process": {"speed": 0.05}}, r"\[process\]: unknown key 'speed'"),
        ({"material": {"cement": 1}}, r"\[material\]: unknown key 'cement'"),
        ({"pump": {"max_flow": 10}}, r"\[pump\]: unknown key 'max_flow'"),
        ({"ik": {"tol": 1}}, r"\[ik\]: unknown key 'tol'"),
        ({"mount": {"kind": "vertical-axis", "base_m": [0, 0, 2], "z_range_m": [1, 3],
                    "speed": 1}}, r"\[mount\]: unknown key 'speed'"),
    ],
)
def test_unknown_keys_are_errors_naming_the_key(tables: dict, message: str) -> None:
    data = _with()
    for k, v in tables.items():
        if isinstance(v, dict) and k in data:
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    with pytest.raises(JobError, match=message):
        job_from_dict(data, source="job.toml")


@pytest.mark.parametrize(
    ("tables", "message"),
    [
        ({"path": None}, r"missing table \[path\]"),
        ({"layers": None}, r"missing table \[layers\]"),
        ({"path": {"kind": "spiral"}}, "kind must be one of shape-sweep, circle"),
        ({"path": {"kind": "circle", "center_m": [0, 0]}}, "missing key 'radius_m'"),
        ({"path": {"radius_m": -0.2}}, "radius_m must be > 0, got -0.2"),
        ({"path": {"center_m": [0, 0, 0]}}, "center_m must be a list of 2 finite numbers"),
        ({"layers": {"count": 0}}, "count must be an integer >= 1, got 0"),
        ({"layers": {"count": 2.5}}, "count must be an integer >= 1, got 2.5"),
        ({"process": {"flow_lpm": 3.0}}, "exactly one of speed_mps and flow_lpm"),
        ({"process": {"speed_mps": "fast"}}, "speed_mps must be a number, got 'fast'"),
        ({"process": {"on_limit": "ignore"}}, "on_limit must be one of 'slow', 'refuse'"),
        ({"process": {"bead_shape": "oval"}}, "bead_shape must be one of"),
        ({"process": {"bead_width_m": 0.01, "bead_shape": "stadium"}}, "bead"),
        ({"model": "spline"}, "model must be one of"),
        ({"robot": 3}, "robot must be \"prototype\" or a robot file path"),
        ({"material": {"preset": "granite"}}, "preset must be one of 'paper'"),
        ({"material": {"water_binder_ratio": -1}}, "water_binder_ratio must be > 0"),
        ({"mount": {"kind": "crane"}}, "unknown mount kind 'crane'"),
        ({"path": {"kind": "line", "start_m": [0, 0], "end_m": [0, 0]}}, "end_m must differ"),
        ({"path": {"kind": "shape-sweep", "theta_rad": 1.0, "section": 3}}, "section must be"),
        ({"path": {"kind": "polyline", "points_m": [[0, 0], [1, 0]], "file": "x.csv"}},
         "exactly one of file and points_m"),
        ({"path": {"axis_w": "down"}},
         r"\[path\]: axis_w must be a list of 3 finite numbers or \"free\", got 'down'"),
        ({"path": {"axis_w": [0, 0, 0]}}, r"axis_w must be a non-zero vector"),
    ],
)
def test_bad_values_are_errors_naming_the_key(tables: dict, message: str) -> None:
    data = copy.deepcopy(BASE)
    for k, v in tables.items():
        if v is None:
            data.pop(k)
        elif isinstance(v, dict) and k in data and "kind" not in v:
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    with pytest.raises(JobError, match=message):
        job_from_dict(data, source="job.toml")


def test_gcode_jobs_take_their_layers_from_the_gcode(tmp_path: Path) -> None:
    g = tmp_path / "part.gcode"
    g.write_text("G1 Z1 E1\n", encoding="utf-8")
    data = _with(path={"kind": "gcode", "file": "part.gcode"}, replace=("path",))
    with pytest.raises(JobError, match=r"\[layers\] is not allowed"):
        job_from_dict(data, base_dir=tmp_path)
    data.pop("layers")
    job = job_from_dict(data, base_dir=tmp_path)
    assert job.layers is None and job.path.params["file"] == str(tmp_path / "part.gcode")
    with pytest.raises(JobError, match=r"'missing\.gcode' does not exist"):
        job_from_dict({**data, "path": {"kind": "gcode", "file": "missing.gcode"}},
                      base_dir=tmp_path)


def test_files(tmp_path: Path) -> None:
    with pytest.raises(JobError, match=r"job file '.*nope\.toml' does not exist"):
        load_job(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[path\nkind = 1\n", encoding="utf-8")
    with pytest.raises(JobError, match=r"bad\.toml: not valid TOML: .*\(at line 1, column 6\)"):
        load_job(bad)


@pytest.mark.parametrize("name", ["triangle.toml", "cylinder.toml", "wall.toml",
                                  "gcode_tower.toml"])
def test_examples_load(name: str) -> None:
    job = load_job(EXAMPLES / name)
    assert job.source.endswith(name) and job.process.speed_mps > 0


# -- physically meaningless jobs and the size limit ------------------------------------------
def test_circle_smaller_than_its_bead_is_refused() -> None:
    # below half the bead width the bead overlaps itself across the centre
    with pytest.raises(JobError, match=r"\[path\] radius_m must be >= half the bead width "
                                       r"\(0\.025 m for bead_width_m = 0\.05 m\), got 0\.02"):
        job_from_dict(_with(path={"radius_m": 0.02}))
    job_from_dict(_with(path={"radius_m": 0.025}))  # equal: allowed (warned when planned)


def test_layer_taller_than_the_bead_is_wide_is_refused() -> None:
    with pytest.raises(JobError, match=r"layers: height_m must be <= the bead width 0\.05 m "
                                       r"\(bead_width_m\), got 0\.06"):
        job_from_dict(_with(layers={"height_m": 0.06},
                            process={"bead_height_m": 0.03}))


@pytest.mark.parametrize("value, message", [
    (0, r"\[plan\]: max_setpoints must be > 0, got 0\.0"),
    (0.5, r"\[plan\]: max_setpoints must be >= 1, got 0\.5"),
    ("many", r"\[plan\]: max_setpoints must be a number, got 'many'"),
])
def test_max_setpoints_is_validated(value: object, message: str) -> None:
    with pytest.raises(JobError, match=message):
        job_from_dict(_with(plan={"max_setpoints": value}))


def _refused_quickly(data: dict, match: str) -> None:
    """Planning ``data`` raises JobSizeError naming ``match``, allocating under 20 MB."""
    import tracemalloc

    from hoseprint.plan import plan
    from hoseprint.plan.pipeline.sizing import JobSizeError

    job = job_from_dict(data)
    tracemalloc.start()
    try:
        with pytest.raises(JobSizeError, match=match):
            plan(job)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6


def test_a_hundred_million_layers_are_refused_before_anything_is_built() -> None:
    # (1e8 x 2 pi 0.2 m + (1e8 - 1) x 2 x 0.02 m lift) / 0.05 m/s x 50 Hz = 1.30e11
    _refused_quickly(_with(layers={"count": 100_000_000}),
                     r"about 1\.3e\+11 set-points \(100000000 layer\(s\) x 1\.257 m at 0\.05 "
                     r"m/s, x 50 Hz\), above \[plan\] max_setpoints = 5e\+07")


def test_a_gigahertz_rate_is_refused_before_anything_is_built() -> None:
    # (3 x 2 pi 0.2 m + 2 x 2 x 0.02 m) / 0.05 m/s = 77.0 s, x 1e9 Hz
    _refused_quickly(_with(process={"rate_hz": 1e9}),
                     r"about 7\.7e\+10 set-points \(3 layer\(s\) x 1\.257 m at 0\.05 m/s, "
                     r"x 1e\+09 Hz\), above \[plan\] max_setpoints = 5e\+07")


def test_the_limit_is_the_jobs_own() -> None:
    # 3 layers: 3 x 1.2566 / 0.05 x 50 + 2 x 2 x 0.02 / 0.05 x 50 = 3850 set-points at least
    _refused_quickly(_with(plan={"max_setpoints": 1000}),
                     r"about 3\.85e\+03 set-points .* max_setpoints = 1e\+03")


def test_a_gcode_move_out_of_reach_is_refused_naming_the_line(tmp_path: Path) -> None:
    import tracemalloc

    from hoseprint.plan import plan

    gcode = tmp_path / "far.gcode"
    gcode.write_text("G21\nG90\nG1 X0 Y0 Z0.2 F1200\nG1 X1000000000 Y0 Z0.2 E5 F1200\n")
    data = _with(path={"kind": "gcode", "file": str(gcode)}, layers=None, replace=("path",))
    job = job_from_dict(data)
    tracemalloc.start()
    try:
        # the prototype hangs 1.4 m from the base at x = 0: x within +-1.4 m at most
        with pytest.raises(JobError, match=r"G-code line 4: the move ends at \[1000000\.0, 0\.0, "
                                           r"0\.0002\] m in W, .*\(x in \[-1\.4, 1\.4\] m\)"):
            plan(job)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6


# -- the demo's prints are example files ----------------------------------------------------
def test_the_demos_prints_are_the_example_files_with_the_demos_changes() -> None:
    import tomllib

    from hoseprint.demo import DEMO_JOBS, EXAMPLES, demo_job
    from hoseprint.studies.paper import PAPER_SWEEP_PHI_RAD, PAPER_SWEEP_SECTION

    assert EXAMPLES == Path(__file__).resolve().parents[1] / "examples"
    for name, (file, changes) in DEMO_JOBS.items():
        example = tomllib.loads((EXAMPLES / file).read_text(encoding="utf-8"))
        table = demo_job(name)
        assert set(table) == set(example) | set(changes)
        for key, value in example.items():  # every other key and table as the file has it
            if key not in changes:
                assert table[key] == value, (name, key)
            elif isinstance(value, dict):
                assert table[key] == {**value, **changes[key]}, (name, key)
    sweep = demo_job("print_paper_sweep")["path"]
    # the paper's printing experiment (Section IV-B): theta = pi/2 on the distal section,
    # phi over one turn; the example file rounds theta to 1.5708
    assert sweep["theta_rad"] == math.pi / 2 and sweep["section"] == PAPER_SWEEP_SECTION == 2
    assert (sweep["phi_start_rad"], sweep["phi_end_rad"]) == PAPER_SWEEP_PHI_RAD
    assert PAPER_SWEEP_PHI_RAD == (0.0, 2 * math.pi)
    example = tomllib.loads((EXAMPLES / "triangle.toml").read_text(encoding="utf-8"))
    assert example["path"]["theta_rad"] == pytest.approx(math.pi / 2, abs=1e-4)
    assert demo_job("print_cylinder")["layers"]["count"] == 20
    assert demo_job("print_cylinder_twin")["layers"]["count"] == 4


def test_the_demo_away_from_its_examples_says_where_it_looked(tmp_path: Path) -> None:
    from hoseprint.demo import demo_job

    missing = tmp_path / "cylinder.toml"
    with pytest.raises(JobError,
                       match=rf"{missing} does not exist .*hoseprint/examples.*examples/"):
        demo_job("print_cylinder", examples=tmp_path)
