"""geodem.shapes: the 13 objects (sizes, masses, inertia, body frame), user meshes, clumps, resting poses."""

import math

import numpy as np
import pytest
import trimesh

from geodem import shapes
from geodem.errors import ConfigError

# the paper's masses, kg
MASS = {
    "cube": 0.10,
    "long_cuboid": 0.20,
    "ball": 0.10,
    "pentagram": 0.08,
    "l_shape": 0.25,
    "tomato_soup_can": 0.349,
    "potted_meat_can": 0.370,
    "clamp": 0.125,
    "toy_banana": 0.066,
    "utility_knife": 0.08,
    "screwdriver": 0.097,
    "chocolate_box": 0.187,
    "coconut_water_can": 0.35,
}

# overall sizes, m (any order; compared sorted)
SIZE = {
    "cube": (0.05, 0.05, 0.05),
    "long_cuboid": (0.16, 0.04, 0.04),
    "ball": (0.06, 0.06, 0.06),
    "tomato_soup_can": (0.066, 0.066, 0.101),
    "potted_meat_can": (0.097, 0.050, 0.082),
    "chocolate_box": (0.110, 0.089, 0.035),
    "coconut_water_can": (0.065, 0.045, 0.12),
    "utility_knife": (0.15, 0.025, 0.015),
    "screwdriver": (0.031, 0.031, 0.215),
}


def test_object_lists():
    assert shapes.TRAIN_OBJECTS == (
        "cube", "long_cuboid", "ball", "pentagram", "l_shape", "tomato_soup_can", "potted_meat_can",
    )  # fmt: skip
    assert shapes.UNSEEN_OBJECTS == (
        "clamp", "toy_banana", "utility_knife", "screwdriver", "chocolate_box", "coconut_water_can",
    )  # fmt: skip
    assert shapes.ALL_OBJECTS == shapes.TRAIN_OBJECTS + shapes.UNSEEN_OBJECTS
    assert set(MASS) == set(shapes.ALL_OBJECTS)


@pytest.mark.parametrize("name", shapes.ALL_OBJECTS)
def test_object_mass_properties(name):
    s = shapes.get(name)
    m = s.mesh
    assert s.name == name
    assert m.is_watertight and m.is_winding_consistent
    assert m.volume > 0
    assert s.mass_kg == pytest.approx(MASS[name], rel=1e-12)
    assert m.mass == pytest.approx(MASS[name], rel=1e-9)
    assert np.abs(m.center_mass).max() < 1e-9
    inertia = m.moment_inertia
    scale = np.abs(inertia).max()
    assert np.abs(inertia - np.diag(np.diag(inertia))).max() <= 1e-9 * scale  # principal axes
    np.testing.assert_allclose(np.diag(inertia), s.inertia_kg_m2, rtol=1e-9)
    assert np.all(np.diff(s.inertia_kg_m2) >= -1e-12 * scale)  # ascending moments
    assert s.bounding_radius_m > 0.5 * s.extents_m.max()
    assert s.extents_m.shape == (3,)
    assert shapes.get(name) is s  # cached


@pytest.mark.parametrize("name", sorted(SIZE))
def test_object_sizes(name):
    np.testing.assert_allclose(np.sort(shapes.get(name).extents_m), np.sort(SIZE[name]), rtol=0.02)


def test_approximated_object_sizes():
    star = shapes.get("pentagram").extents_m
    assert star.min() == pytest.approx(0.03, rel=1e-9)  # thickness
    assert star.max() == pytest.approx(2 * 0.045 * math.sin(math.radians(72)), rel=1e-9)  # tip to tip
    banana = np.sort(shapes.get("toy_banana").extents_m)
    assert banana[2] == pytest.approx(0.19, rel=0.02) and banana[0] == pytest.approx(0.036, rel=0.02)
    clamp = np.sort(shapes.get("clamp").mesh.extents)
    assert clamp[0] == pytest.approx(0.027, rel=1e-9)
    assert shapes.get("l_shape").extents_m.min() == pytest.approx(0.04, rel=1e-9)


@pytest.mark.parametrize("name", ["cube", "long_cuboid", "chocolate_box"])
def test_box_inertia_analytic(name):
    s = shapes.get(name)
    a, b, c = s.extents_m
    m = s.mass_kg
    np.testing.assert_allclose(s.inertia_kg_m2, m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]),
                               rtol=1e-9)
    if name == "cube":
        np.testing.assert_allclose(s.inertia_kg_m2, m * 0.05**2 / 6, rtol=1e-9)
        np.testing.assert_allclose(s.mesh.vertices.max(axis=0), 0.025, rtol=1e-12)  # identity frame


def test_ball_inertia():
    s = shapes.get("ball")
    np.testing.assert_allclose(s.inertia_kg_m2, 0.4 * 0.10 * 0.03**2, rtol=0.02)


def test_cylinder_inertia():
    s = shapes.get("tomato_soup_can")
    r, h, m = 0.033, 0.101, 0.349
    axial, transverse = m * r * r / 2, m * (3 * r * r + h * h) / 12
    np.testing.assert_allclose(s.inertia_kg_m2, [axial, transverse, transverse], rtol=0.02)
    assert s.extents_m[0] == pytest.approx(h, rel=1e-9)  # smallest moment: the axis is body x


def test_unknown_object():
    with pytest.raises(ConfigError, match="object") as err:
        shapes.get("teapot")
    assert "cube" in str(err.value) and "coconut_water_can" in str(err.value)


# ---- user meshes ------------------------------------------------------------------------------


def _offset_box():
    box = trimesh.creation.box(extents=(0.05, 0.03, 0.02))
    rot = trimesh.transformations.rotation_matrix(0.4, [1.0, 2.0, 3.0])
    box.apply_transform(rot)
    box.apply_translation([0.3, -0.1, 0.05])
    return box


def test_from_mesh_round_trip_stl(tmp_path):
    box = _offset_box()
    vertices_before = box.vertices.copy()
    path = tmp_path / "widget.stl"
    box.export(path)
    from_file = shapes.from_mesh(path, mass=0.2)
    from_obj = shapes.from_mesh(box, mass=0.2)
    np.testing.assert_array_equal(box.vertices, vertices_before)  # input untouched
    assert from_file.name == "widget" and from_obj.name == "mesh"
    for s in (from_file, from_obj):
        assert s.mass_kg == pytest.approx(0.2)
        assert s.volume_m3 == pytest.approx(0.05 * 0.03 * 0.02, rel=1e-6)
        assert np.abs(s.mesh.center_mass).max() < 1e-9
        np.testing.assert_allclose(s.inertia_kg_m2,
                                   0.2 / 12 * np.array([0.03**2 + 0.02**2, 0.05**2 + 0.02**2, 0.05**2 + 0.03**2]),
                                   rtol=1e-5)
        np.testing.assert_allclose(s.extents_m, [0.05, 0.03, 0.02], rtol=1e-6)
    np.testing.assert_allclose(from_file.inertia_kg_m2, from_obj.inertia_kg_m2, rtol=1e-6)
    dense = shapes.from_mesh(box, density=1000.0, name="w")
    assert dense.name == "w" and dense.mass_kg == pytest.approx(1000.0 * 0.05 * 0.03 * 0.02, rel=1e-9)


def test_from_mesh_not_watertight():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    box.update_faces(np.arange(len(box.faces)) != 0)
    with pytest.raises(ConfigError, match="watertight"):
        shapes.from_mesh(box, mass=0.1)


def test_from_mesh_mass_xor_density():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    with pytest.raises(ConfigError, match="mass"):
        shapes.from_mesh(box, mass=0.1, density=1000.0)
    with pytest.raises(ConfigError, match="density"):
        shapes.from_mesh(box)
    with pytest.raises(ConfigError, match="mass"):
        shapes.from_mesh(box, mass=-1.0)


def test_from_mesh_inside_out_is_repaired_with_a_warning():
    box = trimesh.creation.box(extents=(0.05, 0.04, 0.03))
    box.invert()
    with pytest.warns(UserWarning, match="inside out"):
        s = shapes.from_mesh(box, mass=0.1)
    assert s.volume_m3 == pytest.approx(0.05 * 0.04 * 0.03)
    assert np.all(s.inertia_kg_m2 > 0)


def test_from_mesh_units():
    mm_box = trimesh.creation.box(extents=(50.0, 30.0, 20.0))  # a CAD file in millimetres
    with pytest.raises(ConfigError, match="metres") as err:
        shapes.from_mesh(mm_box, mass=0.1)
    assert "0.001" in str(err.value)
    with pytest.raises(ConfigError, match="metres"):
        shapes.from_mesh(trimesh.creation.box(extents=(0.002, 0.002, 0.002)), mass=0.001)
    with pytest.raises(ConfigError, match="mesh"):
        shapes.from_mesh("/nonexistent/part.stl", mass=0.1)


# ---- clumps -----------------------------------------------------------------------------------


def _segment_distance(points, a, b):
    ab = b - a
    t = np.clip(np.einsum("qfk,fk->qf", points[:, None] - a[None], ab) / np.maximum((ab * ab).sum(-1), 1e-300), 0, 1)
    return np.linalg.norm(points[:, None] - (a[None] + t[..., None] * ab[None]), axis=-1).min(axis=1)


@pytest.mark.parametrize("name", ["cube", "pentagram", "utility_knife"])
def test_clump_covers_the_surface(name):
    r = s = 0.004
    shape = shapes.get(name)
    mesh = shape.mesh
    centres = shape.clump(r, s)
    tris = np.asarray(mesh.triangles)
    depth, _ = shapes._signed_depth(centres, tris)
    assert np.all(depth > 0)  # every centre inside the mesh
    gap = np.sort(np.linalg.norm(centres[:, None] - centres[None], axis=-1), axis=1)[:, 1]
    assert gap.max() < 2 * r  # every sphere overlaps a neighbour

    pts, fid = trimesh.sample.sample_surface(mesh, 3000, seed=11)
    nearest = np.linalg.norm(pts[:, None] - centres[None], axis=-1).min(axis=1)
    # no gaps: every surface point within r + s/2 of a centre
    assert nearest.max() <= r + 0.5 * s
    err = np.abs(nearest - r)  # distance from the surface point to the clump's surface
    assert np.median(err) < 0.1 * r
    # away from sharp edges (rounded by the spheres) and thin parts (thickened to 2r), tight
    sharp = mesh.face_adjacency_angles > math.radians(20)
    ends = mesh.face_adjacency_edges[sharp]
    near_edge = _segment_distance(pts, mesh.vertices[ends[:, 0]], mesh.vertices[ends[:, 1]]) < r
    thick = shapes._ray_first_hit(pts, -mesh.face_normals[fid], tris, t_min=1e-9)
    plain = ~near_edge & (thick >= 2 * r)
    assert plain.mean() > 0.3
    assert err[plain].max() < 0.3 * r
    if name == "cube":  # no thin parts: spheres poke out only a little, at the corners
        assert depth.min() > 0.7 * r
        assert len(centres) == len(np.unique(np.round(centres, 12), axis=0))


@pytest.mark.parametrize("name", ["utility_knife", "screwdriver"])
def test_clump_keeps_thin_parts(name):
    """The knife's blade and the screwdriver's 6 mm shaft are thinner than 2r: kept, end to end."""
    r = 0.004
    shape = shapes.get(name)
    centres = shape.clump(r, r)
    v = shape.mesh.vertices
    long_axis = int(np.argmax(shape.extents_m))
    assert v[:, long_axis].max() - centres[:, long_axis].max() <= 1.05 * r
    assert centres[:, long_axis].min() - v[:, long_axis].min() <= 1.05 * r


def test_clump_deterministic_cached_and_validated():
    cube = shapes.get("cube")
    a = cube.clump(0.005, 0.005)
    fresh = shapes._make_shape("cube", shapes.SPEC["cube"][0](), 0.10)
    np.testing.assert_array_equal(a, fresh.clump(0.005, 0.005))
    a[:] = 0.0  # a copy
    assert np.abs(cube.clump(0.005, 0.005)).max() > 0
    with pytest.raises(ConfigError, match="spacing_m"):
        cube.clump(0.004, 0.009)
    with pytest.raises(ConfigError, match="sphere_radius_m"):
        cube.clump(-0.004, 0.004)
    with pytest.raises(ConfigError, match="sphere_radius_m"):
        cube.clump(0.1, 0.1)


# ---- resting pose and quaternions -------------------------------------------------------------


def test_resting_pose_long_cuboid_and_ball():
    cuboid = shapes.get("long_cuboid")
    q = shapes.resting_orientation(cuboid)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert shapes.rest_height_m(cuboid, q) == pytest.approx(0.02, abs=1e-9)
    world = shapes.quat_rotate(q, cuboid.mesh.vertices)
    extent = world.max(axis=0) - world.min(axis=0)
    assert extent[2] == pytest.approx(0.04, abs=1e-9)  # lies on a long face
    assert max(extent[0], extent[1]) == pytest.approx(0.16, abs=1e-9)
    np.testing.assert_array_equal(q, shapes.resting_orientation(cuboid))  # deterministic

    ball = shapes.get("ball")
    assert shapes.rest_height_m(ball, shapes.resting_orientation(ball)) == pytest.approx(0.03, rel=0.01)
    star = shapes.get("pentagram")
    assert shapes.rest_height_m(star, shapes.resting_orientation(star)) == pytest.approx(0.015, abs=1e-9)
    can = shapes.get("tomato_soup_can")  # lowest centre of mass: on its side
    assert shapes.rest_height_m(can, shapes.resting_orientation(can)) == pytest.approx(0.033, rel=0.01)


def test_largest_face_stands_the_can_on_its_end_and_keeps_the_others_lying():
    can = shapes.get("tomato_soup_can")
    q = shapes.largest_face_orientation(can)
    assert shapes.rest_height_m(can, q) == pytest.approx(0.1005 / 2, rel=0.01)  # half its 0.101 m height
    axis = shapes.quat_rotate(q, np.array([1.0, 0.0, 0.0]))  # the can's axis (smallest moment, body x)
    assert abs(axis[2]) == pytest.approx(1.0, abs=1e-9)
    world = shapes.quat_rotate(q, can.mesh.vertices)
    bottom = world[:, 2] < world[:, 2].min() + 1e-9
    assert bottom.sum() >= 16  # it stands on the whole end cap, not on an edge of the side
    for name in ("cube", "long_cuboid", "pentagram", "l_shape", "potted_meat_can"):
        s = shapes.get(name)  # their largest face is also their lowest pose
        assert shapes.rest_height_m(s, shapes.largest_face_orientation(s)) == pytest.approx(
            shapes.rest_height_m(s, shapes.resting_orientation(s)), abs=1e-9), name
    ball = shapes.get("ball")  # no flat face at all: the stable pose
    np.testing.assert_array_equal(shapes.largest_face_orientation(ball), shapes.resting_orientation(ball))


@pytest.mark.parametrize("name", shapes.ALL_OBJECTS)
def test_resting_pose_is_the_lowest(name):
    s = shapes.get(name)
    h = shapes.rest_height_m(s, shapes.resting_orientation(s))
    assert 0 < h <= 0.5 * s.extents_m.min() + 1e-9
    for axis in np.eye(3):  # lower than lying on any body-frame face of the bounding box
        for sign in (1.0, -1.0):
            assert h <= float(np.max(s.mesh.vertices @ (sign * axis))) + 1e-9


def test_quaternion_helpers():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        m = shapes.quat_to_matrix(q)
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(m) == pytest.approx(1.0)
        q2 = shapes.matrix_to_quat(m)
        np.testing.assert_allclose(q2, q if q[0] >= 0 else -q, atol=1e-12)
        p = rng.normal(size=4)
        np.testing.assert_allclose(shapes.quat_to_matrix(shapes.quat_multiply(p, q)), shapes.quat_to_matrix(p) @ m,
                                   atol=1e-12)
        np.testing.assert_allclose(shapes.quat_multiply(q, shapes.quat_conjugate(q)), [1, 0, 0, 0], atol=1e-12)
    qz = shapes.quat_from_axis_angle([0, 0, 2.0], math.pi / 2)  # (w, x, y, z): 90° about z
    np.testing.assert_allclose(qz, [math.sqrt(0.5), 0, 0, math.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(shapes.quat_rotate(qz, [1.0, 0, 0]), [0, 1.0, 0], atol=1e-12)
