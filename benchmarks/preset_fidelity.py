"""What the task's ``fast`` physics preset costs in fidelity, measured against ``paper``.

    python benchmarks/preset_fidelity.py [--presets fast,paper] [--json]

Per preset, on the task's 4000-bead bed settled around the inserted gripper (no object): the
calibrated threshold (``geodem.calibrate`` on that bed: the largest grouped contact force along the
calibration trajectory), the bed height (mean top of the 50 highest beads), and the net drag on the
fingers moving forward at 4 cm below the surface (mean over 1 cm steps 3–8), with dt and the substeps
one 1 cm action takes.
"""

import argparse
import json

import numpy as np


def measure(preset: str) -> dict:
    import geodem
    from geodem.calibrate import calibrate, calibration_scene_config, drag
    from geodem.presets import preset_scene

    base = preset_scene(preset)  # the task's granular scene of the preset (4000 beads), no object
    res = calibrate(0, base=base, progress=False)
    sc = geodem.Scene(calibration_scene_config(0, base=base), progress=False)
    x = sc.bead_positions()[0]
    top = float(np.sort(x[:, 2])[-50:].mean() + sc.config.bed.bead_radius_m)
    st = sc.gripper_state()
    sc.set_gripper([0], (st["pos"][0, 0], st["pos"][0, 1], top - 0.04), 0.0)
    sc.step(int(0.05 / sc.dt))
    f = drag(sc, ((1, 0, 0),) * 8, quantity="net")
    return {"max_force_n": res["max_force_n"], "threshold_n": res["threshold_n"], "bed_top_m": top,
            "drag_net_4cm_n_mean": float(f[2:].mean()), "dt_s": sc.dt,
            "substeps_per_cm": int(round(0.01 / base.gripper.travel_speed_m_s / sc.dt))}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--presets", default="fast,paper")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    import geodem

    geodem.init()
    out = {p: measure(p) for p in args.presets.split(",")}
    if args.json:
        print(json.dumps(out))
    else:
        for p, r in out.items():
            print(f"{p}: threshold {r['threshold_n']} N (max {r['max_force_n']:.2f} N), "
                  f"bed top {r['bed_top_m']:.4f} m, "
                  f"drag at 4 cm {r['drag_net_4cm_n_mean']:.2f} N, dt {r['dt_s']:g} s, "
                  f"{r['substeps_per_cm']} substeps/cm")


if __name__ == "__main__":
    main()
