"""User meshes in the task and its CLIs: registered names and RigidShapes as task objects,
``--object-mesh``/``--object-mass`` (pairing, errors, names), what runs and results record, a resumed
mesh run re-registering its meshes, and (slow) a granular evaluation and training run on a mesh."""

import json

import pytest
import trimesh

from geodem import shapes
from geodem.errors import ConfigError
from geodem_rl.config import TaskConfig, parse_objects, scene_config
from geodem_rl.user_objects import check_records, register_meshes


pytestmark = pytest.mark.usefixtures("clean_shape_registry")


def _stl(path, extents=(0.05, 0.035, 0.03)):
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=extents).export(path)
    return str(path)


def test_task_objects_take_registered_names_and_rigid_shapes(tmp_path):
    brick = shapes.from_mesh(_stl(tmp_path / "brick.stl"), mass=0.2)
    assert parse_objects(["cube", brick]) == ("cube", "brick") and shapes.get("brick") is brick
    assert parse_objects("brick, ball") == ("brick", "ball")
    assert scene_config(TaskConfig(objects=("brick",))).objects.shapes == ("brick",)
    with pytest.raises(ConfigError, match="objects = 'teapot'.*registered: brick"):
        parse_objects("teapot")


def test_mesh_flags_pair_in_order_and_name_each_mesh_after_its_stem(tmp_path):
    a, b = _stl(tmp_path / "a" / "part.stl"), _stl(tmp_path / "b" / "part.stl", (0.04, 0.04, 0.03))
    cube = _stl(tmp_path / "cube.stl", (0.03, 0.03, 0.03))
    records = register_meshes([a, b, cube], ["0.2", "0.3", 0.1])
    assert [r["name"] for r in records] == ["part", "part_2", "cube_2"]  # clashing stems; a built-in name
    assert [r["mass_kg"] for r in records] == [0.2, 0.3, 0.1] and records[0]["path"] == a
    assert all(r["hash"] == shapes.shape_hash(shapes.get(r["name"])) for r in records)
    assert shapes.get("part_2").mass_kg == 0.3 and shapes.get("cube") is not shapes.get("cube_2")
    # the same meshes again (a resume in the same process): the same names
    assert register_meshes([a, b, cube], [0.2, 0.3, 0.1]) == records
    check_records(records, records)
    with pytest.raises(ConfigError, match="--object-mesh: the meshes or masses differ"):
        check_records(records, register_meshes([a, b, cube], [0.2, 0.3, 0.2]))


def test_mesh_flag_errors_name_the_flag(tmp_path):
    m = _stl(tmp_path / "part.stl")
    with pytest.raises(ConfigError, match="--object-mesh is given 2 time.*--object-mass 1"):
        register_meshes([m, m], [0.2])
    with pytest.raises(ConfigError, match="--object-mesh is given 0 time"):
        register_meshes([], [0.2])
    for bad in ("heavy", "-0.1", "0", "nan", "inf"):
        with pytest.raises(ConfigError, match=r"--object-mass = .* allowed a finite number > 0 \(kg\)"):
            register_meshes([m], [bad])
    with pytest.raises(ConfigError, match="--object-mesh .*missing.stl.*existing mesh file"):
        register_meshes([str(tmp_path / "missing.stl")], [0.2])
    with pytest.raises(ConfigError, match="--object-mesh .*metres"):
        register_meshes([_stl(tmp_path / "mm.stl", (50.0, 35.0, 30.0))], [0.2])  # a CAD file in mm


def test_clis_refuse_both_objects_and_meshes_and_bad_pairs(tmp_path, capsys):
    from geodem_rl.evaluate import main as evaluate_main
    from geodem_rl.train import main as train_main

    m = _stl(tmp_path / "part.stl")
    for main in (evaluate_main, train_main):
        with pytest.raises(SystemExit) as err:
            main(["--objects", "cube", "--object-mesh", m, "--object-mass", "0.2"])
        assert err.value.code == 2 and "--object-mesh: not allowed with argument --objects" in capsys.readouterr().err
    assert evaluate_main(["--object-mesh", m, "--trials", "1"]) == 2
    assert "--object-mass 0" in capsys.readouterr().err
    assert train_main(["--preset", "geotact-tabletop", "--object-mesh", m, "--object-mass", "-1",
                       "--run-dir", str(tmp_path / "run")]) == 2
    assert "--object-mass = '-1' is out of range" in capsys.readouterr().err


def test_evaluate_resume_refuses_a_partial_result_of_other_meshes(tmp_path, capsys):
    from geodem_rl.evaluate import main

    m = _stl(tmp_path / "part.stl")
    out = tmp_path / "r.json"
    partial = {"method": "a2g", "mode": "tabletop", "per_object": {"part": 0.5}, "complete": False,
               "object_meshes": [{"name": "part", "path": m, "mass_kg": 0.3, "hash": "0" * 16}]}
    out.write_text(json.dumps(partial))
    assert main(["--object-mesh", m, "--object-mass", "0.2", "--trials", "1", "--json", str(out), "--resume"]) == 2
    assert "resume: object meshes" in capsys.readouterr().err


def _tiny_train(run, *extra):
    from geodem_rl.train import main

    return main(["--preset", "geotact-tabletop", "--num-envs", "2", "--iterations", "1", "--run-dir", str(run),
                 "--ppo", "num_steps_per_env=2", "save_interval=1", *extra])


def test_a_mesh_training_run_records_its_meshes_and_resumes_with_them(tmp_path, capsys):
    import torch

    from geodem_rl.train import parse_args

    m = _stl(tmp_path / "part.stl")
    run = tmp_path / "run"
    assert _tiny_train(run, "--object-mesh", m, "--object-mass", "0.2") == 0
    saved = json.loads((run / "run.json").read_text())
    record = {"name": "part", "path": m, "mass_kg": 0.2, "hash": shapes.shape_hash(shapes.get("part"))}
    assert saved["object_meshes"] == [record] and saved["objects"] == ["part"]
    assert json.loads((run / "provenance.json").read_text())[0]["object_meshes"] == [record]
    assert torch.load(run / "tabletop" / "model_0.pt", weights_only=False)["infos"]["objects"] == ["part"]
    # a fresh process knows nothing of the mesh: the resume registers it again from run.json
    assert parse_args(["--run-dir", str(run), "--resume"]).object_meshes == [record]  # to check the mesh against
    shapes.unregister("part")
    assert _tiny_train(run, "--resume", "--iterations", "2") == 0
    assert shapes.get("part").mass_kg == 0.2
    assert torch.load(run / "tabletop" / "model_1.pt", weights_only=False)["infos"]["objects"] == ["part"]
    assert len(json.loads((run / "provenance.json").read_text())) == 2
    # objects given again replace the run's: no mesh then
    assert parse_args(["--run-dir", str(run), "--resume", "--objects", "cube"]).object_mesh is None
    # the mesh file changed since: the resume is refused, naming the flag
    shapes.unregister("part")
    _stl(tmp_path / "part.stl", (0.05, 0.035, 0.02))
    assert _tiny_train(run, "--resume", "--iterations", "3") == 2
    assert "--object-mesh: the meshes or masses differ" in capsys.readouterr().err


# ---- the acceptance runs, small (granular: a bank of 8 settled beds with the mesh buried) ----


@pytest.mark.slow  # granular banks of 1 bed (the evaluation: one per trial) and 8 (training), 1500 beads each
def test_granular_evaluation_and_training_on_a_mesh(tmp_path):
    from geodem_rl.evaluate import main as evaluate_main
    from geodem_rl.train import main as train_main

    m = _stl(tmp_path / "part.stl")
    small = ["--beads", "1500"]
    out = tmp_path / "r.json"
    assert evaluate_main(["--method", "a2g", "--mode", "granular", "--object-mesh", m, "--object-mass", "0.2",
                          "--trials", "1", "--num-envs", "1", *small, "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    record = {"name": "part", "path": m, "mass_kg": 0.2, "hash": shapes.shape_hash(shapes.get("part"))}
    assert res["object_meshes"] == [record] and set(res["per_object"]) == {"part"}
    assert res["per_object"]["part"] in (0.0, 1.0)
    # training on the same scene (its own bank of 8 beds per object)
    run = tmp_path / "run"
    assert train_main(["--preset", "geotact-granular", "--iterations", "1", "--num-envs", "2", *small,
                       "--object-mesh", m, "--object-mass", "0.2", "--run-dir", str(run),
                       "--ppo", "num_steps_per_env=2"]) == 0
    assert json.loads((run / "run.json").read_text())["object_meshes"] == [record]
    assert (run / "granular" / "model_0.pt").is_file()
