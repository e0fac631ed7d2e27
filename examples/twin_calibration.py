"""Calibration against the mechanics twin: the numbers in docs/calibration.md.

Run: ``.venv/bin/python examples/twin_calibration.py`` (about a second). Prints, for three
set-ups, held-out errors before and after fitting, and writes the first set-up's noisy
measurements to ``examples/measurements_twin.csv`` (the input of ``hoseprint calibrate``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from hoseprint import Robot
from hoseprint.calibrate import (
    generate_twin_measurements,
    twin_calibration_demo,
    write_measurements,
)

HERE = Path(__file__).parent


def main() -> None:
    robot = Robot.prototype()
    stiff = replace(robot, tendon=replace(robot.tendon, stiffness_N=7e6))
    setups = [
        ("A. prototype, Euler commands theta <= pi/4 (bends to ~pi/2), no pretension",
         robot, {}),
        ("B. prototype, small bends (theta <= 0.15), 2 mm pretension", robot,
         {"theta_max_rad": 0.15, "pretension_m": 2e-3}),
        ("C. as B with 10x stiffer cables (EA = 7e6 N)", stiff,
         {"theta_max_rad": 0.15, "pretension_m": 2e-3}),
    ]
    for title, r, options in setups:
        print(f"## {title}\n")
        print(twin_calibration_demo(r, n_train=40, n_test=20, seed=0, **options).to_text())
        print()
    samples = generate_twin_measurements(robot, 60, rng=0)
    path = HERE / "measurements_twin.csv"
    write_measurements(
        path, samples.measured,
        comment=(
            "prototype on the mechanics twin (gravity +z_B 9.81 m/s^2), lengths commanded by "
            "the Euler IK\nfor theta <= pi/4, noise 1 mm per coordinate and "
            f"{math.degrees(math.radians(0.5)):.1f} deg per axis component; "
            "written by examples/twin_calibration.py"
        ),
    )
    print(f"wrote {path} ({len(samples.measured)} rows, {samples.failed} dropped)")


if __name__ == "__main__":
    main()
