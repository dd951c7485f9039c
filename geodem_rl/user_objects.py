"""User meshes on the command line: ``--object-mesh PATH --object-mass KG``, repeatable, paired in order.

Each mesh (in metres; :func:`geodem.shapes.from_mesh` checks it) becomes an object
(:func:`geodem.shapes.register`) named after its file's stem, made unique with ``_2``, ``_3``, … where
two stems clash or a stem is a built-in name or a name taken by another mesh. The run then uses
exactly these objects instead of ``--objects``. What results and runs keep of each one is its
record: ``{"name", "path" (absolute), "mass_kg", "hash"}`` (``hash``: :func:`geodem.shapes.shape_hash`
of its geometry and mass, the part of the bed bank's key that tells two meshes of a name apart), so
a run can be reproduced, and a resumed one checked against the meshes it started with.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from geodem import shapes
from geodem.errors import ConfigError

__all__ = ["add_mesh_arguments", "register_meshes", "check_records", "identity"]


def add_mesh_arguments(ap, objects_help: str) -> None:
    """``--objects`` and ``--object-mesh``/``--object-mass`` (the two ways to name a run's objects,
    exclusive: argparse refuses both)."""
    group = ap.add_mutually_exclusive_group()
    group.add_argument("--objects", default=None, help=objects_help)
    group.add_argument("--object-mesh", action="append", default=None, metavar="PATH",
                       help="a user object: a closed triangle mesh (STL, OBJ, PLY) in metres, named after its "
                            "file's stem; repeat for several objects, each with its --object-mass. Replaces --objects")
    ap.add_argument("--object-mass", action="append", default=None, metavar="KG",
                    help="the mass of the --object-mesh of the same place in order, kg")


def _mass(text) -> float:
    try:
        m = float(text)
    except (TypeError, ValueError):
        m = math.nan
    if not (math.isfinite(m) and m > 0):
        raise ConfigError(f"--object-mass = {text!r} is out of range: allowed a finite number > 0 (kg), "
                          "one per --object-mesh")
    return m


def _free_name(stem: str, shape, taken: set[str]) -> str:
    """``stem`` or the first of ``stem_2``, ``stem_3``, … that is not built in, not ``taken`` in this
    call, and not registered with another mesh or mass."""
    base = re.sub(r"[^A-Za-z0-9_.-]", "_", stem) or "mesh"
    digest = shapes.shape_hash(shape)
    k = 1
    while True:
        name = base if k == 1 else f"{base}_{k}"
        free = not shapes.is_builtin(name) and name not in taken and (
            name not in shapes.registered() or shapes.shape_hash(shapes.get(name)) == digest)
        if free:
            return name
        k += 1


def register_meshes(paths, masses) -> list[dict]:
    """Load and register each mesh of ``paths`` with the mass of the same place in ``masses`` (kg,
    numbers or their text); returns their records (module docstring). ConfigError naming the flag
    for a count mismatch, a bad mass or a mesh that cannot be used."""
    paths, masses = list(paths or []), list(masses or [])
    if len(paths) != len(masses):
        raise ConfigError(f"--object-mesh is given {len(paths)} time(s) and --object-mass {len(masses)}: allowed "
                          "one --object-mass KG per --object-mesh PATH, paired in order")
    records, taken = [], set()
    for path, text in zip(paths, masses):
        mass = _mass(text)
        try:
            shape = shapes.from_mesh(path, mass=mass)
        except ConfigError as exc:
            raise ConfigError(f"--object-mesh {path}: {exc}") from exc
        name = _free_name(Path(path).stem, shape, taken)
        shapes.register(name, shape, field="--object-mesh")
        taken.add(name)
        records.append({"name": name, "path": str(Path(path).resolve()), "mass_kg": mass,
                        "hash": shapes.shape_hash(shape)})
    return records


def identity(records) -> list[list]:
    """[name, hash, mass_kg] of each record: what makes two runs' objects the same (not where the file lies)."""
    return [[r["name"], r["hash"], float(r["mass_kg"])] for r in records or []]


def check_records(expected, records) -> None:
    """ConfigError unless ``records`` are the objects ``expected`` (the records a run started with)."""
    if expected is None:
        return
    if identity(expected) != identity(records):
        raise ConfigError(
            f"--object-mesh: the meshes or masses differ from those the run started with "
            f"({identity(expected)} recorded, {identity(records)} now): allowed the run's own meshes "
            f"({', '.join(r['path'] for r in expected)}) unchanged, or another --run-dir")
