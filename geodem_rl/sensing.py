"""From the engine's tactile readout to the policy's observation: noise, the pushing-contact filter
and the history buffer (torch, leading env dimension).

One observation entry (``ENTRY`` = 16 floats) per action step:
``[p_left (3, m), f_left (3, N), p_right (3, m), f_right (3, N), a_prev (4)]`` — p and f in each
finger's frame (origin at the centre of the finger base, z along the finger towards the tip, x along
the closing axis towards the other finger), zeros for a finger without a pushing contact; a_prev is
the action that led to this reading as signed steps (dx, dy, dθ ∈ {−1, 0, 1}, G ∈ {0, 1}). The
observation is the last h entries, newest first: ``obs[:, k*16:(k+1)*16]`` is the entry of k steps ago
(h = 10 by default: "the last 10 steps" reading of the paper), 160 floats in all; entries before the
episode's first are zeros.

The critic may also see the true state (``TaskConfig.privileged_critic``; the policy never does):
``PRIVILEGED`` floats appended to its copy of the observation, in the gripper frame (x forward, y
towards finger 0): the object's centre of mass (u, v) and height z (m), its planar velocity (m/s),
the extent of its clump across the fingers (v_min, v_max) and along x (u_min, u_max) (m, sphere
radius included), and half the clear gap between the fingers (m).
"""

from __future__ import annotations

import torch

__all__ = ["ACTION_NVEC", "ENTRY", "ENTRY_MIRROR", "PRIVILEGED", "PRIVILEGED_MIRROR", "filter_contacts",
           "make_entry", "History"]

# the action: class indices [dx, dy, dθ, G] (geodem_rl.env), each with this many classes
ACTION_NVEC = (3, 3, 3, 2)
ENTRY = 16

# Each value of an observation entry and of the privileged state in the mirror image about the
# vertical plane through the gripper's start line (world y → −y; geodem_rl.policy.mirror_observations):
# (the index it comes from, its sign). The left finger becomes the right one, and a vector with
# finger-frame components (a, b, c) on one finger has (a, −b, c) on the other (each frame's x points
# at the other finger and z along the finger; y = z × x flips under a reflection); of the previous
# action dy and dθ flip. In the privileged state v → −v, so the extent across the fingers
# (v_min, v_max) becomes (−v_max, −v_min); u, z and the gap are unchanged.
ENTRY_MIRROR = tuple(zip(list(range(6, 12)) + list(range(0, 6)) + [12, 13, 14, 15],
                         [1.0, -1.0, 1.0] * 4 + [1.0, -1.0, -1.0, 1.0]))
_PRIVILEGED = {"u": ("u", 1.0), "v": ("v", -1.0), "z": ("z", 1.0), "vel_u": ("vel_u", 1.0), "vel_v": ("vel_v", -1.0),
               "v_min": ("v_max", -1.0), "v_max": ("v_min", -1.0), "u_min": ("u_min", 1.0),
               "u_max": ("u_max", 1.0), "half_gap": ("half_gap", 1.0)}
PRIVILEGED = tuple(_PRIVILEGED)
PRIVILEGED_MIRROR = tuple((PRIVILEGED.index(src), sign) for src, sign in _PRIVILEGED.values())


def filter_contacts(point: torch.Tensor, force: torch.Tensor, net: torch.Tensor, threshold_n: float,
                    mode: str = "grouped", location_noise_m: float = 0.0, force_noise_n: float = 0.0,
                    generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Filtered, noisy reading per finger: ``point``, ``force``, ``net`` are (E, 2, 3) (the largest
    grouped contact's point in m and force in N, the net force in N). ``grouped`` keeps (point,
    force) where |force| > threshold, ``net`` keeps (point, net) where |net| > threshold; then the
    kept readings get U[−w, w] noise on every element (location ``location_noise_m``, force
    ``force_noise_n``). A finger without a pushing contact reads exact zeros (the paper: "zeros when
    no (filtered) contact"), so noise never fakes a contact; it corrupts what a contact says.
    Returns (p, f), each (E, 2, 3). The generator draws the same numbers whatever is kept, and
    none when both widths are 0 (so the approach's exact readings leave the noise stream alone)."""
    f = force if mode == "grouped" else net
    keep = (torch.linalg.norm(f, dim=-1, keepdim=True) > threshold_n).to(point.dtype)
    if location_noise_m == 0 and force_noise_n == 0:  # exact readings draw nothing from the generator
        return point * keep, f * keep
    p_noise = (torch.rand(point.shape, generator=generator, dtype=point.dtype) * 2 - 1) * location_noise_m
    f_noise = (torch.rand(f.shape, generator=generator, dtype=f.dtype) * 2 - 1) * force_noise_n
    return (point + p_noise) * keep, (f + f_noise) * keep


def make_entry(p: torch.Tensor, f: torch.Tensor, action_steps: torch.Tensor) -> torch.Tensor:
    """One observation entry per env, (E, 16), from filtered (E, 2, 3) readings and (E, 4) actions."""
    return torch.cat([p[:, 0], f[:, 0], p[:, 1], f[:, 1], action_steps], dim=1)


class History:
    """The last ``h`` entries per env, newest first, flattened to (E, h·16)."""

    def __init__(self, num_envs: int, h: int):
        self.h = h
        self.buf = torch.zeros(num_envs, h, ENTRY)

    def push(self, env_ids: torch.Tensor, entry: torch.Tensor) -> None:
        """Append ``entry`` (len(env_ids), 16) as the newest entry of those envs."""
        self.buf[env_ids] = torch.cat([entry[:, None], self.buf[env_ids, :-1]], dim=1)

    def clear(self, env_ids: torch.Tensor) -> None:
        self.buf[env_ids] = 0.0

    def flat(self) -> torch.Tensor:
        return self.buf.reshape(self.buf.shape[0], -1).clone()

    @property
    def size(self) -> int:
        return self.h * ENTRY
