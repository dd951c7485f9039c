"""Half contact lists (each bead–bead pair evaluated once) against the full-list reference (each pair
evaluated from both beads): the same forces to round-off from the same state (in a bed, with
bead–bead rolling friction, from a restored bank bed), the same settled bed; and the whole-env
state round trip."""

from dataclasses import replace

import numpy as np
import pytest

import geodem
from geodem.config import MaterialConfig, ObjectConfig

BED = geodem.SceneConfig(bed=geodem.BedConfig(count=400, container_x_m=0.1, container_y_m=0.1),
                         sim=geodem.SimConfig(num_envs=2, seed=4))


def _lists(cfg, kind):
    return replace(cfg, sim=replace(cfg.sim, contact_lists=kind))


def _forces(scene, x0, v0, w0):
    """Per-bead force (N) and torque (N m) of the substep that took the beads from (x0, v0, w0)
    to their current state (symplectic Euler: v1 = v0 + (F/m + g) dt, w1 = w0 + τ/I dt)."""
    dt, m, inertia = scene.dt, scene.bead_mass_kg, scene.bead_inertia_kg_m2
    g = np.asarray(scene.config.sim.gravity_m_s2)
    f = (scene.bead_velocities().astype(np.float64) - v0) * (m / dt) - m * g
    t = (scene.bead_angular_velocities().astype(np.float64) - w0) * (inertia / dt)
    return f, t


def _one_substep_each(cfg, steps):
    """Run the half-list scene ``steps`` substeps, copy its beads and contact history into a
    full-list scene, advance both by one substep; return both scenes' forces and torques."""
    half, full = geodem.Scene(cfg), geodem.Scene(_lists(cfg, "full"))
    half.step(steps)
    x, v, w = half.bead_positions(), half.bead_velocities(), half.bead_angular_velocities()
    hist = half._engine.history()
    for e in range(cfg.sim.num_envs):
        for sc in (half, full):
            sc._engine.set_env(e, x[e], v[e], w[e], history={k: a[e] for k, a in hist.items()})
    out = []
    for sc in (half, full):
        sc.step(1)
        out.append(_forces(sc, x.astype(np.float64), v.astype(np.float64), w.astype(np.float64)))
    return out, hist


def _assert_round_off(a, b, scale):
    """Equal to f32 round-off: a contact's overlap δ = 2r − |d| (~1e-5 m) is the difference of two
    numbers ~2r, so one ulp of |d| (~1e-9 m) moves δ, and the contact force, by ~1e-4 of itself
    (measured: up to 1.2e-5 of the largest force)."""
    assert np.abs(a - b).max() <= 1e-4 * scale


def test_default_is_half_and_full_is_accepted():
    assert geodem.SimConfig().contact_lists == "half"
    with pytest.raises(geodem.ConfigError, match="sim.contact_lists"):
        geodem.Scene(_lists(BED, "both"))


def test_forces_in_a_bed_match_full_lists():
    (fh, th), (ff, tf) = _one_substep_each(BED, 400)[0]
    scale = np.abs(ff).max()
    assert scale > 10 * BED.sim.dt_s  # the beds press on each other: real contact forces were compared
    _assert_round_off(fh, ff, scale)
    _assert_round_off(th, tf, np.abs(tf).max())


def test_saved_history_holds_both_slots_of_a_pair():
    """A saved bed is the full lists' own: the two slots of a pair hold opposite histories."""
    _, hist = _one_substep_each(BED, 300)
    active = np.argwhere(np.abs(hist["shear"]).sum(axis=-1) > 0)
    assert len(active) > 400  # contacts with history
    for e, i, k in active[:: max(1, len(active) // 50)]:
        j = hist["nbr"][e, i, k]
        m = list(hist["nbr"][e, j, : hist["nbr_count"][e, j]]).index(i)
        np.testing.assert_array_equal(hist["shear"][e, j, m], -hist["shear"][e, i, k])


def test_rolling_friction_between_beads_matches_full_lists():
    cfg = replace(BED, bead=MaterialConfig(rolling_friction=0.1))
    (fh, th), (ff, tf) = _one_substep_each(cfg, 300)[0]
    _assert_round_off(fh, ff, np.abs(ff).max())
    assert np.abs(tf).max() > 0  # the beads spun: torques with a rolling part were compared
    _assert_round_off(th, tf, np.abs(tf).max())


def test_settled_bed_matches_full_lists():
    """Settled for 0.6 s from the same lattice, the two beds agree in height and packing (the
    ``phases`` driver gives the ``cpu`` driver's results bit for bit: test_bed.py)."""
    beds = [geodem.Scene(_lists(BED, kind)) for kind in ("half", "full")]
    for sc in beds:
        sc.step(6000)
    (xh, xf) = (sc.bead_positions().astype(np.float64) for sc in beds)
    r = BED.bed.bead_radius_m
    assert abs(xh[..., 2].mean() - xf[..., 2].mean()) < 0.05 * r  # packing: the same bed height
    assert abs(np.quantile(xh[..., 2], 0.9) - np.quantile(xf[..., 2], 0.9)) < 0.2 * r  # the same surface
    for sc in beds:
        assert (sc.kinetic_energy() / BED.bed.count < 1e-6).all()  # both came to rest


def test_restored_bed_matches_full_lists(tmp_path, monkeypatch):
    """A banked bed restored with its history (no list rebuild: the mirrors come from the restore)
    gives the same forces as the full lists given the same bed."""
    monkeypatch.setenv("GEODEM_CACHE", str(tmp_path))
    cfg = replace(BED, bed=replace(BED.bed, initial="settled", bank_size=2, settle_time_s=0.05))
    half, full = geodem.Scene(cfg), geodem.Scene(_lists(BED, "full"))
    half.reset([0, 1], beds=[1, 0])
    assert int(half._engine.state.n_need[None]) == 0
    for e, b in enumerate((1, 0)):
        bed = half._bank.bed(b)
        full._engine.set_env(e, bed["x"], bed["v"], bed["w"], history=bed)
    x, v, w = (a.astype(np.float64) for a in (half.bead_positions(), half.bead_velocities(),
                                              half.bead_angular_velocities()))
    for sc in (half, full):
        sc.step(1)
    (fh, th), (ff, tf) = (_forces(sc, x, v, w) for sc in (half, full))
    _assert_round_off(fh, ff, np.abs(ff).max())
    _assert_round_off(th, tf, np.abs(tf).max())


def test_env_state_round_trip_continues_bit_identically():
    """Scene.env_states / set_env_states: an env's whole state (beads, lists and histories, object,
    gripper and its motion, tactile), taken mid-push and put back, runs on exactly as it did."""
    from geodem.calibrate import calibration_scene_config

    small = geodem.BedConfig(count=2200, settle_time_s=0.6)  # the calibration tests' buried cube
    cfg = replace(calibration_scene_config(0, small), objects=ObjectConfig(shapes=("cube",)),
                  bed=replace(small, initial="settled", bank_size=1, gripper_inserted=True))
    sc = geodem.Scene(cfg, progress=False)
    sc.step(sc.move_gripper(None, (0.07, 0.0, 0.0)))  # through the bed, towards the cube
    saved = sc.env_states([0])
    sc.step(sc.move_gripper(None, (0.01, 0.0, 0.0), rotation=0.2))
    after = sc.env_states([0])[0]
    sc.step(sc.move_gripper(None, (0.0, 0.02, 0.0)))  # elsewhere, then back to the saved state
    sc.set_env_states([0], saved)
    sc.step(sc.move_gripper(None, (0.01, 0.0, 0.0), rotation=0.2))
    again = sc.env_states([0])[0]
    assert after.keys() == again.keys()
    for key in after:
        np.testing.assert_array_equal(after[key], again[key], err_msg=key)
    assert np.abs(after["bead_finger_shear"]).max() > 0  # beads pressed on the fingers: their histories were carried
    with pytest.raises(geodem.ConfigError, match="states"):
        sc.set_env_states([0], saved * 2)
