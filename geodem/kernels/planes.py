"""The container's planes (floor and walls), as the kernels see them."""

import taichi as ti

__all__ = ["plane_gap"]


@ti.func
def plane_gap(md: ti.template(), pl: ti.template(), p):
    """Inward unit normal of plane ``pl`` and the signed distance of point p from it (m, positive inside)."""
    normal = ti.Vector(md.planes[pl][0])
    return normal, p.dot(normal) - md.planes[pl][1]
