"""The container's walls as the kernels see them: its planes (floor and sides), and vertical
cylinder walls (history slot ``len(md.planes) + c``), each of which an env may have removed."""

import taichi as ti

__all__ = ["plane_gap", "cylinder_gap", "wall_gap"]


@ti.func
def plane_gap(md: ti.template(), pl: ti.template(), p):
    """Inward unit normal of plane ``pl`` and the signed distance of point p from it (m, positive inside)."""
    normal = ti.Vector(md.planes[pl][0])
    return normal, p.dot(normal) - md.planes[pl][1]


@ti.func
def cylinder_gap(md: ti.template(), c: ti.template(), p):
    """Inward unit normal of cylinder wall ``c`` at point p (towards the axis for a tube, away from it
    for a post; horizontal) and p's signed distance from the wall (m, positive on the beads' side)."""
    radius = md.cylinders[c][2]
    side = md.cylinders[c][3]
    rho = ti.Vector([p[0] - md.cylinders[c][0], p[1] - md.cylinders[c][1], 0.0])
    dist = rho.norm()
    normal = ti.Vector([1.0, 0.0, 0.0])
    if dist > 0.0:
        normal = -side * rho / dist
    return normal, side * (radius - dist)


@ti.func
def wall_gap(md: ti.template(), st: ti.template(), e, k: ti.template(), p):
    """Wall slot ``k`` of env e (the planes, then the cylinders): inward unit normal, signed distance
    of p (m) and whether the wall is there (planes always; a cylinder while env e has it enabled)."""
    normal = ti.Vector([0.0, 0.0, 0.0])
    gap = 0.0
    on = 1
    if ti.static(k < md.n_plane_walls):
        normal, gap = plane_gap(md, k, p)
    else:
        normal, gap = cylinder_gap(md, k - md.n_plane_walls, p)
        on = st.cyl_on[e, k - md.n_plane_walls]
    return normal, gap, on
