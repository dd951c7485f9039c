"""The paper's heuristic baselines as policies over the task's observations.

A2G (align-to-grasp): at the first pushing contact, rotate so that the closing axis lies along the
contact force, then grasp. A2G-push: the same, but only once the same finger has felt a pushing
contact on five consecutive steps (until then it keeps pushing forward).

Where the paper is silent we chose, keeping it simple:
- The contact is the newest observation entry; if both fingers feel one, the larger force wins.
- The rotation pivots about the touching finger (rotation steps about the gripper centre plus
  1 cm translation steps that keep that finger in place, as far as 1 cm per axis allows), in the
  direction that swings the other finger round in front of the object: the object, which lay ahead
  of the touching finger, ends up between the fingers with the closing axis along the force. Then
  the gripper closes. Large objects get in the way of the swinging finger (as in the paper).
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
                 step_m: float = 0.01, step_rad: float = math.radians(15.0)):
        self.n = num_envs
        self.opening, self.length = opening_m, finger_length_m
        self.push_contacts = push_contacts
        self.step_m, self.step_rad = step_m, step_rad
        self.pose = np.zeros((num_envs, 3))  # x, y, yaw since the policy took over (m, m, rad)
        self.streak = np.zeros((num_envs, 2), dtype=np.int64)
        self.plan = np.full((num_envs, 3), np.nan)  # [unused, unused, rotation steps left]; NaN: no plan
        self.pivot = np.zeros((num_envs, 2))  # the touching finger's centre when the plan was made, m
        self.start = np.zeros((num_envs, 3))  # pose when the plan was made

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

    def _force_direction(self, entry: np.ndarray, k: int) -> np.ndarray:
        """Finger k's contact force direction, planar, in the gripper frame (finger frame: x towards
        the other finger, y = z × x, z down the finger)."""
        sign = 1.0 if k == 0 else -1.0
        f = entry[6 * k + 3: 6 * k + 6]
        force = np.array([-sign * f[1], -sign * f[0]])
        return force / max(np.linalg.norm(force), 1e-9)

    def _make_plan(self, e: int, entry: np.ndarray, k: int) -> None:
        u = self._force_direction(entry, k)
        x, y, yaw = self.pose[e]
        c, s = math.cos(yaw), math.sin(yaw)
        u_world = math.atan2(s * u[0] + c * u[1], c * u[0] - s * u[1])
        # closing axis (yaw + 90°) onto the force line; the left finger (k = 0) turns counter-clockwise
        # by (0°, 180°), the right one clockwise, so that the other finger swings round in front
        turn = (u_world - math.pi / 2 - yaw) % math.pi
        if k == 1:
            turn -= math.pi
        steps = int(round(turn / self.step_rad))
        sign = 1.0 if k == 0 else -1.0
        pivot = np.array([x - s * sign * 0.5 * self.opening, y + c * sign * 0.5 * self.opening])
        self.pivot[e] = pivot
        self.start[e] = (x, y, yaw)
        self.plan[e] = (0.0, 0.0, steps)

    def _target(self, e: int, turned: float) -> np.ndarray:
        """Gripper centre that keeps the pivot finger in place after turning by ``turned`` rad."""
        x0, y0, _ = self.start[e]
        r = np.array([x0, y0]) - self.pivot[e]
        c, s = math.cos(turned), math.sin(turned)
        return self.pivot[e] + np.array([c * r[0] - s * r[1], s * r[0] + c * r[1]])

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
                rot = self.plan[e, 2]
                sr = np.sign(rot)
                turned = self.pose[e, 2] + sr * self.step_rad - self.start[e, 2]
                err = self._target(e, turned) - self.pose[e, :2]
                sx = np.sign(err[0]) if abs(err[0]) > 0.5 * self.step_m else 0.0
                sy = np.sign(err[1]) if abs(err[1]) > 0.5 * self.step_m else 0.0
                if sx == sy == sr == 0:
                    out[e] = (1, 1, 1, 1)  # aligned, the pivot finger back in place: grasp
                    continue
                self.plan[e, 2] = rot - sr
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
