"""Task-level throughput of the retrieval task: env-steps/s of one policy action, and the seconds an
episode spends in its start (bed restore + descend/shake/approach) and its grasp-and-lift.

    python benchmarks/task_steps.py --physics fast --num-envs 4 --steps 20 --json
    python benchmarks/task_steps.py --physics paper --num-envs 1 --steps 5
    python benchmarks/task_steps.py --mode tabletop --num-envs 64 --steps 8   # no beads (GEOTACT-tabletop)

The bank of settled beds is built (or loaded) first and not timed. Then, for ``--num-envs`` envs of
4000 beads (``--beads``) with the cube (``--object``):
- episode start: ``reset()`` of every env, seconds per env (the envs run batched), and its two parts:
  the reset (draw the layout, restore a banked bed) and the approach (descend in ``paper``, shake,
  advance 1 cm per step until the first pushing contact; re-drawn misses included);
- action steps: ``--steps`` steps of seeded random moves (dx, dy, dθ; no grasp), env-steps/s =
  envs × steps / wall time; each step is one 1 cm / 15° action with the preset's substeps;
- grasp-and-lift: every env closes, lifts and is judged at once, seconds per env.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def run(physics: str, num_envs: int, steps: int, beads: int, obj: str, seed: int, mode: str = "granular") -> dict:
    import torch

    import geodem
    from geodem_rl.config import TaskConfig
    from geodem_rl.env import RetrievalEnv

    geodem.init()
    t0 = time.perf_counter()
    env = RetrievalEnv(TaskConfig(mode=mode, objects=(obj,), num_envs=num_envs, seed=seed, physics=physics,
                                  beads=beads, max_episode_steps=steps + 1), progress=True)
    setup = time.perf_counter() - t0  # bank (built or loaded), compile, first episode start
    spent = {"_draw": 0.0, "_approach": 0.0}  # the episode start's two parts, timed where they run

    def timed(name):
        method = getattr(env, name)

        def wrapper(*args):
            t = time.perf_counter()
            out = method(*args)
            spent[name] += time.perf_counter() - t
            return out
        return wrapper

    env._draw, env._approach = timed("_draw"), timed("_approach")
    t0 = time.perf_counter()
    env.reset()
    start = time.perf_counter() - t0
    g = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        a = torch.stack([torch.randint(0, 3, (num_envs,), generator=g) for _ in range(3)]
                        + [torch.zeros(num_envs, dtype=torch.long)], dim=1).float()
        env.step(a)
    moves = time.perf_counter() - t0
    t0 = time.perf_counter()
    env._grasp(np.arange(num_envs))
    grasp = time.perf_counter() - t0
    sc = env.scene
    return {"mode": mode, "physics": physics, "num_envs": num_envs, "beads": sc.num_beads, "object": obj,
            "steps": steps,
            "substeps_per_action": env._unit_substeps, "dt_s": sc.dt, "threads": sc.threads,
            "env_steps_per_s": num_envs * steps / moves, "episode_start_s_per_env": start / num_envs,
            "reset_s_per_env": spent["_draw"] / num_envs, "approach_s_per_env": spent["_approach"] / num_envs,
            "approach_misses": int(env.total_misses),
            "grasp_lift_s_per_env": grasp / num_envs, "episode_start_wall_s": start, "grasp_lift_wall_s": grasp,
            "setup_s": setup}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Env-steps/s of the retrieval task.")
    ap.add_argument("--mode", choices=["granular", "tabletop"], default="granular")
    ap.add_argument("--physics", choices=["paper", "fast"], default="fast")
    ap.add_argument("--num-envs", type=int, default=4)
    ap.add_argument("--steps", type=int, default=20, help="timed action steps (< the 100-step episode limit)")
    ap.add_argument("--beads", type=int, default=4000)
    ap.add_argument("--object", default="cube")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the result as one JSON line (the last line)")
    args = ap.parse_args(argv)
    if not 1 <= args.steps < 100 or args.num_envs < 1:
        print("error: --steps must be in [1, 99] and --num-envs >= 1", file=sys.stderr)
        return 2
    res = run(args.physics, args.num_envs, args.steps, args.beads, args.object, args.seed, args.mode)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"{res['mode']}, {res['physics']}: {res['num_envs']} envs × {res['beads']} beads, "
              f"{res['threads']} threads: "
              f"{res['env_steps_per_s']:.2f} env-steps/s ({res['substeps_per_action']} substeps per action); "
              f"episode start {res['episode_start_s_per_env']:.2f} s/env (reset {res['reset_s_per_env']:.2f}, "
              f"approach {res['approach_s_per_env']:.2f}), grasp-and-lift {res['grasp_lift_s_per_env']:.2f} s/env")
    return 0


if __name__ == "__main__":
    sys.exit(main())
