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

from .config import SceneConfig
from .contact import pair_law
from .errors import SimulationError
from .kernels.dynamics import ERR_OVERLAP, ERR_SPEED, advance_bead
from .kernels.grid import ERR_LIST_OVERFLOW, build_grid_env, build_list_bead
from .kernels.guards import report_guard

__all__ = ["BeadEngine"]

ERR_BARRIER = 4
_N_CODES = 5
_SPIN_LIMIT = 2_000_000_000  # ≈ 30 s of spinning: a worker that never arrives is an error, not a hang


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


@ti.data_oriented
class BeadEngine:
    """Fields and kernels for ``num_envs`` beds of ``count`` beads (f32, SI units)."""

    def __init__(self, cfg: SceneConfig, threads: int, driver: str):
        bed, sim, mat = cfg.bed, cfg.sim, cfg.bead
        self.driver = driver
        self.workers = max(1, int(threads)) if driver == "cpu" else 1
        self.n_envs = E = sim.num_envs
        self.n_beads = bed.count  # beads per env (0 for a table without beads)
        N = max(1, bed.count)  # allocation size: Taichi fields cannot be empty
        self.max_nbr = K = sim.max_neighbors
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
        self.law_bw = pair_law(mat, cfg.wall, r_star=r, m_star=self.mass)
        self.planes = _planes(cfg)
        n_planes = max(1, len(self.planes))
        # Grid over the box footprint and its height; cells are at least one list cut-off wide.
        self.ncell_x = max(1, int(bed.container_x_m // cut))
        self.ncell_y = max(1, int(bed.container_y_m // cut))
        self.ncell_z = max(1, int(bed.container_height_m // cut))
        self.inv_cell = ti.Vector([self.ncell_x / bed.container_x_m, self.ncell_y / bed.container_y_m,
                                   self.ncell_z / bed.container_height_m])
        self.n_cells = self.ncell_x * self.ncell_y * self.ncell_z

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
        # Cell grid, per env
        self.bead_cell = ti.field(ti.i32, shape=(E, N))
        self.cell_start = ti.field(ti.i32, shape=(E, self.n_cells + 1))
        self.cell_fill = ti.field(ti.i32, shape=(E, self.n_cells))
        self.cell_beads = ti.field(ti.i32, shape=(E, N))
        # Rebuild flags, guards and the barrier
        self.need_rebuild = ti.field(ti.i32, shape=E)
        self.building = ti.field(ti.i32, shape=E)
        self.n_need = ti.field(ti.i32, shape=())
        self.err_code = ti.field(ti.i32, shape=())
        # per guard code: lowest env * n_beads + bead that tripped it, and the largest value seen
        self.err_where = ti.field(ti.i32, shape=_N_CODES)
        self.err_value = ti.field(ti.f32, shape=_N_CODES)
        self.stop = ti.field(ti.i32, shape=())
        self.barrier_count = ti.field(ti.i32, shape=())
        self.steps_done = ti.field(ti.i32, shape=())
        self.cur = 0  # buffer holding the current state
        self.need_rebuild.fill(1)
        self.n_need[None] = E
        self._clear_guards()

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
    def _run_fused(self, n_sub: ti.i32, cur: ti.i32):
        ti.loop_config(block_dim=1)
        for w in range(self.workers):
            total = self.n_envs * self.n_beads
            lo = w * total // self.workers
            hi = (w + 1) * total // self.workers
            k = 0
            done = 0
            for s in range(n_sub):
                rebuild = self.n_need[None] > 0
                stop = self.err_code[None] != 0
                k += 1
                self._barrier(k)
                if stop:
                    break
                par = (cur + s) % 2
                if rebuild:
                    for e in range(self.n_envs):
                        if e % self.workers == w:
                            self.building[e] = self.need_rebuild[e]
                            self.need_rebuild[e] = 0
                            if self.building[e]:
                                build_grid_env(self, e, par)
                    if w == 0:
                        self.n_need[None] = 0
                    k += 1
                    self._barrier(k)
                    for flat in range(lo, hi):
                        e = flat // self.n_beads
                        if self.building[e]:
                            build_list_bead(self, e, flat % self.n_beads, par)
                    k += 1
                    self._barrier(k)
                for flat in range(lo, hi):
                    advance_bead(self, flat // self.n_beads, flat % self.n_beads, par)
                k += 1
                self._barrier(k)
                done += 1
            if w == 0:
                self.steps_done[None] = done

    # ----------------------------------------------------------------------------------------------
    # Phase-by-phase driver
    @ti.kernel
    def _phase_begin(self):
        # A serial snapshot, so that every later phase of this substep sees the same decision.
        self.stop[None] = self.err_code[None] != 0
        if not self.stop[None]:
            self.steps_done[None] += 1

    @ti.kernel
    def _phase_grid(self, par: ti.i32):
        for e in range(self.n_envs):
            if not self.stop[None]:
                self.building[e] = self.need_rebuild[e]
                self.need_rebuild[e] = 0
                if self.building[e]:
                    build_grid_env(self, e, par)

    @ti.kernel
    def _phase_lists(self, par: ti.i32):
        for e, i in ti.ndrange(self.n_envs, self.n_beads):
            if not self.stop[None] and self.building[e]:
                build_list_bead(self, e, i, par)

    @ti.kernel
    def _phase_forces(self, par: ti.i32):
        for e, i in ti.ndrange(self.n_envs, self.n_beads):
            if not self.stop[None]:
                advance_bead(self, e, i, par)

    # ----------------------------------------------------------------------------------------------
    def run(self, n_sub: int) -> int:
        """Advance every env by up to ``n_sub`` substeps and return how many ran: a tripped guard
        stops the run after the substep that tripped it (then call :meth:`check`)."""
        if n_sub <= 0:
            return 0
        if self.driver == "cpu":
            self.barrier_count[None] = 0
            self._run_fused(n_sub, self.cur)
            done = int(self.steps_done[None])
        else:
            self.steps_done[None] = 0
            for s in range(n_sub):
                par = (self.cur + s) % 2
                self._phase_begin()
                self._phase_grid(par)
                self._phase_lists(par)
                self._phase_forces(par)
            done = int(self.steps_done[None])
            if int(self.err_code[None]) == 0:
                self.n_need[None] = 0
        self.cur = (self.cur + done) % 2
        return done

    def check(self) -> None:
        """Raise SimulationError for the most severe guard that tripped (and clear the guards).

        Severity order: barrier > list overflow > overlap > speed. The message names the lowest env
        and bead that tripped it and the largest offending value, so it is the same on every run.
        """
        code = int(self.err_code[None])
        if code == 0:
            return
        where = int(self.err_where[code])
        e, i = divmod(where, max(1, self.n_beads))
        value = float(self.err_value[code])
        count = int(value)
        self._clear_guards()
        if code == ERR_SPEED:
            msg = (f"bead {i} of env {e} went faster than sim.max_speed_m_s = {math.sqrt(self.max_speed2):g} m/s "
                   f"(largest speed {value:.3g} m/s): unstable run, lower sim.dt_s or soften the contact")
        elif code == ERR_OVERLAP:
            msg = (f"bead {i} of env {e} overlaps more than sim.max_overlap_fraction × r = {self.max_overlap:.3g} m "
                   f"(largest overlap {value:.3g} m): beads pushed through each other or a wall")
        elif code == ERR_LIST_OVERFLOW:
            msg = (f"bead {i} of env {e} has more neighbours within the list cut-off than sim.max_neighbors = "
                   f"{self.max_nbr} (up to {count}); raise sim.max_neighbors to at least {count}")
        else:
            msg = "the CPU workers lost each other at a barrier (more workers than free cores?)"
        raise SimulationError(msg)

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
            for p in range(self.wall_shear.shape[2]):
                self.wall_shear[e, i, p] = ti.Vector([0.0, 0.0, 0.0])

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

    def set_env(self, e: int, x: np.ndarray, v: np.ndarray, w: np.ndarray, history: dict | None = None) -> None:
        """Overwrite env e's beads (arrays (N, 3), SI). Without ``history`` contacts start fresh."""
        f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
        self._write_env(e, self.cur, f32(x), f32(v), f32(w))
        if history is None:
            if int(self.need_rebuild[e]) == 0:
                self.need_rebuild[e] = 1
                self.n_need[None] = int(self.n_need[None]) + 1
        else:
            self._write_history(e, np.ascontiguousarray(history["nbr_count"], dtype=np.int32),
                                np.ascontiguousarray(history["nbr"], dtype=np.int32), f32(history["shear"]),
                                f32(history["wall_shear"]), f32(history["x_ref"]))
            if int(self.need_rebuild[e]) == 1:  # the restored lists are valid as they are
                self.need_rebuild[e] = 0
                self.n_need[None] = int(self.n_need[None]) - 1

    def state(self) -> dict[str, np.ndarray]:
        """Current x, v, w as (E, N, 3) float32 arrays."""
        return {name: getattr(self, name).to_numpy()[self.cur, :, : self.n_beads] for name in ("x", "v", "w")}

    def history(self) -> dict[str, np.ndarray]:
        """Contact lists and tangential history of every env (restorable with ``set_env``)."""
        n = self.n_beads
        return {
            "nbr_count": self.nbr_count.to_numpy()[:, :n],
            "nbr": self.nbr.to_numpy()[:, :n],
            "shear": self.shear.to_numpy()[:, :n],
            "wall_shear": self.wall_shear.to_numpy()[:, :n],
            "x_ref": self.x_ref.to_numpy()[:, :n],
        }
