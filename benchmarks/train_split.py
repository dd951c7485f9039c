"""Where a training run's wall time goes: reset, approach, policy steps, close, lift, PPO update.

Runs ``python -m geodem_rl.train`` in this process with timers around the task's episode phases and
rsl-rl's PPO update, then prints seconds, env-substeps (substeps × envs stepped) and the cost per
env-substep of each phase, and granular env steps per hour::

    python benchmarks/train_split.py --json -- --preset geotact-granular --objects cube --num-envs 8 \
        --iterations 4 --physics fast --beads 4000 --pose stable --object-rolling-friction 0 \
        --travel-speed 0.2 --ppo num_steps_per_env=8 --run-dir runs/split

Everything after ``--`` is passed to the training command. Phases (exclusive: a phase's time excludes
the phases nested in it):
- ``reset``: drawing a layout and restoring a banked bed (``RetrievalEnv._draw``);
- ``approach``: descend (``paper``), shake and advance until the first pushing contact;
- ``moves``: the policy's 1 cm / 15° moves (``RetrievalEnv._apply_moves``);
- ``close``: closing the fingers (``Scene.run_gripper`` inside a grasp); ``lift``: the rest of the grasp;
- ``ppo_update``: rsl-rl's ``PPO.update`` (the gradient steps);
- ``other``: everything else (policy inference, observations, logging, checkpoints, set-up).

``--baseline-iterations K`` first runs the same command for K iterations in a fresh run directory
and reports the difference (the stepping cost of the extra iterations, start-up and the first
episode starts cancel): the issue's "4 − 1 iterations" figure.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
import time
from pathlib import Path

PHASES = ("reset", "approach", "moves", "close", "lift", "ppo_update")


class Split:
    """Exclusive wall time and env-substeps per phase."""

    def __init__(self):
        self.seconds = dict.fromkeys(PHASES + ("other",), 0.0)
        self.substeps = dict.fromkeys(PHASES + ("other",), 0)
        self.stack: list[tuple[str, float]] = []

    def current(self) -> str:
        return self.stack[-1][0] if self.stack else "other"

    @contextlib.contextmanager
    def phase(self, name: str):
        now = time.perf_counter()
        if self.stack:  # pause the enclosing phase
            outer, since = self.stack[-1]
            self.seconds[outer] += now - since
        self.stack.append((name, now))
        try:
            yield
        finally:
            end = time.perf_counter()
            _, since = self.stack.pop()
            self.seconds[name] += end - since
            if self.stack:
                outer, _ = self.stack[-1]
                self.stack[-1] = (outer, end)


def install(split: Split) -> list:
    """Wrap the task's phase methods and PPO.update; returns (owner, name, original) for undoing."""
    import numpy as np
    from rsl_rl.algorithms import PPO

    import geodem
    from geodem_rl.env import RetrievalEnv

    undo = []

    def wrap(owner, name, label):
        orig = getattr(owner, name)

        def wrapped(*args, **kwargs):
            with split.phase(label(args) if callable(label) else label):
                return orig(*args, **kwargs)
        setattr(owner, name, wrapped)
        undo.append((owner, name, orig))

    wrap(RetrievalEnv, "_draw", "reset")
    wrap(RetrievalEnv, "_approach", "approach")
    wrap(RetrievalEnv, "_apply_moves", "moves")
    wrap(RetrievalEnv, "_grasp", "lift")
    # run_gripper inside a grasp is the close; elsewhere it stays in its caller's phase
    wrap(geodem.Scene, "run_gripper", lambda args: "close" if split.current() == "lift" else split.current())
    wrap(PPO, "update", "ppo_update")
    step = geodem.Scene.step

    def counted(self, n=1, env_ids=None):
        k = self.num_envs if env_ids is None else int(np.unique(np.atleast_1d(np.asarray(env_ids))).size)
        split.substeps[split.current()] += int(n) * k
        return step(self, n, env_ids)
    geodem.Scene.step = counted
    undo.append((geodem.Scene, "step", step))
    return undo


def run(train_argv: list[str]) -> dict:
    from geodem_rl import train

    split = Split()
    undo = install(split)
    t0 = time.perf_counter()
    try:
        rc = train.main(train_argv)
    finally:
        for owner, name, orig in reversed(undo):
            setattr(owner, name, orig)
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"training failed (exit {rc})")
    args = train.parse_args(train_argv)
    log = train.EpisodeLog(Path(args.run_dir) / "episodes.csv")
    granular = sum(1 for r in log.rows if r["phase"] == "granular")
    split.seconds["other"] = wall - sum(v for k, v in split.seconds.items() if k != "other")
    return {"wall_s": wall, "env_steps": _env_steps(args), "episodes": len(log.rows), "granular_episodes": granular,
            "seconds": split.seconds, "env_substeps": split.substeps}


def _env_steps(args) -> int:
    """Env steps the run took: iterations × rollout length × envs (every env steps every iteration)."""
    from geodem_rl import train

    ppo = dict(train.PPO_DEFAULTS, **train._ppo_overrides(args.ppo))
    return int(args.iterations) * int(ppo["num_steps_per_env"]) * int(args.granular_num_envs or args.num_envs)


def _with(argv: list[str], flag: str, value: str) -> list[str]:
    out = list(argv)
    if flag in out:
        out[out.index(flag) + 1] = value
    else:
        out += [flag, value]
    return out


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, train_argv = (argv[: argv.index("--")], argv[argv.index("--") + 1:]) if "--" in argv else (argv, [])
    ap = argparse.ArgumentParser(description="Wall time of a training run, split by episode phase.")
    ap.add_argument("--baseline-iterations", type=int, default=0,
                    help="also run K iterations first and report the difference (start-up cancels)")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON line (the last line)")
    opts = ap.parse_args(own)
    import geodem

    geodem.init()
    if "--run-dir" not in train_argv:
        train_argv += ["--run-dir", "runs/train_split"]
    run_dir = train_argv[train_argv.index("--run-dir") + 1]
    results = {}
    if opts.baseline_iterations:
        base_dir = run_dir.rstrip("/") + "_base"
        shutil.rmtree(base_dir, ignore_errors=True)
        results["base"] = run(_with(_with(train_argv, "--iterations", str(opts.baseline_iterations)),
                                    "--run-dir", base_dir))
    shutil.rmtree(run_dir, ignore_errors=True)
    results["full"] = run(train_argv)
    full = results["full"]
    if "base" in results:
        base = results["base"]
        diff = {"wall_s": full["wall_s"] - base["wall_s"], "env_steps": full["env_steps"] - base["env_steps"],
                "seconds": {k: full["seconds"][k] - base["seconds"][k] for k in full["seconds"]},
                "env_substeps": {k: full["env_substeps"][k] - base["env_substeps"][k] for k in full["env_substeps"]}}
        results["difference"] = diff
    shown = results.get("difference", full)
    from geodem.runtime import runtime_info

    info = runtime_info()
    results.update(threads=info.threads, arch=info.arch,
                   env_steps_per_hour=3600.0 * shown["env_steps"] / max(shown["wall_s"], 1e-9))
    print(f"{'phase':12s} {'seconds':>9s} {'share':>6s} {'env-substeps':>13s} {'µs/env-substep':>15s}")
    for k in PHASES + ("other",):
        s, n = shown["seconds"][k], shown["env_substeps"][k]
        per = f"{1e6 * s / n:15.1f}" if n > 0 else f"{'':15s}"
        print(f"{k:12s} {s:9.1f} {100 * s / max(shown['wall_s'], 1e-9):5.1f}% {n:13d} {per}")
    print(f"{'total':12s} {shown['wall_s']:9.1f}        {sum(shown['env_substeps'].values()):13d}")
    print(f"{shown['env_steps']} env steps in {shown['wall_s']:.1f} s: "
          f"{results['env_steps_per_hour']:.0f} env steps/hour "
          f"({info.threads} threads)")
    if opts.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
