"""Configuration errors name their field; run-time guards stop a run that went wrong."""

import math
import re
from dataclasses import replace

import numpy as np
import pytest

import geodem
from geodem import BedConfig, ConfigError, MaterialConfig, SceneConfig, SimConfig, SimulationError

NAN = float("nan")
INF = float("inf")
BASE = SceneConfig(bed=BedConfig(count=27, container_x_m=0.1, container_y_m=0.1, container_height_m=0.1))


def _with(section: str, **changes) -> SceneConfig:
    return replace(BASE, **{section: replace(getattr(BASE, section), **changes)})


BAD = [
    # materials (bead and wall alike)
    ("bead", "youngs_modulus_pa", 0.0),
    ("bead", "youngs_modulus_pa", -5e6),
    ("bead", "youngs_modulus_pa", NAN),
    ("bead", "poisson_ratio", 0.5),
    ("bead", "poisson_ratio", 0.7),
    ("bead", "poisson_ratio", -0.1),
    ("bead", "restitution", 0.0),
    ("bead", "restitution", 1.01),
    ("bead", "restitution", NAN),
    ("bead", "sliding_friction", -0.1),
    ("bead", "sliding_friction", INF),
    ("bead", "rolling_friction", -0.01),
    ("bead", "density_kg_m3", 0.0),
    ("bead", "density_kg_m3", NAN),
    ("wall", "poisson_ratio", 0.5),
    ("wall", "restitution", 0.0),
    ("wall", "restitution", 2.0),
    ("wall", "sliding_friction", -1.0),
    ("wall", "youngs_modulus_pa", INF),
    # bed
    ("bed", "bead_radius_m", 0.0),
    ("bed", "bead_radius_m", -0.007),
    ("bed", "bead_radius_m", NAN),
    ("bed", "count", -1),
    ("bed", "count", 2.5),
    ("bed", "count", 27.0),
    ("bed", "count", True),
    ("bed", "count", "27"),
    ("bed", "container_x_m", 0.01),  # ≤ 2r
    ("bed", "container_y_m", NAN),
    ("bed", "container_height_m", 0.0),
    ("bed", "lattice_gap_m", -0.001),
    ("bed", "lattice_jitter_m", 0.0003),  # > gap / 2 = 0.00025
    ("bed", "lattice_jitter_m", -0.0001),
    ("bed", "initial", "random"),
    ("bed", "initial", None),
    ("bed", "bank_size", 0),
    ("bed", "bank_size", 1.5),
    ("bed", "settle_time_s", 0.0),
    ("bed", "settle_time_s", NAN),
    ("bed", "lattice", (3, 3)),
    ("bed", "lattice", (3, 0, 3)),
    ("bed", "lattice", (3.0, 3, 3)),
    # sim
    ("sim", "dt_s", 0.0),
    ("sim", "dt_s", -1e-4),
    ("sim", "dt_s", NAN),
    ("sim", "num_envs", 0),
    ("sim", "num_envs", 1.0),
    ("sim", "seed", -1),
    ("sim", "gravity_m_s2", (0.0, 0.0, NAN)),
    ("sim", "gravity_m_s2", (0.0, -9.81)),
    ("sim", "dt_safety", 0.0),
    ("sim", "dt_safety", 1.5),
    ("sim", "skin_fraction", 0.0),
    ("sim", "skin_fraction", NAN),
    ("sim", "max_neighbors", 0),
    ("sim", "max_neighbors", 129),
    ("sim", "max_neighbors", 2.5),
    ("sim", "max_speed_m_s", 0.0),
    ("sim", "max_speed_m_s", NAN),
    ("sim", "max_overlap_fraction", 0.0),
    ("sim", "max_overlap_fraction", 1.5),
    # layout (where a fresh bed's object and gripper start)
    ("layout", "ahead_m", 0.0),
    ("layout", "lateral_m", -0.01),
    ("layout", "start_x_frac", 1.5),
    ("layout", "shake_cycles", 2.5),
    ("layout", "pose", "upside-down"),
]


@pytest.mark.parametrize("section, name, value", BAD, ids=[f"{s}.{n}={v!r}" for s, n, v in BAD])
def test_bad_field_raises_config_error_naming_it(section, name, value):
    field = f"{section}.{name}"
    cfg = _with(section, **{name: value})
    with pytest.raises(ConfigError, match=re.escape(field)):
        geodem.config.validate(cfg)
    # the Scene rejects it before building anything
    with pytest.raises(ConfigError, match=re.escape(field)):
        geodem.Scene(cfg)


def test_config_error_is_a_value_error_with_the_allowed_range():
    with pytest.raises(ValueError, match=r"bead\.poisson_ratio = 0\.5 .*allowed \[0, 0\.5\)"):
        geodem.Scene(_with("bead", poisson_ratio=0.5))


def test_valid_edges_are_accepted():
    for cfg in (
        _with("bead", restitution=1.0, poisson_ratio=0.0, sliding_friction=0.0),
        _with("bed", count=0),
        _with("bed", lattice_jitter_m=0.00025),  # exactly gap / 2
        _with("sim", max_neighbors=128, dt_safety=1.0, max_overlap_fraction=1.0),
    ):
        geodem.config.validate(cfg)


def test_rayleigh_time_step_formula():
    m = MaterialConfig()
    g = m.youngs_modulus_pa / (2 * (1 + m.poisson_ratio))
    expected = math.pi * 0.007 * math.sqrt(m.density_kg_m3 / g) / (0.1631 * m.poisson_ratio + 0.8766)
    t_r = geodem.rayleigh_time_step(0.007, m)
    assert t_r == pytest.approx(expected, rel=1e-12)
    assert t_r == pytest.approx(5.55e-4, rel=0.005)
    # scaling: ∝ R, ∝ 1/√E
    assert geodem.rayleigh_time_step(0.014, m) == pytest.approx(2 * t_r, rel=1e-12)
    assert geodem.rayleigh_time_step(0.007, replace(m, youngs_modulus_pa=4 * m.youngs_modulus_pa)) == \
        pytest.approx(t_r / 2, rel=1e-12)


def test_time_step_above_the_stable_step():
    limit = 0.3 * geodem.rayleigh_time_step(0.007, MaterialConfig())  # ≈ 1.66e-4 s
    geodem.config.validate(_with("sim", dt_s=0.99 * limit))
    with pytest.raises(ConfigError, match=r"sim\.dt_s .*Rayleigh"):
        geodem.Scene(_with("sim", dt_s=1.01 * limit))
    with pytest.raises(ConfigError, match=r"sim\.dt_s"):
        geodem.Scene(_with("sim", dt_s=2e-4))
    # a softer bead allows a larger step; a smaller safety factor forbids the default one
    geodem.config.validate(replace(_with("sim", dt_s=2e-4), bead=MaterialConfig(youngs_modulus_pa=2e6)))
    with pytest.raises(ConfigError, match=r"sim\.dt_s"):
        geodem.Scene(_with("sim", dt_safety=0.15))


def test_lattice_that_does_not_fit():
    with pytest.raises(ConfigError, match=r"bed\.container_x_m"):
        geodem.Scene(_with("bed", lattice=(7, 2, 2), count=28))  # 7 × 14.5 mm rows in a 0.1 m box
    with pytest.raises(ConfigError, match=r"bed\.container_y_m"):
        geodem.Scene(_with("bed", lattice=(2, 7, 2), count=28))
    with pytest.raises(ConfigError, match=r"bed\.count"):
        geodem.Scene(_with("bed", lattice=(2, 2, 2), count=9))  # more beads than sites
    geodem.config.validate(_with("bed", lattice=(6, 6, 1), count=36))  # the largest row that fits


def test_not_a_scene_config():
    with pytest.raises(ConfigError, match="SceneConfig"):
        geodem.Scene(BedConfig())


def test_unknown_driver():
    with pytest.raises(ConfigError, match="driver"):
        geodem.Scene(BASE, driver="gpu")


# ------------------------------------------------------------------------------------------------
# Guards and input checks on a built scene: two envs of 27 beads, at most 2 neighbours per bead


@pytest.fixture(scope="module")
def guarded():
    return geodem.Scene(_with("sim", num_envs=2, max_neighbors=2))


def _spread(n=27):
    """n beads 30 mm apart (no neighbour within the list cut-off), well inside the box."""
    g = np.array([0.02, 0.05, 0.08])
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)[:n].copy()


def test_spread_beads_run_fine(guarded):
    guarded.set_beads(None, _spread())
    guarded.step(20)
    assert guarded.substeps.tolist() == [20, 20]


def test_neighbor_list_overflow(guarded):
    guarded.reset()  # the 3 × 3 × 3 lattice: up to 6 neighbours within the cut-off, capacity 2
    with pytest.raises(SimulationError,
                       match=r"sim\.max_neighbors = 2 \(up to [3-6]\); raise sim\.max_neighbors to at least [3-6]"):
        guarded.step(1)


def test_deep_overlap_between_beads(guarded):
    x = _spread()
    x[1] = x[0] + [2 * 0.007 - 0.7 * 0.007, 0.0, 0.0]  # overlap 0.7 r > 0.5 r
    guarded.set_beads([0], _spread())
    guarded.set_beads([1], x)
    with pytest.raises(SimulationError,
                       match=r"bead 0 of env 1 overlaps .*sim\.max_overlap_fraction.*largest overlap 0\.0049"):
        guarded.step(10)


def test_deep_overlap_with_the_floor(guarded):
    x = _spread()
    x[5, 2] = 0.3 * 0.007  # 0.7 r into the floor
    guarded.set_beads(None, x)
    with pytest.raises(SimulationError, match=r"bead 5 of env 0 overlaps .*sim\.max_overlap_fraction"):
        guarded.step(1)


def test_speed_guard(guarded):
    v = np.zeros((27, 3))
    v[3] = [0.0, 25.0, 0.0]  # above sim.max_speed_m_s = 20
    guarded.set_beads([0], _spread())
    guarded.set_beads([1], _spread(), v)
    with pytest.raises(SimulationError,
                       match=r"bead 3 of env 1 went faster than sim\.max_speed_m_s = 20 m/s \(largest speed 25 m/s\)"):
        guarded.step(5)


def test_a_tripped_guard_stops_only_its_env(guarded):
    """The other env runs all its substeps, bit for bit as without the trip; the error comes after."""
    guarded.set_beads(None, _spread())
    guarded.step(30)
    clean = guarded.bead_positions()[0].copy()
    v = np.zeros((27, 3))
    v[3] = [0.0, 25.0, 0.0]  # env 1 trips the speed guard on its first substep
    guarded.set_beads([0], _spread())
    guarded.set_beads([1], _spread(), v)
    with pytest.raises(SimulationError, match="env 1") as err:
        guarded.step(30)
    assert err.value.env == 1 and err.value.envs == [1]
    assert guarded.substeps[0] == 30 and guarded.substeps[1] < 30
    np.testing.assert_array_equal(guarded.bead_positions()[0], clean)


def test_scene_runs_again_after_a_guard(guarded):
    v = np.zeros((27, 3))
    v[3] = [0.0, 25.0, 0.0]
    guarded.set_beads(None, _spread(), v)
    with pytest.raises(SimulationError):
        guarded.step(1)
    guarded.set_beads(None, _spread())
    guarded.step(10)  # the guard was cleared
    x = guarded.bead_positions()
    np.testing.assert_allclose(x[..., :2], np.broadcast_to(_spread()[:, :2], x[..., :2].shape), atol=1e-7)


@pytest.mark.parametrize("bad", [NAN, INF])
def test_non_finite_input_to_set_beads(guarded, bad):
    x = _spread()
    x[4, 1] = bad
    with pytest.raises(ConfigError, match="positions contains NaN or inf"):
        guarded.set_beads([0], x)
    v = np.zeros((27, 3))
    v[0, 0] = bad
    with pytest.raises(ConfigError, match="velocities contains NaN or inf"):
        guarded.set_beads([0], _spread(), v)
    with pytest.raises(ConfigError, match="angular_velocities contains NaN or inf"):
        guarded.set_beads([0], _spread(), None, v)


def test_other_bad_inputs(guarded):
    with pytest.raises(ConfigError, match="positions must have shape"):
        guarded.set_beads([0], np.zeros((26, 3)))
    with pytest.raises(ConfigError, match="env_ids"):
        guarded.reset([2])
    with pytest.raises(ConfigError, match="env_ids"):
        guarded.set_beads([-1], _spread())
    for n in (-1, 1.5, True):
        with pytest.raises(ConfigError, match="n = "):
            guarded.step(n)


def test_zero_bead_scene_steps():
    scene = geodem.Scene(_with("bed", count=0))
    scene.step(10)
    assert scene.bead_positions().shape == (1, 0, 3)
    assert scene.kinetic_energy().tolist() == [0.0]


def test_both_drivers_stop_at_the_same_substep_after_a_guard(guarded):
    phases = geodem.Scene(guarded.config, driver="phases")
    v = np.zeros((27, 3))
    v[3] = [0.0, 25.0, 0.0]
    states, messages = [], []
    for scene in (guarded, phases):
        scene.set_beads(None, _spread(), v)
        with pytest.raises(SimulationError, match="sim.max_speed_m_s") as err:
            scene.step(50)
        states.append(scene.bead_positions())
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    np.testing.assert_array_equal(states[0], states[1])
    # the substep that tripped the guard ran, and is counted. The guard names one env (the lowest);
    # the other, which tripped in the same substep, runs on alone and trips again in its next one
    assert guarded.substeps.tolist() == phases.substeps.tolist() == [1, 2]
    assert err.value.envs == [0, 1]


def test_numpy_scalars_are_accepted():
    from geodem.config import validate

    cfg = SceneConfig(bed=BedConfig(count=np.int64(300), bead_radius_m=np.float32(0.007)),
                      sim=SimConfig(num_envs=np.int32(2), dt_s=np.float64(1e-4)))
    validate(cfg)


def test_clump_slot_overflow_names_objects_bead_slots():
    """A bead resting on a cube lies within the list cut-off of several clump spheres: with one slot
    the guard stops the run and names objects.bead_slots (not the bead–bead list)."""
    from geodem.config import ObjectConfig

    cfg = replace(BASE, bed=replace(BASE.bed, count=1), objects=ObjectConfig(shapes=("cube",), bead_slots=1))
    scene = geodem.Scene(cfg, progress=False)
    scene.set_object(None, "cube", (0.05, 0.05, 0.03))
    centres, rc = scene.clump_spheres(0)
    top = centres[:, 2].max() + rc
    scene.set_beads(None, [[0.05, 0.05, top + 0.007]])  # touching the top face
    with pytest.raises(SimulationError, match=r"bead 0 of env 0 has more clump spheres .* objects\.bead_slots = 1 "
                                              r"\(up to \d+\); raise objects\.bead_slots to at least \d+"):
        scene.step(1)
