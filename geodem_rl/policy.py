"""The GEOTACT policy for rsl-rl-lib: a multi-categorical action distribution and arctan MLPs.

- :class:`MultiCategorical` — independent categorical heads over the task's action classes
  ``nvec = (3, 3, 3, 2)`` ([dx, dy, dθ, G]); the MLP outputs ``sum(nvec) = 11`` logits. Actions are
  class indices stored as floats (rsl-rl's storage is float32); log-prob, entropy and KL are summed
  over the four heads, shape (B,).
- :class:`ArctanMLPModel` — rsl-rl's ``MLPModel`` with every hidden activation replaced by arctan
  (rsl-rl resolves activations by name only and has no arctan). State-dict keys are unchanged.
- "5-layer MLP" (the paper) is read as five linear layers: four hidden layers of 256 units and the
  output layer, ``hidden_dims = (256, 256, 256, 256)``, for the actor and for the critic.
- :func:`mirror_augment` — rsl-rl's symmetry function (data augmentation): the task's mirror image
  about the gripper's start line (world y → −y), which swaps the fingers, flips dy and dθ.
- :func:`load_policy` — a deterministic (arg-max) policy from a ``model_<iter>.pt`` written by
  :mod:`geodem_rl.train`, callable on observations (E, 160) → actions (E, 4).
- :func:`export_policy` — the weights of a checkpoint without its optimiser state (a third of the
  file), small enough to commit: ``python -m geodem_rl.policy export SRC DST``. The export evaluates
  (``evaluate --method checkpoint``) and fine-tunes (``train --init-from``) like its source; it does
  not ``--resume`` (no optimiser state).
"""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.models import MLPModel
from rsl_rl.modules.distribution import Distribution

from .sensing import ACTION_NVEC, ENTRY, ENTRY_MIRROR, PRIVILEGED, PRIVILEGED_MIRROR

NVEC = ACTION_NVEC  # the policy's action heads: one categorical per action element (geodem_rl.sensing)
HIDDEN_DIMS = (256, 256, 256, 256)  # + the output layer = 5 linear layers
GRASP_PROB = 0.1  # initial probability of G = 1 per step (an untrained policy pushes ~10 steps first)

__all__ = ["NVEC", "HIDDEN_DIMS", "MultiCategorical", "ArctanMLPModel", "Arctan", "actor_cfg", "critic_cfg",
           "mirror_observations", "mirror_actions", "mirror_augment", "build_model", "load_policy", "export_policy",
           "actor_digest"]


class Arctan(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.atan(x)


def _split(logits: torch.Tensor, nvec) -> list[torch.Tensor]:
    return list(torch.split(logits, list(nvec), dim=-1))


def _log_softmax_heads(logits: torch.Tensor, nvec) -> list[torch.Tensor]:
    return [torch.log_softmax(h, dim=-1) for h in _split(logits, nvec)]


class _ArgmaxHeads(nn.Module):
    """Export-friendly deterministic output: the arg-max class of each head, as floats."""

    def __init__(self, nvec):
        super().__init__()
        self.nvec = [int(n) for n in nvec]

    def forward(self, logits: torch.Tensor) -> torch.Tensor:
        out = [torch.argmax(h, dim=-1) for h in torch.split(logits, self.nvec, dim=-1)]
        return torch.stack(out, dim=-1).to(logits.dtype)


class MultiCategorical(Distribution):
    """Independent categorical distributions over ``nvec`` classes (one head per action dimension)."""

    def __init__(self, output_dim: int, nvec=NVEC, last_class_prob: float | None = None) -> None:
        super().__init__(output_dim)
        self.nvec = tuple(int(n) for n in nvec)
        if len(self.nvec) != output_dim or min(self.nvec) < 1:
            raise ValueError(f"nvec = {list(self.nvec)} must have {output_dim} entries >= 1 (one per action dimension)")
        if last_class_prob is not None and not 0.0 < last_class_prob < 1.0:
            raise ValueError(f"last_class_prob = {last_class_prob} is out of range: allowed (0, 1) or None")
        self.last_class_prob = last_class_prob
        self._logp: list[torch.Tensor] | None = None  # per head (B, n_k), normalised log-probabilities
        self._logits: torch.Tensor | None = None

    def update(self, mlp_output: torch.Tensor) -> None:
        self._logits = mlp_output
        self._logp = _log_softmax_heads(mlp_output, self.nvec)

    def sample(self) -> torch.Tensor:
        picks = [torch.multinomial(lp.exp().reshape(-1, lp.shape[-1]), 1).reshape(lp.shape[:-1]) for lp in self._logp]
        return torch.stack(picks, dim=-1).to(self._logits.dtype)

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        return _ArgmaxHeads(self.nvec)(mlp_output)

    def as_deterministic_output_module(self) -> nn.Module:
        return _ArgmaxHeads(self.nvec)

    @property
    def input_dim(self) -> int:
        return sum(self.nvec)

    def _moments(self) -> tuple[torch.Tensor, torch.Tensor]:
        means, stds = [], []
        for lp in self._logp:
            p = lp.exp()
            k = torch.arange(lp.shape[-1], dtype=p.dtype, device=p.device)
            m = (p * k).sum(-1)
            means.append(m)
            stds.append(((p * (k - m.unsqueeze(-1)) ** 2).sum(-1)).clamp_min(0).sqrt())
        return torch.stack(means, -1), torch.stack(stds, -1)

    @property
    def mean(self) -> torch.Tensor:
        """Expected class index of each head, (B, 4)."""
        return self._moments()[0]

    @property
    def std(self) -> torch.Tensor:
        """Standard deviation of each head's class index, (B, 4) (what rsl-rl logs as the action std)."""
        return self._moments()[1]

    @property
    def entropy(self) -> torch.Tensor:
        return sum(-(lp.exp() * lp).sum(-1) for lp in self._logp)

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        return (self._logits,)

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        idx = outputs.long()
        return sum(lp.gather(-1, idx[..., k : k + 1]).squeeze(-1) for k, lp in enumerate(self._logp))

    def kl_divergence(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        old = _log_softmax_heads(old_params[0], self.nvec)
        new = _log_softmax_heads(new_params[0], self.nvec)
        return sum((o.exp() * (o - n)).sum(-1) for o, n in zip(old, new))

    def init_mlp_weights(self, mlp: nn.Module) -> None:
        """Small output weights (a near-uniform start); with ``last_class_prob`` the last head's
        last class starts at that probability (the grasp: G = 1 ends the episode, so an untrained
        policy that grasped every other step would never explore pushing)."""
        last = [m for m in mlp if isinstance(m, nn.Linear)][-1]
        nn.init.orthogonal_(last.weight, gain=0.01)
        nn.init.zeros_(last.bias)
        if self.last_class_prob is not None:
            n = self.nvec[-1]
            p = self.last_class_prob
            with torch.no_grad():  # the other classes share 1 - p
                last.bias[-1] = float(torch.log(torch.tensor(p * (n - 1) / (1.0 - p))))


class ArctanMLPModel(MLPModel):
    """rsl-rl's MLPModel with arctan activations (hidden layers only; the output layer stays linear)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs["activation"] = "identity"  # placeholder, replaced below
        super().__init__(*args, **kwargs)
        # rsl-rl's MLP reuses one activation instance (named_children() would list it once)
        for name, module in list(self.mlp._modules.items()):
            if isinstance(module, nn.Identity):
                self.mlp._modules[name] = Arctan()


def actor_cfg(obs_normalization: bool = True) -> dict:
    return {"class_name": "geodem_rl.policy:ArctanMLPModel", "hidden_dims": list(HIDDEN_DIMS),
            "obs_normalization": obs_normalization,
            "distribution_cfg": {"class_name": "geodem_rl.policy:MultiCategorical", "nvec": list(NVEC),
                                 "last_class_prob": GRASP_PROB}}


def critic_cfg(obs_normalization: bool = True) -> dict:
    return {"class_name": "geodem_rl.policy:ArctanMLPModel", "hidden_dims": list(HIDDEN_DIMS),
            "obs_normalization": obs_normalization}


def mirror_observations(obs: torch.Tensor) -> torch.Tensor:
    """Mirrored observations (B, h·16), or a privileged critic's (B, h·16 + len(PRIVILEGED))
    (layout and the mirror of each value: :mod:`geodem_rl.sensing`, ``ENTRY_MIRROR`` and
    ``PRIVILEGED_MIRROR``)."""
    n_priv = len(PRIVILEGED) if obs.shape[1] % ENTRY == len(PRIVILEGED) else 0
    if obs.shape[1] % ENTRY != n_priv:
        raise ValueError(f"observations have {obs.shape[1]} columns: allowed h·{ENTRY} "
                         f"(+ {len(PRIVILEGED)} privileged)")
    src, sign = zip(*ENTRY_MIRROR)
    width = obs.shape[1] - n_priv
    entries = obs[:, :width].reshape(obs.shape[0], -1, ENTRY)
    out = (entries[..., src] * torch.tensor(sign, dtype=obs.dtype)).reshape(obs.shape[0], width)
    if n_priv:
        p_src, p_sign = zip(*PRIVILEGED_MIRROR)
        out = torch.cat([out, obs[:, width:][:, p_src] * torch.tensor(p_sign, dtype=obs.dtype)], dim=1)
    return out


def mirror_actions(actions: torch.Tensor) -> torch.Tensor:
    """Mirrored actions (B, 4) as class indices: dy and dθ classes k → 2 − k; dx and G unchanged."""
    out = actions.clone()
    out[:, 1:3] = 2.0 - actions[:, 1:3]
    return out


def mirror_augment(env=None, obs=None, actions=None):
    """rsl-rl-lib symmetry function: each batch followed by its mirror image (observation groups of a
    TensorDict alike; None stays None)."""
    if obs is not None:
        from tensordict import TensorDict

        mirrored = TensorDict({k: mirror_observations(v) for k, v in obs.items()}, batch_size=obs.batch_size)
        obs = torch.cat([obs, mirrored], dim=0)
    if actions is not None:
        actions = torch.cat([actions, mirror_actions(actions)], dim=0)
    return obs, actions


def build_model(cfg: dict, obs_dim: int, role: str = "actor") -> ArctanMLPModel:
    """A fresh model from a :mod:`geodem_rl.train` model config (:func:`actor_cfg` / :func:`critic_cfg`)
    for observations of ``obs_dim`` floats: ``actor`` outputs the action heads, ``critic`` the value."""
    from tensordict import TensorDict

    cfg = dict(cfg)
    cfg.pop("class_name", None)
    group = "policy" if role == "actor" else "critic"
    dummy = TensorDict({group: torch.zeros(1, obs_dim)}, batch_size=[1])
    return ArctanMLPModel(dummy, {role: [group]}, role, len(NVEC) if role == "actor" else 1, **cfg)


class _Deterministic:
    """Arg-max actions of a trained actor: callable on observations (E, D) → actions (E, 4)."""

    def __init__(self, actor: ArctanMLPModel, name: str = "checkpoint"):
        self.actor = actor.eval()
        self.name = name  # the training preset, for tables

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        from tensordict import TensorDict

        with torch.no_grad():
            return self.actor(TensorDict({"policy": obs}, batch_size=[obs.shape[0]]))


def _read_checkpoint(path: str) -> dict:
    """A ``model_<iter>.pt`` of :mod:`geodem_rl.train` (or its export), read on the CPU and checked."""
    from pathlib import Path

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"checkpoint {path} does not exist: allowed a model_<iter>.pt written by geodem_rl.train")
    saved = torch.load(p, map_location="cpu", weights_only=False)
    if "actor_state_dict" not in saved or "obs_dim" not in (saved.get("infos") or {}):
        raise ValueError(f"checkpoint {path} is not a geodem_rl.train checkpoint (no actor state or obs_dim)")
    return saved


def _actor(saved: dict) -> ArctanMLPModel:
    """The actor of a checkpoint read by :func:`_read_checkpoint`, with its weights loaded."""
    infos = saved["infos"]
    actor = build_model(infos.get("actor_cfg") or actor_cfg(), int(infos["obs_dim"]))
    actor.load_state_dict(saved["actor_state_dict"])
    return actor


def load_policy(path: str, env=None) -> _Deterministic:
    """The deterministic policy of a checkpoint written by :mod:`geodem_rl.train` (``model_<iter>.pt``)."""
    saved = _read_checkpoint(path)
    infos = saved["infos"]
    obs_dim = int(infos["obs_dim"])
    if env is not None and getattr(env, "num_obs", obs_dim) != obs_dim:
        raise ValueError(f"checkpoint {path} expects {obs_dim} observations; the env gives {env.num_obs}")
    return _Deterministic(_actor(saved), str(infos.get("preset") or "checkpoint"))


def actor_digest(path: str) -> str:
    """The first 16 hex digits of a SHA-256 over the actor's weights (observation normaliser included)
    in a checkpoint or its export: the same for both, whatever optimiser state the file carries."""
    import hashlib

    h = hashlib.sha256()
    for key, t in sorted(_read_checkpoint(path)["actor_state_dict"].items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{key}:{t.dtype}:{tuple(t.shape)}".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:16]


def export_policy(src: str, dst: str) -> dict:
    """Write ``src``'s actor and critic weights, iteration and infos to ``dst``, without the
    optimiser state; returns the infos written (with ``exported_from``, the source's file name)."""
    from pathlib import Path

    saved = _read_checkpoint(src)
    _actor(saved)  # the actor weights load, as evaluate will load them
    infos = dict(saved["infos"], exported_from=Path(src).name)
    out = {k: saved[k] for k in ("actor_state_dict", "critic_state_dict", "iter") if k in saved}
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    torch.save(dict(out, infos=infos), dst)
    return infos


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Policy files: export a checkpoint's weights without its optimiser state.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    ex = sub.add_parser("export", help="SRC (a model_<iter>.pt of geodem_rl.train) -> DST, weights only")
    ex.add_argument("src")
    ex.add_argument("dst")
    args = ap.parse_args(argv)
    try:
        infos = export_policy(args.src, args.dst)
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    print(f"wrote {args.dst} ({infos.get('preset')}, {infos.get('env_steps')} env steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
