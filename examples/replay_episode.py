"""Record one scripted push-and-grasp in a settled bed as a self-contained HTML replay (meshcat).

    python examples/replay_episode.py --out replay.html [--beads 4000] [--object cube] [--png shot.png] [--json]

The gripper is inserted at working depth with the object 0.10 m ahead of one finger (the episode
layout, docs/task.md). It moves forward in 1 cm steps until that finger reads the force threshold
(or ``--forward`` steps), swings 90° about that finger in 15° steps so that the other finger comes
round in front of the object, closes until the object (or a bead trapped against it) pushes back
with the force limit, and lifts 0.15 m in 1 cm steps. A frame is captured after every action step,
and every 0.1 s while closing. By default the bed is drawn cut open through the object's starting y
(``--full-bed`` draws all of it). Prints the path and the file size; with --json one JSON object
on the last line of stdout.
"""

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

THRESHOLD_N = 5.0  # the calibrated contact threshold (README, "Calibration")


def _swing(scene, pivot_finger: int, angle_rad: float) -> int:
    """Command a yaw change of ``angle_rad`` about finger ``pivot_finger``'s axis (env 0); returns substeps."""
    st = scene.gripper_state()
    origins, _ = scene.finger_frames()
    centre, pivot = st["pos"][0].astype(np.float64), origins[0, pivot_finger]
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    rel = centre[:2] - pivot[:2]
    moved = pivot[:2] + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])
    return scene.move_gripper(None, (moved[0] - centre[0], moved[1] - centre[1], 0.0), angle_rad)


def episode(name: str = "cube", beads: int = 4000, seed: int = 0, forward: int = 12, progress: bool = True, **options):
    """Run the scripted episode; returns the scene, its :class:`geodem.viz.Recorder` (``options``
    go to it), the action steps of each phase and the object's start position (m)."""
    import geodem
    from geodem import viz
    from geodem.config import GripperConfig, ObjectConfig

    geodem.init()
    bed = geodem.BedConfig(count=beads, initial="settled", bank_size=1, gripper_inserted=True)
    cfg = geodem.SceneConfig(bed=bed, objects=ObjectConfig(shapes=(name,)), gripper=GripperConfig(enabled=True),
                             sim=geodem.SimConfig(seed=seed))
    scene = geodem.Scene(cfg, progress=progress)
    g = cfg.gripper
    x0 = scene.object_state()["x"][0].copy()
    side = 0 if x0[1] >= scene.gripper_state()["pos"][0, 1] else 1  # the finger the object lies ahead of
    options.setdefault("section", float(x0[1]))
    rec = viz.Recorder(scene, **options)
    rec.capture(scene)
    # Forward in 1 cm steps until the finger in line with the object touches it
    steps = {"forward": 0, "swing": 0, "close": 0, "lift": 0}
    for _ in range(forward):
        scene.step(scene.move_gripper(None, (0.01, 0.0, 0.0)))
        rec.capture(scene)
        steps["forward"] += 1
        if np.linalg.norm(scene.tactile()["force"][0, side]) >= THRESHOLD_N:
            break
    # Swing the other finger round in front of the object: 6 × 15° about the touching finger
    for _ in range(6):
        scene.step(_swing(scene, side, math.radians(15.0 if side == 0 else -15.0)))
        rec.capture(scene)
        steps["swing"] += 1
    # Close until the object (or a bead trapped against it) pushes back with the force limit
    scene.close_gripper(None)
    chunk = int(round(0.1 / scene.dt))
    while steps["close"] < int(math.ceil(g.max_opening_m / (2 * g.closing_speed_m_s) / 0.1)) + 2:
        if scene.run_gripper(chunk, chunk=chunk) == 0:
            break
        rec.capture(scene)
        steps["close"] += 1
    # Lift in 1 cm steps
    for _ in range(int(round(g.lift_height_m / 0.01))):
        scene.step(scene.move_gripper(None, (0.0, 0.0, 0.01), speed=g.lift_speed_m_s))
        rec.capture(scene)
        steps["lift"] += 1
    return scene, rec, steps, x0


def run(out, name: str = "cube", beads: int = 4000, seed: int = 0, forward: int = 12, max_beads=None, max_frames=None,
        full_bed: bool = False, color_by: str = "depth", png=None, progress: bool = True) -> dict:
    """Record the episode to ``out`` (and a screenshot to ``png``); returns the figures as a dict."""
    from geodem import viz
    from geodem_rl.terms import lifted_between_fingers

    t0 = time.perf_counter()
    options = dict(max_frames=max_frames, max_beads=max_beads, color_by=color_by)
    if full_bed:
        options["section"] = None
    scene, rec, steps, x0 = episode(name, beads, seed, forward, progress, **options)
    x1 = scene.object_state()["x"][0]
    st = scene.gripper_state()
    rise = float(x1[2] - x0[2])
    lifted = bool(lifted_between_fingers(rise, x1[:2], st["pos"][0, :2], float(st["opening"][0])))  # the task's rule
    out = Path(out)
    size = rec.save(out)
    res = {"path": str(out), "bytes": size, "frames": rec.saved_frames, "captured": len(rec),
           "bytes_per_frame": None, "object": name, "n_beads": beads,
           "beads_drawn_last_frame": int(len(rec.frames[-1].q_pos)),
           "steps": steps, "lifted": lifted, "object_rise_m": rise,
           "elapsed_s": round(time.perf_counter() - t0, 1)}
    empty = len(viz.viewer_html().encode("utf-8"))  # the viewer alone
    res["bytes_per_frame"] = int((size - empty) / max(1, res["frames"]))
    if png is not None:  # the grasp: the last frame before the lift (when all captured frames are kept)
        grasp = min(1 + steps["forward"] + steps["swing"] + steps["close"], rec.saved_frames) - 1
        viz.screenshot(out, png, fragment=f"frame={grasp}")
        res["png"] = str(png)
    return res


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="replay.html", help="HTML file to write")
    ap.add_argument("--object", default="cube", help="object name (geodem.shapes.ALL_OBJECTS)")
    ap.add_argument("--beads", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--forward", type=int, default=12, help="most 1 cm steps forward before the swing")
    ap.add_argument("--max-beads", type=int, default=None, help="draw a random subset of this many beads")
    ap.add_argument("--max-frames", type=int, default=None, help="keep at most this many evenly spaced frames")
    ap.add_argument("--color-by", choices=["depth", "speed"], default="depth")
    ap.add_argument("--full-bed", action="store_true", help="draw every bead (default: the bed cut open at the object)")
    ap.add_argument("--png", default=None,
                    help="also save a headless-Chromium screenshot of the grasp (before the lift) here")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = run(args.out, args.object, args.beads, args.seed, args.forward, args.max_beads, args.max_frames,
              args.full_bed, args.color_by, args.png, progress=not args.json)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{res['path']}: {res['bytes'] / 1e6:.2f} MB, {res['frames']} frames "
              f"(≈{res['bytes_per_frame'] / 1e3:.0f} kB a frame); "
              f"{res['object']} {'lifted' if res['lifted'] else 'not lifted'}, rose {res['object_rise_m']:.3f} m")


if __name__ == "__main__":
    main()
