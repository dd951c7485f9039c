"""Rigid objects pressed into the bed: meshes in their body frame, mass properties and sphere clumps.

Every object is a :class:`RigidShape`: a watertight ``trimesh.Trimesh`` in the **body frame**
(centre of mass at the origin, principal axes of inertia along x, y, z), its mass and its principal
moments of inertia. SI units throughout: metres, kilograms, kg·m². Density is uniform.

Body frame convention
    Axes are ordered by ascending principal moment (x has the smallest moment, so a long object
    lies along x and a flat one has z across its thickness). Where moments coincide (cube, ball,
    the round cross-section of a can, the star's plane) the axes inside that degenerate plane are
    the construction axes projected onto it, so a symmetric shape keeps its natural orientation. Signs:
    each non-degenerate axis has its largest component positive, and z = x × y (right-handed).
    The frame depends only on the mesh, so it is deterministic.

Objects (the paper's; sizes and masses fixed)
    :data:`TRAIN_OBJECTS` = cube, long_cuboid, ball, pentagram, l_shape, tomato_soup_can,
    potted_meat_can; :data:`UNSEEN_OBJECTS` = clamp, toy_banana, utility_knife, screwdriver,
    chocolate_box, coconut_water_can (shapes approximated, see the ``_build_*`` functions);
    :func:`get` builds one by name (cached), :func:`from_mesh` takes a user mesh.

User objects
    :func:`register` puts a user shape (e.g. from :func:`from_mesh`) under a name of its own, and
    that name then works wherever a built-in one does (:func:`get`, ``ObjectConfig.shapes``, the
    scene, its layouts and bed bank, the task). :func:`shape_hash` fingerprints a shape's geometry
    and mass: caches keyed by object names (the bed bank) add it for registered objects, so two
    meshes of one name never share an entry; built-in objects' keys do not change.

Quaternions
    (w, x, y, z), unit, Hamilton product; ``quat_to_matrix(q) @ v_body`` gives world coordinates
    (an active rotation from the body frame to the world). Helpers return w >= 0.

Only numpy and trimesh are used (trimesh's convex hull, used by :func:`resting_orientation`, needs
scipy). Point/triangle queries (closest point, ray casts, inside tests) are brute-force numpy, so no
spatial-index package (rtree, embree) is needed; they are fast for meshes of a few thousand faces.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import warnings
from dataclasses import dataclass, field

import numpy as np
import trimesh

from .errors import ConfigError
from .meshes import SPEC  # name -> (mesh builder, mass in kg)

__all__ = [
    "RigidShape",
    "TRAIN_OBJECTS",
    "UNSEEN_OBJECTS",
    "ALL_OBJECTS",
    "get",
    "names",
    "allowed_names",
    "register",
    "unregister",
    "registered",
    "is_builtin",
    "shape_hash",
    "from_mesh",
    "resting_orientation",
    "largest_face_orientation",
    "rest_height_m",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_multiply",
    "quat_conjugate",
    "quat_from_axis_angle",
    "quat_rotate",
]

TRAIN_OBJECTS: tuple[str, ...] = (
    "cube",
    "long_cuboid",
    "ball",
    "pentagram",
    "l_shape",
    "tomato_soup_can",
    "potted_meat_can",
)
UNSEEN_OBJECTS: tuple[str, ...] = (
    "clamp",
    "toy_banana",
    "utility_knife",
    "screwdriver",
    "chocolate_box",
    "coconut_water_can",
)
ALL_OBJECTS: tuple[str, ...] = TRAIN_OBJECTS + UNSEEN_OBJECTS

# Accepted overall size of a user mesh, m (beads are 7 mm in radius, the container 0.32 m).
_MIN_SIZE_M = 0.005
_MAX_SIZE_M = 2.0


# ----------------------------------------------------------------------------------------------
# Quaternions (w, x, y, z)
# ----------------------------------------------------------------------------------------------


def _canonical(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-12:
        raise ConfigError(f"quaternion = {q.tolist()!r} is out of range: allowed four finite numbers, not all zero")
    q = q / n
    return -q if q[0] < 0 else q


def quat_to_matrix(q) -> np.ndarray:
    """3×3 rotation matrix of the quaternion q = (w, x, y, z) (normalised first)."""
    w, x, y, z = _canonical(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(m) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a 3×3 rotation matrix (Shepperd's method)."""
    m = np.asarray(m, dtype=np.float64)
    tr = np.trace(m)
    if tr > max(m[0, 0], m[1, 1], m[2, 2]):
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + m[1, 1] - m[0, 0] - m[2, 2], 0.0))
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(max(1.0 + m[2, 2] - m[0, 0] - m[1, 1], 0.0))
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    return _canonical(np.array(q))


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a ⊗ b (rotate by b, then by a)."""
    w1, x1, y1, z1 = np.asarray(a, dtype=np.float64)
    w2, x2, y2, z2 = np.asarray(b, dtype=np.float64)
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_conjugate(q) -> np.ndarray:
    """(w, −x, −y, −z): the inverse rotation of a unit quaternion."""
    q = np.asarray(q, dtype=np.float64)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_from_axis_angle(axis, angle_rad: float) -> np.ndarray:
    """Rotation by ``angle_rad`` (right-hand rule) about ``axis`` (normalised first)."""
    axis = np.asarray(axis, dtype=np.float64)
    n = np.linalg.norm(axis)
    if not np.isfinite(n) or n < 1e-12:
        raise ConfigError(f"axis = {axis.tolist()!r} is out of range: allowed a finite non-zero 3-vector")
    h = 0.5 * float(angle_rad)
    return _canonical(np.concatenate([[math.cos(h)], math.sin(h) * axis / n]))


def quat_rotate(q, v) -> np.ndarray:
    """Rotate points/vectors ``v`` (..., 3) by q."""
    return np.asarray(v, dtype=np.float64) @ quat_to_matrix(q).T


# ----------------------------------------------------------------------------------------------
# Brute-force point / ray / triangle queries (numpy only)
# ----------------------------------------------------------------------------------------------


def _chunks(n_queries: int, n_faces: int, budget: int = 1 << 19):
    step = max(1, budget // max(1, n_faces))
    for i in range(0, n_queries, step):
        yield slice(i, min(n_queries, i + step))


def _dot(a, b):
    return np.einsum("...k,...k->...", a, b)


def _closest_per_triangle(p: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Closest point of each triangle (F, 3, 3) to ``p`` (..., 1, 3) -> (..., F, 3) (Ericson §5.1.5)."""
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        # Voronoi regions; the later assignments win (vertex A, then B, ... have priority)
        e_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t_bc = np.clip(np.where(e_bc, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0), 0, 1)
        v, w = np.where(e_bc, 1 - t_bc, v), np.where(e_bc, t_bc, w)
        e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t_ac = np.clip(np.where(e_ac, d2 / (d2 - d6), 0.0), 0, 1)
        v, w = np.where(e_ac, 0.0, v), np.where(e_ac, t_ac, w)
        v_c = (d6 >= 0) & (d5 <= d6)
        v, w = np.where(v_c, 0.0, v), np.where(v_c, 1.0, w)
        e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t_ab = np.clip(np.where(e_ab, d1 / (d1 - d3), 0.0), 0, 1)
        v, w = np.where(e_ab, t_ab, v), np.where(e_ab, 0.0, w)
        v_b = (d3 >= 0) & (d4 <= d3)
        v, w = np.where(v_b, 1.0, v), np.where(v_b, 0.0, w)
        v_a = (d1 <= 0) & (d2 <= 0)
        v, w = np.where(v_a, 0.0, v), np.where(v_a, 0.0, w)
    return a + v[..., None] * ab + w[..., None] * ac


def _closest_point(points: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest point on the triangle soup ``tris`` (F, 3, 3) to each of ``points`` (Q, 3): (q, dist)."""
    out_q = np.empty_like(points)
    out_d = np.empty(len(points))
    for sl in _chunks(len(points), len(tris), budget=1 << 17):
        p = points[sl, None, :]
        q = _closest_per_triangle(p, tris)
        d2q = _dot(q - p, q - p)
        k = np.argmin(d2q, axis=1)
        rows = np.arange(len(k))
        out_q[sl] = q[rows, k]
        out_d[sl] = np.sqrt(d2q[rows, k])
    return out_q, out_d


def _winding_number(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Generalised winding number of a closed, outward-oriented triangle mesh at ``points`` (≈1 inside)."""
    out = np.empty(len(points))
    for sl in _chunks(len(points), len(tris)):
        a = tris[None, :, 0] - points[sl, None]
        b = tris[None, :, 1] - points[sl, None]
        c = tris[None, :, 2] - points[sl, None]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = _dot(a, np.cross(b, c))
        den = la * lb * lc + _dot(a, b) * lc + _dot(a, c) * lb + _dot(b, c) * la
        out[sl] = np.arctan2(num, den).sum(axis=1) / (2.0 * math.pi)
    return out


def _ray_first_hit(origins: np.ndarray, dirs: np.ndarray, tris: np.ndarray, t_min: float) -> np.ndarray:
    """Distance along unit ``dirs`` from ``origins`` to the first triangle hit beyond ``t_min`` (inf if none)."""
    out = np.full(len(origins), np.inf)
    a = tris[None, :, 0]
    e1, e2 = tris[None, :, 1] - a, tris[None, :, 2] - a
    with np.errstate(divide="ignore", invalid="ignore"):
        for sl in _chunks(len(origins), len(tris)):
            o, d = origins[sl, None], dirs[sl, None]
            pv = np.cross(d, e2)
            det = _dot(e1, pv)
            inv = 1.0 / det
            tv = o - a
            u = _dot(tv, pv) * inv
            qv = np.cross(tv, e1)
            v = _dot(d, qv) * inv
            t = _dot(e2, qv) * inv
            eps = 1e-9
            hit = (np.abs(det) > 1e-18) & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > t_min)
            out[sl] = np.where(hit, t, np.inf).min(axis=1)
    return out


# ----------------------------------------------------------------------------------------------
# RigidShape
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RigidShape:
    """A rigid object: body-frame mesh, mass and principal moments (SI).

    ``mesh`` is in the body frame (centre of mass at the origin, principal axes along x, y, z in
    ascending order of moment; see the module docstring) and has ``mesh.density`` set so that
    ``mesh.mass == mass_kg``. Treat it as read-only: shapes from :func:`get` are shared (cached).
    """

    name: str
    mesh: trimesh.Trimesh
    mass_kg: float
    inertia_kg_m2: np.ndarray  # (3,) principal moments about the centre of mass, ascending
    _clumps: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def volume_m3(self) -> float:
        return float(self.mesh.volume)

    @property
    def density_kg_m3(self) -> float:
        return self.mass_kg / self.volume_m3

    @property
    def bounding_radius_m(self) -> float:
        """Largest distance of a vertex from the centre of mass, m."""
        return float(np.linalg.norm(self.mesh.vertices, axis=1).max())

    @property
    def extents_m(self) -> np.ndarray:
        """Axis-aligned size (3,) of the body-frame mesh, m."""
        return np.asarray(self.mesh.extents, dtype=np.float64).copy()

    def clump(self, sphere_radius_m: float, spacing_m: float) -> np.ndarray:
        """Centres (S, 3), body frame, of spheres of radius ``sphere_radius_m`` approximating the solid.

        ``spacing_m`` (at most ``2 × sphere_radius_m``) is the sphere spacing along the surface.
        Deterministic (no random numbers); ``r`` = radius, ``s`` = spacing below.

        1. Surface samples. Candidates: a square grid of pitch ``s/5`` on every face, plus points
           ``s/5`` apart on sharp edges (dihedral angle > 20°) and their vertices. Farthest-point
           sampling picks first the sharp corners, then along the sharp edges, then over the faces,
           until every candidate is within ``s/√3`` of a pick (the covering radius of a hexagonal
           lattice of pitch ``s``): picks are at least ``s/√3`` apart, about ``s`` on average.
        2. Inset. A pick ``p`` with outward normal ``n`` (the face's; the bisector on an edge, the
           vertex normal at a corner) gives the centre ``p − t n`` with ``t = min(r, h/2)``, ``h``
           the thickness of the solid along ``−n`` (a ray cast). Where the solid is at least
           ``2r`` thick the sphere is tangent to the surface from inside; in a part thinner than
           ``2r`` (the screwdriver's shaft, the knife's blade) the centre stays on the mid-surface
           and the sphere pokes out by ``r − h/2``: the part is kept, thickened to ``2r``, rather
           than lost. No centre is ever outside the mesh.
        3. Edges and corners. A centre closer than ``r`` to a face other than its own (near a
           convex edge or corner, or a concave edge) is moved by the least move that puts it
           ``r`` from every such face (linearised, a few iterations), but never more than
           ``r + 0.3 s`` from its sample and only while that makes it deeper. So faces are
           matched exactly and convex edges are rounded: the clump lies min(0.41 r, 0.3 s) inside
           a right-angled edge and 0.3 s inside a cube corner, while (at ``s = r``) spheres poke
           out of the faces by ~0.08 r along such edges and ~0.25 r at corners. Thin wedges
           (the star's tips) are pushed in only that far, so they keep spheres near the tip.
        4. A centre within ``s/2`` of an earlier one that is about as close to its sample
           (within ``s/4``) is dropped.

        What a contact model gets (checked on all 13 objects at r = s = 4 mm and 5 mm): every
        point of the mesh surface is within ``r + s/2`` of a centre, and every sphere overlaps a
        neighbour (``s <= 2r``), so no bead can pass between spheres; away from sharp edges and
        thin parts the clump's surface lies within about ``s²/(6r)`` (< 0.3 r at ``s = r``) of
        the mesh. Cost: brute-force numpy queries, 0.5–5 s for these meshes (≤ 2,240 faces) at
        ``s = r = 4 mm``, growing with faces × spheres. Cached per (radius, spacing) on the
        shape; a copy is returned.
        """
        r, s = sphere_radius_m, spacing_m
        for nm, v in (("sphere_radius_m", r), ("spacing_m", s)):
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{nm} = {v!r} is out of range: allowed a finite number > 0 (m)")
        if s > 2.0 * r:
            raise ConfigError(
                f"spacing_m = {s!r} is out of range: allowed (0, 2 × sphere_radius_m = {2 * r:g}] m "
                "(wider spacing leaves gaps between neighbouring spheres)"
            )
        if r >= self.bounding_radius_m:
            raise ConfigError(
                f"sphere_radius_m = {r!r} is out of range: allowed (0, {self.bounding_radius_m:.4g}) m "
                f"(the bounding radius of {self.name}; parts thinner than 2 × radius get thickened)"
            )
        key = (float(r), float(s))
        if key not in self._clumps:
            centres = _clump(self.mesh, float(r), float(s))
            centres.setflags(write=False)
            self._clumps[key] = centres
        return self._clumps[key].copy()


def _surface_candidates(tris: np.ndarray, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """Points of a square grid of pitch <= ``pitch`` laid on every face (in the face's own frame,
    along its longest edge, cell-centred) and their face ids; a face too small for a grid point
    gets its centroid. Every point of a face is within about ``pitch`` of a candidate."""
    pts, fids = [], []
    for f, (p0, p1, p2) in enumerate(tris):
        lengths = [np.linalg.norm(p1 - p0), np.linalg.norm(p2 - p1), np.linalg.norm(p0 - p2)]
        k = int(np.argmax(lengths))
        a, b, c = [(p0, p1, p2), (p1, p2, p0), (p2, p0, p1)][k]  # a→b is the longest edge
        length = lengths[k]
        eu = (b - a) / length
        cu = float((c - a) @ eu)
        ev = (c - a) - cu * eu
        cv = float(np.linalg.norm(ev))
        if cv <= 0.0:
            continue
        ev /= cv
        nu, nv = int(math.ceil(length / pitch)), int(math.ceil(cv / pitch))
        u = (np.arange(nu) + 0.5) * (length / nu)
        v = (np.arange(nv) + 0.5) * (cv / nv)
        uu, vv = np.meshgrid(u, v, indexing="ij")
        uu, vv = uu.ravel(), vv.ravel()
        with np.errstate(divide="ignore", invalid="ignore"):
            lim = np.where(uu <= cu, cv * uu / cu if cu > 0 else cv,
                           cv * (length - uu) / (length - cu) if cu < length else cv)
        inside = vv <= lim
        if not inside.any():
            pts.append(((p0 + p1 + p2) / 3.0)[None])
            fids.append(np.array([f]))
            continue
        pts.append(a + uu[inside, None] * eu + vv[inside, None] * ev)
        fids.append(np.full(int(inside.sum()), f))
    return np.concatenate(pts), np.concatenate(fids)


def _farthest_point_sampling(points: np.ndarray, cover: float, seeds=None) -> np.ndarray:
    """Indices picked by farthest-point sampling until every point lies within ``cover`` of a pick.

    Starts from ``seeds`` (indices, kept in order) or else from the lexicographically smallest
    point; ties go to the lower index. A max-heap with lazy deletion and a uniform grid (cell
    ``cover``) keep it near O(N log N).
    """
    import heapq

    n = len(points)
    if seeds is None or len(seeds) == 0:
        seeds = [int(np.lexsort((points[:, 2], points[:, 1], points[:, 0]))[0])]
    seeds = [int(i) for i in seeds]
    ijk = np.floor((points - points.min(axis=0)) / cover).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    code = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    order = np.argsort(code, kind="stable")
    uniq, start, count = np.unique(code[order], return_index=True, return_counts=True)
    dist = np.full(n, np.inf)
    for sl in _chunks(len(seeds), n, budget=1 << 22):
        block = points[seeds[sl], None, :] - points[None, :, :]
        np.minimum(dist, np.sqrt(_dot(block, block)).min(axis=0), out=dist)
    heap = list(zip((-dist).tolist(), range(n)))
    heapq.heapify(heap)
    picks = list(seeds)
    offsets: dict[int, np.ndarray] = {}
    while heap:
        neg, k = heapq.heappop(heap)
        if -neg != dist[k]:
            continue  # stale entry
        if dist[k] <= cover:
            break
        picks.append(k)
        m = int(math.ceil(dist[k] / cover))
        if (2 * m + 1) ** 3 >= len(uniq):
            idx = np.arange(n)
        else:
            if m not in offsets:
                g = np.arange(-m, m + 1)
                offsets[m] = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
            cells = ijk[k] + offsets[m]
            cells = cells[np.all((cells >= 0) & (cells < dims), axis=1)]
            codes = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
            pos = np.minimum(np.searchsorted(uniq, codes), len(uniq) - 1)
            pos = pos[uniq[pos] == codes]  # occupied cells only
            idx = np.concatenate([order[start[q] : start[q] + count[q]] for q in pos])
        d_new = np.linalg.norm(points[idx] - points[k], axis=1)
        upd = d_new < dist[idx]
        idx, d_new = idx[upd], d_new[upd]
        dist[idx] = d_new
        for i, d in zip(idx.tolist(), d_new.tolist()):
            heapq.heappush(heap, (-d, i))
    return np.asarray(picks)


def _sharp_features(mesh: trimesh.Trimesh, pitch: float, angle_deg: float = 20.0):
    """Points on sharp edges (dihedral > ``angle_deg``), at most ``pitch`` apart, with their
    bisector normals, and the indices among them of corners (a sharp-edge end, three or more
    sharp edges, or two meeting at more than 30°)."""
    angles = np.asarray(mesh.face_adjacency_angles)
    sharp = angles > math.radians(angle_deg)
    if not sharp.any():
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    fn = np.asarray(mesh.face_normals, dtype=np.float64)
    edges = np.asarray(mesh.face_adjacency_edges)[sharp]
    pairs = np.asarray(mesh.face_adjacency)[sharp]
    bis = fn[pairs[:, 0]] + fn[pairs[:, 1]]
    bis /= np.maximum(np.linalg.norm(bis, axis=1), 1e-300)[:, None]
    pts, nrm = [], []
    for (i, j), nb in zip(edges, bis):
        a, b = verts[i], verts[j]
        k = max(1, int(math.ceil(np.linalg.norm(b - a) / pitch)))
        t = np.arange(1, k)[:, None] / k  # interior points; vertices are added once below
        pts.append(a + t * (b - a))
        nrm.append(np.repeat(nb[None], len(t), axis=0))
    # vertices on sharp edges; corners: not exactly two sharp edges, or two meeting at > 30°
    flat_e = edges.ravel()
    order = np.argsort(flat_e, kind="stable")
    vids, first, counts = np.unique(flat_e[order], return_index=True, return_counts=True)
    corner = counts != 2
    two = np.nonzero(counts == 2)[0]
    if len(two):
        slots = order[np.stack([first[two], first[two] + 1], axis=1)]  # positions in edges.ravel()
        other = edges.ravel()[slots ^ 1]  # the far end of each of the two edges
        d1 = verts[other[:, 0]] - verts[vids[two]]
        d2 = verts[vids[two]] - verts[other[:, 1]]
        cosang = np.einsum("ij,ij->i", d1, d2) / np.maximum(np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1),
                                                            1e-300)
        corner[two] = cosang < math.cos(math.radians(30.0))
    vpts = verts[vids]
    vn = np.asarray(mesh.vertex_normals, dtype=np.float64)[vids]
    all_pts = np.concatenate([vpts] + pts)
    all_nrm = np.concatenate([vn] + nrm)
    return all_pts, all_nrm, np.nonzero(corner)[0]


def _closest_all(points: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest point on every triangle (Q, F, 3) and its distance (Q, F) for each query point."""
    qs, ds = [], []
    for sl in _chunks(len(points), len(tris), budget=1 << 17):
        q = _closest_per_triangle(points[sl, None, :], tris)
        qs.append(q)
        ds.append(np.linalg.norm(q - points[sl, None, :], axis=-1))
    return np.concatenate(qs), np.concatenate(ds)


def _plane_groups(tris: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Group id per face: faces on the same plane (normal and offset equal to ~1e-7) share one."""
    scale = max(float(np.abs(tris).max()), 1e-300)
    offset = np.einsum("ij,ij->i", normals, tris[:, 0]) / scale
    key = np.round(np.column_stack([normals, offset]) * 1e7).astype(np.int64)
    _, inverse = np.unique(key, axis=0, return_inverse=True)
    return inverse.ravel()


def _signed_depth(points: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance to the surface (> 0 inside, < 0 outside) and the closest surface point."""
    q, d = _closest_point(points, tris)
    inside = _winding_number(points, tris) > 0.5
    return np.where(inside, d, -d), q


def _push_moves(c: np.ndarray, tris: np.ndarray, normals: np.ndarray, group: np.ndarray, r: float) -> np.ndarray:
    """Least-norm moves (Q, 3) putting each centre ``r`` from every face closer than ``r`` (linearised).

    One constraint per plane (coplanar triangles act as one face) whose closest point is the foot
    of the perpendicular, plus the closest surface point itself when it lies on an edge or vertex
    (a concave one: at a convex feature the foot on an adjacent face is closer).
    """
    q_all, d_all = _closest_all(c, tris)
    g_order = np.argsort(group, kind="stable")
    g_start = np.r_[0, np.nonzero(np.diff(group[g_order]))[0] + 1]
    g_end = np.r_[g_start[1:], len(g_order)]
    d_sorted = d_all[:, g_order]
    g_min = np.minimum.reduceat(d_sorted, g_start, axis=1)
    plane_all = np.einsum("fk,fk->f", normals, tris[:, 0])[None, :] - c @ normals.T  # > 0: inside
    on_face = np.abs(d_all - plane_all) <= 1e-9 * r + 1e-6 * d_all
    moves = np.zeros((len(c), 3))
    for i in range(len(c)):
        rows, rhs = [], []
        for gi in np.nonzero(g_min[i] < r)[0]:
            f = g_order[g_start[gi] + int(np.argmin(d_sorted[i, g_start[gi] : g_end[gi]]))]
            if on_face[i, f]:
                rows.append(-normals[f])
                rhs.append(r - d_all[i, f])
        f = int(np.argmin(d_all[i]))
        if d_all[i, f] < r and d_all[i, f] > 1e-12 * r and not on_face[i, f]:
            rows.append((c[i] - q_all[i, f]) / d_all[i, f])
            rhs.append(r - d_all[i, f])
        if rows:
            moves[i] = np.linalg.lstsq(np.asarray(rows), np.asarray(rhs), rcond=None)[0]
    return moves


def _clump(mesh: trimesh.Trimesh, r: float, s: float) -> np.ndarray:
    tris = np.asarray(mesh.triangles, dtype=np.float64)
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    cover = s / math.sqrt(3.0)
    e_pts, e_nrm, corners = _sharp_features(mesh, s / 5.0)
    cand, fid = _surface_candidates(tris, s / 5.0)
    cand = np.concatenate([e_pts, cand])
    cand_n = np.concatenate([e_nrm, normals[fid]])
    seeds = None
    if len(e_pts):  # sharp corners first, then the sharp edges, then the faces
        seeds = _farthest_point_sampling(e_pts, cover, seeds=corners if len(corners) else None)
    pick = _farthest_point_sampling(cand, cover, seeds=seeds)
    p, n = cand[pick], cand_n[pick]
    # 2. inset by min(r, half the thickness along -n)
    thick = _ray_first_hit(p, -n, tris, t_min=1e-6 * r)
    c = p - np.minimum(r, 0.5 * thick)[:, None] * n
    depth, _ = _signed_depth(c, tris)
    # 3. push centres shallower than r away from the faces closer than r (linearised: the
    #    least-norm move that puts each of them r away), never farther than `reach` from the
    #    sample, and only if the centre gets deeper
    reach = r + 0.3 * s
    group = _plane_groups(tris, normals)
    for _ in range(6):
        todo = np.nonzero((depth > 0) & (depth < r * (1.0 - 1e-2)))[0]
        if len(todo) == 0:
            break
        moves = np.zeros((len(todo), 3))
        for sl in _chunks(len(todo), len(tris), budget=1 << 17):
            moves[sl] = _push_moves(c[todo[sl]], tris, normals, group, r)
        improved = np.zeros(len(todo), dtype=bool)
        for frac in (1.0, 0.5, 0.25):
            rest = np.nonzero(~improved & np.any(moves != 0, axis=1))[0]
            if len(rest) == 0:
                break
            idx = todo[rest]
            trial = c[idx] + frac * moves[rest]
            off = trial - p[idx]
            far = np.linalg.norm(off, axis=1)
            trial = np.where((far > reach)[:, None], p[idx] + off * (reach / np.maximum(far, 1e-300))[:, None], trial)
            d_new, _ = _signed_depth(trial, tris)
            better = d_new > depth[idx] + 1e-9 * r
            c[idx[better]], depth[idx[better]] = trial[better], d_new[better]
            improved[rest[better]] = True
        if not improved.any():
            break
    inside = depth > 0  # a centre outside the solid would be a ray-cast failure; never keep one
    c, p = c[inside], p[inside]
    # 4. drop a centre within spacing/2 of an earlier kept one if that one is about as close to
    #    the drop's own surface sample (so no surface is uncovered by dropping it)
    own = np.linalg.norm(p - c, axis=1)
    keep: list[int] = []
    cell = 0.5 * s
    grid: dict[tuple[int, int, int], list[int]] = {}
    keys = np.floor(c / cell).astype(np.int64)
    for i in range(len(c)):
        kx, ky, kz = (int(v) for v in keys[i])
        near = [
            j
            for dx in (-1, 0, 1)
            for dy in (-1, 0, 1)
            for dz in (-1, 0, 1)
            for j in grid.get((kx + dx, ky + dy, kz + dz), ())
        ]
        if near:
            cj = c[near]
            close = np.linalg.norm(cj - c[i], axis=1) < 0.5 * s
            covers = np.linalg.norm(cj - p[i], axis=1) <= own[i] + 0.25 * s
            if np.any(close & covers):
                continue
        keep.append(i)
        grid.setdefault((kx, ky, kz), []).append(i)
    return np.ascontiguousarray(c[keep])


# ----------------------------------------------------------------------------------------------
# Mass properties and the body frame
# ----------------------------------------------------------------------------------------------


def _principal_frame(inertia: np.ndarray) -> np.ndarray:
    """Rotation R (columns = body axes in the input frame) diagonalising ``inertia``; see module docstring."""
    w, v = np.linalg.eigh(inertia)
    scale = max(float(np.abs(w).max()), 1e-300)
    groups: list[list[int]] = [[0]]
    for i in (1, 2):
        if w[i] - w[groups[-1][0]] <= 1e-6 * scale:
            groups[-1].append(i)
        else:
            groups.append([i])
    axes = []
    for g in groups:
        if len(g) == 1:
            a = v[:, g[0]].copy()
            k = int(np.argmax(np.round(np.abs(a), 9)))
            axes.append(a if a[k] > 0 else -a)
            continue
        basis = v[:, g]
        proj = basis @ basis.T  # projector onto the degenerate subspace; columns = projected axes
        norms = np.linalg.norm(proj, axis=0)
        chosen: list[tuple[int, np.ndarray]] = []
        for j in sorted(range(3), key=lambda j: (-round(float(norms[j]), 9), j)):
            u = proj[:, j].copy()
            for _, e in chosen:
                u -= (u @ e) * e
            if np.linalg.norm(u) > 1e-6:
                chosen.append((j, u / np.linalg.norm(u)))
            if len(chosen) == len(g):
                break
        chosen.sort(key=lambda je: je[0])
        for j, u in chosen:
            axes.append(u if u[j] >= 0 else -u)
    rot = np.column_stack(axes)
    if np.linalg.det(rot) < 0:
        rot[:, 2] *= -1.0
    return rot


def _make_shape(name: str, mesh: trimesh.Trimesh, mass_kg: float) -> RigidShape:
    """Move ``mesh`` (watertight, outward) to its centre-of-mass principal frame and wrap it."""
    props = trimesh.triangles.mass_properties(np.asarray(mesh.triangles, dtype=np.float64), density=1.0)
    volume = float(props["volume"])
    com = np.asarray(props["center_mass"], dtype=np.float64)
    inertia = np.asarray(props["inertia"], dtype=np.float64) * (mass_kg / volume)
    rot = _principal_frame(inertia)
    verts = (np.asarray(mesh.vertices, dtype=np.float64) - com) @ rot
    body = trimesh.Trimesh(vertices=verts, faces=np.asarray(mesh.faces), process=False)
    body.density = mass_kg / volume
    principal = np.diag(rot.T @ inertia @ rot).copy()
    principal.setflags(write=False)
    return RigidShape(name=name, mesh=body, mass_kg=float(mass_kg), inertia_kg_m2=principal)


@functools.lru_cache(maxsize=None)
def _get_cached(name: str) -> RigidShape:
    builder, mass = SPEC[name]
    return _make_shape(name, builder(), mass)


def get(name: str) -> RigidShape:
    """The named object: one of :data:`ALL_OBJECTS` (built once and cached) or a :func:`register`-ed one."""
    if isinstance(name, str):
        if name in SPEC:
            return _get_cached(name)
        if name in _REGISTRY:
            return _REGISTRY[name]
    raise ConfigError(f"object = {name!r} is out of range: allowed {allowed_names()}")


# ----------------------------------------------------------------------------------------------
# The registry of user objects
# ----------------------------------------------------------------------------------------------

_REGISTRY: dict[str, RigidShape] = {}  # name -> shape, in registration order (this process only)
_HASH_GRID_M = 1e-9  # vertices are hashed on a 1 nm grid (far below the engine's float32 resolution)


def names() -> tuple[str, ...]:
    """Every name :func:`get` accepts: :data:`ALL_OBJECTS`, then the registered ones in order."""
    return ALL_OBJECTS + tuple(_REGISTRY)


def registered() -> tuple[str, ...]:
    """The names of the registered (user) objects, in registration order."""
    return tuple(_REGISTRY)


def is_builtin(name) -> bool:
    """Whether ``name`` is one of the 13 built-in objects (:data:`ALL_OBJECTS`)."""
    return isinstance(name, str) and name in SPEC


def allowed_names() -> str:
    """The accepted object names as error messages list them."""
    extra = f"; registered: {', '.join(_REGISTRY)}" if _REGISTRY else " (or a name given to geodem.shapes.register)"
    return f"one of {', '.join(ALL_OBJECTS)}{extra}"


def shape_hash(shape: RigidShape) -> str:
    """16 hex digits of SHA-256 over a shape's body-frame geometry (vertices on a 1 nm grid, faces)
    and its mass (12 significant digits): equal for the same mesh and mass, different for another
    mesh or mass. The name is not part of it."""
    if not isinstance(shape, RigidShape):
        raise ConfigError(f"shape = {type(shape).__name__} is out of range: allowed a geodem.shapes.RigidShape")
    verts = np.round(np.asarray(shape.mesh.vertices, dtype=np.float64) / _HASH_GRID_M).astype("<i8")
    faces = np.asarray(shape.mesh.faces).astype("<i8")
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(verts).tobytes())
    h.update(np.ascontiguousarray(faces).tobytes())
    h.update(f"{float(shape.mass_kg):.12g}".encode())
    return h.hexdigest()[:16]


def register(name: str, shape: RigidShape, field: str = "name") -> RigidShape:
    """Make ``shape`` (a :class:`RigidShape`, e.g. from :func:`from_mesh`) the object ``name`` in this
    process; returns the registered shape (named ``name``: a renamed copy sharing the mesh if
    ``shape.name`` differs). Registering the same geometry and mass again under a name is a no-op
    (the first registration is kept). A built-in name, a name already registered with another
    mesh or mass, or a bad name raise :class:`ConfigError` naming ``field``."""
    if not isinstance(name, str) or not name.strip() or name != name.strip() or "," in name:
        raise ConfigError(f"{field} = {name!r} is out of range: allowed a non-empty name without commas or "
                          "surrounding spaces")
    if not isinstance(shape, RigidShape):
        raise ConfigError(f"{field}: shape = {type(shape).__name__} is out of range: allowed a "
                          "geodem.shapes.RigidShape (e.g. from geodem.shapes.from_mesh)")
    if name in SPEC:
        raise ConfigError(f"{field} = {name!r} is a built-in object: allowed a name other than "
                          f"{', '.join(ALL_OBJECTS)} for a user object")
    old = _REGISTRY.get(name)
    if old is not None:
        if old is shape or shape_hash(old) == shape_hash(shape):
            return old
        raise ConfigError(f"{field} = {name!r} is already registered with another mesh or mass "
                          f"({old.mass_kg:g} kg, hash {shape_hash(old)}; this one {shape.mass_kg:g} kg, hash "
                          f"{shape_hash(shape)}): allowed a new name, or geodem.shapes.unregister({name!r}) first")
    if shape.name != name:
        shape = RigidShape(name=name, mesh=shape.mesh, mass_kg=shape.mass_kg, inertia_kg_m2=shape.inertia_kg_m2)
    _REGISTRY[name] = shape
    return shape


def unregister(name: str) -> None:
    """Forget the registered object ``name`` (scenes built with it keep their own copy)."""
    if name not in _REGISTRY:
        raise ConfigError(f"name = {name!r} is out of range: allowed a registered object "
                          f"({', '.join(_REGISTRY) or 'none registered'})")
    del _REGISTRY[name]


# ----------------------------------------------------------------------------------------------
# User meshes
# ----------------------------------------------------------------------------------------------


def from_mesh(mesh_or_path, mass: float | None = None, density: float | None = None,
              name: str | None = None) -> RigidShape:
    """A :class:`RigidShape` from a ``trimesh.Trimesh`` or a mesh file (STL, OBJ, PLY, …).

    Units: the mesh must be in **metres**. A mesh larger than 2 m or smaller than 5 mm overall is
    refused with a :class:`ConfigError` that suggests a scale (CAD files are often in mm:
    ``mesh.apply_scale(0.001)``).

    Give exactly one of ``mass`` (kg) or ``density`` (kg/m³); density is uniform. Volume, centre of
    mass and inertia come from trimesh's mass properties of the closed surface; the returned mesh
    is a copy moved to the centre-of-mass principal frame (the input is not modified).

    Checks and repairs: vertices are merged and degenerate or duplicate faces dropped (a warning
    says how many); a mesh that is still not watertight is a :class:`ConfigError` (its volume and
    inertia would be meaningless); inconsistent face winding is repaired with
    ``trimesh.repair.fix_winding`` and an inside-out mesh (negative volume) is inverted, each with a
    ``UserWarning``; a zero-volume mesh is an error.
    """
    if (mass is None) == (density is None):
        field_name = "mass" if mass is not None else "mass/density"
        raise ConfigError(
            f"{field_name}: give exactly one of mass (kg) or density (kg/m³); got mass={mass!r}, density={density!r}"
        )
    for nm, v in (("mass", mass), ("density", density)):
        if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                  and v > 0):
            raise ConfigError(f"{nm} = {v!r} is out of range: allowed a finite number > 0 "
                              f"({'kg' if nm == 'mass' else 'kg/m³'})")

    if isinstance(mesh_or_path, trimesh.Trimesh):
        src = mesh_or_path
        default_name = "mesh"
    elif isinstance(mesh_or_path, (str, os.PathLike)):
        path = os.fspath(mesh_or_path)
        if not os.path.isfile(path):
            raise ConfigError(f"mesh = {path!r} is out of range: allowed an existing mesh file (STL, OBJ, PLY) "
                              f"or a trimesh.Trimesh")
        try:
            src = trimesh.load(path, force="mesh")
        except Exception as exc:  # trimesh raises many kinds for unreadable files
            raise ConfigError(f"mesh = {path!r} could not be read as a triangle mesh: {exc}") from exc
        if not isinstance(src, trimesh.Trimesh):
            raise ConfigError(f"mesh = {path!r} did not load as a single triangle mesh (got {type(src).__name__})")
        default_name = os.path.splitext(os.path.basename(path))[0]
    else:
        raise ConfigError(f"mesh = {type(mesh_or_path).__name__} is out of range: "
                          f"allowed a trimesh.Trimesh or a path to a mesh file")
    label = name if name is not None else default_name

    if len(src.faces) == 0:
        raise ConfigError(f"mesh {label!r} has no faces: allowed a closed (watertight) triangle mesh")
    mesh = trimesh.Trimesh(vertices=np.asarray(src.vertices, dtype=np.float64), faces=np.asarray(src.faces),
                           process=True)
    if not np.all(np.isfinite(mesh.vertices)):
        raise ConfigError(f"mesh {label!r} has non-finite vertex coordinates")
    n0 = len(mesh.faces)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) < n0:
        warnings.warn(f"mesh {label!r}: dropped {n0 - len(mesh.faces)} degenerate or duplicate faces", stacklevel=2)
    if len(mesh.faces) < 4:
        raise ConfigError(f"mesh {label!r} is degenerate ({len(mesh.faces)} non-degenerate faces): "
                          f"allowed a closed solid")

    size = float(np.max(mesh.extents))
    if size > _MAX_SIZE_M or size < _MIN_SIZE_M:
        hint = ""
        for factor, unit in ((0.001, "mm"), (0.01, "cm"), (0.0254, "inch")):
            if _MIN_SIZE_M <= size * factor <= 0.5:
                hint = f"; if it is in {unit}, scale it by {factor:g} (mesh.apply_scale({factor:g})) first"
                break
        raise ConfigError(
            f"mesh {label!r} is {size:.4g} m across: allowed [{_MIN_SIZE_M:g}, {_MAX_SIZE_M:g}] m "
            f"(meshes must be in metres){hint}"
        )

    if not mesh.is_watertight:
        edges = mesh.edges_sorted
        _, counts = np.unique(edges, axis=0, return_counts=True)
        open_edges = int(np.sum(counts == 1))
        raise ConfigError(
            f"mesh {label!r} is not watertight ({open_edges} open edges, {int(np.sum(counts > 2))} edges with more "
            "than two faces): allowed a closed surface; its volume and inertia would be wrong. "
            "Close the holes first (e.g. trimesh.repair.fill_holes, or a mesh tool)"
        )
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        if not mesh.is_winding_consistent:
            raise ConfigError(f"mesh {label!r} has face winding that cannot be made consistent (non-orientable?)")
        warnings.warn(f"mesh {label!r}: inconsistent face winding repaired (trimesh.repair.fix_winding)", stacklevel=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        volume = float(mesh.volume)
    box_volume = float(np.prod(mesh.extents))
    if not math.isfinite(volume) or abs(volume) <= 1e-6 * box_volume:
        raise ConfigError(f"mesh {label!r} has zero volume ({volume:.3g} m³): allowed a solid with volume > 0")
    if volume < 0:
        mesh.invert()
        warnings.warn(f"mesh {label!r} was inside out (negative volume); faces inverted", stacklevel=2)
        volume = -volume
    m = float(mass) if mass is not None else float(density) * volume
    return _make_shape(label, mesh, m)


# ----------------------------------------------------------------------------------------------
# Resting pose
# ----------------------------------------------------------------------------------------------


def resting_orientation(shape: RigidShape) -> np.ndarray:
    """Quaternion (w, x, y, z) that turns the body frame into the shape's most stable pose on a floor.

    "Most stable" is the pose with the lowest centre of mass: the object lies on the face of its
    convex hull closest to the centre of mass (that face is always statically stable, since the
    foot of the perpendicular lies in it). Ties (symmetric shapes) go to the face whose normal is
    closest to −z, then −y, then −x of the body frame, so a shape that already lies on its −z face
    gets the identity. The rotation is the shortest one taking that normal to world −z.
    """
    hull = shape.mesh.convex_hull
    normals = np.asarray(hull.face_normals, dtype=np.float64)
    dist = np.einsum("ij,ij->i", normals, np.asarray(hull.triangles, dtype=np.float64)[:, 0])
    tol = 1e-7 * shape.bounding_radius_m
    cand = np.nonzero(dist <= dist.min() + tol)[0]
    return _face_down(_first_by_normal(normals, cand))


def largest_face_orientation(shape: RigidShape) -> np.ndarray:
    """Quaternion (w, x, y, z) that stands the shape on the largest flat face of its convex hull, as a
    person sets an object down (a can on its end, a box on its broadest side). Ties go as in
    :func:`resting_orientation`; a hull without a flat face of at least 5 % of its area (a ball)
    falls back to :func:`resting_orientation`. The face is statically stable where the foot of the
    perpendicular from the centre of mass lies in it (true for the convex shapes here)."""
    hull = shape.mesh.convex_hull
    area = np.asarray(hull.facets_area, dtype=np.float64)
    if area.size == 0 or area.max() < 0.05 * hull.area:
        return resting_orientation(shape)
    cand = np.nonzero(area >= area.max() * (1.0 - 1e-6))[0]
    return _face_down(_first_by_normal(np.asarray(hull.facets_normal, dtype=np.float64), cand))


def _first_by_normal(normals: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """Of the tied faces ``cand``, the normal closest to −z, then −y, then −x of the body frame."""
    keys = np.round(normals[cand], 6)
    return normals[cand[np.lexsort((keys[:, 0], keys[:, 1], keys[:, 2]))[0]]]


def _face_down(n: np.ndarray) -> np.ndarray:
    """The shortest rotation taking the outward normal ``n`` (body frame) to world −z."""
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(n, down)
    s, c = np.linalg.norm(axis), float(n @ down)
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    return quat_from_axis_angle(axis, math.atan2(s, c))


def rest_height_m(shape: RigidShape, quat) -> float:
    """Height of the centre of mass above a floor the shape touches when turned by ``quat``, m."""
    return float(-quat_rotate(quat, shape.mesh.vertices)[:, 2].min())
