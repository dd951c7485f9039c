"""Throughput of the geodem bead engine on the DEM anchors' reference scenes.

Builds the reference scenes settle-4000 / settle-16000, which the established DEM engines run too (lattice
20×20×10 / 40×20×20, pitch 14.5 mm, ±0.2 mm jitter from numpy's default_rng(12345), first layer at
z = r + 0.5 mm, open box 0.30 × 0.30 / 0.60 × 0.30 m, E = 5e6 Pa, ν = 0.3, e = 0.5, μ = 0.5, dt = 1e-4 s),
runs 5000 settle steps, then times 5000 more, and prints particle-steps/s of the timed phase (all envs
together) and the settled bed of env 0: top (max z + r), solid fraction in the slab 2d–5d above the
floor, kinetic energy at the end, escaped beads (all envs).

  python benchmarks/steps_per_sec.py --scene settle-4000 --threads 2 --json
  python benchmarks/steps_per_sec.py --series --repeats 5     # num_envs 1/4/16 × 4000 beads, interleaved rounds
  python benchmarks/steps_per_sec.py --anchor liggghts        # LIGGGHTS in the same run, ratio
  python benchmarks/steps_per_sec.py --scene gripper-4000 --vs-bed --repeats 5
                                                              # object + moving gripper vs bed only, alternating rounds
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

SCENES = {  # name: (Lx, Ly, lattice)
    "settle-4000": (0.30, 0.30, (20, 20, 10)),
    "settle-16000": (0.60, 0.30, (40, 20, 20)),
    # settle-4000's bed with a buried cube and the gripper inserted at working depth; the gripper
    # moves forward at 0.1 m/s through the bed during the timed phase
    "gripper-4000": (0.30, 0.30, (20, 20, 10)),
}
R = 0.007
SETTLE_STEPS = 5000
TIMED_STEPS = 5000
GRIPPER_SETTLE_S = 1.5  # at most, s (gripper-4000)
REST_KE_PER_BEAD_J = 1e-9  # "at rest" (settle-4000 ends its settle steps near 1e-9 J per bead)
# LIGGGHTS' input for the same scenes (its read_data file is written from geodem's start lattice)
LIGGGHTS_DECK = os.path.join(os.path.dirname(os.path.abspath(__file__)), "anchors", "liggghts", "in.settle")
DIAMETER, DENSITY, BOX_H = 2 * R, 1050.0, 0.40


def scene_config(name: str, num_envs: int):
    import geodem
    from geodem.config import GripperConfig, ObjectConfig

    lx, ly, lattice = SCENES[name]
    gripper = name.startswith("gripper")
    bed = geodem.BedConfig(bead_radius_m=R, count=int(np.prod(lattice)), container_x_m=lx, container_y_m=ly,
                           container_height_m=0.40, lattice=None if gripper else lattice, gripper_inserted=gripper)
    extra = dict(objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True)) if gripper else {}
    return geodem.SceneConfig(bed=bed, sim=geodem.SimConfig(dt_s=1e-4, num_envs=num_envs), **extra)


def bed_figures(x: np.ndarray, lx: float, ly: float) -> dict:
    """Top, slab solid fraction (centres 2d..5d above the floor) of one env's positions (N, 3)."""
    z = x[:, 2].astype(np.float64)
    lo, hi = 4 * R, 10 * R
    phi = ((z > lo) & (z < hi)).sum() * (4.0 / 3.0 * math.pi * R**3) / (lx * ly * (hi - lo))
    return {"bed_top_m": float(z.max() + R), "solid_fraction": float(phi)}


def escaped(x: np.ndarray, lx: float, ly: float) -> int:
    return int(((x[..., 0] < 0) | (x[..., 0] > lx) | (x[..., 1] < 0) | (x[..., 1] > ly) | (x[..., 2] < 0)).sum())


def _scene(name: str, num_envs: int):
    """A scene of ``name`` and its start lattice (numpy's default_rng(12345), as the anchors')."""
    import geodem
    from geodem.beds import lattice_positions

    cfg = scene_config(name, num_envs)
    return geodem.Scene(cfg), lattice_positions(cfg.bed, np.random.default_rng(12345))


def _timed_rep(scene, start) -> tuple[float, float]:
    """One repetition: bring the scene to its timed state (untimed), then time TIMED_STEPS
    substeps. Returns (settle s, timed s) of wall time."""
    cfg = scene.config
    gripper = cfg.gripper.enabled
    if gripper:
        scene.reset()  # episode layout: cube ahead of a finger, the beads' lattice around them
    else:
        scene.set_beads(None, start)
    t0 = time.perf_counter()
    if gripper:
        # the layout's lattice starts taller (sites are removed around the object and the
        # fingers): settle until at rest, as the bed-only scene is after its settle steps
        scene.settle(GRIPPER_SETTLE_S, ke_per_bead_j=REST_KE_PER_BEAD_J, progress=False)
        scene.move_gripper(None, (0.1 * TIMED_STEPS * cfg.sim.dt_s, 0.0, 0.0), speed=0.1)
    else:
        scene.step(SETTLE_STEPS)
    t1 = time.perf_counter()
    scene.step(TIMED_STEPS)
    return t1 - t0, time.perf_counter() - t1


def _rate(scene, wall: float) -> float:
    return scene.num_envs * scene.num_beads * TIMED_STEPS / wall


def run_geodem(name: str, num_envs: int, repeats: int, progress: bool) -> dict:
    scene, start = _scene(name, num_envs)
    best = None
    for rep in range(repeats):
        settle, wall = _timed_rep(scene, start)
        if progress:
            print(f"  rep {rep + 1}/{repeats}: settle {settle:.2f} s, timed {wall:.2f} s", file=sys.stderr)
        best = wall if best is None else min(best, wall)
    return {**scene_figures(scene, name, _rate(scene, best)), "timed_wall_s": best}


def run_vs_bed(name: str, num_envs: int, rounds: int, progress: bool) -> dict:
    """``name`` and settle-4000 timed in alternating rounds (one repetition of each per round), so
    that the machine's drift hits both alike: each throughput is its best round, the ratio the
    median over rounds of the round's ratio (its range is kept too)."""
    scene, start = _scene(name, num_envs)
    bed, bed_start = _scene("settle-4000", num_envs)
    ratios, best, best_bed = [], None, None
    for k in range(rounds):
        _, wall = _timed_rep(scene, start)
        _, wall_bed = _timed_rep(bed, bed_start)
        ratios.append(_rate(scene, wall) / _rate(bed, wall_bed))
        best = wall if best is None else min(best, wall)
        best_bed = wall_bed if best_bed is None else min(best_bed, wall_bed)
        if progress:
            print(f"  round {k + 1}/{rounds}: {name} {wall:.2f} s, settle-4000 {wall_bed:.2f} s, "
                  f"ratio {ratios[-1]:.3f}",
                  file=sys.stderr)
    return {**scene_figures(scene, name, _rate(scene, best)), "timed_wall_s": best,
            "bed_only_particle_steps_per_s": _rate(bed, best_bed), "ratio_vs_bed_only": float(np.median(ratios)),
            "ratio_rounds": [float(r) for r in ratios]}


def scene_figures(scene, name: str, rate: float) -> dict:
    """A geodem result: its throughput (particle-steps/s), env 0's settled bed, escaped beads (all envs)."""
    lx, ly, _ = SCENES[name]
    x = scene.bead_positions()
    return {"scene": name, "engine": "geodem", "particle_steps_per_s": rate, **bed_figures(x[0], lx, ly),
            "kinetic_energy_j": float(scene.kinetic_energy()[0]), "escaped": escaped(x, lx, ly),
            "n_particles": scene.num_beads, "num_envs": scene.num_envs, "threads": scene.threads,
            "arch": scene.arch, "driver": scene.driver}


def run_series(rounds: int, progress: bool) -> list[dict]:
    """settle-4000 × num_envs 1, 4 and 16, measured interleaved: after each scene's settle steps,
    ``rounds`` rounds time every scene in turn on the same number of bead-steps (TIMED_STEPS / n
    substeps), so the machine's drift hits all three alike; each scene's throughput is its best
    round, and its efficiency the median over rounds of its throughput / the 1-env scene's."""
    import geodem
    from geodem.beds import lattice_positions

    counts = (1, 4, 16)
    scenes = []
    for n in counts:
        cfg = scene_config("settle-4000", n)
        scene = geodem.Scene(cfg)
        scene.set_beads(None, lattice_positions(cfg.bed, np.random.default_rng(12345)))
        scene.step(SETTLE_STEPS)
        scenes.append(scene)
    rates = np.zeros((rounds, len(counts)))
    for k in range(rounds):
        for j, (n, scene) in enumerate(zip(counts, scenes)):
            steps = TIMED_STEPS // n
            t0 = time.perf_counter()
            scene.step(steps)
            rates[k, j] = n * scene.num_beads * steps / (time.perf_counter() - t0)
        if progress:
            print(f"  round {k + 1}/{rounds}: " + ", ".join(f"{n} envs {r:.3g}" for n, r in zip(counts, rates[k])),
                  file=sys.stderr)
    return [{**scene_figures(scene, "settle-4000", float(rates[:, j].max())),
             "efficiency_vs_1_env": float(np.median(rates[:, j] / rates[:, 0]))} for j, scene in enumerate(scenes)]


def write_lammps_data(path: str, name: str) -> None:
    """LAMMPS/LIGGGHTS ``read_data`` file (atom_style granular: id type diameter density x y z) of
    scene ``name``'s start lattice, the positions geodem starts from; the box is 5 mm wider than the
    walls so that no atom is lost on its fixed boundary (the walls are fixes at 0 and L)."""
    from geodem.beds import lattice_positions

    lx, ly, _ = SCENES[name]
    pos = lattice_positions(scene_config(name, 1).bed, np.random.default_rng(12345)).astype(np.float64)
    with open(path, "w") as f:
        f.write(f"geodem reference scene {name}\n\n{len(pos)} atoms\n1 atom types\n\n")
        f.write(f"-0.005 {lx + 0.005:.6f} xlo xhi\n-0.005 {ly + 0.005:.6f} ylo yhi\n-0.005 {BOX_H:.6f} zlo zhi\n\n")
        f.write("Atoms\n\n")
        for idx, (x, y, z) in enumerate(pos, start=1):
            f.write(f"{idx} 1 {DIAMETER} {DENSITY} {x:.9f} {y:.9f} {z:.9f}\n")


def run_liggghts(name: str, ranks: int, repeats: int) -> dict:
    """LIGGGHTS on the same scene, in a scratch folder (best of ``repeats``)."""
    if shutil.which("liggghts") is None or shutil.which("mpirun") is None:
        raise SystemExit("LIGGGHTS is not installed: apt-get install -y liggghts openmpi-bin")
    lx, ly, _ = SCENES[name]
    work = tempfile.mkdtemp(prefix="geodem-anchor-")
    root = os.path.join(work, "dem")
    os.makedirs(os.path.join(root, "scenes"))
    os.makedirs(os.path.join(root, "liggghts"))
    shutil.copy(LIGGGHTS_DECK, os.path.join(root, "liggghts", "in.settle"))
    write_lammps_data(os.path.join(root, "scenes", f"{name}.data"), name)
    best = None
    for rep in range(repeats):
        tag = f"out/{name}.np{ranks}.r{rep}"
        os.makedirs(os.path.join(root, "liggghts", "out"), exist_ok=True)
        cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "--bind-to", "core", "-np", str(ranks),
               "liggghts", "-in", "in.settle", "-var", "data", f"../scenes/{name}.data", "-var", "lx", str(lx),
               "-var", "ly", str(ly), "-var", "tag", tag, "-log", f"{tag}.log"]
        subprocess.run(cmd, cwd=os.path.join(root, "liggghts"), check=True, capture_output=True,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})
        text = open(os.path.join(root, "liggghts", f"{tag}.log")).read()
        loops = re.findall(r"^Loop time of ([0-9.eE+-]+) on", text, re.M)
        wall = float(loops[1])
        best = wall if best is None else min(best, wall)
    n = int(np.prod(SCENES[name][2]))
    shutil.rmtree(work, ignore_errors=True)
    return {"scene": name, "engine": "liggghts", "ranks": ranks, "timed_wall_s": best,
            "particle_steps_per_s": n * TIMED_STEPS / best}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", choices=sorted(SCENES), default=None, help="default settle-4000")
    ap.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    ap.add_argument("--arch", choices=["cpu", "cuda", "auto"], default=None, help="default: $GEODEM_ARCH or auto")
    ap.add_argument("--num-envs", type=int, default=None, help="envs in one scene (default 1)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="timed repetitions, the best is reported (default 1); rounds of --series and --vs-bed "
                         "(default and least 3, their median is reported)")
    ap.add_argument("--series", action="store_true",
                    help="batched series: num_envs 1, 4, 16 × settle-4000, timed in interleaved rounds "
                         "(takes --threads, --arch, --repeats, --anchor, --json only)")
    ap.add_argument("--anchor", choices=["liggghts"], default=None,
                    help="also run LIGGGHTS (ranks = threads) in this run and print the ratio (bed-only scenes)")
    ap.add_argument("--vs-bed", action="store_true",
                    help="also time settle-4000, in alternating rounds, and print the median ratio")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON line (the last line)")
    args = ap.parse_args(argv)
    if args.series:
        given = [flag for flag, v in (("--scene", args.scene), ("--num-envs", args.num_envs),
                                      ("--vs-bed", args.vs_bed or None)) if v is not None]
        if given:
            ap.error(f"--series times settle-4000 at 1, 4 and 16 envs itself: it takes no {', '.join(given)}")
    if args.vs_bed and args.anchor:
        ap.error("--vs-bed and --anchor are separate comparisons: pass one")
    rounds = args.series or args.vs_bed
    args.scene = args.scene or "settle-4000"
    args.num_envs = 1 if args.num_envs is None else args.num_envs
    args.repeats = (3 if rounds else 1) if args.repeats is None else args.repeats
    if args.num_envs < 1 or args.repeats < 1 or (args.threads is not None and args.threads < 1):
        ap.error("--num-envs, --repeats and --threads must be >= 1")
    if rounds and args.repeats < 3:
        ap.error(f"--repeats {args.repeats}: --series and --vs-bed report a median over rounds: allowed >= 3")
    if args.anchor == "liggghts" and args.scene == "gripper-4000":
        ap.error("--anchor liggghts compares the bed-only scenes; use --vs-bed for gripper-4000")

    import geodem

    info = geodem.init(arch=args.arch, threads=args.threads)
    results = []
    if args.series:
        results = run_series(args.repeats, not args.json)
    elif args.vs_bed:
        results.append(run_vs_bed(args.scene, args.num_envs, args.repeats, not args.json))
    else:
        results.append(run_geodem(args.scene, args.num_envs, args.repeats, not args.json))
    if args.anchor == "liggghts":
        lig = run_liggghts(args.scene if not args.series else "settle-4000", info.threads, max(args.repeats, 1))
        results[0]["liggghts_particle_steps_per_s"] = lig["particle_steps_per_s"]
        results[0]["ratio_vs_liggghts"] = results[0]["particle_steps_per_s"] / lig["particle_steps_per_s"]
    for r in results:
        if not args.json:
            extra = (f"  ×{r['ratio_vs_liggghts']:.2f} LIGGGHTS ({r['liggghts_particle_steps_per_s']:.3g})"
                     if "ratio_vs_liggghts" in r else "")
            eff = f"  eff {r['efficiency_vs_1_env']:.2f}" if "efficiency_vs_1_env" in r else ""
            if "ratio_vs_bed_only" in r:
                rr = r["ratio_rounds"]
                eff += (f"  ×{r['ratio_vs_bed_only']:.2f} of bed-only "
                        f"(median of {len(rr)} rounds, {min(rr):.2f}–{max(rr):.2f})")
            print(f"{r['scene']} envs={r['num_envs']} threads={r['threads']} {r['arch']}: "
                  f"{r['particle_steps_per_s']:.3g} particle-steps/s{eff}{extra} | top {r['bed_top_m']:.4f} m, "
                  f"phi {r['solid_fraction']:.3f}, KE {r['kinetic_energy_j']:.2g} J, escaped {r['escaped']}")
    if args.json:
        print(json.dumps(results[0] if len(results) == 1 else {**results[0], "series": results}))


if __name__ == "__main__":
    main()
