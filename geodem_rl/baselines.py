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

__all__ = ["A2G", "Oracle", "make_baseline"]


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


class Oracle:
    """A privileged scripted policy: the ceiling of planning on the task as simulated, not a
    method of the paper. It reads the object's true clump (the policy's observation is ignored),
    plans once per episode and then executes, re-reading the object only between its stages (and
    waiting, a step at a time, until it moves slower than ``settled_m_s``, at most ``max_wait``
    steps per episode):

    1. the turn: the smallest (multiples of the task's dθ, up to ±90°) after which the object's
       extent across the closing axis leaves ``margin_m`` on each side of the open fingers (the
       narrowest if none does); before turning it backs off until no clump sphere lies within the
       fingers' swept circle;
    2. centring: it backs off until the object lies wholly ahead of the finger line, then moves
       across until the slice of the object that the fingers close on (at its centre, ± a finger
       radius) is centred between them;
    3. it advances until the object's centre lies on the finger line, then grasps.

    Each move goes to a target position by the task's 1 cm steps (per world axis, as the action
    space allows). ``env``: a :class:`~geodem_rl.env.RetrievalEnv`."""

    PLAN, BACK_TURN, TURN, BACK_CENTRE, ACROSS, FORWARD = range(6)
    GRASP = -1
    MAX_BACK_OFF_STEPS = 30

    def __init__(self, env, margin_m: float = 0.005, settled_m_s: float = 0.01, max_wait: int = 30):
        self.env = env
        self.settled_m_s, self.max_wait = settled_m_s, max_wait
        self.waited = np.zeros(env.num_envs, dtype=np.int64)
        g = env.scene.config.gripper
        self.half_opening, self.rf = 0.5 * g.max_opening_m, g.finger_radius_m
        self.rc = env.scene.config.objects.sphere_radius_m
        self.step_m, self.step_rad = env.cfg.step_m, env.cfg.step_rad
        self.margin = margin_m
        quarter = int(round(0.5 * math.pi / self.step_rad))  # turn steps in 90°
        self.turns = np.arange(-quarter, quarter + 1)
        self.stage = np.zeros(env.num_envs, dtype=np.int64)
        self.target = np.zeros((env.num_envs, 2))  # world position of the current move, m
        self.turn_left = np.zeros(env.num_envs, dtype=np.int64)
        self.across = np.zeros(env.num_envs)  # planned move across the closing axis, m

    def reset(self, done) -> None:
        """Start over in the envs where ``done`` (bool (E,)) is true."""
        d = np.asarray(torch.as_tensor(done).cpu(), dtype=bool)
        self.stage[d], self.waited[d] = self.PLAN, 0

    def _turn(self, pts: np.ndarray) -> int:
        """Turn steps (signed) after which the clump (gripper frame, (n, 2) m) fits between the
        open fingers."""
        free = 2.0 * (self.half_opening - self.rf - self.margin)
        widths = []
        for k in self.turns:  # turning the gripper by +a turns the object by −a in its frame
            a = -k * self.step_rad
            v = math.sin(a) * pts[:, 0] + math.cos(a) * pts[:, 1]
            widths.append(v.max() - v.min() + 2.0 * self.rc)
        widths = np.array(widths)
        fits = widths <= free
        if fits.any():
            return int(self.turns[fits][np.argmin(np.abs(self.turns[fits]))])
        return int(self.turns[np.argmin(widths)])

    def _back_off(self, clear) -> float:
        """The smallest whole number of steps (as a distance, m) to back off for which ``clear(d)``
        holds (d: how far the object then lies further ahead, m); at most ``MAX_BACK_OFF_STEPS``."""
        for k in range(self.MAX_BACK_OFF_STEPS):
            if clear(k * self.step_m):
                return k * self.step_m
        return self.MAX_BACK_OFF_STEPS * self.step_m

    def _next_stage(self, e: int, pos: np.ndarray, yaw: float, centre: np.ndarray, pts: np.ndarray) -> None:
        """Plan env e's stage after the one that just ended (state read now)."""
        fwd, left = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
        st = self.stage[e]
        if st == self.PLAN:
            self.turn_left[e] = self._turn(pts)
            if self.turn_left[e]:
                reach = self.half_opening + self.rf + self.rc + self.margin  # the fingers' swept circle
                d = self._back_off(lambda d: np.hypot(pts[:, 0] + d, pts[:, 1]).min() > reach)
                self.stage[e], self.target[e] = self.BACK_TURN, pos - d * fwd
                return
            st = self.TURN
        if st in (self.BACK_TURN, self.TURN):
            if self.turn_left[e]:
                self.stage[e] = self.TURN
                return
            band = np.abs(pts[:, 0] - centre[0]) <= self.rf + self.rc  # what the fingers close on
            v_mid = 0.5 * (pts[band, 1].min() + pts[band, 1].max()) if band.any() else centre[1]
            self.across[e] = v_mid
            d = 0.0
            if abs(v_mid) > 0.5 * self.step_m:
                d = self._back_off(lambda d: pts[:, 0].min() + d - self.rc > self.rf + self.margin)
            self.stage[e], self.target[e] = self.BACK_CENTRE, pos - d * fwd
            return
        if st == self.BACK_CENTRE:
            self.stage[e], self.target[e] = self.ACROSS, pos + self.across[e] * left
            return
        if st == self.ACROSS:
            self.stage[e], self.target[e] = self.FORWARD, pos + centre[0] * fwd
            return
        self.stage[e] = self.GRASP  # FORWARD done

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        """Actions (E, 4) as class indices (floats); ``obs`` is not read."""
        env = self.env
        ob, gs = env.scene.object_state(), env.scene.gripper_state()
        out = np.zeros((env.num_envs, 4))
        half = 0.5 * self.step_m
        for e in range(env.num_envs):
            pos, yaw = gs["pos"][e, :2].astype(np.float64), float(gs["yaw"][e])
            for _ in range(6):  # stages that end at once (nothing to move) hand on in the same step
                if self.stage[e] == self.TURN and self.turn_left[e]:
                    step = int(np.sign(self.turn_left[e]))
                    self.turn_left[e] -= step
                    out[e] = (1, 1, step + 1, 0)
                    break
                err = self.target[e] - pos
                move = np.where(np.abs(err) > half, np.sign(err), 0.0)
                if self.stage[e] not in (self.PLAN, self.TURN) and move.any():
                    out[e] = (move[0] + 1, move[1] + 1, 1, 0)
                    break
                if self.stage[e] == self.GRASP:
                    out[e] = (1, 1, 1, 1)
                    break
                centre, vel, pts = env.object_in_gripper_frame(e, ob, gs)
                if np.linalg.norm(vel) > self.settled_m_s and self.waited[e] < self.max_wait:
                    self.waited[e] += 1  # plan on an object at rest: wait a step
                    out[e] = (1, 1, 1, 0)
                    break
                self._next_stage(e, pos, yaw, centre, pts)
            else:
                out[e] = (1, 1, 1, 1)
        return torch.from_numpy(out).float()


def make_baseline(name: str, env) -> A2G | Oracle:
    """``a2g``, ``a2g-push`` or ``oracle`` for a :class:`~geodem_rl.env.RetrievalEnv`."""
    if name == "a2g":
        return A2G.for_env(env, push_contacts=1)
    if name == "a2g-push":
        return A2G.for_env(env, push_contacts=5)
    if name == "oracle":
        return Oracle(env)
    raise ValueError(f"method = {name!r} is out of range: allowed a2g, a2g-push or oracle")
