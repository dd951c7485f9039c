"""Episode geometry of the retrieval task (docs/task.md), in SI units.

The gripper starts at ``start_xy`` facing +x (its forward axis), its closing axis along y, fingers
at y = ±opening/2. The object rests on the floor in its most stable pose (``pose="stable"``, the
default) or on its largest flat face (``"largest-face"``: a can stands on its end) with a random yaw; its
centre lies ``ahead_m`` ahead of the finger axis, in line with the left or the right finger
(alternating by episode index), plus a lateral offset U[−lateral_m, +lateral_m]. The working depth
puts the fingertips ``tip_height_m`` above the floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .shapes import largest_face_orientation, quat_from_axis_angle, quat_multiply, quat_rotate, resting_orientation

__all__ = ["EpisodeLayout", "Layout", "object_rest_pose", "POSES"]

# How an object is set down: its lowest centre of mass, or its largest flat face (see geodem.shapes).
POSES = {"stable": resting_orientation, "largest-face": largest_face_orientation}


@dataclass(frozen=True)
class EpisodeLayout:
    """Numbers of the episode geometry (the task's defaults, docs/task.md)."""

    ahead_m: float = 0.10
    lateral_m: float = 0.02
    tip_height_m: float = 0.015
    start_x_frac: float = 0.2  # gripper start x as a fraction of the container length
    shake_amplitude_m: float = 0.005
    shake_cycles: int = 3
    miss_distance_m: float = 0.15
    pose: str = "stable"  # a key of POSES


@dataclass(frozen=True)
class Layout:
    """One episode's start: gripper (x, y, z_tip), yaw; object name, centre (m), orientation (w, x, y, z)."""

    gripper_pos: tuple[float, float, float]
    gripper_yaw: float
    object_name: str
    object_pos: tuple[float, float, float]
    object_quat: tuple[float, float, float, float]
    side: int  # 0: ahead of the left finger (+y), 1: the right one


def object_rest_pose(shape, clump: np.ndarray, sphere_radius: float, yaw: float,
                     pose: str = "stable") -> tuple[np.ndarray, float]:
    """Orientation (``pose``, a key of :data:`POSES`, then ``yaw`` about z) and the centre height at
    which the lowest clump sphere touches the floor."""
    if pose not in POSES:
        raise ConfigError(f"pose = {pose!r} is out of range: allowed {' or '.join(POSES)}")
    q = quat_multiply(quat_from_axis_angle([0.0, 0.0, 1.0], yaw), POSES[pose](shape))
    z = -(quat_rotate(q, clump)[:, 2].min() - sphere_radius)
    return q, float(z)


def make_layout(index: int, rng: np.random.Generator, names: tuple[str, ...], shapes: dict, clumps: dict,
                sphere_radius: float, container_xy: tuple[float, float], opening: float,
                geometry: EpisodeLayout = EpisodeLayout()) -> Layout:
    """The layout of episode ``index``: object ``names[index % len(names)]``, side
    ``(index // len(names)) % 2`` (so every object gets both sides in turn), lateral offset and yaw
    drawn from ``rng``."""
    name = names[index % len(names)]
    side = (index // len(names)) % 2
    lx, ly = container_xy
    gx, gy = geometry.start_x_frac * lx, 0.5 * ly
    finger_y = gy + (0.5 if side == 0 else -0.5) * opening
    offset = rng.uniform(-geometry.lateral_m, geometry.lateral_m)
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    q, z = object_rest_pose(shapes[name], clumps[name], sphere_radius, yaw, geometry.pose)
    pos = (gx + geometry.ahead_m, finger_y + offset, z)
    return Layout((gx, gy, geometry.tip_height_m), 0.0, name, pos, tuple(float(c) for c in q), side)
