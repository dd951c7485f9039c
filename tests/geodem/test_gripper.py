"""The two-finger gripper on a table: pushing moves the object and the tactile force opposes the push;
a scripted grasp lifts the cube; a wedged cube back-drives the fingers; bad commands give clear errors."""

import math

import numpy as np
import pytest

import geodem
from geodem import BedConfig, ConfigError, SceneConfig, SimConfig
from geodem.config import GripperConfig, ObjectConfig


@pytest.fixture(scope="module")
def table():
    cfg = SceneConfig(bed=BedConfig(count=0, container_x_m=0.4, container_y_m=0.4),
                      objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True),
                      sim=SimConfig(num_envs=1))
    return geodem.Scene(cfg)


def _place_cube(scene, orientation=(1.0, 0.0, 0.0, 0.0)):
    scene.set_gripper(None, (0.2, 0.2, 0.3))  # out of the way
    scene.set_object([0], "cube", (0.2, 0.2, 0.5), orientation)
    centres, radius = scene.clump_spheres(0)
    z = 0.5 - (centres[:, 2].min() - radius)
    scene.set_object(None, "cube", (0.2, 0.2, z), orientation)
    scene.step(1000)
    return scene.object_state()["x"][0].copy()


def _world(scene, vec_finger, k):
    _, axes = scene.finger_frames()
    return axes[0, k].T @ vec_finger


def test_push_moves_the_object_and_the_force_opposes_the_push(table):
    x0 = _place_cube(table)
    # left finger (at +y) lined up with the cube, 6 cm behind it, tip 5 mm above the table
    table.set_gripper(None, (x0[0] - 0.06, x0[1] - 0.0715, 0.005), yaw=0.0)
    n = table.move_gripper(None, (0.08, 0.0, 0.0))
    table.step(n - 50)
    tac = table.tactile()
    f_world = _world(table, tac["net"][0, 0], 0)
    x1 = table.object_state()["x"][0]
    assert x1[0] - x0[0] > 0.01  # pushed along +x
    assert abs(x1[1] - x0[1]) < 0.01
    assert f_world[0] < -0.2  # the finger feels the object push back along −x
    assert abs(f_world[0]) > 2 * np.hypot(f_world[1], f_world[2]) * 0.5
    assert tac["count"][0, 0] >= 1 and tac["count"][0, 1] == 0
    # the contact point is on the finger's surface, facing the push (world +x side of the finger)
    origins, axes = table.finger_frames()
    p_world = origins[0, 0] + axes[0, 0].T @ tac["point"][0, 0]
    assert p_world[0] > origins[0, 0][0] + 0.01


def test_scripted_grasp_lifts_the_cube(table):
    x0 = _place_cube(table)
    table.set_gripper(None, (x0[0], x0[1], 0.10), yaw=0.0)
    table.run_gripper(table.move_gripper(None, (0.0, 0.0, -0.095)) + 1)
    table.close_gripper(None)
    table.run_gripper(20000)
    opening = table.gripper_state()["opening"][0]
    assert opening < 0.05 + 2 * 0.014 and opening > 0.05 + 2 * 0.014 - 0.004  # stopped on the cube
    grip = np.linalg.norm(table.gripper_state()["object_force"][0], axis=1)
    g = table.config.gripper
    assert (grip >= g.force_limit_n).all() and (grip < g.stall_force_n).all()  # both fingers at the force limit
    table.run_gripper(table.move_gripper(None, (0.0, 0.0, 0.15)) + 1)
    x1 = table.object_state()["x"][0]
    assert x1[2] - x0[2] > 0.08
    assert np.hypot(x1[0] - x0[0], x1[1] - x0[1]) < 0.01  # still between the fingers
    # both fingers squeeze it (−x in each finger's frame) and together carry its weight
    net = table.tactile()["net"][0]
    assert (net[:, 0] < -1.0).all()
    lift = -sum(_world(table, net[k], k)[2] for k in range(2))
    assert lift == pytest.approx(0.10 * 9.81, rel=0.1)


def test_a_cube_turning_into_a_wedge_back_drives_the_fingers(table):
    # a cube at 20° yaw, 2 cm off centre: closing turns it, and its corners wedge between the
    # fingers. Fingers that held their place squeezed it at 330-470 N until the overlap guard
    # stopped the run; the motor gives way above the stall force, and the grasp lifts the cube
    g = table.config.gripper
    x0 = _place_cube(table, (math.cos(math.radians(10.0)), 0.0, 0.0, math.sin(math.radians(10.0))))
    table.set_gripper(None, (x0[0], x0[1] + 0.02, 0.005), yaw=0.0)

    def peak_force(substeps):  # the larger finger's object force, sampled every 100 substeps
        peak = 0.0
        for _ in range(-(-substeps // 100)):
            table.step(100)
            peak = max(peak, np.linalg.norm(table.gripper_state()["object_force"][0], axis=1).max())
        return peak

    table.close_gripper(None)
    peak = peak_force(6000)
    peak = max(peak, peak_force(table.move_gripper(None, (0.0, 0.0, 0.15)) + 1))
    assert g.force_limit_n < peak < 1.1 * g.stall_force_n
    assert table.object_state()["x"][0][2] - x0[2] > 0.08


def test_bad_gripper_commands(table):
    with pytest.raises(ConfigError, match="displacement"):
        table.move_gripper(None, (np.nan, 0.0, 0.0))
    with pytest.raises(ConfigError, match="speed"):
        table.move_gripper(None, (0.01, 0.0, 0.0), speed=-1.0)
    with pytest.raises(ConfigError, match="opening"):
        table.set_gripper(None, (0.2, 0.2, 0.1), opening=0.5)
    with pytest.raises(ConfigError, match="position"):
        table.set_gripper(None, (0.2, 0.2))
    with pytest.raises(ConfigError, match="object"):
        table.set_object(None, "banana", (0.2, 0.2, 0.1))
    # fingers no faster than the beads' speed guard (the finger contact search relies on it)
    with pytest.raises(ConfigError, match=r"speed = 30 m/s is out of range: allowed \(0, 20\] m/s"):
        table.move_gripper(None, (0.01, 0.0, 0.0), speed=30.0)
    with pytest.raises(ConfigError, match="rotation_speed"):
        table.move_gripper(None, rotation=1.0, rotation_speed=1000.0)
    with pytest.raises(ConfigError, match="speed"):
        table.close_gripper(None, speed=25.0)
    with pytest.raises(ConfigError, match="gripper.tactile_mean"):  # the step-mean reading is an option
        table.tactile(mean=True)


def test_busy_envs_step_alone_with_the_same_result():
    """run_gripper(only_busy=True) advances only the envs still moving; their object and gripper
    evolve bit-identically to a run of every env, and the idle env's state does not change."""
    cfg = SceneConfig(bed=BedConfig(count=0, container_x_m=0.4, container_y_m=0.4),
                      objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True),
                      sim=SimConfig(num_envs=2))
    results = []
    for only_busy in (False, True):
        scene = geodem.Scene(cfg)
        for e in (0, 1):
            scene.set_object([e], "cube", (0.2, 0.2, 0.0251 + 0.001 * e))
            scene.set_gripper([e], (0.12, 0.2 - 0.0715, 0.005))
        before = {k: v.copy() for k, v in scene.object_state().items()}
        n = scene.move_gripper([0], (0.07, 0.0, 0.0))
        scene.run_gripper(n + 10, chunk=37, only_busy=only_busy)
        results.append((scene.object_state(), scene.gripper_state(), scene.tactile(), scene.substeps.copy()))
    (obj_a, gr_a, tac_a, sub_a), (obj_b, gr_b, tac_b, sub_b) = results
    assert obj_a["x"][0, 0] - before["x"][0, 0] > 0.005  # env 0 pushed its cube
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(obj_a[k][0], obj_b[k][0])
        np.testing.assert_array_equal(obj_b[k][1], before[k][1])  # idle env untouched
    np.testing.assert_array_equal(gr_a["pos"][0], gr_b["pos"][0])
    np.testing.assert_array_equal(tac_a["net"][0], tac_b["net"][0])
    assert sub_a[0] == sub_b[0] == sub_a[1] and sub_b[1] == 0


def test_fingers_close_through_loose_beads_and_feel_them():
    """The closing motor counts the beads' push on each finger but closes through a loose bed (no
    object): the beads never stall it, and each finger reads them pushing back against the closing."""
    from geodem.calibrate import calibration_scene_config

    bed = BedConfig(count=2200, settle_time_s=0.6)  # the calibration tests' banked bed
    scene = geodem.Scene(calibration_scene_config(0, bed), progress=False)
    g = scene.config.gripper
    opening0 = scene.gripper_state()["opening"][0]
    scene.close_gripper(None)
    scene.step(200)
    assert (scene.tactile()["net"][0, :, 0] < 0.0).all()  # each finger pushed back, outwards
    scene.run_gripper(int(1.5 * opening0 / (2 * g.closing_speed_m_s) / scene.dt), chunk=100)
    st = scene.gripper_state()
    assert not st["closing"][0] and st["opening"][0] < opening0 - 0.04  # well past the first beads
    assert st["stalls"][0] == 0


def test_a_fresh_env_starts_at_the_scene_layout():
    """The scene's layout places the object of a fresh (or banked) env: ``ahead_m`` ahead of the
    finger axis, in line with a finger (no lateral offset here); the granular task's layout reaches
    its bank this way (it used to be settled at the default layout whatever the task said)."""
    from dataclasses import replace

    from geodem.layout import EpisodeLayout
    from geodem_rl.config import TaskConfig, scene_config

    base = SceneConfig(bed=BedConfig(count=0, container_x_m=0.4, container_y_m=0.4),
                       objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True),
                       sim=SimConfig(num_envs=1))
    for ahead in (0.10, 0.07):
        scene = geodem.Scene(replace(base, layout=EpisodeLayout(ahead_m=ahead, lateral_m=0.0)))
        gap = scene.object_state()["x"][0, :2] - scene.gripper_state()["pos"][0, :2]
        assert gap[0] == pytest.approx(ahead, abs=1e-6)
        assert abs(gap[1]) == pytest.approx(0.5 * base.gripper.max_opening_m, abs=1e-6)  # ahead of a finger
    task = TaskConfig(mode="granular", layout=EpisodeLayout(ahead_m=0.07))
    assert scene_config(task).layout.ahead_m == 0.07


def test_clump_local_is_the_objects_body_frame_clump(table):
    c = table.clump_local("cube")
    assert c.shape == (table.clump_spheres(0)[0].shape[0], 3)
    # the 5 cm cube: its spheres' centres lie inside it, near its faces
    half, rc = 0.025, table.config.objects.sphere_radius_m
    assert half - 2 * rc < np.abs(c).max() < half
    c[:] = 0.0  # a copy: the scene's own is untouched
    assert np.abs(table.clump_local("cube")).max() > 0.01
    with pytest.raises(ConfigError, match="object = 'ball'"):
        table.clump_local("ball")
