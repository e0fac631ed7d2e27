"""As printed, in motion (docs/dynamics.md): the demo's cylinder (4 layers) and the
sharp-cornered G-code square (examples/square_twin.toml, 2 layers), planned with the twin for
the full hose, unshaped and EI-shaped, run on the dynamic, filled sim plant (and the shaped
square on the static twin plant: the drive's own floor), with the drive's following error
left in (``[dynamics] following = "none"``) and the EI-shaped square also with it commanded
away (``"compensated"``, the twin plans' default) on both plants. Writes
docs/figures/in_motion.png and out/in_motion/in_motion.json, prints the table. About 4
minutes on this machine.
``--fine-encoders``: the square only, for the prototype with encoders 16 times finer (the
loop's gains per count divided by 16: the same stiffness per metre), on both plants.

    .venv/bin/python docs/figures/make_in_motion.py [--fine-encoders]
"""

from __future__ import annotations

import json
import sys
import tomllib
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from hoseprint.demo import demo_job
from hoseprint.figures.in_motion import corner_sway_figure
from hoseprint.robot import Robot
from hoseprint.studies.as_printed import MOTION_HEADER, print_in_motion

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "out" / "in_motion"
SQUARE_CORNERS = np.array([[0.15, -0.15], [0.15, 0.15], [-0.15, 0.15], [-0.15, -0.15]])


def fine_encoders(out: Path, factor: int = 16) -> Path:
    """The prototype with encoders ``factor`` times finer, written to ``out``."""
    r = Robot.prototype()
    d = r.drive
    fine = replace(r, name=f"prototype, encoders {factor} times finer", drive=replace(
        d, encoder_counts_per_rev=d.encoder_counts_per_rev * factor,
        encoder_turn_bits=d.encoder_turn_bits - factor.bit_length() + 1,
        kp_permille_per_count=d.kp_permille_per_count / factor,
        ki_permille_per_count_s=d.ki_permille_per_count_s / factor))
    out.parent.mkdir(parents=True, exist_ok=True)
    fine.to_file(out)
    return out


def main() -> None:
    square = tomllib.loads((ROOT / "examples" / "square_twin.toml").read_text())
    square["path"]["file"] = str(ROOT / "examples" / "square.gcode")
    if "--fine-encoders" in sys.argv[1:]:
        robot = fine_encoders(OUT / "fine" / "robot.toml")
        print(MOTION_HEADER)
        for plant in ("dynamic", "twin"):
            for r in print_in_motion({"square": (square, SQUARE_CORNERS)}, OUT / "fine" / plant,
                                     plant=plant, robot=robot, say=print, following="none"):
                print(f"{r.job:<10} {r.shaper:<6} {plant:<8} corners (mm): "
                      f"{np.round(np.array(r.corner_errors_m) * 1e3, 2).tolist()}")
        return
    cylinder = demo_job("print_cylinder_twin")  # the demo's: 4 layers of the R = 0.2 m circle
    jobs = {"cylinder": (cylinder, np.array([[0.2, 0.0]])), "square": (square, SQUARE_CORNERS)}
    print(MOTION_HEADER)
    runs = print_in_motion(jobs, OUT / "dynamic", say=print, following="none")
    static = print_in_motion({"square": jobs["square"]}, OUT / "static", shapers=("ei",),
                             plant="twin", say=print, following="none")
    comp = [r for plant in ("dynamic", "twin")
            for r in print_in_motion({"square": jobs["square"]}, OUT / plant, shapers=("ei",),
                                     plant=plant, say=print, following="compensated")]
    runs = [*runs, *comp]
    for r in (*runs, *static):
        print(f"{r.job:<10} {r.shaper:<6} {r.following:<11} {r.plant:<8} corners (mm): "
              f"{np.round(np.array(r.corner_errors_m) * 1e3, 2).tolist()}")
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "in_motion.json").write_text(json.dumps([asdict(r) for r in (*runs, *static)],
                                                   indent=1))
    by = {(r.job, r.shaper, r.plant, r.following): Path(r.run.plan_dir) / "journal.sqlite"
          for r in (*runs, *static)}
    png = corner_sway_figure(
        [("unshaped, dynamic plant", by["square", "none", "dynamic", "none"]),
         ("EI-shaped, dynamic plant", by["square", "ei", "dynamic", "none"]),
         ("EI-shaped, static twin plant", by["square", "ei", "twin", "none"]),
         ("EI-shaped + following compensated, dynamic",
          by["square", "ei", "dynamic", "compensated"])],
        [("unshaped", by["cylinder", "none", "dynamic", "none"]),
         ("EI-shaped", by["cylinder", "ei", "dynamic", "none"])],
        (0.15, 0.15), ROOT / "docs" / "figures" / "in_motion.png")
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
