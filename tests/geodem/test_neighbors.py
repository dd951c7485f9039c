"""Verlet lists against a brute-force reference (every pair within the cut-off, from the same positions).

One scene, two envs of 300 beads in a 0.1 m box whose neighbour grid is only 0.06 m tall, so that
the upper beads lie above the grid and go through its border cells: env 0 is the falling lattice,
env 1 a cloud thrown around with random velocities.
"""

import numpy as np
import pytest

import geodem
from geodem.config import GripperConfig, ObjectConfig

COUNT = 300
R = 0.007
F32_MARGIN = 1e-6  # pairs this close to the cut-off may fall either way in float32


def _brute_force_pairs(x: np.ndarray, cut: float, margin: float = 0.0):
    """Ordered pairs (i, j), i ≠ j, with |x_i − x_j| < cut, and the pairs within ``margin`` of the cut."""
    x = x.astype(np.float64)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    off = ~np.eye(len(x), dtype=bool)
    inside = {(int(i), int(j)) for i, j in zip(*np.nonzero((d < cut) & off))}
    ambiguous = {(int(i), int(j)) for i, j in zip(*np.nonzero((np.abs(d - cut) < margin) & off))}
    return inside, ambiguous


@pytest.fixture(scope="module")
def snapshots():
    """(list positions, pairs, positions, velocities) of both envs every 150 steps for 0.24 s."""
    cfg = geodem.SceneConfig(
        bed=geodem.BedConfig(count=COUNT, container_x_m=0.1, container_y_m=0.1, container_height_m=0.06),
        sim=geodem.SimConfig(num_envs=2, seed=3),
    )
    scene = geodem.Scene(cfg)
    rng = np.random.default_rng(11)
    x1 = scene.bead_positions()[1]
    scene.set_beads([1], x1, rng.normal(0.0, 0.4, x1.shape), rng.normal(0.0, 30.0, x1.shape))
    out = []
    for _ in range(16):
        scene.step(150)
        out.append([(scene.list_positions(e).copy(), scene.neighbor_pairs(e), scene.bead_positions()[e].copy(),
                     scene.bead_velocities()[e].copy()) for e in range(2)])
    return scene, out


def test_list_cutoff_is_two_radii_plus_skin(snapshots):
    scene, _ = snapshots
    assert scene.list_cutoff_m == pytest.approx(2 * R + 0.15 * 2 * R)


@pytest.mark.parametrize("env", [0, 1])
def test_lists_equal_brute_force_reference(snapshots, env):
    scene, out = snapshots
    cut = scene.list_cutoff_m
    n_rebuilds = 0
    prev = None
    for snap in out:
        x_ref, pairs, _, _ = snap[env]
        inside, ambiguous = _brute_force_pairs(x_ref, cut, F32_MARGIN)
        assert len(inside) > 2 * COUNT  # a dense bed: several neighbours per bead
        missing = (inside - pairs) - ambiguous
        extra = (pairs - inside) - ambiguous
        assert not missing, f"pairs within the cut-off not in the lists: {sorted(missing)[:5]}"
        assert not extra, f"pairs in the lists beyond the cut-off: {sorted(extra)[:5]}"
        assert all((j, i) in pairs for i, j in pairs - ambiguous)
        if prev is not None and not np.array_equal(prev, x_ref):
            n_rebuilds += 1
        prev = x_ref
    assert n_rebuilds >= 5  # the lists were rebuilt along the way, not checked once
    # part of the bed lies above the grid (border cells) and the comparison covered it
    assert (out[0][env][0][:, 2] > 0.06).sum() > 20


@pytest.mark.parametrize("env", [0, 1])
def test_overlapping_pairs_are_always_listed(snapshots, env):
    """Every pair in contact now is in the lists (built from older positions, within the skin)."""
    _, out = snapshots
    touching_seen = 0
    for snap in out:
        _, pairs, x, _ = snap[env]
        touching, ambiguous = _brute_force_pairs(x, 2 * R, F32_MARGIN)
        touching_seen += len(touching)
        missing = (touching - pairs) - ambiguous
        assert not missing, f"contacts missing from the lists: {sorted(missing)[:5]}"
    assert touching_seen > 1000


def test_list_positions_are_within_half_skin_of_current(snapshots):
    """The rebuild criterion: a bead that has moved more than skin/2 since its env's last build
    triggers a rebuild before the next force evaluation, so it is at most one substep further."""
    scene, out = snapshots
    half_skin = 0.5 * (scene.list_cutoff_m - 2 * R)
    for snap in out:
        for x_ref, _, x, v in snap:
            moved = np.linalg.norm(x.astype(np.float64) - x_ref, axis=1)
            one_step = np.linalg.norm(v.astype(np.float64), axis=1) * scene.dt
            assert (moved <= half_skin + one_step + 1e-7).all()


def test_bead_and_clump_sphere_lists_equal_brute_force():
    """A cube dropped into a 300-bead bed: each bead's own list of nearby clump spheres and each
    clump sphere's list of beads hold exactly the pairs within r + r_c + skin (list positions), the
    one the transpose of the other, and the bead–bead lists hold no clump sphere."""
    cfg = geodem.SceneConfig(bed=geodem.BedConfig(count=COUNT, container_x_m=0.1, container_y_m=0.1),
                             objects=ObjectConfig(shapes=("cube",)), sim=geodem.SimConfig(num_envs=1, seed=3))
    scene = geodem.Scene(cfg, progress=False)
    scene.set_object([0], "cube", (0.05, 0.05, 0.2), (0.9239, 0.3827, 0.0, 0.0))  # tilted 45° about x
    eng = scene._engine
    rc = cfg.objects.sphere_radius_m
    cut = R + rc + (scene.list_cutoff_m - 2 * R)
    seen, builds, prev = 0, 0, None
    for _ in range(10):
        scene.step(300)
        bead, clump = scene.contact_history(), eng.object_history()
        x_ref, cl_ref = bead["x_ref"][0], clump["cl_x_ref"][0][: len(scene.clump_spheres(0)[0])]
        d = np.linalg.norm(x_ref[:, None, :].astype(np.float64) - cl_ref[None, :, :], axis=-1)
        inside = {(int(i), int(s)) for i, s in zip(*np.nonzero(d < cut))}
        ambiguous = {(int(i), int(s)) for i, s in zip(*np.nonzero(np.abs(d - cut) < F32_MARGIN))}
        from_beads = {(i, int(bead["bc_nbr"][0, i, k])) for i in range(COUNT) for k in range(bead["bc_count"][0, i])}
        from_clump = {(int(clump["cl_nbr"][0, s, k]), s) for s in range(len(cl_ref))
                      for k in range(clump["cl_nbr_count"][0, s])}
        assert not (inside ^ from_beads) - ambiguous
        assert from_beads == from_clump
        assert all(j < COUNT for i, j in scene.neighbor_pairs(0))
        seen += len(inside)
        builds += prev is None or not np.array_equal(prev, x_ref)
        prev = x_ref
    assert seen > 200 and builds >= 3  # the cube sank into the bed and the lists were rebuilt
    assert scene.has_objects and scene.list_rebuilds()[0] >= builds - 1  # each new x_ref is a rebuild


def test_inactive_clump_spheres_touch_nothing():
    """Only the clump spheres marked active at a list build are evaluated until the next. A cube
    dropped on the floor beside a layer of 100 beads is gripped: the fingers come down on either
    side (one among the beads), turn, close and lift it. At every check no inactive sphere is
    within contact of a bead, a wall, the floor or a finger, nor holds a contact history; and the
    active set changes as the fingers and the object move."""
    cfg = geodem.SceneConfig(bed=geodem.BedConfig(count=100, container_x_m=0.2, container_y_m=0.2),
                             objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True),
                             sim=geodem.SimConfig(num_envs=1, seed=5))
    scene = geodem.Scene(cfg, progress=False)
    scene.set_gripper(None, (0.1, 0.15, 0.25), opening=0.09)
    scene.set_object([0], "cube", (0.1, 0.15, 0.05))
    eng, g = scene._engine, cfg.gripper
    rc = cfg.objects.sphere_radius_m
    checks, seen, active_sets = 0, {"bead": 0, "plane": 0, "finger": 0}, set()

    def check():
        nonlocal checks
        s_n = len(scene.clump_spheres(0)[0])
        p = scene.clump_spheres(0)[0].astype(np.float64)
        active = eng.state.cl_active.to_numpy()[0, :s_n].astype(bool)
        x = scene.bead_positions()[0].astype(np.float64)
        bead_gap = np.linalg.norm(p[:, None, :] - x[None, :, :], axis=-1).min(axis=1) - (R + rc)
        plane_gap = np.minimum.reduce([p[:, 2], p[:, 0], 0.2 - p[:, 0], p[:, 1], 0.2 - p[:, 1]]) - rc
        origins, _ = scene.finger_frames()
        finger_gap = (np.min([np.hypot(p[:, 0] - o[0], p[:, 1] - o[1]) for o in origins[0]], axis=0)
                      - (rc + g.finger_radius_m))
        for name, gap in (("bead", bead_gap), ("plane", plane_gap), ("finger", finger_gap)):
            assert (gap[~active] > -1e-6).all(), name
            seen[name] += int((gap[active] < 0).sum())
        hist = eng.object_history()
        for key in ("cl_plane_shear", "cl_finger_shear"):
            assert not hist[key][0, :s_n][~active].any(), key
        assert not eng.state.cl_finger_force.to_numpy()[0, :s_n][~active].any()
        active_sets.add(active.tobytes())
        checks += 1

    def run(n, chunk=37):
        while n > 0:
            scene.step(min(chunk, n))
            n -= chunk
            check()

    run(2000)
    run(scene.move_gripper(None, (0.0, 0.0, -0.24), speed=0.2))
    run(scene.move_gripper(None, (0.0, 0.0, 0.0), rotation=-0.1))
    scene.close_gripper(None)
    run(3000)
    z0 = scene.object_state()["x"][0, 2]
    run(scene.move_gripper(None, (0.0, 0.0, 0.05), speed=0.1))
    assert checks > 50 and len(active_sets) > 5
    assert all(v > 0 for v in seen.values()), seen  # every kind of contact happened among the active
    assert scene.object_state()["x"][0, 2] - z0 > 0.03  # the cube was lifted
