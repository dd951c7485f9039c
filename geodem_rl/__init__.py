"""The GEOTACT retrieval task on geodem: batched env, gymnasium view, baselines, evaluation."""

import gymnasium as _gym

from .config import TaskConfig, default_task, parse_objects
from .env import RetrievalEnv

__all__ = ["TaskConfig", "RetrievalEnv", "default_task", "parse_objects"]

if "geodem/Retrieval-v0" not in _gym.registry:
    _gym.register(id="geodem/Retrieval-v0", entry_point="geodem_rl.gym_env:RetrievalGymEnv", max_episode_steps=None)
