"""The task's stored force thresholds (``geodem_rl/calibration.json``), one calibration per physics
preset and :data:`geodem.PHYSICS_VERSION`; ``python -m geodem_rl.calibrate`` writes them."""

from __future__ import annotations

import json
from pathlib import Path

from geodem.beds import PHYSICS_VERSION
from geodem.errors import ConfigError

__all__ = ["CALIBRATION_FILE", "calibrated_threshold", "load", "store"]

CALIBRATION_FILE = Path(__file__).with_name("calibration.json")


def load(path: Path = CALIBRATION_FILE) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}


def calibrated_threshold(physics: str, path: Path = CALIBRATION_FILE) -> float:
    """The stored granular force threshold (N) of preset ``physics`` for this physics version."""
    entry = load(path).get(physics)
    if entry is None or entry.get("physics_version") != PHYSICS_VERSION:
        found = "none" if entry is None else f"physics version {entry.get('physics_version')}"
        raise ConfigError(f"no force threshold of physics version {PHYSICS_VERSION} for physics = {physics!r} "
                          f"in {path.name} (found {found}): run python -m geodem_rl.calibrate --physics {physics} "
                          "--beds 10 --write, or set force_threshold_n")
    return float(entry["threshold_n"])


STORED_FIELDS = ("physics_version", "threshold_n", "max_force_n", "beds", "per_bed_max_n", "per_bed_mean_n",
                 "per_bed_std_n", "quantity", "n_beads", "seed")


def store(physics: str, result: dict, path: Path = CALIBRATION_FILE) -> None:
    """Store calibration ``result`` (:func:`geodem.calibrate.calibrate`'s dict) as preset ``physics``'s."""
    data = load(path)
    data[physics] = {k: result[k] for k in STORED_FIELDS}
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
