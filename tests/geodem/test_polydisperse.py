"""Beads of their own sizes (``bed.sizes``): each pair's contact law uses the pair's effective radius
and mass, checked against the monodisperse formula for equal radii and against a hand computation
for unequal ones; a binary collision of unequal beads keeps the material's restitution (which holds
only with the pair's effective mass); a bidisperse bed settles and is banked with its radii.
(Monodisperse scenes are unchanged bit for bit: tests/geodem/test_golden_hashes.py.)"""

import math

import numpy as np
import pytest

import geodem
from geodem import ConfigError
from geodem.config import BeadSizes
from geodem.contact import pair_law

R_BIG, R_SMALL = 0.007, 0.004
DT = 1e-5


def _pair_scene(num_envs=3):
    cfg = geodem.SceneConfig(
        bed=geodem.BedConfig(count=2, container_x_m=0.1, container_y_m=0.1, container_height_m=0.1, floor=False,
                             walls=False, sizes=BeadSizes(radii_m=(R_SMALL, R_BIG), fractions=(0.5, 0.5))),
        sim=geodem.SimConfig(dt_s=DT, num_envs=num_envs, gravity_m_s2=(0.0, 0.0, 0.0)),
    )
    return geodem.Scene(cfg, progress=False)


def _mass(cfg, r):
    return cfg.bead.density_kg_m3 * 4.0 / 3.0 * math.pi * r**3


def _normal_force(cfg, r1, r2, delta, v_approach):
    """Hertz with damping on one contact by hand: k_n = 4/3 E* √(R* δ), γ_n = −2 √(5/6) β √(2 E* √(R* δ) m*),
    F = k_n δ + γ_n v_n (v_n the approach speed), R* = r1 r2 / (r1 + r2), m* = m1 m2 / (m1 + m2)."""
    law = pair_law(cfg.bead, cfg.bead, r_star=1.0, m_star=1.0)  # its E* and damping factor
    r_star = r1 * r2 / (r1 + r2)
    m1, m2 = _mass(cfg, r1), _mass(cfg, r2)
    m_star = m1 * m2 / (m1 + m2)
    sq = math.sqrt(r_star * delta)
    return 4.0 / 3.0 * law.e_star * sq * delta + law.damp * math.sqrt(2.0 * law.e_star * sq * m_star) * v_approach


@pytest.fixture(scope="module")
def pairs():
    """env 0: unequal beads overlapping 20 µm, approaching at 0.1 m/s; env 1: equal beads (the
    large radius) likewise; env 2: unequal beads colliding head on from afar. One substep for envs 0–1."""
    sc = _pair_scene()
    delta, v = 2e-5, 0.1
    c = np.array([0.05, 0.05, 0.05])
    x = np.zeros((3, 2, 3))
    vel = np.zeros((3, 2, 3))
    radii = np.array([[R_BIG, R_SMALL], [R_BIG, R_BIG], [R_BIG, R_SMALL]])
    for e in (0, 1):
        x[e] = [c, c + [radii[e].sum() - delta, 0.0, 0.0]]
        vel[e] = [[0.5 * v, 0, 0], [-0.5 * v, 0, 0]]
    x[2] = [c - [0.02, 0, 0], c + [0.02, 0, 0]]
    vel[2] = [[0.5, 0, 0], [-0.5, 0, 0]]
    sc.set_beads(range(3), x, vel, radii=radii)
    sc.step(1)
    out = {"v1": sc.bead_velocities().astype(np.float64), "radii": sc.bead_radii(), "delta": delta, "v": v}
    sc.step(8000, env_ids=[2])  # long past the contact
    out["v_after"] = sc.bead_velocities().astype(np.float64)[2]
    return sc, out


def test_unequal_beads_feel_the_hand_computed_force(pairs):
    sc, out = pairs
    cfg = sc.config
    np.testing.assert_allclose(out["radii"][0], [R_BIG, R_SMALL], rtol=1e-6)
    # after one substep: Δv_i = ∓F dt / m_i (the law sees the overlap and the approach speed of the substep's start)
    f = _normal_force(cfg, R_BIG, R_SMALL, out["delta"], out["v"])
    dv = out["v1"][0, :, 0] - np.array([0.5, -0.5]) * out["v"]
    np.testing.assert_allclose(dv, [-f * DT / _mass(cfg, R_BIG), f * DT / _mass(cfg, R_SMALL)], rtol=2e-3)
    assert abs(dv[0] * _mass(cfg, R_BIG) + dv[1] * _mass(cfg, R_SMALL)) < 1e-3 * f * DT  # momentum


def test_equal_radii_follow_the_monodisperse_formula(pairs):
    sc, out = pairs
    cfg = sc.config
    m = _mass(cfg, R_BIG)
    law = pair_law(cfg.bead, cfg.bead, r_star=0.5 * R_BIG, m_star=0.5 * m)  # the monodisperse scene's bead law
    sq = math.sqrt(law.r_star * out["delta"])
    f = 4.0 / 3.0 * law.e_star * sq * out["delta"] + law.damp * math.sqrt(2.0 * law.e_star * sq * law.m_star) * out["v"]
    dv = out["v1"][1, :, 0] - np.array([0.5, -0.5]) * out["v"]
    np.testing.assert_allclose(dv, [-f * DT / m, f * DT / m], rtol=2e-3)


def test_a_collision_of_unequal_beads_keeps_the_restitution(pairs):
    sc, out = pairs
    m1, m2 = _mass(sc.config, R_BIG), _mass(sc.config, R_SMALL)
    v = out["v_after"][:, 0]
    assert v[0] < v[1]  # they separated
    e = (v[1] - v[0]) / 1.0  # relative speed after / before (1 m/s)
    assert e == pytest.approx(sc.config.bead.restitution, rel=0.03)
    assert m1 * v[0] + m2 * v[1] == pytest.approx(0.5 * (m1 - m2), rel=1e-4)  # momentum


def test_a_bidisperse_bed_settles_and_is_banked():
    sizes = BeadSizes(radii_m=(0.005, 0.007), fractions=(0.5, 0.5))
    bed = geodem.BedConfig(count=240, container_x_m=0.1, container_y_m=0.1, container_height_m=0.2, sizes=sizes,
                           initial="settled", bank_size=2, settle_time_s=0.4)
    cfg = geodem.SceneConfig(bed=bed, sim=geodem.SimConfig(num_envs=2))
    sc = geodem.Scene(cfg, progress=False)
    assert sc.bank_size == 2
    r = sc.bead_radii().astype(np.float64)
    assert sorted(np.unique(np.round(r[0], 6))) == [0.005, 0.007] and (r[0] == np.float32(0.005)).sum() == 120
    x = sc.bead_positions().astype(np.float64)
    assert (x[..., 2] > r - 0.2 * r).all()  # on the floor, not through it
    assert (sc.kinetic_energy() / 240 < 1e-6).all()  # nearly at rest (mean speed below ~3 cm/s)
    # the bank keeps each bed's radii: a second scene restores the same beds
    again = geodem.Scene(cfg, progress=False)
    np.testing.assert_array_equal(again.bead_radii(), sc.bead_radii())
    from dataclasses import replace

    from geodem.beds import _bank_key

    assert _bank_key(replace(cfg, bed=replace(bed, sizes=None))) != sc.bank_key  # the sizes are in the key


def test_bad_sizes_name_the_field():
    with pytest.raises(ConfigError, match=r"bed.sizes.radii_m"):
        geodem.config.validate(geodem.SceneConfig(bed=geodem.BedConfig(sizes=BeadSizes(radii_m=(0.005, 0.009)))))
    with pytest.raises(ConfigError, match=r"bed.sizes.fractions"):
        geodem.config.validate(geodem.SceneConfig(bed=geodem.BedConfig(sizes=BeadSizes(fractions=(0.5, 0.4)))))
    with pytest.raises(ConfigError, match=r"sim.contact_lists"):
        geodem.config.validate(geodem.SceneConfig(bed=geodem.BedConfig(sizes=BeadSizes()),
                                                  sim=geodem.SimConfig(contact_lists="full")))
