"""``geodem.Scene``: build a batched granular scene from a config, step it, reset it, read it.

Orchestration only: validation is in ``config``, physics in ``engine`` and ``kernels``, beds in
``beds``. All arrays returned have a leading env dimension; units are SI.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from .beds import BedBank, bead_radii, bed_seed, lattice_positions
from .config import SceneConfig, finger_reach_m, validate, validate_object_step
from .engine import BeadEngine
from .errors import ConfigError, SimulationError
from .runtime import runtime_info
from .state import State

__all__ = ["Scene"]


class Scene:
    """``num_envs`` independent granular beds advanced together.

    config: a :class:`SceneConfig` (validated here; a bad value raises ConfigError).
    driver: ``"cpu"`` (all substeps of a call in one launch, default on CPU) or ``"phases"`` (one
    launch per phase per substep, default on CUDA).
    progress: show a progress bar while a bed bank is being settled.
    """

    def __init__(self, config: SceneConfig | None = None, driver: str | None = None, progress: bool = True):
        self.config = cfg = config if config is not None else SceneConfig()
        validate(cfg)
        info = runtime_info()
        driver = driver or ("cpu" if info.arch == "cpu" else "phases")
        if driver not in ("cpu", "phases") or (driver == "cpu" and info.arch != "cpu"):
            raise ConfigError(f"driver = {driver!r} is not available on {info.arch}: allowed 'phases'"
                              + (" or 'cpu'" if info.arch == "cpu" else ""))
        self.arch, self.threads, self.driver = info.arch, info.threads, driver
        self._shapes, self._clumps = {}, {}
        if cfg.objects.shapes:
            from . import shapes

            for name in cfg.objects.shapes:
                self._shapes[name] = shapes.get(name)
                self._clumps[name] = self._shapes[name].clump(cfg.objects.sphere_radius_m, cfg.objects.spacing_m)
        max_clump = max((len(c) for c in self._clumps.values()), default=0)
        ref_mass = min((sh.mass_kg for sh in self._shapes.values()), default=0.1)
        if self._shapes:
            validate_object_step(cfg, ref_mass)
        self._engine = BeadEngine(cfg, threads=info.threads, driver=driver, max_clump=max_clump,
                                  ref_object_mass=ref_mass)
        self.object_names: list[str | None] = [None] * cfg.sim.num_envs  # the object placed in each env
        self._rng = np.random.default_rng(np.random.SeedSequence([cfg.sim.seed, 0x5EED]))
        self._bank = BedBank(cfg, _settle_bank, progress=progress) if cfg.bed.initial == "settled" else None
        self.substeps = np.zeros(cfg.sim.num_envs, dtype=np.int64)  # substeps since each env's reset
        self.bed_index = np.full(cfg.sim.num_envs, -1, dtype=np.int64)  # bank bed restored per env
        self.reset()

    # ----------------------------------------------------------------------------------------------
    @property
    def num_envs(self) -> int:
        return self.config.sim.num_envs

    @property
    def num_beads(self) -> int:
        """Beads per env."""
        return self.config.bed.count

    @property
    def dt(self) -> float:
        """Substep length, s."""
        return self.config.sim.dt_s

    @property
    def time_s(self) -> np.ndarray:
        """Simulated time since each env's last reset, (num_envs,) s."""
        return self.substeps * self.dt

    @property
    def bead_mass_kg(self) -> float:
        """Mass of a bead of ``bed.bead_radius_m``, kg (every bead's when monodisperse; see :meth:`bead_masses`)."""
        return self._engine.mass

    @property
    def bead_inertia_kg_m2(self) -> float:
        return self._engine.inertia

    # ----------------------------------------------------------------------------------------------
    def step(self, n: int = 1, env_ids=None) -> None:
        """Advance the envs ``env_ids`` (all if None) by ``n`` substeps of ``dt``; the others keep
        their state and their clock, and cost nothing. Each env's result does not depend on which
        others ran beside it. A tripped guard stops only the env that tripped it: the others still
        run their ``n`` substeps, then SimulationError is raised for the first env that tripped (its
        ``envs`` attribute lists all of them, in the order they tripped); a lost barrier, which is no
        one env's, raises at once."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ConfigError(f"n = {n!r} is out of range: allowed an integer >= 0 (substeps)")
        ids = np.arange(self.num_envs) if env_ids is None else np.unique(self._env_ids(env_ids))
        if self.config.gripper.enabled and self.config.gripper.tactile_mean and n > 0:
            self._engine.clear_tactile_sums(ids)  # the step-mean reading covers this call
        target = self.substeps[ids] + int(n)
        tripped: list[SimulationError] = []
        while ids.size:
            left = target - self.substeps[ids]
            if not (left > 0).any():
                break
            sel = ids[left > 0]
            run = int(left[left > 0].min())  # envs that a trip cut short catch up in as few runs as it takes
            done = self._engine.run(run, None if sel.size == self.num_envs else sel)
            self.substeps[sel] += done  # what ran, also when a guard stopped the run early
            try:
                self._engine.check()
            except SimulationError as err:
                if err.env is None:
                    raise
                err.envs = [err.env]
                tripped.append(err)
                keep = ids != err.env  # that env stays where its guard stopped it
                ids, target = ids[keep], target[keep]
        _raise_tripped(tripped)

    def _env_ids(self, env_ids) -> np.ndarray:
        if env_ids is None:
            return np.arange(self.num_envs)
        ids = np.atleast_1d(np.asarray(env_ids.cpu() if hasattr(env_ids, "cpu") else env_ids))
        if ids.dtype == bool:
            ids = np.flatnonzero(ids)
        if ids.size and (not np.issubdtype(ids.dtype, np.integer) or ids.min() < 0 or ids.max() >= self.num_envs):
            raise ConfigError(f"env_ids = {ids.tolist()} is out of range: allowed integers in [0, {self.num_envs - 1}]")
        return ids.astype(np.int64)

    def reset(self, env_ids: Iterable[int] | None = None, beds: Iterable[int] | None = None) -> None:
        """Restore the initial state of the given envs (all if None); other envs are not touched.

        With ``bed.initial == "settled"`` each env gets a bed drawn from the bank (seeded by
        ``sim.seed``, or bank indices ``beds``, one per env id; contact history included).
        Otherwise env e gets a fresh start seeded by
        (seed, e): its object (if any) at the episode layout of index e (``config.layout``, :mod:`geodem.layout`), the
        gripper at the layout's start (inserted at working depth if ``bed.gripper_inserted``, else
        above the box), and the jittered lattice of beads with the sites they occupy removed.
        """
        ids = self._env_ids(env_ids)
        if beds is not None:
            beds = np.atleast_1d(np.asarray(beds))
            if self._bank is None or beds.shape != ids.shape or not np.issubdtype(beds.dtype, np.integer) \
                    or (beds.size and (beds.min() < 0 or beds.max() >= len(self._bank))):
                n = len(self._bank) if self._bank is not None else 0
                raise ConfigError(f"beds = {beds.tolist()} is out of range: allowed one bank index in [0, {n - 1}] "
                                  "per env id (a scene with bed.initial = 'settled')")
        for k, e in enumerate(ids):
            e = int(e)
            if self._bank is not None:
                b = int(self._rng.integers(len(self._bank))) if beds is None else int(beds[k])
                self._restore(e, self._bank.bed(b))
                self.bed_index[e] = b
            else:
                self._fresh(e)
            self.substeps[e] = 0

    def _fresh(self, e: int) -> None:
        from .beds import near_points

        cfg = self.config
        rng = bed_seed(cfg.sim.seed, e)
        blocked = []
        layout = None
        if self._shapes:
            from .layout import make_layout

            for _ in range(50):  # a long object at some yaws would start in a wall or a finger: draw again
                layout = make_layout(e, rng, cfg.objects.shapes, self._shapes, self._clumps,
                                     cfg.objects.sphere_radius_m, (cfg.bed.container_x_m, cfg.bed.container_y_m),
                                     cfg.gripper.max_opening_m, cfg.layout)
                self.set_object([e], layout.object_name, layout.object_pos, layout.object_quat)
                centres, rc = self.clump_spheres(e)
                if self._layout_clear(centres, rc, layout):
                    break
            blocked.append((centres, cfg.bed.bead_radius_m + rc + cfg.bed.lattice_gap_m))
        if cfg.gripper.enabled:
            g = cfg.gripper
            start = (layout.gripper_pos if layout is not None
                     else (0.2 * cfg.bed.container_x_m, 0.5 * cfg.bed.container_y_m, 0.015))
            z_tip = start[2] if cfg.bed.gripper_inserted else cfg.bed.container_height_m
            self.set_gripper([e], (start[0], start[1], z_tip), 0.0)
            origins, _ = self.finger_frames()
            for k in range(2):  # the fingers as points along their axes
                z = np.arange(z_tip + g.finger_radius_m, z_tip + g.finger_length_m, 0.25 * g.finger_radius_m)
                axis = np.stack([np.full_like(z, origins[e, k, 0]), np.full_like(z, origins[e, k, 1]), z], axis=1)
                blocked.append((axis, cfg.bed.bead_radius_m + g.finger_radius_m + cfg.bed.lattice_gap_m))

        def exclude(points):
            mask = np.zeros(len(points), dtype=bool)
            for centres, dist in blocked:
                mask |= near_points(points, centres, dist)
            return mask

        x = lattice_positions(cfg.bed, rng, exclude if blocked else None)
        zeros = np.zeros((self.num_beads, 3))
        self._engine.set_env(e, x, zeros, zeros)
        if cfg.bed.sizes is not None:
            self._engine.set_radii(e, bead_radii(cfg.bed, cfg.sim.seed, e))

    def _layout_clear(self, centres: np.ndarray, rc: float, layout, gap: float = 0.003) -> bool:
        """Whether clump spheres at ``centres`` clear the walls and (inserted) fingers of ``layout``."""
        cfg = self.config
        lo = rc + gap
        if (centres[:, :2] < lo).any() or (centres[:, 0] > cfg.bed.container_x_m - lo).any() or \
                (centres[:, 1] > cfg.bed.container_y_m - lo).any():
            return False
        if cfg.gripper.enabled and cfg.bed.gripper_inserted:
            gx, gy, _ = layout.gripper_pos
            for sign in (1.0, -1.0):  # fingers along y at the start (yaw 0)
                d = np.hypot(centres[:, 0] - gx, centres[:, 1] - (gy + sign * 0.5 * cfg.gripper.max_opening_m))
                if (d < rc + cfg.gripper.finger_radius_m + gap).any():
                    return False
        return True

    def _snapshot(self) -> dict[str, np.ndarray]:
        """Every env's saved bed (:meth:`geodem.state.State.bed_snapshot`), with a leading env axis."""
        index = np.array([self.config.objects.shapes.index(n) for n in self.object_names]) if self._shapes else None
        return self._engine.state.bed_snapshot(index)

    def _restore(self, e: int, bed: dict) -> None:
        """Put one env's saved bed (:meth:`_snapshot`) into env e: its object, beads and histories,
        gripper."""
        obj, grip = State.bed_object(bed), State.bed_gripper(bed)
        if obj is not None:
            index, x, q, v, w = obj
            self.set_object([e], self.config.objects.shapes[index], x, q, v, w)
        self._engine.restore_bed(e, bed)
        if grip is not None:
            pos, yaw, opening = grip
            self.set_gripper([e], pos, yaw, opening)

    def env_states(self, env_ids) -> list[dict]:
        """The complete state of each env in ``env_ids``: beads, their lists and every contact
        history, the object, the gripper and its motion, the tactile readout, the env's clock.
        :meth:`set_env_states` puts it back, in the same or another env of a scene of the same
        config, and the env then runs on exactly (bit-identical) as it would have from here."""
        ids = self._env_ids(env_ids)
        states = self._engine.env_states(ids)
        for st, e in zip(states, ids):
            st.update(object_name=self.object_names[e], substeps=int(self.substeps[e]),
                      bed_index=int(self.bed_index[e]))
        return states

    def set_env_states(self, env_ids, states) -> None:
        """Restore states taken by :meth:`env_states`, one per env id; other envs are not touched."""
        ids = self._env_ids(env_ids)
        if len(states) != len(ids):
            raise ConfigError(f"states has {len(states)} entries: allowed one per env id ({len(ids)})")
        self._engine.set_env_states(ids, states)
        for st, e in zip(states, ids):
            self.object_names[e], self.substeps[e], self.bed_index[e] = (st["object_name"], st["substeps"],
                                                                         st["bed_index"])

    def set_beads(self, env_ids, positions, velocities=None, angular_velocities=None, radii=None) -> None:
        """Place beads by hand: arrays (len(env_ids), N, 3) or (N, 3) for all listed envs, SI; with
        polydisperse beads (``bed.sizes``) also their ``radii`` ((len(env_ids), N) or (N,) m, each in
        (0, bed.bead_radius_m]; None keeps each env's radii).

        Contacts start with no tangential history. Non-finite values raise ConfigError.
        """
        if radii is not None:
            radii = self._check_radii(radii, len(self._env_ids(env_ids)))
        ids = self._env_ids(env_ids)
        shape = (len(ids), self.num_beads, 3)
        arrays = []
        for name, a in (("positions", positions), ("velocities", velocities),
                        ("angular_velocities", angular_velocities)):
            a = np.zeros(shape) if a is None else np.asarray(a, dtype=np.float64)
            if a.shape not in ((self.num_beads, 3), shape):
                raise ConfigError(f"{name} must have shape {(self.num_beads, 3)} or {shape}")
            a = np.broadcast_to(a, shape)
            if not np.isfinite(a).all():
                raise ConfigError(f"{name} contains NaN or inf: allowed finite values (SI units)")
            arrays.append(a)
        for k, e in enumerate(ids):
            self._engine.set_env(int(e), arrays[0][k], arrays[1][k], arrays[2][k])
            if radii is not None:
                self._engine.set_radii(int(e), radii[k])
            self.substeps[e] = 0

    def _check_radii(self, radii, n_ids: int) -> np.ndarray:
        if self.config.bed.sizes is None:
            raise ConfigError("radii: this scene's beads are all of bed.bead_radius_m; set bed.sizes for beads "
                              "of their own sizes")
        a = np.asarray(radii, dtype=np.float64)
        if a.shape not in ((self.num_beads,), (n_ids, self.num_beads)):
            raise ConfigError(f"radii must have shape {(self.num_beads,)} or {(n_ids, self.num_beads)}")
        r_max = self.config.bed.bead_radius_m
        if not (np.isfinite(a).all() and (a > 0).all() and (a <= r_max).all()):
            raise ConfigError(f"radii are out of range: allowed finite numbers in (0, bed.bead_radius_m = {r_max:g}] m")
        return np.broadcast_to(a, (n_ids, self.num_beads))

    def bead_radii(self) -> np.ndarray:
        """Bead radii, (num_envs, N) float32, m."""
        if self.config.bed.sizes is None:
            return np.full((self.num_envs, self.num_beads), self.config.bed.bead_radius_m, dtype=np.float32)
        return self._engine.state.rad.to_numpy()[:, : self.num_beads]

    def bead_masses(self) -> np.ndarray:
        """Bead masses, (num_envs, N) float64, kg (ρ 4/3 π r³)."""
        r = self.bead_radii().astype(np.float64)
        return self.config.bead.density_kg_m3 * 4.0 / 3.0 * np.pi * r**3

    def set_fixed_beads(self, env_ids, fixed) -> None:
        """Hold beads in place (a scene with ``bed.fixed_beads``): ``fixed`` (N,) or (len(env_ids), N)
        bool, True for each bead to fix, False to free it. A fixed bead is not integrated and feels no
        gravity; it stays at rest where it is and still pushes on every body that touches it (a rough
        floor). Its contact histories are kept."""
        if not self.config.bed.fixed_beads:
            raise ConfigError("this scene cannot fix beads: set bed.fixed_beads = True in its SceneConfig")
        ids = self._env_ids(env_ids)
        a = np.asarray(fixed)
        if a.dtype != bool or a.shape not in ((self.num_beads,), (len(ids), self.num_beads)):
            raise ConfigError(f"fixed must be a bool array of shape {(self.num_beads,)} or "
                              f"{(len(ids), self.num_beads)}; got {a.dtype} {a.shape}")
        a = np.broadcast_to(a, (len(ids), self.num_beads))
        for k, e in enumerate(ids):
            self._engine.set_fixed(int(e), a[k])

    def fixed_beads(self) -> np.ndarray:
        """Which beads are fixed, (num_envs, N) bool (all False without ``bed.fixed_beads``)."""
        if not self.config.bed.fixed_beads:
            return np.zeros((self.num_envs, self.num_beads), dtype=bool)
        return self._engine.state.fixed.to_numpy()[:, : self.num_beads] != 0

    def set_wall(self, index: int, enabled: bool, env_ids=None) -> None:
        """Put cylinder wall ``index`` (``bed.cylinders[index]``) back (``enabled``) or remove it, in
        the envs ``env_ids`` (all if None), between steps. Every other contact keeps its history;
        the beads' history with this wall starts afresh when it comes back."""
        n = len(self.config.bed.cylinders)
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < n:
            raise ConfigError(f"index = {index!r} is out of range: allowed an integer in [0, {n - 1}] "
                              f"(bed.cylinders has {n})" if n else
                              "this scene has no cylinder walls: set bed.cylinders in its SceneConfig")
        if not isinstance(enabled, (bool, np.bool_)):
            raise ConfigError(f"enabled = {enabled!r} is out of range: allowed True or False")
        on = self.walls_enabled()
        for e in self._env_ids(env_ids):
            on[e, index] = bool(enabled)
            self._engine.set_walls(int(e), on[e])

    def walls_enabled(self) -> np.ndarray:
        """Which cylinder walls each env has, (num_envs, len(bed.cylinders)) bool."""
        if not self.config.bed.cylinders:
            return np.zeros((self.num_envs, 0), dtype=bool)
        return self._engine.state.cyl_on.to_numpy() != 0

    def bed_state(self, env: int) -> dict[str, np.ndarray]:
        """Env ``env``'s bed in the saved-bed format (what the bed bank stores; no env axis): bead
        ``x`` (N, 3) m, ``v`` m/s, ``w`` rad/s; their Verlet lists ``nbr_count``, ``nbr`` and tangential
        histories ``shear`` (N, K, 3) m (bead–bead), ``wall_shear`` (N, P, 3) m (the planes, then the
        cylinder walls), ``x_ref`` (the list build's positions, m); with ``bed.fixed_beads`` ``fixed``
        (N,), with cylinder walls ``cyl_on`` (C,); with an object its index into ``objects.shapes``,
        pose, momenta and clump lists; with a gripper its pose. :meth:`set_bed_state` puts it back,
        in this env or another, of this scene or another of the same config, with every history."""
        e = int(self._env_ids([env])[0])
        return {k: v[e].copy() for k, v in self._snapshot().items()}

    def set_bed_state(self, env_ids, bed: dict) -> None:
        """Restore a bed taken by :meth:`bed_state` (or a bank's) into each env of ``env_ids``, with its
        contact history; the env's clock restarts. The gripper, if any, is placed at rest where the bed
        had it."""
        for e in self._env_ids(env_ids):
            self._restore(int(e), bed)
            self.substeps[e] = 0

    def settle(self, max_time_s: float, ke_per_bead_j: float = 0.0, progress: bool = True,
               desc: str = "settling") -> float:
        """Run until ``max_time_s`` has passed (or every env's kinetic energy per bead is below
        ``ke_per_bead_j``, checked every 0.05 s); returns the simulated time spent, s."""
        from tqdm.auto import tqdm

        chunk = max(1, int(round(0.05 / self.dt)))
        total = int(round(max_time_s / self.dt))
        done = 0
        with tqdm(total=total, desc=desc, unit="step", disable=not progress, leave=False) as bar:
            while done < total:
                n = min(chunk, total - done)
                self.step(n)
                done += n
                bar.update(n)
                if ke_per_bead_j > 0 and (self.kinetic_energy() / max(1, self.num_beads) < ke_per_bead_j).all():
                    break
        return done * self.dt

    # ----------------------------------------------------------------------------------------------
    def bead_positions(self) -> np.ndarray:
        """Bead centres, (num_envs, N, 3) float32, m."""
        return self._engine.state.beads()["x"]

    def bead_velocities(self) -> np.ndarray:
        """Bead velocities, (num_envs, N, 3) float32, m/s."""
        return self._engine.state.beads()["v"]

    def bead_angular_velocities(self) -> np.ndarray:
        """Bead angular velocities, (num_envs, N, 3) float32, rad/s."""
        return self._engine.state.beads()["w"]

    def bead_positions_torch(self):
        """Bead centres as a torch tensor (num_envs, N, 3), m (a copy)."""
        import torch

        return torch.from_numpy(self.bead_positions())

    def bead_velocities_torch(self):
        """Bead velocities as a torch tensor (num_envs, N, 3), m/s (a copy)."""
        import torch

        return torch.from_numpy(self.bead_velocities())

    def kinetic_energy(self) -> np.ndarray:
        """Translational + rotational kinetic energy of each env's beads, (num_envs,) float64, J."""
        st = self._engine.state.beads()
        v = st["v"].astype(np.float64)
        w = st["w"].astype(np.float64)
        if self.config.bed.sizes is not None:
            m = self.bead_masses()
            inertia = 0.4 * m * self.bead_radii().astype(np.float64) ** 2
            return 0.5 * (m * (v**2).sum(axis=2)).sum(axis=1) + 0.5 * (inertia * (w**2).sum(axis=2)).sum(axis=1)
        return 0.5 * self._engine.mass * (v**2).sum(axis=(1, 2)) + 0.5 * self._engine.inertia * (w**2).sum(axis=(1, 2))

    def neighbor_pairs(self, env: int = 0) -> set[tuple[int, int]]:
        """The (i, j) pairs in env's Verlet lists (i's list holds j), as built at the last rebuild."""
        hist = self._engine.history()
        count, nbr = hist["nbr_count"][env], hist["nbr"][env]
        return {(i, int(nbr[i, k])) for i in range(self.num_beads) for k in range(count[i])}

    def contact_history(self) -> dict[str, np.ndarray]:
        """Every env's bead contact history as of now: the Verlet lists (``nbr_count`` (E, N), ``nbr``
        (E, N, K)), the tangential springs of bead–bead (``shear``, (E, N, K, 3), m) and bead–wall
        contacts (``wall_shear``, m), and the positions the lists were built from (``x_ref``, m)."""
        return self._engine.history()

    def list_rebuilds(self) -> np.ndarray:
        """Verlet-list rebuilds of each env since the scene was made, (num_envs,) int32."""
        return self._engine.state.rebuilds.to_numpy()[: self.num_envs]

    def list_positions(self, env: int = 0) -> np.ndarray:
        """Positions at env's last list build, (N, 3) m (what :meth:`neighbor_pairs` was built from)."""
        return self._engine.history()["x_ref"][env]

    # ----------------------------------------------------------------------------------------------
    # Objects
    def _require(self, what: str) -> None:
        if what == "object" and not self._shapes:
            raise ConfigError("this scene has no object: set objects.shapes in its SceneConfig")
        if what == "gripper" and not self.config.gripper.enabled:
            raise ConfigError("this scene has no gripper: set gripper.enabled = True in its SceneConfig")

    @property
    def has_objects(self) -> bool:
        """Whether the scene's config places objects (``objects.shapes`` not empty)."""
        return bool(self._shapes)

    def shape(self, name: str):
        """The :class:`geodem.shapes.RigidShape` of one of this scene's objects."""
        self._require("object")
        if name not in self._shapes:
            raise ConfigError(f"object = {name!r} is not in this scene: allowed {', '.join(self._shapes)}")
        return self._shapes[name]

    def clump_local(self, name: str) -> np.ndarray:
        """The clump-sphere centres of object ``name`` in its body frame (S, 3), m (a copy; the
        spheres' radius is ``config.objects.sphere_radius_m``)."""
        self.shape(name)  # checks the name
        return self._clumps[name].copy()

    def set_object(self, env_ids, name: str, position, orientation=(1.0, 0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                   angular_velocity=(0.0, 0.0, 0.0)) -> None:
        """Place object ``name`` in the given envs: centre of mass ``position`` (m), orientation
        quaternion (w, x, y, z) of its principal body frame, velocity (m/s), angular velocity (rad/s)."""
        sh = self.shape(name)
        vals = {f: _finite_vec(f, a, n) for f, a, n in (("position", position, 3), ("orientation", orientation, 4),
                                                        ("velocity", velocity, 3),
                                                        ("angular_velocity", angular_velocity, 3))}
        if np.linalg.norm(vals["orientation"]) < 1e-6:
            raise ConfigError("orientation is out of range: allowed a non-zero quaternion (w, x, y, z)")
        for e in self._env_ids(env_ids):
            self._engine.set_object(int(e), self._clumps[name], sh.mass_kg, sh.inertia_kg_m2, vals["position"],
                                    vals["orientation"], vals["velocity"], vals["angular_velocity"])
            self.object_names[e] = name

    def object_state(self) -> dict[str, np.ndarray]:
        """Objects of every env: ``x`` (E, 3) m, ``q`` (E, 4) (w, x, y, z), ``v`` (E, 3) m/s,
        ``w`` (E, 3) rad/s, ``L`` (E, 3) kg m²/s (angular momentum about the centre of mass)."""
        self._require("object")
        return self._engine.object_state()

    def clump_spheres(self, env: int = 0) -> tuple[np.ndarray, float]:
        """World centres (S, 3) m of env's object clump spheres, and their radius in m."""
        from .shapes import quat_rotate

        st = self.object_state()
        local = self._clumps[self.object_names[env]]
        return st["x"][env] + quat_rotate(st["q"][env], local), self.config.objects.sphere_radius_m

    # ----------------------------------------------------------------------------------------------
    # Gripper
    def set_gripper(self, env_ids, position, yaw: float = 0.0, opening: float | None = None) -> None:
        """Place the gripper at rest: ``position`` = (x, y, z_tip) in m (the point between the
        fingertips' lowest points), ``yaw`` in rad, ``opening`` = finger-centre distance in m
        (default fully open). Finger 0 (left) sits at +opening/2 along the gripper's y axis."""
        self._require("gripper")
        g = self.config.gripper
        pos = _finite_vec("position", position, 3)
        yaw = float(_finite_vec("yaw", [yaw], 1)[0])
        opening = g.max_opening_m if opening is None else float(_finite_vec("opening", [opening], 1)[0])
        lo = 2 * g.finger_radius_m
        if not lo - 1e-6 <= opening <= g.max_opening_m + 1e-6:  # float32 round trip of a banked value
            raise ConfigError(f"opening = {opening:g} m is out of range: allowed [{lo:g}, {g.max_opening_m:g}] m")
        for e in self._env_ids(env_ids):
            self._engine.set_gripper(int(e), pos, yaw, opening)

    def move_gripper(self, env_ids, displacement=(0.0, 0.0, 0.0), rotation: float = 0.0, speed: float | None = None,
                     rotation_speed: float | None = None) -> int:
        """Command a straight move by ``displacement`` (m, world) and a yaw change ``rotation`` (rad)
        at ``speed`` (m/s) / ``rotation_speed`` (rad/s), defaults from the gripper config; both end
        together. Returns the substeps the move takes (run them with :meth:`step` or
        :meth:`run_gripper`). The motion is kinematic and continuous: beads and objects are pushed."""
        self._require("gripper")
        g = self.config.gripper
        d = _finite_vec("displacement", displacement, 3)
        rot = float(_finite_vec("rotation", [rotation], 1)[0])
        speed = g.travel_speed_m_s if speed is None else speed
        rotation_speed = g.rotation_speed_rad_s if rotation_speed is None else rotation_speed
        _positive_scalar("speed", speed)
        _positive_scalar("rotation_speed", rotation_speed)
        self._finger_speed_ok("speed", speed, "m/s", 1.0)
        self._finger_speed_ok("rotation_speed", rotation_speed, "rad/s", finger_reach_m(g))
        n = int(np.ceil(max(np.linalg.norm(d) / speed, abs(rot) / rotation_speed) / self.dt - 1e-9))
        if n > 0:
            for e in self._env_ids(env_ids):
                self._engine.command_move(int(e), d / (n * self.dt), rot / (n * self.dt), n)
        return n

    def _finger_speed_ok(self, name: str, value: float, unit: str, arm: float) -> None:
        """A finger surface may move no faster than the beads' speed guard (``sim.max_speed_m_s``):
        the finger contact search relies on that bound."""
        limit = self.config.sim.max_speed_m_s / arm
        if value > limit:
            raise ConfigError(f"{name} = {value:g} {unit} is out of range: allowed (0, {limit:g}] {unit} "
                              "(a finger no faster than sim.max_speed_m_s)")

    def close_gripper(self, env_ids, speed: float | None = None) -> None:
        """Engage the closing motor (each finger at ``speed`` m/s): the close ends when both fingers
        carry ``gripper.force_limit_n`` (object and beads) or are fully closed; run it with
        :meth:`run_gripper`. The motor stays engaged (force control, re-closing whenever the grip
        relaxes, also during a lift) until the gripper is placed again."""
        self._require("gripper")
        speed = self.config.gripper.closing_speed_m_s if speed is None else speed
        _positive_scalar("speed", speed)
        self._finger_speed_ok("speed", speed, "m/s", 1.0)
        for e in self._env_ids(env_ids):
            self._engine.command_close(int(e), speed)

    def run_gripper(self, max_substeps: int, chunk: int = 100, env_ids=None, only_busy: bool = False) -> int:
        """Step the envs ``env_ids`` (all if None) until none of their grippers is moving or closing
        (or ``max_substeps``), in chunks of ``chunk`` substeps; returns the substeps run. With
        ``only_busy`` each chunk advances only the envs whose gripper is still busy (the others wait,
        their clocks stopped) — the cheap way to finish moves of different lengths. A tripped guard
        stops only its env, as in :meth:`step`."""
        ids = self._env_ids(env_ids)
        done = 0
        tripped: list[SimulationError] = []
        while done < max_substeps and ids.size:
            st = self._engine.gripper_state()
            busy = ids[(st["moving"] | st["closing"])[ids]]
            if busy.size == 0:
                break
            n = min(chunk, max_substeps - done)
            try:
                self.step(n, busy if only_busy else (None if env_ids is None and not tripped else ids))
            except SimulationError as err:  # as in step: the others go on, the error comes at the end
                if err.env is None:
                    raise
                tripped.append(err)
                ids = ids[~np.isin(ids, err.envs)]
            done += n
        _raise_tripped(tripped)
        return done

    def gripper_state(self) -> dict[str, np.ndarray]:
        """``pos`` (E, 3) m (x, y, z_tip), ``yaw`` (E,) rad, ``opening`` (E,) m, ``moving`` and
        ``closing`` (E,) bool, ``stalls`` (E,) moves ended early by the protective stop so far,
        ``object_force`` (E, 2, 3) N: the object's force on each finger at the last substep (world)."""
        self._require("gripper")
        return self._engine.gripper_state()

    def tactile(self, mean: bool = False) -> dict[str, np.ndarray]:
        """Tactile readout of both fingers, sampled at the last substep of the last :meth:`step`; with
        ``mean`` (a scene with ``gripper.tactile_mean``), averaged over that call's substeps instead:
        each touching body's force is its mean over the substeps (zero where it did not touch), its
        point the force-weighted mean of its points, ``count`` the bodies that touched at any substep.

        In each finger's frame (origin at the centre of the finger base, z along the finger towards
        the tip, x along the closing axis towards the other finger, y = z × x), with contacts grouped
        per touching body (each bead one contact; the object's clump spheres one contact at their
        force-weighted centroid): ``net`` (E, 2, 3) N, the net force on the finger; ``force``
        (E, 2, 3) N and ``point`` (E, 2, 3) m, the largest grouped contact's force and its location
        on the finger surface (zeros when untouched); ``count`` (E, 2), the grouped contacts.
        Finger 0 is the left one (+y of the gripper)."""
        self._require("gripper")
        if mean and not self.config.gripper.tactile_mean:
            raise ConfigError("mean = True needs a scene with gripper.tactile_mean = True")
        return self._engine.tactile(bool(mean))

    def finger_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins (E, 2, 3) m and axes (E, 2, 3, 3) of the finger frames in the world (rows: x, y, z
        axes), so that a tactile vector f maps to the world as ``axes[e, k].T @ f``."""
        st = self.gripper_state()
        g = self.config.gripper
        yaw = st["yaw"].astype(np.float64)
        ey = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=1)
        origins = np.empty((self.num_envs, 2, 3))
        axes = np.empty((self.num_envs, 2, 3, 3))
        for k, sign in ((0, 1.0), (1, -1.0)):
            base = st["pos"].astype(np.float64) + sign * 0.5 * st["opening"][:, None] * ey
            base[:, 2] += g.finger_length_m
            origins[:, k] = base
            ax = -sign * ey
            az = np.broadcast_to([0.0, 0.0, -1.0], ax.shape)
            axes[:, k] = np.stack([ax, np.cross(az, ax), az], axis=1)
        return origins, axes

    @property
    def bank_size(self) -> int:
        """Settled beds in the bank (0 without one)."""
        return len(self._bank) if self._bank is not None else 0

    @property
    def bank_key(self) -> str | None:
        """Key of the bed bank this scene restores from (None without one): what it holds and
        the physics that settled it; caches derived from the bank's beds extend it."""
        return self._bank.key if self._bank is not None else None

    def bank_object(self, bed: int) -> str | None:
        """The object buried in bank bed ``bed``."""
        data = self._bank.bed(bed)
        return self.config.objects.shapes[int(data["object_index"])] if "object_index" in data else None

    @property
    def list_cutoff_m(self) -> float:
        """Verlet list cut-off distance between centres, 2r + skin, m."""
        return 2.0 * self._engine.radius + self._engine.skin


def _finite_vec(name: str, a, n: int) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (n,) or not np.isfinite(a).all():
        raise ConfigError(f"{name} = {np.asarray(a).tolist()} is out of range: allowed {n} finite numbers (SI units)")
    return a


def _positive_scalar(name: str, v) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not np.isfinite(v) or v <= 0:
        raise ConfigError(f"{name} = {v!r} is out of range: allowed a finite number > 0")


def _raise_tripped(tripped: list[SimulationError]) -> None:
    """Raise the first of the guard errors a run collected, its ``envs`` listing every env that tripped."""
    if tripped:
        first = tripped[0]
        first.envs = [e for t in tripped for e in t.envs]
        raise first


def _settle_bank(cfg: SceneConfig, progress: bool) -> dict[str, np.ndarray]:
    """The beds of a bank (:class:`geodem.beds.BedBank`): ``cfg`` (one env per bed, from the lattice)
    settled for ``bed.settle_time_s``, every env's state with a leading env axis."""
    scene = Scene(cfg)
    scene.settle(cfg.bed.settle_time_s, progress=progress, desc=f"settling {cfg.bed.bank_size} beds")
    return scene._snapshot()
