"""The hose itself in the MCAP run log: ``/hose`` (``foxglove.SceneUpdate``) and ``/tf``
(``foxglove.FrameTransform``), read back with mcap's reader after a real run on the sim
board with the twin as plant, and checked at the rows each message names:

- the twin's backbone ends where the runner's as-printed record (the journal, computed
  during the run) says the nozzle was, through the ``world`` → ``base`` transform;
- the model's backbone is the program's model at the journal's measured lengths, starts at
  the base and is as long as the hose (the constant-curvature arcs, to their chords); the
  same model at the commanded lengths, carried by ``world`` → ``base``, is the planned
  nozzle (the program writer's);
- ``world`` → ``base`` is the program's platform position (read with the csv module) and
  ``R_WB``.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from hoseprint.drive.sim.board import SimBoard, SimLink
from hoseprint.frames import R_WB
from hoseprint.models import model
from hoseprint.report import write_run_mcap
from hoseprint.robot import Robot
from hoseprint.runner import RunOptions, read_journal, run_program

sys.path.insert(0, str(Path(__file__).parent))
from runner_programs import circle_program


def _platform_csv(program: Path) -> np.ndarray:
    with program.open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    return np.array([[float(r[f"platform_{a}_m"]) for a in "xyz"] for r in rows])


def _pose(t: dict) -> np.ndarray:
    q = t["rotation"]
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).as_matrix()
    m[:3, 3] = [t["translation"][a] for a in "xyz"]
    return m


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Robot]:
    d = tmp_path_factory.mktemp("hose")
    robot = Robot.prototype()
    circle_program(d / "program.csv", robot, seconds=5.0, layers=2, theta_rad=0.15)
    link = SimLink(SimBoard(robot, plant="twin"), "max")
    try:
        s = run_program(d / "program.csv", robot, link, d / "journal.sqlite",
                        options=RunOptions(manual_platform=False, printed=True, prime=False))
    finally:
        link.close()
    assert s.state == "done"
    write_run_mcap(d / "journal.sqlite", d / "run.mcap", program=d / "program.csv",
                   robot=robot)
    return d, d / "run.mcap", robot


def _messages(path: Path) -> dict[str, list[tuple[int, dict]]]:
    out: dict[str, list[tuple[int, dict]]] = {}
    with path.open("rb") as fh:
        for sch, ch, m in make_reader(fh).iter_messages(log_time_order=False):
            assert sch.encoding == "jsonschema" and ch.message_encoding == "json"
            out.setdefault(ch.topic, []).append((m.log_time, json.loads(m.data)))
    return out


def test_the_hose_in_the_run_log_is_the_twin_and_the_model_at_those_rows(run) -> None:
    d, mcap, robot = run
    jd = read_journal(d / "journal.sqlite")
    r = jd.rows
    msgs = _messages(mcap)
    at = {int(t): k for k, t in enumerate(np.round(r.host_time_s * 1e9).astype(np.int64))}
    platform = _platform_csv(d / "program.csv")
    hose = msgs["/hose"]
    assert len(hose) == 51  # 5 s at 10 Hz: the first row of each 0.1 s, and the last
    tf: dict[tuple[int, str], np.ndarray] = {
        (t, m["child_frame_id"]): _pose(m) for t, m in msgs["/tf"]}
    cc = model("constant", robot)
    for t, msg in hose:
        k = at[t]
        row = int(r.row[k])
        ents = {e["id"]: e for e in msg["entities"]}
        assert set(ents) == {"hose/model", "hose/twin"}
        for e in ents.values():
            assert e["frame_id"] == "base"
            assert {m["key"]: m["value"] for m in e["metadata"]}["setpoint"] == str(row)
        wb = tf[(t, "base")]
        np.testing.assert_allclose(wb[:3, 3], platform[row], atol=1e-12)
        np.testing.assert_allclose(wb[:3, :3], R_WB, atol=1e-12)
        # the twin's hose ends at the journal's as-printed nozzle
        twin = np.array([[p[a] for a in "xyz"] for p in ents["hose/twin"]["lines"][0]["points"]])
        tip_w = wb[:3, :3] @ twin[-1] + wb[:3, 3]
        np.testing.assert_allclose(tip_w, r.printed_w[k], atol=1e-6)
        np.testing.assert_allclose(tf[(t, "nozzle_twin")][:3, 3], twin[-1], atol=1e-12)
        # the model's hose: the program's model at the measured lengths
        pts = np.array([[p[a] for a in "xyz"] for p in ents["hose/model"]["lines"][0]["points"]])
        shape = cc.shape_from_tendon_lengths(r.measured_m[k], tol_m=np.inf).shape
        np.testing.assert_allclose(pts, cc.backbone(shape, 20), atol=1e-12)
        np.testing.assert_allclose(pts[0], 0.0, atol=1e-15)
        chords = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
        assert robot.total_length_m * (1 - 1e-3) < chords <= robot.total_length_m + 1e-12
        np.testing.assert_allclose(tf[(t, "nozzle")][:3, 3], pts[-1], atol=1e-12)
        # world -> base carries the model's tip at the commanded lengths onto the planned
        # nozzle (the program writer's, platform + R_WB tip)
        cmd = cc.tip_pose(cc.shape_from_tendon_lengths(r.commanded_m[k], tol_m=np.inf).shape)
        np.testing.assert_allclose(wb[:3, :3] @ cmd[:3, 3] + wb[:3, 3], r.nozzle_w[k],
                                   atol=1e-8)
    # the hose bends: its tip leaves the straight line below the base
    assert max(np.hypot(*tf[(t, "nozzle")][:2, 3]) for t, _ in hose) > 0.05
