"""Force-threshold calibration as the GEOTACT paper does it.

Drag the submerged gripper (fingertips at the working depth, at the travel speed) through a settled
bed without an object along a fixed trajectory with several direction changes, read the tactile
sensor at the end of every action step, and take the largest force seen; the threshold is the
smallest integer above it. By default the quantity is the largest grouped contact's force (what the
paper's simulation filters on); ``quantity="net"`` uses the net force instead (the real DISCO).

    python -m geodem.calibrate [--json] [--seed N] [--quantity {grouped,net}] [--beds N]

The task's presets are calibrated with ``python -m geodem_rl.calibrate`` (same procedure, the
preset's scene), which stores the result for the task to read.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

import numpy as np

from .beds import PHYSICS_VERSION
from .config import BedConfig, SceneConfig, SimConfig

__all__ = ["CALIBRATION_TRAJECTORY", "drag", "calibrate", "summary", "main"]

# One action = (dx, dy, dθ) in cm and degrees (the task's action units), applied in the world frame.
CALIBRATION_TRAJECTORY: tuple[tuple[float, float, float], ...] = (
    ((1, 0, 0),) * 6 + ((0, 1, 0),) * 3 + ((0, 0, 15),) * 2 + ((-1, 0, 0),) * 4
    + ((0, -1, 0),) * 3 + ((0, 0, -15),) * 2 + ((1, 1, 0),) * 3
)


def calibration_scene_config(seed: int = 0, bed: BedConfig | None = None, sim: SimConfig | None = None,
                             base: SceneConfig | None = None, beds: int = 1) -> SceneConfig:
    """The default bed (docs/physics.md) — or ``base``'s materials, bed, time step and gripper (a task
    preset) — settled around the inserted gripper, no object: a bank of ``beds`` beds, one env each."""
    base = base or SceneConfig()
    bed = replace(bed or base.bed, initial="settled", bank_size=beds, gripper_inserted=True)
    sim = replace(sim or base.sim, num_envs=beds, seed=seed)
    return replace(base, bed=bed, sim=sim, gripper=replace(base.gripper, enabled=True),
                   objects=replace(base.objects, shapes=()))


def drag(scene, trajectory, env=0, quantity: str = "grouped", progress: bool = False) -> np.ndarray:
    """Run ``trajectory`` (actions in cm / degrees) with the gripper of env ``env`` (an int, or a
    list of envs moved together); return the force (N) read at the end of each action step, the
    larger of the two fingers: shape (len(trajectory),), or (len(env), len(trajectory)) for a list."""
    from tqdm.auto import tqdm

    if quantity not in ("grouped", "net"):
        raise ValueError(f"quantity = {quantity!r} is out of range: allowed 'grouped' or 'net'")
    key = "force" if quantity == "grouped" else "net"
    envs = np.atleast_1d(np.asarray(env, dtype=np.int64))
    out = np.zeros((len(envs), len(trajectory)))
    for k, (dx, dy, dth) in enumerate(tqdm(trajectory, desc="dragging", disable=not progress, leave=False)):
        n = scene.move_gripper(envs, (dx * 0.01, dy * 0.01, 0.0), math.radians(dth))
        scene.step(n, env_ids=envs)
        out[:, k] = np.linalg.norm(scene.tactile()[key][envs], axis=-1).max(axis=-1)
    return out if np.ndim(env) else out[0]


def calibrate(seed: int = 0, quantity: str = "grouped", trajectory=CALIBRATION_TRAJECTORY,
              bed: BedConfig | None = None, sim: SimConfig | None = None, progress: bool = True,
              base: SceneConfig | None = None, beds: int = 1) -> dict:
    """Calibrate the threshold on ``beds`` settled beds (default: the default bed; ``base``: a
    preset's scene config), each dragged along ``trajectory``: a single bed's largest force is a
    chaotic quantity, so the result reports every bed's maximum, their mean and spread, and the
    threshold above the largest of them. Returns the figures as a dict."""
    if isinstance(beds, bool) or not isinstance(beds, int) or beds < 1:
        raise ValueError(f"beds = {beds!r} is out of range: allowed an integer >= 1")
    from .scene import Scene

    scene = Scene(calibration_scene_config(seed, bed, sim, base, beds), progress=progress)
    envs = list(range(beds))
    scene.reset(envs, beds=envs)  # bed b in env b
    forces = drag(scene, trajectory, env=envs, quantity=quantity, progress=progress)
    per_bed = forces.max(axis=1)
    max_force = float(per_bed.max())
    return {
        "max_force_n": max_force,
        "threshold_n": int(math.floor(max_force)) + 1,
        "beds": beds,
        "per_bed_max_n": [round(float(f), 4) for f in per_bed],
        "per_bed_mean_n": float(per_bed.mean()),
        "per_bed_std_n": float(per_bed.std(ddof=1)) if beds > 1 else 0.0,
        "quantity": quantity,
        "n_beads": scene.num_beads,
        "trajectory": [list(a) for a in trajectory],
        "trajectory_units": "cm, cm, degrees per action step (world frame)",
        "forces_n": [round(float(f), 4) for f in forces[0]],
        "seed": seed,
        "physics_version": PHYSICS_VERSION,
    }


def summary(res: dict) -> str:
    """One line: the per-bed maxima's mean, spread and maximum, and the threshold."""
    spread = (f" (mean {res['per_bed_mean_n']:.2f} ± {res['per_bed_std_n']:.2f} N over {res['beds']} beds)"
              if res["beds"] > 1 else "")
    return (f"largest {res['quantity']} contact force while dragging {len(res['trajectory'])} steps through "
            f"{res['n_beads']} beads: {res['max_force_n']:.2f} N{spread} -> threshold {res['threshold_n']} N")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="Calibrate the tactile force threshold (GEOTACT procedure).")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quantity", choices=["grouped", "net"], default="grouped")
    ap.add_argument("--beds", type=int, default=1, help="settled beds dragged (default 1)")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON line (the last line)")
    args = ap.parse_args(argv)
    from .runtime import init

    init()
    res = calibrate(args.seed, args.quantity, progress=not args.json, beds=args.beds)
    if args.json:
        print(json.dumps(res))
    else:
        print(summary(res))


if __name__ == "__main__":
    main()
