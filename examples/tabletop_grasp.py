"""A scripted, centred grasp and lift of one object on the table (no beads).

    python examples/tabletop_grasp.py --object cube [--json]

The object rests in its most stable pose; the open gripper descends around it to the working depth
(fingertips 15 mm above the table), closes until the object pushes back with the force limit, then
lifts 0.15 m. Success as the task judges it (docs/task.md): the object's centre rose by at least 0.08 m and lies between
the fingers. With --json the result is one JSON object on the last line of stdout.
"""

import argparse
import json
import sys

import numpy as np


def run(name: str, seed: int = 0) -> dict:
    import geodem
    from geodem.config import GripperConfig, ObjectConfig
    from geodem.layout import object_rest_pose
    from geodem_rl.terms import lifted_between_fingers

    geodem.init()
    cfg = geodem.SceneConfig(bed=geodem.BedConfig(count=0, container_x_m=0.4, container_y_m=0.4),
                             objects=ObjectConfig(shapes=(name,)), gripper=GripperConfig(enabled=True),
                             sim=geodem.SimConfig(seed=seed))
    scene = geodem.Scene(cfg)
    g = cfg.gripper
    # the object lies with its longest horizontal extent along the gripper's forward axis (x)
    shape = scene.shape(name)
    q, z = object_rest_pose(shape, scene.clump_local(name), cfg.objects.sphere_radius_m, 0.0)
    centre = np.array([0.2, 0.2, z])
    scene.set_gripper(None, (0.2, 0.2, 0.35))
    scene.set_object(None, name, centre, q)
    scene.step(2000)  # settle on the table
    x0 = scene.object_state()["x"][0].copy()
    scene.set_gripper(None, (x0[0], x0[1], 0.20), yaw=0.0)
    scene.run_gripper(scene.move_gripper(None, (0.0, 0.0, 0.015 - 0.20)) + 1)
    scene.close_gripper(None)
    scene.run_gripper(int(g.max_opening_m / (2 * g.closing_speed_m_s) / scene.dt) + 100)
    opening = float(scene.gripper_state()["opening"][0])
    scene.run_gripper(scene.move_gripper(None, (0.0, 0.0, g.lift_height_m), speed=g.lift_speed_m_s) + 1)
    x1 = scene.object_state()["x"][0]
    gp = scene.gripper_state()["pos"][0]
    rise = float(x1[2] - x0[2])
    lifted = bool(lifted_between_fingers(rise, x1[:2], gp[:2], opening))  # the task's rule
    return {"object": name, "lifted": lifted, "object_rise_m": rise,
            "grip_opening_m": opening, "mass_kg": shape.mass_kg}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--object", default="cube", help="object name (geodem.shapes.ALL_OBJECTS)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = run(args.object, args.seed)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{res['object']}: {'lifted' if res['lifted'] else 'NOT lifted'}, rose {res['object_rise_m']:.3f} m "
              f"(grip opening {res['grip_opening_m'] * 1000:.1f} mm)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
