"""A finger drives into a buried object: the gripper, inserted at working depth in a settled bed,
moves straight forward; the object lies ahead of its left finger (the task's episode layout, docs/task.md).

    python examples/buried_push.py --object cube [--json] [--beads 4000]

Reports the largest grouped contact force read on the fingers at the end of each 1 cm action step and
how far the object moved. With --json the result is one JSON object on the last line of stdout.
"""

import argparse
import json

import numpy as np


def run(name: str, beads: int = 4000, seed: int = 0, steps: int = 15, progress: bool = True) -> dict:
    import geodem
    from geodem.calibrate import drag
    from geodem.config import GripperConfig, ObjectConfig

    geodem.init()
    bed = geodem.BedConfig(count=beads, initial="settled", bank_size=2, gripper_inserted=True)
    cfg = geodem.SceneConfig(bed=bed, objects=ObjectConfig(shapes=(name,)), gripper=GripperConfig(enabled=True),
                             sim=geodem.SimConfig(seed=seed))
    scene = geodem.Scene(cfg, progress=progress)
    x0 = scene.object_state()["x"][0].copy()
    forces = drag(scene, ((1, 0, 0),) * steps)  # 1 cm actions straight forward, as the approach does
    x1 = scene.object_state()["x"][0]
    return {"object": name, "max_force_n": float(forces.max()), "object_displacement_m": float(np.linalg.norm(x1 - x0)),
            "forces_n": [round(float(f), 3) for f in forces], "n_beads": beads, "bed_index": int(scene.bed_index[0])}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--object", default="cube")
    ap.add_argument("--beads", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=15, help="1 cm steps forward")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = run(args.object, args.beads, args.seed, args.steps, progress=not args.json)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{res['object']}: largest finger force {res['max_force_n']:.2f} N, object moved "
              f"{res['object_displacement_m'] * 100:.1f} cm")


if __name__ == "__main__":
    main()
