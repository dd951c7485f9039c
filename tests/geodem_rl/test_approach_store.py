"""The on-disk store of approach end states: exact round trips, misses, keys and damaged files."""

import numpy as np

from geodem_rl.approach_store import ApproachStore, approach_gripper, approach_key
from geodem_rl.config import TaskConfig


def _state(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    return {"x": rng.normal(size=(5, 3)).astype(np.float32), "nbr": rng.integers(0, 5, (5, 4), dtype=np.int32),
            "obj_free": np.int32(1), "object_name": "cube", "substeps": 1234, "bed_index": 3}


def test_states_and_misses_come_back_exactly_in_a_new_store(tmp_path):
    a = ApproachStore("k", folder=tmp_path)
    a[3], a[4] = _state(0), None
    b = ApproachStore("k", folder=tmp_path)  # a later process: nothing in memory
    assert 3 in b and 4 in b and 5 not in b and b.loaded == 2
    assert b[4] is None
    got, want = b[3], _state(0)
    assert set(got) == set(want)
    for k in ("object_name", "substeps", "bed_index"):
        assert type(got[k]) is type(want[k])
    for k in want:
        np.testing.assert_array_equal(np.asarray(got[k]), np.asarray(want[k]), err_msg=k)
        assert np.asarray(got[k]).dtype == np.asarray(want[k]).dtype


def test_memory_only_store_writes_nothing(tmp_path):
    a = ApproachStore("k", persist=False, folder=tmp_path / "s")
    a[1] = _state(1)
    assert 1 in a and not (tmp_path / "s").exists()
    assert 1 not in ApproachStore("k", folder=tmp_path / "s")


def test_a_damaged_file_is_a_cache_miss(tmp_path):
    (tmp_path / "bed-2.npz").write_bytes(b"not an npz")
    store = ApproachStore("k", folder=tmp_path)
    assert 2 not in store
    store[2] = _state(2)  # and is replaced by a good one
    assert ApproachStore("k", folder=tmp_path)[2]["substeps"] == 1234


def test_key_follows_what_the_approach_reads():
    t = TaskConfig(mode="granular")
    base = approach_key("bank", "cpu", t.layout, t.step_m, 6.0, t.force_filter)
    assert base == approach_key("bank", "cpu", t.layout, t.step_m, 6.0, t.force_filter)
    assert base != approach_key("bank2", "cpu", t.layout, t.step_m, 6.0, t.force_filter)
    assert base != approach_key("bank", "cuda", t.layout, t.step_m, 6.0, t.force_filter)
    assert base != approach_key("bank", "cpu", t.layout, t.step_m, 7.0, t.force_filter)
    assert base != approach_key("bank", "cpu", t.layout, t.step_m, 6.0, "net")


def test_key_leaves_out_what_only_a_grasp_reads():
    """Closing and lift speeds and the lift height come after the approach: grasps at other speeds
    start from the same stored approaches; the travel speed and the forces are the approach's own."""
    from dataclasses import replace

    from geodem_rl.config import scene_config

    g = scene_config(TaskConfig(mode="granular")).gripper
    key = approach_gripper(g)
    assert key == approach_gripper(replace(g, closing_speed_m_s=0.3, lift_speed_m_s=0.4, lift_height_m=0.1))
    for changed in (dict(travel_speed_m_s=0.1), dict(stall_force_n=25.0), dict(force_limit_n=10.0),
                    dict(finger_radius_m=0.01)):
        assert key != approach_gripper(replace(g, **changed))
