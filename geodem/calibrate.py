"""Force-threshold calibration as the GEOTACT paper does it.

Drag the submerged gripper (fingertips at the working depth, at the travel speed) through a settled
bed without an object along a fixed trajectory with several direction changes, read the tactile
sensor at the end of every action step, and take the largest force seen; the threshold is the
smallest integer above it. By default the quantity is the largest grouped contact's force (what the
paper's simulation filters on); ``quantity="net"`` uses the net force instead (the real DISCO).

    python -m geodem.calibrate [--json] [--seed N] [--quantity {grouped,net}]
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

import numpy as np

from .config import BedConfig, GripperConfig, SceneConfig, SimConfig

__all__ = ["CALIBRATION_TRAJECTORY", "drag", "calibrate", "main"]

# One action = (dx, dy, dθ) in cm and degrees (the task's action units), applied in the world frame.
CALIBRATION_TRAJECTORY: tuple[tuple[float, float, float], ...] = (
    ((1, 0, 0),) * 6 + ((0, 1, 0),) * 3 + ((0, 0, 15),) * 2 + ((-1, 0, 0),) * 4
    + ((0, -1, 0),) * 3 + ((0, 0, -15),) * 2 + ((1, 1, 0),) * 3
)


def calibration_scene_config(seed: int = 0, bed: BedConfig | None = None, sim: SimConfig | None = None,
                             base: SceneConfig | None = None) -> SceneConfig:
    """The default bed (PHYSICS.md) — or ``base``'s materials, bed, time step and gripper (a task
    preset) — settled around the inserted gripper, one env, no object."""
    base = base or SceneConfig()
    bed = replace(bed or base.bed, initial="settled", bank_size=1, gripper_inserted=True)
    sim = replace(sim or base.sim, num_envs=1, seed=seed)
    return replace(base, bed=bed, sim=sim, gripper=replace(base.gripper, enabled=True),
                   objects=replace(base.objects, shapes=()))


def drag(scene, trajectory, env: int = 0, quantity: str = "grouped", progress: bool = False) -> np.ndarray:
    """Run ``trajectory`` (actions in cm / degrees) with the scene's gripper; return the force (N)
    read at the end of each action step, the larger of the two fingers, shape (len(trajectory),)."""
    from tqdm.auto import tqdm

    if quantity not in ("grouped", "net"):
        raise ValueError(f"quantity = {quantity!r} is out of range: allowed 'grouped' or 'net'")
    key = "force" if quantity == "grouped" else "net"
    out = np.zeros(len(trajectory))
    for k, (dx, dy, dth) in enumerate(tqdm(trajectory, desc="dragging", disable=not progress, leave=False)):
        n = scene.move_gripper([env], (dx * 0.01, dy * 0.01, 0.0), math.radians(dth))
        scene.step(n)
        out[k] = np.linalg.norm(scene.tactile()[key][env], axis=-1).max()
    return out


def calibrate(seed: int = 0, quantity: str = "grouped", trajectory=CALIBRATION_TRAJECTORY, bed: BedConfig | None = None,
              sim: SimConfig | None = None, progress: bool = True, base: SceneConfig | None = None) -> dict:
    """Calibrate the threshold on a bed (default: PHYSICS.md's; ``base``: a preset's scene config);
    returns the figures as a dict."""
    from .scene import Scene

    scene = Scene(calibration_scene_config(seed, bed, sim, base), progress=progress)
    forces = drag(scene, trajectory, quantity=quantity, progress=progress)
    max_force = float(forces.max())
    return {
        "max_force_n": max_force,
        "threshold_n": int(math.floor(max_force)) + 1,
        "quantity": quantity,
        "n_beads": scene.num_beads,
        "trajectory": [list(a) for a in trajectory],
        "trajectory_units": "cm, cm, degrees per action step (world frame)",
        "forces_n": [round(float(f), 4) for f in forces],
        "seed": seed,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="Calibrate the tactile force threshold (GEOTACT procedure).")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quantity", choices=["grouped", "net"], default="grouped")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON line (the last line)")
    args = ap.parse_args(argv)
    from . import init

    init()
    res = calibrate(args.seed, args.quantity, progress=not args.json)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"largest {res['quantity']} contact force while dragging {len(res['trajectory'])} steps through "
              f"{res['n_beads']} beads: {res['max_force_n']:.2f} N -> threshold {res['threshold_n']} N")


if __name__ == "__main__":
    main()
