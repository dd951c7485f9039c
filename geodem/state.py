"""The engine's state: every array that evolves as a scene runs, and the one definition of a saved
env and of a saved (banked) bed.

Fields are f32/i32, SI units, env-major: dynamic arrays have a leading buffer index (0/1: positions
and velocities are double-buffered so that every bead can be integrated as soon as its forces are
summed; :attr:`State.cur` is the buffer holding the current state), then the env index. Shapes below
use E envs, N beads (at least 1: Taichi fields cannot be empty), K = ``sim.max_neighbors`` bead
slots, Kb = ``objects.bead_slots`` clump-sphere slots per bead, S clump spheres, Kc =
``objects.max_neighbors`` bead slots per clump sphere, P planes. The constants are in
:class:`geodem.model.Model`; the drivers and guards that advance the state in
:class:`geodem.engine.BeadEngine`.
"""

import math

import numpy as np
import taichi as ti

from .kernels.rigid import quat_rotate, quat_rotate_inv
from .model import Model

__all__ = ["State"]


@ti.data_oriented
class State:
    """The evolving fields of the envs of ``model`` (beads, lists and contact histories, object,
    gripper, tactile readout, list-rebuild bookkeeping) and their host read/write (numpy)."""

    def __init__(self, model: Model):
        self.model = md = model
        E, N, K, S, Kc, P = (md.n_envs, md.n_alloc, md.max_nbr, md.max_clump, md.max_nbr_clump, md.n_planes)
        vec = ti.types.vector(3, ti.f32)
        # Dynamic state, [buffer, env, bead]
        self.x = ti.field(vec, shape=(2, E, N))  # position, m
        self.v = ti.field(vec, shape=(2, E, N))  # velocity, m/s
        self.w = ti.field(vec, shape=(2, E, N))  # angular velocity, rad/s
        # Verlet lists and contact history, [env, bead, slot]
        self.nbr_count = ti.field(ti.i32, shape=(E, N))
        self.nbr = ti.field(ti.i32, shape=(E, N, K))  # partner bead index
        self.shear = ti.field(vec, shape=(E, N, K))  # tangential history with each list partner, m
        self.old_nbr = ti.field(ti.i32, shape=(E, N, K))  # the lists before a rebuild (history carry-over)
        self.old_shear = ti.field(vec, shape=(E, N, K))
        self.wall_shear = ti.field(vec, shape=(E, N, P))  # tangential history with each plane, m
        self.x_ref = ti.field(vec, shape=(E, N))  # position at the last list build, m
        if md.cylinders:  # whether each env has each cylinder wall (1) or has had it removed (0)
            self.cyl_on = ti.field(ti.i32, shape=(E, len(md.cylinders)))
            self.cyl_on.from_numpy(np.tile(np.array([[int(c.enabled) for c in md.cylinder_configs]], np.int32),
                                           (E, 1)))
        if md.has_fixed:  # beads held in place (1): not integrated, at rest
            self.fixed = ti.field(ti.i32, shape=(E, N))
        if md.poly:  # each bead's radius (m) and mass (kg)
            self.rad = ti.field(ti.f32, shape=(E, N))
            self.mass = ti.field(ti.f32, shape=(E, N))
            self.rad.fill(md.radius)
            self.mass.fill(md.mass)
        if md.half_lists:
            # each pair's result in both beads' rows (see kernels/dynamics.py), slot for slot with
            # the lists: force on the row's bead and overlap (−1 when apart), N and m; torque on it, N m
            self.pair_f = ti.field(ti.types.vector(4, ti.f32), shape=(E, N, K))
            self.pair_t = ti.field(vec, shape=(E, N, K))
            self.mirror = ti.field(ti.i32, shape=(E, N, K))  # slot of i in partner j's list
            self.pair_f.fill(ti.Vector([0.0, 0.0, 0.0, -1.0]))
        # Cell grid, per env (items: the beads, then the clump spheres)
        self.item_cell = ti.field(ti.i32, shape=(E, md.n_items))
        self.cell_start = ti.field(ti.i32, shape=(E, md.n_cells + 1))
        self.cell_fill = ti.field(ti.i32, shape=(E, md.n_cells))
        self.cell_bead_end = ti.field(ti.i32, shape=(E, md.n_cells))  # end of cell c's beads in cell_items
        self.cell_items = ti.field(ti.i32, shape=(E, md.n_items))
        if md.has_object:
            self._alloc_object(E, N, S, Kc, P)
        if md.has_gripper:
            self._alloc_gripper(E, N)
        # List rebuilds: per env, whether its lists must be rebuilt before the next substep, and how
        # many rebuilds it has had (diagnostic); n_need counts the flags of the envs that run
        self.need_rebuild = ti.field(ti.i32, shape=E)
        self.rebuilds = ti.field(ti.i32, shape=E)
        self.n_need = ti.field(ti.i32, shape=())
        self.cur = 0  # buffer holding the current state
        self.need_rebuild.fill(1)
        self.n_need[None] = E

    def _alloc_object(self, E: int, N: int, S: int, Kc: int, P: int) -> None:
        vec = ti.types.vector(3, ti.f32)
        # Each bead's list of nearby clump spheres and their contact history, [env, bead, slot]
        Kb = self.model.max_bc
        self.bc_count = ti.field(ti.i32, shape=(E, N))
        self.bc_nbr = ti.field(ti.i32, shape=(E, N, Kb))  # clump sphere index s (not N + s)
        self.bc_shear = ti.field(vec, shape=(E, N, Kb))  # m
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
        self.cl_shear = ti.field(vec, shape=(E, S, Kc))  # m
        self.cl_old_nbr = ti.field(ti.i32, shape=(E, S, Kc))
        self.cl_old_shear = ti.field(vec, shape=(E, S, Kc))
        self.cl_plane_shear = ti.field(vec, shape=(E, S, P))  # m
        self.cl_finger_shear = ti.field(vec, shape=(E, S, 2))  # m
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

    def _alloc_gripper(self, E: int, N: int) -> None:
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
        self.bead_finger_shear = ti.field(vec, shape=(E, N, 2))  # m
        self.bf_force = ti.field(vec, shape=(E, N, 2))  # force of each bead on each finger, N
        self.bf_point = ti.field(vec, shape=(E, N, 2))  # its contact point on the finger, m
        self.tac_net = ti.field(vec, shape=(E, 2))  # tactile readout, finger frame: net force, N
        self.tac_force = ti.field(vec, shape=(E, 2))  # the largest grouped contact's force, N
        self.tac_point = ti.field(vec, shape=(E, 2))  # and its point, m
        self.tac_count = ti.field(ti.i32, shape=(E, 2))  # grouped contacts
        if self.model.tactile_mean:
            # sums over the substeps of a step (finger frame): each bead's force on each finger, N, and
            # its contact point weighted by the force's magnitude (x, y, z: N m; w: N); the object's
            # grouped contact the same; the substeps summed
            vec4 = ti.types.vector(4, ti.f32)
            self.bf_sum = ti.field(vec, shape=(E, N, 2))
            self.bf_psum = ti.field(vec4, shape=(E, N, 2))
            self.obj_fsum = ti.field(vec, shape=(E, 2))
            self.obj_psum = ti.field(vec4, shape=(E, 2))
            self.tac_substeps = ti.field(ti.i32, shape=E)
            self.tacm_net = ti.field(vec, shape=(E, 2))  # the step-mean reading, as tac_*
            self.tacm_force = ti.field(vec, shape=(E, 2))
            self.tacm_point = ti.field(vec, shape=(E, 2))
            self.tacm_count = ti.field(ti.i32, shape=(E, 2))
        if not self.model.has_object:  # the finger kernels read these; keep them defined
            self.gr_object_force.fill(0)

    # ----------------------------------------------------------------------------------------------
    # Beads, one env at a time or all
    @ti.kernel
    def _write_env(self, e: ti.i32, par: ti.i32, x: ti.types.ndarray(), v: ti.types.ndarray(), w: ti.types.ndarray()):
        for i in range(x.shape[0]):
            for c in ti.static(range(3)):
                self.x[par, e, i][c] = x[i, c]
                self.v[par, e, i][c] = v[i, c]
                self.w[par, e, i][c] = w[i, c]
            self.nbr_count[e, i] = 0
            if ti.static(self.model.has_object):
                self.bc_count[e, i] = 0
            for p in range(self.wall_shear.shape[2]):
                self.wall_shear[e, i, p] = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(self.model.has_gripper):
                for f in ti.static(range(2)):
                    self.bead_finger_shear[e, i, f] = ti.Vector([0.0, 0.0, 0.0])

    @ti.kernel
    def _write_history(self, e: ti.i32, count: ti.types.ndarray(), nbr: ti.types.ndarray(),
                       shear: ti.types.ndarray(), wall_shear: ti.types.ndarray(), x_ref: ti.types.ndarray()):
        for i in range(count.shape[0]):
            self.nbr_count[e, i] = count[i]
            for k in range(self.model.max_nbr):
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
            for k in range(self.model.max_bc):
                self.bc_nbr[e, i, k] = nbr[i, k]
                for c in ti.static(range(3)):
                    self.bc_shear[e, i, k][c] = shear[i, k, c]

    def write_beads(self, e: int, x: np.ndarray, v: np.ndarray, w: np.ndarray) -> None:
        """Overwrite env e's beads at the current buffer: x (N, 3) m, v (N, 3) m/s, w (N, 3) rad/s;
        their lists and their wall and finger histories are emptied."""
        self._write_env(e, self.cur, _f32(x), _f32(v), _f32(w))
        if self.model.has_gripper:  # moved beads: their finger contacts start afresh
            self.clear_finger_history(e)

    def write_history(self, e: int, history: dict) -> bool:
        """Restore env e's bead lists and histories from ``history`` (as :meth:`history` gives them,
        without the env axis). Returns False when the scene has an object and ``history`` holds no
        bead–clump lists (a bed saved without an object): those lists must then be built afresh."""
        self._write_history(e, np.ascontiguousarray(history["nbr_count"], dtype=np.int32),
                            np.ascontiguousarray(history["nbr"], dtype=np.int32), _f32(history["shear"]),
                            _f32(history["wall_shear"]), _f32(history["x_ref"]))
        if self.model.poly and "radius" in history:
            self.write_radii(e, history["radius"])
        if self.model.has_fixed:
            self.write_fixed(e, history.get("fixed", np.zeros(self.model.n_beads, np.int32)))
        if self.model.cylinders and "cyl_on" in history:
            self.write_walls(e, history["cyl_on"])
        if self.model.has_object:
            if "bc_count" not in history:
                return False
            self._write_bead_clump_history(e, np.ascontiguousarray(history["bc_count"], dtype=np.int32),
                                           np.ascontiguousarray(history["bc_nbr"], dtype=np.int32),
                                           _f32(history["bc_shear"]))
        return True

    def write_fixed(self, e: int, fixed) -> None:
        """Mark env e's fixed beads: ``fixed`` (N,) bool or 0/1 (``bed.fixed_beads`` scenes)."""
        a = np.zeros(self.fixed.shape[1], np.int32)
        a[: self.model.n_beads] = np.asarray(fixed).astype(bool)
        col = self.fixed.to_numpy()
        col[e] = a
        self.fixed.from_numpy(col)

    def write_radii(self, e: int, radii) -> None:
        """Set env e's bead radii (N,) m (polydisperse scenes); each mass is ρ 4/3 π r³."""
        r = np.asarray(radii, dtype=np.float64)
        for name, val in (("rad", r), ("mass", self.model.density * 4.0 / 3.0 * math.pi * r**3)):
            f = getattr(self, name)
            a = f.to_numpy()
            a[e, : self.model.n_beads] = val
            f.from_numpy(a)

    def write_walls(self, e: int, on) -> None:
        """Which cylinder walls env e has: ``on`` (C,) bool or 0/1."""
        a = self.cyl_on.to_numpy()
        a[e] = np.asarray(on).astype(bool)
        self.cyl_on.from_numpy(a)

    def beads(self) -> dict[str, np.ndarray]:
        """Current x (m), v (m/s), w (rad/s) as (E, N, 3) float32 arrays; with polydisperse beads also
        their radius (E, N) m."""
        n = self.model.n_beads
        out = {name: getattr(self, name).to_numpy()[self.cur, :, :n] for name in ("x", "v", "w")}
        if self.model.poly:
            out["radius"] = self.rad.to_numpy()[:, :n]
        return out

    def history(self) -> dict[str, np.ndarray]:
        """Contact lists and tangential history of every env (restorable with :meth:`write_history`):
        nbr_count (E, N), nbr (E, N, K), shear (E, N, K, 3) m, wall_shear (E, N, P, 3) m, x_ref
        (E, N, 3) m, with an object bc_count (E, N), bc_nbr (E, N, Kb), bc_shear (E, N, Kb, 3) m, with
        ``bed.fixed_beads`` fixed (E, N) (1: held in place) and with cylinder walls cyl_on (E, C) (1: there).
        With ``half`` lists a pair's history lives in its owner's slot; the partner's slot reads it
        negated, as ``full`` lists hold it, so a saved bed is the same either way."""
        md = self.model
        n = md.n_beads
        count, nbr, shear = self.nbr_count.to_numpy()[:, :n], self.nbr.to_numpy()[:, :n], self.shear.to_numpy()[:, :n]
        if md.half_lists:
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
               if md.has_object else {}),
            **({"fixed": self.fixed.to_numpy()[:, :n]} if md.has_fixed else {}),
            **({"cyl_on": self.cyl_on.to_numpy()} if md.cylinders else {}),
        }

    # ----------------------------------------------------------------------------------------------
    # Objects
    @ti.kernel
    def _write_object(self, e: ti.i32, par: ti.i32, local: ti.types.ndarray(), n: ti.i32, mass: ti.f32,
                      inertia: ti.types.vector(3, ti.f32), x: ti.types.vector(3, ti.f32), q: ti.types.vector(4, ti.f32),
                      v: ti.types.vector(3, ti.f32), w: ti.types.vector(3, ti.f32), rmax: ti.f32):
        for s in range(self.model.max_clump):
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

    def write_object(self, e: int, local: np.ndarray, mass: float, inertia, x, q, v=(0, 0, 0), w=(0, 0, 0)) -> None:
        """Place env e's object: clump centres ``local`` (S, 3) in its principal body frame, mass (kg),
        principal inertia (3,) kg m², centre x (m), orientation q (w, x, y, z), velocity, spin (world).
        Its clump spheres' lists and histories are emptied (none is active until a list build)."""
        local = np.ascontiguousarray(local, dtype=np.float32)
        if len(local) > self.model.max_clump:
            raise ValueError(f"object has {len(local)} clump spheres; this scene holds at most {self.model.max_clump}")
        rmax = float(np.linalg.norm(local.astype(np.float64), axis=1).max()) if len(local) else 0.0
        self._write_object(e, self.cur, local, len(local), float(mass), _vec(inertia), _vec(x), _vec(q, 4), _vec(v),
                           _vec(w), rmax)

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
            for k in range(self.model.max_nbr_clump):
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
        """Clump-sphere contact lists and history of every env: cl_nbr_count (E, S), cl_nbr (E, S, Kc),
        cl_shear (E, S, Kc, 3) m, cl_plane_shear (E, S, P, 3) m, cl_finger_shear (E, S, 2, 3) m,
        cl_x_ref (E, S, 3) m."""
        return {k: getattr(self, k).to_numpy() for k in self._CLUMP_HISTORY}

    def set_object_history(self, e: int, hist: dict) -> None:
        """Restore env e's clump contact history (arrays without the env axis), after set_object."""
        a = [np.ascontiguousarray(hist[k], dtype=np.int32 if k.endswith(("count", "nbr")) else np.float32)
             for k in self._CLUMP_HISTORY]
        self._write_clump_history(e, *a)

    # ----------------------------------------------------------------------------------------------
    # Gripper
    @ti.kernel
    def clear_finger_history(self, e: ti.i32):
        """Empty env e's finger contacts: histories and forces, of its beads and clump spheres."""
        for i in range(self.bead_finger_shear.shape[1]):
            for f in ti.static(range(2)):
                self.bead_finger_shear[e, i, f] = ti.Vector([0.0, 0.0, 0.0])
                self.bf_force[e, i, f] = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.model.has_object):
            for s in range(self.model.max_clump):
                for f in ti.static(range(2)):
                    self.cl_finger_shear[e, s, f] = ti.Vector([0.0, 0.0, 0.0])
                    self.cl_finger_force[e, s, f] = ti.Vector([0.0, 0.0, 0.0])

    def write_gripper(self, e: int, pos, yaw: float, opening: float) -> None:
        """Place env e's gripper at rest: tip-level centre pos (m), yaw (rad), opening (m). Its
        contact histories are not touched (see :meth:`clear_finger_history`)."""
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
        """pos (E, 3) m, yaw (E,) rad, opening (E,) m, moving (E,) bool, closing (E,) bool, stalls (E,),
        object_force (E, 2, 3) N (world)."""
        return {
            "pos": self.gr_pos.to_numpy(), "yaw": self.gr_yaw.to_numpy(), "opening": self.gr_open.to_numpy(),
            "moving": self.gr_steps_left.to_numpy() > 0, "closing": self.gr_closing.to_numpy() > 0,
            "stalls": self.gr_stalls.to_numpy(), "object_force": self.gr_object_force.to_numpy(),
        }

    def tactile(self, mean: bool = False) -> dict[str, np.ndarray]:
        """Readout of the last substep (or, with ``mean``, averaged over the last step's substeps),
        finger frame: net (E, 2, 3) N, force (E, 2, 3) N and point (E, 2, 3) m of the largest grouped
        contact, count (E, 2)."""
        p = "tacm_" if mean else "tac_"
        return {k: getattr(self, p + k).to_numpy() for k in ("net", "force", "point", "count")}

    @ti.kernel
    def clear_tactile_sums(self, active: ti.template()):
        """Empty the step sums of the envs marked in ``active`` (the start of a step)."""
        for e, i in ti.ndrange(self.model.n_envs, self.bf_sum.shape[1]):
            if active[e]:
                for f in ti.static(range(2)):
                    self.bf_sum[e, i, f] = ti.Vector([0.0, 0.0, 0.0])
                    self.bf_psum[e, i, f] = ti.Vector([0.0, 0.0, 0.0, 0.0])
                    if i == 0:
                        self.obj_fsum[e, f] = ti.Vector([0.0, 0.0, 0.0])
                        self.obj_psum[e, f] = ti.Vector([0.0, 0.0, 0.0, 0.0])
                if i == 0:
                    self.tac_substeps[e] = 0

    # ----------------------------------------------------------------------------------------------
    # A saved (banked) bed: the beads, their lists and contact history, the object and its clump
    # history, the gripper's pose; restored as a fresh start (the gripper at rest, no finger history)
    def bed_snapshot(self, object_index: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Every env's saved bed, arrays with a leading env axis: x, v, w (:meth:`state`), the lists
        and histories (:meth:`history`); with an object ``object_index`` (E,) (the shape's index in
        ``objects.shapes``, given by the caller), obj_x, obj_q, obj_v, obj_w (:meth:`object_state`)
        and the clump lists (:meth:`object_history`); with a gripper gr_pos (E, 3) m, gr_yaw (E,)
        rad, gr_open (E,) m. :meth:`bed_object`, :meth:`bed_gripper` and
        :meth:`geodem.engine.BeadEngine.restore_bed` read one env's of it back."""
        snap = dict(self.beads())
        snap.update(self.history())
        if self.model.has_object:
            snap["object_index"] = np.asarray(object_index)
            snap.update({"obj_" + k: v for k, v in self.object_state().items() if k != "L"})
            snap.update(self.object_history())
        if self.model.has_gripper:
            st = self.gripper_state()
            snap.update(gr_pos=st["pos"], gr_yaw=st["yaw"], gr_open=st["opening"])
        return snap

    @staticmethod
    def bed_object(bed: dict) -> tuple | None:
        """The object of one env's saved bed: (shape index, x, q, v, w), or None without one."""
        if "object_index" not in bed:
            return None
        return int(bed["object_index"]), bed["obj_x"], bed["obj_q"], bed["obj_v"], bed["obj_w"]

    @staticmethod
    def bed_gripper(bed: dict) -> tuple | None:
        """The gripper pose of one env's saved bed: (pos, yaw, opening), or None without one."""
        if "gr_pos" not in bed:
            return None
        return bed["gr_pos"], float(bed["gr_yaw"]), float(bed["gr_open"])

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
        "tac_net", "tac_force", "tac_point", "tac_count", "fixed", "cyl_on", "rad", "mass",
        "bf_sum", "bf_psum", "obj_fsum", "obj_psum", "tac_substeps", "tacm_net", "tacm_force", "tacm_point",
        "tacm_count",
    )

    def _state_fields(self):
        names = [n for n in self._BUFFERED + self._PER_ENV if hasattr(self, n)]
        return [(n, getattr(self, n), n in self._BUFFERED) for n in names]

    def env_states(self, ids) -> list[dict[str, np.ndarray]]:
        """The whole state of each env in ``ids`` (beads, lists and every contact history, object,
        gripper and its motion, tactile readout, rebuild flag), as numpy arrays keyed by field name,
        without the env (and buffer) axis: restorable with :meth:`set_env_states`."""
        ids = [int(e) for e in ids]
        out = [{} for _ in ids]
        for name, f, buffered in self._state_fields():
            a = f.to_numpy()
            a = a[self.cur] if buffered else a
            for k, e in enumerate(ids):
                out[k][name] = a[e].copy()
        return out

    def set_env_states(self, ids, states) -> None:
        """Write whole env states taken by :meth:`env_states` (one per env id); the other envs are
        not touched. What is derived from them (mirror slots, the rebuild count) is the solver's
        (:meth:`geodem.engine.BeadEngine.set_env_states`)."""
        for name, f, buffered in self._state_fields():
            a = f.to_numpy()
            part = a[self.cur] if buffered else a
            for e, st in zip(ids, states):
                part[e] = st[name]
            f.from_numpy(a)


def _f32(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


def _vec(a, n: int = 3):
    return ti.Vector([float(c) for c in np.asarray(a, dtype=np.float64).reshape(n)])
