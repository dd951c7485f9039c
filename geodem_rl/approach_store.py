"""The end states of granular approaches, kept on disk beside the bed bank they start from.

A granular approach (:meth:`geodem_rl.env.RetrievalEnv._approach`) is a function of the bank bed
alone: the bed holds the object and the gripper's start, and nothing is drawn until the policy
acts. Its end state (or its miss) is therefore the same in every run, every evaluation and every
method on that bank; :class:`ApproachStore` keeps it, one file per bed, so that each bed's approach
runs once per machine instead of once per process.

The key covers everything the approach reads: the bank (its scene, seed and physics version), the
gripper (its geometry, travel speeds and forces; not the closing and lift speeds or the lift height,
which only a grasp reads), the episode layout, the step length, the force threshold and
filter, the compute architecture, and :data:`APPROACH_VERSION`, which is raised whenever the
approach procedure itself changes. Files live in ``$GEODEM_CACHE/approaches/<key>/`` (default
``~/.cache/geodem``); deleting the folder only costs the approaches again.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

import numpy as np

from geodem.beds import cache_dir
from geodem.config import GripperConfig, config_hash, with_defaults

__all__ = ["APPROACH_VERSION", "ApproachStore", "approach_gripper", "approach_key"]

APPROACH_VERSION = 1  # raise when RetrievalEnv's approach procedure changes
_MISS = "__miss__"  # a file holding only this array: that bed's approach misses
_SCALARS = {"object_name": str, "substeps": int, "bed_index": int}  # non-array entries of a Scene env state


# what only a grasp reads (runtime values, not compiled into the kernels): not part of the key, so
# that grasps at other speeds start from the same stored approaches
_GRASP_ONLY_FIELDS = ("closing_speed_m_s", "lift_height_m", "lift_speed_m_s")


def approach_gripper(gripper: GripperConfig) -> GripperConfig:
    """``gripper`` with the fields that only a grasp reads set to their defaults (the approach key's part)."""
    return with_defaults(gripper, _GRASP_ONLY_FIELDS)


def approach_key(bank_key: str, arch: str, *task_parts) -> str:
    """Key of the approaches of one bank: the bank's key, the architecture and the task's parts
    (dataclasses or plain values) that the approach reads."""
    return config_hash(bank_key, arch, APPROACH_VERSION, *task_parts)


class ApproachStore(MutableMapping):
    """bed index → env state at the end of its approach (``Scene.env_states`` form), or None for a
    miss; held in memory and, when ``persist``, written to (and read from) ``folder``."""

    def __init__(self, key: str, persist: bool = True, folder: Path | None = None):
        self.key = key
        self.folder = Path(folder) if folder is not None else cache_dir().parent / "approaches" / key
        self.persist = bool(persist)
        self._mem: dict[int, dict | None] = {}
        self.loaded = 0  # states read from disk (diagnostic)

    def _path(self, bed: int) -> Path:
        return self.folder / f"bed-{int(bed)}.npz"

    def _load(self, bed: int) -> bool:
        path = self._path(bed)
        if not (self.persist and path.exists()):
            return False
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError):  # an unreadable file is a cache miss, not an error
            return False
        if _MISS in arrays:
            self._mem[int(bed)] = None
        else:
            self._mem[int(bed)] = {k: (_SCALARS[k](v.item()) if k in _SCALARS else v) for k, v in arrays.items()}
        self.loaded += 1
        return True

    def __contains__(self, bed) -> bool:
        return int(bed) in self._mem or self._load(int(bed))

    def __getitem__(self, bed) -> dict | None:
        if int(bed) not in self:
            raise KeyError(bed)
        return self._mem[int(bed)]

    def __setitem__(self, bed, state: dict | None) -> None:
        self._mem[int(bed)] = state
        if not self.persist:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        arrays = {_MISS: np.zeros(0)} if state is None else {k: np.asarray(v) for k, v in state.items()}
        path = self._path(bed)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)  # atomic: a concurrent reader never sees half a file

    def __delitem__(self, bed) -> None:
        self._mem.pop(int(bed), None)
        if self.persist:
            self._path(bed).unlink(missing_ok=True)

    def __iter__(self):
        return iter(self._mem)

    def __len__(self) -> int:
        return len(self._mem)
