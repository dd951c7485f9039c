"""Rigid objects as clumps: a resting object stays put; a free body tumbles as Euler's equations say."""

import numpy as np
import pytest

import geodem
from geodem import BedConfig, SceneConfig, SimConfig
from geodem.config import ObjectConfig
from geodem.shapes import quat_rotate, quat_to_matrix


@pytest.fixture(scope="module")
def free_space():
    """One long cuboid, no floor, no walls, no gravity, no beads."""
    cfg = SceneConfig(bed=BedConfig(count=0, container_x_m=0.4, container_y_m=0.4, floor=False, walls=False),
                      objects=ObjectConfig(shapes=("long_cuboid",)), sim=SimConfig(gravity_m_s2=(0.0, 0.0, 0.0)))
    return geodem.Scene(cfg)


def _euler_rk4(inertia, w_body, q, t_end, dt=1e-5):
    """Reference: torque-free Euler equations (body frame) and q' = ½ q ⊗ (0, ω_b), RK4 in float64."""

    def deriv(state):
        w, q = state[:3], state[3:]
        dw = np.array([(inertia[1] - inertia[2]) * w[1] * w[2] / inertia[0],
                       (inertia[2] - inertia[0]) * w[2] * w[0] / inertia[1],
                       (inertia[0] - inertia[1]) * w[0] * w[1] / inertia[2]])
        qw, qx, qy, qz = q
        wx, wy, wz = w
        dq = 0.5 * np.array([-qx * wx - qy * wy - qz * wz, qw * wx + qy * wz - qz * wy,
                             qw * wy - qx * wz + qz * wx, qw * wz + qx * wy - qy * wx])
        return np.concatenate([dw, dq])

    s = np.concatenate([w_body, q])
    for _ in range(int(round(t_end / dt))):
        k1 = deriv(s)
        k2 = deriv(s + 0.5 * dt * k1)
        k3 = deriv(s + 0.5 * dt * k2)
        k4 = deriv(s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s[3:] /= np.linalg.norm(s[3:])
    return s[:3], s[3:]


def test_free_body_conserves_angular_momentum_and_tumbles_like_euler(free_space):
    shape = free_space.shape("long_cuboid")
    # a spin mostly about the intermediate axis tumbles: ω changes a lot while L must not
    w0 = np.array([0.3, 6.0, 0.2])
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    free_space.set_object(None, "long_cuboid", (0.2, 0.2, 0.2), q0, (0.01, 0.0, 0.0), w0)
    L0 = free_space.object_state()["L"][0].astype(np.float64)
    free_space.step(5000)  # 0.5 s
    st = free_space.object_state()
    L1 = st["L"][0].astype(np.float64)
    np.testing.assert_allclose(L1, L0, rtol=1e-5, atol=1e-9)
    # rotational energy ½ ω·L is kept to the integrator's first order
    e0, e1 = 0.5 * w0 @ (shape.inertia_kg_m2 * w0), 0.5 * st["w"][0] @ L1
    assert abs(e1 - e0) / e0 < 0.01
    # and the motion itself matches a float64 RK4 of Euler's equations
    w_ref, q_ref = _euler_rk4(shape.inertia_kg_m2, w0, q0, 0.5)
    w_world_ref = quat_to_matrix(q_ref) @ w_ref
    assert np.linalg.norm(st["w"][0] - w_world_ref) < 0.03 * np.linalg.norm(w0)
    assert np.linalg.norm(w_world_ref - w0) > 0.5  # the test would notice a body that did not tumble
    # the centre of mass moves uniformly
    # (float32 x += v dt: 5000 roundings of ~7e-9 m each)
    np.testing.assert_allclose(st["x"][0], [0.2 + 0.01 * 0.5, 0.2, 0.2], atol=4e-5)


@pytest.fixture(scope="module")
def table():
    """A table (floor and walls, no beads) with a cube."""
    cfg = SceneConfig(bed=BedConfig(count=0, container_x_m=0.4, container_y_m=0.4),
                      objects=ObjectConfig(shapes=("cube",)))
    return geodem.Scene(cfg)


def _rest_height(scene, name):
    """Centre height at which the lowest clump sphere just touches the floor (upright pose)."""
    scene.set_object([0], name, (0.2, 0.2, 0.5))
    centres, radius = scene.clump_spheres(0)
    return 0.5 - (centres[:, 2].min() - radius)


def test_resting_object_stays_put(table):
    z = _rest_height(table, "cube")
    table.set_object(None, "cube", (0.2, 0.2, z + 1e-4))
    table.step(2000)  # let the contact form (0.2 s)
    x0 = table.object_state()["x"][0].copy()
    table.step(10000)  # 1 s at rest
    st = table.object_state()
    assert np.linalg.norm(st["x"][0] - x0) < 1e-3
    assert np.linalg.norm(st["v"][0]) < 1e-3
    # it rests on its face: the weight is carried at the expected height (within a few overlaps)
    assert abs(st["x"][0][2] - z) < 3e-4
    up = quat_rotate(st["q"][0], np.array([0.0, 0.0, 1.0]))
    assert up[2] > np.cos(np.radians(1.0))
