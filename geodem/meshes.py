"""Meshes of the paper's 13 objects, built with trimesh at their sizes (m), and their masses.

``SPEC`` maps each snake_case name to (mesh builder, mass in kg); :mod:`geodem.shapes` turns them
into :class:`geodem.shapes.RigidShape` objects (body frame, mass properties, clumps).
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

__all__ = ["SPEC"]

# ----------------------------------------------------------------------------------------------
# Mesh construction
# ----------------------------------------------------------------------------------------------


def _ear_clip(poly: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles (indices, counter-clockwise) of a simple counter-clockwise 2-D polygon."""

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    idx = list(range(len(poly)))
    eps = 1e-12 * float(np.ptp(poly, axis=0).max()) ** 2
    tris = []
    while len(idx) > 3:
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % m]
            a, b, c = poly[i0], poly[i1], poly[i2]
            if cross(a, b, c) <= eps:
                continue
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = poly[j]
                if cross(a, b, p) > -eps and cross(b, c, p) > -eps and cross(c, a, p) > -eps:
                    inside = True
                    break
            if not inside:
                tris.append((i0, i1, i2))
                idx.pop(k)
                break
        else:
            raise ValueError("polygon cannot be ear-clipped (not simple?)")
    tris.append(tuple(idx))
    return tris


def _flat_cap(ring: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangulate a planar ring; triangles are ordered like the ring (same turning sense)."""
    centre = ring.mean(axis=0)
    normal = np.zeros(3)
    for i in range(len(ring)):  # Newell's method
        normal += np.cross(ring[i] - centre, ring[(i + 1) % len(ring)] - centre)
    k = int(np.argmax(np.abs(normal)))  # drop that coordinate: exact 2-D coordinates
    i, j = [(1, 2), (2, 0), (0, 1)][k]
    pts = ring[:, [i, j]]
    if normal[k] < 0:  # make the ring counter-clockwise in (i, j)
        pts = pts[::-1]
        n = len(ring)
        return [(n - 1 - a, n - 1 - c, n - 1 - b) for a, b, c in _ear_clip(pts)]
    return _ear_clip(pts)


def _loft(rings: list[np.ndarray], start="flat", end="flat") -> trimesh.Trimesh:
    """Closed mesh through ``rings`` (each (K, 3), corresponding points in order).

    A cap is ``"flat"`` (the end ring is planar and triangulated) or an apex point (3,) (a fan).
    """
    k = len(rings[0])
    verts = [np.asarray(r, dtype=np.float64) for r in rings]
    faces = []
    for i in range(len(rings) - 1):
        for j in range(k):
            a, b = i * k + j, i * k + (j + 1) % k
            c, d = (i + 1) * k + (j + 1) % k, (i + 1) * k + j
            faces += [(a, b, c), (a, c, d)]
    n_ring = len(rings) * k
    last = (len(rings) - 1) * k
    extra = []
    if isinstance(start, str):
        faces += [(c, b, a) for a, b, c in _flat_cap(verts[0])]
    else:
        s = n_ring + len(extra)
        extra.append(np.asarray(start, dtype=np.float64))
        faces += [(s, (j + 1) % k, j) for j in range(k)]
    if isinstance(end, str):
        faces += [(last + a, last + b, last + c) for a, b, c in _flat_cap(verts[-1])]
    else:
        e = n_ring + len(extra)
        extra.append(np.asarray(end, dtype=np.float64))
        faces += [(e, last + j, last + (j + 1) % k) for j in range(k)]
    v = np.concatenate(verts + ([np.stack(extra)] if extra else []))
    mesh = trimesh.Trimesh(vertices=v, faces=np.asarray(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise AssertionError("internal: built mesh is not a closed solid")
    return mesh


def _prism(poly, thickness: float) -> trimesh.Trimesh:
    """Extrude a simple counter-clockwise polygon (x, y) over z in [−t/2, t/2]."""
    poly = np.asarray(poly, dtype=np.float64)
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    if area < 0:
        poly = poly[::-1]
    lo = np.column_stack([poly, np.full(len(poly), -0.5 * thickness)])
    hi = np.column_stack([poly, np.full(len(poly), 0.5 * thickness)])
    return _loft([lo, hi])


def _revolve(profile, segments: int, ax: float = 1.0, ay: float = 1.0) -> trimesh.Trimesh:
    """Solid of revolution about z of the profile [(ρ, z), ...] (ρ > 0), closed by poles at its end z.

    ``ax``/``ay`` scale x/y, giving an elliptic cross-section.
    """
    phi = 2.0 * math.pi * np.arange(segments) / segments
    rings = [np.column_stack([ax * rho * np.cos(phi), ay * rho * np.sin(phi), np.full(segments, z)])
             for rho, z in profile]
    return _loft(rings, start=(0.0, 0.0, profile[0][1]), end=(0.0, 0.0, profile[-1][1]))


def _rounded_rect(lx: float, ly: float, radius: float, per_corner: int = 7) -> np.ndarray:
    pts = []
    for cx, cy, a0 in ((1, 1, 0.0), (-1, 1, 90.0), (-1, -1, 180.0), (1, -1, 270.0)):
        ang = np.radians(a0 + np.linspace(0.0, 90.0, per_corner))
        pts.append(
            np.column_stack([cx * (0.5 * lx - radius) + radius * np.cos(ang),
                             cy * (0.5 * ly - radius) + radius * np.sin(ang)])
        )
    return np.concatenate(pts)


def _build_box(lx, ly, lz):
    return lambda: trimesh.creation.box(extents=(lx, ly, lz))


def _build_ball():
    return trimesh.creation.icosphere(subdivisions=3, radius=0.03)


def _build_pentagram():
    """Five-point star (outer radius 0.045, inner 0.018) in x–y, 0.03 thick in z."""
    ang = np.radians(90.0 + 36.0 * np.arange(10))
    rad = np.where(np.arange(10) % 2 == 0, 0.045, 0.018)
    return _prism(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]), 0.03)


def _build_l_shape():
    """Legs 0.15 (x) and 0.08 (y) long (outer lengths), 0.04 wide, 0.04 thick (z)."""
    poly = [(0, 0), (0.15, 0), (0.15, 0.04), (0.04, 0.04), (0.04, 0.08), (0, 0.08)]
    return _prism(poly, 0.04)


def _build_can(diameter, height, segments=64):
    def build():
        r = 0.5 * diameter
        return _revolve([(r, 0.0), (r, height)], segments)

    return build


def _build_potted_meat_can():
    """Rounded box 0.097 × 0.050 footprint (corner radius 0.012), 0.082 tall."""
    return _prism(_rounded_rect(0.097, 0.050, 0.012), 0.082)


def _build_clamp():
    """C frame (0.09 wide, 0.09 tall, 0.018 bars) opening to +x, with a 0.012 screw bar.

    The bar passes through the top arm, sticks 0.025 out above it (0.115 overall height) and
    reaches down into the jaw gap; the outline is extruded 0.027 in z.
    """
    poly = [
        (0, 0), (0.09, 0), (0.09, 0.018), (0.018, 0.018), (0.018, 0.072), (0.068, 0.072), (0.068, 0.035),
        (0.080, 0.035), (0.080, 0.072), (0.09, 0.072), (0.09, 0.09), (0.080, 0.09), (0.080, 0.115),
        (0.068, 0.115), (0.068, 0.09), (0, 0.09),
    ]  # fmt: skip
    return _prism(poly, 0.027)


def _build_toy_banana(segments=32, arc_rings=24, cap_rings=6):
    """Capsule of radius 0.018 bent on a circular arc of 80°, 0.19 long end to end (with its round ends)."""
    a = 0.018
    half = math.radians(40.0)
    rc = (0.095 - a) / math.sin(half)  # chord of the centre line + two radii = 0.19
    psi = 2.0 * math.pi * np.arange(segments) / segments
    ez = np.array([0.0, 0.0, 1.0])

    def ring(centre, radial, radius):
        return centre + radius * (np.cos(psi)[:, None] * radial + np.sin(psi)[:, None] * ez)

    def frame(phi):
        centre = rc * np.array([math.sin(phi), math.cos(phi), 0.0])
        radial = np.array([math.sin(phi), math.cos(phi), 0.0])
        tangent = np.array([math.cos(phi), -math.sin(phi), 0.0])
        return centre, radial, tangent

    rings = []
    c0, r0, t0 = frame(-half)
    beta = np.linspace(0.0, 0.5 * math.pi, cap_rings + 1)[1:-1]  # latitudes of the round end, pole excluded
    for b in beta[::-1]:
        rings.append(ring(c0 - a * math.sin(b) * t0, r0, a * math.cos(b)))
    for phi in np.linspace(-half, half, arc_rings + 1):
        c, rad, _ = frame(phi)
        rings.append(ring(c, rad, a))
    c1, r1, t1 = frame(half)
    for b in beta:
        rings.append(ring(c1 + a * math.sin(b) * t1, r1, a * math.cos(b)))
    return _loft(rings, start=c0 - a * t0, end=c1 + a * t1)


def _build_utility_knife():
    """Handle box 0.10 × 0.025 × 0.015 (x × y × z) and a blade 0.05 long tapering to its tip.

    The blade's section goes from 0.019 × 0.003 at the handle to 0.004 × 0.0015 at the tip, so it is
    thinner than a bead and than typical clump spheres (see :meth:`RigidShape.clump`).
    """

    def rect(x, hy, hz):
        return np.array([(x, -hy, -hz), (x, hy, -hz), (x, hy, hz), (x, -hy, hz)], dtype=np.float64)

    rings = [
        rect(-0.075, 0.0125, 0.0075),
        rect(0.025, 0.0125, 0.0075),
        rect(0.025, 0.0095, 0.0015),
        rect(0.075, 0.002, 0.00075),
    ]
    return _loft(rings)


def _build_screwdriver():
    """Shaft 0.006 diameter × 0.115 (z from 0) and handle 0.031 diameter × 0.10 on one axis."""
    return _revolve([(0.003, 0.0), (0.003, 0.115), (0.0155, 0.115), (0.0155, 0.215)], 48)


def _build_coconut_water_can():
    """Elliptic cylinder, section 0.065 × 0.045, 0.12 tall."""
    return _revolve([(1.0, 0.0), (1.0, 0.12)], 64, ax=0.0325, ay=0.0225)


# name -> (builder, mass in kg); sizes in the builders
SPEC: dict[str, tuple] = {
    "cube": (_build_box(0.05, 0.05, 0.05), 0.10),
    "long_cuboid": (_build_box(0.16, 0.04, 0.04), 0.20),
    "ball": (_build_ball, 0.10),
    "pentagram": (_build_pentagram, 0.08),
    "l_shape": (_build_l_shape, 0.25),
    "tomato_soup_can": (_build_can(0.066, 0.101), 0.349),
    "potted_meat_can": (_build_potted_meat_can, 0.370),
    "clamp": (_build_clamp, 0.125),
    "toy_banana": (_build_toy_banana, 0.066),
    "utility_knife": (_build_utility_knife, 0.08),
    "screwdriver": (_build_screwdriver, 0.097),
    "chocolate_box": (_build_box(0.110, 0.089, 0.035), 0.187),
    "coconut_water_can": (_build_coconut_water_can, 0.35),
}
