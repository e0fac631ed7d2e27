"""``report.html``: one self-contained page (inline CSS, PNGs as ``data:`` URIs, no script).

``docs/report.md``, "Sections".
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

__all__ = ["SECTIONS", "render_html"]

#: Section ids of the page, in order, with their headings.
SECTIONS = {
    "overview": "Job",
    "material": "Material and mix batch",
    "path": "Printed path per layer",
    "backbones": "Backbone snapshots",
    "tendons": "Tendon lengths",
    "limits": "Tendon speeds and accelerations against the limits",
    "pump": "Pump flow and pressure",
    "models": "Model comparison",
    "twin": "The twin's prediction",
    "events": "Faults and pauses",
}

_CSS = """
body { font-family: sans-serif; max-width: 1000px; margin: 1em auto; color: #222; }
h1 { font-size: 1.5em; } h2 { border-bottom: 1px solid #ccc; margin-top: 1.6em; }
table { border-collapse: collapse; margin: .5em 0; font-size: .92em; }
td, th { border: 1px solid #ccc; padding: 2px 8px; text-align: left; }
th { background: #f3f3f3; } img { max-width: 100%; display: block; margin: .5em 0; }
.warn { color: #a40; } .muted { color: #777; }
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _num(x: Any, unit: str = "", scale: float = 1.0, digits: int = 4) -> str:
    if x is None:
        return "—"
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return f"{x * scale:.{digits}g}{' ' + unit if unit else ''}"
    return _e(x)


def _table(rows: list[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th>{_e(k)}</th><td>{v}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _grid(head: list[str], rows: list[list[str]]) -> str:
    h = "".join(f"<th>{_e(c)}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{_e(alt)}" src="data:image/png;base64,{data}">'


def render_html(numbers: dict[str, Any], figures: dict[str, tuple[str, Path]]) -> str:
    """The page for ``numbers`` (``report.json``) with ``figures`` ``{name: (section, png)}``."""
    n = numbers
    prog, lim, pump, mat = n["program"], n["limits"], n["pump"], n["material"]
    run = n.get("run")
    body: dict[str, list[str]] = {k: [] for k in SECTIONS}
    status = (f"executed: journal state <b>{_e(run['state'])}</b>, "
              f"{run['applied_setpoints']} of {prog['n_setpoints']} set-points applied"
              if run else "planned, not run (no journal)")
    body["overview"].append(_table([
        ("job", _e(n["job"])), ("status", status), ("robot", _e(n["robot"])),
        ("model", _e(n["model"])), ("mount", _e(n["mount"].get("kind"))),
        ("set-points", f"{prog['n_setpoints']} at {prog['rate_hz']:g} Hz"),
        ("duration", _num(prog["duration_s"], "s")),
        ("printing time", _num(prog["print_time_s"], "s")),
        ("layers", str(prog["n_layers"])),
        ("printed length", _num(prog["printed_length_m"], "m")),
        ("path error RMS / max", f"{_num(n['path_error_rms_m'], 'mm', 1e3)} / "
                                 f"{_num(n['path_error_max_m'], 'mm', 1e3)}"),
        ("program", f"<code>{_e(prog['file'])}</code>, sha256 {_e(prog['sha256'][:16])}…"),
    ]))
    for w in n["warnings"] + (run["warnings"] if run else []):
        body["overview"].append(f'<p class="warn">warning: {_e(w)}</p>')
    batch = mat.get("batch") or {}
    rows = [("preset", _e(mat["preset"])),
            ("bead", f"{_e(mat['bead'].get('shape'))}, {_num(mat['bead'].get('width_m'), 'm')} × "
                     f"{_num(mat['bead'].get('height_m'), 'm')}"),
            ("planned volume", _num(mat["volume_m3"], "L", 1e3)),
            ("open time", _num(mat["open_time_s"], "s"))]
    if run:
        rows.append(("volume pumped (run)", _num(run["volume_from_flow_m3"], "L", 1e3)))
    rows.append(("batch (+waste)", f"{_num(mat['waste_fraction'], '%', 100)} waste"))
    for key, unit in (("cement_kg", "kg"), ("metakaolin_kg", "kg"), ("sand_kg", "kg"),
                      ("water_kg", "kg"), ("hrwr_l", "L"), ("vma_l", "L"),
                      ("total_mass_kg", "kg")):
        if key in batch:
            rows.append((key.rsplit("_", 1)[0], _num(batch[key], unit)))
    body["material"].append(_table(rows))
    if run:
        body["path"].append(_grid(
            ["layer", "points", "RMS (mm)", "max (mm)"],
            [[str(r["layer"]), str(r["points"]), _num(r["rms_m"], "", 1e3),
              _num(r["max_m"], "", 1e3)] for r in run["path_error_per_layer"]]))
    body["backbones"].append("<p>" + ", ".join(
        f"t = {s['t_s']:.1f} s (set-point {s['setpoint']})" for s in n["backbone_snapshots"])
        + "</p>")
    body["tendons"].append(_grid(
        ["tendon", "min (m)", "max (m)"],
        [[f"l_{i + 1}", _num(a), _num(b)] for i, (a, b) in
         enumerate(zip(lim["tendon_length_min_m"], lim["tendon_length_max_m"], strict=True))]))
    if run:
        tmax = _num(run["tendon_tracking_max_m"], "mm", 1e3)
        trms = _num(run["tendon_tracking_rms_m"], "mm", 1e3)
        body["tendons"].append(f"<p>commanded vs measured: max {tmax}, RMS {trms}</p>")
    body["limits"].append(_table([
        ("tendon speed", f"max {_num(lim['tendon_speed_max_mps'], 'm/s')} "
                         f"(l_{lim['tendon_speed_tendon']}, set-point "
                         f"{lim['tendon_speed_setpoint']}) of "
                         f"{_num(lim['tendon_speed_limit_mps'], 'm/s')}: "
                         f"{_num(lim['tendon_speed_ratio'], '%', 100, 3)}"),
        ("tendon acceleration", f"max {_num(lim['tendon_accel_max_mps2'], 'm/s²')} "
                                f"(l_{lim['tendon_accel_tendon']}, set-point "
                                f"{lim['tendon_accel_setpoint']}) of "
                                f"{_num(lim['tendon_accel_limit_mps2'], 'm/s²')}: "
                                f"{_num(lim['tendon_accel_ratio'], '%', 100, 3)}"),
    ]))
    prow = [("planned flow", f"nominal {_num(pump['flow_nominal_lpm'], 'L/min')}, max "
                             f"{_num(pump['flow_max_lpm'], 'L/min')}"),
            ("pump range", " – ".join(_num(q, "L/min") for q in pump["pump_range_lpm"]))]
    if run:
        prow += [("pressure (run)", f"max {_num(run['pressure_max_bar'], 'bar')}, mean "
                                    f"{_num(run['pressure_mean_bar'], 'bar')}")]
    body["pump"].append(_table(prow))
    mc = n["model_comparison"]
    body["models"].append(_grid(
        ["model", "nozzle (m, B)", "tendon lengths (m)"],
        [[_e(k), _e(", ".join(f"{x:+.4f}" for x in v["nozzle_position_m"])),
          _e(", ".join(f"{x:.4f}" for x in v["tendon_lengths_m"]))]
         for k, v in mc["models"].items()]))
    body["models"].append(f"<p>nozzle position difference (second vs first model): "
                          f"{_num(mc['nozzle_position_difference_m'], 'mm', 1e3)}</p>")
    tw = n["twin"]
    body["twin"].append(f"<p>The twin (hose under gravity, {_e(tw['fill'])}) at the planned "
                        f"tendon lengths of {len(tw['t_s'])} set-points: nozzle deviation from "
                        f"the plan max {_num(tw['max_deviation_m'], 'mm', 1e3)}, mean "
                        f"{_num(tw['mean_deviation_m'], 'mm', 1e3)}.</p>")
    for note in tw["notes"]:
        body["twin"].append(f'<p class="warn">{_e(note)}</p>')
    if run:
        counts = run["event_counts"]
        body["events"].append(f"<p>{counts['fault']} fault(s), {counts['pause']} pause(s), "
                              f"{_num(run['paused_s'], 's')} paused or faulted</p>")
        body["events"].append(_grid(
            ["kind", "set-point", "t (s)", "detail"],
            [[_e(e["kind"]), str(e["setpoint"]), _num(e["t_s"]), _e(e["detail"])]
             for e in run["events"]]) if run["events"] else "<p>no events</p>")
    else:
        body["events"].append('<p class="muted">none: the job has not run (no journal)</p>')
    for name, (section, png) in figures.items():
        body[section].append(_img(png, f"{SECTIONS[section]}: {name}"))
    parts = [f'<section id="{sid}"><h2>{_e(title)}</h2>{"".join(body[sid])}</section>'
             for sid, title in SECTIONS.items()]
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>hoseprint report: {_e(n['job'])}</title><style>{_CSS}</style></head>"
            f"<body><h1>hoseprint report: {_e(n['job'])}</h1>{''.join(parts)}</body></html>\n")
