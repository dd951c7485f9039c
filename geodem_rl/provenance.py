"""What a result or a packed run records about where it came from: the commit, the engine's physics
version and the task's force threshold (results of other versions or thresholds do not mix)."""

from __future__ import annotations

import subprocess
from pathlib import Path

__all__ = ["commit", "provenance"]


def commit() -> str | None:
    """The short hash of the checkout this package runs from (None outside a git checkout); a
    checkout with uncommitted changes to tracked files is marked ``+dirty``."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10,
                              cwd=here)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=10, cwd=here)
    except (OSError, subprocess.SubprocessError):
        return None
    sha = head.stdout.strip()
    if head.returncode != 0 or not sha:
        return None
    return sha + ("+dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")


def provenance(mode: str, physics: str, threshold_n: float | None = None) -> dict:
    """``physics_version``, ``threshold_n`` (the task's force threshold for ``mode`` and ``physics``
    unless given, N) and ``commit``."""
    import geodem

    from .config import TaskConfig

    if threshold_n is None:
        threshold_n = TaskConfig(mode=mode, physics=physics).threshold_n
    return {"physics_version": geodem.PHYSICS_VERSION, "threshold_n": float(threshold_n), "commit": commit()}
