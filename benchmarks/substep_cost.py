"""What one substep of the granular training scene costs, and how much of it is the bed itself.

    GEODEM_THREADS=1 python benchmarks/substep_cost.py
    python benchmarks/substep_cost.py --json

Times the fused CPU driver (µs per env-substep, and substeps per Verlet-list rebuild) on the pinned
training scene of the speed issue (``fast`` physics, 4000 beads, the cube, travel 0.2 m/s, no object
rolling friction; the bank is built or loaded first) in four ways: seeded random policy moves; the
gripper holding still; the same bead positions with neither object nor gripper; and the anchors'
``settle-4000`` bed once settled, with its own materials and with the ``fast`` preset's. Builds are
comparable only within one run (the VM's speed drifts).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def _still(scene, substeps: int) -> dict:
    """:func:`_timed` over ``substeps`` substeps of nothing commanded, after 200 untimed ones (the
    first compiles the kernels)."""
    scene.step(200)
    return _timed(scene, substeps, lambda: scene.step(substeps))


def _timed(scene, substeps: int, advance) -> dict:
    """µs per env-substep and substeps per rebuild while ``advance()`` runs ``substeps`` substeps."""
    import taichi as ti

    before = scene.list_rebuilds().sum()
    ti.sync()
    t0 = time.perf_counter()
    advance()
    ti.sync()
    wall = time.perf_counter() - t0
    rebuilds = max(1, int(scene.list_rebuilds().sum() - before))
    env_substeps = substeps * scene.num_envs
    return {"us_per_env_substep": wall / env_substeps * 1e6, "substeps_per_rebuild": env_substeps / rebuilds}


def _moves(env, steps: int, seed: int) -> dict:
    """Seeded random moves (dx, dy, dθ; no grasp); substeps counted from the engine's clock."""
    import torch

    g = torch.Generator().manual_seed(seed)
    n = env.num_envs

    def advance(count=steps):
        for _ in range(count):
            a = torch.stack([torch.randint(0, 3, (n,), generator=g) for _ in range(3)]
                            + [torch.zeros(n, dtype=torch.long)], dim=1)
            env.step(a)

    advance(1)  # compiles the kernels; not timed
    t0 = env.scene.time_s[:n].copy()
    out = _timed(env.scene, 1, advance)  # per call; rescaled below by the substeps actually run
    substeps = float(np.mean(env.scene.time_s[:n] - t0)) / env.scene.dt
    out["us_per_env_substep"] /= substeps
    out["substeps_per_rebuild"] *= substeps
    return out


def run(substeps: int, steps: int, seed: int) -> list[dict]:
    import geodem
    import steps_per_sec as sp
    from geodem.beds import lattice_positions
    from geodem.config import ObjectConfig
    from geodem_rl.config import TaskConfig, scene_config
    from geodem_rl.env import RetrievalEnv

    geodem.init()
    task = TaskConfig(mode="granular", objects=("cube",), num_envs=1, seed=seed, physics="fast", beads=4000,
                      object_rolling_friction=0.0, travel_speed_m_s=0.2)
    env = RetrievalEnv(task, progress=False)
    env.reset()
    rows = [{"scene": "training scene, random policy moves", **_moves(env, steps, seed)}]
    sc = env.scene
    rows.append({"scene": "training scene, gripper still", **_still(sc, substeps)})
    x, v = sc.bead_positions()[:1].copy(), sc.bead_velocities()[:1].copy()
    base = scene_config(task)
    bare = replace(base, objects=ObjectConfig(), gripper=replace(base.gripper, enabled=False),
                   bed=replace(base.bed, initial="lattice", bank_size=1, gripper_inserted=False))
    bed = geodem.Scene(bare, progress=False)
    bed.set_beads(None, x, v)
    rows.append({"scene": "the same beads, no object, no gripper",
                 **_still(bed, substeps)})
    for label, fast in (("settle-4000, settled", False), ("settle-4000, settled, fast materials", True)):
        cfg = sp.scene_config("settle-4000", 1)
        if fast:
            cfg = replace(cfg, bead=base.bead, sim=replace(cfg.sim, dt_s=base.sim.dt_s))
        s = geodem.Scene(cfg, progress=False)
        s.set_beads(None, lattice_positions(cfg.bed, np.random.default_rng(12345)))
        s.step(sp.SETTLE_STEPS)
        rows.append({"scene": label, **_still(s, substeps)})
    threads = geodem.init().threads
    return [{**r, "threads": threads} for r in rows]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--substeps", type=int, default=1500, help="substeps timed per still scene (default 1500)")
    ap.add_argument("--steps", type=int, default=6, help="policy steps timed in the moving scene (default 6)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = ap.parse_args(argv)
    rows = run(args.substeps, args.steps, args.seed)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(f"{'scene':42s} {'us/env-substep':>15s} {'substeps/rebuild':>17s}   ({rows[0]['threads']} threads)")
        for r in rows:
            print(f"{r['scene']:42s} {r['us_per_env_substep']:15.0f} {r['substeps_per_rebuild']:17.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
