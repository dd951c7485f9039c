"""Beds: settling of a small lattice, env isolation, determinism, the on-disk bank of settled beds."""

import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import geodem
import geodem.engine as geodem_engine
from geodem.beds import bed_seed, cache_dir, lattice_positions

R = 0.007
D = 2 * R
L = 0.1  # box footprint, m
COUNT = 300
V_BEAD = 4.0 / 3.0 * math.pi * R**3

CFG3 = geodem.SceneConfig(
    bed=geodem.BedConfig(count=COUNT, container_x_m=L, container_y_m=L),
    sim=geodem.SimConfig(num_envs=3, seed=0),
)
SNAP_STEPS = (500, 2000, 10000)  # snapshots of a fresh run (10000 steps = 1 s)


def _state(scene):
    return scene.bead_positions(), scene.bead_velocities(), scene.bead_angular_velocities()


def _assert_same(a, b, envs=slice(None)):
    for u, w in zip(a, b):
        np.testing.assert_array_equal(u[envs], w[envs])


@pytest.fixture(scope="module")
def twin():
    """Two fresh 3-env scenes of the same config and seed, each run 1 s with different chunking."""
    a, b = geodem.Scene(CFG3), geodem.Scene(CFG3)
    snaps = {}
    initial = _state(a)
    done = 0
    for n in SNAP_STEPS:
        a.step(n - done)
        done = n
        snaps[n] = _state(a)
    b_snaps = {}
    b.step(500)
    b_snaps[500] = _state(b)
    b.step(1234)
    b.step(266)
    b_snaps[2000] = _state(b)
    for _ in range(8):
        b.step(1000)
    b_snaps[10000] = _state(b)
    return a, b, initial, snaps, b_snaps


# ------------------------------------------------------------------------------------------------
# A settled bed


def _slab_fraction(x, inset):
    """Solid fraction from the centres in 2d..(top − 1.5d) above the floor and more than ``inset``
    from the side walls: count · V_sphere / (area · slab height)."""
    x = x.astype(np.float64)
    z = x[:, 2]
    top = z.max() + R
    lo, hi = 2 * D, top - 1.5 * D
    sel = (z >= lo) & (z < hi)
    sel &= (x[:, 0] > inset) & (x[:, 0] < L - inset) & (x[:, 1] > inset) & (x[:, 1] < L - inset)
    return sel.sum() * V_BEAD / ((L - 2 * inset) ** 2 * (hi - lo))


def test_settled_bed_solid_fraction(twin):
    """Random close packing: 0.55–0.64 in the bulk.

    The box is only 7 bead diameters wide, and the first layer along each side wall is looser (the
    wall effect), so the bulk slab also keeps one diameter away from the side walls.
    """
    x = twin[3][10000][0]
    bulk = [_slab_fraction(x[e], inset=D) for e in range(3)]
    assert all(0.55 <= phi <= 0.64 for phi in bulk), bulk
    assert 0.55 <= np.mean(bulk) <= 0.64
    # the whole footprint (wall layer included) is looser, but still a packed bed
    whole = [_slab_fraction(x[e], inset=0.0) for e in range(3)]
    assert all(0.5 <= phi < b for phi, b in zip(whole, bulk)), (whole, bulk)
    # the bed is as deep as N V / (A φ) says, plus its rough top layer
    top = x[..., 2].max(axis=1) + R
    assert (top > COUNT * V_BEAD / (L * L * 0.64)).all() and (top < COUNT * V_BEAD / (L * L * 0.5) + D).all()


def test_settled_bed_comes_to_rest(twin):
    _, _, initial, snaps, _ = twin
    ke_per_bead = [np.asarray(_ke(s)) / COUNT for s in (snaps[500], snaps[10000])]
    assert (ke_per_bead[0] > 1e-6).all()  # it did fall
    assert (ke_per_bead[1] < 1e-8).all(), ke_per_bead[1]
    # and it fell: the top went down from the lattice's
    assert (snaps[10000][0][..., 2].max(axis=1) < initial[0][..., 2].max(axis=1) - D).all()


def _ke(state):
    x, v, w = (a.astype(np.float64) for a in state)
    m = 1050.0 * V_BEAD
    return 0.5 * m * (v**2).sum(axis=(1, 2)) + 0.5 * 0.4 * m * R * R * (w**2).sum(axis=(1, 2))


def test_scene_kinetic_energy_matches_state(twin):
    a = twin[0]
    np.testing.assert_allclose(a.kinetic_energy(), _ke(_state(a)), rtol=1e-6)


def test_settled_bed_stays_in_the_box(twin):
    x = twin[3][10000][0].astype(np.float64)
    tol = 0.1 * R  # resting overlap with a wall is microns
    assert (x[..., :2] >= R - tol).all() and (x[..., :2] <= L - R + tol).all()
    assert (x[..., 2] >= R - tol).all()


# ------------------------------------------------------------------------------------------------
# Determinism and drivers


def test_same_seed_is_bit_identical(twin):
    _, _, _, snaps, b_snaps = twin
    for n in SNAP_STEPS:  # also: step(n) chunking does not change the result
        _assert_same(snaps[n], b_snaps[n])


def test_each_env_starts_from_the_lattice_of_its_own_seeded_stream():
    """Env e of a scene seeded s starts at lattice_positions(bed, bed_seed(s, e)): envs and seeds
    differ only by their jitter."""
    for seed in (0, 1):
        x = geodem.Scene(replace(CFG3, sim=replace(CFG3.sim, seed=seed))).bead_positions()
        for e in range(CFG3.sim.num_envs):
            np.testing.assert_array_equal(x[e], lattice_positions(CFG3.bed, bed_seed(seed, e)).astype(np.float32))
    x0 = lattice_positions(CFG3.bed, bed_seed(0, 0))
    for other in (lattice_positions(CFG3.bed, bed_seed(1, 0)), lattice_positions(CFG3.bed, bed_seed(0, 1))):
        assert not np.array_equal(x0, other)
        assert np.abs(x0 - other).max() <= 2 * CFG3.bed.lattice_jitter_m


def test_fused_and_phase_drivers_are_bit_identical(twin):
    _, _, initial, snaps, _ = twin
    phases = geodem.Scene(CFG3, driver="phases")
    assert phases.driver == "phases" and twin[0].driver == "cpu"
    _assert_same(_state(phases), initial)
    phases.step(500)
    _assert_same(_state(phases), snaps[500])
    phases.step(1500)
    _assert_same(_state(phases), snaps[2000])


@pytest.fixture(scope="module")
def single():
    return geodem.Scene(replace(CFG3, sim=replace(CFG3.sim, num_envs=1)))


def test_thread_count_does_not_change_the_result(single, tmp_path):
    """The same run with one CPU thread in a fresh process is bit-identical to this session's."""
    out = tmp_path / "one-thread.npy"
    code = (
        "import numpy as np, geodem\n"
        "geodem.init(arch='cpu', threads=1)\n"
        "cfg = geodem.SceneConfig(bed=geodem.BedConfig(count=300, container_x_m=0.1, container_y_m=0.1),\n"
        "                         sim=geodem.SimConfig(num_envs=1, seed=0))\n"
        "scene = geodem.Scene(cfg)\n"
        "scene.step(600)\n"
        f"np.save({str(out)!r}, np.concatenate([scene.bead_positions(), scene.bead_velocities()]))\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("GEODEM_")}
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert single.config == replace(CFG3, sim=replace(CFG3.sim, num_envs=1))
    single.reset()
    single.step(600)
    np.testing.assert_array_equal(np.load(out), np.concatenate([single.bead_positions(), single.bead_velocities()]))


# ------------------------------------------------------------------------------------------------
# Env isolation


def test_reset_of_one_env_leaves_the_others_untouched(twin):
    a, b, initial, snaps, _ = twin
    a.reset()
    b.reset()
    _assert_same(_state(a), initial)  # a reset restores the initial lattice of every env
    a.step(700)
    b.step(700)
    a.reset([1])
    x, v, w = _state(a)
    lattice = lattice_positions(CFG3.bed, bed_seed(CFG3.sim.seed, 1)).astype(np.float32)
    np.testing.assert_array_equal(x[1], lattice)
    np.testing.assert_array_equal(v[1], 0.0)
    np.testing.assert_array_equal(w[1], 0.0)
    assert list(a.substeps) == [700, 0, 700]
    a.step(500)
    b.step(500)
    _assert_same(_state(a), _state(b), envs=[0, 2])  # as if env 1 had never been reset
    # env 1 started afresh and evolves exactly as a fresh env does
    for u, s in zip(_state(a), snaps[500]):
        np.testing.assert_array_equal(u[1], s[1])
    assert not np.array_equal(_state(a)[0][1], _state(b)[0][1])


def test_envs_at_the_same_place_do_not_interact(twin, single):
    """Env 0 and env 1 hold beads at the same coordinates moving differently: each one evolves
    exactly as it does alone in a one-env scene."""
    a = twin[0]
    rng = np.random.default_rng(5)
    x = lattice_positions(CFG3.bed, bed_seed(9, 0))
    v = rng.normal(0.0, 0.3, (2,) + x.shape)
    w = rng.normal(0.0, 20.0, (2,) + x.shape)
    a.set_beads([0, 1], x, v, w)
    a.step(400)
    together = _state(a)
    assert not np.array_equal(together[0][0], together[0][1])
    for e in (0, 1):
        single.set_beads([0], x, v[e], w[e])
        single.step(400)
        for u, s in zip(_state(single), together):
            np.testing.assert_array_equal(u[0], s[e])


def test_set_beads_broadcasts_one_bed_to_several_envs(twin):
    a = twin[0]
    x = lattice_positions(CFG3.bed, bed_seed(4, 0))
    a.set_beads([0, 2], x)
    pos = a.bead_positions()
    np.testing.assert_array_equal(pos[0], x.astype(np.float32))
    np.testing.assert_array_equal(pos[2], x.astype(np.float32))
    np.testing.assert_array_equal(a.bead_velocities()[[0, 2]], 0.0)
    # torch views have the same values
    np.testing.assert_array_equal(a.bead_positions_torch().numpy(), pos)
    np.testing.assert_array_equal(a.bead_velocities_torch().numpy(), a.bead_velocities())


# ------------------------------------------------------------------------------------------------
# Bank of settled beds

BANK_CFG = geodem.SceneConfig(
    bed=geodem.BedConfig(count=50, container_x_m=0.07, container_y_m=0.07, initial="settled", bank_size=2,
                         settle_time_s=0.2),
    sim=geodem.SimConfig(num_envs=3, seed=2),
)


def _bank_files():
    d = cache_dir()
    return sorted(d.glob("bed-*.npz")) if d.exists() else []


@pytest.fixture(scope="module")
def banked():
    before = set(_bank_files())
    scene = geodem.Scene(BANK_CFG, progress=False)
    new = sorted(set(_bank_files()) - before)
    return scene, new, scene.bed_index.copy()


def test_bank_is_built_under_the_cache(banked, tmp_path_factory):
    scene, new, _ = banked
    assert len(new) == 1
    path = new[0]
    assert path.parent == cache_dir() and str(path).startswith(str(tmp_path_factory.getbasetemp()))
    with np.load(path) as data:
        assert data["x"].shape == (2, 50, 3)
        for key in ("v", "w", "nbr_count", "nbr", "shear", "wall_shear", "x_ref"):
            assert key in data.files
        x = data["x"]
        ke = 0.5 * 1050.0 * V_BEAD * (data["v"].astype(np.float64) ** 2).sum(axis=(1, 2))
    # the two banked beds differ and have settled (0.2 s) into the box
    assert not np.array_equal(x[0], x[1])
    assert (x[..., 2] < 3 * D + R).all() and (x[..., 2] > R - 0.1 * R).all()
    assert (ke / 50 < 1e-5).all()


def test_reset_restores_a_banked_bed_exactly(banked):
    scene, new, _ = banked
    with np.load(new[0]) as data:
        bank = {k: data[k] for k in ("x", "v", "w")}
    for _ in range(2):
        for e in range(scene.num_envs):
            b = int(scene.bed_index[e])
            assert b in (0, 1)
            for got, key in zip(_state(scene), ("x", "v", "w")):
                np.testing.assert_array_equal(got[e], bank[key][b])
        scene.step(200)
        assert not np.array_equal(scene.bead_positions()[0], bank["x"][scene.bed_index[0]])
        scene.reset()
    # a restored bed (contact history included) carries on the same way in every env that drew it
    scene.reset()
    scene.step(300)
    x = scene.bead_positions()
    pairs = [(e, f) for e in range(3) for f in range(e + 1, 3) if scene.bed_index[e] == scene.bed_index[f]]
    assert pairs  # 3 envs, 2 beds
    for e, f in pairs:
        np.testing.assert_array_equal(x[e], x[f])


def test_second_scene_loads_the_bank(banked):
    scene, new, _ = banked
    before = _bank_files()
    mtime = new[0].stat().st_mtime_ns
    with np.load(new[0]) as data:
        bank_x = data["x"].copy()
    again = geodem.Scene(BANK_CFG, progress=False)
    assert _bank_files() == before and new[0].stat().st_mtime_ns == mtime  # nothing rebuilt or rewritten
    x = again.bead_positions()
    for e in range(again.num_envs):
        np.testing.assert_array_equal(x[e], bank_x[again.bed_index[e]])
    # the bank draw is seeded: the same envs get the same beds as the first scene did at its start
    np.testing.assert_array_equal(again.bed_index, banked[2])


def test_bank_file_name_depends_on_seed_material_and_physics():
    from geodem.beds import _bank_key

    base = _bank_key(BANK_CFG)
    assert _bank_key(BANK_CFG) == base
    changed = [
        replace(BANK_CFG, sim=replace(BANK_CFG.sim, seed=3)),
        replace(BANK_CFG, bead=replace(BANK_CFG.bead, restitution=0.6)),
        replace(BANK_CFG, wall=replace(BANK_CFG.wall, sliding_friction=0.3)),
        replace(BANK_CFG, bed=replace(BANK_CFG.bed, settle_time_s=0.3)),
        replace(BANK_CFG, bed=replace(BANK_CFG.bed, count=49)),
        replace(BANK_CFG, sim=replace(BANK_CFG.sim, dt_s=5e-5)),
        replace(BANK_CFG, sim=replace(BANK_CFG.sim, gravity_m_s2=(0.0, 0.0, -9.8))),
    ]
    keys = [_bank_key(c) for c in changed]
    assert base not in keys and len(set(keys)) == len(keys)
    # what a bed does not depend on keeps the file: the number of envs drawing from it
    assert _bank_key(replace(BANK_CFG, sim=replace(BANK_CFG.sim, num_envs=7))) == base


def test_bank_key_keeps_the_gripper_geometry_but_not_its_motion():
    from geodem.beds import _bank_key
    from geodem.config import GripperConfig, ObjectConfig

    cfg = replace(BANK_CFG, objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True))
    base = _bank_key(cfg)
    # a settling bed feels where the fingers are, not how hard or fast they will move
    g = cfg.gripper
    assert _bank_key(replace(cfg, gripper=replace(g, force_limit_n=10.0, stall_force_n=15.0,
                                                  travel_speed_m_s=0.2, lift_speed_m_s=0.2))) == base
    assert _bank_key(replace(cfg, gripper=replace(g, finger_radius_m=0.012))) != base
    assert _bank_key(replace(cfg, gripper=replace(g, max_opening_m=0.12))) != base


def test_bank_key_follows_the_scene_layout():
    """A bank is settled with its scene's episode layout (where the object and the gripper start), so
    a task with another layout gets beds of its own; the default layout keeps the existing files."""
    from geodem.beds import _bank_key
    from geodem.config import GripperConfig, ObjectConfig
    from geodem.layout import EpisodeLayout

    cfg = replace(BANK_CFG, objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True))
    base = _bank_key(cfg)
    assert _bank_key(replace(cfg, layout=EpisodeLayout())) == base
    assert _bank_key(replace(cfg, layout=EpisodeLayout(ahead_m=0.07))) != base
    assert _bank_key(replace(cfg, layout=EpisodeLayout(lateral_m=0.0))) != base


def test_a_larger_bank_begins_with_the_smaller_banks_beds(banked):
    # bed i settles from its own seeded stream, alone in its env: it does not depend on the bank's
    # size, so evaluations of 10 and 50 trials per object start their first 10 trials alike
    bigger = replace(BANK_CFG, bed=replace(BANK_CFG.bed, bank_size=3))
    before = set(_bank_files())
    geodem.Scene(bigger, progress=False)
    new = sorted(set(_bank_files()) - before)
    assert len(new) == 1
    with np.load(banked[1][0]) as a, np.load(new[0]) as b:
        assert b["x"].shape[0] == 3
        for key in a.files:
            np.testing.assert_array_equal(b[key][:2], a[key], err_msg=key)
        assert not np.array_equal(b["x"][2], b["x"][0]) and not np.array_equal(b["x"][2], b["x"][1])


def test_other_seed_builds_another_bank_file(banked):
    before = set(_bank_files())
    other = geodem.Scene(replace(BANK_CFG, sim=replace(BANK_CFG.sim, seed=3)), progress=False)
    new = sorted(set(_bank_files()) - before)
    assert len(new) == 1
    with np.load(banked[1][0]) as a, np.load(new[0]) as b:
        assert not np.array_equal(a["x"], b["x"])
    assert other.bead_positions().shape == (3, 50, 3)


@pytest.mark.parametrize("driver,block_items", [("cpu", None), ("cpu", 1), ("phases", None)])
def test_stepping_a_subset_of_envs_matches_stepping_all(twin, driver, block_items, monkeypatch):
    """Envs left out of a step keep their state and clock; the stepped ones (odd substep counts
    included, so the double buffers flip for some envs only) evolve exactly as in a full step —
    also when the CPU driver runs them one env per block (``block_items`` = 1)."""
    if block_items is not None:
        monkeypatch.setattr(geodem_engine, "_BLOCK_ITEMS", block_items)
    _, _, initial, snaps, _ = twin
    scene = geodem.Scene(CFG3, driver=driver)
    scene.step(123, env_ids=[1])
    x, v, w = _state(scene)
    np.testing.assert_array_equal(x[[0, 2]], initial[0][[0, 2]])  # untouched
    assert list(scene.substeps) == [0, 123, 0]
    scene.step(500 - 123, env_ids=[1])
    scene.step(250, env_ids=[2, 0])
    scene.step(250, env_ids=[0, 2])
    for u, s in zip(_state(scene), snaps[500]):
        np.testing.assert_array_equal(u, s)
    assert list(scene.substeps) == [500, 500, 500]
    with pytest.raises(geodem.ConfigError, match="env_ids"):
        scene.step(1, env_ids=[3])


def test_a_bed_restored_after_running_steps_as_one_restored_fresh(banked):
    """Restoring a banked bed into an env that has already run (its lists built for another bed)
    gives the same motion as restoring it into a fresh scene: the half lists' mirror slots are derived
    again from the restored lists (they were left stale when no rebuild was pending)."""
    scene, _, _ = banked
    scene.reset(beds=[0, 1, 0])
    scene.step(150)  # the envs' lists and mirrors now belong to these runs
    scene.reset(beds=[1, 0, 1])
    scene.step(100)
    fresh = geodem.Scene(BANK_CFG, progress=False)
    fresh.reset(beds=[1, 0, 1])
    fresh.step(100)
    np.testing.assert_array_equal(scene.bead_positions(), fresh.bead_positions())
