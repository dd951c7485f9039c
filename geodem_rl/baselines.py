"""The paper's heuristic baselines as policies over the task's observations.

A2G (align-to-grasp): at the first pushing contact, rotate so that the closing axis lies along the
contact force, then grasp. A2G-push: the same, but only once the same finger has felt a pushing
contact on five consecutive steps (until then it keeps pushing forward).

Where the paper is silent we chose, keeping it simple:
- The contact is the newest observation entry; if both fingers feel one, the larger force wins.
- The object's centre is estimated 3 cm behind the contact point, against the contact force
  (``object_depth_m``); the gripper also translates there, in 1 cm steps per axis, while it rotates
  in 15° steps (both in the same actions), then grasps. Without the translation the object, which
  lies ahead of one finger, would never be between the fingers.
- The plan is made once, at the triggering contact, and executed open loop; the gripper's pose is
  dead-reckoned from the policy's own actions (the episode start is the origin of its frame).
- Before any contact it pushes forward (+1 cm along x).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .sensing import ENTRY

__all__ = ["A2G", "make_baseline"]


class A2G:
    """A2G for ``num_envs`` envs. ``opening_m`` and ``finger_length_m``: the gripper geometry (fully
    open finger-centre distance, finger length below the palm), both m. ``push_contacts``: consecutive
    contacts on one finger before aligning (1: A2G, 5: A2G-push)."""

    def __init__(self, num_envs: int, opening_m: float, finger_length_m: float, push_contacts: int = 1,
                 object_depth_m: float = 0.03, step_m: float = 0.01, step_rad: float = math.radians(15.0)):
        self.n = num_envs
        self.opening, self.length = opening_m, finger_length_m
        self.push_contacts, self.depth = push_contacts, object_depth_m
        self.step_m, self.step_rad = step_m, step_rad
        self.pose = np.zeros((num_envs, 3))  # x, y, yaw since the policy took over (m, m, rad)
        self.streak = np.zeros((num_envs, 2), dtype=np.int64)
        self.plan = np.full((num_envs, 3), np.nan)  # remaining dx, dy (m) and rotation steps

    @classmethod
    def for_env(cls, env, push_contacts: int = 1) -> "A2G":
        g = env.scene.config.gripper
        return cls(env.num_envs, g.max_opening_m, g.finger_length_m, push_contacts, step_m=env.cfg.step_m,
                   step_rad=env.cfg.step_rad)

    def reset(self, done) -> None:
        """Forget the envs where ``done`` (bool (E,)) is true: their next observation starts an episode."""
        d = np.asarray(torch.as_tensor(done).cpu(), dtype=bool)
        self.pose[d] = 0.0
        self.streak[d] = 0
        self.plan[d] = np.nan

    def _contact_in_gripper(self, entry: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Finger k's contact point (m) and force direction, planar, in the gripper frame."""
        sign = 1.0 if k == 0 else -1.0
        p, f = entry[6 * k: 6 * k + 3], entry[6 * k + 3: 6 * k + 6]
        point = np.array([-sign * p[1], sign * 0.5 * self.opening - sign * p[0]])
        force = np.array([-sign * f[1], -sign * f[0]])
        return point, force / max(np.linalg.norm(force), 1e-9)

    def _make_plan(self, e: int, entry: np.ndarray, k: int) -> None:
        point, u = self._contact_in_gripper(entry, k)
        centre = point - self.depth * u  # into the object, against the force on the finger
        x, y, yaw = self.pose[e]
        c, s = math.cos(yaw), math.sin(yaw)
        target = np.array([x + c * centre[0] - s * centre[1], y + s * centre[0] + c * centre[1]])
        u_world = math.atan2(s * u[0] + c * u[1], c * u[0] - s * u[1])
        turn = (u_world - math.pi / 2 - yaw + math.pi / 2) % math.pi - math.pi / 2  # closing axis ∥ u, nearest
        self.plan[e] = (target[0] - x, target[1] - y, round(turn / self.step_rad))

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        """Actions (E, 4) as class indices (floats) for observations (E, h·16)."""
        o = obs.detach().cpu().numpy().astype(np.float64)
        out = np.zeros((self.n, 4))
        for e in range(self.n):
            entry = o[e, :ENTRY]
            mags = [np.linalg.norm(entry[6 * k + 3: 6 * k + 6]) for k in (0, 1)]
            touching = [m > 0 for m in mags]
            if np.isnan(self.plan[e, 0]):
                self.streak[e] = [self.streak[e, k] + 1 if touching[k] else 0 for k in (0, 1)]
                best = int(np.argmax(mags))
                if touching[best] and self.streak[e, best] >= self.push_contacts:
                    self._make_plan(e, entry, best)
            if np.isnan(self.plan[e, 0]):
                step = np.array([1.0, 0.0, 0.0, 0.0])  # push forward
            else:
                dx, dy, rot = self.plan[e]
                sx = np.sign(dx) if abs(dx) > 0.5 * self.step_m else 0.0
                sy = np.sign(dy) if abs(dy) > 0.5 * self.step_m else 0.0
                sr = np.sign(rot)
                if sx == sy == sr == 0:
                    out[e] = (1, 1, 1, 1)  # aligned and centred: grasp
                    continue
                self.plan[e] = (dx - sx * self.step_m, dy - sy * self.step_m, rot - sr)
                step = np.array([sx, sy, sr, 0.0])
            self.pose[e] += (step[0] * self.step_m, step[1] * self.step_m, step[2] * self.step_rad)
            out[e] = step + (1.0, 1.0, 1.0, 0.0)
        return torch.from_numpy(out).float()


def make_baseline(name: str, env) -> A2G:
    """``a2g`` or ``a2g-push`` for a :class:`~geodem_rl.env.RetrievalEnv`."""
    if name == "a2g":
        return A2G.for_env(env, push_contacts=1)
    if name == "a2g-push":
        return A2G.for_env(env, push_contacts=5)
    raise ValueError(f"method = {name!r} is out of range: allowed a2g or a2g-push")
