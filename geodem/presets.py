"""The physics presets of the retrieval scene (``paper``, ``fast``): bead material, time step, gripper
and contact pairs, as :class:`geodem.SceneConfig` pieces. The task (:mod:`geodem_rl.config`) builds
its scenes from them; the engine's benchmarks read them from here.

``paper`` is the reference (the engine's defaults, dt = 1e-4 s); ``fast`` softens the beads to
E = 2e6 Pa for a 2.5× larger time step (the fidelity cost: docs/physics.md).
"""

from __future__ import annotations

from .config import BedConfig, GripperConfig, MaterialConfig, PairConfig, PairsConfig, SceneConfig, SimConfig
from .errors import ConfigError

__all__ = ["PHYSICS_PRESETS", "PRESET_NOTES", "BEAD_ROLLING_FRICTION", "CONTACT_PAIRS", "physics", "preset_scene"]

PHYSICS_PRESETS = ("paper", "fast")

PRESET_NOTES = {
    "paper": "reference defaults: beads E = 5e6 Pa, dt = 1e-4 s, travel 0.10 m/s, 1.5 rad/s; "
             "the gripper descends into the bed at every episode start",
    "fast": "beads softened to E = 2e6 Pa, dt = 2.5e-4 s, travel 0.20 m/s, 3 rad/s, closing 0.10 m/s, "
            "lift 0.20 m/s, grip force 20 N (as paper), protective stop at 30 N; "
            "banked beds hold the gripper already inserted",
}

# Both presets give the beads' contacts with the fingers and the object a rolling resistance
# (the reference default is 0). Without it a bead pinched between a finger and the object is a free
# ball bearing: it carries the grip's normal force but no shear, so the object slides out of the grip
# on the lift. Real beads are neither perfect spheres nor rigid; 0.1 (cdt) is the usual DEM value for
# plastic grains. Measured (centred scripted grasps of the buried cube, fast preset, 4 beds): with 0
# none lifted, with 0.1 the two grasps centred within 7 mm lifted it the full 0.15 m.
BEAD_ROLLING_FRICTION = 0.1
CONTACT_PAIRS = PairsConfig(bead_object=PairConfig(0.5, 0.3, BEAD_ROLLING_FRICTION),
                            bead_finger=PairConfig(0.5, 0.3, BEAD_ROLLING_FRICTION))


def physics(preset: str) -> tuple[MaterialConfig, SimConfig, GripperConfig]:
    """The bead material, simulation settings and (enabled) gripper of ``preset``."""
    if preset not in PHYSICS_PRESETS:
        raise ConfigError(f"physics = {preset!r} is not a preset: allowed {' or '.join(PHYSICS_PRESETS)}")
    if preset == "paper":
        return MaterialConfig(), SimConfig(dt_s=1e-4), GripperConfig(enabled=True)
    # fast: beads 2.5x softer (E = 2e6 Pa: Rayleigh check 2.6e-4 s); softer still (5e5 Pa) and a bead
    # trapped between finger and object overlaps more than half its radius at the grip force. The
    # grip force is the paper preset's 20 N: closing through the bed meets 6-13 N per finger, and
    # with 10 N an off-centre A2G grasp spent the budget on the beads (A2G's average over the 7
    # training objects: 10 N 0.07 (6 trials each), 20 N 0.29, 30 N 0.14 (4 trials each; a harder
    # grip squeezes round objects out and tilts others). The protective stop is 30 N (paper 40 N):
    # a softer bead overlaps more at the same force.
    beads = MaterialConfig(youngs_modulus_pa=2e6)
    grip = GripperConfig(enabled=True, travel_speed_m_s=0.2, rotation_speed_rad_s=3.0, closing_speed_m_s=0.1,
                         lift_speed_m_s=0.2, force_limit_n=20.0, stall_force_n=30.0)
    return beads, SimConfig(dt_s=2.5e-4), grip


def preset_scene(preset: str, granular: bool = True, beads: int = 4000) -> SceneConfig:
    """The retrieval scene of ``preset``: ``beads`` banked, settled beads (``fast``: settled around
    the inserted gripper), or with ``granular`` False the open-air tabletop (no beads, no walls); the
    preset's gripper and :data:`CONTACT_PAIRS`; no object (add ``objects``)."""
    material, sim, grip = physics(preset)
    if granular:
        bed = BedConfig(count=beads, initial="settled", gripper_inserted=preset == "fast")
    else:
        bed = BedConfig(count=0, initial="lattice", walls=False)
    return SceneConfig(bead=material, bed=bed, sim=sim, gripper=grip, pairs=CONTACT_PAIRS)
