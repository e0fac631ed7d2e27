"""Draw docs/figures/conventions.png: base frame, tendon azimuths, one bent section.

Run: ``.venv/bin/python docs/figures/make_conventions_figure.py``
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import hoseprint as hp  # noqa: E402

robot = hp.Robot.prototype()
fig, (top, side) = plt.subplots(1, 2, figsize=(10, 4.8))

# top view, looking along +z_B (down the hose): x_B right, y_B up
circle = plt.Circle((0, 0), 0.034, color="0.8")
top.add_patch(circle)
for i, beta in enumerate(robot.tendon_angles_rad):
    d = robot.sections[0].tendon_offset_m
    colour = "tab:blue" if i < 3 else "tab:red"
    top.plot(d * np.cos(beta), d * np.sin(beta), "o", color=colour, ms=12)
    top.annotate(f"{i + 1}", (d * np.cos(beta), d * np.sin(beta)), ha="center", va="center",
                 color="white", fontsize=9, weight="bold")
top.arrow(0, 0, 0.075, 0, width=0.0012, color="k")
top.arrow(0, 0, 0, 0.075, width=0.0012, color="k")
top.text(0.078, -0.006, "x_B")
top.text(-0.004, 0.079, "y_B")
phi = np.pi / 3
top.plot([0, 0.07 * np.cos(phi)], [0, 0.07 * np.sin(phi)], "--", color="tab:green")
top.text(0.04, 0.062, "bending plane φ", color="tab:green")
top.set_title("cross-section seen along z_B\nblue: tendons 1–3 (proximal), red: 4–6 (distal)")
top.set_aspect("equal")
top.set_xlim(-0.09, 0.1)
top.set_ylim(-0.09, 0.1)
top.axis("off")

# side view in the bending plane: a Fig. 6-like bend, z_B downward
for name, colour in (("constant", "tab:blue"), ("euler", "tab:red")):
    m = hp.model(name, robot)
    pts = m.backbone(np.array([[0.0, 0.0], [np.pi / 2, 0.0]]), 40)
    side.plot(pts[:, 0], -pts[:, 2], color=colour, lw=2.5, label=f"{name}: θ₂ = π/2, φ₂ = 0")
side.arrow(0, 0, 0.25, 0, width=0.006, color="k")
side.arrow(0, 0, 0, -0.25, width=0.006, color="k")
side.text(0.26, -0.03, "x_B")
side.text(0.02, -0.3, "z_B (down)")
side.axhline(-0.7, color="0.7", lw=0.8, ls=":")
side.text(0.45, -0.68, "end of section 1", color="0.5")
side.set_aspect("equal")
side.set_xlim(-0.15, 0.75)
side.legend(loc="upper right", fontsize=8)
side.set_title("base frame B and a bend toward tendon 1's side (φ = 0)")
side.set_xlabel("x_B (m)")
side.set_ylabel("−z_B (m)")
fig.tight_layout()
fig.savefig(Path(__file__).with_name("conventions.png"), dpi=100)
