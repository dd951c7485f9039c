"""geodem: a batched Taichi DEM of granular beds for robot touch (public API)."""

import os as _os

# Taichi prints a banner when it is imported; geodem keeps the console quiet (set it to 1 to see it).
_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from .beds import PHYSICS_VERSION, BedBank
from .config import BedConfig, MaterialConfig, SceneConfig, SimConfig, rayleigh_time_step
from .errors import ConfigError, SimulationError
from .runtime import RuntimeInfo, init
from .scene import Scene

__all__ = [
    "init",
    "RuntimeInfo",
    "Scene",
    "SceneConfig",
    "MaterialConfig",
    "BedConfig",
    "SimConfig",
    "rayleigh_time_step",
    "BedBank",
    "PHYSICS_VERSION",
    "ConfigError",
    "SimulationError",
]
__version__ = "0.1.0"
