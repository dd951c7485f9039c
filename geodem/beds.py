"""Initial lattices, settling, and the on-disk bank of settled beds.

A bank holds ``bed.bank_size`` settled beds for one configuration as one ``.npz`` under
``$GEODEM_CACHE/beds`` (default ``~/.cache/geodem/beds``). Its file name is a hash of the bead and
wall materials, the bed, the physics settings of the simulation, the seed and
:data:`PHYSICS_VERSION` (with objects also the objects, the gripper's geometry, the pairs and the
layout, and for each user object the hash of its mesh and mass), so a change to any of them (or to
the physics code, which bumps the version) never restores a stale bed. Each banked bed keeps its
contact lists and tangential history, so a restored bed is exactly the settled state, not a
re-settling one.
"""

from __future__ import annotations

import os
from dataclasses import replace
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .config import BedConfig, SceneConfig, config_hash, lattice_shape, with_defaults

__all__ = ["PHYSICS_VERSION", "lattice_positions", "bead_radii", "near_points", "bed_seed", "cache_dir", "BedBank",
           "user_shape_hashes"]

# Bump whenever the contact law, the integrator or the bed construction changes (6: half contact
# lists, which sum each bead's forces to a different round-off).
PHYSICS_VERSION = 6


def lattice_positions(bed: BedConfig, rng: np.random.Generator, exclude=None) -> np.ndarray:
    """Initial bead centres (count, 3) in m: a jittered lattice, x fastest, then y, then z.

    Pitch 2r + gap, centred in the box footprint, first layer at z = r + gap; each coordinate gets
    U[−jitter, +jitter] drawn from ``rng`` for the whole lattice, then the first ``count`` sites are
    kept. For a full lattice this is exactly the anchors' ``make_scene.py`` recipe. ``exclude``
    (a function of site centres (M, 3) returning a bool mask) drops sites, e.g. those inside a
    buried object; layers are added on top until ``count`` sites remain.
    """
    nx, ny, nz = lattice_shape(bed)
    r = bed.bead_radius_m
    pitch = 2.0 * r + bed.lattice_gap_m
    x0 = 0.5 * (bed.container_x_m - (nx - 1) * pitch)
    y0 = 0.5 * (bed.container_y_m - (ny - 1) * pitch)
    z0 = r + bed.lattice_gap_m
    while True:
        k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
        pos = np.stack([x0 + i.ravel() * pitch, y0 + j.ravel() * pitch, z0 + k.ravel() * pitch], axis=1)
        pos += rng.uniform(-bed.lattice_jitter_m, bed.lattice_jitter_m, size=pos.shape)
        if exclude is not None:
            pos = pos[~exclude(pos)]
        if len(pos) >= bed.count:
            return pos[: bed.count]
        nz += 1
        rng = np.random.default_rng(rng.integers(2**63))  # a fresh stream for the taller lattice


def bead_radii(bed: BedConfig, seed: int, index: int) -> np.ndarray:
    """The bead radii (count,) in m of env/bed ``index`` of a run seeded with ``seed``: all
    ``bead_radius_m`` for a monodisperse bed; with ``bed.sizes`` fixed radii in their number
    fractions (counts rounded by largest remainder), in a random order, or uniform radii, drawn
    from a stream of their own (the lattice's draws are not changed)."""
    n = bed.count
    if bed.sizes is None:
        return np.full(n, bed.bead_radius_m)
    sz = bed.sizes
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(index), 0x512E5]))
    if sz.uniform:
        return rng.uniform(sz.radii_m[0], sz.radii_m[1], size=n)
    exact = np.asarray(sz.fractions, dtype=np.float64) * n
    counts = np.floor(exact).astype(np.int64)
    counts[np.argsort(-(exact - counts), kind="stable")[: n - counts.sum()]] += 1
    return rng.permutation(np.repeat(np.asarray(sz.radii_m, dtype=np.float64), counts))


def near_points(points: np.ndarray, centres: np.ndarray, distance: float) -> np.ndarray:
    """Mask of ``points`` (M, 3) within ``distance`` of any of ``centres`` (S, 3)."""
    mask = np.zeros(len(points), dtype=bool)
    for lo in range(0, len(centres), 256):
        c = centres[lo:lo + 256]
        d2 = ((points[:, None, :] - c[None, :, :]) ** 2).sum(-1)
        mask |= (d2 < distance * distance).any(axis=1)
    return mask


def bed_seed(seed: int, index: int) -> np.random.Generator:
    """The generator for bed/env ``index`` of a run seeded with ``seed`` (independent streams)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def cache_dir() -> Path:
    """Folder for cached beds: ``$GEODEM_CACHE/beds`` (default ``~/.cache/geodem/beds``)."""
    root = os.environ.get("GEODEM_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "geodem")
    return Path(root) / "beds"


# Gripper fields that act only while it moves or closes, or only on what it reports: a settling bed
# never feels them, so they stay out of the bank's key (tuning the grip force or the speeds reuses
# the banked beds).
_GRIPPER_MOTION_FIELDS = ("travel_speed_m_s", "rotation_speed_rad_s", "closing_speed_m_s", "force_limit_n",
                          "stall_force_n", "lift_height_m", "lift_speed_m_s", "tactile_mean")


def _bank_key(cfg: SceneConfig) -> str:
    sim = cfg.sim
    physics = (sim.dt_s, sim.gravity_m_s2, sim.skin_fraction, sim.max_neighbors, sim.bead_rotation, sim.contact_lists)
    parts = [cfg.bead, cfg.wall, replace(cfg.bed, initial="lattice"), physics, sim.seed, PHYSICS_VERSION]
    if cfg.objects.shapes or cfg.gripper.enabled:
        parts += [cfg.objects, with_defaults(cfg.gripper, _GRIPPER_MOTION_FIELDS), cfg.pairs, cfg.layout]
    user = user_shape_hashes(cfg.objects.shapes)
    if user:  # only with user objects, so that the keys of built-in scenes stay as they were
        parts.append({"user_shapes": user})
    return config_hash(*parts)


def user_shape_hashes(names) -> dict[str, str]:
    """name -> :func:`geodem.shapes.shape_hash` (geometry and mass) of the registered (user) objects
    among ``names``; built-in objects are left out (their name fixes their mesh)."""
    from . import shapes

    return {n: shapes.shape_hash(shapes.get(n)) for n in names if not shapes.is_builtin(n)}


class BedBank:
    """The settled beds of one configuration, built on first use and then read from disk.

    ``beds`` maps array names to arrays with a leading bed index: x, v, w (bank, N, 3) and the
    contact history (``nbr_count``, ``nbr``, ``shear``, ``wall_shear``, ``x_ref``); with objects also
    ``object_index`` (into ``objects.shapes``) and ``obj_x``, ``obj_q``, ``obj_v``, ``obj_w`` with the
    beads' clump-sphere lists (``bc_count``, ``bc_nbr``, ``bc_shear``) and the clump contact history (``cl_*``);
    with a gripper its ``gr_pos``, ``gr_yaw``, ``gr_open``. Bed b
    holds object ``shapes[b % len(shapes)]`` ahead of the left (even ``b // len(shapes)``) or the right
    (odd) finger.
    """

    def __init__(self, cfg: SceneConfig, build: Callable[[SceneConfig, bool], dict] | None = None,
                 progress: bool = True):
        """Load the bank of ``cfg`` from the cache, or make it with ``build(lattice_cfg, progress)``:
        the beds (arrays with a leading env axis, as above) of ``lattice_cfg``, the bank's scene with
        one env per bed started from the lattice (:class:`geodem.Scene` settles them)."""
        self.config = cfg
        self.key = _bank_key(cfg)
        self.path = cache_dir() / f"bed-{self.key}.npz"
        if self.path.exists():
            with np.load(self.path) as data:
                self.beds = {k: data[k] for k in data.files}
        elif build is None:
            raise ValueError(f"no bank {self.path.name} in {self.path.parent}: build it through geodem.Scene "
                             "(a scene with bed.initial = 'settled' settles its bank on first use)")
        else:
            bed = replace(cfg.bed, initial="lattice")
            self.beds = self._store(build(replace(cfg, bed=bed, sim=replace(cfg.sim, num_envs=bed.bank_size)),
                                          progress))

    def __len__(self) -> int:
        return int(self.beds["x"].shape[0])

    def bed(self, index: int) -> dict[str, np.ndarray]:
        """Arrays of bed ``index`` (no leading bed axis)."""
        return {k: v[index] for k, v in self.beds.items()}

    def _store(self, beds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez_compressed(tmp, **beds)
        os.replace(tmp, self.path)  # atomic: a concurrent reader never sees half a file
        return beds
