"""Cylinder walls that come and go, fixed beads, and the saved-bed accessors, against analytic
results: a bead pressed on a tube or a post rests at the Hertz overlap of a plane contact; a bead
pressed on a fixed bead at the bead–bead overlap, the fixed bead never moving; removing a wall
keeps every other contact's history, and a bed saved with :meth:`Scene.bed_state` runs on exactly.

One scene, gravity along +x (so that "down" is horizontal, onto the cylinders' sides), no planes:
- a thin tube of radius 40 mm and a solid post of radius 10 mm about the same axis;
- env 0: bead 0 against the tube (the post removed), beads 1–2 fixed out of the way;
- env 1: bead 0 resting on fixed bead 1 on the axis (the post removed);
- env 2: bead 0 against the post;
- env 3: three beads stacked against the tube, slightly staggered so that their contacts shear
  (envs 4 and 5: its copies).
"""

import math

import numpy as np
import pytest

import geodem
from geodem import ConfigError
from geodem.config import CylinderWall

R = 0.007  # bead radius, m
G = 9.81
C = 0.05  # the cylinders' axis (x = y = C), m
R_TUBE, R_POST = 0.04, 0.01


def _config(num_envs=6):
    return geodem.SceneConfig(
        bed=geodem.BedConfig(count=3, container_x_m=0.1, container_y_m=0.1, container_height_m=0.1, floor=False,
                             walls=False, fixed_beads=True,
                             cylinders=(CylinderWall(C, C, R_TUBE), CylinderWall(C, C, R_POST, solid=True))),
        sim=geodem.SimConfig(num_envs=num_envs, gravity_m_s2=(G, 0.0, 0.0)),
    )


def _overlap(cfg, r_star, mass):
    """Static Hertz overlap under load m g: F = 4/3 E* √R* δ^{3/2} (bead material on itself: the
    default bead and wall materials are the same)."""
    m = cfg.bead
    e_star = 1.0 / (2 * (1 - m.poisson_ratio**2) / m.youngs_modulus_pa)
    return (mass * G / (4.0 / 3.0 * e_star * math.sqrt(r_star))) ** (2.0 / 3.0)


@pytest.fixture(scope="module")
def scene():
    cfg = _config()
    sc = geodem.Scene(cfg, progress=False)
    park = np.array([[C - 0.02, C + 0.02, 0.02], [C - 0.02, C - 0.02, 0.08]])  # clear of everything
    z = 0.05
    x = np.zeros((6, 3, 3))
    x[0] = [[C + R_TUBE - R, C, z], *park]
    x[1] = [[C - 2 * R, C, z], [C, C, z], park[1]]
    x[2] = [[C - R_POST - R, C, z], *park]
    x[3] = [[C + R_TUBE - R, C, z], [C + R_TUBE - 3 * R, C + 0.002, z], [C + R_TUBE - 5 * R, C + 0.004, z]]
    x[4] = x[5] = x[3]
    sc.set_beads(range(6), x)
    fixed = np.zeros((6, 3), dtype=bool)
    fixed[[0, 2], 1:] = True
    fixed[1, 1:] = True
    sc.set_fixed_beads(range(6), fixed)
    sc.set_wall(1, False, [0, 1, 3, 4, 5])
    sc.step(3000)
    return sc


def test_a_bead_rests_on_a_tube_and_on_a_post_at_the_hertz_overlap(scene):
    cfg = scene.config
    delta = _overlap(cfg, R, scene.bead_mass_kg)
    x = scene.bead_positions().astype(np.float64)
    rho_tube = np.hypot(x[0, 0, 0] - C, x[0, 0, 1] - C)
    rho_post = np.hypot(x[2, 0, 0] - C, x[2, 0, 1] - C)
    assert rho_tube - (R_TUBE - R) == pytest.approx(delta, rel=0.02)
    assert (R_POST + R) - rho_post == pytest.approx(delta, rel=0.02)
    assert np.abs(scene.bead_velocities()[[0, 2], 0]).max() < 1e-4


def test_a_bead_rests_on_a_fixed_bead_that_never_moves(scene):
    x = scene.bead_positions().astype(np.float64)
    # the load is m g, so m g = 4/3 E* √R* δ^{3/2} with R* = r/2 (m* = m/2 sets only the damping)
    delta = _overlap(scene.config, 0.5 * R, scene.bead_mass_kg)
    gap = x[1, 1, 0] - x[1, 0, 0]
    assert 2 * R - gap == pytest.approx(delta, rel=0.02)
    np.testing.assert_array_equal(scene.bead_positions()[1, 1], np.float32([C, C, 0.05]))
    assert not scene.bead_velocities()[:3, 1:].any() and not scene.bead_angular_velocities()[:3, 1:].any()
    assert scene.fixed_beads()[1].tolist() == [False, True, True]


def test_removing_a_wall_keeps_every_other_contacts_history(scene):
    before = scene.contact_history()
    assert np.abs(before["shear"][3]).max() > 0.0  # the stack's contacts carry tangential history
    scene.set_wall(0, False, [3])
    after = scene.contact_history()
    for k in before:
        if k != "cyl_on":
            np.testing.assert_array_equal(before[k], after[k], err_msg=k)
    assert scene.walls_enabled()[3].tolist() == [False, False]
    assert scene.walls_enabled()[0].tolist() == [True, False]
    # env 4 gets env 3's bed with its history (bed_state), env 5 the same beads without it (set_beads)
    bed = scene.bed_state(3)
    assert bed["cyl_on"].tolist() == [0, 0] and not bed["fixed"].any()
    scene.set_bed_state([4], bed)
    scene.set_beads([5], bed["x"], bed["v"], bed["w"])
    scene.set_wall(0, False, [5])
    scene.step(200, env_ids=[3, 4, 5])
    x = scene.bead_positions()
    np.testing.assert_array_equal(x[3], x[4])  # the saved bed runs on exactly
    assert not np.array_equal(x[3], x[5])  # without its history it does not: the history is what carries it
    hist = scene.contact_history()
    assert not hist["wall_shear"][3][:, 0].any()  # slot 0 (no planes): the removed tube's history is gone
    np.testing.assert_array_equal(hist["shear"][3], hist["shear"][4])
    scene.step(2000, env_ids=[3])
    rho = np.hypot(scene.bead_positions()[3, :, 0] - C, scene.bead_positions()[3, :, 1] - C)
    assert rho.max() > R_TUBE + 0.01  # without its tube the stack falls through where the wall was
    scene.set_wall(0, True, [3])  # the tube back: the beads that fell out stay out
    scene.step(500, env_ids=[3])
    rho = np.hypot(scene.bead_positions()[3, :, 0] - C, scene.bead_positions()[3, :, 1] - C)
    assert (rho > R_TUBE + R - 1e-4).any() and not ((rho > R_TUBE - R) & (rho < R_TUBE + R - 1e-4)).any()


def test_bad_wall_and_fixed_input_names_the_field():
    with pytest.raises(ConfigError, match=r"bed.cylinders\[0\].radius_m"):
        geodem.config.validate(geodem.SceneConfig(bed=geodem.BedConfig(cylinders=(CylinderWall(radius_m=-0.01),))))
    with pytest.raises(ConfigError, match="bed.fixed_beads"):
        geodem.config.validate(geodem.SceneConfig(bed=geodem.BedConfig(fixed_beads=1)))


def test_bad_wall_and_fixed_calls(scene):
    with pytest.raises(ConfigError, match=r"index = 2 is out of range: allowed an integer in \[0, 1\]"):
        scene.set_wall(2, True)
    with pytest.raises(ConfigError, match="enabled"):
        scene.set_wall(0, 1)
    with pytest.raises(ConfigError, match="fixed must be a bool array"):
        scene.set_fixed_beads([0], np.zeros(4, dtype=bool))
