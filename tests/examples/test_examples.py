"""The examples run and report what they claim (the longer one is marked slow)."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tabletop_grasp_lifts_the_cube():
    res = _load("tabletop_grasp").run("cube")
    assert res["lifted"] is True
    assert res["object_rise_m"] >= 0.08


def test_custom_object_buries_its_own_mesh_and_lifts_it_out():
    from geodem import shapes

    try:
        res = _load("custom_object").run()  # writes a capsule STL of its own
    finally:
        shapes._REGISTRY.pop("capsule", None)
    assert res["object"] == "capsule" and res["mesh"].endswith("capsule.stl") and len(res["hash"]) == 16
    assert res["buried"] is True and res["lifted"] is True and res["clear_of_bed"] is True
    assert res["object_rise_m"] >= 0.08


@pytest.mark.slow
def test_buried_push_cli_json():
    out = subprocess.run([sys.executable, str(EXAMPLES / "buried_push.py"), "--object", "cube", "--json",
                          "--steps", "10"],
                         capture_output=True, text=True, check=True, timeout=1200)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["object"] == "cube" and res["max_force_n"] > 1.0 and res["object_displacement_m"] > 0.005
