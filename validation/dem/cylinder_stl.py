"""Write an ASCII STL of the hole wall: a circular cylinder along x, from x = 0 to x = L.

Usage: python cylinder_stl.py RADIUS_M LENGTH_M SEGMENTS OUT.stl
"""

import math
import sys


def cylinder_stl(radius, length, segments):
    """STL text of an open cylinder (no end caps; the DEM box is periodic along x)."""
    lines = ["solid hole"]
    for k in range(segments):
        a0, a1 = 2 * math.pi * k / segments, 2 * math.pi * (k + 1) / segments
        p = [(0.0, radius * math.cos(a0), radius * math.sin(a0)), (0.0, radius * math.cos(a1), radius * math.sin(a1))]
        q = [(length, y, z) for _, y, z in p]
        am = 0.5 * (a0 + a1)
        n = (0.0, -math.cos(am), -math.sin(am))  # inward normal
        for tri in ((p[0], q[0], p[1]), (p[1], q[0], q[1])):
            lines.append(f"facet normal {n[0]:.9e} {n[1]:.9e} {n[2]:.9e}")
            lines.append("outer loop")
            lines += [f"vertex {x:.9e} {y:.9e} {z:.9e}" for x, y, z in tri]
            lines += ["endloop", "endfacet"]
    lines.append("endsolid hole")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    r, length, n, out = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    with open(out, "w") as f:
        f.write(cylinder_stl(r, length, n))
