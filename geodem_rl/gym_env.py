"""A gymnasium single-env view of the retrieval task, registered as ``geodem/Retrieval-v0``.

    import gymnasium as gym, geodem_rl
    env = gym.make("geodem/Retrieval-v0", mode="tabletop", object="cube", seed=0)

Observation: Box(160,) float32 (:mod:`geodem_rl.sensing`); action: MultiDiscrete([3, 3, 3, 2])
(:mod:`geodem_rl.env`). ``terminated`` is a grasp, ``truncated`` the 100-step limit;
``info["success"]`` says whether the grasp lifted the object. ``reset(seed=s)`` re-seeds every draw
(object, bed, layout, noise), so the same seed gives the same episode; ``reset()`` without a seed
goes on drawing from the generators as they stand (gymnasium's contract), so each unseeded reset
is a new episode.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from geodem.shapes import RigidShape

from .config import default_task
from .env import ACTION_NVEC, RetrievalEnv

__all__ = ["RetrievalGymEnv"]


class RetrievalGymEnv(gym.Env):
    """One retrieval episode at a time. mode: ``tabletop``/``granular``; object: a name (built-in or
    registered, :func:`geodem.shapes.register`), a :class:`geodem.shapes.RigidShape`, or a list of them
    (one drawn per episode); seed: seeds the task's generators until ``reset(seed=...)``; other keywords go to
    :class:`TaskConfig` (e.g. ``physics="paper"``, ``force_noise_n=1.0``), on the mode's default scene
    (:func:`geodem_rl.config.default_task`) unless they set its options."""

    metadata = {"render_modes": []}

    def __init__(self, mode: str = "tabletop", object: str | tuple[str, ...] = "cube", seed: int = 0, **task):
        objects = (object,) if isinstance(object, (str, RigidShape)) else tuple(object)
        self._env = RetrievalEnv(default_task(mode, objects=objects, num_envs=1, seed=seed, **task), progress=False)
        self._env.auto_reset = False  # gymnasium's caller resets
        n = self._env.num_obs
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.action_space = gym.spaces.MultiDiscrete(list(ACTION_NVEC))

    @property
    def task(self) -> RetrievalEnv:
        """The underlying batched env (one env)."""
        return self._env

    def _obs(self) -> np.ndarray:
        return self._env.get_observations()["policy"][0].numpy().astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.seed(seed)
        self._env.reset()
        return self._obs(), {"approach_misses": int(self._env.misses[0])}

    def step(self, action):
        a = torch.as_tensor(np.asarray(action, dtype=np.float32).reshape(1, -1))
        _, rew, done, extras = self._env.step(a)
        truncated = bool(extras["time_outs"][0])
        terminated = bool(done[0]) and not truncated
        info = {}
        if "episode" in extras:
            info = {k: float(v[0]) for k, v in extras["episode"].items()}
        return self._obs(), float(rew[0]), terminated, truncated, info
