"""Write tube.stl: a hollow cylinder (outer radius 30 mm, inner 25 mm, 6 mm tall, 96 facets
around), the part sliced by a real FDM slicer into ``slic3r_tube.gcode``.

Regenerate the fixture (Debian's slic3r 1.3.0; nothing here runs at test time)::

    python tests/data/gcode/make_tube_stl.py /tmp/tube.stl
    slic3r --no-gui --layer-height 0.3 --first-layer-height 0.3 --perimeters 2 \\
        --fill-density 0 --top-solid-layers 0 --bottom-solid-layers 0 --skirts 0 \\
        --nozzle-diameter 0.4 --filament-diameter 1.75 --print-center 0,0 \\
        --output tests/data/gcode/slic3r_tube.gcode /tmp/tube.stl
"""

import sys

import numpy as np

R_OUT, R_IN, HEIGHT, N = 30.0, 25.0, 6.0, 96


def facets() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    a = np.linspace(0.0, 2 * np.pi, N + 1)
    tris = []
    for i in range(N):
        c0, s0, c1, s1 = np.cos(a[i]), np.sin(a[i]), np.cos(a[i + 1]), np.sin(a[i + 1])
        for r, outward in ((R_OUT, True), (R_IN, False)):
            p00 = np.array([r * c0, r * s0, 0.0])
            p10 = np.array([r * c1, r * s1, 0.0])
            p01 = np.array([r * c0, r * s0, HEIGHT])
            p11 = np.array([r * c1, r * s1, HEIGHT])
            quad = [(p00, p10, p11), (p00, p11, p01)]
            tris += quad if outward else [(t[0], t[2], t[1]) for t in quad]
        for z, up in ((0.0, False), (HEIGHT, True)):
            o0 = np.array([R_OUT * c0, R_OUT * s0, z])
            o1 = np.array([R_OUT * c1, R_OUT * s1, z])
            i0 = np.array([R_IN * c0, R_IN * s0, z])
            i1 = np.array([R_IN * c1, R_IN * s1, z])
            ring = [(i0, o0, o1), (i0, o1, i1)]
            tris += ring if up else [(t[0], t[2], t[1]) for t in ring]
    return tris


def write(path: str) -> None:
    lines = ["solid tube"]
    for p, q, r in facets():
        n = np.cross(q - p, r - p)
        n /= np.linalg.norm(n)
        lines.append(f"  facet normal {n[0]:.6e} {n[1]:.6e} {n[2]:.6e}")
        lines.append("    outer loop")
        for v in (p, q, r):
            lines.append(f"      vertex {v[0]:.6e} {v[1]:.6e} {v[2]:.6e}")
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append("endsolid tube")
    with open(path, "w", encoding="ascii") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    write(sys.argv[1] if len(sys.argv) > 1 else "tube.stl")
