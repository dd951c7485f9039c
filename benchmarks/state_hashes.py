"""State hashes of small deterministic scenes: compare two builds (or thread counts) bit for bit.

    python benchmarks/state_hashes.py                  # one line per scene: name and sha256 prefix
    GEODEM_THREADS=1 python benchmarks/state_hashes.py # the same hashes on one thread

Scenes (CPU, fixed seeds):
- ``bed``: 2 envs of 2000 beads dropped from the lattice (the default materials, dt 1e-4 s), 1500 substeps;
- ``gripper``: 1 env, 2000 beads around the buried cube with the gripper inserted (dt 2.5e-4 s, beads
  E = 2e6 Pa), settled 600 substeps, then the gripper moves 3 cm forward, turns 15°, closes and lifts 2 cm;
- ``table``: 2 envs, no beads, the cube on the table, the gripper pushes it and grasps it.

Each hash covers the bead state (x, v, w), the bead–bead and bead–wall contact history, the object's
pose and momenta, the gripper and the tactile readout. Two builds with the same hashes produce the same
results on these scenes; a physics change (which bumps ``PHYSICS_VERSION``) changes them.
"""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np


def _digest(arrays: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _state(sc) -> dict:
    out = {"x": sc.bead_positions(), "v": sc.bead_velocities(), "w": sc.bead_angular_velocities()}
    hist = sc.contact_history()
    out.update({k: hist[k] for k in ("nbr_count", "nbr", "shear", "wall_shear") if k in hist})
    if sc.has_objects:
        out.update({"obj_" + k: v for k, v in sc.object_state().items()})
    if sc.config.gripper.enabled:
        st = sc.gripper_state()
        out.update({"gr_" + k: np.asarray(v) for k, v in st.items()})
        out.update({"tac_" + k: v for k, v in sc.tactile().items()})
    return out


def _grasp(sc, lift_m: float) -> None:
    sc.close_gripper(None)
    sc.run_gripper(4000, chunk=50)
    n = sc.move_gripper(None, (0.0, 0.0, lift_m), speed=sc.config.gripper.lift_speed_m_s)
    sc.step(n)


def scenes() -> dict[str, str]:
    import geodem
    from geodem.config import GripperConfig, MaterialConfig, ObjectConfig

    geodem.init()
    out = {}
    bed = geodem.BedConfig(count=2000, container_x_m=0.20, container_y_m=0.20)
    sc = geodem.Scene(geodem.SceneConfig(bed=bed, sim=geodem.SimConfig(num_envs=2, seed=3)), progress=False)
    sc.step(1500)
    out["bed"] = _digest(_state(sc))

    grip = GripperConfig(enabled=True, travel_speed_m_s=0.2, rotation_speed_rad_s=3.0, closing_speed_m_s=0.1,
                         lift_speed_m_s=0.2, stall_force_n=30.0)
    cfg = geodem.SceneConfig(bead=MaterialConfig(youngs_modulus_pa=2e6),
                             bed=geodem.BedConfig(count=2000, container_x_m=0.22, container_y_m=0.22,
                                                  gripper_inserted=True),
                             sim=geodem.SimConfig(dt_s=2.5e-4, num_envs=1, seed=1),
                             objects=ObjectConfig(shapes=("cube",)), gripper=grip)
    sc = geodem.Scene(cfg, progress=False)
    sc.step(600)
    sc.step(sc.move_gripper(None, (0.03, 0.0, 0.0)))
    sc.step(sc.move_gripper(None, (0.0, 0.0, 0.0), rotation=np.radians(15.0)))
    _grasp(sc, 0.02)
    out["gripper"] = _digest(_state(sc))

    cfg = geodem.SceneConfig(bed=geodem.BedConfig(count=0, walls=False),
                             sim=geodem.SimConfig(dt_s=2.5e-4, num_envs=2, seed=2),
                             objects=ObjectConfig(shapes=("cube",)), gripper=grip)
    sc = geodem.Scene(cfg, progress=False)
    sc.step(200)
    sc.step(sc.move_gripper(None, (0.02, 0.0, 0.0)))
    _grasp(sc, 0.03)
    out["table"] = _digest(_state(sc))
    return out


def main() -> int:
    from geodem.runtime import runtime_info

    res = scenes()
    info = runtime_info()
    for k, v in res.items():
        print(f"{k:8s} {v}")
    print(json.dumps({"threads": info.threads, "arch": info.arch, **res}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
