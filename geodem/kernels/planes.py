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
    """Unit normal of cylinder wall ``c`` towards point p (horizontal: away from a solid post's axis;
    for a thin tube towards p's side, inside or out) and p's distance from the wall (m; for a post,
    negative inside it)."""
    rho = ti.Vector([p[0] - md.cylinders[c][0], p[1] - md.cylinders[c][1], 0.0])
    dist = rho.norm()
    normal = ti.Vector([1.0, 0.0, 0.0])
    if dist > 0.0:
        normal = rho / dist
    gap = dist - md.cylinders[c][2]
    if ti.static(md.cylinders[c][3] == 0.0):  # a thin tube: a bead inside is pushed towards the axis
        if gap < 0.0:
            normal = -normal
            gap = -gap
    return normal, gap


@ti.func
def wall_gap(md: ti.template(), st: ti.template(), e, k: ti.template(), p):
    """Wall slot ``k`` of env e (the planes, then the cylinders): inward unit normal, signed distance
    of p (m) and whether the wall is there (planes always; a cylinder while env e has it enabled and
    p is above its lower rim)."""
    normal = ti.Vector([0.0, 0.0, 0.0])
    gap = 0.0
    on = 1
    if ti.static(k < md.n_plane_walls):
        normal, gap = plane_gap(md, k, p)
    else:
        normal, gap = cylinder_gap(md, k - md.n_plane_walls, p)
        on = st.cyl_on[e, k - md.n_plane_walls]
        if p[2] < md.cylinders[k - md.n_plane_walls][4]:  # below its rim
            on = 0
    return normal, gap, on
