"""Contact law and integrator against analytic results (docs/physics.md).

Each scene is a handful of free beads placed by hand (``set_beads``); gravity, walls and material are
compiled into a scene, so there is one module-scoped scene per physical setting.
"""

import math

import numpy as np
import pytest

import geodem

R = 0.007  # default bead radius, m
G = 9.81
BOX = 0.1  # footprint / grid extent of the small scenes, m


def _config(count, gravity=(0.0, 0.0, 0.0), floor=False, walls=False, num_envs=1, bead=None, wall=None,
            rotation=True, dt=1e-4):
    return geodem.SceneConfig(
        bead=bead or geodem.MaterialConfig(),
        wall=wall or geodem.MaterialConfig(),
        bed=geodem.BedConfig(count=count, container_x_m=BOX, container_y_m=BOX, container_height_m=BOX,
                             floor=floor, walls=walls),
        sim=geodem.SimConfig(dt_s=dt, num_envs=num_envs, gravity_m_s2=tuple(gravity), bead_rotation=rotation),
    )


def _e_star(a: geodem.MaterialConfig, b: geodem.MaterialConfig) -> float:
    return 1.0 / ((1 - a.poisson_ratio**2) / a.youngs_modulus_pa + (1 - b.poisson_ratio**2) / b.youngs_modulus_pa)


def _resting_overlap(cfg: geodem.SceneConfig, normal_accel: float) -> float:
    """Static Hertz overlap of one bead pressed on a plane by m·normal_accel: F = 4/3 E* √R δ^{3/2}."""
    mass = cfg.bead.density_kg_m3 * 4.0 / 3.0 * math.pi * R**3
    k = 4.0 / 3.0 * _e_star(cfg.bead, cfg.wall) * math.sqrt(R)
    return (mass * normal_accel / k) ** (2.0 / 3.0)


def _incline_gravity(alpha_deg: float):
    """Gravity tilted by α about y: the floor z = 0 becomes a slope whose downhill direction is +x."""
    a = math.radians(alpha_deg)
    return (G * math.sin(a), 0.0, -G * math.cos(a))


def _park(n):
    """Positions of n beads far apart from each other and from any plane (bead 0 excluded by callers)."""
    return np.array([[0.085, 0.015 + 0.025 * k, 0.085] for k in range(n)])


# ------------------------------------------------------------------------------------------------
# Restitution: bead–bead (the bead material's e) at two speeds, bead–floor (the wall material's e)


@pytest.fixture(scope="module", params=[(0.5, 0.8), (0.8, 0.5)], ids=["bead0.5-wall0.8", "bead0.8-wall0.5"])
def collisions(request):
    """Three envs of two beads, no gravity, floor only, run once: (e_bead, e_wall, x, v, w) after."""
    e_bead, e_wall = request.param
    cfg = _config(2, floor=True, num_envs=3, bead=geodem.MaterialConfig(restitution=e_bead),
                  wall=geodem.MaterialConfig(restitution=e_wall))
    scene = geodem.Scene(cfg)
    c = 0.05
    gap = 0.001
    x = np.zeros((3, 2, 3))
    v = np.zeros((3, 2, 3))
    # env 0: head-on along x at relative speed 0.5 m/s; env 1: the same at 0.1 m/s
    for e, speed in ((0, 0.5), (1, 0.1)):
        x[e] = [[c - R - gap / 2, c, c], [c + R + gap / 2, c, c]]
        v[e] = [[speed / 2, 0, 0], [-speed / 2, 0, 0]]
    # env 2: bead 0 falls onto the floor at 0.5 m/s (no gravity: constant approach), bead 1 parked
    x[2] = [[c, c, R + gap], _park(1)[0]]
    v[2] = [[0, 0, -0.5], [0, 0, 0]]
    scene.set_beads([0, 1, 2], x, v)
    scene.step(500)  # 50 ms: every contact (~2 ms) is long over
    return e_bead, e_wall, scene.bead_positions().astype(np.float64), scene.bead_velocities().astype(np.float64), \
        scene.bead_angular_velocities()


@pytest.mark.parametrize("env, speed", [(0, 0.5), (1, 0.1)])
def test_binary_collision_restitution(collisions, env, speed):
    e_set, _, x, v, w = collisions
    # They met and separated again
    assert np.linalg.norm(x[env, 1] - x[env, 0]) > 2 * R + 1e-3
    e = (v[env, 1, 0] - v[env, 0, 0]) / speed
    assert abs(e / e_set - 1) < 0.03, f"measured restitution {e:.4f} vs set {e_set}"
    # Head-on: momentum stays zero, nothing off-axis, no spin
    np.testing.assert_allclose(v[env, 0] + v[env, 1], 0.0, atol=1e-7)
    np.testing.assert_array_equal(v[env, :, 1:], 0.0)
    np.testing.assert_array_equal(w[env], 0.0)


def test_bead_floor_restitution_uses_wall_material(collisions):
    _, e_set, x, v, w = collisions
    assert x[2, 0, 2] > R + 1e-3  # bounced clear of the floor
    e = v[2, 0, 2] / 0.5
    assert abs(e / e_set - 1) < 0.03, f"measured bead–floor restitution {e:.4f} vs the wall's {e_set}"
    np.testing.assert_array_equal(v[2, 0, :2], 0.0)
    np.testing.assert_array_equal(v[2, 1], 0.0)  # the parked bead never moved


# ------------------------------------------------------------------------------------------------
# Free fall from rest: symplectic Euler gives x_n = x0 − g dt² n(n+1)/2


@pytest.fixture(scope="module")
def free_fall():
    cfg = _config(1, gravity=(0.0, 0.0, -G))
    scene = geodem.Scene(cfg)
    x0 = np.array([[0.05, 0.05, 0.0]])
    scene.set_beads([0], x0)
    samples = {}
    n_done = 0
    for n in (125, 250, 500, 1000, 2000):
        scene.step(n - n_done)
        n_done = n
        samples[n] = (scene.bead_positions()[0, 0].astype(np.float64), scene.bead_velocities()[0, 0].astype(np.float64),
                      scene.bead_angular_velocities()[0, 0])
    return scene, x0[0], samples


def test_free_fall_matches_symplectic_euler_closed_form(free_fall):
    scene, x0, samples = free_fall
    dt = scene.dt
    for n, (x, v, w) in samples.items():
        drop = G * dt * dt * n * (n + 1) / 2  # x_n = x0 − g dt² n(n+1)/2
        # float32 state: rounding accumulates to ~1e-5 of the drop over 2000 steps, still 40× below
        # the integrator's own error ½ g dt² n
        assert abs(x[2] - (x0[2] - drop)) < 1e-6 + 2e-5 * drop, (n, x[2], x0[2] - drop)
        assert abs(v[2] + G * dt * n) < 5e-5 * G * dt * n, (n, v[2])  # v_n = −n g dt
        assert x[0] == np.float32(x0[0]) and x[1] == np.float32(x0[1])
        assert v[0] == 0.0 and v[1] == 0.0
        np.testing.assert_array_equal(w, 0.0)


def test_free_fall_is_the_float32_symplectic_euler_recurrence(free_fall):
    """v ← v + (F/m) dt, then x ← x + v dt, evaluated in float32 exactly as the engine does."""
    scene, x0, samples = free_fall
    m = scene.bead_mass_kg
    accel_dt = np.float32(np.float32(np.float32(m) * np.float32(-G)) * np.float32(scene.dt / m))
    dt32 = np.float32(scene.dt)
    z, v = np.float32(x0[2]), np.float32(0.0)
    for n in range(1, max(samples) + 1):
        v = np.float32(v + accel_dt)
        z = np.float32(z + np.float32(v * dt32))
        if n in samples:
            assert abs(samples[n][0][2] - float(z)) <= 1e-7, (n, samples[n][0][2], z)
            assert abs(samples[n][1][2] - float(v)) <= 1e-6, (n, samples[n][1][2], v)


def test_free_fall_error_is_first_order(free_fall):
    scene, x0, samples = free_fall
    dt = scene.dt
    rel = {}
    for n, (x, _, _) in samples.items():
        t = n * dt
        exact_drop = 0.5 * G * t * t
        rel[n] = ((x0[2] - x[2]) - exact_drop) / exact_drop  # it falls further than ½gt²
    for n in (125, 250, 500, 1000):  # up to 0.1 s float32 rounding is < 0.5 % of dt/t
        assert rel[n] == pytest.approx(dt / (n * dt), rel=0.01), (n, rel[n], 1 / n)
    # first order: doubling t halves the relative error
    for n in (125, 250, 500):
        assert rel[n] / rel[2 * n] == pytest.approx(2.0, rel=0.02)
    assert rel[2000] == pytest.approx(dt / 0.2, rel=0.05)


# ------------------------------------------------------------------------------------------------
# A free sphere on an incline rolls without slipping: a = 5/7 g sin α (tan α < 3.5 μ)

ALPHA_ROLL = 20.0
MU_WALL = 0.5


@pytest.fixture(scope="module")
def rolling():
    """env 0: sphere released at rest; env 1: sphere released with forward spin ω0 r = 2 m/s."""
    cfg = _config(1, gravity=_incline_gravity(ALPHA_ROLL), floor=True, num_envs=2,
                  wall=geodem.MaterialConfig(sliding_friction=MU_WALL))
    scene = geodem.Scene(cfg)
    a = math.radians(ALPHA_ROLL)
    z = R - _resting_overlap(cfg, G * math.cos(a))
    x = np.array([[[0.02, 0.05, z]], [[0.02, 0.05, z]]])
    w = np.array([[[0, 0, 0]], [[0, 2.0 / R, 0]]])
    scene.set_beads([0, 1], x, np.zeros_like(x), w)
    t, xs, vs, ws = [], [], [], []
    for _ in range(40):  # 0.4 s sampled every 10 ms
        scene.step(100)
        t.append(scene.time_s[0])
        xs.append(scene.bead_positions()[:, 0].astype(np.float64))
        vs.append(scene.bead_velocities()[:, 0].astype(np.float64))
        ws.append(scene.bead_angular_velocities()[:, 0].astype(np.float64))
    return cfg, np.array(t), np.array(xs), np.array(vs), np.array(ws), z


def _slope(t, y):
    return np.polyfit(t, y, 1)[0]


def test_sphere_rolls_down_incline_at_five_sevenths_g_sin_alpha(rolling):
    cfg, t, x, v, w, z0 = rolling
    a_theory = 5.0 / 7.0 * G * math.sin(math.radians(ALPHA_ROLL))
    late = t >= 0.05 - 1e-9  # after the initial contact transient
    a_meas = _slope(t[late], v[late, 0, 0])
    assert abs(a_meas / a_theory - 1) < 0.03, f"rolling acceleration {a_meas:.4f} vs 5/7 g sin α = {a_theory:.4f}"
    # position follows ½ a t² as well (rolled ~0.23 m)
    assert x[-1, 0, 0] - 0.02 == pytest.approx(0.5 * a_theory * t[-1] ** 2, rel=0.03)
    # stays on the slope, moves straight downhill
    np.testing.assert_allclose(x[:, 0, 2], z0, atol=2e-6)
    assert np.abs(v[:, 0, 1]).max() < 1e-6 and np.abs(w[:, 0, [0, 2]]).max() < 1e-4


def test_rolling_sphere_does_not_slip(rolling):
    cfg, t, x, v, w, _ = rolling
    late = t >= 0.05 - 1e-9
    vx, wy = v[late, 0, 0], w[late, 0, 1]
    assert (wy > 0).all()  # downhill +x about +y: contact point velocity v_x − ω_y r
    slip = vx - wy * R
    assert np.abs(slip).max() < 1e-3 * np.abs(vx).max(), f"slip {np.abs(slip).max():.3g} m/s at v {vx.max():.3g} m/s"


def test_spinning_sphere_slides_then_rolls(rolling):
    """Forward spin on release: kinetic friction μ m g cos α pushes it downhill until v = ω r."""
    cfg, t, x, v, w, _ = rolling
    a = math.radians(ALPHA_ROLL)
    slip_t = 2.0 / (G * (math.sin(a) + 3.5 * MU_WALL * math.cos(a)))  # v = ω r at t* (≈ 0.103 s)
    sliding = (t > 0.005) & (t < slip_t - 0.01)
    a_slide = _slope(t[sliding], v[sliding, 1, 0])
    a_theory = G * (math.sin(a) + MU_WALL * math.cos(a))
    assert abs(a_slide / a_theory - 1) < 0.03, (a_slide, a_theory)
    alpha_w = _slope(t[sliding], w[sliding, 1, 1])
    assert abs(alpha_w / (-2.5 * MU_WALL * G * math.cos(a) / R) - 1) < 0.03
    rolling_phase = t > slip_t + 0.03
    a_roll = _slope(t[rolling_phase], v[rolling_phase, 1, 0])
    assert abs(a_roll / (5.0 / 7.0 * G * math.sin(a)) - 1) < 0.03
    slip = v[rolling_phase, 1, 0] - w[rolling_phase, 1, 1] * R
    assert np.abs(slip).max() < 1e-3 * v[rolling_phase, 1, 0].max()


# ------------------------------------------------------------------------------------------------
# Rolling resistance (cdt): a sphere rolling on a flat floor decelerates at 5/7 μ_r g, whatever its speed

MU_ROLL = 0.05


@pytest.fixture(scope="module")
def rolling_resistance():
    """Two envs: one bead rolling without slipping on the floor at 0.1 m/s and at 0.05 m/s."""
    cfg = _config(1, gravity=(0.0, 0.0, -G), floor=True, num_envs=2,
                  wall=geodem.MaterialConfig(sliding_friction=MU_WALL, rolling_friction=MU_ROLL))
    scene = geodem.Scene(cfg)
    z = R - _resting_overlap(cfg, G)
    v0 = np.array([0.1, 0.05])
    x = np.array([[[0.02, 0.05, z]], [[0.02, 0.05, z]]])
    v = np.array([[[v0[0], 0, 0]], [[v0[1], 0, 0]]])
    w = np.array([[[0, v0[0] / R, 0]], [[0, v0[1] / R, 0]]])  # rolling: v = ω R about +y
    scene.set_beads([0, 1], x, v, w)
    t, xs, vs = [], [], []
    for _ in range(50):  # 0.5 s sampled every 10 ms
        scene.step(100)
        t.append(scene.time_s[0])
        xs.append(scene.bead_positions()[:, 0, 0].astype(np.float64))
        vs.append(scene.bead_velocities()[:, 0, 0].astype(np.float64))
    return v0, np.array(t), np.array(xs), np.array(vs)


def test_rolling_resistance_decelerates_at_five_sevenths_mu_g(rolling_resistance):
    v0, t, x, v = rolling_resistance
    a_theory = 5.0 / 7.0 * MU_ROLL * G  # torque μ_r F_n R against I = 2/5 m R², rolling without slip
    for e in range(2):
        moving = (t > 0.02) & (v[:, e] > 0.2 * v0[e])
        a_meas = -_slope(t[moving], v[moving, e])
        assert abs(a_meas / a_theory - 1) < 0.03, f"env {e}: deceleration {a_meas:.4f} vs 5/7 μ_r g = {a_theory:.4f}"
        # it stops where v0² / 2a says, and stays stopped
        assert x[-1, e] - 0.02 == pytest.approx(v0[e] ** 2 / (2 * a_theory), rel=0.05)
        assert abs(v[-1, e]) < 1e-3 * v0[e] and abs(x[-1, e] - x[-5, e]) < 1e-5


# ------------------------------------------------------------------------------------------------
# A sphere that cannot roll (rotation locked): sticks for tan α < μ, slides for tan α > μ


@pytest.fixture(scope="module")
def locked_stick():
    alpha = 20.0  # tan α = 0.364 < μ = 0.5
    cfg = _config(1, gravity=_incline_gravity(alpha), floor=True, rotation=False,
                  wall=geodem.MaterialConfig(sliding_friction=MU_WALL))
    scene = geodem.Scene(cfg)
    z = R - _resting_overlap(cfg, G * math.cos(math.radians(alpha)))
    x0 = np.array([[0.05, 0.05, z]])
    scene.set_beads([0], x0)
    scene.step(500)  # let the contact form
    x_start = scene.bead_positions()[0, 0].astype(np.float64)
    scene.step(3000)  # 0.3 s
    return x0[0], x_start, scene.bead_positions()[0, 0].astype(np.float64), scene.bead_velocities()[0, 0], \
        scene.bead_angular_velocities()[0, 0]


def test_locked_sphere_sticks_below_friction_angle(locked_stick):
    x0, x_start, x_end, v_end, w_end = locked_stick
    assert np.linalg.norm(x_end - x_start) < 1e-4
    assert np.linalg.norm(x_end - x0) < 1e-4
    assert np.linalg.norm(v_end) < 1e-4
    np.testing.assert_array_equal(w_end, 0.0)


ALPHA_SLIDE = 35.0  # tan α = 0.700 > μ = 0.5


@pytest.fixture(scope="module")
def locked_slide():
    """env 0: released at rest; env 1: launched uphill at 0.5 m/s (decelerates, stops, slides back)."""
    cfg = _config(1, gravity=_incline_gravity(ALPHA_SLIDE), floor=True, rotation=False, num_envs=2,
                  wall=geodem.MaterialConfig(sliding_friction=MU_WALL))
    scene = geodem.Scene(cfg)
    z = R - _resting_overlap(cfg, G * math.cos(math.radians(ALPHA_SLIDE)))
    x = np.array([[[0.02, 0.05, z]], [[0.05, 0.05, z]]])
    v = np.array([[[0, 0, 0]], [[-0.5, 0, 0]]])
    scene.set_beads([0, 1], x, v)
    t, vs, ws = [], [], []
    for _ in range(60):  # 0.3 s every 5 ms
        scene.step(50)
        t.append(scene.time_s[0])
        vs.append(scene.bead_velocities()[:, 0].astype(np.float64))
        ws.append(scene.bead_angular_velocities()[:, 0])
    return np.array(t), np.array(vs), np.array(ws)


def test_locked_sphere_slides_above_friction_angle(locked_slide):
    t, v, w = locked_slide
    a = math.radians(ALPHA_SLIDE)
    a_theory = G * (math.sin(a) - MU_WALL * math.cos(a))
    late = t >= 0.02 - 1e-9
    a_meas = _slope(t[late], v[late, 0, 0])
    assert abs(a_meas / a_theory - 1) < 0.03, \
        f"sliding acceleration {a_meas:.4f} vs g(sin α − μ cos α) = {a_theory:.4f}"
    np.testing.assert_array_equal(w, 0.0)


def test_locked_sphere_friction_opposes_motion(locked_slide):
    t, v, w = locked_slide
    a = math.radians(ALPHA_SLIDE)
    up = G * (math.sin(a) + MU_WALL * math.cos(a))  # going uphill: gravity and friction both downhill
    down = G * (math.sin(a) - MU_WALL * math.cos(a))
    t_stop = 0.5 / up
    rising = (t > 0.005) & (t < t_stop - 0.005)
    assert abs(_slope(t[rising], v[rising, 1, 0]) / up - 1) < 0.03
    falling = t > t_stop + 0.02
    assert abs(_slope(t[falling], v[falling, 1, 0]) / down - 1) < 0.03


# ------------------------------------------------------------------------------------------------
# Momentum: a colliding cloud with no gravity, floor or walls conserves total momentum to round-off


def test_momentum_conserved_in_colliding_cloud():
    n_side = 5
    count = n_side**3
    scene = geodem.Scene(_config(count))
    rng = np.random.default_rng(7)
    pitch = 2 * R + 0.0015
    i, j, k = np.meshgrid(*[np.arange(n_side)] * 3, indexing="ij")
    centre = np.array([0.05, 0.05, 0.05])
    x = np.stack([i, j, k], -1).reshape(-1, 3) * pitch
    x += centre - x.mean(axis=0) + rng.uniform(-3e-4, 3e-4, x.shape)
    # random velocities plus a converging flow so that the cloud collides with itself throughout
    v = rng.normal(0.0, 0.3, x.shape) - 3.0 * (x - centre)
    v -= v.mean(axis=0) - np.array([0.05, -0.02, 0.01])  # a known non-zero total momentum
    w = rng.normal(0.0, 20.0, x.shape)
    scene.set_beads([0], x, v, w)
    m = scene.bead_mass_kg
    v32 = scene.bead_velocities()[0].astype(np.float64)
    p0 = m * v32.sum(axis=0)
    scale = m * np.linalg.norm(v32, axis=1).sum()
    ke0 = scene.kinetic_energy()[0]
    contacts = 0
    for _ in range(10):
        scene.step(50)
        x_now = scene.bead_positions()[0].astype(np.float64)
        d = np.linalg.norm(x_now[:, None] - x_now[None], axis=-1)
        contacts = max(contacts, int(((d < 2 * R) & ~np.eye(count, dtype=bool)).sum() // 2))
        p = m * scene.bead_velocities()[0].astype(np.float64).sum(axis=0)
        assert np.abs(p - p0).max() / scale < 1e-6, (p - p0) / scale  # measured ~1e-8
    assert contacts >= 20  # many beads were touching at a time
    assert scene.kinetic_energy()[0] < 0.8 * ke0  # inelastic collisions did happen
