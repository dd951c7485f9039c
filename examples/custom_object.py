"""Your own object, buried in a small bed of beads and grasped by the gripper.

    python examples/custom_object.py [--mesh part.stl --mass 0.2] [--beads 500] [--json]

Without ``--mesh`` it writes an STL of its own (a capsule 7 cm long and 3 cm across, in metres).
The mesh becomes an object (``geodem.shapes.from_mesh`` checks it, ``geodem.shapes.register`` names
it after the file), lies on the floor of a 0.2 m box in its most stable pose, and the beads' lattice
fills the box around it and settles (0.4 s) over it. The open gripper then comes down around it to
the working depth (fingertips 15 mm above the floor), closes until the object pushes back with the
force limit and lifts 0.15 m (the ``fast`` preset's physics). It reports whether the object was
lifted (the task's rule, docs/task.md: it rose at least 0.08 m and lies between the fingers) and
clear of the bed. With --json the result is one JSON object on the last line of stdout.
"""

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

BOX_M = 0.2  # container side: room for the open gripper (0.17 m across)


def write_capsule(path: Path) -> Path:
    """An STL of a capsule, 3 cm across and 7 cm long overall, in metres."""
    import trimesh

    trimesh.creation.capsule(height=0.04, radius=0.015, count=[16, 16]).export(path)
    return path


def run(mesh: str | None = None, mass: float = 0.1, beads: int = 500, seed: int = 0) -> dict:
    import geodem
    from geodem import shapes
    from geodem.beds import bed_seed, lattice_positions, near_points
    from geodem.config import ObjectConfig
    from geodem.layout import object_rest_pose
    from geodem.presets import preset_scene
    from geodem_rl.terms import lifted_between_fingers

    geodem.init()
    if mesh is None:
        mesh = str(write_capsule(Path(tempfile.mkdtemp()) / "capsule.stl"))
    shape = shapes.from_mesh(mesh, mass=mass)  # named after the file: "capsule"
    name = shapes.register(shape.name, shape).name
    base = preset_scene("fast", granular=True, beads=beads)  # the task's beads, gripper and contact pairs
    bed = replace(base.bed, container_x_m=BOX_M, container_y_m=BOX_M, initial="lattice", gripper_inserted=False)
    cfg = replace(base, bed=bed, objects=ObjectConfig(shapes=(name,)), sim=replace(base.sim, seed=seed))
    scene = geodem.Scene(cfg, progress=False)
    g, rc = cfg.gripper, cfg.objects.sphere_radius_m
    # the object on the floor in the middle, its longest side along x; beads fill the box around it
    q, z = object_rest_pose(shape, scene.clump_local(name), rc, 0.0)
    scene.set_gripper(None, (0.5 * BOX_M, 0.5 * BOX_M, 0.25))  # out of the way
    scene.set_object(None, name, (0.5 * BOX_M, 0.5 * BOX_M, z), q)
    centres, _ = scene.clump_spheres(0)
    keep_out = cfg.bed.bead_radius_m + rc + cfg.bed.lattice_gap_m
    scene.set_beads(None, lattice_positions(cfg.bed, bed_seed(seed, 0), lambda p: near_points(p, centres, keep_out)))
    scene.settle(0.4, progress=False)
    x0 = scene.object_state()["x"][0].copy()
    surface = float(scene.bead_positions()[0][:, 2].max()) + cfg.bed.bead_radius_m
    buried = bool(float(scene.clump_spheres(0)[0][:, 2].max()) + rc < surface)  # its top under the bed's
    # down around it, close, lift
    scene.set_gripper(None, (x0[0], x0[1], surface + 0.02), yaw=0.0)
    scene.run_gripper(scene.move_gripper(None, (0.0, 0.0, 0.015 - surface - 0.02)) + 1)
    scene.close_gripper(None)
    scene.run_gripper(int(g.max_opening_m / (2 * g.closing_speed_m_s) / scene.dt) + 100)
    opening = float(scene.gripper_state()["opening"][0])
    scene.run_gripper(scene.move_gripper(None, (0.0, 0.0, g.lift_height_m), speed=g.lift_speed_m_s) + 1)
    x1 = scene.object_state()["x"][0]
    low = float(scene.clump_spheres(0)[0][:, 2].min()) - rc  # the object's lowest point now
    rise = float(x1[2] - x0[2])
    lifted = bool(lifted_between_fingers(rise, x1[:2], scene.gripper_state()["pos"][0, :2], opening))
    return {"object": name, "mesh": str(Path(mesh).resolve()), "mass_kg": shape.mass_kg,
            "hash": shapes.shape_hash(shape), "n_beads": beads, "buried": buried, "bed_surface_m": surface,
            "lifted": lifted, "clear_of_bed": low > surface, "object_rise_m": rise, "grip_opening_m": opening}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mesh", default=None, help="a closed mesh (STL, OBJ, PLY) in metres (default: a capsule)")
    ap.add_argument("--mass", type=float, default=0.1, help="its mass, kg (default 0.1)")
    ap.add_argument("--beads", type=int, default=500, help="beads in the 0.2 m box (500: about 4 cm deep)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from geodem.errors import ConfigError

    try:
        res = run(args.mesh, args.mass, args.beads, args.seed)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{res['object']} ({res['mass_kg']:g} kg, {'buried' if res['buried'] else 'not buried'} under "
              f"{res['n_beads']} beads): {'lifted' if res['lifted'] else 'NOT lifted'}, rose "
              f"{res['object_rise_m']:.3f} m{', clear of the bed' if res['clear_of_bed'] else ''} "
              f"(grip opening {res['grip_opening_m'] * 1000:.1f} mm)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
