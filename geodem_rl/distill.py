"""Teacher–student: distil the privileged oracle into the touch-only GEOTACT actor (DAgger).

    python -m geodem_rl.distill --objects train --num-envs 64 --rounds 4 --steps-per-round 40 --run-dir runs/distill
    python -m geodem_rl.evaluate --method checkpoint --checkpoint runs/distill/model_3.pt --mode tabletop \
        --objects train
    python -m geodem_rl.train --preset geotact-tabletop --init-from runs/distill/model_3.pt \
        --run-dir runs/ft   # PPO on top

Not a method of the paper: the oracle (:class:`geodem_rl.baselines.Oracle`) plans on the object's
true pose, the student (the same actor as :mod:`geodem_rl.train`'s, arctan MLP, multi-categorical
heads) reads touch only. Round 0 rolls the teacher out and labels its own steps (behaviour cloning);
each later round rolls out a mix — in each env and step the student's arg-max action with probability
1 − β, the teacher's otherwise (β = ``beta0`` · ``beta_decay``^round) — and labels every visited
state with the teacher's action (DAgger). Where the executed action was not the teacher's, the
teacher re-plans from the state it finds (its plan is a sequence of stages). The student is trained
on everything gathered so far (cross-entropy of the teacher's classes, summed over the four heads;
each sample also in its mirror image, :func:`geodem_rl.policy.mirror_observations`), and a checkpoint
``model_<round>.pt`` follows each round. The checkpoints load like PPO's: ``evaluate --method
checkpoint`` reads them, ``train --init-from`` fine-tunes them with PPO (the critic starts untrained).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from rsl_rl.modules import EmpiricalNormalization

from .policy import (ArctanMLPModel, _Deterministic, actor_cfg, build_model, critic_cfg, mirror_actions,
                     mirror_observations)

__all__ = ["collect", "fit", "distill", "make_models", "save_checkpoint"]


def make_models(obs_dim: int, critic_obs_dim: int | None = None) -> tuple[ArctanMLPModel, ArctanMLPModel]:
    """A fresh actor and critic built as :func:`geodem_rl.train.train_cfg` builds them."""
    return build_model(actor_cfg(), obs_dim), build_model(critic_cfg(), critic_obs_dim or obs_dim, "critic")


def _argmax(actor: ArctanMLPModel, obs: torch.Tensor) -> torch.Tensor:
    return _Deterministic(actor)(obs)


def collect(env, teacher, steps: int, student: ArctanMLPModel | None = None, beta: float = 1.0,
            rng: np.random.Generator | None = None, progress=None) -> tuple[torch.Tensor, torch.Tensor, dict]:
    """``steps`` env steps of every env: (observations (N, D), teacher actions (N, 4), stats).

    Executes the teacher's action where a uniform draw is below ``beta`` (always without a student),
    the student's arg-max otherwise; stats: episodes, successes, steps where the student acted."""
    rng = rng if rng is not None else np.random.default_rng(0)
    obs = env.get_observations()["policy"]
    xs, ys = [], []
    stats = {"episodes": 0, "successes": 0, "student_steps": 0}
    for _ in range(steps):
        label = teacher(obs)
        act = label
        if student is not None and beta < 1.0:
            own = torch.from_numpy(rng.random(env.num_envs) >= beta)
            act = torch.where(own[:, None], _argmax(student, obs), label)
            stats["student_steps"] += int(own.sum())
        deviated = (act != label).any(dim=1)
        xs.append(obs.clone())
        ys.append(label.clone())
        obs_td, _, done, extras = env.step(act)
        obs = obs_td["policy"]
        stats["episodes"] += int(done.sum())
        if "success" in extras:  # only in steps where an episode ended
            stats["successes"] += int(extras["success"].sum())
        teacher.reset(done | deviated)  # start over, or re-plan from the state the student left
        if progress is not None:
            progress.update(1)
    return torch.cat(xs), torch.cat(ys), stats


def fit(actor: ArctanMLPModel, obs: torch.Tensor, actions: torch.Tensor, epochs: int = 20, batch: int = 512,
        lr: float = 1e-3, mirror: bool = True, seed: int = 0) -> dict:
    """Train ``actor`` on (obs (N, D), teacher class indices (N, 4)): cross-entropy summed over the
    heads, Adam. The observation normaliser is refitted on the data first. Returns the final loss and
    per-head accuracy on the data (arg-max)."""
    if mirror:
        obs = torch.cat([obs, mirror_observations(obs)])
        actions = torch.cat([actions, mirror_actions(actions)])
    n = obs.shape[0]
    if actor.obs_normalization:  # fresh statistics of everything gathered so far
        actor.obs_normalizer = EmpiricalNormalization(actor.obs_dim)
        actor.train()
        for i in range(0, n, 4096):
            actor.update_normalization(TensorDict({"policy": obs[i:i + 4096]}, batch_size=[min(4096, n - i)]))
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(actor.mlp.parameters(), lr=lr)
    actor.train()
    loss_v = float("nan")
    for _ in range(epochs):
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for i in range(0, n, batch):
            idx = perm[i:i + batch]
            td = TensorDict({"policy": obs[idx]}, batch_size=[len(idx)])
            actor.distribution.update(actor.mlp(actor.get_latent(td)))
            loss = -actor.distribution.log_prob(actions[idx]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        loss_v = total / n
    pred = torch.cat([_argmax(actor, obs[i:i + 4096]) for i in range(0, n, 4096)])
    acc = (pred == actions).float().mean(0).tolist()
    return {"loss": loss_v, "accuracy": dict(zip(("dx", "dy", "dtheta", "grasp"), acc)), "samples": n}


def save_checkpoint(path: Path, actor: ArctanMLPModel, critic: ArctanMLPModel, round_: int, infos: dict) -> None:
    """A checkpoint in :mod:`geodem_rl.train`'s format (no optimiser state; ``iter`` = the round)."""
    torch.save({"actor_state_dict": actor.state_dict(), "critic_state_dict": critic.state_dict(), "iter": round_,
                "infos": {"obs_dim": actor.obs_dim, "actor_cfg": actor_cfg(), "phase": "tabletop",
                          "preset": "distilled", **infos}}, path)


def distill(env, rounds: int, steps_per_round: int, run_dir: Path, beta0: float = 1.0, beta_decay: float = 0.5,
            epochs: int = 20, seed: int = 0, log=print) -> Path:
    """DAgger rounds on ``env`` with the oracle as teacher; writes ``run_dir/model_<round>.pt`` and
    ``run_dir/distill.json`` (per-round stats); returns the last checkpoint."""
    from tqdm import tqdm

    from .baselines import Oracle

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    run_dir.mkdir(parents=True, exist_ok=True)
    teacher = Oracle(env)
    teacher.reset(torch.ones(env.num_envs, dtype=torch.bool))
    critic_dim = env.get_observations()["critic"].shape[1]
    actor, critic = make_models(env.num_obs, critic_dim)
    xs, ys, history, path = [], [], [], None
    t0 = time.time()
    for r in range(rounds):
        beta = 1.0 if r == 0 else beta0 * beta_decay ** r
        with tqdm(total=steps_per_round, desc=f"round {r} (beta {beta:.2f})", unit="step") as bar:
            x, y, stats = collect(env, teacher, steps_per_round, actor if r else None, beta, rng, bar)
        xs.append(x)
        ys.append(y)
        fitted = fit(actor, torch.cat(xs), torch.cat(ys), epochs=epochs, seed=seed + r)
        path = run_dir / f"model_{r}.pt"
        entry = {"round": r, "beta": beta, **stats, **fitted, "wall_s": round(time.time() - t0, 1)}
        save_checkpoint(path, actor, critic, r, {"distill_round": r})
        history.append(entry)
        (run_dir / "distill.json").write_text(json.dumps(history, indent=2) + "\n")
        rate = stats["successes"] / max(stats["episodes"], 1)
        log(f"round {r}: beta {beta:.2f}, {stats['episodes']} episodes ({rate:.2f} success while collecting), "
            f"{fitted['samples']} samples, loss {fitted['loss']:.3f}, accuracy "
            + " ".join(f"{k} {v:.2f}" for k, v in fitted["accuracy"].items()) + f" -> {path}")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Distil the privileged oracle into the touch-only actor (DAgger).")
    ap.add_argument("--objects", default="train", help="train, unseen, all or NAME[,NAME...]")
    ap.add_argument("--mode", choices=["tabletop", "granular"], default="tabletop")
    ap.add_argument("--physics", choices=["paper", "fast"], default="fast")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=4, help="DAgger rounds (round 0: behaviour cloning)")
    ap.add_argument("--steps-per-round", type=int, default=40, help="env steps of every env per round")
    ap.add_argument("--beta", type=float, default=1.0, help="teacher share of round 1 (halved each round after)")
    ap.add_argument("--epochs", type=int, default=20, help="passes over the gathered data after each round")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--run-dir", default="runs/distill")
    args = ap.parse_args(argv)
    try:
        for name in ("num_envs", "rounds", "steps_per_round", "epochs"):
            if getattr(args, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} = {getattr(args, name)} is out of range: allowed >= 1")
        if not 0.0 <= args.beta <= 1.0:
            raise ValueError(f"--beta = {args.beta} is out of range: allowed [0, 1]")
        import geodem

        from .config import TaskConfig, parse_objects
        from .env import RetrievalEnv

        geodem.init()
        env = RetrievalEnv(TaskConfig(mode=args.mode, objects=parse_objects(args.objects), num_envs=args.num_envs,
                                      seed=args.seed, physics=args.physics), progress=True)
        last = distill(env, args.rounds, args.steps_per_round, Path(args.run_dir), beta0=args.beta,
                       epochs=args.epochs, seed=args.seed)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"latest checkpoint: {last}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
