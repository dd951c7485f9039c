"""User objects: the shape registry (names, errors), RigidShapes in ObjectConfig, bank keys that tell
two meshes of one name apart (and leave built-in keys as they were), and a user mesh buried in a small
bed and lifted out of it by the gripper."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh

import geodem
from geodem import shapes
from geodem.beds import _bank_key, bed_seed, lattice_positions, near_points
from geodem.config import GripperConfig, ObjectConfig, SceneConfig, validate
from geodem.errors import ConfigError


pytestmark = pytest.mark.usefixtures("clean_shape_registry")


def _box(extents=(0.045, 0.03, 0.025), mass=0.1, name="brick"):
    return shapes.from_mesh(trimesh.creation.box(extents=extents), mass=mass, name=name)


# ---- the registry ----------------------------------------------------------------------------


def test_a_registered_shape_works_where_a_built_in_name_does():
    brick = shapes.register("brick", _box())
    assert shapes.get("brick") is brick and shapes.registered()[-1] == "brick"
    assert shapes.names() == shapes.ALL_OBJECTS + shapes.registered()
    assert not shapes.is_builtin("brick") and shapes.is_builtin("cube")
    validate(SceneConfig(objects=ObjectConfig(shapes=("cube", "brick"))))
    # the same mesh and mass again (another RigidShape of it) is a no-op: the first one stays
    assert shapes.register("brick", _box()) is brick
    # registered under another name: a renamed copy sharing the mesh
    other = shapes.register("brick_b", brick)
    assert other.name == "brick_b" and other.mesh is brick.mesh and brick.name == "brick"
    shapes.unregister("brick_b")
    assert "brick_b" not in shapes.names()


def test_rigid_shapes_in_object_config_are_registered_and_kept_as_names():
    slab = _box((0.06, 0.04, 0.02), 0.15, name="slab")
    ob = ObjectConfig(shapes=("cube", slab))
    assert ob.shapes == ("cube", "slab") and shapes.get("slab") is slab
    assert replace(ob, spacing_m=0.004).shapes == ("cube", "slab")
    assert ObjectConfig(shapes=(slab,)) == ObjectConfig(shapes=("slab",))  # same config, same bank
    with pytest.raises(ConfigError, match="objects.shapes = 'slab' is already registered"):
        ObjectConfig(shapes=(_box((0.06, 0.04, 0.03), 0.15, name="slab"),))  # another mesh, same name


def test_registry_errors_name_the_field_and_what_is_allowed():
    with pytest.raises(ConfigError, match="name = 'cube' is a built-in object: allowed a name other than"):
        shapes.register("cube", _box())
    with pytest.raises(ConfigError, match="objects.shapes = 'cube' is a built-in object"):
        ObjectConfig(shapes=(_box(name="cube"),))
    shapes.register("brick", _box())
    with pytest.raises(ConfigError, match="'brick' is already registered with another mesh or mass.*unregister"):
        shapes.register("brick", _box(mass=0.2))  # same mesh, other mass
    with pytest.raises(ConfigError, match="already registered"):
        shapes.register("brick", _box(extents=(0.045, 0.03, 0.02)))  # other mesh, same mass
    for bad in ("", " brick", "a,b", 3):
        with pytest.raises(ConfigError, match="name = .* allowed a non-empty name"):
            shapes.register(bad, _box())
    with pytest.raises(ConfigError, match="allowed a geodem.shapes.RigidShape"):
        shapes.register("mesh", trimesh.creation.box(extents=(0.05, 0.05, 0.05)))
    with pytest.raises(ConfigError, match="allowed a registered object"):
        shapes.unregister("cube")
    # lists of allowed names include the registered ones
    with pytest.raises(ConfigError, match="coconut_water_can; registered: brick"):
        shapes.get("teapot")
    with pytest.raises(ConfigError, match="objects.shapes = 'teapot'.*registered: brick"):
        validate(SceneConfig(objects=ObjectConfig(shapes=("teapot",))))


def test_shape_hash_follows_geometry_and_mass_not_the_name():
    a = _box()
    assert shapes.shape_hash(a) == shapes.shape_hash(_box(name="other"))  # rebuilt from the same mesh
    moved = trimesh.creation.box(extents=(0.045, 0.03, 0.025))
    moved.apply_translation((0.3, -0.2, 0.1))  # the body frame is the same: so is the shape
    assert shapes.shape_hash(shapes.from_mesh(moved, mass=0.1)) == shapes.shape_hash(a)
    assert shapes.shape_hash(_box(mass=0.1001)) != shapes.shape_hash(a)
    assert shapes.shape_hash(_box(extents=(0.045, 0.03, 0.026))) != shapes.shape_hash(a)


# ---- bank keys -------------------------------------------------------------------------------

BANK_CFG = SceneConfig(
    bed=geodem.BedConfig(count=50, container_x_m=0.07, container_y_m=0.07, initial="settled", bank_size=2,
                         settle_time_s=0.2),
    sim=geodem.SimConfig(num_envs=3, seed=2),
)


def test_built_in_bank_keys_are_as_before_user_objects():
    """The keys of built-in scenes, recorded before the registry existed: banks and caches on disk keep matching."""
    from geodem.presets import preset_scene

    gran = preset_scene("fast", beads=1500)
    cfgs = [BANK_CFG, replace(BANK_CFG, objects=ObjectConfig(shapes=("cube",)), gripper=GripperConfig(enabled=True)),
            replace(gran, bed=replace(gran.bed, bank_size=16), objects=ObjectConfig(shapes=("cube", "ball"))),
            replace(preset_scene("paper"), objects=ObjectConfig(shapes=("tomato_soup_can",)))]
    assert [_bank_key(c) for c in cfgs] == ["3353eda9f8ade351", "76e33e796800a779", "d44697dbeba02095",
                                            "448ad720df0a8285"]
    shapes.register("brick", _box())  # a registered object changes nothing for scenes without it
    assert _bank_key(cfgs[1]) == "76e33e796800a779"


def test_bank_key_follows_a_user_meshs_geometry_and_mass():
    def key(shape):
        shapes._REGISTRY.pop("brick", None)
        cfg = replace(BANK_CFG, objects=ObjectConfig(shapes=("cube", shape)), gripper=GripperConfig(enabled=True))
        return _bank_key(cfg)

    base = key(_box())
    assert key(_box()) == base  # the same mesh and mass, registered afresh
    others = [key(_box(mass=0.2)), key(_box(extents=(0.045, 0.03, 0.02)))]  # same name: other mass, other mesh
    assert base not in others and len(set(others)) == 2


# ---- a user mesh buried and grasped ------------------------------------------------------------


def test_a_user_mesh_buried_in_a_small_bed_is_grasped_and_lifted_out(tmp_path):
    from geodem.layout import object_rest_pose
    from geodem.presets import preset_scene

    path = tmp_path / "brick.stl"
    trimesh.creation.box(extents=(0.045, 0.03, 0.025)).export(path)  # metres
    shape = shapes.register("brick", shapes.from_mesh(path, mass=0.1))
    base = preset_scene("fast", granular=True, beads=500)  # the task's bead and contact physics
    side = 0.2  # m: room for the open gripper, 3 layers of beads
    bed = replace(base.bed, container_x_m=side, container_y_m=side, initial="lattice", gripper_inserted=False)
    cfg = replace(base, bed=bed, objects=ObjectConfig(shapes=("brick",)))
    scene = geodem.Scene(cfg, progress=False)
    g, rc = cfg.gripper, cfg.objects.sphere_radius_m
    # the brick lies on the floor in the middle; the beads' lattice fills the box around it
    q, z = object_rest_pose(shape, scene.clump_local("brick"), rc, 0.0)
    scene.set_gripper(None, (0.5 * side, 0.5 * side, 0.25))
    scene.set_object(None, "brick", (0.5 * side, 0.5 * side, z), q)
    centres, _ = scene.clump_spheres(0)
    keep_out = cfg.bed.bead_radius_m + rc + cfg.bed.lattice_gap_m
    scene.set_beads(None, lattice_positions(cfg.bed, bed_seed(0, 0), lambda p: near_points(p, centres, keep_out)))
    scene.settle(0.4, progress=False)
    x0 = scene.object_state()["x"][0].copy()
    surface = float(scene.bead_positions()[0][:, 2].max())
    top = x0[2] + 0.5 * shape.extents_m[2]
    assert top < surface - 2 * cfg.bed.bead_radius_m  # buried under a layer of beads
    # down around it to the working depth, close, lift
    scene.set_gripper(None, (x0[0], x0[1], 0.08), yaw=0.0)
    scene.run_gripper(scene.move_gripper(None, (0.0, 0.0, 0.015 - 0.08)) + 1)
    scene.close_gripper(None)
    scene.run_gripper(int(g.max_opening_m / (2 * g.closing_speed_m_s) / scene.dt) + 100)
    assert scene.gripper_state()["opening"][0] < 0.03 + 2 * g.finger_radius_m  # stopped on the brick, not closed
    scene.run_gripper(scene.move_gripper(None, (0.0, 0.0, g.lift_height_m), speed=g.lift_speed_m_s) + 1)
    x1 = scene.object_state()["x"][0]
    assert x1[2] - x0[2] > 0.08 and x1[2] - 0.5 * shape.extents_m[2] > surface  # out of the bed
    assert np.hypot(*(x1[:2] - scene.gripper_state()["pos"][0, :2])) < 0.02  # between the fingers
