"""The main job on the embedded prototype (``hoseprint demo`` / ``make demo``).

For now: constant curvature vs the paper's Euler-curve model on the paper's two validation
experiments (Fig. 6 and Fig. 7), with tables, tip poses and backbone figures in ``out/demo``.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from hoseprint.compare import compare_models
from hoseprint.robot import Robot

__all__ = ["PAPER_EXPERIMENTS", "run_demo"]

#: The paper's validation shapes, (n_sections, 2) of (theta, phi) in rad.
PAPER_EXPERIMENTS: dict[str, np.ndarray] = {
    # Fig. 6: distal section bent to pi/2 in the phi = pi/3 plane (tendon 4), proximal straight
    "fig6_distal_bend": np.array([[0.0, 0.0], [np.pi / 2, np.pi / 3]]),
    # Fig. 7: both sections at pi/2, proximal in phi = 0, distal in phi = pi (an S-bend)
    "fig7_both_sections": np.array([[np.pi / 2, 0.0], [np.pi / 2, np.pi]]),
}


def run_demo(out_dir: Path, robot: Robot | None = None) -> Iterator[str]:
    """Write the demo outputs into ``out_dir``; yields the lines it reports."""
    from hoseprint.view.plots import backbone_figure

    robot = Robot.prototype() if robot is None else robot
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    robot.to_file(out_dir / "robot.toml")
    summary = {}
    yield f"robot: {robot.name} -> {out_dir / 'robot.toml'}"
    for name, shape in PAPER_EXPERIMENTS.items():
        report = compare_models(robot, shape)
        summary[name] = report.to_dict()
        (out_dir / f"{name}.txt").write_text(report.to_text() + "\n", encoding="utf-8")
        png = backbone_figure(report, out_dir / f"{name}.png", title=name.replace("_", " "))
        yield f"\n== {name} ==\n{report.to_text()}\nfigure: {png}"
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    yield f"\nsummary: {out_dir / 'summary.json'}"
