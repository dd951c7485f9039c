"""``geodem.Scene``: build a batched granular scene from a config, step it, reset it, read it.

Orchestration only: validation is in ``config``, physics in ``engine`` and ``kernels``, beds in
``beds``. All arrays returned have a leading env dimension; units are SI.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from .beds import BedBank, bed_seed, lattice_positions
from .config import SceneConfig, validate
from .engine import BeadEngine
from .errors import ConfigError
from .runtime import runtime_info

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
        self._engine = BeadEngine(cfg, threads=info.threads, driver=driver)
        self._rng = np.random.default_rng(np.random.SeedSequence([cfg.sim.seed, 0x5EED]))
        self._bank = BedBank(cfg, progress=progress) if cfg.bed.initial == "settled" else None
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
        return self._engine.mass

    @property
    def bead_inertia_kg_m2(self) -> float:
        return self._engine.inertia

    # ----------------------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance every env by ``n`` substeps of ``dt``; a tripped guard raises SimulationError."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ConfigError(f"n = {n!r} is out of range: allowed an integer >= 0 (substeps)")
        done = self._engine.run(int(n))
        self.substeps += done  # what ran, also when a guard stopped the run early
        self._engine.check()

    def _env_ids(self, env_ids) -> np.ndarray:
        if env_ids is None:
            return np.arange(self.num_envs)
        ids = np.atleast_1d(np.asarray(env_ids.cpu() if hasattr(env_ids, "cpu") else env_ids))
        if ids.dtype == bool:
            ids = np.flatnonzero(ids)
        if ids.size and (not np.issubdtype(ids.dtype, np.integer) or ids.min() < 0 or ids.max() >= self.num_envs):
            raise ConfigError(f"env_ids = {ids.tolist()} is out of range: allowed integers in [0, {self.num_envs - 1}]")
        return ids.astype(np.int64)

    def reset(self, env_ids: Iterable[int] | None = None) -> None:
        """Restore the initial bed of the given envs (all if None); other envs are not touched.

        With ``bed.initial == "settled"`` each env gets a bed drawn from the bank (seeded by
        ``sim.seed``, history included); otherwise env e gets its jittered lattice (seed, e).
        """
        zeros = np.zeros((self.num_beads, 3))
        for e in self._env_ids(env_ids):
            if self._bank is not None:
                b = int(self._rng.integers(len(self._bank)))
                bed = self._bank.bed(b)
                self._engine.set_env(int(e), bed["x"], bed["v"], bed["w"], history=bed)
                self.bed_index[e] = b
            else:
                x = lattice_positions(self.config.bed, bed_seed(self.config.sim.seed, int(e)))
                self._engine.set_env(int(e), x, zeros, zeros)
            self.substeps[e] = 0

    def set_beads(self, env_ids, positions, velocities=None, angular_velocities=None) -> None:
        """Place beads by hand: arrays (len(env_ids), N, 3) or (N, 3) for all listed envs, SI.

        Contacts start with no tangential history. Non-finite values raise ConfigError.
        """
        ids = self._env_ids(env_ids)
        shape = (len(ids), self.num_beads, 3)
        arrays = []
        for name, a in (("positions", positions), ("velocities", velocities), ("angular_velocities", angular_velocities)):
            a = np.zeros(shape) if a is None else np.broadcast_to(np.asarray(a, dtype=np.float64), shape) \
                if np.asarray(a).shape in ((self.num_beads, 3), shape) else None
            if a is None:
                raise ConfigError(f"{name} must have shape {(self.num_beads, 3)} or {shape}")
            if not np.isfinite(a).all():
                raise ConfigError(f"{name} contains NaN or inf: allowed finite values (SI units)")
            arrays.append(a)
        for k, e in enumerate(ids):
            self._engine.set_env(int(e), arrays[0][k], arrays[1][k], arrays[2][k])
            self.substeps[e] = 0

    def settle(self, max_time_s: float, ke_per_bead_j: float = 0.0, progress: bool = True, desc: str = "settling") -> float:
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
        return self._engine.state()["x"]

    def bead_velocities(self) -> np.ndarray:
        """Bead velocities, (num_envs, N, 3) float32, m/s."""
        return self._engine.state()["v"]

    def bead_angular_velocities(self) -> np.ndarray:
        """Bead angular velocities, (num_envs, N, 3) float32, rad/s."""
        return self._engine.state()["w"]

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
        st = self._engine.state()
        v = st["v"].astype(np.float64)
        w = st["w"].astype(np.float64)
        return 0.5 * self._engine.mass * (v**2).sum(axis=(1, 2)) + 0.5 * self._engine.inertia * (w**2).sum(axis=(1, 2))

    def neighbor_pairs(self, env: int = 0) -> set[tuple[int, int]]:
        """The (i, j) pairs in env's Verlet lists (i's list holds j), as built at the last rebuild."""
        hist = self._engine.history()
        count, nbr = hist["nbr_count"][env], hist["nbr"][env]
        return {(i, int(nbr[i, k])) for i in range(self.num_beads) for k in range(count[i])}

    def list_positions(self, env: int = 0) -> np.ndarray:
        """Positions at env's last list build, (N, 3) m (what :meth:`neighbor_pairs` was built from)."""
        return self._engine.history()["x_ref"][env]

    @property
    def list_cutoff_m(self) -> float:
        """Verlet list cut-off distance between centres, 2r + skin, m."""
        return 2.0 * self._engine.radius + self._engine.skin
