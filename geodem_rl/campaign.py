"""Training runs that outlive the machine: their state packed into the repository, resumed anywhere.

    python -m geodem_rl.campaign save runs/geotact_s0 campaign/geotact_s0      # pack the run into the repo
    python -m geodem_rl.campaign restore campaign/geotact_s0 runs/geotact_s0   # on any machine, then
    python -m geodem_rl.train --run-dir runs/geotact_s0 --resume                # continue it
    python -m geodem_rl.campaign status campaign/*                              # where each run stands

A packed run (the protocol: docs/campaign.md) is a folder of four files, replaced in place on every
save: ``run.json``, ``episodes.csv`` (and ``provenance.json``: one record per start or resume of the
run, with its commit) as :mod:`geodem_rl.train` wrote them, ``checkpoint.pt`` (the latest checkpoint:
the actor's layer weights in float16, the critic's in int8 with a float32 scale per row, their
biases, action noise and observation statistics exact, and Adam's state left out, ~0.75 MB instead of
5.8 MB; packs of 2026-12-25 before 09:00 UTC keep the critic's weights in float16 too, and packs
saved before that day keep the weights in float32 and Adam's second moments in bfloat16) and
``state.json`` (iteration, env steps, phase, when, the physics version and force threshold;
``commit`` is the code the run last trained with, ``trained_at`` every commit it trained with,
``saved_at`` the checkout that packed it). ``restore`` writes them back as a run directory whose
latest checkpoint is the packed one (weights back in float32: the actor's within float16's 0.05 %,
the critic's within 1/254 of their row's largest magnitude; Adam starting afresh at the run's
learning rate, as at a run's first iteration; from an older pack, the second moments back in float32
and the first as zeros), so that ``train --resume`` continues from it; a resumed run is not
bit-identical to an unkilled one (the weights and Adam's state lost precision), it continues the
same run. Saving never touches the run being saved: only a resume from the pack sees the rounding.
"""

from __future__ import annotations

import argparse
import datetime
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from .plots import read_episodes, running_success
from .provenance import provenance
from .train import latest_checkpoint

__all__ = ["save", "restore", "status", "plateau", "PACKED_MOMENTS", "PACKED_WEIGHT_DTYPE", "SCALES"]

PACKED_MOMENTS = ("exp_avg_sq",)  # the Adam state packs of before 2026-12-25 kept, in bfloat16
DROPPED_MOMENTS = ("exp_avg",)  # left out of those packs, zeros on restore
NETWORKS = ("actor_state_dict", "critic_state_dict")
PACKED_WEIGHT_DTYPE = "float16"  # the actor's layer weights in a pack (the bulk of a checkpoint); all else exact
CRITIC = "critic_state_dict"  # its layer weights packed in int8, symmetric, with a float32 scale per row
SCALES = "packed_scales"  # {weight name: (rows, 1) float32 scale} of the critic's int8 weights in a pack
FILES = ("run.json", "episodes.csv", "checkpoint.pt", "state.json")
SESSIONS = "provenance.json"  # written by train since 2026-12-21; packed and restored when present


def _optimizer(saved: dict) -> dict:
    opt = saved.get("optimizer_state_dict")
    if opt is None:
        raise ValueError("the checkpoint has no optimizer_state_dict: allowed a model_<iter>.pt written by "
                         "geodem_rl.train (an exported policy cannot be resumed)")
    return opt


def _is_layer_weight(name: str, t) -> bool:
    import torch

    return name.endswith("weight") and t.dtype == torch.float32 and t.dim() == 2


def _int8(w):
    """A float32 matrix as int8 rows and their (rows, 1) float32 scales: ``w ~= q * scale``, each
    element within half a scale (1/254 of its row's largest magnitude)."""
    import torch

    scale = w.abs().amax(dim=1, keepdim=True) / 127.0
    scale = torch.where(scale > 0, scale, torch.ones_like(scale))
    return torch.round(w / scale).clamp(-127, 127).to(torch.int8), scale


def _pack(saved: dict) -> dict:
    """``saved`` as packed (a shallow copy): the actor's layer weights in float16, the critic's in
    int8 with their scales under ``SCALES``, Adam's state left out (its hyper-parameters and learning
    rate kept)."""
    import torch

    dtype = getattr(torch, PACKED_WEIGHT_DTYPE)
    opt = _optimizer(saved)
    nets, scales = {k: dict(saved[k]) for k in NETWORKS if k in saved}, {}
    for k, net in nets.items():
        for n, t in saved[k].items():
            if _is_layer_weight(n, t) and k == CRITIC:
                net[n], scales[n] = _int8(t)
            elif _is_layer_weight(n, t):
                net[n] = t.to(dtype)
    return dict(saved, **nets, **{SCALES: scales}, optimizer_state_dict=dict(opt, state={}))


def _unpack(saved: dict) -> dict:
    """A packed checkpoint back as train writes it: weights in float32 (the critic's int8 rows times
    their scales); an older pack's moments in float32, its first moments as zeros where it left them
    out (a new pack's Adam starts afresh)."""
    import torch

    packed, scales = getattr(torch, PACKED_WEIGHT_DTYPE), saved.get(SCALES, {})
    nets = {k: {n: (t.to(torch.float32) if t.dtype == packed else t)
                for n, t in saved[k].items()} for k in NETWORKS if k in saved}
    for n, scale in scales.items():  # the critic's int8 weights (older packs have none)
        nets[CRITIC][n] = nets[CRITIC][n].to(torch.float32) * scale
    opt = _optimizer(saved)
    state = {}
    for k, s in opt["state"].items():
        s = {n: (t.to(torch.float32) if n in (*PACKED_MOMENTS, *DROPPED_MOMENTS) else t) for n, t in s.items()}
        kept = [t for n, t in s.items() if n in PACKED_MOMENTS]
        if kept:  # a parameter Adam has stepped: its dropped moments come back as zeros of the same shape
            for n in DROPPED_MOMENTS:
                s.setdefault(n, torch.zeros_like(kept[0]))
        state[k] = s
    out = dict(saved, **nets, optimizer_state_dict=dict(opt, state=state))
    out.pop(SCALES, None)
    return out


def save(run_dir: str | Path, dest: str | Path) -> dict:
    """Pack the run in ``run_dir`` (its latest checkpoint, run.json, episodes.csv) into ``dest``,
    replacing what was there; returns the state written to ``dest/state.json``."""
    import torch

    run, out = Path(run_dir), Path(dest)
    ckpt = latest_checkpoint(run)
    if ckpt is None:
        raise ValueError(f"{run} holds no checkpoint yet: allowed a run directory of geodem_rl.train "
                         "with a model_<iter>.pt")
    for name in ("run.json", "episodes.csv"):
        if not (run / name).is_file():
            raise ValueError(f"{run / name} is missing: allowed a run directory of geodem_rl.train")
    saved = torch.load(ckpt, map_location="cpu", weights_only=False)
    infos = saved.get("infos") or {}
    settings = json.loads((run / "run.json").read_text())
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "checkpoint.pt.part"
    torch.save(_pack(saved), tmp)
    tmp.replace(out / "checkpoint.pt")
    shutil.copyfile(run / "run.json", out / "run.json")
    shutil.copyfile(run / "episodes.csv", out / "episodes.csv")
    sessions = json.loads((run / SESSIONS).read_text()) if (run / SESSIONS).is_file() else []
    if sessions:
        shutil.copyfile(run / SESSIONS, out / SESSIONS)
    state = {"iteration": int(saved["iter"]), "env_steps": int(infos.get("env_steps", 0)),
             "phase": infos.get("phase"), "source": ckpt.name,
             "saved_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
             "preset": settings.get("preset"), "seed": settings.get("seed"),
             # train runs the task's default threshold: the stored calibration of its physics preset
             **provenance("granular" if infos.get("phase") == "granular" else "tabletop",
                          settings.get("physics") or "fast")}
    trained = list(dict.fromkeys(s["commit"] for s in sessions if s.get("commit")))
    state.update(saved_at=state["commit"], trained_at=trained, commit=trained[-1] if trained else state["commit"])
    (out / "state.json").write_text(json.dumps(state, indent=2) + "\n")
    return state


def restore(src: str | Path, run_dir: str | Path, force: bool = False) -> Path:
    """Write the packed run ``src`` back as the run directory ``run_dir`` (run.json, episodes.csv and
    ``<phase>/model_<iter>.pt``); returns the checkpoint written. Refuses to replace a run directory
    whose own latest checkpoint is as new or newer, unless ``force``."""
    import torch

    pack, run = Path(src), Path(run_dir)
    missing = [n for n in FILES if not (pack / n).is_file()]
    if missing:
        raise ValueError(f"{pack} lacks {', '.join(missing)}: allowed a folder written by "
                         "python -m geodem_rl.campaign save")
    state = json.loads((pack / "state.json").read_text())
    it, phase = int(state["iteration"]), str(state["phase"])
    have = latest_checkpoint(run) if run.exists() else None
    if have is not None and not force:
        try:
            have_it = int(have.stem.split("_")[-1])
        except ValueError:
            have_it = -1
        if have_it >= it:
            raise ValueError(f"{run} already holds {have} (iteration {have_it} >= the packed {it}): "
                             "resume it as it is, or pass --force to replace it")
    saved = torch.load(pack / "checkpoint.pt", map_location="cpu", weights_only=False)
    (run / phase).mkdir(parents=True, exist_ok=True)
    dst = run / phase / f"model_{it}.pt"
    torch.save(_unpack(saved), dst)
    settings = json.loads((pack / "run.json").read_text())
    settings["run_dir"] = str(run)
    (run / "run.json").write_text(json.dumps(settings, indent=2) + "\n")
    shutil.copyfile(pack / "episodes.csv", run / "episodes.csv")
    if (pack / SESSIONS).is_file():
        shutil.copyfile(pack / SESSIONS, run / SESSIONS)
    return dst


def plateau(success: np.ndarray, env_steps: np.ndarray, window: int = 1000, span: int = 20_000,
            min_rise: float = 0.02) -> dict:
    """The campaign's stopping rule on one run's episodes: the running success over the last
    ``window`` episodes now, and ``span`` env steps ago; ``plateaued`` when the run is at least
    ``span`` env steps long and the rise is below ``min_rise``."""
    if len(success) == 0:
        return {"running": None, "running_span_ago": None, "rise": None, "plateaued": False}
    run = running_success(np.asarray(success, dtype=np.float64), window)
    steps = np.asarray(env_steps)
    now = float(run[-1])
    ago_at = int(steps[-1]) - span
    if ago_at < int(steps[0]):
        return {"running": now, "running_span_ago": None, "rise": None, "plateaued": False}
    then = float(run[int(np.searchsorted(steps, ago_at, side="right")) - 1])
    return {"running": now, "running_span_ago": then, "rise": now - then, "plateaued": now - then < min_rise}


def status(pack: str | Path, window: int = 1000, span: int = 20_000) -> dict:
    """A packed run's state.json with its episode count, running success and the stopping rule."""
    p = Path(pack)
    state = json.loads((p / "state.json").read_text())
    ep = read_episodes(p)
    keep = ep["env_steps"] <= state["env_steps"]  # episodes past the checkpoint are redone on resume
    rule = plateau(ep["success"][keep], ep["env_steps"][keep], window, span)
    return {"run": p.name, **state, "episodes": int(keep.sum()), **rule}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sv = sub.add_parser("save", help="RUN_DIR -> DEST: pack a run's latest state (replaces DEST's)")
    sv.add_argument("run_dir")
    sv.add_argument("dest")
    rs = sub.add_parser("restore", help="SRC -> RUN_DIR: a run directory that train --resume continues")
    rs.add_argument("src")
    rs.add_argument("run_dir")
    rs.add_argument("--force", action="store_true", help="replace a run directory with a newer checkpoint")
    st = sub.add_parser("status", help="where packed runs stand, and whether they have plateaued")
    st.add_argument("packs", nargs="+")
    st.add_argument("--window", type=int, default=1000, help="episodes in the running success (default 1000)")
    st.add_argument("--span", type=int, default=20_000, help="env steps the rise is measured over (default 20000)")
    st.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "save":
            s = save(args.run_dir, args.dest)
            print(f"packed {args.run_dir} ({s['source']}, {s['env_steps']} env steps) into {args.dest}")
        elif args.cmd == "restore":
            dst = restore(args.src, args.run_dir, force=args.force)
            print(f"restored {dst}; continue with: python -m geodem_rl.train --run-dir {args.run_dir} --resume")
        else:
            rows = [status(p, args.window, args.span) for p in args.packs]
            if args.json:
                print(json.dumps(rows, indent=2))
            for r in rows if not args.json else []:
                run = "–" if r["running"] is None else f"{r['running']:.3f}"
                rise = "–" if r["rise"] is None else f"{r['rise']:+.3f}"
                print(f"{r['run']}: {r['preset']} seed {r['seed']}, iteration {r['iteration']}, {r['env_steps']} env "
                      f"steps, {r['episodes']} episodes; running success {run}, rise over {args.span} env steps "
                      f"{rise}{' (plateaued)' if r['plateaued'] else ''}; saved {r['saved_utc']}, "
                      f"trained at {r['commit']}")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
