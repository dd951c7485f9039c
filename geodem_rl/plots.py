"""Plots of training and evaluation results, as the paper draws them.

    python -m geodem_rl.plots curve runs/geotact-s0 runs/geotact-s1 --out docs/results/curve.png
    python -m geodem_rl.plots noise results/geotact_sweep.json results/a2g_sweep.json --out docs/results/noise.png

- ``curve``: running success rate over the last ``--window`` training episodes (default 1000, the
  paper's) against env steps, read from each run directory's ``episodes.csv``; several runs (seeds)
  of one preset are drawn as their mean ± std on a common env-step grid; the tabletop → granular
  switch of a curriculum run is marked with a vertical line. A curriculum run in two commands (a
  tabletop run, then ``train --preset geotact --init-from`` its checkpoint) is drawn whole with
  ``--pretrained TABLETOP_RUN_DIR``: that run's episodes up to the checkpoint come first and the
  fine-tuning run's env steps continue its count. ``--versus RUN_DIR …`` draws runs of another
  setting beside them (``--versus-label``).
- ``noise``: average success against the force-noise half-width, one line per ``evaluate
  --noise-sweep --json`` result.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

__all__ = ["read_episodes", "running_success", "prepend_pretraining", "plot_curve", "plot_noise"]


def read_episodes(run_dir: str | Path) -> dict[str, np.ndarray]:
    """``episodes.csv`` of a run: arrays phase (str), env_steps, success (0/1), length."""
    path = Path(run_dir) / "episodes.csv"
    if not path.exists():
        raise ValueError(f"{path} does not exist: allowed a run directory written by geodem_rl.train")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return {"phase": np.array([r["phase"] for r in rows]),
            "env_steps": np.array([int(r["env_steps"]) for r in rows], dtype=np.int64),
            "success": np.array([int(r["success"]) for r in rows], dtype=np.float64),
            "length": np.array([int(r["length"]) for r in rows], dtype=np.int64)}


def running_success(success: np.ndarray, window: int) -> np.ndarray:
    """Mean success over the last ``window`` episodes (fewer at the start), per episode."""
    c = np.concatenate([[0.0], np.cumsum(success)])
    idx = np.arange(1, len(success) + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def prepend_pretraining(run: dict[str, np.ndarray], pre: dict[str, np.ndarray],
                        upto_env_steps: int | None = None) -> dict[str, np.ndarray]:
    """``run``'s episodes after ``pre``'s (those up to ``upto_env_steps``, default all), its env steps
    counted on from there; the pre-training episodes keep their phase (``tabletop``)."""
    if upto_env_steps is None:
        keep = np.ones(len(pre["env_steps"]), bool)
        offset = int(pre["env_steps"][-1]) if len(pre["env_steps"]) else 0
    else:  # the fine-tuning started at the checkpoint's count, not at its last finished episode's
        keep = pre["env_steps"] <= upto_env_steps
        offset = int(upto_env_steps)
    return {k: np.concatenate([pre[k][keep], run[k] + offset if k == "env_steps" else run[k]]) for k in pre}


def _mean_curve(runs: list[dict[str, np.ndarray]], curves: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    """Env-step grid (to the shortest run's end) and the mean and std of the runs' running success
    ``curves`` (one value per episode)."""
    end = min(int(r["env_steps"][-1]) for r in runs)
    grid = np.linspace(0, end, 400)
    on_grid = np.stack([np.interp(grid, r["env_steps"], c) for r, c in zip(runs, curves)])
    return grid, on_grid.mean(0), on_grid.std(0)


def _draw_runs(ax, runs: list[dict[str, np.ndarray]], window: int, label: str, color: str) -> dict:
    """Mean ± std of ``runs`` up to the shortest run's end; where runs are longer, each goes on as a
    thin line of the same colour (seeds that have trained further than the others)."""
    curves = [running_success(r["success"], window) for r in runs]
    grid, mean, std = _mean_curve(runs, curves)
    ax.plot(grid, mean, color=color, label=label)
    ax.fill_between(grid, mean - std, mean + std, color=color, alpha=0.25)
    for r, curve in zip(runs, curves):
        if len(runs) > 1 and r["env_steps"][-1] > grid[-1]:
            tail = r["env_steps"] >= grid[-1]
            ax.plot(r["env_steps"][tail], curve[tail], color=color, lw=0.8, alpha=0.6)
    return {"env_steps": float(grid[-1]), "final_mean": float(mean[-1]), "final_std": float(std[-1]),
            "runs": len(runs), "run_env_steps": [float(r["env_steps"][-1]) for r in runs],
            "run_finals": [float(c[-1]) for c in curves]}


def plot_curve(run_dirs: list[str], out: str, window: int = 1000, label: str | None = None,
               pretrained: str | None = None, pretrained_env_steps: int | None = None,
               versus: list[str] | None = None, versus_label: str | None = None) -> dict:
    """Training curve of runs (seeds) of one preset: mean ± std to the shortest run's end, the longer
    runs on from there one by one; returns the plotted summary. ``pretrained``: the
    tabletop run the runs were fine-tuned from (``--init-from``), drawn before them (its episodes up to
    ``pretrained_env_steps``, default all). ``versus``: runs of another setting, drawn as a second
    mean ± std on the same axes (for comparisons at equal env steps)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [read_episodes(d) for d in run_dirs]
    if pretrained is not None:
        pre = read_episodes(pretrained)
        runs = [prepend_pretraining(r, pre, pretrained_env_steps) for r in runs]
    runs = [r for r in runs if len(r["success"])]
    if not runs:
        raise ValueError("no finished episodes in the given run directories")
    fig, ax = plt.subplots(figsize=(6, 3.8))
    summary = _draw_runs(ax, runs, window, label or f"{len(runs)} run(s)", "C0")
    other = [r for r in (read_episodes(d) for d in versus or []) if len(r["success"])]
    if versus and not other:
        raise ValueError("no finished episodes in the --versus run directories")
    if other:
        _draw_runs(ax, other, window, versus_label or f"{len(other)} other run(s)", "C1")
    switches = []
    for r in runs:
        gran = np.nonzero(r["phase"] == "granular")[0]
        tab = np.nonzero(r["phase"] == "tabletop")[0]
        if len(gran) and len(tab):
            switches.append(int(r["env_steps"][tab[-1]]))
    if switches:
        ax.axvline(np.mean(switches), color="k", ls="--", lw=1, label="tabletop → granular")
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"success (last {window} episodes)")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    summary["switch_env_steps"] = float(np.mean(switches)) if switches else None
    return summary


def plot_noise(results: list[str], out: str) -> None:
    """Noise robustness: average success against force noise, one line per sweep JSON."""
    from .evaluate import plot_sweep

    loaded = []
    for path in results:
        res = json.loads(Path(path).read_text())
        if "noise_sweep" not in res:
            raise ValueError(f"{path} has no noise_sweep: allowed the JSON of evaluate --noise-sweep --json")
        loaded.append(res)
    plot_sweep(loaded, out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Training-curve and noise-robustness plots.")
    sub = ap.add_subparsers(dest="what", required=True)
    c = sub.add_parser("curve", help="running success of training runs (episodes.csv)")
    c.add_argument("run_dirs", nargs="+")
    c.add_argument("--window", type=int, default=1000)
    c.add_argument("--label", default=None)
    c.add_argument("--out", default="training_curve.png")
    c.add_argument("--pretrained", default=None, help="the tabletop run the runs were fine-tuned from (--init-from)")
    c.add_argument("--pretrained-env-steps", type=int, default=None,
                   help="env steps of the checkpoint fine-tuned from (default: the whole pre-training run)")
    c.add_argument("--versus", nargs="+", default=None, help="runs of another setting, drawn beside them")
    c.add_argument("--versus-label", default=None)
    n = sub.add_parser("noise", help="success against force noise (evaluate --noise-sweep JSONs)")
    n.add_argument("results", nargs="+")
    n.add_argument("--out", default="noise_robustness.png")
    args = ap.parse_args(argv)
    try:
        if args.what == "curve":
            if args.window < 1:
                raise ValueError(f"--window = {args.window} is out of range: allowed >= 1")
            summary = plot_curve(args.run_dirs, args.out, args.window, args.label, args.pretrained,
                                 args.pretrained_env_steps, args.versus, args.versus_label)
            print(json.dumps(summary))
        else:
            plot_noise(args.results, args.out)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"plot: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
