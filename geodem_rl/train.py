"""PPO (rsl-rl-lib) on the retrieval task, through the paper's tabletop → granular curriculum.

    python -m geodem_rl.train                       # the README's main job (small curriculum, ~15 min)
    python -m geodem_rl.train --preset geotact-tabletop --objects cube --num-envs 64 --iterations 60 --run-dir runs/cube
    python -m geodem_rl.train --preset geotact --tabletop-iterations 300 --iterations 200 --run-dir runs/geotact
    python -m geodem_rl.train --run-dir runs/geotact --resume          # continue a killed run (its run.json settings)
    python -m geodem_rl.train --preset geotact-granular --object-mesh part.stl --object-mass 0.2   # a user mesh

Presets: ``geotact-tabletop`` (tabletop only), ``geotact-granular`` (granular media only, no
curriculum) and ``geotact`` (tabletop pre-training for ``--tabletop-iterations``, then granular
fine-tuning from that checkpoint for ``--iterations``; ``--init-from CHECKPOINT`` skips the tabletop
phase and fine-tunes that checkpoint instead).

Layout of a run directory: one folder per phase (``tabletop/``, ``granular/``) with rsl-rl's
TensorBoard events and ``model_<iter>.pt`` checkpoints (iterations are numbered across phases, so the
granular phase continues the tabletop count), ``episodes.csv`` (every finished training episode:
phase, env steps so far, success, length — the training curve's data) and ``run.json`` (the
command's settings, read back by ``--resume``; with ``--object-mesh`` also each mesh's record, path,
hash and mass, and a resume re-registers the meshes and checks them against it). The latest
checkpoint is the newest ``.pt`` in the run directory or one folder below. ``--resume`` reloads it
(weights, optimiser state, iteration) and trims ``episodes.csv`` back to it, so a killed run
continues exactly where its last checkpoint left it, with task draws seeded from (seed, iteration)
(:func:`stream_seed`); checkpoints are written every ``save_interval`` iterations (default 5).

PPO hyper-parameters are in :data:`PPO_DEFAULTS` (override with ``--ppo KEY=VALUE``); the policy
(arctan MLPs, multi-categorical actions) is in :mod:`geodem_rl.policy`.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .policy import actor_cfg, critic_cfg

PPO_DEFAULTS = {
    "num_steps_per_env": 8,  # rollout length per env and iteration (64 envs: 512 transitions)
    "save_interval": 5,  # iterations between checkpoints
    "learning_rate": 1e-3,
    "num_learning_epochs": 5,
    "num_mini_batches": 4,
    "clip_param": 0.2,
    "gamma": 0.99,
    "lam": 0.95,
    "value_loss_coef": 1.0,
    # rsl-rl clips each value update to ±clip_param (0.2) around the rollout's value by default; with
    # the paper's reward (800 on success) that freezes the critic far from its returns
    "use_clipped_value_loss": False,
    "entropy_coef": 0.01,
    "max_grad_norm": 1.0,
    "schedule": "adaptive",  # the learning rate follows the policy's KL
    "desired_kl": 0.01,
    "obs_normalization": True,
    # every mini-batch also trains on its mirror image (geodem_rl.policy.mirror_augment): the object
    # lies ahead of the left or the right finger, and without it PPO learns one side first
    "mirror_augmentation": True,
    # the critic also sees the true state (geodem_rl.sensing.PRIVILEGED: where the object is, how
    # it lies between the fingers); the policy still sees touch only. Off: the paper's symmetric reading
    "privileged_critic": False,
    # iterations at the start of a phase in which only the critic learns (the actor is frozen): an
    # actor worth keeping (--init-from a geodem_rl.distill student, whose critic is untrained) is
    # otherwise first steered by the advantages of a critic that knows nothing yet
    "critic_warmup_iterations": 0,
    # the rewards PPO learns from are the task's (paper units: 800 on success) times this. The critic
    # starts near 0 and moves by about the learning rate per update, so at rsl-rl's adaptive rates
    # (1e-5 to 3e-4 here) it never reaches returns of ~800: with 1 its value loss stays above the
    # returns' own variance. The policy's optimum does not change with the scale; the logged
    # Train/mean_reward is in scaled units, Episode/success is not
    "reward_scale": 1.0,
}
_RUNNER_KEYS = ("num_steps_per_env", "save_interval")
_MODEL_KEYS = ("obs_normalization",)
_OWN_KEYS = ("mirror_augmentation", "privileged_critic", "critic_warmup_iterations", "reward_scale")

PRESETS = ("geotact-tabletop", "geotact-granular", "geotact")

# The README's main job (no arguments): a small real curriculum on CPU (measured 13.7 minutes on 2
# cores), fine-tuned in a shallow 1500-bead bed to keep it short.
MAIN_JOB = {"preset": "geotact", "objects": "cube", "num_envs": 32, "tabletop_iterations": 30, "iterations": 2,
            "granular_num_envs": 4, "beads": 1500, "eval_trials": 20, "run_dir": "runs/main"}


# the defaults of a run with --preset (the main job's are MAIN_JOB)
PRESET_DEFAULTS = {"objects": "train", "num_envs": 64, "iterations": 100, "tabletop_iterations": 100, "beads": 4000,
                   "eval_trials": 0, "granular_num_envs": None}


def _d(key: str, preset_default=None) -> str:
    """An option's default as the help shows it: the main job's / a preset run's."""
    preset = PRESET_DEFAULTS.get(key) if preset_default is None else preset_default
    return f"{MAIN_JOB.get(key)} / {preset}"


def train_cfg(ppo: dict) -> dict:
    """rsl-rl-lib's runner configuration for PPO settings ``ppo`` (PPO_DEFAULTS with overrides)."""
    alg = {k: v for k, v in ppo.items() if k not in _RUNNER_KEYS + _MODEL_KEYS + _OWN_KEYS}
    if ppo.get("mirror_augmentation"):
        alg["symmetry_cfg"] = {"use_data_augmentation": True,
                               "data_augmentation_func": "geodem_rl.policy:mirror_augment"}
    return {
        "num_steps_per_env": int(ppo["num_steps_per_env"]),
        "save_interval": int(ppo["save_interval"]),
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "logger": "tensorboard",
        "algorithm": {"class_name": "PPO", **alg},
        "actor": actor_cfg(bool(ppo["obs_normalization"])),
        "critic": critic_cfg(bool(ppo["obs_normalization"])),
    }


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest ``.pt`` in ``run_dir`` or one folder below (by iteration in its name, then mtime)."""
    root = Path(run_dir)
    found = list(root.glob("*.pt")) + list(root.glob("*/*.pt"))
    if not found:
        return None

    def key(p: Path):
        try:
            it = int(p.stem.split("_")[-1])
        except ValueError:
            it = -1
        return (it, p.stat().st_mtime)

    return max(found, key=key)


@dataclass
class Phase:
    name: str  # "tabletop" or "granular"
    iterations: int
    num_envs: int


class EpisodeLog:
    """Every finished training episode, appended to ``episodes.csv`` (phase, env_steps, success, length)."""

    FIELDS = ("phase", "env_steps", "success", "length")

    def __init__(self, path: Path):
        self.path = path
        self.rows: list[dict] = []
        if path.exists():
            with path.open() as f:
                self.rows = list(csv.DictReader(f))
        self.env_steps = int(self.rows[-1]["env_steps"]) if self.rows else 0
        self._pending: list[dict] = []

    def trim(self, env_steps: int) -> None:
        """Drop episodes that finished after ``env_steps`` (work lost with a killed run)."""
        self.rows = [r for r in self.rows if int(r["env_steps"]) <= env_steps]
        self.env_steps = env_steps
        self._write_all()

    def attach(self, env, phase: str) -> None:
        """Wrap ``env.step`` so that finished episodes are recorded."""
        step = env.step

        def tracked(actions):
            obs, rew, done, extras = step(actions)
            self.env_steps += int(env.num_envs - int(env.paused.sum()))
            ep = extras.get("episode")
            if ep is not None and len(ep.get("success", [])):
                for s, n in zip(ep["success"].tolist(), ep["length"].tolist()):
                    self._pending.append({"phase": phase, "env_steps": self.env_steps, "success": int(s),
                                          "length": int(n)})
            return obs, rew, done, extras

        env.step = tracked

    def flush(self) -> None:
        if not self._pending:
            return
        new = not self.path.exists()
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.FIELDS)
            if new:
                w.writeheader()
            w.writerows(self._pending)
        self.rows += self._pending
        self._pending = []

    def _write_all(self) -> None:
        with self.path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.FIELDS)
            w.writeheader()
            w.writerows(self.rows)


def _runner_class():
    from rsl_rl.runners import OnPolicyRunner

    class GeoRunner(OnPolicyRunner):
        """OnPolicyRunner whose checkpoints carry what :func:`geodem_rl.policy.load_policy` and
        ``--resume`` need, and which flushes the episode log with every checkpoint."""

        geo_infos: dict = {}
        episode_log: EpisodeLog | None = None

        def save(self, path: str, infos: dict | None = None) -> None:
            if self.episode_log is not None:
                self.episode_log.flush()
            extra = dict(self.geo_infos, env_steps=self.episode_log.env_steps if self.episode_log else 0)
            super().save(path, {**extra, **(infos or {})})

    return GeoRunner


def _task_config(phase: Phase, args, seed: int, privileged_critic: bool = False, draw_seed: int | None = None):
    from .config import TaskConfig, parse_objects, scene_fields, scene_options

    beds = getattr(args, "beds_per_object", None)  # None (runs from before the option): the task's 8
    return TaskConfig(mode=phase.name, objects=parse_objects(args.objects), num_envs=phase.num_envs, seed=seed,
                      draw_seed=draw_seed, physics=args.physics, beads=args.beads, privileged_critic=privileged_critic,
                      **({"beds_per_object": int(beds)} if beds is not None else {}),
                      **scene_fields(**scene_options(args, phase.name)))


def _make_env(phase: Phase, args, seed: int, privileged_critic: bool = False, draw_seed: int | None = None):
    from .env import RetrievalEnv

    return RetrievalEnv(_task_config(phase, args, seed, privileged_critic, draw_seed), progress=True)


def scale_rewards(env, scale: float) -> None:
    """Wrap ``env.step`` so that the rewards it returns are multiplied by ``scale`` (what PPO learns
    from; the task itself keeps the paper's units)."""
    if scale == 1.0:
        return
    step = env.step

    def scaled(actions):
        obs, rew, done, extras = step(actions)
        return obs, rew * scale, done, extras

    env.step = scaled


def stream_seed(seed: int, first: int) -> int:
    """The seed of the task and torch draws of a phase (seeded ``seed``) that a killed run resumes
    at iteration ``first``: a fresh stream derived from (seed, first), so the resumed run draws new
    objects, poses, beds and noise instead of replaying the ones its phase began with. (The bed
    bank keeps the phase's seed, so a resumed granular run reuses its cached beds.)"""
    return int(np.random.SeedSequence([seed, first]).generate_state(1)[0])


HELD_OUT = "held-out"  # run.json's bank_streams of runs from this version on; absent: "legacy"


def bank_seed(seed: int, phase: str, streams: str) -> int:
    """The scene seed (``sim.seed``: bed bank and bead radii) of a phase seeded ``seed``.

    ``evaluate`` banks object k's beds with the small integer seed + 1000 k, and a bank bed depends
    only on (scene seed, bed index, object, side), so a training bank on such a seed shares beds with
    an evaluation's: with ``"legacy"`` (the phase seed itself, runs made before this version) a
    seed-0 run trains on cube beds 0, 7, 14, … of the seed-0 evaluation. ``"held-out"`` gives a
    granular phase a seed in [2**31, 2**32) derived from ``seed``, which no evaluation seed below
    2**31 reaches; a tabletop phase (no bank) keeps its seed."""
    if streams not in (HELD_OUT, "legacy"):
        raise ValueError(f"bank_streams = {streams!r} is out of range: allowed {HELD_OUT!r} or 'legacy'")
    if streams == "legacy" or phase != "granular":
        return seed
    return 2**31 + int(np.random.SeedSequence([seed, 0xBA4C]).generate_state(1)[0]) % 2**31


def run_phase(phase: Phase, first: int, end: int, args, log: EpisodeLog, ppo: dict, init_from: Path | None,
              resume_from: Path | None, run_dir: Path, seed: int, phase_start: int | None = None) -> None:
    """Train one phase over iterations [first, end): from ``resume_from`` (weights, optimiser and
    iteration of a killed run), or fine-tuning ``init_from`` (weights only), or from scratch. The
    phase's first ``critic_warmup_iterations`` (counted from ``phase_start``, default ``first``)
    train the critic only."""
    import torch

    start = first if phase_start is None else phase_start
    resumed = first != start
    draws = stream_seed(seed, first) if resumed else seed
    torch.manual_seed(draws)
    np.random.seed(draws)
    # the scene and bed bank keep the phase's bank seed (a resumed run reuses its cached beds); the draws
    # follow `draws` (the phase seed itself on a first start, as before bank seeds were held out)
    scene_seed = bank_seed(seed, phase.name, getattr(args, "bank_streams", None) or "legacy")
    env = _make_env(phase, args, scene_seed, bool(ppo.get("privileged_critic")), draws)
    log.attach(env, phase.name)
    scale_rewards(env, float(ppo["reward_scale"]))
    cfg = train_cfg(ppo)
    runner = _runner_class()(env, copy.deepcopy(cfg), log_dir=str(run_dir / phase.name), device="cpu")
    runner.geo_infos = {"obs_dim": env.num_obs, "actor_cfg": cfg["actor"], "phase": phase.name,
                        "preset": args.preset, "objects": args.objects, "physics": args.physics}
    runner.episode_log = log
    if resume_from is not None:
        runner.load(str(resume_from))
    elif init_from is not None:
        runner.load(str(init_from), load_cfg={"actor": True, "critic": True, "optimizer": False, "iteration": False})
    runner.current_learning_iteration = first
    warm = max(0, min(end, start + int(ppo["critic_warmup_iterations"])) - first)
    if warm:
        actor = runner.alg.get_policy()
        actor.requires_grad_(False)  # KL stays 0, so the adaptive learning rate is left as it is
        runner.learn(warm)
        actor.requires_grad_(True)
        runner.current_learning_iteration = first + warm
    if end - first - warm > 0:
        runner.learn(end - first - warm)


def plan(args) -> list[Phase]:
    tab = Phase("tabletop", args.tabletop_iterations if args.preset == "geotact" else args.iterations, args.num_envs)
    gran = Phase("granular", args.iterations, args.granular_num_envs or args.num_envs)
    if args.preset == "geotact-tabletop":
        return [tab]
    if args.preset == "geotact-granular":
        return [gran]
    return [gran] if args.init_from else [tab, gran]


def train(args) -> Path:
    """Run (or resume) the preset's phases; returns the final checkpoint."""
    run_dir = Path(args.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    ppo = dict(PPO_DEFAULTS, **args.ppo)
    phases = plan(args)
    for ph in phases:  # PPO splits each iteration's transitions into mini-batches: none may be empty
        n = ph.num_envs * int(ppo["num_steps_per_env"])
        if n < int(ppo["num_mini_batches"]):
            raise ValueError(f"--num-envs × --ppo num_steps_per_env = {ph.num_envs} × {ppo['num_steps_per_env']} = {n} "
                             f"transitions per iteration ({ph.name}) is out of range: allowed >= --ppo "
                             f"num_mini_batches = {ppo['num_mini_batches']}")
    log = EpisodeLog(run_dir / "episodes.csv")
    names = [p.name for p in phases]
    done_phases, resume_ckpt, resume_it = 0, None, 0
    ckpt = latest_checkpoint(run_dir)
    if args.resume and ckpt is not None:
        import torch

        saved = torch.load(ckpt, map_location="cpu", weights_only=False)
        infos = saved.get("infos") or {}
        if infos.get("phase") not in names:
            raise ValueError(f"--resume: {ckpt} is from phase {infos.get('phase')!r}, not one of this preset's {names}")
        done_phases, resume_ckpt, resume_it = names.index(infos["phase"]), ckpt, int(saved["iter"]) + 1
        log.trim(int(infos.get("env_steps", 0)))
        print(f"resuming from {ckpt} (next iteration {resume_it}, {log.env_steps} env steps kept)")
    elif ckpt is not None:
        raise ValueError(f"--run-dir {run_dir} already holds checkpoints ({ckpt.name}): "
                         f"pass --resume or another --run-dir")
    else:
        log.trim(0)
    (run_dir / "run.json").write_text(json.dumps(vars(args), indent=2, default=str) + "\n")
    record_session(run_dir, resume_it, getattr(args, "object_meshes", None))
    init_from = Path(args.init_from) if args.init_from else None
    start, last, t0 = 0, None, time.time()
    for k, phase in enumerate(phases):
        end = start + phase.iterations
        if k < done_phases:  # finished before the kill: fine-tune from its last checkpoint
            last = run_dir / phase.name / f"model_{end - 1}.pt"
        else:
            resume_here = resume_ckpt if k == done_phases else None
            first = resume_it if resume_here is not None else start
            if first < end:
                print(f"phase {phase.name}: iterations {first}..{end - 1} with {phase.num_envs} envs")
                run_phase(phase, first, end, args, log, ppo, None if resume_here else init_from, resume_here,
                          run_dir, args.seed + 1000 * k, phase_start=start)
                log.flush()
            last = run_dir / phase.name / f"model_{end - 1}.pt"
        start, init_from = end, last
    print(f"training done in {time.time() - t0:.0f} s, {log.env_steps} env steps; latest checkpoint: {last}")
    return last


_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _ppo_overrides(items) -> dict:
    """``--ppo`` KEY=VALUE items as a dict (a later item of the same key wins); a bad key, value
    or switch word raises ValueError naming the item and what is allowed."""
    out = {}
    for item in items or []:
        key, _, value = item.partition("=")
        if key not in PPO_DEFAULTS or not value:
            raise ValueError(f"--ppo {item!r}: allowed KEY=VALUE with KEY in {sorted(PPO_DEFAULTS)}")
        kind = type(PPO_DEFAULTS[key])
        if kind is bool:
            word = value.strip().lower()
            if word not in _TRUE + _FALSE:
                raise ValueError(f"--ppo {item!r}: {key} is a switch: "
                                 f"allowed {', '.join(_TRUE)} or {', '.join(_FALSE)}")
            out[key] = word in _TRUE
        else:
            out[key] = kind(value)
        if key == "critic_warmup_iterations" and out[key] < 0:
            raise ValueError(f"--ppo {item!r} is out of range: allowed critic_warmup_iterations >= 0")
        if key == "reward_scale" and not 0.0 < out[key] < float("inf"):
            raise ValueError(f"--ppo {item!r} is out of range: allowed 0 < reward_scale < inf")
    return out


def record_session(run_dir: Path, first_iteration: int, object_meshes: list[dict] | None = None) -> dict:
    """Append this start (or resume) of the run to ``run_dir/provenance.json``: when, from which
    iteration, the commit, physics version and thread count it trains with, and the records of its
    user meshes (:mod:`geodem_rl.user_objects`) if any; returns the record."""
    import datetime
    import os

    import geodem

    from .provenance import commit

    path = run_dir / "provenance.json"
    sessions = json.loads(path.read_text()) if path.is_file() else []
    rec = {"started_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
           "first_iteration": int(first_iteration), "commit": commit(), "physics_version": geodem.PHYSICS_VERSION,
           "threads": int(os.environ.get("GEODEM_THREADS", 0)) or None}
    if object_meshes:
        rec["object_meshes"] = object_meshes
    path.write_text(json.dumps(sessions + [rec], indent=2) + "\n")
    return rec


def parse_args(argv=None) -> argparse.Namespace:
    """The command's settings: the CLI's, then (with ``--resume``) the killed run's ``run.json`` for
    every option not given again, then the defaults (the README's main job when no preset is given)."""
    from .config import add_scene_arguments
    from .user_objects import add_mesh_arguments

    ap = argparse.ArgumentParser(
        description="Train the GEOTACT policy with PPO (rsl-rl-lib). Without --preset: the README's main job "
                    "(the geotact curriculum, small). Defaults below read 'main job / preset'.")
    ap.add_argument("--preset", choices=PRESETS, default=None,
                    help="geotact-tabletop, geotact-granular or geotact (tabletop pre-training, then granular "
                         "fine-tuning); default: the main job (geotact, small)")
    add_mesh_arguments(ap, f"train, unseen, all or NAME[,NAME...] (default {_d('objects')})")
    ap.add_argument("--num-envs", type=int, default=None, help=f"envs stepped together (default {_d('num_envs')})")
    ap.add_argument("--granular-num-envs", type=int, default=None,
                    help=f"envs of the granular phase (default {_d('granular_num_envs', 'num-envs')})")
    ap.add_argument("--iterations", type=int, default=None,
                    help=f"PPO iterations (of the granular phase for geotact; default {_d('iterations')})")
    ap.add_argument("--tabletop-iterations", type=int, default=None,
                    help=f"pre-training iterations of geotact (default {_d('tabletop_iterations')})")
    ap.add_argument("--init-from", default=None, help="geotact: fine-tune this checkpoint in granular media")
    ap.add_argument("--seed", type=int, default=None,
                    help="seed of the task, torch and (a stream no evaluation uses) the bed bank (default 0)")
    ap.add_argument("--physics", choices=["paper", "fast"], default=None, help="physics preset (default fast)")
    ap.add_argument("--beads", type=int, default=None, help=f"beads per env in granular media (default {_d('beads')})")
    ap.add_argument("--beds-per-object", type=int, default=None,
                    help="settled beds banked per object in granular media (default 8): a granular episode "
                         "starts as its bed dictates, so the bank is the set of starts a run trains on")
    add_scene_arguments(ap)
    ap.add_argument("--run-dir", default=None,
                    help=f"where checkpoints, episodes.csv and run.json go (default {_d('run_dir', 'runs/PRESET')})")
    ap.add_argument("--resume", action="store_true",
                    help="continue the run in --run-dir from its latest checkpoint, with its run.json settings "
                         "for every option not given again (--ppo items are merged into the saved ones)")
    ap.add_argument("--arch", choices=["cpu", "cuda", "auto"], default=None, help="default: $GEODEM_ARCH or auto")
    ap.add_argument("--ppo", nargs="*", metavar="KEY=VALUE",
                    help=f"PPO overrides of {sorted(PPO_DEFAULTS)} (defaults: geodem_rl.train.PPO_DEFAULTS)")
    ap.add_argument("--eval-trials", type=int, default=None,
                    help=f"evaluate the final checkpoint, trials per object (default {_d('eval_trials')}; 0: none)")
    args = ap.parse_args(argv)
    args.object_meshes = None  # the records of the run's user meshes: those it started with, on a resume
    saved_run = Path(args.run_dir or "") / "run.json"
    if args.resume and args.run_dir and saved_run.is_file():  # the killed run's settings, unless given again
        saved = json.loads(saved_run.read_text())
        # objects given again (by name or by mesh) replace the run's, whichever way it named them
        fresh_objects = args.objects is not None or args.object_mesh is not None
        for key, value in saved.items():
            if fresh_objects and key in ("objects", "object_mesh", "object_mass", "object_meshes"):
                continue
            if getattr(args, key, None) is None and key not in ("resume", "ppo"):
                setattr(args, key, value)
        # the saved overrides, then those given again on top of them (a later item of a key wins)
        args.ppo = [f"{k}={v}" for k, v in (saved.get("ppo") or {}).items()] + list(args.ppo or [])
        args.bank_streams = saved.get("bank_streams", "legacy")  # runs from before held-out bank seeds
    main_job = args.preset is None
    defaults = MAIN_JOB if main_job else {**PRESET_DEFAULTS, "run_dir": "runs/" + args.preset}
    if getattr(args, "bank_streams", None) is None:  # a new run: its beds are none of evaluate's
        args.bank_streams = HELD_OUT
    for key, value in {"seed": 0, "physics": "fast", **defaults}.items():
        if getattr(args, key, None) is None and not (key == "objects" and (args.object_mesh or args.object_mass)):
            setattr(args, key, value)
    return args


def _register_meshes(args) -> None:
    """Register the run's ``--object-mesh`` objects (on a resume: check them against run.json's
    records) and make them the run's objects."""
    from .user_objects import check_records, register_meshes

    if not (args.object_mesh or args.object_mass):
        return
    records = register_meshes(args.object_mesh, args.object_mass)
    check_records(args.object_meshes, records)
    args.object_meshes = records
    args.object_mesh = [r["path"] for r in records]
    args.objects = [r["name"] for r in records]


def main(argv=None) -> int:
    from .config import scene_options

    args = parse_args(argv)
    try:
        _register_meshes(args)
        args.ppo = _ppo_overrides(args.ppo)
        for name in ("num_envs", "iterations", "tabletop_iterations", "beads"):
            if int(getattr(args, name)) < (0 if name == "beads" else 1):
                raise ValueError(f"--{name.replace('_', '-')} = {getattr(args, name)} is out of range: allowed >= 1")
        from .config import validate_task

        for phase in plan(args):  # every phase's task, before the first one trains (ConfigError names the field)
            validate_task(_task_config(phase, args, args.seed))
        if args.init_from and not Path(args.init_from).is_file():
            raise ValueError(f"--init-from {args.init_from}: no such checkpoint")
        import geodem

        if args.arch:
            os.environ["GEODEM_ARCH"] = args.arch
        geodem.init()
        last = train(args)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.eval_trials:
        from .evaluate import evaluate, markdown_table

        # the final policy where it was trained last; a curriculum's tabletop policy on the table too
        runs = [("granular" if args.preset != "geotact-tabletop" else "tabletop", last)]
        tab = Path(args.run_dir) / "tabletop"
        if args.preset == "geotact" and not args.init_from and latest_checkpoint(tab) is not None:
            runs.insert(0, ("tabletop", latest_checkpoint(tab)))
        for mode, ckpt in runs:
            res = evaluate("checkpoint", mode, args.objects, args.eval_trials, physics=args.physics, seed=args.seed + 7,
                           num_envs=min(8, args.eval_trials), checkpoint=str(ckpt), beads=args.beads,
                           object_meshes=args.object_meshes, **scene_options(args, mode))
            table = markdown_table(res)
            out = Path(args.run_dir) / f"eval_{mode}.json"
            out.write_text(json.dumps(dict(res, checkpoint=str(ckpt)), indent=2) + "\n")
            print(f"\n{ckpt} on {mode} ({args.eval_trials} trials per object)\n{table}\nresults: {out}")
    print(f"run directory: {args.run_dir} (checkpoints, TensorBoard logs, episodes.csv)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
