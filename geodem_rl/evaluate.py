"""Success-rate tables of a method on the retrieval task, laid out like the paper's.

    python -m geodem_rl.evaluate --method a2g --mode tabletop --objects train --trials 200 --json out.json
    python -m geodem_rl.evaluate --method a2g --mode granular --noise-sweep --trials 10 --plot sweep.png
    python -m geodem_rl.evaluate --objects cube --trials 1 --replay replay.html   # or --live (meshcat URL)
    python -m geodem_rl.evaluate --mode granular --object-mesh part.stl --object-mass 0.2 --trials 5   # a user mesh

Trials of one object are batched over ``--num-envs`` envs, each env running an equal share of them
(envs that finished their share wait), so the table does not depend on which env finished first.
Trial seeds: object k of the list uses seed ``--seed`` + 1000 k. In granular media each trial has its
own settled bed: object k's bank holds ``--trials`` beds (seed ``--seed`` + 1000 k), and trial i runs on
bed i (:func:`bed_plan`), for every method alike. A granular start is a function of its bed alone, so
trials that shared a bed would repeat one trial. The result keeps each trial's outcome in bed order
(``outcomes``), from which paired differences between methods follow. On failure the command exits
non-zero with the reason on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

__all__ = ["evaluate", "run_trials", "bed_plan", "paired_difference", "markdown_table", "main", "NOISE_SWEEP_N",
           "Watch"]

NOISE_SWEEP_N = (0.0, 0.5, 1.0, 2.0, 3.0)


def _policy(method: str, env, checkpoint: str | None):
    from .baselines import make_baseline

    if method == "checkpoint":
        if not checkpoint:
            raise ValueError("--method checkpoint needs --checkpoint PATH")
        try:
            from .policy import load_policy
        except ImportError as exc:  # the learning stack (train.py) provides it
            raise ValueError("checkpoint evaluation needs geodem_rl.policy (the PPO model of geodem_rl.train)") from exc
        return load_policy(checkpoint, env)
    return make_baseline(method, env)


class Watch:
    """Views of env 0 during an evaluation: ``replay`` (an HTML path) records its first episode, one
    frame per action step plus the final, lifted state; ``live`` streams every step to meshcat."""

    def __init__(self, replay: str | None = None, live: bool = False):
        self.replay, self.live = replay, live
        self.recorder = self.view = None
        self.recording = False

    def start(self, env) -> None:
        from geodem import viz

        sc = self._scene = env.scene
        section = float(sc.object_state()["x"][0, 1]) if env.cfg.mode == "granular" else None
        if self.replay and self.recorder is None:
            self.recorder = viz.Recorder(sc, env=0, section=section)
            self.recorder.capture(sc)
            self.recording = True
            env.on_episode_end = self._ended
        if self.live and self.view is None:
            self.view = viz.LiveView(sc, env=0)
            print(f"live view: {self.view.url}", flush=True)

    def _ended(self, ids) -> None:
        if self.recording and 0 in ids:
            self.recorder.capture(self._scene)
            self.recording = False

    def step(self, env) -> None:
        self._scene = env.scene
        if self.recording:
            self.recorder.capture(env.scene)
        if self.view is not None:
            self.view.update(env.scene)

    def finish(self) -> None:
        if self.recorder is not None and len(self.recorder):
            size = self.recorder.save(self.replay)
            print(f"replay: {self.replay} ({size / 1e6:.1f} MB, {len(self.recorder)} frames)", flush=True)
        if self.view is not None:
            self.view.close()


def _shares(trials: int, n: int) -> np.ndarray:
    """Trials per env when ``trials`` are shared out over ``n`` envs (equal shares, env e first)."""
    return np.array([trials // n + (1 if e < trials % n else 0) for e in range(n)])


def bed_plan(trials: int, n: int) -> list[list[int]]:
    """The bank beds of ``trials`` granular trials over ``n`` envs (``RetrievalEnv.plan_beds``): env e
    runs its share of the trials on the next beds in turn, so that :func:`run_trials`' env-major
    order is bed order and trial i runs on bed i."""
    shares = _shares(trials, n)
    return [list(range(end - share, end)) for end, share in zip(np.cumsum(shares).tolist(), shares.tolist())]


def run_trials(env, policy, trials: int, progress=None, watch: Watch | None = None,
               sim_errors: list | None = None, beds: list | None = None) -> np.ndarray:
    """Run ``trials`` episodes over the env's envs (equal shares, env e first); returns success per
    trial (bool array, env-major order). ``sim_errors``: a list that receives, in the same order,
    whether each trial ended because the physics tripped a guard (a failure); ``beds`` (granular):
    one that receives each trial's bank bed."""
    n = env.num_envs
    share = _shares(trials, n)
    results = [[] for _ in range(n)]
    errors = [[] for _ in range(n)]
    on_bed = [[] for _ in range(n)]
    env.set_paused(torch.from_numpy(share == 0))
    if hasattr(policy, "reset"):
        policy.reset(torch.ones(n, dtype=torch.bool))
    obs = env.get_observations()["policy"]
    if watch is not None:
        watch.start(env)
    while any(len(r) < s for r, s in zip(results, share)):
        with torch.no_grad():
            actions = policy(obs)
        started_on = env.scene.bed_index.copy() if beds is not None else None  # done envs reset inside step
        obs_td, _, done, extras = env.step(actions)
        if watch is not None:
            watch.step(env)
        obs = obs_td["policy"]
        for i, e in enumerate(torch.nonzero(done).flatten().tolist()):
            results[e].append(bool(extras["success"][e]))
            errors[e].append(bool(extras["episode"]["sim_errors"][i]))
            if started_on is not None:
                on_bed[e].append(int(started_on[e]))
            if progress is not None:
                progress.update(1)
        if hasattr(policy, "reset"):
            policy.reset(done)
        env.set_paused(torch.tensor([len(r) >= s for r, s in zip(results, share)]))
    env.set_paused(torch.zeros(n, dtype=torch.bool))
    if sim_errors is not None:
        sim_errors.extend(x for r in errors for x in r)
    if beds is not None:
        beds.extend(x for r in on_bed for x in r)
    return np.array([x for r in results for x in r], dtype=bool)


def evaluate(method: str, mode: str, objects, trials: int, force_noise_n: float | None = None, physics: str = "fast",
             seed: int = 0, num_envs: int = 8, checkpoint: str | None = None, noise_levels=None, beads: int = 4000,
             progress: bool = True, watch: Watch | None = None, on_object=None, resume: dict | None = None,
             pose: str | None = None, object_rolling_friction: float | None = None,
             travel_speed_m_s: float | None = None, closing_speed_m_s: float | None = None,
             object_meshes: list[dict] | None = None) -> dict:
    """Evaluate ``method`` (a2g, a2g-push, oracle, checkpoint) per object; returns the JSON-ready dict
    ``{"method", "mode", "physics", "trials_per_object", "per_object", "average", ...}`` and, with
    ``noise_levels``, ``"noise_sweep": [{"force_noise_n", "average", "per_object"}…]`` (the table
    itself is at the first level). ``on_object(partial)`` is called after each object but the last
    with the result so far (``"complete": false``), so that a long run leaves its figures behind.
    The result also records ``physics_version``, ``threshold_n`` (the task's force threshold, N),
    ``beads`` and ``beds_per_object`` (granular: the bank holds one bed per trial) and ``commit``
    (:mod:`geodem_rl.provenance`), and per object ``outcomes``: each trial's success ("1") or not
    ("0") in trial order — granular trial i ran on bed i (:func:`bed_plan`; ``trial_beds`` lists, per
    object, each trial's bed where a missed approach re-drew one; a sweep keeps both per level).
    A checkpoint's result also records ``actor_sha256`` (:func:`geodem_rl.policy.actor_digest`).
    ``resume``: such a partial result of the same settings, physics version, threshold, bed and policy weights; its
    objects are kept, not re-run (each object's trials are seeded by its place in the list, so the
    rest come out as in one run).
    ``pose`` / ``object_rolling_friction`` / ``travel_speed_m_s`` / ``closing_speed_m_s``: the scene
    options of :class:`geodem_rl.config.TaskConfig` (``layout.pose`` and the fields of those names);
    each one left None is the mode's default scene's (:data:`geodem_rl.config.DEFAULT_SCENES`).
    ``object_meshes``: the records (:mod:`geodem_rl.user_objects`) of the user meshes among
    ``objects``, kept in the result as ``"object_meshes"`` (a resume must have the same ones)."""
    from tqdm.auto import tqdm

    from .config import TaskConfig, default_scene, parse_objects, scene_fields
    from .env import RetrievalEnv
    from .provenance import provenance

    names = parse_objects(objects)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ValueError(f"trials = {trials!r} is out of range: allowed an integer >= 1")
    if noise_levels is not None:
        bad = [v for v in noise_levels if isinstance(v, bool) or not isinstance(v, (int, float))
               or not math.isfinite(v) or v < 0]
        if not list(noise_levels) or bad:
            raise ValueError(f"noise_levels = {list(noise_levels)!r} is out of range: allowed one or more finite "
                             "force-noise half-widths >= 0 (N)")
    levels = list(noise_levels) if noise_levels is not None else [force_noise_n]
    # per level and object: the rate, the trials ended by a tripped guard, each trial's success ("0"/"1"
    # in trial order) and, where a re-draw left a granular trial off its planned bed, each trial's bed
    recs = [_level_record() for _ in levels]
    t0 = time.time()
    bar = tqdm(total=len(names) * trials * len(levels), desc=f"{method} {mode}", unit="ep", disable=not progress)
    label = method
    scene = default_scene(mode, pose, object_rolling_friction, travel_speed_m_s, closing_speed_m_s)
    # results of another bed, physics version or force threshold do not mix: resume compares them too
    granular = mode == "granular"
    origin = {**({"beads": beads, "beds_per_object": trials} if granular else {}), **provenance(mode, physics)}
    commit = origin.pop("commit")
    weights = _actor_weights(method, checkpoint)
    earlier = {"resumed_from_commit": resume.get("commit")} if resume is not None else {}
    meshes = {"object_meshes": [dict(r) for r in object_meshes]} if object_meshes else {}

    def result(complete: bool = True) -> dict:
        return dict(_result(method, mode, physics, trials, seed, levels, recs, noise_levels is not None, t0, complete),
                    policy=label, **weights, **scene, **origin, **meshes, commit=commit, **earlier)

    kept = _resumable(resume, method, mode, physics, trials, seed, levels, noise_levels is not None,
                      {**scene, **origin}, object_meshes, weights)
    for k, name in enumerate(names):
        if all(name in p["per_object"] for p in kept):
            for rec, p in zip(recs, kept):
                for field, values in p.items():
                    if name in values:
                        rec[field][name] = values[name]
            bar.update(trials * len(levels))
            continue
        cfg = TaskConfig(mode=mode, objects=(name,), num_envs=min(num_envs, trials), seed=seed + 1000 * k,
                         physics=physics, beads=beads, **({"beds_per_object": trials} if granular else {}),
                         **scene_fields(**scene))
        env = RetrievalEnv(cfg, progress=progress)
        policy = _policy(method, env, checkpoint)
        label = getattr(policy, "name", method)
        for j, level in enumerate(levels):
            if level is not None:
                env.cfg = replace(env.cfg, force_noise_n=float(level))
            env.seed(cfg.seed)
            if granular:
                env.plan_beds(bed_plan(trials, env.num_envs))
            env.reset()
            bar.set_postfix_str(f"{name}" + (f" noise {level:g} N" if level is not None else ""))
            first = watch if (k == 0 and j == 0) else None
            errs, beds = [], ([] if granular else None)
            won = run_trials(env, policy, trials, bar, first, sim_errors=errs, beds=beds)
            recs[j]["per_object"][name] = float(won.mean())
            recs[j]["sim_errors"][name] = int(sum(errs))
            recs[j]["outcomes"][name] = "".join("1" if w else "0" for w in won)
            if granular and beds != list(range(trials)):
                recs[j]["trial_beds"][name] = beds
            if first is not None:
                first.finish()
        if on_object is not None and k < len(names) - 1:
            on_object(result(complete=False))
    bar.close()
    return result()


def _actor_weights(method: str, checkpoint: str | None) -> dict:
    """``{"actor_sha256": digest}`` of a checkpoint's actor weights (:func:`geodem_rl.policy.actor_digest`)
    for ``--method checkpoint``; empty for the heuristics."""
    if method != "checkpoint" or not checkpoint:
        return {}
    from .policy import actor_digest

    return {"actor_sha256": actor_digest(checkpoint)}


def _level_record(level: dict | None = None) -> dict:
    """One force-noise level's per-object fields (:data:`_LEVEL_FIELDS`), copied from a result's
    ``level`` (the result itself for the table, a ``noise_sweep`` entry for a sweep level)."""
    return {field: dict((level or {}).get(field, {})) for field in _LEVEL_FIELDS}


_LEVEL_FIELDS = ("per_object", "sim_errors", "outcomes", "trial_beds")


def _resumable(resume: dict | None, method, mode, physics, trials, seed, levels, sweep: bool,
               scene: dict, object_meshes=None, weights: dict | None = None) -> list[dict]:
    """Per level, what a partial result ``resume`` already has (:func:`_level_record`: the objects'
    rates, guard-trip counts, trials' outcomes and off-plan beds; empty where it has none); ValueError
    naming the first setting that differs from this run's (user meshes compare by name, hash and mass)."""
    if resume is None:
        return [_level_record() for _ in levels]
    from .user_objects import identity

    if identity(resume.get("object_meshes")) != identity(object_meshes):
        raise ValueError(f"resume: object meshes {identity(resume.get('object_meshes'))} in the partial result, "
                         f"but this run has {identity(object_meshes)} (name, hash, mass)")
    for key, value in (weights or {}).items():  # partials written before the digest are taken as they are
        if key in resume and resume[key] != value:
            raise ValueError(f"resume: {key} = {resume[key]!r} in the partial result, but this run's checkpoint has "
                             f"{value!r} (another policy)")
    want = {"method": method, "mode": mode, "physics": physics, "trials_per_object": trials, "seed": seed, **scene}
    from .config import scene_record

    # results written before the scene options: the reference scene; granular results before one bed
    # per trial drew their trials from a bank of 8 beds per object
    older = {**scene_record(), **({"beds_per_object": 8} if mode == "granular" else {})}
    for key, value in want.items():
        if resume.get(key, older.get(key)) != value:
            raise ValueError(f"resume: {key} = {resume.get(key)!r} in the partial result, but this run has {value!r}")
    if sweep:
        have = [float(p["force_noise_n"]) for p in resume.get("noise_sweep", [])]
        if have != [float(lv) for lv in levels]:
            raise ValueError(f"resume: noise levels {have} in the partial result, but this run has {list(levels)}")
        return [_level_record(p) for p in resume["noise_sweep"]]
    noise = _table_noise(levels)
    if "noise_sweep" in resume or resume.get("force_noise_n") != noise:
        raise ValueError(f"resume: the partial result was measured at other force noise (this run: {noise:g} N, "
                         f"no sweep)")
    return [_level_record(resume)]


def _table_noise(levels) -> float:
    """The force noise of the table's level (the first; None: the task's default), N."""
    from .config import TaskConfig

    return levels[0] if levels[0] is not None else TaskConfig().force_noise_n


def _result(method, mode, physics, trials, seed, levels, recs: list[dict], sweep: bool, t0: float,
            complete: bool = True) -> dict:
    """The JSON-ready result over the objects evaluated so far (``"complete": false`` while partial);
    ``recs``: per level, :func:`_level_record`'s fields. ``sim_errors``: per object, the trials that
    ended because the physics tripped a guard (counted as failures; objects of a resumed result from
    before the count are missing); ``trial_beds`` only where a trial ran off its planned bed."""

    def level(rec: dict) -> dict:
        fields = {k: v for k, v in rec.items() if k != "trial_beds" or v}
        return {"average": float(np.mean(list(rec["per_object"].values()))), **fields}

    first = level(recs[0])
    out = {"method": method, "mode": mode, "physics": physics, "trials_per_object": trials,
           "per_object": first.pop("per_object"), "average": first.pop("average"),
           "force_noise_n": _table_noise(levels), "seed": seed, "wall_time_s": round(time.time() - t0, 1), **first}
    if sweep:
        out["noise_sweep"] = [{"force_noise_n": float(lv), **level(rec)} for lv, rec in zip(levels, recs)]
    if not complete:
        out["complete"] = False
    return out


_PAIRED_KEYS = ("mode", "physics", "seed", "beads", "physics_version", "threshold_n", "force_noise_n", "pose",
                "object_rolling_friction", "travel_speed_m_s", "closing_speed_m_s")


def _one_bed_per_trial(r: dict) -> bool:
    return r.get("mode") == "granular" and r.get("beds_per_object") == r.get("trials_per_object")


def paired_difference(a: dict, b: dict) -> dict:
    """Result ``a``'s success minus ``b``'s, trial by trial on the same starts (two ``evaluate`` results
    of the same objects, trials, seed and scene, each with ``outcomes``): ``{"difference", "se", "trials",
    "unpaired", "per_object"}``, the mean over the paired trials and its standard error (the paired one:
    the sample standard deviation of the per-trial differences over √n), over the objects both results
    have (a partial result pairs on its objects so far; ``per_object`` lists them). Trial i of the two is a pair
    where both ran on the same bed (``trial_beds``; bed i where it is not listed): a missed approach
    is missed by every method alike, but the bed that then replaces it at the end of that env's share
    is drawn at random. ``unpaired`` counts the trials left out for that. ValueError naming the first
    setting in which the two differ.

    Granular results with one bed per trial also pair when their trial counts differ: bank bed i does
    not depend on the bank's size (each bed settles from its own seeded stream, alone in its env), so
    trial i of a 10-trial result starts where trial i of a 50-trial one did; the first
    min(trials) of each object pair."""
    prefix = _one_bed_per_trial(a) and _one_bed_per_trial(b)
    for key in _PAIRED_KEYS + (() if prefix else ("trials_per_object", "beds_per_object")):
        if a.get(key) != b.get(key):
            raise ValueError(f"paired: {key} = {a.get(key)!r} in the first result, {b.get(key)!r} in the second "
                             "(not the same trials)")
    oa, ob = a.get("outcomes") or {}, b.get("outcomes") or {}
    if list(oa) != list(a["per_object"]) or list(ob) != list(b["per_object"]):
        raise ValueError("paired: outcomes missing for some objects (results written before c998596 keep none)")
    common = [name for name in oa if name in ob]
    if not common:
        raise ValueError(f"paired: no object in common (objects {list(oa)} in the first result, {list(ob)} in the "
                         "second)")
    per, diffs, unpaired = {}, [], 0
    for name in common:
        n = min(len(oa[name]), len(ob[name]))
        if not prefix and len(ob[name]) != len(oa[name]):
            raise ValueError(f"paired: {len(oa[name])} outcomes of {name} in the first result, {len(ob[name])} in "
                             "the second")
        beds_a, beds_b = ((r.get("trial_beds") or {}).get(name, list(range(len(r["outcomes"][name]))))[:n]
                          for r in (a, b))
        d = np.array([int(x) - int(y) for x, y, u, v in zip(oa[name][:n], ob[name][:n], beds_a, beds_b, strict=True)
                      if u == v], dtype=float)
        unpaired += n - d.size
        per[name] = float(d.mean()) if d.size else float("nan")
        diffs.append(d)
    d = np.concatenate(diffs)
    se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else float("nan")
    return {"difference": float(d.mean()), "se": se, "trials": int(d.size), "unpaired": int(unpaired),
            "per_object": per}


def markdown_table(result: dict) -> str:
    """The per-object table as the paper lays it out: objects as columns, the average last."""
    names = list(result["per_object"])
    head = "| method | " + " | ".join(n.replace("_", " ") for n in names) + " | avg |"
    rule = "|---|" + "---|" * (len(names) + 1)
    row = f"| {result.get('policy', result['method'])} | " + \
          " | ".join(f"{result['per_object'][n]:.2f}" for n in names) + \
          f" | {result['average']:.2f} |"
    return "\n".join([head, rule, row])


def plot_sweep(results: list[dict], path: str) -> None:
    """Average success against force noise, one line per result with a ``noise_sweep``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for r in results:
        xs = [p["force_noise_n"] for p in r["noise_sweep"]]
        ys = [p["average"] for p in r["noise_sweep"]]
        ax.plot(xs, ys, "o-", label=r.get("policy", r["method"]))
    ax.set_xlabel("force noise half-width (N)")
    ax.set_ylabel("average success")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"noise robustness ({results[0]['mode']}, {results[0]['trials_per_object']} trials/object)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _write_json(path: str, result: dict) -> None:
    Path(path).write_text(json.dumps(result, indent=2) + "\n")


def main(argv=None) -> int:
    from .config import add_scene_arguments, scene_options
    from .user_objects import add_mesh_arguments, register_meshes

    ap = argparse.ArgumentParser(description="Success-rate table of a method on the retrieval task.")
    ap.add_argument("--method", choices=["a2g", "a2g-push", "oracle", "checkpoint"], default="a2g")
    ap.add_argument("--checkpoint", help="a trained policy (model_<iter>.pt) for --method checkpoint")
    ap.add_argument("--mode", choices=["tabletop", "granular"], default="tabletop")
    add_mesh_arguments(ap, "train, unseen, all or NAME[,NAME...] (default train)")
    ap.add_argument("--trials", type=int, default=20, help="episodes per object")
    ap.add_argument("--force-noise", type=float, default=None, help="half-width of the uniform force noise, N "
                                                                    "(default 0.2, the training noise)")
    ap.add_argument("--noise-sweep", action="store_true", help="force noise 0, 0.5, 1, 2, 3 N; writes a PNG plot")
    ap.add_argument("--noise-levels", type=float, nargs="+", default=None, metavar="N",
                    help="a sweep at these force-noise half-widths instead (N, each >= 0; the table is the first)")
    ap.add_argument("--plot", default=None,
                    help="PNG path of the sweep plot (default next to --json, or noise_sweep.png)")
    ap.add_argument("--physics", choices=["paper", "fast"], default="fast")
    ap.add_argument("--beads", type=int, default=4000, help="beads per env in granular mode")
    add_scene_arguments(ap)
    ap.add_argument("--num-envs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--replay", help="record env 0's first episode as a self-contained HTML replay here")
    ap.add_argument("--live", action="store_true", help="stream env 0 to meshcat (prints the URL) while evaluating")
    ap.add_argument("--json", dest="json_path", help="write the result as JSON here")
    ap.add_argument("--markdown", help="write the table as Markdown here")
    ap.add_argument("--resume", action="store_true", help="continue the partial result in --json (same settings and "
                                                          "build): its objects are kept, the rest are run")
    ap.add_argument("--paired", nargs=2, metavar=("A.json", "B.json"),
                    help="print A's success minus B's, trial by trial on the same starts, with its standard error "
                         "(two results of the same objects, trials, seed and scene; granular results with "
                         "different trial counts pair on their first trials); runs nothing")
    args = ap.parse_args(argv)
    if args.paired:
        try:
            a, b = (json.loads(Path(p).read_text()) for p in args.paired)
            d = paired_difference(a, b)
        except (ValueError, OSError, KeyError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        names = [f"{a.get('policy', a['method'])}", f"{b.get('policy', b['method'])}"]
        left = f", {d['unpaired']} on different beds left out" if d["unpaired"] else ""
        most = max(len(a["per_object"]), len(b["per_object"]))
        if len(d["per_object"]) < most:
            left += f", on the {len(d['per_object'])} of {most} objects both have"
        print(f"{names[0]} - {names[1]}: {d['difference']:+.3f} ± {d['se']:.3f} (standard error, {d['trials']} "
              f"paired trials{left})\n"
              + ", ".join(f"{k.replace('_', ' ')} {v:+.2f}" for k, v in d["per_object"].items()))
        return 0
    try:
        if args.noise_sweep and args.noise_levels is not None:
            raise ValueError("--noise-sweep and --noise-levels: give one (--noise-sweep is --noise-levels 0 0.5 1 2 3)")
        levels = NOISE_SWEEP_N if args.noise_sweep else args.noise_levels
        resume = None
        if args.resume:
            if not args.json_path or not Path(args.json_path).exists():
                raise ValueError("--resume needs --json PATH of an earlier, partial run")
            resume = json.loads(Path(args.json_path).read_text())
        records = register_meshes(args.object_mesh, args.object_mass) if (args.object_mesh or args.object_mass) \
            else None
        objects = [r["name"] for r in records] if records else (args.objects or "train")
        import geodem

        geodem.init()
        res = evaluate(args.method, args.mode, objects, args.trials, args.force_noise, args.physics, args.seed,
                       args.num_envs, args.checkpoint, levels, args.beads,
                       watch=Watch(args.replay, args.live) if (args.replay or args.live) else None,
                       on_object=(lambda part: _write_json(args.json_path, part)) if args.json_path else None,
                       resume=resume, object_meshes=records, **scene_options(args, args.mode))
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table = markdown_table(res)
    print(f"\n{args.method} on {args.mode} ({args.physics} physics, {args.trials} trials per object, "
          f"{res['wall_time_s']:.0f} s)\n{table}")
    if "noise_sweep" in res:
        print("\nforce noise (N) -> average success: "
              + ", ".join(f"{p['force_noise_n']:g}: {p['average']:.2f}" for p in res["noise_sweep"]))
        plot = args.plot or (str(Path(args.json_path).with_suffix(".png")) if args.json_path else "noise_sweep.png")
        plot_sweep([res], plot)
        print(f"plot: {plot}")
    if args.json_path:
        _write_json(args.json_path, res)
        print(f"json: {args.json_path}")
    if args.markdown:
        Path(args.markdown).write_text(table + "\n")
        print(f"markdown: {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
