"""The bead engine's solver: the drivers that advance a :class:`~geodem.state.State` by the
constants of its :class:`~geodem.model.Model`, the guards, and which envs run.

:class:`BeadEngine` holds ``model`` (what the scene derives once from its config), ``state`` (the
arrays that evolve; a saved env and a saved bed are defined there) and the solver's own fields: the
guards (:class:`Guards`), the barrier, the active envs. No kernel ever reads across envs, so contact
between envs is impossible by construction. The kernels (:mod:`geodem.kernels`) receive the model
(``md``), the state (``st``) and the guards (``gd``) they read.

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

from .config import SceneConfig
from .errors import SimulationError
from .kernels.dynamics import ERR_OVERLAP, ERR_SPEED, advance_bead, advance_clump, pair_forces
from .kernels.grid import ERR_LIST_OVERFLOW, ERR_SLOT_OVERFLOW, build_grid_env, build_list_bead, build_list_clump, \
    build_mirror
from .kernels.gripper import add_object_tactile, read_tactile, read_tactile_mean, update_gripper
from .kernels.guards import report_guard
from .kernels.rigid import integrate_object, update_clump_sphere
from .model import Model
from .state import State

__all__ = ["BeadEngine", "Guards"]

ERR_BARRIER = 5
_N_CODES = 6
_SPIN_LIMIT = 2_000_000_000  # ≈ 30 s of spinning: a worker that never arrives is an error, not a hang
# The fused CPU driver runs many envs in blocks of at most this many beads and clump spheres (at
# least one env), one block after another for the whole call, so that a block's working set stays in
# cache. Measured (settle bed, 2 threads, 1000 substeps): one 4000-bead env 9.2e6 particle-steps/s;
# 16 envs in one launch 8.0e6, in blocks of 4 envs 8.8e6, one env per block 9.9e6
_BLOCK_ITEMS = 6_000


@ti.data_oriented
class Guards:
    """What the kernels report when a run goes wrong (:func:`geodem.kernels.guards.report_guard`):
    the most severe code that tripped and, per code, the lowest env * (N + S) + item that tripped it
    and the largest offending value (m/s, m, or a count)."""

    def __init__(self):
        self.err_code = ti.field(ti.i32, shape=())
        self.err_where = ti.field(ti.i32, shape=_N_CODES)
        self.err_value = ti.field(ti.f32, shape=_N_CODES)

    def clear(self) -> None:
        self.err_code[None] = 0
        self.err_where.fill(2**31 - 1)
        self.err_value.fill(0.0)


@ti.data_oriented
class BeadEngine:
    """The solver of ``num_envs`` beds of ``count`` beads (f32, SI units): ``model``, ``state``,
    the drivers and the guards."""

    def __init__(self, cfg: SceneConfig, threads: int, driver: str, max_clump: int = 0, ref_object_mass: float = 0.1):
        self.driver = driver
        self.workers = max(1, int(threads)) if driver == "cpu" else 1
        self.model = md = Model(cfg, max_clump=max_clump, ref_object_mass=ref_object_mass)
        self.state = State(md)
        E = md.n_envs
        # The solver's fields: the envs building their lists this substep, the guards, the barrier
        self.building = ti.field(ti.i32, shape=E)
        self.guards = Guards()
        self.stop = ti.field(ti.i32, shape=())
        self.barrier_count = ti.field(ti.i32, shape=())
        self.steps_done = ti.field(ti.i32, shape=())
        # The envs a run advances (the others keep their state and their time): ids and a mask
        self.active_ids = ti.field(ti.i32, shape=E)
        self.active = ti.field(ti.i32, shape=E)
        self.carry = ti.field(ti.i32, shape=E)  # envs whose state must move to the other buffer
        self.tac_clear = ti.field(ti.i32, shape=E)  # envs whose step-mean tactile sums start afresh
        self.n_active = E
        self.active_ids.from_numpy(np.arange(E, dtype=np.int32))
        self.active.fill(1)
        self.guards.clear()

    # The model's figures the scene reads
    @property
    def n_beads(self) -> int:
        return self.model.n_beads

    @property
    def mass(self) -> float:
        return self.model.mass

    @property
    def inertia(self) -> float:
        return self.model.inertia

    @property
    def radius(self) -> float:
        return self.model.radius

    @property
    def skin(self) -> float:
        return self.model.skin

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
                report_guard(self.model, self.guards, ERR_BARRIER, 0, 0, 0.0)
                break

    @ti.kernel
    def _run_fused(self, n_sub: ti.i32, cur: ti.i32, n_act: ti.i32):
        ti.loop_config(block_dim=1)
        for w in range(self.workers):
            # each worker takes an equal share of the beads and an equal share of the clump spheres
            # (a sphere costs more than a bead: one contiguous split would load the last worker)
            nb = self.model.n_beads
            nc = self.model.n_clump_items
            lo = w * (n_act * nb) // self.workers
            hi = (w + 1) * (n_act * nb) // self.workers
            clo = w * (n_act * nc) // self.workers
            chi = (w + 1) * (n_act * nc) // self.workers
            k = 0
            done = 0
            for s in range(n_sub):
                rebuild = self.state.n_need[None] > 0
                stop = self.guards.err_code[None] != 0
                par = (cur + s) % 2
                if ti.static(self.model.has_object):
                    if not stop:
                        for flat in range(clo, chi):
                            update_clump_sphere(self.state, self.active_ids[flat // nc], flat % nc, par, rebuild)
                k += 1
                self._barrier(k)
                if stop:
                    break
                if rebuild:
                    for a in range(n_act):
                        if a % self.workers == w:
                            e = self.active_ids[a]
                            self.building[e] = self.state.need_rebuild[e]
                            self.state.need_rebuild[e] = 0
                            if self.building[e]:
                                build_grid_env(self.model, self.state, e, par)
                    if w == 0:
                        self.state.n_need[None] = 0
                    k += 1
                    self._barrier(k)
                    for flat in range(lo, hi):
                        e = self.active_ids[flat // nb]
                        if self.building[e]:
                            build_list_bead(self.model, self.state, self.guards, e, flat % nb, par)
                    if ti.static(self.model.has_object):
                        for flat in range(clo, chi):
                            e = self.active_ids[flat // nc]
                            if self.building[e]:
                                build_list_clump(self.model, self.state, self.guards, e, flat % nc, par)
                    k += 1
                    self._barrier(k)
                    if ti.static(self.model.half_lists):
                        for flat in range(lo, hi):
                            e = self.active_ids[flat // nb]
                            if self.building[e]:
                                build_mirror(self.model, self.state, e, flat % nb)
                        k += 1
                        self._barrier(k)
                if ti.static(self.model.half_lists):
                    for flat in range(lo, hi):
                        pair_forces(self.model, self.state, self.active_ids[flat // nb], flat % nb, par)
                    k += 1
                    self._barrier(k)
                record = s == n_sub - 1
                for flat in range(lo, hi):
                    advance_bead(self.model, self.state, self.guards, self.active_ids[flat // nb], flat % nb, par,
                                 record)
                if ti.static(self.model.has_object):
                    for flat in range(clo, chi):
                        advance_clump(self.model, self.state, self.guards, self.active_ids[flat // nc], flat % nc,
                                      par, record)
                k += 1
                self._barrier(k)
                if ti.static(self.model.has_object or self.model.has_gripper):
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
        if j < self.model.n_beads:
            build_list_bead(self.model, self.state, self.guards, e, j, par)
        else:
            if ti.static(self.model.has_object):
                build_list_clump(self.model, self.state, self.guards, e, j - self.model.n_beads, par)

    @ti.func
    def _advance_item(self, e, j, par, record):
        if j < self.model.n_beads:
            advance_bead(self.model, self.state, self.guards, e, j, par, record)
        else:
            if ti.static(self.model.has_object):
                advance_clump(self.model, self.state, self.guards, e, j - self.model.n_beads, par, record)

    @ti.func
    def _advance_body(self, e, par):
        if ti.static(self.model.has_object):
            integrate_object(self.model, self.state, e, par)
        if ti.static(self.model.has_gripper):
            if ti.static(self.model.tactile_mean):  # this substep's object contacts, before the fingers move
                add_object_tactile(self.model, self.state, e)
            update_gripper(self.model, self.state, e)

    # ----------------------------------------------------------------------------------------------
    # Phase-by-phase driver
    @ti.kernel
    def _phase_begin(self):
        # A serial snapshot, so that every later phase of this substep sees the same decision.
        self.stop[None] = self.guards.err_code[None] != 0
        if not self.stop[None]:
            self.steps_done[None] += 1

    @ti.kernel
    def _phase_clumps(self, par: ti.i32):
        for e, s in ti.ndrange(self.model.n_envs, self.model.n_clump_items):
            if not self.stop[None] and self.active[e]:
                update_clump_sphere(self.state, e, s, par, self.state.need_rebuild[e])

    @ti.kernel
    def _phase_grid(self, par: ti.i32):
        for e in range(self.model.n_envs):
            if not self.stop[None] and self.active[e]:
                self.building[e] = self.state.need_rebuild[e]
                self.state.need_rebuild[e] = 0
                if self.building[e]:
                    build_grid_env(self.model, self.state, e, par)

    @ti.kernel
    def _phase_lists(self, par: ti.i32):
        for e, j in ti.ndrange(self.model.n_envs, self.model.n_beads + self.model.n_clump_items):
            if not self.stop[None] and self.active[e] and self.building[e]:
                self._list_item(e, j, par)

    @ti.kernel
    def _phase_mirror(self):
        for e, i in ti.ndrange(self.model.n_envs, self.model.n_beads):
            if not self.stop[None] and self.active[e] and self.building[e]:
                build_mirror(self.model, self.state, e, i)

    @ti.kernel
    def _phase_pairs(self, par: ti.i32):
        for e, i in ti.ndrange(self.model.n_envs, self.model.n_beads):
            if not self.stop[None] and self.active[e]:
                pair_forces(self.model, self.state, e, i, par)

    @ti.kernel
    def _mirror_env(self, e: ti.i32):
        for i in range(self.model.n_beads):
            build_mirror(self.model, self.state, e, i)

    @ti.kernel
    def _phase_forces(self, par: ti.i32, record: ti.i32):
        for e, j in ti.ndrange(self.model.n_envs, self.model.n_beads + self.model.n_clump_items):
            if not self.stop[None] and self.active[e]:
                self._advance_item(e, j, par, record)

    @ti.kernel
    def _phase_bodies(self, par: ti.i32):
        for e in range(self.model.n_envs):
            if not self.stop[None] and self.active[e]:
                self._advance_body(e, par)

    @ti.kernel
    def _tactile(self):
        for e in range(self.model.n_envs):
            read_tactile(self.model, self.state, e, 0)
            read_tactile(self.model, self.state, e, 1)
            if ti.static(self.model.tactile_mean):  # an env that did not run reads its old sums again
                read_tactile_mean(self.model, self.state, e, 0)
                read_tactile_mean(self.model, self.state, e, 1)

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
        ids = np.arange(self.model.n_envs, dtype=np.int32) if env_ids is None else np.asarray(env_ids, dtype=np.int32)
        if ids.size == 0:
            return 0
        done = np.zeros(self.model.n_envs, dtype=np.int64)  # substeps each env ran
        if self.driver == "cpu":
            per_block = max(1, _BLOCK_ITEMS // max(1, self.model.n_beads + self.model.n_clump_items))
            for block in np.array_split(ids, -(-ids.size // per_block)):
                self._select(block)
                self.barrier_count[None] = 0
                self._run_fused(n_sub, self.state.cur, self.n_active)
                last = int(self.steps_done[None])
                done[block] = last
                if int(self.guards.err_code[None]) != 0:
                    break  # a tripped guard stops the call: the blocks left run nothing
        else:
            self._select(ids)
            self.steps_done[None] = 0
            for s in range(n_sub):
                par = (self.state.cur + s) % 2
                self._phase_begin()
                if self.model.has_object:
                    self._phase_clumps(par)
                self._phase_grid(par)
                self._phase_lists(par)
                if self.model.half_lists:
                    self._phase_mirror()
                    self._phase_pairs(par)
                self._phase_forces(par, int(s == n_sub - 1))
                if self.model.has_object or self.model.has_gripper:
                    self._phase_bodies(par)
            last = int(self.steps_done[None])
            done[ids] = last
            if int(self.guards.err_code[None]) == 0:
                self.state.n_need[None] = 0
        # every env's state must sit in the buffer that becomes current: the parity of the last
        # block run (all blocks ran ``last`` substeps, unless a guard tripped); others' (idle envs,
        # blocks that ran a different count) move over
        final = (self.state.cur + last) % 2
        carry = ((self.state.cur + done) % 2) != final
        if carry.any():
            self.carry.from_numpy(carry.astype(np.int32))
            self._carry_envs(1 - final)
        self.state.cur = final
        if self.model.has_gripper:
            self._tactile()
        return done[ids]

    def _select(self, ids: np.ndarray) -> None:
        if ids.size != self.n_active or not np.array_equal(self.active_ids.to_numpy()[: ids.size], ids):
            full = np.zeros(self.model.n_envs, dtype=np.int32)
            full[: ids.size] = ids
            self.active_ids.from_numpy(full)
            mask = np.zeros(self.model.n_envs, dtype=np.int32)
            mask[ids] = 1
            self.active.from_numpy(mask)
            self.n_active = int(ids.size)
        # the rebuild count covers the running envs only (idle ones keep their flags for later)
        self.state.n_need[None] = int(self.state.need_rebuild.to_numpy()[ids].sum())

    @ti.kernel
    def _carry_envs(self, src: ti.i32):
        """Copy the state of the envs marked in ``carry`` from buffer src to the other one."""
        for e, i in ti.ndrange(self.model.n_envs, self.state.x.shape[2]):
            if self.carry[e]:
                self.state.x[1 - src, e, i] = self.state.x[src, e, i]
                self.state.v[1 - src, e, i] = self.state.v[src, e, i]
                self.state.w[1 - src, e, i] = self.state.w[src, e, i]
                if ti.static(self.model.has_object):
                    if i == 0:
                        self.state.obj_x[1 - src, e] = self.state.obj_x[src, e]
                        self.state.obj_q[1 - src, e] = self.state.obj_q[src, e]
                        self.state.obj_v[1 - src, e] = self.state.obj_v[src, e]
                        self.state.obj_w[1 - src, e] = self.state.obj_w[src, e]
                        self.state.obj_L[1 - src, e] = self.state.obj_L[src, e]

    def check(self) -> None:
        """Raise SimulationError for the most severe guard that tripped (and clear the guards).

        Severity order: barrier > clump-slot overflow > list overflow > overlap > speed. The message names the
        lowest env and bead that tripped it and the largest offending value, so it is the same on every run.
        """
        code = int(self.guards.err_code[None])
        if code == 0:
            return
        where = int(self.guards.err_where[code])
        e, i = divmod(where, max(1, self.model.n_beads + self.model.n_clump_items))
        value = float(self.guards.err_value[code])
        what = f"bead {i}" if i < self.model.n_beads else f"clump sphere {i - self.model.n_beads} of the object"
        count = int(value)
        self.guards.clear()
        if code == ERR_SPEED:
            msg = (f"{what} of env {e} went faster than sim.max_speed_m_s = {math.sqrt(self.model.max_speed2):g} m/s "
                   f"(largest speed {value:.3g} m/s): unstable run, lower sim.dt_s or soften the contact")
        elif code == ERR_OVERLAP:
            if i < self.model.n_beads:
                limit = f"sim.max_overlap_fraction × r = {self.model.max_overlap:.3g} m"
            else:  # a clump sphere's guard is a fraction of its own radius
                limit = (f"sim.max_overlap_fraction × objects.sphere_radius_m = "
                         f"{self.model.max_overlap_fraction * self.model.clump_radius:.3g} m")
            msg = (f"{what} of env {e} overlaps more than {limit} "
                   f"(largest overlap {value:.3g} m): beads pushed through each other or a wall")
        elif code == ERR_LIST_OVERFLOW:
            if i < self.model.n_beads:
                msg = (f"{what} of env {e} has more beads within the list cut-off than sim.max_neighbors = "
                       f"{self.model.sim_max_nbr} (up to {count}); raise sim.max_neighbors to at least {count}")
            else:
                msg = (f"{what} of env {e} has more beads within the list cut-off than objects.max_neighbors = "
                       f"{self.model.max_nbr_clump} (up to {count}); raise objects.max_neighbors to at least {count}")
        elif code == ERR_SLOT_OVERFLOW:
            msg = (f"{what} of env {e} has more clump spheres within the list cut-off than objects.bead_slots = "
                   f"{self.model.max_bc} (up to {count}); raise objects.bead_slots to at least {count}")
        else:
            msg = "the CPU workers lost each other at a barrier (more workers than free cores?)"
        raise SimulationError(msg, env=None if code == ERR_BARRIER else e)

    # ----------------------------------------------------------------------------------------------
    # Host access (numpy): the state's read/write, and what the solver derives from a write
    @property
    def cur(self) -> int:
        """The buffer holding the current state (:attr:`geodem.state.State.cur`)."""
        return self.state.cur

    def set_env(self, e: int, x: np.ndarray, v: np.ndarray, w: np.ndarray, history: dict | None = None) -> None:
        """Overwrite env e's beads (arrays (N, 3), SI). Without ``history`` contacts start fresh."""
        st = self.state
        st.write_beads(e, x, v, w)
        if history is None:
            self._mark_rebuild(e)
            return
        if not st.write_history(e, history):  # a bed saved without an object: build its lists afresh
            self._mark_rebuild(e)
            return
        # the restored lists are valid as they are; with an object they are rebuilt all the same
        # (set_object asked for it), which decides which clump spheres are active
        if not self.model.has_object and int(st.need_rebuild[e]) == 1:
            st.need_rebuild[e] = 0
            st.n_need[None] = int(st.n_need[None]) - 1
        # lists that no rebuild will replace need their mirror slots derived again, whether or not
        # a rebuild was pending before: the env's old mirror belongs to its old lists
        if self.model.half_lists and int(st.need_rebuild[e]) == 0:
            self._mirror_env(e)

    def history(self) -> dict[str, np.ndarray]:
        """Contact lists and tangential history of every env (:meth:`geodem.state.State.history`)."""
        return self.state.history()

    def restore_bed(self, e: int, bed: dict) -> None:
        """Restore env e's beads and their contact history, and its object's clump history, from one
        env's saved bed (:meth:`geodem.state.State.bed_snapshot`); its object must be placed before
        (set_object), its gripper after (set_gripper)."""
        self.set_env(e, bed["x"], bed["v"], bed["w"], history=bed)
        if self.state.bed_object(bed) is not None:
            self.state.set_object_history(e, bed)

    def set_radii(self, e: int, radii) -> None:
        """Give env e's beads the radii (N,) m (polydisperse scenes); mass and inertia follow."""
        self.state.write_radii(e, radii)

    def set_fixed(self, e: int, fixed) -> None:
        """Hold env e's beads marked in ``fixed`` (N,) in place (``bed.fixed_beads`` scenes)."""
        self.state.write_fixed(e, fixed)

    def set_walls(self, e: int, on) -> None:
        """Give env e the cylinder walls marked in ``on`` (C,) and remove the others. With an object the
        lists are rebuilt (which clump spheres are near a wall is decided there)."""
        self.state.write_walls(e, on)
        if self.model.has_object:
            self._mark_rebuild(e)

    # Objects
    def set_object(self, e: int, local: np.ndarray, mass: float, inertia, x, q, v=(0, 0, 0), w=(0, 0, 0)) -> None:
        """Place env e's object (:meth:`geodem.state.State.write_object`); its lists are rebuilt."""
        self.state.write_object(e, local, mass, inertia, x, q, v, w)
        self._mark_rebuild(e)

    def object_state(self) -> dict[str, np.ndarray]:
        return self.state.object_state()

    def set_object_free(self, e: int, free: bool) -> None:
        self.state.set_object_free(e, free)

    def object_history(self) -> dict[str, np.ndarray]:
        return self.state.object_history()

    def set_object_history(self, e: int, hist: dict) -> None:
        self.state.set_object_history(e, hist)

    # Gripper
    def set_gripper(self, e: int, pos, yaw: float, opening: float) -> None:
        """Place env e's gripper (tip-level centre pos (m), yaw (rad), opening (m)) at rest; the
        fingers' contacts start afresh (no tangential history). With an object the lists are rebuilt
        (which clump spheres are near a finger is decided there)."""
        self.state.clear_finger_history(e)
        if self.model.has_object:
            self._mark_rebuild(e)
        self.state.write_gripper(e, pos, yaw, opening)

    def command_move(self, e: int, vel, yaw_rate: float, substeps: int) -> None:
        self.state.command_move(e, vel, yaw_rate, substeps)

    def command_close(self, e: int, speed: float) -> None:
        self.state.command_close(e, speed)

    def gripper_state(self) -> dict[str, np.ndarray]:
        return self.state.gripper_state()

    def clear_tactile_sums(self, ids: np.ndarray) -> None:
        """Start the step-mean tactile sums of the envs ``ids`` afresh (``gripper.tactile_mean``)."""
        mask = np.zeros(self.model.n_envs, dtype=np.int32)
        mask[np.asarray(ids, dtype=np.int64)] = 1
        self.tac_clear.from_numpy(mask)
        self.state.clear_tactile_sums(self.tac_clear)

    def tactile(self, mean: bool = False) -> dict[str, np.ndarray]:
        return self.state.tactile(mean)

    # Whole-env state
    def env_states(self, ids) -> list[dict[str, np.ndarray]]:
        """The whole state of each env in ``ids`` (:meth:`geodem.state.State.env_states`)."""
        return self.state.env_states(ids)

    def set_env_states(self, ids, states) -> None:
        """Restore whole env states taken by :meth:`env_states` (one per env id); the other envs
        are not touched."""
        ids = [int(e) for e in ids]
        if not ids:
            return
        st = self.state
        st.set_env_states(ids, states)
        if self.model.half_lists:  # derived from the lists
            for e in ids:
                self._mirror_env(e)
        st.n_need[None] = int(st.need_rebuild.to_numpy()[: self.model.n_envs].sum())

    def _mark_rebuild(self, e: int) -> None:
        st = self.state
        if int(st.need_rebuild[e]) == 0:
            st.need_rebuild[e] = 1
            st.n_need[None] = int(st.n_need[None]) + 1
