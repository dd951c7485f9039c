"""The task's force thresholds: :func:`geodem.calibrate.calibrate` on each physics preset's granular
scene, over several beds, stored with the physics version it belongs to.

    python -m geodem_rl.calibrate --physics fast --beds 10            # print the figures
    python -m geodem_rl.calibrate --physics fast --beds 10 --write    # and store them for the task

:data:`CALIBRATION_FILE` (``geodem_rl/calibration.json``, kept by :mod:`geodem_rl.thresholds`) holds,
per preset, the calibration of one :data:`geodem.PHYSICS_VERSION`; :func:`calibrated_threshold` reads
the granular threshold from it and refuses a calibration of another physics version (re-run this
command after a physics change).
"""

from __future__ import annotations

import argparse
import json
import sys

from .thresholds import CALIBRATION_FILE, calibrated_threshold, store

__all__ = ["CALIBRATION_FILE", "calibrated_threshold", "calibrate_preset", "main"]


def calibrate_preset(physics: str, beds: int, seed: int = 0, progress: bool = True) -> dict:
    """Calibrate preset ``physics`` on the task's granular scene (4000 beads, the preset's materials,
    time step and gripper, no object), over ``beds`` beds."""
    from geodem.calibrate import calibrate
    from geodem.presets import preset_scene

    base = preset_scene(physics)
    res = calibrate(seed, base=base, beds=beds, progress=progress)
    return dict(res, physics=physics)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Calibrate the task's granular force threshold of a physics preset.")
    ap.add_argument("--physics", choices=["paper", "fast"], required=True)
    ap.add_argument("--beds", type=int, default=10, help="settled beds dragged (default 10)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", action="store_true", help=f"store the result in {CALIBRATION_FILE.name} for the task")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON line (the last line)")
    args = ap.parse_args(argv)
    if args.beds < 1:
        print(f"error: --beds = {args.beds} is out of range: allowed >= 1", file=sys.stderr)
        return 2
    import geodem
    from geodem.calibrate import summary

    geodem.init()
    res = calibrate_preset(args.physics, args.beds, args.seed, progress=not args.json)
    print(f"{args.physics}: {summary(res)}")
    if args.write:
        store(args.physics, res)
        print(f"stored in {CALIBRATION_FILE}")
    if args.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
