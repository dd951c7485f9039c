"""Taichi kernels of the bead engine, split by phase: grid and Verlet lists, forces and integration.

Each ``@ti.func`` receives what it reads: ``md`` the :class:`geodem.model.Model` (constants, compiled
in), ``st`` the :class:`geodem.state.State` (the evolving fields) and, where it reports a guard,
``gd`` the solver's :class:`geodem.engine.Guards`."""

__all__ = ["grid", "dynamics"]
