"""Taichi kernels of the bead engine, split by phase: grid and Verlet lists, forces and integration."""

__all__ = ["grid", "dynamics"]
