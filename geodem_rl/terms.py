"""The retrieval task's reward and success terms, each defined once (docs/task.md).

Reward of a step: α (1/(d_t + c) − 1/(d_{t−1} + c)) + β [success], d the planar distance between the
gripper centre and the object's centre (m), c = ``TaskConfig.reward_offset_m`` (0.1 m). Success of a
grasp: after the lift the object's centre has risen at least ``TaskConfig.success_rise_m`` (0.08 m)
and lies between the fingers (its planar distance from the gripper centre below half the opening),
and the object still presses on a finger.
"""

from __future__ import annotations

import numpy as np

__all__ = ["REWARD_OFFSET_M", "SUCCESS_RISE_M", "distance_reward", "between_fingers", "lifted_between_fingers"]

REWARD_OFFSET_M = 0.1  # c of the distance reward, m
SUCCESS_RISE_M = 0.08  # the object's least rise for a success, m


def distance_reward(dist, prev_dist, alpha: float, offset_m: float = REWARD_OFFSET_M):
    """α (1/(d_t + c) − 1/(d_{t−1} + c)): positive when the gripper came closer (tensors or arrays, m)."""
    return alpha * (1.0 / (dist + offset_m) - 1.0 / (prev_dist + offset_m))


def between_fingers(object_xy, gripper_xy, opening) -> np.ndarray:
    """Whether each object centre (n, 2) m lies between the fingers: its planar distance from the
    gripper centre (n, 2) m is below half the finger-centre opening (n,) m."""
    planar = np.linalg.norm(np.asarray(object_xy) - np.asarray(gripper_xy), axis=-1)
    return planar < 0.5 * np.asarray(opening)


def lifted_between_fingers(rise, object_xy, gripper_xy, opening, min_rise_m: float = SUCCESS_RISE_M) -> np.ndarray:
    """The success rule after a lift (the caller adds "the object still touches a finger"): the
    object's centre rose ≥ ``min_rise_m`` (rise (n,) m) and lies :func:`between_fingers`."""
    return (np.asarray(rise) >= min_rise_m) & between_fingers(object_xy, gripper_xy, opening)
