"""The batched bead engine: Taichi fields (env-major) and the drivers that advance them.

State arrays have a leading buffer index (0/1, double-buffered positions and velocities so that every
bead can be integrated as soon as its forces are summed) and a leading env index; no kernel ever
reads across envs, so contact between envs is impossible by construction.

Two drivers share the same per-bead functions:
- ``cpu``: one kernel launch runs many substeps; it starts one worker per CPU thread and the workers
  meet at spin barriers between phases. On CPU a Taichi parallel loop costs ~0.1 ms to launch, more
  than a whole substep of a 4000-bead bed, so launching per phase would waste most of the time.
- ``phases``: one launch per phase per substep (grid, lists, forces). Used on CUDA, where launches
  are cheap and the threads are many; on CPU it serves as the reference the fused driver is tested
  against.
"""


import math

import numpy as np
import taichi as ti

from .config import MaterialConfig, SceneConfig
from .contact import pair_law
from .errors import SimulationError
from .kernels.dynamics import ERR_OVERLAP, ERR_SPEED, advance_bead, advance_clump, pair_forces
from .kernels.grid import (CELL_REACH, ERR_LIST_OVERFLOW, ERR_SLOT_OVERFLOW, build_grid_env, build_list_bead,
                           build_list_clump,
                           build_mirror)
from .kernels.gripper import read_tactile, update_gripper
from .kernels.guards import report_guard
from .kernels.rigid import integrate_object, quat_rotate, quat_rotate_inv, update_clump_sphere

__all__ = ["BeadEngine"]

ERR_BARRIER = 5
_N_CODES = 6
_SPIN_LIMIT = 2_000_000_000  # ≈ 30 s of spinning: a worker that never arrives is an error, not a hang
# The fused CPU driver runs many envs in blocks of at most this many beads and clump spheres (at
# least one env), one block after another for the whole call, so that a block's working set stays in
# cache. Measured (settle bed, 2 threads, 1000 substeps): one 4000-bead env 9.2e6 particle-steps/s;
# 16 envs in one launch 8.0e6, in blocks of 4 envs 8.8e6, one env per block 9.9e6
_BLOCK_ITEMS = 6_000


def _planes(cfg: SceneConfig) -> list[tuple[tuple[float, float, float], float]]:
    """Walls as (inward unit normal, offset): points p inside satisfy p·n ≥ offset."""
    bed = cfg.bed
    planes = []
    if bed.floor:
        planes.append(((0.0, 0.0, 1.0), 0.0))
    if bed.walls:
        planes += [
            ((1.0, 0.0, 0.0), 0.0),
            ((-1.0, 0.0, 0.0), -bed.container_x_m),
            ((0.0, 1.0, 0.0), 0.0),
            ((0.0, -1.0, 0.0), -bed.container_y_m),
        ]
    return planes


def _coefficients(pc) -> MaterialConfig:
    """A PairConfig's restitution and friction in the form pair_law takes."""
    return MaterialConfig(restitution=pc.restitution, sliding_friction=pc.sliding_friction,
                          rolling_friction=pc.rolling_friction)


@ti.data_oriented
class BeadEngine:
    """Fields and kernels for ``num_envs`` beds of ``count`` beads (f32, SI units)."""

    def __init__(self, cfg: SceneConfig, threads: int, driver: str, max_clump: int = 0, ref_object_mass: float = 0.1):
        bed, sim, mat = cfg.bed, cfg.sim, cfg.bead
        self.driver = driver
        self.workers = max(1, int(threads)) if driver == "cpu" else 1
        self.n_envs = E = sim.num_envs
        self.n_beads = bed.count  # beads per env (0 for a table without beads)
        N = max(1, bed.count)  # allocation size: Taichi fields cannot be empty
        self.sim_max_nbr = sim.max_neighbors
        self.max_nbr = K = sim.max_neighbors  # bead–bead slots per bead
        self.max_bc = cfg.objects.bead_slots  # clump-sphere slots per bead (with an object)
        r = bed.bead_radius_m
        self.radius = r
        self.mass = mat.density_kg_m3 * 4.0 / 3.0 * math.pi * r**3
        self.inertia = 0.4 * self.mass * r * r
        self.dt = sim.dt_s
        self.gravity = ti.Vector(list(sim.gravity_m_s2))
        self.rotation = bool(sim.bead_rotation)
        self.max_speed2 = sim.max_speed_m_s**2
        self.max_overlap = sim.max_overlap_fraction * r
        skin = sim.skin_fraction * 2.0 * r
        self.skin = skin
        self.half_skin2 = (0.5 * skin) ** 2
        self.contact2 = (2.0 * r) ** 2
        cut = 2.0 * r + skin
        self.list_cut2 = cut * cut
        self.law_bb = pair_law(mat, mat, r_star=0.5 * r, m_star=0.5 * self.mass)
        # each bead–bead pair evaluated once (kernels/dynamics.py); a table has no beads to pair
        self.half_lists = sim.contact_lists == "half" and bed.count > 0
        self.law_bw = pair_law(mat, cfg.wall, r_star=r, m_star=self.mass)
        # Object clumps (one object slot per env) and the gripper's two fingers
        self.has_object = max_clump > 0
        self.has_gripper = bool(cfg.gripper.enabled)
        self.max_clump = S = max(1, max_clump)
        self.n_clump_items = max_clump  # per-env work items beside the beads
        self.max_nbr_clump = Kc = cfg.objects.max_neighbors
        rc = cfg.objects.sphere_radius_m
        self.clump_radius = rc
        self.max_overlap_fraction = sim.max_overlap_fraction
        self.contact2_bc = (r + rc) ** 2
        self.list_cut2_bc = (r + rc + skin) ** 2
        # the object's and the fingers' skin rule (see integrate_object, update_gripper): a clump
        # sphere's list and whether it is active hold while both moved at most this far since the build
        self.half_skin_clump = 0.45 * skin
        g = cfg.gripper
        self.finger_radius = g.finger_radius_m
        self.finger_length = g.finger_length_m
        self.min_opening = 2.0 * g.finger_radius_m
        self.force_limit = g.force_limit_n
        self.stall_force = g.stall_force_n
        self.max_opening = g.max_opening_m
        # a sphere and a finger close at most (bead speed guard + finger speed ≤ the same bound) × dt
        # per substep: beyond this margin a finger's contact needs no evaluation (see finger_near)
        self.finger_margin = 2.0 * sim.max_speed_m_s * sim.dt_s
        rf = g.finger_radius_m
        pr = cfg.pairs
        # Objects are far heavier than beads (m* = m_bead); fingers are kinematic (m* = m_bead).
        self.law_bo = pair_law(mat, cfg.objects.material, r_star=r * rc / (r + rc), m_star=self.mass,
                               coefficients=_coefficients(pr.bead_object))
        self.law_bf = pair_law(mat, g.material, r_star=r * rf / (r + rf), m_star=self.mass,
                               coefficients=_coefficients(pr.bead_finger))
        # The damping of an object's own contacts uses one reference mass (the lightest object the
        # scene may hold), so that one compiled law serves every object; heavier ones are slightly
        # under-damped (restitution a little above the set value).
        self.law_ow = pair_law(cfg.objects.material, cfg.wall, r_star=rc, m_star=ref_object_mass,
                               coefficients=_coefficients(pr.object_wall))
        self.law_of = pair_law(cfg.objects.material, g.material, r_star=rc * rf / (rc + rf), m_star=ref_object_mass,
                               coefficients=_coefficients(pr.object_finger))
        self.planes = _planes(cfg)
        n_planes = max(1, len(self.planes))
        # Grid over the box footprint and its height; cells are at least 1 / CELL_REACH of the list
        # cut-off wide, and a list scans CELL_REACH cells each way.
        cell = cut / CELL_REACH
        self.ncell_x = max(1, int(bed.container_x_m // cell))
        self.ncell_y = max(1, int(bed.container_y_m // cell))
        self.ncell_z = max(1, int(bed.container_height_m // cell))
        self.inv_cell = ti.Vector([self.ncell_x / bed.container_x_m, self.ncell_y / bed.container_y_m,
                                   self.ncell_z / bed.container_height_m])
        self.n_cells = self.ncell_x * self.ncell_y * self.ncell_z
        n_items = N + (S if self.has_object else 0)

        vec = ti.types.vector(3, ti.f32)
        # Dynamic state, [buffer, env, bead]
        self.x = ti.field(vec, shape=(2, E, N))  # position, m
        self.v = ti.field(vec, shape=(2, E, N))  # velocity, m/s
        self.w = ti.field(vec, shape=(2, E, N))  # angular velocity, rad/s
        # Verlet lists and contact history, [env, bead, slot]
        self.nbr_count = ti.field(ti.i32, shape=(E, N))
        self.nbr = ti.field(ti.i32, shape=(E, N, K))
        self.shear = ti.field(vec, shape=(E, N, K))  # tangential history with each list partner, m
        self.old_nbr = ti.field(ti.i32, shape=(E, N, K))
        self.old_shear = ti.field(vec, shape=(E, N, K))
        self.wall_shear = ti.field(vec, shape=(E, N, n_planes))  # tangential history with each plane, m
        self.x_ref = ti.field(vec, shape=(E, N))  # position at the last list build, m
        if self.half_lists:
            # each pair's result in both beads' rows (see kernels/dynamics.py), slot for slot with
            # the lists: force on the row's bead and overlap (−1 when apart), N and m; torque on it, N m
            self.pair_f = ti.field(ti.types.vector(4, ti.f32), shape=(E, N, K))
            self.pair_t = ti.field(vec, shape=(E, N, K))
            self.mirror = ti.field(ti.i32, shape=(E, N, K))  # slot of i in partner j's list
            self.pair_f.fill(ti.Vector([0.0, 0.0, 0.0, -1.0]))
        # Cell grid, per env
        self.item_cell = ti.field(ti.i32, shape=(E, n_items))
        self.cell_start = ti.field(ti.i32, shape=(E, self.n_cells + 1))
        self.cell_fill = ti.field(ti.i32, shape=(E, self.n_cells))
        self.cell_bead_end = ti.field(ti.i32, shape=(E, self.n_cells))  # end of cell c's beads in cell_items
        self.cell_items = ti.field(ti.i32, shape=(E, n_items))
        if self.has_object:
            self._alloc_object(E, N, S, Kc, n_planes)
        if self.has_gripper:
            self._alloc_gripper(E, N, S)
        # Rebuild flags, guards and the barrier
        self.need_rebuild = ti.field(ti.i32, shape=E)
        self.rebuilds = ti.field(ti.i32, shape=E)  # list rebuilds so far (diagnostic)
        self.building = ti.field(ti.i32, shape=E)
        self.n_need = ti.field(ti.i32, shape=())
        self.err_code = ti.field(ti.i32, shape=())
        # per guard code: lowest env * n_beads + bead that tripped it, and the largest value seen
        self.err_where = ti.field(ti.i32, shape=_N_CODES)
        self.err_value = ti.field(ti.f32, shape=_N_CODES)
        self.stop = ti.field(ti.i32, shape=())
        self.barrier_count = ti.field(ti.i32, shape=())
        self.steps_done = ti.field(ti.i32, shape=())
        # The envs a run advances (the others keep their state and their time): ids and a mask
        self.active_ids = ti.field(ti.i32, shape=E)
        self.active = ti.field(ti.i32, shape=E)
        self.carry = ti.field(ti.i32, shape=E)  # envs whose state must move to the other buffer
        self.n_active = E
        self.active_ids.from_numpy(np.arange(E, dtype=np.int32))
        self.active.fill(1)
        self.cur = 0  # buffer holding the current state
        self.need_rebuild.fill(1)
        self.n_need[None] = E
        self._clear_guards()

    def _alloc_object(self, E: int, N: int, S: int, Kc: int, n_planes: int) -> None:
        vec = ti.types.vector(3, ti.f32)
        # Each bead's list of nearby clump spheres and their contact history, [env, bead, slot]
        Kb = self.max_bc
        self.bc_count = ti.field(ti.i32, shape=(E, N))
        self.bc_nbr = ti.field(ti.i32, shape=(E, N, Kb))  # clump sphere index s (not N + s)
        self.bc_shear = ti.field(vec, shape=(E, N, Kb))
        self.bc_old_nbr = ti.field(ti.i32, shape=(E, N, Kb))
        self.bc_old_shear = ti.field(vec, shape=(E, N, Kb))
        # Rigid state, [buffer, env]; L is the angular momentum (world), w = R I⁻¹ Rᵀ L
        self.obj_x = ti.field(vec, shape=(2, E))  # centre of mass, m
        self.obj_q = ti.field(ti.types.vector(4, ti.f32), shape=(2, E))  # orientation (w, x, y, z)
        self.obj_v = ti.field(vec, shape=(2, E))  # m/s
        self.obj_L = ti.field(vec, shape=(2, E))  # kg m²/s
        self.obj_w = ti.field(vec, shape=(2, E))  # rad/s
        self.obj_mass = ti.field(ti.f32, shape=E)  # kg
        self.obj_inertia = ti.field(vec, shape=E)  # principal moments, kg m²
        self.obj_free = ti.field(ti.i32, shape=E)  # 0 holds the object where it is
        self.clump_count = ti.field(ti.i32, shape=E)
        self.clump_local = ti.field(vec, shape=(E, S))  # sphere centres in the body frame, m
        # Clump-sphere lists of beads and contact history, [env, sphere, slot]
        self.cl_nbr_count = ti.field(ti.i32, shape=(E, S))
        self.cl_nbr = ti.field(ti.i32, shape=(E, S, Kc))
        self.cl_shear = ti.field(vec, shape=(E, S, Kc))
        self.cl_old_nbr = ti.field(ti.i32, shape=(E, S, Kc))
        self.cl_old_shear = ti.field(vec, shape=(E, S, Kc))
        self.cl_plane_shear = ti.field(vec, shape=(E, S, n_planes))
        self.cl_finger_shear = ti.field(vec, shape=(E, S, 2))
        self.cl_x_ref = ti.field(vec, shape=(E, S))  # list position (at the last build), m
        self.cl_active = ti.field(ti.i32, shape=(E, S))  # evaluated until the next build (see build_list_clump)
        self.obj_x_ref = ti.field(vec, shape=E)  # pose at the last build
        self.obj_q_ref = ti.field(ti.types.vector(4, ti.f32), shape=E)
        self.obj_rmax = ti.field(ti.f32, shape=E)  # largest clump-sphere distance from the centre of mass, m
        self.cl_pos = ti.field(vec, shape=(E, S))  # world centre at the current substep, m
        self.cl_vel = ti.field(vec, shape=(E, S))  # its velocity, m/s
        self.cl_force = ti.field(vec, shape=(E, S))  # N, on the sphere
        self.cl_torque = ti.field(vec, shape=(E, S))  # N m, about the object's centre of mass
        self.cl_finger_force = ti.field(vec, shape=(E, S, 2))  # N, exerted on each finger
        self.cl_finger_point = ti.field(vec, shape=(E, S, 2))  # contact point on the finger, m

    def _alloc_gripper(self, E: int, N: int, S: int) -> None:
        vec = ti.types.vector(3, ti.f32)
        self.gr_pos = ti.field(vec, shape=E)  # (x, y, z_tip), m
        self.gr_yaw = ti.field(ti.f32, shape=E)  # rad
        self.gr_axes = ti.field(vec, shape=E)  # closing (y) axis of the gripper in the world, from gr_yaw
        self.gr_open = ti.field(ti.f32, shape=E)  # finger-centre distance, m
        self.gr_vel = ti.field(vec, shape=E)  # m/s
        self.gr_yaw_rate = ti.field(ti.f32, shape=E)  # rad/s
        self.gr_open_rate = ti.field(ti.f32, shape=E)  # m/s
        self.gr_steps_left = ti.field(ti.i32, shape=E)  # substeps left of the current move
        self.gr_closing = ti.field(ti.i32, shape=E)
        self.gr_object_force = ti.field(vec, shape=(E, 2))  # force of the object on each finger, N
        # the beads' total push outwards along the closing axis this substep, in fixed point
        # (BEAD_PUSH_SCALE per N): integer sums are order-independent, so bit-identical for any thread count
        self.gr_bead_push = ti.field(ti.i32, shape=(E, 2))
        self.gr_bead_max = ti.field(ti.f32, shape=(E, 2))  # largest bead force magnitude this substep, N
        self.gr_stalls = ti.field(ti.i32, shape=E)  # moves ended by the protective stop (diagnostic)
        self.gr_fc_ref = ti.field(vec, shape=(E, 2))  # finger centres at the last list build, m
        self.bead_finger_shear = ti.field(vec, shape=(E, N, 2))
        self.bf_force = ti.field(vec, shape=(E, N, 2))  # force of each bead on each finger, N
        self.bf_point = ti.field(vec, shape=(E, N, 2))  # its contact point on the finger, m
        self.tac_net = ti.field(vec, shape=(E, 2))  # tactile readout, finger frame
        self.tac_force = ti.field(vec, shape=(E, 2))
        self.tac_point = ti.field(vec, shape=(E, 2))
        self.tac_count = ti.field(ti.i32, shape=(E, 2))
        if not self.has_object:  # the finger kernels read these; keep them defined
            self.gr_object_force.fill(0)

    # ----------------------------------------------------------------------------------------------
    # Fused CPU driver
    @ti.func
    def _barrier(self, k):
        ti.atomic_add(self.barrier_count[None], 1)
        spins = 0
        target = k * self.workers
        while ti.atomic_add(self.barrier_count[None], 0) < target:
            spins += 1
            if spins > _SPIN_LIMIT:
                report_guard(self, ERR_BARRIER, 0, 0, 0.0)
                break

    @ti.kernel
    def _run_fused(self, n_sub: ti.i32, cur: ti.i32, n_act: ti.i32):
        ti.loop_config(block_dim=1)
        for w in range(self.workers):
            # each worker takes an equal share of the beads and an equal share of the clump spheres
            # (a sphere costs more than a bead: one contiguous split would load the last worker)
            nb = self.n_beads
            nc = self.n_clump_items
            lo = w * (n_act * nb) // self.workers
            hi = (w + 1) * (n_act * nb) // self.workers
            clo = w * (n_act * nc) // self.workers
            chi = (w + 1) * (n_act * nc) // self.workers
            k = 0
            done = 0
            for s in range(n_sub):
                rebuild = self.n_need[None] > 0
                stop = self.err_code[None] != 0
                par = (cur + s) % 2
                if ti.static(self.has_object):
                    if not stop:
                        for flat in range(clo, chi):
                            update_clump_sphere(self, self.active_ids[flat // nc], flat % nc, par, rebuild)
                k += 1
                self._barrier(k)
                if stop:
                    break
                if rebuild:
                    for a in range(n_act):
                        if a % self.workers == w:
                            e = self.active_ids[a]
                            self.building[e] = self.need_rebuild[e]
                            self.need_rebuild[e] = 0
                            if self.building[e]:
                                build_grid_env(self, e, par)
                    if w == 0:
                        self.n_need[None] = 0
                    k += 1
                    self._barrier(k)
                    for flat in range(lo, hi):
                        e = self.active_ids[flat // nb]
                        if self.building[e]:
                            build_list_bead(self, e, flat % nb, par)
                    if ti.static(self.has_object):
                        for flat in range(clo, chi):
                            e = self.active_ids[flat // nc]
                            if self.building[e]:
                                build_list_clump(self, e, flat % nc, par)
                    k += 1
                    self._barrier(k)
                    if ti.static(self.half_lists):
                        for flat in range(lo, hi):
                            e = self.active_ids[flat // nb]
                            if self.building[e]:
                                build_mirror(self, e, flat % nb)
                        k += 1
                        self._barrier(k)
                if ti.static(self.half_lists):
                    for flat in range(lo, hi):
                        pair_forces(self, self.active_ids[flat // nb], flat % nb, par)
                    k += 1
                    self._barrier(k)
                record = s == n_sub - 1
                for flat in range(lo, hi):
                    advance_bead(self, self.active_ids[flat // nb], flat % nb, par, record)
                if ti.static(self.has_object):
                    for flat in range(clo, chi):
                        advance_clump(self, self.active_ids[flat // nc], flat % nc, par, record)
                k += 1
                self._barrier(k)
                if ti.static(self.has_object or self.has_gripper):
                    for a in range(n_act):
                        if a % self.workers == w:
                            self._advance_body(self.active_ids[a], par)
                    k += 1
                    self._barrier(k)
                done += 1
            if w == 0:
                self.steps_done[None] = done

    @ti.func
    def _list_item(self, e, j, par):
        if j < self.n_beads:
            build_list_bead(self, e, j, par)
        else:
            if ti.static(self.has_object):
                build_list_clump(self, e, j - self.n_beads, par)

    @ti.func
    def _advance_item(self, e, j, par, record):
        if j < self.n_beads:
            advance_bead(self, e, j, par, record)
        else:
            if ti.static(self.has_object):
                advance_clump(self, e, j - self.n_beads, par, record)

    @ti.func
    def _advance_body(self, e, par):
        if ti.static(self.has_object):
            integrate_object(self, e, par)
        if ti.static(self.has_gripper):
            update_gripper(self, e)

    # ----------------------------------------------------------------------------------------------
    # Phase-by-phase driver
    @ti.kernel
    def _phase_begin(self):
        # A serial snapshot, so that every later phase of this substep sees the same decision.
        self.stop[None] = self.err_code[None] != 0
        if not self.stop[None]:
            self.steps_done[None] += 1

    @ti.kernel
    def _phase_clumps(self, par: ti.i32):
        for e, s in ti.ndrange(self.n_envs, self.n_clump_items):
            if not self.stop[None] and self.active[e]:
                update_clump_sphere(self, e, s, par, self.need_rebuild[e])

    @ti.kernel
    def _phase_grid(self, par: ti.i32):
        for e in range(self.n_envs):
            if not self.stop[None] and self.active[e]:
                self.building[e] = self.need_rebuild[e]
                self.need_rebuild[e] = 0
                if self.building[e]:
                    build_grid_env(self, e, par)

    @ti.kernel
    def _phase_lists(self, par: ti.i32):
        for e, j in ti.ndrange(self.n_envs, self.n_beads + self.n_clump_items):
            if not self.stop[None] and self.active[e] and self.building[e]:
                self._list_item(e, j, par)

    @ti.kernel
    def _phase_mirror(self):
        for e, i in ti.ndrange(self.n_envs, self.n_beads):
            if not self.stop[None] and self.active[e] and self.building[e]:
                build_mirror(self, e, i)

    @ti.kernel
    def _phase_pairs(self, par: ti.i32):
        for e, i in ti.ndrange(self.n_envs, self.n_beads):
            if not self.stop[None] and self.active[e]:
                pair_forces(self, e, i, par)

    @ti.kernel
    def _mirror_env(self, e: ti.i32):
        for i in range(self.n_beads):
            build_mirror(self, e, i)

    @ti.kernel
    def _phase_forces(self, par: ti.i32, record: ti.i32):
        for e, j in ti.ndrange(self.n_envs, self.n_beads + self.n_clump_items):
            if not self.stop[None] and self.active[e]:
                self._advance_item(e, j, par, record)

    @ti.kernel
    def _phase_bodies(self, par: ti.i32):
        for e in range(self.n_envs):
            if not self.stop[None] and self.active[e]:
                self._advance_body(e, par)

    @ti.kernel
    def _tactile(self):
        for e in range(self.n_envs):
            read_tactile(self, e, 0)
            read_tactile(self, e, 1)

    # ----------------------------------------------------------------------------------------------
    def run(self, n_sub: int, env_ids: np.ndarray | None = None) -> np.ndarray | int:
        """Advance the envs ``env_ids`` (sorted, unique; all if None) by up to ``n_sub`` substeps and
        return how many each ran (array over ``env_ids``): a tripped guard stops the run after the
        substep that tripped it (then call :meth:`check`); the CPU driver runs the envs in blocks
        of ~``_BLOCK_ITEMS`` beads one after another, and a trip leaves the later blocks unrun. The
        other envs keep their state; each env's physics is independent of which others run beside
        it (bit-identical either way)."""
        if n_sub <= 0:
            return 0
        ids = np.arange(self.n_envs, dtype=np.int32) if env_ids is None else np.asarray(env_ids, dtype=np.int32)
        if ids.size == 0:
            return 0
        done = np.zeros(self.n_envs, dtype=np.int64)  # substeps each env ran
        if self.driver == "cpu":
            per_block = max(1, _BLOCK_ITEMS // max(1, self.n_beads + self.n_clump_items))
            for block in np.array_split(ids, -(-ids.size // per_block)):
                self._select(block)
                self.barrier_count[None] = 0
                self._run_fused(n_sub, self.cur, self.n_active)
                last = int(self.steps_done[None])
                done[block] = last
                if int(self.err_code[None]) != 0:
                    break  # a tripped guard stops the call: the blocks left run nothing
        else:
            self._select(ids)
            self.steps_done[None] = 0
            for s in range(n_sub):
                par = (self.cur + s) % 2
                self._phase_begin()
                if self.has_object:
                    self._phase_clumps(par)
                self._phase_grid(par)
                self._phase_lists(par)
                if self.half_lists:
                    self._phase_mirror()
                    self._phase_pairs(par)
                self._phase_forces(par, int(s == n_sub - 1))
                if self.has_object or self.has_gripper:
                    self._phase_bodies(par)
            last = int(self.steps_done[None])
            done[ids] = last
            if int(self.err_code[None]) == 0:
                self.n_need[None] = 0
        # every env's state must sit in the buffer that becomes current: the parity of the last
        # block run (all blocks ran ``last`` substeps, unless a guard tripped); others' (idle envs,
        # blocks that ran a different count) move over
        final = (self.cur + last) % 2
        carry = ((self.cur + done) % 2) != final
        if carry.any():
            self.carry.from_numpy(carry.astype(np.int32))
            self._carry_envs(1 - final)
        self.cur = final
        if self.has_gripper:
            self._tactile()
        return done[ids]

    def _select(self, ids: np.ndarray) -> None:
        if ids.size != self.n_active or not np.array_equal(self.active_ids.to_numpy()[: ids.size], ids):
            full = np.zeros(self.n_envs, dtype=np.int32)
            full[: ids.size] = ids
            self.active_ids.from_numpy(full)
            mask = np.zeros(self.n_envs, dtype=np.int32)
            mask[ids] = 1
            self.active.from_numpy(mask)
            self.n_active = int(ids.size)
        # the rebuild count covers the running envs only (idle ones keep their flags for later)
        self.n_need[None] = int(self.need_rebuild.to_numpy()[ids].sum())

    @ti.kernel
    def _carry_envs(self, src: ti.i32):
        """Copy the state of the envs marked in ``carry`` from buffer src to the other one."""
        for e, i in ti.ndrange(self.n_envs, self.x.shape[2]):
            if self.carry[e]:
                self.x[1 - src, e, i] = self.x[src, e, i]
                self.v[1 - src, e, i] = self.v[src, e, i]
                self.w[1 - src, e, i] = self.w[src, e, i]
                if ti.static(self.has_object):
                    if i == 0:
                        self.obj_x[1 - src, e] = self.obj_x[src, e]
                        self.obj_q[1 - src, e] = self.obj_q[src, e]
                        self.obj_v[1 - src, e] = self.obj_v[src, e]
                        self.obj_w[1 - src, e] = self.obj_w[src, e]
                        self.obj_L[1 - src, e] = self.obj_L[src, e]

    def check(self) -> None:
        """Raise SimulationError for the most severe guard that tripped (and clear the guards).

        Severity order: barrier > clump-slot overflow > list overflow > overlap > speed. The message names the
        lowest env and bead that tripped it and the largest offending value, so it is the same on every run.
        """
        code = int(self.err_code[None])
        if code == 0:
            return
        where = int(self.err_where[code])
        e, i = divmod(where, max(1, self.n_beads + self.n_clump_items))
        value = float(self.err_value[code])
        what = f"bead {i}" if i < self.n_beads else f"clump sphere {i - self.n_beads} of the object"
        count = int(value)
        self._clear_guards()
        if code == ERR_SPEED:
            msg = (f"{what} of env {e} went faster than sim.max_speed_m_s = {math.sqrt(self.max_speed2):g} m/s "
                   f"(largest speed {value:.3g} m/s): unstable run, lower sim.dt_s or soften the contact")
        elif code == ERR_OVERLAP:
            if i < self.n_beads:
                limit = f"sim.max_overlap_fraction × r = {self.max_overlap:.3g} m"
            else:  # a clump sphere's guard is a fraction of its own radius
                limit = (f"sim.max_overlap_fraction × objects.sphere_radius_m = "
                         f"{self.max_overlap_fraction * self.clump_radius:.3g} m")
            msg = (f"{what} of env {e} overlaps more than {limit} "
                   f"(largest overlap {value:.3g} m): beads pushed through each other or a wall")
        elif code == ERR_LIST_OVERFLOW:
            if i < self.n_beads:
                msg = (f"{what} of env {e} has more beads within the list cut-off than sim.max_neighbors = "
                       f"{self.sim_max_nbr} (up to {count}); raise sim.max_neighbors to at least {count}")
            else:
                msg = (f"{what} of env {e} has more beads within the list cut-off than objects.max_neighbors = "
                       f"{self.max_nbr_clump} (up to {count}); raise objects.max_neighbors to at least {count}")
        elif code == ERR_SLOT_OVERFLOW:
            msg = (f"{what} of env {e} has more clump spheres within the list cut-off than objects.bead_slots = "
                   f"{self.max_bc} (up to {count}); raise objects.bead_slots to at least {count}")
        else:
            msg = "the CPU workers lost each other at a barrier (more workers than free cores?)"
        raise SimulationError(msg, env=None if code == ERR_BARRIER else e)

    def _clear_guards(self) -> None:
        self.err_code[None] = 0
        self.err_where.fill(2**31 - 1)
        self.err_value.fill(0.0)

    # ----------------------------------------------------------------------------------------------
    # Host access (numpy), one env at a time or all
    @ti.kernel
    def _write_env(self, e: ti.i32, par: ti.i32, x: ti.types.ndarray(), v: ti.types.ndarray(), w: ti.types.ndarray()):
        for i in range(x.shape[0]):
            for c in ti.static(range(3)):
                self.x[par, e, i][c] = x[i, c]
                self.v[par, e, i][c] = v[i, c]
                self.w[par, e, i][c] = w[i, c]
            self.nbr_count[e, i] = 0
            if ti.static(self.has_object):
                self.bc_count[e, i] = 0
            for p in range(self.wall_shear.shape[2]):
                self.wall_shear[e, i, p] = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(self.has_gripper):
                for f in ti.static(range(2)):
                    self.bead_finger_shear[e, i, f] = ti.Vector([0.0, 0.0, 0.0])

    @ti.kernel
    def _write_history(self, e: ti.i32, count: ti.types.ndarray(), nbr: ti.types.ndarray(),
                       shear: ti.types.ndarray(), wall_shear: ti.types.ndarray(), x_ref: ti.types.ndarray()):
        for i in range(count.shape[0]):
            self.nbr_count[e, i] = count[i]
            for k in range(self.max_nbr):
                self.nbr[e, i, k] = nbr[i, k]
                for c in ti.static(range(3)):
                    self.shear[e, i, k][c] = shear[i, k, c]
            for p in range(self.wall_shear.shape[2]):
                for c in ti.static(range(3)):
                    self.wall_shear[e, i, p][c] = wall_shear[i, p, c]
            for c in ti.static(range(3)):
                self.x_ref[e, i][c] = x_ref[i, c]

    @ti.kernel
    def _write_bead_clump_history(self, e: ti.i32, count: ti.types.ndarray(), nbr: ti.types.ndarray(),
                                  shear: ti.types.ndarray()):
        for i in range(count.shape[0]):
            self.bc_count[e, i] = count[i]
            for k in range(self.max_bc):
                self.bc_nbr[e, i, k] = nbr[i, k]
                for c in ti.static(range(3)):
                    self.bc_shear[e, i, k][c] = shear[i, k, c]

    def set_env(self, e: int, x: np.ndarray, v: np.ndarray, w: np.ndarray, history: dict | None = None) -> None:
        """Overwrite env e's beads (arrays (N, 3), SI). Without ``history`` contacts start fresh."""
        f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
        self._write_env(e, self.cur, f32(x), f32(v), f32(w))
        if self.has_gripper:  # moved beads: their finger contacts start afresh
            self._clear_finger_history(e)
        if history is None:
            self._mark_rebuild(e)
        else:
            self._write_history(e, np.ascontiguousarray(history["nbr_count"], dtype=np.int32),
                                np.ascontiguousarray(history["nbr"], dtype=np.int32), f32(history["shear"]),
                                f32(history["wall_shear"]), f32(history["x_ref"]))
            if self.has_object:
                if "bc_count" not in history:  # a bed saved without an object: build its lists afresh
                    self._mark_rebuild(e)
                    return
                self._write_bead_clump_history(e, np.ascontiguousarray(history["bc_count"], dtype=np.int32),
                                               np.ascontiguousarray(history["bc_nbr"], dtype=np.int32),
                                               f32(history["bc_shear"]))
            # the restored lists are valid as they are; with an object they are rebuilt all the same
            # (set_object asked for it), which decides which clump spheres are active
            if not self.has_object and int(self.need_rebuild[e]) == 1:
                self.need_rebuild[e] = 0
                self.n_need[None] = int(self.n_need[None]) - 1
            # lists that no rebuild will replace need their mirror slots derived again, whether or not
            # a rebuild was pending before: the env's old mirror belongs to its old lists
            if self.half_lists and int(self.need_rebuild[e]) == 0:
                self._mirror_env(e)

    def state(self) -> dict[str, np.ndarray]:
        """Current x, v, w as (E, N, 3) float32 arrays."""
        return {name: getattr(self, name).to_numpy()[self.cur, :, : self.n_beads] for name in ("x", "v", "w")}

    def history(self) -> dict[str, np.ndarray]:
        """Contact lists and tangential history of every env (restorable with ``set_env``). With
        ``half`` lists a pair's history lives in its owner's slot; the partner's slot reads it negated,
        as ``full`` lists hold it, so a saved bed is the same either way."""
        n = self.n_beads
        count, nbr, shear = self.nbr_count.to_numpy()[:, :n], self.nbr.to_numpy()[:, :n], self.shear.to_numpy()[:, :n]
        if self.half_lists:
            mirror = self.mirror.to_numpy()[:, :n]
            slots = np.arange(nbr.shape[2])
            e, i, k = np.nonzero((slots[None, None, :] < count[:, :, None]) & (nbr < np.arange(n)[None, :, None]))
            j, m = nbr[e, i, k], mirror[e, i, k]
            ok = m < nbr.shape[2]
            shear[e[ok], i[ok], k[ok]] = np.float32(0.0) - shear[e[ok], j[ok], m[ok]]
        return {
            "nbr_count": count,
            "nbr": nbr,
            "shear": shear,
            "wall_shear": self.wall_shear.to_numpy()[:, :n],
            "x_ref": self.x_ref.to_numpy()[:, :n],
            **({k: getattr(self, k).to_numpy()[:, :n] for k in ("bc_count", "bc_nbr", "bc_shear")}
               if self.has_object else {}),
        }

    # ----------------------------------------------------------------------------------------------
    # Objects
    @ti.kernel
    def _write_object(self, e: ti.i32, par: ti.i32, local: ti.types.ndarray(), n: ti.i32, mass: ti.f32,
                      inertia: ti.types.vector(3, ti.f32), x: ti.types.vector(3, ti.f32), q: ti.types.vector(4, ti.f32),
                      v: ti.types.vector(3, ti.f32), w: ti.types.vector(3, ti.f32), rmax: ti.f32):
        for s in range(self.max_clump):
            if s < n:
                self.clump_local[e, s] = ti.Vector([local[s, 0], local[s, 1], local[s, 2]])
            self.cl_nbr_count[e, s] = 0
            self.cl_active[e, s] = 0  # decided at the list build that set_object asks for
            for p in range(self.cl_plane_shear.shape[2]):
                self.cl_plane_shear[e, s, p] = ti.Vector([0.0, 0.0, 0.0])
            for f in range(2):
                self.cl_finger_shear[e, s, f] = ti.Vector([0.0, 0.0, 0.0])
                self.cl_finger_force[e, s, f] = ti.Vector([0.0, 0.0, 0.0])
        self.clump_count[e] = n
        self.obj_rmax[e] = rmax
        self.obj_mass[e] = mass
        self.obj_inertia[e] = inertia
        self.obj_free[e] = 1
        qn = q / q.norm()
        self.obj_x[par, e] = x
        self.obj_q[par, e] = qn
        self.obj_v[par, e] = v
        self.obj_w[par, e] = w
        # L = R I Rᵀ ω
        self.obj_L[par, e] = quat_rotate(qn, inertia * quat_rotate_inv(qn, w))

    def set_object(self, e: int, local: np.ndarray, mass: float, inertia, x, q, v=(0, 0, 0), w=(0, 0, 0)) -> None:
        """Place env e's object: clump centres ``local`` (S, 3) in its principal body frame, mass (kg),
        principal inertia (3,) kg m², centre x (m), orientation q (w, x, y, z), velocity, spin (world)."""
        local = np.ascontiguousarray(local, dtype=np.float32)
        if len(local) > self.max_clump:
            raise ValueError(f"object has {len(local)} clump spheres; this scene holds at most {self.max_clump}")
        rmax = float(np.linalg.norm(local.astype(np.float64), axis=1).max()) if len(local) else 0.0
        self._write_object(e, self.cur, local, len(local), float(mass), _vec(inertia), _vec(x), _vec(q, 4), _vec(v),
                           _vec(w), rmax)
        self._mark_rebuild(e)

    def object_state(self) -> dict[str, np.ndarray]:
        """Object x (E, 3) m, q (E, 4), v (E, 3) m/s, w (E, 3) rad/s, L (E, 3) kg m²/s of every env."""
        return {k: getattr(self, "obj_" + k).to_numpy()[self.cur] for k in ("x", "q", "v", "w", "L")}

    def set_object_free(self, e: int, free: bool) -> None:
        """Hold env e's object in place (False) or let it move (True)."""
        self.obj_free[e] = int(bool(free))
        if not free:
            self._zero_object_motion(e, self.cur)

    @ti.kernel
    def _zero_object_motion(self, e: ti.i32, par: ti.i32):
        self.obj_v[par, e] = ti.Vector([0.0, 0.0, 0.0])
        self.obj_w[par, e] = ti.Vector([0.0, 0.0, 0.0])
        self.obj_L[par, e] = ti.Vector([0.0, 0.0, 0.0])

    @ti.kernel
    def _write_clump_history(self, e: ti.i32, count: ti.types.ndarray(), nbr: ti.types.ndarray(),
                             shear: ti.types.ndarray(), plane_shear: ti.types.ndarray(),
                             finger_shear: ti.types.ndarray(), x_ref: ti.types.ndarray()):
        for s in range(count.shape[0]):
            self.cl_nbr_count[e, s] = count[s]
            for k in range(self.max_nbr_clump):
                self.cl_nbr[e, s, k] = nbr[s, k]
                for c in ti.static(range(3)):
                    self.cl_shear[e, s, k][c] = shear[s, k, c]
            for p in range(self.cl_plane_shear.shape[2]):
                for c in ti.static(range(3)):
                    self.cl_plane_shear[e, s, p][c] = plane_shear[s, p, c]
            for f in ti.static(range(2)):
                for c in ti.static(range(3)):
                    self.cl_finger_shear[e, s, f][c] = finger_shear[s, f, c]
            for c in ti.static(range(3)):
                self.cl_x_ref[e, s][c] = x_ref[s, c]

    _CLUMP_HISTORY = ("cl_nbr_count", "cl_nbr", "cl_shear", "cl_plane_shear", "cl_finger_shear", "cl_x_ref")

    def object_history(self) -> dict[str, np.ndarray]:
        """Clump-sphere contact lists and history of every env, (E, S, ...)."""
        return {k: getattr(self, k).to_numpy() for k in self._CLUMP_HISTORY}

    def set_object_history(self, e: int, hist: dict) -> None:
        """Restore env e's clump contact history (arrays without the env axis), after set_object."""
        a = [np.ascontiguousarray(hist[k], dtype=np.int32 if k.endswith(("count", "nbr")) else np.float32)
             for k in self._CLUMP_HISTORY]
        self._write_clump_history(e, *a)

    # ----------------------------------------------------------------------------------------------
    # Gripper
    @ti.kernel
    def _clear_finger_history(self, e: ti.i32):
        for i in range(self.bead_finger_shear.shape[1]):
            for f in ti.static(range(2)):
                self.bead_finger_shear[e, i, f] = ti.Vector([0.0, 0.0, 0.0])
                self.bf_force[e, i, f] = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.has_object):
            for s in range(self.max_clump):
                for f in ti.static(range(2)):
                    self.cl_finger_shear[e, s, f] = ti.Vector([0.0, 0.0, 0.0])
                    self.cl_finger_force[e, s, f] = ti.Vector([0.0, 0.0, 0.0])

    def set_gripper(self, e: int, pos, yaw: float, opening: float) -> None:
        """Place env e's gripper (tip-level centre pos (m), yaw (rad), opening (m)) at rest; the
        fingers' contacts start afresh (no tangential history). With an object the lists are rebuilt
        (which clump spheres are near a finger is decided there)."""
        self._clear_finger_history(e)
        if self.has_object:
            self._mark_rebuild(e)
        self.gr_pos[e] = _vec(pos)
        self.gr_yaw[e] = float(yaw)
        self.gr_axes[e] = _vec((-math.sin(yaw), math.cos(yaw), 0.0))
        self.gr_open[e] = float(opening)
        self.gr_vel[e] = _vec((0, 0, 0))
        self.gr_yaw_rate[e] = 0.0
        self.gr_open_rate[e] = 0.0
        self.gr_steps_left[e] = 0
        self.gr_closing[e] = 0

    def command_move(self, e: int, vel, yaw_rate: float, substeps: int) -> None:
        """Move env e's gripper at velocity vel (m/s) and yaw rate (rad/s) for ``substeps`` substeps."""
        self.gr_vel[e] = _vec(vel)
        self.gr_yaw_rate[e] = float(yaw_rate)
        self.gr_steps_left[e] = int(substeps)

    def command_close(self, e: int, speed: float) -> None:
        """Start closing env e's fingers, each at ``speed`` (m/s), until the force limit or closed."""
        self.gr_closing[e] = 1
        self.gr_open_rate[e] = -2.0 * float(speed)

    def gripper_state(self) -> dict[str, np.ndarray]:
        """pos (E, 3), yaw (E,), opening (E,), moving (E,) bool, closing (E,) bool, stalls (E,),
        object_force (E, 2, 3) N (world)."""
        return {
            "pos": self.gr_pos.to_numpy(), "yaw": self.gr_yaw.to_numpy(), "opening": self.gr_open.to_numpy(),
            "moving": self.gr_steps_left.to_numpy() > 0, "closing": self.gr_closing.to_numpy() > 0,
            "stalls": self.gr_stalls.to_numpy(), "object_force": self.gr_object_force.to_numpy(),
        }

    def tactile(self) -> dict[str, np.ndarray]:
        """Readout of the last substep, finger frame: net (E, 2, 3) N, force (E, 2, 3) N and point
        (E, 2, 3) m of the largest grouped contact, count (E, 2)."""
        return {"net": self.tac_net.to_numpy(), "force": self.tac_force.to_numpy(),
                "point": self.tac_point.to_numpy(), "count": self.tac_count.to_numpy()}

    # ----------------------------------------------------------------------------------------------
    # Whole-env state: everything a later substep of env e reads, so that restoring it continues the
    # run exactly as if it had never stopped (bit-identical)
    _BUFFERED = ("x", "v", "w", "obj_x", "obj_q", "obj_v", "obj_L", "obj_w")  # [buffer, env, ...]
    _PER_ENV = (
        "nbr_count", "nbr", "shear", "wall_shear", "x_ref", "need_rebuild",
        "bc_count", "bc_nbr", "bc_shear", "obj_mass", "obj_inertia", "obj_free", "clump_count", "clump_local",
        "cl_nbr_count", "cl_nbr", "cl_shear", "cl_plane_shear", "cl_finger_shear", "cl_x_ref", "cl_active",
        "obj_x_ref", "obj_q_ref", "obj_rmax", "cl_pos", "cl_vel", "cl_finger_force", "cl_finger_point",
        "gr_pos", "gr_yaw", "gr_axes", "gr_open", "gr_vel", "gr_yaw_rate", "gr_open_rate", "gr_steps_left",
        "gr_closing", "gr_object_force", "gr_fc_ref", "bead_finger_shear", "bf_force", "bf_point",
        "tac_net", "tac_force", "tac_point", "tac_count",
    )

    def _state_fields(self):
        names = [n for n in self._BUFFERED + self._PER_ENV if hasattr(self, n)]
        return [(n, getattr(self, n), n in self._BUFFERED) for n in names]

    def env_states(self, ids) -> list[dict[str, np.ndarray]]:
        """The whole state of each env in ``ids`` (beads, lists and every contact history, object,
        gripper and its motion, tactile readout), as numpy arrays: restorable with
        :meth:`set_env_states`."""
        ids = [int(e) for e in ids]
        out = [{} for _ in ids]
        for name, f, buffered in self._state_fields():
            a = f.to_numpy()
            a = a[self.cur] if buffered else a
            for k, e in enumerate(ids):
                out[k][name] = a[e].copy()
        return out

    def set_env_states(self, ids, states) -> None:
        """Restore whole env states taken by :meth:`env_states` (one per env id); the other envs
        are not touched."""
        ids = [int(e) for e in ids]
        if not ids:
            return
        for name, f, buffered in self._state_fields():
            a = f.to_numpy()
            part = a[self.cur] if buffered else a
            for e, st in zip(ids, states):
                part[e] = st[name]
            f.from_numpy(a)
        if self.half_lists:  # derived from the lists
            for e in ids:
                self._mirror_env(e)
        self.n_need[None] = int(self.need_rebuild.to_numpy()[: self.n_envs].sum())

    def _mark_rebuild(self, e: int) -> None:
        if int(self.need_rebuild[e]) == 0:
            self.need_rebuild[e] = 1
            self.n_need[None] = int(self.n_need[None]) + 1


def _vec(a, n: int = 3):
    return ti.Vector([float(c) for c in np.asarray(a, dtype=np.float64).reshape(n)])
