"""The engine's model: what a scene derives once from its :class:`~geodem.config.SceneConfig`.

A :class:`Model` is a plain Python object, fixed for the life of a scene: counts and capacities,
the beads' radius, mass and inertia, the substep and gravity, the guards' thresholds, the skins and
list cut-offs, the contact law of every pair of bodies (:func:`~geodem.contact.pair_law`), the
container's planes, the cell grid and the gripper's geometry and limits. The kernels read it as
compile-time constants (``md`` in :mod:`geodem.kernels`); the arrays that evolve are in
:class:`geodem.state.State`. All values SI (m, kg, s, N, rad), float64 on the host.
"""

import math

import taichi as ti

from .config import MaterialConfig, SceneConfig
from .contact import pair_law
from .kernels.grid import CELL_REACH

__all__ = ["Model", "planes", "coefficients"]


def planes(cfg: SceneConfig) -> list[tuple[tuple[float, float, float], float]]:
    """Walls as (inward unit normal, offset): points p inside satisfy p·n ≥ offset."""
    bed = cfg.bed
    out = []
    if bed.floor:
        out.append(((0.0, 0.0, 1.0), 0.0))
    if bed.walls:
        out += [
            ((1.0, 0.0, 0.0), 0.0),
            ((-1.0, 0.0, 0.0), -bed.container_x_m),
            ((0.0, 1.0, 0.0), 0.0),
            ((0.0, -1.0, 0.0), -bed.container_y_m),
        ]
    return out


def coefficients(pc) -> MaterialConfig:
    """A PairConfig's restitution and friction in the form pair_law takes."""
    return MaterialConfig(restitution=pc.restitution, sliding_friction=pc.sliding_friction,
                          rolling_friction=pc.rolling_friction)


class Model:
    """Constants of ``sim.num_envs`` beds of ``bed.count`` beads, with at most ``max_clump`` clump
    spheres per object (0: no object) whose contacts are damped for ``ref_object_mass`` (kg)."""

    def __init__(self, cfg: SceneConfig, max_clump: int = 0, ref_object_mass: float = 0.1):
        bed, sim, mat = cfg.bed, cfg.sim, cfg.bead
        # Counts and capacities
        self.n_envs = sim.num_envs
        self.n_beads = bed.count  # beads per env (0 for a table without beads)
        self.n_alloc = max(1, bed.count)  # bead allocation size: Taichi fields cannot be empty
        self.sim_max_nbr = sim.max_neighbors
        self.max_nbr = sim.max_neighbors  # bead–bead slots per bead
        self.max_bc = cfg.objects.bead_slots  # clump-sphere slots per bead (with an object)
        # Beads
        r = bed.bead_radius_m
        self.radius = r  # m
        self.mass = mat.density_kg_m3 * 4.0 / 3.0 * math.pi * r**3  # kg
        self.inertia = 0.4 * self.mass * r * r  # kg m²
        self.dt = sim.dt_s  # substep, s
        self.gravity = ti.Vector(list(sim.gravity_m_s2))  # m/s²
        self.rotation = bool(sim.bead_rotation)
        # polydisperse beads: each bead's radius and mass are State.rad, State.mass; ``radius`` is then
        # the largest allowed (it sets the skin, the list cut-offs and the grid)
        self.poly = bed.sizes is not None
        self.density = mat.density_kg_m3  # kg/m³
        # Guards, skins and list cut-offs
        self.max_speed2 = sim.max_speed_m_s**2  # m²/s²
        self.max_overlap = sim.max_overlap_fraction * r  # m
        skin = sim.skin_fraction * 2.0 * r
        self.skin = skin  # m
        self.half_skin2 = (0.5 * skin) ** 2  # m²
        self.contact2 = (2.0 * r) ** 2  # m²
        cut = 2.0 * r + skin
        self.list_cut2 = cut * cut  # m²
        self.law_bb = pair_law(mat, mat, r_star=0.5 * r, m_star=0.5 * self.mass)
        # each bead–bead pair evaluated once (kernels/dynamics.py); a table has no beads to pair
        self.half_lists = sim.contact_lists == "half" and bed.count > 0
        self.law_bw = pair_law(mat, cfg.wall, r_star=r, m_star=self.mass)
        # Object clumps (one object slot per env) and the gripper's two fingers
        self.has_object = max_clump > 0
        self.has_gripper = bool(cfg.gripper.enabled)
        self.max_clump = max(1, max_clump)  # clump-sphere allocation size per env
        self.n_clump_items = max_clump  # per-env work items beside the beads
        self.max_nbr_clump = cfg.objects.max_neighbors  # bead slots per clump sphere
        rc = cfg.objects.sphere_radius_m
        self.clump_radius = rc  # m
        self.max_overlap_fraction = sim.max_overlap_fraction
        self.contact2_bc = (r + rc) ** 2  # m²
        self.list_cut2_bc = (r + rc + skin) ** 2  # m²
        # the object's and the fingers' skin rule (see integrate_object, update_gripper): a clump
        # sphere's list and whether it is active hold while both moved at most this far since the build
        self.half_skin_clump = 0.45 * skin  # m
        g = cfg.gripper
        self.finger_radius = g.finger_radius_m  # m
        self.finger_length = g.finger_length_m  # m
        self.min_opening = 2.0 * g.finger_radius_m  # m
        self.tactile_mean = self.has_gripper and bool(g.tactile_mean)  # also the step-mean tactile reading
        self.force_limit = g.force_limit_n  # N
        self.stall_force = g.stall_force_n  # N
        self.max_opening = g.max_opening_m  # m
        # a sphere and a finger close at most (bead speed guard + finger speed ≤ the same bound) × dt
        # per substep: beyond this margin a finger's contact needs no evaluation (see finger_near)
        self.finger_margin = 2.0 * sim.max_speed_m_s * sim.dt_s  # m
        rf = g.finger_radius_m
        pr = cfg.pairs
        # Objects are far heavier than beads (m* = m_bead); fingers are kinematic (m* = m_bead).
        self.law_bo = pair_law(mat, cfg.objects.material, r_star=r * rc / (r + rc), m_star=self.mass,
                               coefficients=coefficients(pr.bead_object))
        self.law_bf = pair_law(mat, g.material, r_star=r * rf / (r + rf), m_star=self.mass,
                               coefficients=coefficients(pr.bead_finger))
        # The damping of an object's own contacts uses one reference mass (the lightest object the
        # scene may hold), so that one compiled law serves every object; heavier ones are slightly
        # under-damped (restitution a little above the set value).
        self.law_ow = pair_law(cfg.objects.material, cfg.wall, r_star=rc, m_star=ref_object_mass,
                               coefficients=coefficients(pr.object_wall))
        self.law_of = pair_law(cfg.objects.material, g.material, r_star=rc * rf / (rc + rf), m_star=ref_object_mass,
                               coefficients=coefficients(pr.object_finger))
        self.planes = planes(cfg)  # (inward unit normal, offset m)
        # vertical cylinder walls: (axis x m, axis y m, radius m, 1 solid post / 0 thin tube, lower rim
        # z m); each env enables or removes each one at run time (State.cyl_on)
        self.cylinder_configs = tuple(bed.cylinders)
        self.cylinders = [(c.center_x_m, c.center_y_m, c.radius_m, 1.0 if c.solid else 0.0, c.bottom_m)
                          for c in bed.cylinders]
        # wall-history slots per bead and clump sphere: the planes', then the cylinders'
        self.n_plane_walls = len(self.planes)
        self.n_walls = self.n_plane_walls + len(self.cylinders)
        self.n_planes = max(1, self.n_walls)
        self.has_fixed = bool(bed.fixed_beads)  # beads may be fixed (State.fixed)
        # Grid over the box footprint and its height; cells are at least 1 / CELL_REACH of the list
        # cut-off wide, and a list scans CELL_REACH cells each way.
        cell = cut / CELL_REACH
        self.ncell_x = max(1, int(bed.container_x_m // cell))
        self.ncell_y = max(1, int(bed.container_y_m // cell))
        self.ncell_z = max(1, int(bed.container_height_m // cell))
        self.inv_cell = ti.Vector([self.ncell_x / bed.container_x_m, self.ncell_y / bed.container_y_m,
                                   self.ncell_z / bed.container_height_m])  # cells per m
        self.n_cells = self.ncell_x * self.ncell_y * self.ncell_z
        self.n_items = self.n_alloc + (self.max_clump if self.has_object else 0)  # grid items per env
