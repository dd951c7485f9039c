"""Column collapse: the standard test of a granular material's angle of repose.

A column of beads is poured into a thin cylinder tube standing on a rough floor (one layer of fixed
beads); once it has settled the tube is removed and the column spreads into a pile. The slope of the
pile's radial height profile is the angle of repose, printed on the last line:

    python examples/column_collapse.py                        # smooth spheres (no rolling resistance)
    python examples/column_collapse.py --rolling-friction 0.1

Spheres without rolling resistance roll far and leave a flat pile; rolling resistance (LIGGGHTS'
"cdt" model, which stands in for the beads' non-spherical shape) steepens it. Runs in a few minutes
on 2 CPU cores (``GEODEM_THREADS`` sets the threads).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import geodem
from geodem.config import CylinderWall


def floor_layer(radius_m: float, r: float, centre: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Bead centres of a rough floor: a square lattice of pitch 2.1 r at z = r over a disc, jittered
    sideways by up to 0.04 r (so that the free beads find no straight rows to roll along)."""
    pitch = 2.1 * r
    n = int(radius_m // pitch)
    g = np.arange(-n, n + 1) * pitch
    gx, gy = np.meshgrid(g, g)
    keep = np.hypot(gx, gy) <= radius_m
    pts = np.stack([gx[keep], gy[keep], np.full(keep.sum(), r)], axis=1)
    pts[:, :2] += rng.uniform(-0.04 * r, 0.04 * r, size=(len(pts), 2))  # neighbours stay apart
    return pts + [centre[0], centre[1], 0.0]


def column(count: int, tube_radius_m: float, r: float, z0: float, centre: np.ndarray,
           rng: np.random.Generator) -> np.ndarray:
    """``count`` bead centres on a loose cubic lattice inside the tube, from height z0 up, jittered."""
    pitch = 2.0 * r + 0.1 * r
    n = int((tube_radius_m - r) // pitch)
    g = np.arange(-n, n + 1) * pitch
    gx, gy = np.meshgrid(g, g)
    keep = np.hypot(gx, gy) <= tube_radius_m - r - 0.05 * r
    layer = np.stack([gx[keep], gy[keep]], axis=1)
    layers = -(-count // len(layer))
    pts = np.concatenate([np.column_stack([layer, np.full(len(layer), z0 + k * pitch)]) for k in range(layers)])[:count]
    pts += rng.uniform(-0.04 * r, 0.04 * r, size=pts.shape)
    return pts + [centre[0], centre[1], 0.0]


def repose_angle(x: np.ndarray, r: float, centre: np.ndarray) -> tuple[float, np.ndarray]:
    """The angle (deg) of the pile's flank: its surface height (the mean of the top three beads of
    each radial bin, 4 r wide, out to where 98 % of the beads lie; stray beads that rolled away are
    left out) against the distance from the axis, fitted by a line where the surface lies between
    15 % and 85 % of the pile's height. Returns the angle and the profile (bin centre m, height m)."""
    rho = np.hypot(x[:, 0] - centre[0], x[:, 1] - centre[1])
    edges = np.arange(0.0, np.quantile(rho, 0.98) + 4 * r, 4 * r)
    mids, tops = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (rho >= lo) & (rho < hi)
        if sel.sum() >= 3:
            mids.append(0.5 * (lo + hi))
            tops.append(np.sort(x[sel, 2])[-3:].mean() + r)  # the mean of its top three beads
    mids, tops = np.array(mids), np.array(tops)
    base = 2.0 * r  # the floor layer's top
    h = tops - base
    flank = (h > 0.15 * h.max()) & (h < 0.85 * h.max())
    if flank.sum() < 2:
        return 0.0, np.stack([mids, tops], axis=1)
    slope = np.polyfit(mids[flank], h[flank], 1)[0]
    return math.degrees(math.atan(max(0.0, -slope))), np.stack([mids, tops], axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rolling-friction", type=float, default=0.0, help="beads' rolling resistance coefficient")
    ap.add_argument("--beads", type=int, default=2500, help="beads in the column")
    ap.add_argument("--bead-radius", type=float, default=0.004, help="bead radius, m")
    ap.add_argument("--tube-radius", type=float, default=0.07, help="tube radius, m")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if not args.rolling_friction >= 0:
        ap.error(f"--rolling-friction = {args.rolling_friction} is out of range: allowed >= 0")

    r = args.bead_radius
    box = 0.48  # footprint, m: the pile spreads to ~3-4 tube radii
    centre = np.array([0.5 * box, 0.5 * box])
    rng = np.random.default_rng(args.seed)
    floor = floor_layer(0.5 * box - 2 * r, r, centre, rng)
    col = column(args.beads, args.tube_radius, r, 3.2 * r, centre, rng)
    height = col[:, 2].max() + 2 * r
    # the beads, the floor plane beyond the rough floor and the tube all of one material
    bead = geodem.MaterialConfig(rolling_friction=args.rolling_friction, sliding_friction=0.5)
    cfg = geodem.SceneConfig(
        bead=bead,
        wall=bead,
        bed=geodem.BedConfig(bead_radius_m=r, count=len(floor) + len(col), container_x_m=box, container_y_m=box,
                             container_height_m=height, walls=False, fixed_beads=True,
                             cylinders=(CylinderWall(centre[0], centre[1], args.tube_radius, bottom_m=1.5 * r),)),
        sim=geodem.SimConfig(dt_s=8e-5, seed=args.seed),
    )
    geodem.init()
    sc = geodem.Scene(cfg, progress=False)
    sc.set_beads([0], np.concatenate([floor, col]))
    sc.set_fixed_beads([0], np.arange(cfg.bed.count) < len(floor))
    print(f"{len(col)} beads of r = {r * 1e3:g} mm in a tube of r = {args.tube_radius * 1e3:g} mm on a rough floor "
          f"of {len(floor)} fixed beads; rolling friction {args.rolling_friction:g}")
    free = np.arange(cfg.bed.count) >= len(floor)
    sc.settle(0.8, ke_per_bead_j=1e-8, desc="filling the tube")
    x = sc.bead_positions()[0][free].astype(np.float64)
    print(f"column: {x[:, 2].max() + r:.3f} m high")
    sc.set_wall(0, False)
    sc.settle(2.0, ke_per_bead_j=1e-8, desc="collapse")
    x = sc.bead_positions()[0][free].astype(np.float64)
    angle, profile = repose_angle(x, r, centre)
    print("radial profile, distance:height (m):  " + "  ".join(f"{p:.3f}:{h:.3f}" for p, h in profile))
    spread = np.quantile(np.hypot(*(x[:, :2] - centre).T), 0.98)
    print(f"pile: {x[:, 2].max() + r:.3f} m high, 98 % of the beads within {spread:.3f} m of the axis")
    print(f"angle of repose: {angle:.1f} deg")


if __name__ == "__main__":
    main()
