"""The batched retrieval task as an rsl-rl-lib ``VecEnv`` (torch tensors, leading env dimension).

An episode (the paper's; docs/task.md): the object lies 10 cm ahead of the left or the
right finger (±2 cm lateral, random yaw); the gripper starts behind it facing +x, descends to the
working depth (granular ``paper`` physics; ``fast`` banks beds with the gripper already inserted;
on the table it starts at working depth, nothing is in the way), shakes (granular only: ±5 mm
along y, 3 cycles), then moves forward 1 cm per step until the first pushing contact — the policy
acts from there. An approach that travels 15 cm without one is a miss: the episode is re-drawn and
the miss counted (``extras["episode"]["approach_misses"]``).

Action (E, 4), class indices as floats: [dx, dy, dθ, G] with dx, dy ∈ {0, 1, 2} → {−1, 0, +1} cm
in the world frame of the episode start, dθ ∈ {0, 1, 2} → {−15°, 0, +15°} about the gripper's
vertical axis, G ∈ {0, 1}. G = 1 closes the gripper (until the force limit or closed), lifts it
0.15 m and judges success (the object rose ≥ 8 cm and lies between the fingers); the episode ends.
Every other action lasts at least the time of a 1 cm move (a no-op holds still for that long); a
move that would put a finger centre closer than 5 mm to a wall is dropped (rotation first, then
translation) — the workspace is the container. On the table (``tabletop``: the paper's open-air
tabletop, no walls) it is the table, the container's footprint widened by ``TABLE_MARGIN_M`` on
every side.

Observation: :mod:`geodem_rl.sensing` (160 floats for h = 10), read at the last substep of each
action step; the critic's copy ends with the privileged state where ``privileged_critic`` is set.
Reward (:mod:`geodem_rl.terms`): α (1/(d_t + 0.1) − 1/(d_{t−1} + 0.1)) + β [success], d the planar distance
between the gripper centre and the object's centre of mass (d_{−1}: at the end of the approach).
Finished envs (grasp or 100 steps; ``extras["time_outs"]`` marks the latter) reset themselves.
An env whose physics trips a guard ends its episode as a failure (``sim_errors``); the other envs'
moves, approaches and grasps of that step go on as if it were not there.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from geodem.errors import ConfigError, SimulationError
from geodem.layout import make_layout

from .approach_store import ApproachStore, approach_gripper, approach_key
from .config import TaskConfig, build_scene, default_task, validate_task
from .sensing import ACTION_NVEC, PRIVILEGED, History, filter_contacts, make_entry
from .terms import distance_reward, lifted_between_fingers

__all__ = ["RetrievalEnv", "ACTION_NVEC"]

_WALL_MARGIN_M = 0.005
_LIFT_CHUNKS = 6  # the lift is checked for a dropped object this often
TABLE_MARGIN_M = 0.15  # the table reaches this far beyond the container's footprint (no walls), m


class RetrievalEnv(VecEnv):
    """``cfg.num_envs`` retrieval episodes advanced together; see the module docstring.

    cfg: a :class:`TaskConfig` (keyword overrides are applied on top; None: :func:`default_task` of the
    overrides, the default scene of their mode). progress: show bank-building
    progress. Attributes follow rsl-rl-lib's ``VecEnv``; ``scene`` is the underlying geodem Scene.
    """

    def __init__(self, cfg: TaskConfig | None = None, progress: bool = True, **overrides):
        cfg = validate_task(replace(cfg, **overrides) if cfg is not None else default_task(**overrides))
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.num_actions = len(ACTION_NVEC)
        self.max_episode_length = cfg.max_episode_steps
        self.device = "cpu"
        self.scene = build_scene(cfg, progress=progress)
        g = self.scene.config.gripper
        self._g = g
        self._dt = self.scene.dt
        self._unit_substeps = int(math.ceil(cfg.step_m / g.travel_speed_m_s / self._dt - 1e-9))
        bed = self.scene.config.bed
        self._box = (bed.container_x_m, bed.container_y_m)
        # The workspace (x, y bounds, m): the container where it has walls, else the wider table
        margin = 0.0 if bed.walls else TABLE_MARGIN_M
        self._lo = np.array([-margin, -margin])
        self._hi = np.array([bed.container_x_m + margin, bed.container_y_m + margin])
        self._reseed(cfg.seed if cfg.draw_seed is None else cfg.draw_seed)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.history = History(self.num_envs, cfg.history)
        self.paused = torch.zeros(self.num_envs, dtype=torch.bool)
        self.prev_dist = torch.zeros(self.num_envs)
        self.misses = torch.zeros(self.num_envs)  # approach misses at each env's last reset
        self.total_misses = 0
        self.sim_errors_total = 0  # episodes ended by a tripped guard (see step)
        self.episodes_started = torch.zeros(self.num_envs, dtype=torch.long)
        self._bed_plan: list[list[int]] | None = None  # granular: planned bank beds per env (plan_beds)
        self.auto_reset = True  # finished envs start their next episode inside step() (rsl-rl's contract)
        self.on_episode_end = None  # optional callback(env_ids) before finished envs are reset (viewers)
        # granular: the state at the end of each bank bed's approach (None: that bed's approach
        # misses), taken the first time the bed is drawn on this machine (see _approach)
        self._approach_cache: ApproachStore | None = None
        if cfg.cache_approach and cfg.mode == "granular":
            sc = self.scene
            key = approach_key(sc.bank_key, sc.arch, approach_gripper(sc.config.gripper), cfg.layout, cfg.step_m,
                               cfg.threshold_n, cfg.force_filter)
            self._approach_cache = ApproachStore(key, persist=cfg.store_approach)
        self.approach_cache_hits = 0
        self._reset_envs(np.arange(self.num_envs))

    # ----------------------------------------------------------------------------------------------
    # VecEnv
    @property
    def num_obs(self) -> int:
        return self.history.size

    def get_observations(self) -> TensorDict:
        obs = self.history.flat()
        critic = torch.cat([obs, self.privileged_state()], dim=1) if self.cfg.privileged_critic else obs.clone()
        return TensorDict({"policy": obs, "critic": critic}, batch_size=[self.num_envs])

    def object_in_gripper_frame(self, e: int, ob: dict | None = None, gs: dict | None = None
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Env ``e``'s object in its gripper's frame (x forward, y towards finger 0, origin at the
        gripper centre), planar: its centre (2,) m, its velocity (2,) m/s and its clump sphere
        centres (n, 2) m (privileged: the policy never sees these). ``ob``, ``gs``: the scene's
        object and gripper states, if already read."""
        from geodem.shapes import quat_rotate

        sc = self.scene
        ob = sc.object_state() if ob is None else ob
        gs = sc.gripper_state() if gs is None else gs
        c, s = math.cos(float(gs["yaw"][e])), math.sin(float(gs["yaw"][e]))
        to_gripper = np.array([[c, s], [-s, c]])  # world (x, y) → gripper (forward, towards finger 0)
        rel = ob["x"][e, :2].astype(np.float64) - gs["pos"][e, :2]
        pts = (quat_rotate(ob["q"][e], sc.clump_local(sc.object_names[e]))[:, :2] + rel) @ to_gripper.T
        return to_gripper @ rel, to_gripper @ ob["v"][e, :2], pts

    def privileged_state(self) -> torch.Tensor:
        """The true state of every env, (E, len(PRIVILEGED)) (layout: :mod:`geodem_rl.sensing`)."""
        sc = self.scene
        ob, gs = sc.object_state(), sc.gripper_state()
        rc = sc.config.objects.sphere_radius_m
        out = np.zeros((self.num_envs, len(PRIVILEGED)))
        for e in range(self.num_envs):
            out[e, 0:2], out[e, 3:5], pts = self.object_in_gripper_frame(e, ob, gs)
            out[e, 2] = ob["x"][e, 2]
            out[e, 5:9] = (pts[:, 1].min() - rc, pts[:, 1].max() + rc, pts[:, 0].min() - rc, pts[:, 0].max() + rc)
            out[e, 9] = 0.5 * float(gs["opening"][e]) - self._g.finger_radius_m
        return torch.from_numpy(out).float()

    def reset(self) -> TensorDict:
        """Start a new episode in every env; returns the observations."""
        self._reset_envs(np.arange(self.num_envs))
        return self.get_observations()

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Apply one action per env (E, 4) (class indices, see the module docstring); returns
        (observations, rewards (E,), dones (E,), extras) with ``extras["time_outs"]`` (E,) and,
        when episodes ended, ``extras["episode"]``: success, length, grasp_attempted,
        approach_misses and sim_errors per finished episode (rsl-rl averages and logs them)."""
        a = self._check_actions(actions)
        active = ~self.paused
        grasp = active & (a[:, 3] == 1)
        move = active & ~grasp
        steps = a.to(torch.float32) - torch.tensor([1.0, 1.0, 1.0, 0.0])
        # Move, then grasp; an env whose physics trips a guard ends its episode as a failure (the
        # others' moves and grasps go on as if it were not there)
        failed = torch.zeros(self.num_envs, dtype=torch.bool)
        success = torch.zeros(self.num_envs, dtype=torch.bool)
        move_ids = torch.nonzero(move).flatten().numpy()
        if move_ids.size:
            self._mark_failed(failed, self._apply_moves(move_ids, steps[move_ids].numpy()))
            p, f = self._reading(move_ids)
            self.history.push(torch.from_numpy(move_ids), make_entry(p, f, steps[move_ids]))
        grasp_ids = torch.nonzero(grasp & ~failed).flatten().numpy()
        if grasp_ids.size:
            ok, tripped = self._grasp(grasp_ids)
            self._mark_failed(failed, tripped)
            success[grasp_ids] = torch.from_numpy(ok) & ~failed[grasp_ids]
        attempted = grasp.clone()
        grasp = grasp | failed  # a failed env ends like an unsuccessful grasp
        # Reward
        dist = self._distance()
        rew = distance_reward(dist, self.prev_dist, self.cfg.reward_alpha, self.cfg.reward_offset_m)
        rew = rew + self.cfg.reward_beta * success.float()
        rew[~active] = 0.0
        self.prev_dist = torch.where(active, dist, self.prev_dist)
        self.episode_length_buf[active] += 1
        time_out = active & ~grasp & (self.episode_length_buf >= self.max_episode_length)
        done = grasp | time_out
        extras = {"time_outs": time_out.clone()}
        done_ids = torch.nonzero(done).flatten()
        if done_ids.numel():
            extras["episode"] = {
                "success": success[done_ids].float(),
                "sim_errors": failed[done_ids].float(),
                "length": self.episode_length_buf[done_ids].float(),
                "grasp_attempted": attempted[done_ids].float(),
                "approach_misses": self.misses[done_ids].clone(),
            }
            extras["success"] = success.clone()
            if self.on_episode_end is not None:
                self.on_episode_end(done_ids.numpy())  # the final state, before the reset replaces it
            if self.auto_reset:
                self._reset_envs(done_ids.numpy())
        return self.get_observations(), rew, done, extras

    # ----------------------------------------------------------------------------------------------
    # Checks and helpers
    def _check_actions(self, actions) -> torch.Tensor:
        a = torch.as_tensor(actions).detach().cpu()
        if a.shape != (self.num_envs, self.num_actions):
            raise ConfigError(f"actions has shape {tuple(a.shape)}: allowed ({self.num_envs}, {self.num_actions})")
        a = a.to(torch.float64)
        if not torch.isfinite(a).all():
            raise ConfigError("actions contain NaN or inf: allowed class indices [dx, dy, dθ ∈ {0, 1, 2}, G ∈ {0, 1}]")
        for k, (name, n) in enumerate(zip(("dx", "dy", "dθ", "G"), ACTION_NVEC)):
            col = a[:, k]
            if (col != torch.round(col)).any() or (col < 0).any() or (col > n - 1).any():
                bad = col[(col != torch.round(col)) | (col < 0) | (col > n - 1)][0].item()
                raise ConfigError(f"actions[:, {k}] ({name}) = {bad:g} is out of range: allowed class indices "
                                  f"{{{', '.join(str(i) for i in range(n))}}}")
        return a.to(torch.long)

    def _reseed(self, seed: int) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7A5C]))
        self._noise = torch.Generator().manual_seed(int(seed) * 7919 + 17)

    def _distance(self) -> torch.Tensor:
        gp = self.scene.gripper_state()["pos"][:, :2].astype(np.float64)
        op = self.scene.object_state()["x"][:, :2].astype(np.float64)
        return torch.from_numpy(np.linalg.norm(gp - op, axis=1)).float()

    def _finger_xy(self, pos: np.ndarray, yaw: float, opening: float) -> np.ndarray:
        ey = np.array([-math.sin(yaw), math.cos(yaw)])
        return np.stack([pos[:2] + 0.5 * opening * ey, pos[:2] - 0.5 * opening * ey])

    def _inside(self, pos, yaw, opening) -> bool:
        m = self._g.finger_radius_m + _WALL_MARGIN_M
        xy = self._finger_xy(pos, yaw, opening)
        return bool((xy >= self._lo + m).all() and (xy <= self._hi - m).all())

    def _apply_moves(self, ids: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Command each env's move (steps (n, 4) signed units) and run them, each env for at least
        one unit step; envs whose move is shorter wait with their clocks stopped. Returns the envs
        whose guard tripped."""
        st = self.scene.gripper_state()
        lengths = np.empty(len(ids), dtype=np.int64)
        for k, e in enumerate(ids):
            e = int(e)
            d = np.array([steps[k, 0] * self.cfg.step_m, steps[k, 1] * self.cfg.step_m, 0.0])
            rot = float(steps[k, 2] * self.cfg.step_rad)
            pos, yaw, opening = st["pos"][e].astype(np.float64), float(st["yaw"][e]), float(st["opening"][e])
            if not self._inside(pos + d, yaw + rot, opening):
                rot = 0.0 if self._inside(pos + d, yaw, opening) else rot
                d = d if self._inside(pos + d, yaw + rot, opening) else np.zeros(3)
                rot = rot if self._inside(pos + d, yaw + rot, opening) else 0.0
            n = self.scene.move_gripper([e], d, rot) if (d.any() or rot) else 0
            lengths[k] = max(n, self._unit_substeps)
        return self._run_lengths(ids, lengths)

    def _run_lengths(self, ids: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """Advance env ids[k] by lengths[k] substeps, batching the envs still running; returns the
        envs whose guard tripped (they stop there, the others run on)."""
        done, tripped = 0, []
        for n in np.unique(lengths):
            run = ids[(lengths >= n) & ~np.isin(ids, tripped)]
            tripped += self._run(int(n - done), run).tolist()
            done = int(n)
        return np.asarray(tripped, dtype=np.int64)

    def _run(self, n: int, ids: np.ndarray) -> np.ndarray:
        """``scene.step(n, ids)``; returns the envs whose guard tripped. The others have run their n
        substeps (:meth:`geodem.Scene.step`)."""
        return _tripped(lambda: self.scene.step(int(n), env_ids=ids))

    def _mark_failed(self, failed: torch.Tensor, envs: np.ndarray) -> None:
        """Envs whose guard tripped end their episode as failures (counted in ``sim_errors_total``)."""
        if len(envs):
            failed[torch.from_numpy(np.asarray(envs, dtype=np.int64))] = True
            self.sim_errors_total += len(envs)

    def _reading(self, ids: np.ndarray, noise: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        tac = self.scene.tactile()
        t = {k: torch.from_numpy(tac[k][ids]).float() for k in ("point", "force", "net")}
        return filter_contacts(t["point"], t["force"], t["net"], self.cfg.threshold_n, self.cfg.force_filter,
                               self.cfg.location_noise_m if noise else 0.0, self.cfg.force_noise_n if noise else 0.0,
                               self._noise)

    def _grasp(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Close, lift and judge envs ``ids``; returns success per env (bool array) and the envs
        whose guard tripped (failed; the others' grasps go on without them)."""
        g, sc = self._g, self.scene
        z0 = sc.object_state()["x"][ids, 2].astype(np.float64)
        sc.close_gripper(ids)
        opening = sc.gripper_state()["opening"][ids]
        close_steps = int(np.ceil((opening.max() - 2 * g.finger_radius_m) / (2 * g.closing_speed_m_s) / self._dt)) + 20
        tripped = _tripped(lambda: sc.run_gripper(close_steps, chunk=50, env_ids=ids, only_busy=True)).tolist()
        # Lift in chunks. An env whose object touches neither finger (closed on nothing, or dropped
        # during the lift) has failed and stops there: nothing can raise its object any more.
        lifting = ids[~np.isin(ids, tripped)]
        n = sc.move_gripper(lifting, (0.0, 0.0, g.lift_height_m), speed=g.lift_speed_m_s) if lifting.size else 0
        for k in range(_LIFT_CHUNKS):
            lifting = lifting[self._touching(lifting)]
            if lifting.size == 0:
                break
            m = (k + 1) * n // _LIFT_CHUNKS - k * n // _LIFT_CHUNKS
            if m:
                tripped += self._run(m, lifting).tolist()
                lifting = lifting[~np.isin(lifting, tripped)]
        lifted = np.isin(ids, lifting[self._touching(lifting)])
        obj = sc.object_state()["x"][ids].astype(np.float64)
        st = sc.gripper_state()
        rise = obj[:, 2] - z0
        ok = lifted & lifted_between_fingers(rise, obj[:, :2], st["pos"][ids, :2], st["opening"][ids],
                                             self.cfg.success_rise_m) & ~np.isin(ids, tripped)
        return ok, np.asarray(tripped, dtype=np.int64)

    def _touching(self, ids: np.ndarray) -> np.ndarray:
        """Whether the object of each env ``ids`` presses on at least one finger (bool array)."""
        f = self.scene.gripper_state()["object_force"][ids]
        return np.linalg.norm(f, axis=2).max(axis=1) > 0.0

    # ----------------------------------------------------------------------------------------------
    # Episode start
    def _draw(self, e: int) -> None:
        """A new episode layout in env e (object, side, offset, yaw; bed from the bank)."""
        cfg, sc = self.cfg, self.scene
        k = int(self._rng.integers(len(cfg.objects)))
        side = int((self.episodes_started[e] + e) % 2)
        self.episodes_started[e] += 1
        if cfg.mode == "granular":
            n_obj = len(cfg.objects)
            plan = self._bed_plan[e] if self._bed_plan is not None else None
            if plan:  # the bed decides the object: bed b holds object b mod n_obj
                bed = plan.pop(0)
            else:
                bed = int(self._rng.choice([b for b in range(sc.bank_size) if b % n_obj == k]))
            sc.reset([e], beds=[bed])
            if not sc.config.bed.gripper_inserted:  # start just above the bed, then descend
                st = sc.gripper_state()
                x = sc.bead_positions()[e]
                top = float(x[:, 2].max()) + sc.config.bed.bead_radius_m + 0.005
                sc.set_gripper([e], (st["pos"][e, 0], st["pos"][e, 1], top), float(st["yaw"][e]))
        else:
            name = cfg.objects[k]
            sc.reset([e])
            for _ in range(50):  # a long object at some yaws would start inside a finger or a wall: draw again
                layout = make_layout(side, self._rng, (name,), {name: sc.shape(name)}, {name: sc.clump_local(name)},
                                     sc.config.objects.sphere_radius_m, self._box, self._g.max_opening_m, cfg.layout)
                sc.set_object([e], name, layout.object_pos, layout.object_quat)
                sc.set_gripper([e], layout.gripper_pos, layout.gripper_yaw)
                if self._placement_ok(e):
                    break

    def _placement_ok(self, e: int, gap_m: float = 0.003) -> bool:
        """Whether env e's object clears both fingers (clump spheres vs capsules) and the workspace's
        edges by ``gap_m``."""
        centres, rc = self.scene.clump_spheres(e)
        m = rc + gap_m
        if (centres[:, :2] < self._lo + m).any() or (centres[:, :2] > self._hi - m).any():
            return False
        origins, axes = self.scene.finger_frames()
        for k in range(2):
            base, tip_dir = origins[e, k], axes[e, k, 2]  # the finger axis runs from the base towards the tip
            length = self._g.finger_length_m - self._g.finger_radius_m
            t = np.clip((centres - base) @ tip_dir, 0.0, length)
            d = np.linalg.norm(centres - (base + t[:, None] * tip_dir), axis=1)
            if (d < rc + self._g.finger_radius_m + gap_m).any():
                return False
        return True

    def _reset_envs(self, ids: np.ndarray) -> None:
        """New episodes in envs ``ids``: draw, approach until the first pushing contact (re-drawing
        misses), and start the observation history with that contact."""
        ids = np.asarray(ids, dtype=np.int64)
        self.misses[ids] = 0
        pending = ids
        for _ in range(self.cfg.max_redraws + 1):
            for e in pending:
                self._draw(int(e))
            pending = self._approach(pending)  # missed, or tripped a guard: re-drawn (counted as a miss)
            if pending.size == 0:
                break
            self.misses[pending] += 1
            self.total_misses += int(pending.size)
        else:
            raise SimulationError(f"envs {pending.tolist()} missed the object on {self.cfg.max_redraws + 1} approaches "
                                  "in a row: check the layout (TaskConfig.layout) and the force threshold")
        t_ids = torch.from_numpy(ids)
        self.episode_length_buf[t_ids] = 0
        self.history.clear(t_ids)
        p, f = self._reading(ids)
        forward = torch.tensor([[1.0, 0.0, 0.0, 0.0]]).expand(len(ids), 4)
        self.history.push(t_ids, make_entry(p, f, forward))
        self.prev_dist[t_ids] = self._distance()[t_ids]

    def _approach(self, ids: np.ndarray) -> np.ndarray:
        """Descend, shake and advance envs ``ids``; returns the envs that missed or whose guard
        tripped (counted in ``sim_errors_total``); the others' approaches go on without them.

        In granular media an approach is a function of the bank bed alone (the bed holds the object
        and the gripper's start; nothing is drawn until the policy acts), so with
        ``cfg.cache_approach`` each bed's approach runs once: its end state (or its miss) is kept,
        and later episodes on that bed start from it, bit-identical to running it again; with
        ``cfg.store_approach`` it is kept on disk too (:mod:`geodem_rl.approach_store`), for every
        later run on this machine."""
        cache = self._approach_cache
        if cache is None:
            missed, tripped = self._run_approach(ids)
            return np.concatenate([missed, tripped])
        beds = self.scene.bed_index[ids]
        known = np.array([int(b) in cache for b in beds], dtype=bool)
        hits = [(int(e), cache[int(b)]) for e, b in zip(ids[known], beds[known])]
        self.approach_cache_hits += len(hits)
        found = [(e, st) for e, st in hits if st is not None]
        if found:
            self.scene.set_env_states([e for e, _ in found], [st for _, st in found])
        cached_misses = np.array([e for e, st in hits if st is None], dtype=np.int64)
        live = ids[~known]
        missed, tripped = self._run_approach(live)
        reached = live[~np.isin(live, np.concatenate([missed, tripped]))]
        for e, st in zip(reached, self.scene.env_states(reached) if reached.size else []):
            cache[int(self.scene.bed_index[e])] = st
        for e in missed:
            cache[int(self.scene.bed_index[e])] = None
        return np.concatenate([cached_misses, missed, tripped])

    def _run_approach(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run the approach of envs ``ids`` (:meth:`_approach`): returns the envs that missed and
        those whose guard tripped."""
        cfg, sc, lay = self.cfg, self.scene, self.cfg.layout
        tripped: list[int] = []

        def drop(envs: np.ndarray) -> None:
            tripped.extend(envs.tolist())
            self.sim_errors_total += len(envs)

        if cfg.mode == "granular":
            if not sc.config.bed.gripper_inserted:
                st = sc.gripper_state()
                lengths = np.array([sc.move_gripper([int(e)], (0.0, 0.0, lay.tip_height_m - float(st["pos"][e, 2])))
                                    for e in ids])
                drop(self._run_lengths(ids, lengths))
            for _ in range(lay.shake_cycles):
                for dy in (lay.shake_amplitude_m, -2 * lay.shake_amplitude_m, lay.shake_amplitude_m):
                    live = ids[~np.isin(ids, tripped)]
                    if live.size:
                        drop(self._run(sc.move_gripper(live, (0.0, dy, 0.0)), live))
        pending = ids[~np.isin(ids, tripped)]
        for _ in range(int(round(lay.miss_distance_m / cfg.step_m))):
            if pending.size == 0:
                break
            drop(self._run(sc.move_gripper(pending, (cfg.step_m, 0.0, 0.0)), pending))
            pending = pending[~np.isin(pending, tripped)]
            if pending.size:
                p, f = self._reading(pending, noise=False)
                pending = pending[~(f.abs().sum(dim=(1, 2)) > 0).numpy()]
        return pending.astype(np.int64), np.asarray(tripped, dtype=np.int64)

    # ----------------------------------------------------------------------------------------------
    def set_paused(self, mask) -> None:
        """Envs where ``mask`` is true ignore their actions and do not simulate (rewards 0, never
        done) until unpaused — for evaluations that need exactly N episodes per env."""
        self.paused = torch.as_tensor(mask, dtype=torch.bool).clone()

    def plan_beds(self, plan) -> None:
        """Granular: the bank beds of the next episodes. ``plan[e]`` (a sequence of bank-bed indices,
        each in [0, bank size)) is used in order by env e's next episode starts, a re-draw after a
        missed approach included; once it is used up, env e draws its beds at random again. An
        evaluation gives each trial its own bed this way (:func:`geodem_rl.evaluate.bed_plan`)."""
        if self.cfg.mode != "granular":
            raise ConfigError("plan: beds are planned in granular mode only (this task is tabletop)")
        plan = [list(p) for p in plan]
        n = self.scene.bank_size
        if len(plan) != self.num_envs:
            raise ConfigError(f"plan = {len(plan)} sequences is out of range: allowed one per env ({self.num_envs})")
        for p in plan:
            for b in p:
                if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or not 0 <= b < n:
                    raise ConfigError(f"plan: bed {b!r} is out of range: allowed an integer in [0, {n})")
        self._bed_plan = [[int(b) for b in p] for p in plan]

    def seed(self, seed: int) -> None:
        """Re-seed the task's generators (object and bed draws, layouts, noise)."""
        self._reseed(seed)
        self.episodes_started.zero_()


def _tripped(run) -> np.ndarray:
    """Call ``run`` (a scene call that steps envs); returns the envs whose guard tripped (empty if
    none). A SimulationError that is no one env's (a lost barrier) propagates."""
    try:
        run()
    except SimulationError as err:
        if err.env is None:
            raise
        return np.asarray(err.envs, dtype=np.int64)
    return np.zeros(0, dtype=np.int64)
