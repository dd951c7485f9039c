"""The step-mean tactile reading (``gripper.tactile_mean``) against its definition: over a step of n
substeps, the net force is the mean of the n last-substep readings; a body that is the largest
contact throughout gives the mean of their largest forces, at the force-weighted mean point; one
substep gives the last-substep reading itself.

Env 0 steps n substeps in one call; env 1, an exact copy (``set_env_states``), steps them one call at
a time and is read after each. The envs are independent, so both run the same physics bit for bit.
"""

import numpy as np
import pytest

import geodem
from geodem import BedConfig, SceneConfig, SimConfig
from geodem.config import GripperConfig, ObjectConfig

R = 0.007
N_SUB = 20


@pytest.fixture(scope="module")
def gripped():
    """The cube on the floor, gripped; gravity tilted towards +y leans a column of beads on the outer
    side of finger 1 (at −y)."""
    cfg = SceneConfig(bed=BedConfig(count=4, container_x_m=0.3, container_y_m=0.3, walls=False),
                      objects=ObjectConfig(shapes=("cube",)),
                      gripper=GripperConfig(enabled=True, closing_speed_m_s=0.1, tactile_mean=True),
                      sim=SimConfig(num_envs=2, gravity_m_s2=(0.0, 3.0, -9.81)))
    sc = geodem.Scene(cfg, progress=False)
    sc.set_object(None, "cube", (0.15, 0.15, 0.5))
    centres, rc = sc.clump_spheres(0)
    sc.set_object(None, "cube", (0.15, 0.15, 0.5 - (centres[:, 2].min() - rc)))
    rf = cfg.gripper.finger_radius_m
    opening = 0.05 + 2 * rf + 0.004  # 2 mm from the cube's sides
    sc.set_gripper(None, (0.15, 0.15, 0.004), opening=opening)
    y = 0.15 - 0.5 * opening - rf - R - 0.0005
    sc.set_beads(None, np.array([[0.15, y, R + 2 * R * k] for k in range(4)]))
    sc.close_gripper(None)
    sc.run_gripper(3000, chunk=100)
    sc.step(200)
    return sc


def _mean_and_samples(sc):
    sc.set_env_states([1], sc.env_states([0]))
    sc.step(N_SUB, env_ids=[0])
    samples = []
    for _ in range(N_SUB):
        sc.step(1, env_ids=[1])
        samples.append({k: v[1].astype(np.float64) for k, v in sc.tactile().items()})
    return {k: v[0].astype(np.float64) for k, v in sc.tactile(mean=True).items()}, samples


def test_the_step_mean_is_the_mean_of_the_substeps_readings(gripped):
    mean, samples = _mean_and_samples(gripped)
    nets = np.array([s["net"] for s in samples])
    assert np.abs(nets[:, :, 0]).min() > 1.0  # both fingers grip the cube throughout
    assert (nets.std(axis=0) > 0).any()  # and the readings change over the step
    np.testing.assert_allclose(mean["net"], nets.mean(axis=0), rtol=1e-4, atol=1e-5)
    # the cube is each finger's largest contact throughout: its mean force, its weighted mean point
    forces = np.array([s["force"] for s in samples])
    points = np.array([s["point"] for s in samples])
    np.testing.assert_allclose(mean["force"], forces.mean(axis=0), rtol=1e-4, atol=1e-5)
    w = np.linalg.norm(forces, axis=-1)[..., None]
    np.testing.assert_allclose(mean["point"], (w * points).sum(axis=0) / w.sum(axis=0), rtol=1e-4, atol=1e-6)
    counts = np.array([s["count"] for s in samples])
    assert (mean["count"] >= counts.max(axis=0)).all() and mean["count"][1] >= 2  # the cube and beads on finger 1


def test_one_substep_gives_the_last_substep_reading(gripped):
    gripped.step(1)
    last, mean = gripped.tactile(), gripped.tactile(mean=True)
    for k in ("net", "force", "point"):
        np.testing.assert_allclose(mean[k], last[k], rtol=1e-5, atol=1e-6, err_msg=k)
    np.testing.assert_array_equal(mean["count"], last["count"])
