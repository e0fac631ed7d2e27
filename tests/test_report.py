"""hoseprint.report: report.html / report.json / PNGs of a planned and an executed job, the
as-printed path error (closed forms), and the MCAP run log read back with mcap's reader."""

from __future__ import annotations

import base64
import csv
import hashlib
import html
import io
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg
from mcap.reader import make_reader

from hoseprint.cli import main
from hoseprint.demo import report_step
from hoseprint.figures.preview import preview_figures
from hoseprint.plan import plan_job
from hoseprint.plan.pipeline.job import job_from_dict
from hoseprint.plan.pipeline.programfile import iter_program, read_program, write_program
from hoseprint.report import SECTIONS, ReportError, write_job_report, write_run_mcap
from hoseprint.report.collect import envelope
from hoseprint.report.path_error import LayerPolylines, distance_to_segments, path_error
from hoseprint.runner.journal import (
    AppliedRows,
    Journal,
    RunIdentity,
    read_journal,
    rows_from_arrays,
)

R = 0.2  # the circle's radius, m
JOB = {
    "name": "report test cylinder", "robot": "prototype", "model": "euler",
    "mount": {"kind": "vertical-axis", "base_m": [0.0, 0.0, 2.0], "z_range_m": [1.2, 3.5]},
    "path": {"kind": "circle", "center_m": [0.0, 0.0], "radius_m": R},
    "layers": {"count": 3, "height_m": 0.015},
    "process": {"bead_width_m": 0.05, "bead_height_m": 0.015, "speed_mps": 0.08,
                "rate_hz": 50},
    "material": {"preset": "paper", "open_time_s": 1200},
}
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3-layer cylinder planned as `hoseprint plan` does (program, summary, previews)."""
    out = tmp_path_factory.mktemp("planned") / "job"
    plan_job(job_from_dict(JOB, source="test"), out, preview=preview_figures)
    return out


@pytest.fixture(scope="module")
def planned_report(planned: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("planned_report") / "job"
    shutil.copytree(planned, d)
    write_job_report(d)
    return d


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _slice(rows: AppliedRows, s: slice) -> AppliedRows:
    return AppliedRows(**{k: getattr(rows, k)[s] for k in AppliedRows.__dataclass_fields__})


def _journal(path: Path, program: Path, printed_w: np.ndarray, *, split: int = 500,
             events: bool = True) -> None:
    """A journal of the whole program (the real writer) with ``printed_w``, a pause at row
    ``split`` and a fault + clear + resume later."""
    p = read_program(program)
    ident = RunIdentity(_sha(program), "ab" * 32, "0.1.0", p.tendon_lengths_m.shape[1],
                        str(program))
    rng = np.random.default_rng(3)
    rows = rows_from_arrays(
        np.arange(p.n_setpoints), p.tendon_lengths_m.shape[1], t_s=p.t_s,
        host_time_s=1.7e9 + p.t_s + np.where(np.arange(p.n_setpoints) >= split, 5.0, 0.0),
        layer=p.layer, printing=p.printing, flow_lpm=p.flow_lpm,
        pressure_bar=3.0 + 0.2 * p.flow_lpm + rng.normal(0, 0.01, p.n_setpoints),
        commanded_m=p.tendon_lengths_m,
        measured_m=p.tendon_lengths_m + rng.normal(0, 1e-4, p.tendon_lengths_m.shape),
        nozzle_w=p.nozzle_w, printed_w=printed_w, platform_z_m=p.platform_w[:, 2])
    with Journal.create(path, ident) as j:
        j.event("start", host_time_s=1.7e9 - 1.0)
        j.record(_slice(rows, slice(0, split)))
        if events:
            t = float(rows.host_time_s[split - 1])
            j.event("pause", "operator pause", host_time_s=t + 1.0)
            j.event("resume", host_time_s=t + 3.0)
        j.record(_slice(rows, slice(split, split + 300)))
        if events:
            t = float(rows.host_time_s[split + 299])
            j.event("fault", "pressure high: 16.2 bar", host_time_s=t + 0.5)
            j.event("clear", host_time_s=t + 2.5)
            j.event("resume", host_time_s=t + 2.6)
        j.record(_slice(rows, slice(split + 300, None)))
        j.event("done", host_time_s=float(rows.host_time_s[-1]) + 0.1)
        j.set_state("done")


def _radial(p: np.ndarray, printing: np.ndarray, d: float) -> np.ndarray:
    """Every printing point moved ``d`` outward from the circle's axis; travel unknown."""
    u = p[:, :2] / np.linalg.norm(p[:, :2], axis=1, keepdims=True)
    out = p.copy()
    out[:, :2] += d * u
    out[~printing] = np.nan
    return out


@pytest.fixture(scope="module")
def executed(planned: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The planned job with its nozzle snapped onto the exact circle (the planner's nozzle is
    within its path tolerance of it, ~1e-6 m: closed forms would hold only to that), executed
    with every printed point 2 mm radially outward."""
    d = tmp_path_factory.mktemp("executed") / "job"
    shutil.copytree(planned, d)
    p = read_program(d / "program.csv")
    phi = np.arctan2(p.nozzle_w[:, 1], p.nozzle_w[:, 0])
    z = np.array([0.015 * (L + 1) for L in p.layer])
    exact = np.column_stack([R * np.cos(phi), R * np.sin(phi), np.where(p.printing, z,
                                                                        p.nozzle_w[:, 2])])
    snapped = type(p)(**{**p.__dict__, "nozzle_w": exact})
    write_program(snapped, d / "program.csv")
    back = read_program(d / "program.csv")  # the rounded values the report reads
    _journal(d / "journal.sqlite", d / "program.csv", _radial(back.nozzle_w, back.printing,
                                                              0.002))
    write_job_report(d, mcap=True)
    return d


def _pngs_of(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([^"]+)"', page)]


def _check_png(data: bytes) -> None:
    assert data.startswith(PNG)
    img = mpimg.imread(io.BytesIO(data), format="png")
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    grey = img[..., :3].mean(axis=2)
    assert grey.std() > 0.05  # not blank
    rgb = (img[..., :3] * 255).astype(np.uint32)
    assert np.unique(rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2]).size > 20  # drawn


def test_planned_report_has_every_section_and_real_pngs(planned_report: Path) -> None:
    page = (planned_report / "report.html").read_text(encoding="utf-8")
    for sid, title in SECTIONS.items():
        assert f'<section id="{sid}"><h2>{html.escape(title)}</h2>' in page
    # self-contained: no external resource, no script
    assert not re.search(r"<script|<link|https?://|src=\"(?!data:)", page)
    inline = _pngs_of(page)
    numbers = json.loads((planned_report / "report.json").read_text())
    assert sorted(numbers["figures"]) == sorted(
        ["report_layers.png", "report_backbones.png", "report_tendons.png", "report_limits.png",
         "report_pump.png", "report_models.png", "report_twin.png"])
    files = [(planned_report / f).read_bytes() for f in numbers["figures"]]
    assert sorted(inline) == sorted(files)  # the page holds exactly the PNGs written
    for data in inline:
        _check_png(data)
    assert "none: the job has not run" in page
    assert numbers["executed"] is False
    assert numbers["path_error_rms_m"] is None and numbers["path_error_max_m"] is None


def test_planned_report_json_agrees_with_program_and_summary(planned_report: Path) -> None:
    n = json.loads((planned_report / "report.json").read_text())
    s = json.loads((planned_report / "summary.json").read_text())
    with (planned_report / "program.csv").open(newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    head, body = rows[0], np.array(rows[1:], dtype=float)
    col = {c: i for i, c in enumerate(head)}
    lengths = body[:, [col[f"l_{i}_m"] for i in range(1, 7)]]
    assert n["program"]["n_setpoints"] == body.shape[0] == s["n_setpoints"]
    assert n["program"]["sha256"] == _sha(planned_report / "program.csv")
    assert n["program"]["duration_s"] == s["duration_s"]
    np.testing.assert_array_equal(n["limits"]["tendon_length_min_m"], lengths.min(axis=0))
    np.testing.assert_array_equal(n["limits"]["tendon_length_max_m"], lengths.max(axis=0))
    rate = s["rate_hz"]
    speed = np.abs(np.diff(lengths, axis=0)) * rate
    pad = np.vstack([lengths[:1], lengths, lengths[-1:]])
    accel = np.abs(pad[2:] - 2 * pad[1:-1] + pad[:-2]) * rate**2
    assert n["limits"]["tendon_speed_max_mps"] == pytest.approx(speed.max(), rel=1e-12)
    assert n["limits"]["tendon_accel_max_mps2"] == pytest.approx(accel.max(), rel=1e-12)
    assert n["limits"]["tendon_speed_max_mps"] == pytest.approx(
        s["limits"]["tendon_speed"]["max_used_mps"], rel=1e-6)
    assert n["limits"]["tendon_speed_limit_mps"] == s["limits"]["tendon_speed"]["limit_mps"]
    assert n["limits"]["tendon_accel_limit_mps2"] == s["limits"]["tendon_accel"]["limit_mps2"]
    assert n["pump"]["flow_max_lpm"] == body[:, col["flow_lpm"]].max()
    assert n["material"]["batch"] == s["mix"]["batch"]
    assert n["layers"] == s["layers"]
    # the twin and the model comparison: at set-points of the program, finite
    tw = n["twin"]
    assert tw["setpoints"][0] == 0 and tw["setpoints"][-1] == body.shape[0] - 1
    for k, p in zip(tw["setpoints"], tw["planned_nozzle_w_m"], strict=True):
        np.testing.assert_array_equal(p, body[k, [col["nozzle_x_m"], col["nozzle_y_m"],
                                                  col["nozzle_z_m"]]])
    assert all(d is not None and math.isfinite(d) for d in tw["deviation_m"])
    assert {b["setpoint"] for b in n["backbone_snapshots"]} <= set(tw["setpoints"])
    mc = n["model_comparison"]
    theta = body[:, col["theta_1_rad"]] + body[:, col["theta_2_rad"]]
    assert theta[mc["setpoint"]] == theta.max()
    assert set(mc["models"]) == {"constant", "euler"}


def test_executed_report_path_error_is_the_radial_offset(executed: Path) -> None:
    n = json.loads((executed / "report.json").read_text())
    assert n["executed"] is True
    assert n["path_error_max_m"] == pytest.approx(0.002, abs=1e-12)
    assert n["path_error_rms_m"] == pytest.approx(0.002, abs=1e-12)
    jd = read_journal(executed / "journal.sqlite")
    run = n["run"]
    assert run["path_error_points"] == int(jd.rows.printing.sum())
    assert run["applied_setpoints"] == jd.rows.row.size
    assert run["state"] == "done" and run["complete_fraction"] == 1.0
    assert run["pressure_max_bar"] == jd.rows.pressure_bar.max()
    assert run["tendon_tracking_max_m"] == np.abs(jd.rows.commanded_m - jd.rows.measured_m).max()
    assert [e["kind"] for e in run["events"]] == [e.kind for e in jd.events]
    assert run["event_counts"]["fault"] == 1 and run["event_counts"]["pause"] == 1
    # paused 2 s (pause -> resume), faulted 2 s (fault -> clear)
    assert run["paused_s"] == pytest.approx(4.0, abs=1e-6)
    fault = next(e for e in run["events"] if e["kind"] == "fault")
    assert fault["setpoint"] == 799 and fault["t_s"] == jd.rows.t_s[799]
    assert [r["layer"] for r in run["path_error_per_layer"]] == [0, 1, 2]
    page = (executed / "report.html").read_text(encoding="utf-8")
    for sid in SECTIONS:
        assert f'<section id="{sid}">' in page
    assert "pressure high: 16.2 bar" in page
    assert "report_path_error.png" in n["figures"]
    for data in _pngs_of(page):
        _check_png(data)


def _polylines(program: Path, chunk: int = 65_536) -> LayerPolylines:
    pl = LayerPolylines()
    for c in iter_program(program, chunk_rows=chunk):
        pl.add(c.nozzle_w, c.layer, c.printing)
    pl.finish()
    return pl


def test_path_error_along_the_path_or_late_is_zero(planned: Path) -> None:
    """Point-to-segment, not index-matched: a point moved along the planned polyline, or the
    point planned 5 set-points earlier (lagging, ~8 mm behind by index), has no error."""
    p = read_program(planned / "program.csv")
    pl = _polylines(planned / "program.csv")
    nxt = np.roll(p.nozzle_w, -1, axis=0)
    same = p.printing & np.roll(p.printing, -1) & (np.roll(p.layer, -1) == p.layer)
    same[-1] = False
    along = np.where(same[:, None], 0.3 * p.nozzle_w + 0.7 * nxt, p.nozzle_w)
    e = path_error(pl, np.arange(p.n_setpoints), p.layer, p.printing, along)
    assert e.distance_m.size == p.printing.sum()
    assert e.max_m < 1e-12
    k = np.arange(5, p.n_setpoints)
    ok = p.printing[k] & p.printing[k - 5] & (p.layer[k] == p.layer[k - 5])
    late = p.nozzle_w[k - 5][ok]
    e = path_error(pl, k[ok], p.layer[k][ok], np.ones(ok.sum(), bool), late)
    assert e.max_m < 1e-12
    assert np.linalg.norm(late - p.nozzle_w[k][ok], axis=1).max() > 5e-3  # by index: mm


def test_path_error_mixed_offsets_closed_form(executed: Path) -> None:
    """Half of the points 2 mm out, half on the path: RMS sqrt(2) mm, max 2 mm."""
    p = read_program(executed / "program.csv")
    pl = _polylines(executed / "program.csv", chunk=97)  # chunk edges inside layers
    pr = np.flatnonzero(p.printing)
    moved = _radial(p.nozzle_w, p.printing, 0.002)
    moved[pr[::2]] = p.nozzle_w[pr[::2]]
    e = path_error(pl, np.arange(p.n_setpoints), p.layer, p.printing, moved)
    frac = (pr.size // 2) / pr.size  # the moved share
    assert e.rms_m == pytest.approx(0.002 * math.sqrt(frac), abs=1e-12)
    assert e.max_m == pytest.approx(0.002, abs=1e-12)


def test_layer_polylines_do_not_depend_on_chunks(planned: Path) -> None:
    whole, chunked = _polylines(planned / "program.csv"), _polylines(planned / "program.csv", 7)
    assert whole.layers == chunked.layers == [0, 1, 2]
    for L in whole.layers:
        a1, b1 = whole.segments(L)
        a2, b2 = chunked.segments(L)
        key1 = np.lexsort(np.hstack([a1, b1]).T)
        key2 = np.lexsort(np.hstack([a2, b2]).T)
        np.testing.assert_array_equal(np.hstack([a1, b1])[key1], np.hstack([a2, b2])[key2])


def test_a_lone_printing_row_is_a_point() -> None:
    pl = LayerPolylines()
    pl.add(np.array([[0.0, 0, 0], [1, 0, 0]]), np.array([0, 0]), np.array([True, False]))
    pl.add(np.array([[2.0, 0, 0], [3, 0, 0]]), np.array([0, 1]), np.array([True, True]))
    pl.finish()
    a, b = pl.segments(0)
    np.testing.assert_array_equal(np.sort(a[:, 0]), [0.0, 2.0])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(pl.segments(1)[0], [[3.0, 0, 0]])
    with pytest.raises(ValueError, match="layer 5, which has no planned printing path"):
        path_error(pl, [0], [5], [True], [[0.0, 0, 0]])


def test_distance_to_segments_matches_brute_force() -> None:
    rng = np.random.default_rng(7)
    t = np.linspace(0, 6 * np.pi, 3000)
    pts = np.column_stack([np.cos(t), np.sin(t), 0.01 * t]) * 0.3
    a, b = pts[:-1], pts[1:]
    a = np.vstack([a, [[-1.0, -1, 0]], [[0.0, 0, 0.5]]])  # a long segment and a point
    b = np.vstack([b, [[1.0, 1, 0]], [[0.0, 0, 0.5]]])
    q = rng.uniform(-0.5, 0.5, (400, 3))
    d = b - a
    w = np.einsum("psi,si->ps", q[:, None] - a[None], d)
    L2 = np.einsum("si,si->s", d, d)
    tt = np.clip(np.divide(w, L2, out=np.zeros_like(w), where=L2 > 0), 0, 1)
    brute = np.linalg.norm(q[:, None] - (a[None] + tt[..., None] * d[None]), axis=2).min(axis=1)
    np.testing.assert_allclose(distance_to_segments(q, a, b), brute, rtol=0, atol=1e-15)


def test_envelope_keeps_the_extremes() -> None:
    t = np.arange(10_000) / 50.0
    v = np.sin(t)[:, None] * np.array([1.0, 2.0])
    v[1234, 1] = 9.0
    s = envelope(t, v, bins=100)
    assert s.t_s.size == 100 and s.t_s[0] == 0.0
    assert s.hi[:, 1].max() == 9.0 and s.lo[:, 0].min() == v[:, 0].min()
    small = envelope(t[:50], v[:50], bins=100)
    np.testing.assert_array_equal(small.lo, v[:50])


_JSON_TYPES = {"number": (int, float), "integer": (int,), "string": (str,), "boolean": (bool,),
               "array": (list,), "object": (dict,)}


def _conforms(value: object, schema: dict, where: str) -> None:
    """The message has exactly the schema's properties, each of the schema's JSON type (the
    subset of JSON Schema the run log's schemas use)."""
    kind = schema["type"]
    assert isinstance(value, _JSON_TYPES[kind]), f"{where}: {value!r} is not {kind}"
    if kind != "boolean":
        assert not isinstance(value, bool), f"{where}: a boolean where {kind} is"
    if kind == "object":
        assert set(value) == set(schema["properties"]), where
        for k, sub in schema["properties"].items():
            _conforms(value[k], sub, f"{where}.{k}")
    if kind == "array":
        for i, item in enumerate(value):
            _conforms(item, schema["items"], f"{where}[{i}]")
    if "minimum" in schema:
        assert value >= schema["minimum"], where
    if "maximum" in schema:
        assert value <= schema["maximum"], where
    if "oneOf" in schema:
        assert value in [c["const"] for c in schema["oneOf"]], where


def test_mcap_round_trip_against_the_journal(executed: Path) -> None:
    jd = read_journal(executed / "journal.sqlite")
    r = jd.rows
    with (executed / "run.mcap").open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        counts = {summary.channels[c].topic: k
                  for c, k in summary.statistics.channel_message_counts.items()}
        schemas = {summary.channels[c].topic: summary.schemas[summary.channels[c].schema_id]
                   for c in summary.channels}
        msgs: dict[str, list[tuple[int, dict]]] = {}
        for sch, ch, m in reader.iter_messages(log_time_order=False):
            msg = json.loads(m.data)
            _conforms(msg, json.loads(sch.data), ch.topic)
            assert m.publish_time == m.log_time
            msgs.setdefault(ch.topic, []).append((m.log_time, msg))
        meta = {md.name: md.metadata for md in reader.iter_metadata()}
    known = np.all(np.isfinite(r.printed_w), axis=1)
    hose = msgs["/hose"]  # the hose itself, sampled at 10 Hz of program time
    n_hose = np.unique(np.floor(r.t_s * 10 + 1e-9)).size + (
        0 if np.floor(r.t_s[-1] * 10 + 1e-9) != np.floor(r.t_s[-2] * 10 + 1e-9) else 1)
    twins = sum(len(m["entities"]) - 1 for _, m in hose)  # the model's hose and the twin's
    assert counts == {"/nozzle/planned": r.row.size, "/nozzle/printed": int(known.sum()),
                      "/tendons": r.row.size, "/pump": r.row.size,
                      "/events": len(jd.events), "/log": len(jd.events),
                      "/hose": n_hose, "/tf": 2 * n_hose + twins}
    assert schemas["/hose"].name == "foxglove.SceneUpdate"
    assert schemas["/tf"].name == "foxglove.FrameTransform"
    assert schemas["/nozzle/planned"].name == "foxglove.PoseInFrame"
    assert schemas["/log"].name == "foxglove.Log"
    assert all(s.encoding == "jsonschema" for s in schemas.values())
    ns = np.round(r.host_time_s * 1e9).astype(np.int64)
    tend = msgs["/tendons"]
    assert [t for t, _ in tend] == ns.tolist()
    assert [m["setpoint"] for _, m in tend] == r.row.tolist()
    np.testing.assert_array_equal([m["commanded_m"] for _, m in tend], r.commanded_m)
    np.testing.assert_array_equal([m["measured_m"] for _, m in tend], r.measured_m)
    pump = [m for _, m in msgs["/pump"]]
    np.testing.assert_array_equal([m["pressure_bar"] for m in pump], r.pressure_bar)
    np.testing.assert_array_equal([m["flow_lpm"] for m in pump], r.flow_lpm)
    pos = [m["pose"]["position"] for _, m in msgs["/nozzle/printed"]]
    np.testing.assert_array_equal([[p["x"], p["y"], p["z"]] for p in pos], r.printed_w[known])
    first = msgs["/nozzle/planned"][0][1]
    assert first["frame_id"] == "world"
    assert first["timestamp"] == {"sec": int(ns[0] // 10**9), "nsec": int(ns[0] % 10**9)}
    ev = [m for _, m in msgs["/events"]]
    assert [(m["kind"], m["setpoint"], m["detail"]) for m in ev] == [
        (e.kind, e.row, e.detail) for e in jd.events]
    levels = {m["message"].split(" ")[0]: m["level"] for _, m in msgs["/log"]}
    assert levels["fault"] == 4 and levels["pause"] == 3 and levels["start"] == 2
    assert meta["hoseprint.job"]["program_sha256"] == _sha(executed / "program.csv")
    assert meta["hoseprint.job"]["program.job"] == JOB["name"]


def test_mcap_refuses_another_program(executed: Path, planned: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"sha256 .* is not the journal's program_sha256"):
        write_run_mcap(executed / "journal.sqlite", tmp_path / "x.mcap",
                       program=planned / "program.csv")
    assert not (tmp_path / "x.mcap").exists()


def test_cli_report(executed: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "job"
    shutil.copytree(executed, d)
    for f in ("report.html", "report.json", "run.mcap"):
        (d / f).unlink()
    journal = d / "journal.sqlite"
    moved = tmp_path / "elsewhere.sqlite"
    journal.rename(moved)
    assert main(["report", str(d), "--journal", str(moved), "--mcap"]) == 0
    out = capsys.readouterr().out
    assert "path error: RMS 2.000 mm, max 2.000 mm" in out
    assert (d / "report.html").is_file() and (d / "run.mcap").is_file()
    assert main(["report", str(d), "--mcap"]) == 2  # no DIR/journal.sqlite
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"hoseprint report: error: --mcap needs a journal: no journal.sqlite in {d} "
                   f"(give --journal)"]
    moved.rename(d / "journal.sqlite")  # hoseprint run's default name
    assert main(["report", str(d), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["run"]["journal"] == str(d / "journal.sqlite")
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert "nope: not a folder" in capsys.readouterr().err
    with pytest.raises(ReportError, match=r"summary.json: no such file"):
        write_job_report(tmp_path)


def test_demo_report_step_prints_the_report_and_the_viewer_command(executed: Path,
                                                                    tmp_path: Path) -> None:
    d = tmp_path / "job"
    shutil.copytree(executed, d)
    lines = "\n".join(report_step(d))
    assert f"report: {d / 'report.html'}" in lines
    assert (f"open the viewer on it: hoseprint view --program {d / 'program.csv'} "
            f"--journal {d / 'journal.sqlite'}") in lines
    (d / "journal.sqlite").unlink()
    lines = "\n".join(report_step(d))
    assert lines.endswith(f"open the viewer on it: hoseprint view --program {d / 'program.csv'}")
    assert json.loads((d / "report.json").read_text())["executed"] is False


def test_a_partial_journal_reports_what_was_applied(executed: Path, tmp_path: Path) -> None:
    """A job still running (or aborted): the rows so far, their path error, the fraction."""
    from hoseprint.report.collect import collect

    p = read_program(executed / "program.csv")
    full = read_journal(executed / "journal.sqlite")
    j = tmp_path / "running.sqlite"
    with Journal.create(j, full.identity) as jr:
        jr.record(_slice(full.rows, slice(0, 700)))
        jr.event("start", host_time_s=1.7e9)
    moved = full.rows.printed_w[:700].copy()
    moved[::3] = p.nozzle_w[:700][::3]  # a third on the path: RMS sqrt(2/3) * 2 mm
    j2 = tmp_path / "running2.sqlite"
    rows = _slice(full.rows, slice(0, 700))
    rows = AppliedRows(**{**rows.__dict__, "printed_w": moved})
    with Journal.create(j2, full.identity) as jr:
        jr.record(rows)
    data = collect(executed, j2)
    run = data.numbers["run"]
    assert run["state"] == "running" and run["applied_setpoints"] == 700
    assert run["complete_fraction"] == 700 / p.n_setpoints
    use = np.flatnonzero(p.printing[:700])
    on_path = np.zeros(700, bool)
    on_path[::3] = True
    expect = 0.002 * math.sqrt(np.count_nonzero(~on_path[use]) / use.size)
    assert data.numbers["path_error_rms_m"] == pytest.approx(expect, abs=1e-12)
    assert collect(executed, j).numbers["run"]["events"][0]["kind"] == "start"


def test_streamed_bins_equal_the_whole_envelope() -> None:
    """The program's series are binned chunk by chunk while it is read: the same envelope
    as of the whole array (times, minima, maxima)."""
    from hoseprint.report.collect import _Binned

    rng = np.random.default_rng(1)
    t = np.arange(12_345) / 50.0
    v = rng.normal(size=(t.size, 3))
    whole = envelope(t, v, bins=500)
    b = _Binned(t.size, 3, bins=500)
    for i in range(0, t.size, 1000):
        b.add(i, t[i:i + 1000], v[i:i + 1000])
    s = b.series()
    np.testing.assert_array_equal(s.t_s, whole.t_s)
    np.testing.assert_array_equal(s.lo, whole.lo)
    np.testing.assert_array_equal(s.hi, whole.hi)


def test_progress_is_reported(planned: Path, tmp_path: Path) -> None:
    d = tmp_path / "job"
    shutil.copytree(planned, d)
    seen: list[tuple[str, float]] = []
    write_job_report(d, progress=lambda step, f: seen.append((step, f)))
    steps = [s for s, _ in seen]
    assert steps.index("read program") < steps.index("twin") < steps.index("figures")
    reads = [f for s, f in seen if s == "read program"]
    assert reads == sorted(reads) and reads[-1] == 1.0
    assert seen[-1] == ("figures", 1.0)


def _brute_path_error(program: Path, journal: Path) -> tuple[float, float, int]:
    """The path error from scratch: the program read with the csv module, the journal with
    sqlite3, every printed point against every segment of its layer."""
    import sqlite3

    with program.open(newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    col = {c: i for i, c in enumerate(rows[0])}
    body = np.array(rows[1:], dtype=float)
    pos = body[:, [col["nozzle_x_m"], col["nozzle_y_m"], col["nozzle_z_m"]]]
    pr, lay = body[:, col["printing"]] == 1, body[:, col["layer"]].astype(int)
    con = sqlite3.connect(f"file:{journal}?mode=ro", uri=True)
    got = con.execute("SELECT layer, printed_x_m, printed_y_m, printed_z_m FROM applied "
                      "WHERE printing = 1 AND printed_x_m IS NOT NULL ORDER BY idx").fetchall()
    con.close()
    dist = []
    for L, *q in got:
        k = np.flatnonzero(pr[:-1] & pr[1:] & (lay[:-1] == L) & (lay[1:] == L))
        a, b = pos[k], pos[k + 1]
        d = b - a
        t = np.clip(np.einsum("si,si->s", np.asarray(q) - a, d) / np.einsum("si,si->s", d, d),
                    0, 1)
        dist.append(np.linalg.norm(np.asarray(q) - (a + t[:, None] * d), axis=1).min())
    dist = np.asarray(dist)
    return float(np.sqrt(np.mean(dist**2))), float(dist.max()), dist.size


@pytest.mark.slow
def test_report_of_a_real_run_on_the_sim_board(planned: Path, tmp_path: Path) -> None:
    """`hoseprint run`'s library on the sim board with the twin as plant (the as-printed
    nozzle journaled), then the report: report.json and run.mcap agree with the journal."""
    from hoseprint.drive.sim.board import SimBoard, SimLink
    from hoseprint.robot import Robot
    from hoseprint.runner import RunOptions, run_program

    d = tmp_path / "job"
    shutil.copytree(planned, d)
    robot = Robot.prototype()
    link = SimLink(SimBoard(robot, plant="twin"), "max")
    try:
        s = run_program(d / "program.csv", robot, link, d / "journal.sqlite",
                    options=RunOptions(manual_platform=False, printed=True, prime=False))
    finally:
        link.close()
    assert s.state == "done"
    rep = write_job_report(d, mcap=True)  # finds DIR/journal.sqlite, hoseprint run's default
    n = rep.numbers
    jd = read_journal(d / "journal.sqlite")
    assert n["run"]["state"] == "done" and n["run"]["complete_fraction"] == 1.0
    assert n["run"]["applied_setpoints"] == jd.rows.row.size == n["program"]["n_setpoints"]
    rms, mx, count = _brute_path_error(d / "program.csv", d / "journal.sqlite")
    assert n["run"]["path_error_points"] == count > 0
    assert n["path_error_rms_m"] == pytest.approx(rms, rel=1e-12)
    assert n["path_error_max_m"] == pytest.approx(mx, rel=1e-12)
    assert n["path_error_max_m"] > 1e-3  # the twin sags where the kinematic model does not
    assert [e["kind"] for e in n["run"]["events"]] == [e.kind for e in jd.events]
    assert n["run"]["pressure_max_bar"] == jd.rows.pressure_bar.max()
    with rep.mcap.open("rb") as fh:
        stats = make_reader(fh).get_summary()
    counts = {stats.channels[c].topic: k
              for c, k in stats.statistics.channel_message_counts.items()}
    assert counts["/tendons"] == counts["/nozzle/printed"] == jd.rows.row.size
    assert counts["/events"] == len(jd.events)
