"""A run as an MCAP file (``run.mcap``), JSON messages with JSON schemas, for Foxglove.

Channels (``docs/report.md``, "MCAP run log"): ``/nozzle/planned`` and ``/nozzle/printed``
(``foxglove.PoseInFrame``, frame ``world``), ``/tendons`` (``hoseprint.TendonLengths``),
``/pump`` (``hoseprint.Pump``), ``/events`` (``hoseprint.Event``) and ``/log``
(``foxglove.Log``); with the program and the robot, the hose itself: ``/hose``
(``foxglove.SceneUpdate``: its backbone, :mod:`hoseprint.report.hose_scene`) and ``/tf``
(``foxglove.FrameTransform``: ``world`` → ``base`` → ``nozzle``). Message times are the
journal's host times.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import Writer

from hoseprint import __version__
from hoseprint.frames import R_WB
from hoseprint.report.collect import ReportError
from hoseprint.report.foxglove import (
    FRAME_TRANSFORM,
    PRIMITIVES,
    SCENE_UPDATE,
    TIME,
    quaternion_xyzw,
)
from hoseprint.report.hose_scene import HOSE_HZ, HoseSample, hose_samples
from hoseprint.robot import Robot
from hoseprint.runner.check import program_sha256
from hoseprint.runner.journal import read_journal

__all__ = ["CHANNELS", "HOSE_CHANNELS", "MCAP_PROFILE", "write_run_mcap"]

#: The MCAP profile written (none: JSON messages need no ROS profile).
MCAP_PROFILE = ""

_TIME = TIME
_VEC3 = {"type": "object", "title": "foxglove.Vector3",
         "properties": {a: {"type": "number"} for a in "xyz"}}
_QUAT = {"type": "object", "title": "foxglove.Quaternion",
         "properties": {a: {"type": "number"} for a in "xyzw"}}
_POSE_IN_FRAME = {
    "title": "foxglove.PoseInFrame", "type": "object",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                   "pose": {"type": "object", "title": "foxglove.Pose",
                            "properties": {"position": _VEC3, "orientation": _QUAT}}}}
_LOG = {
    "title": "foxglove.Log", "type": "object", "description": "A log message",
    "properties": {"timestamp": _TIME,
                   "level": {"type": "integer", "title": "foxglove.LogLevel",
                             "oneOf": [{"title": t, "const": i} for i, t in enumerate(
                                 ("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))]},
                   "message": {"type": "string"}, "name": {"type": "string"},
                   "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}}}


def _own(title: str, description: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "description": description,
            "properties": {"timestamp": _TIME, **props}}


_NUM_ARRAY = {"type": "array", "items": {"type": "number"}}
_TENDONS = _own("hoseprint.TendonLengths", "Commanded and measured tendon lengths (m) of an "
                "applied set-point", {"setpoint": {"type": "integer"}, "t_s": {"type": "number"},
                                      "commanded_m": _NUM_ARRAY, "measured_m": _NUM_ARRAY})
_PUMP = _own("hoseprint.Pump", "Commanded pump flow (L/min) and measured line pressure (bar)",
             {"setpoint": {"type": "integer"}, "t_s": {"type": "number"},
              "flow_lpm": {"type": "number"}, "pressure_bar": {"type": "number"},
              "printing": {"type": "boolean"}, "layer": {"type": "integer"}})
_EVENT = _own("hoseprint.Event", "A journaled event of the job (start, pause, fault, ...)",
              {"kind": {"type": "string"}, "setpoint": {"type": "integer"},
               "detail": {"type": "string"}})

#: Topic -> JSON schema of its messages.
CHANNELS: dict[str, dict[str, Any]] = {
    "/nozzle/planned": _POSE_IN_FRAME, "/nozzle/printed": _POSE_IN_FRAME,
    "/tendons": _TENDONS, "/pump": _PUMP, "/events": _EVENT, "/log": _LOG,
}

#: The hose's topics (with the program and the robot): topic -> JSON schema.
HOSE_CHANNELS: dict[str, dict[str, Any]] = {"/tf": FRAME_TRANSFORM, "/hose": SCENE_UPDATE}

_LEVEL = {"fault": 4, "abort": 4, "disconnect": 3, "pause": 3, "platform_wait": 3}
_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
_Q_WB = quaternion_xyzw(R_WB)
#: the drawn hose: line width (m) and colours (as the viewer's tube and twin)
HOSE_THICKNESS_M = 0.04
_COLORS = {"model": {"r": 0.12, "g": 0.47, "b": 0.71, "a": 1.0},
           "twin": {"r": 0.85, "g": 0.1, "b": 0.75, "a": 1.0}}


def _ns(t: float) -> int:
    return max(0, round(t * 1e9))


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(ns: int, p: np.ndarray) -> dict[str, Any]:
    x, y, z = (float(v) for v in p)
    return {"timestamp": _stamp(ns), "frame_id": "world",
            "pose": {"position": {"x": x, "y": y, "z": z},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}


def _vec(p: Any) -> dict[str, float]:
    x, y, z = (float(v) for v in p)
    return {"x": x, "y": y, "z": z}


def _transform(ns: int, parent: str, child: str, pose: Any) -> dict[str, Any]:
    """A ``foxglove.FrameTransform`` from a ``(4, 4)`` pose of ``child`` in ``parent``."""
    return {"timestamp": _stamp(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": _vec(pose[:3, 3]), "rotation": quaternion_xyzw(pose[:3, :3])}


def _hose_messages(h: HoseSample, ns: int, model_name: str) -> list[tuple[str, dict[str, Any]]]:
    """``/tf`` (world → base, base → nozzle / nozzle_twin) and ``/hose`` at one sample."""
    out: list[tuple[str, dict[str, Any]]] = [("/tf", {
        "timestamp": _stamp(ns), "parent_frame_id": "world", "child_frame_id": "base",
        "translation": _vec(h.base_w), "rotation": _Q_WB})]
    entities = []
    for name, points, tip, child in (("model", h.model_b, h.model_tip_b, "nozzle"),
                                     ("twin", h.twin_b, h.twin_tip_b, "nozzle_twin")):
        if points is None or tip is None:
            continue
        out.append(("/tf", _transform(ns, "base", child, tip)))
        entities.append({
            "timestamp": _stamp(ns), "frame_id": "base", "id": f"hose/{name}",
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
            "metadata": [{"key": "setpoint", "value": str(h.row)},
                         {"key": "model", "value": model_name if name == "model" else "twin"}],
            **{kind: [] for kind in PRIMITIVES},
            "lines": [{"type": 0, "pose": _IDENTITY, "thickness": HOSE_THICKNESS_M,
                       "scale_invariant": False, "points": [_vec(q) for q in points],
                       "color": _COLORS[name], "colors": [], "indices": []}]})
    out.append(("/hose", {"deletions": [], "entities": entities}))
    return out


def _program_meta(prog: Path, data: Any, journal: Any) -> dict[str, str]:
    """The program's header lines as ``program.KEY``; a program that is not the journal's is
    refused."""
    sha = program_sha256(prog)
    if sha != data.identity.program_sha256:
        raise ReportError(f"program {prog}: sha256 {sha[:12]}… is not the journal's "
                          f"program_sha256 {data.identity.program_sha256[:12]}… ({journal})")
    meta = {}
    with prog.open(encoding="utf-8") as fh:
        for line in fh:
            if not line.startswith("#"):
                break
            if ":" in line:
                k, v = line[1:].split(":", 1)
                meta[f"program.{k.strip()}"] = v.strip()
    return meta


def write_run_mcap(journal: str | Path, out: str | Path, *, program: str | Path | None = None,
                   robot: Robot | None = None, hose_hz: float = HOSE_HZ) -> Path:
    """Write a run (its journal) as an MCAP file; returns ``out``.

    Parameters
    ----------
    journal
        The job's journal (``hoseprint.runner.journal``; also while the job runs).
    out
        The MCAP file to write (replaced; written to ``OUT.partial`` and renamed).
    program
        The job's ``program.csv``: its header goes into the ``hoseprint.job`` metadata record
        with its SHA-256, and a program other than the journal's is refused.
    robot
        The job's robot: with ``program``, the hose itself is written (``/hose``, ``/tf``)
        at ``hose_hz`` samples per second of program time.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    JournalError, ReportError
        A journal that cannot be read, a program whose SHA-256 differs from the journal's.
    """
    data = read_journal(journal)
    out = Path(out)
    meta = {k: str(v) for k, v in vars(data.identity).items()}
    meta.update({"state": data.state, "journal": str(journal), "hoseprint": __version__})
    r = data.rows
    known = np.all(np.isfinite(r.printed_w), axis=1)
    hose: dict[int, HoseSample] = {}
    if program is not None:
        meta.update(_program_meta(Path(program), data, journal))
        if robot is not None:
            name = meta.get("program.model", "")
            hose = {h.k: h for h in hose_samples(robot, Path(program), name, r.row, r.t_s,
                                                   r.measured_m, twin=bool(known.any()),
                                                   hz=hose_hz)}
    channels = {**CHANNELS, **(HOSE_CHANNELS if hose else {})}
    partial = out.with_name(out.name + ".partial")
    out.parent.mkdir(parents=True, exist_ok=True)
    with partial.open("wb") as fh:
        w = Writer(fh)
        w.start(profile=MCAP_PROFILE, library=f"hoseprint {__version__}")
        schema_ids: dict[str, int] = {}
        chans: dict[str, int] = {}
        for topic, schema in channels.items():
            name = schema["title"]
            if name not in schema_ids:
                schema_ids[name] = w.register_schema(name=name, encoding="jsonschema",
                                                     data=json.dumps(schema).encode())
            chans[topic] = w.register_channel(topic=topic, message_encoding="json",
                                              schema_id=schema_ids[name])
        seq = dict.fromkeys(chans, 0)

        def put(topic: str, ns: int, msg: dict[str, Any]) -> None:
            w.add_message(channel_id=chans[topic], log_time=ns, publish_time=ns,
                          sequence=seq[topic], data=json.dumps(msg, allow_nan=False).encode())
            seq[topic] += 1

        events = sorted(data.events, key=lambda e: e.host_time_s)
        e_next = 0

        def flush_events(until: float) -> None:
            nonlocal e_next
            while e_next < len(events) and events[e_next].host_time_s <= until:
                e = events[e_next]
                ns = _ns(e.host_time_s)
                put("/events", ns, {"timestamp": _stamp(ns), "kind": e.kind,
                                    "setpoint": e.row, "detail": e.detail})
                text = f"{e.kind} at set-point {e.row}" + (f": {e.detail}" if e.detail else "")
                put("/log", ns, {"timestamp": _stamp(ns), "level": _LEVEL.get(e.kind, 2),
                                 "message": text, "name": "hoseprint.runner", "file": "",
                                 "line": 0})
                e_next += 1

        cmd, meas = r.commanded_m.tolist(), r.measured_m.tolist()
        model_name = meta.get("program.model", "")
        for k in range(r.row.size):
            t = float(r.host_time_s[k])
            flush_events(t)
            ns = _ns(t)
            put("/nozzle/planned", ns, _pose(ns, r.nozzle_w[k]))
            if known[k]:
                put("/nozzle/printed", ns, _pose(ns, r.printed_w[k]))
            base = {"timestamp": _stamp(ns), "setpoint": int(r.row[k]), "t_s": float(r.t_s[k])}
            put("/tendons", ns, {**base, "commanded_m": cmd[k], "measured_m": meas[k]})
            put("/pump", ns, {**base, "flow_lpm": float(r.flow_lpm[k]),
                              "pressure_bar": float(r.pressure_bar[k]),
                              "printing": bool(r.printing[k]), "layer": int(r.layer[k])})
            if k in hose:
                for topic, msg in _hose_messages(hose[k], ns, model_name):
                    put(topic, ns, msg)
        flush_events(math.inf)
        w.add_metadata("hoseprint.job", meta)
        w.finish()
    partial.replace(out)
    return out
