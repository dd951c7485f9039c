"""The examples run and report what they claim (the longer ones are marked slow)."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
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


@pytest.mark.slow  # tests/geodem/test_user_objects.py buries and lifts a user mesh in the default run
def test_custom_object_buries_its_own_mesh_and_lifts_it_out():
    from geodem import shapes

    try:
        res = _load("custom_object").run()  # writes a capsule STL of its own
    finally:
        shapes._REGISTRY.pop("capsule", None)
    assert res["object"] == "capsule" and res["mesh"].endswith("capsule.stl") and len(res["hash"]) == 16
    assert res["buried"] is True and res["lifted"] is True and res["clear_of_bed"] is True
    assert res["object_rise_m"] >= 0.08


@pytest.mark.parametrize("slope_deg", [15.0, 30.0])
def test_column_collapse_reads_the_slope_of_a_cone(slope_deg):
    """The angle the example prints is the flank slope: beads packed in a cone of a known slope
    (and a few strays rolled far away) read back that slope."""
    mod = _load("column_collapse")
    r, centre = 0.004, np.array([0.2, 0.2])
    rng = np.random.default_rng(0)
    rho = np.sqrt(rng.uniform(0.0, 0.12**2, 20000))  # uniform over the disc
    phi = rng.uniform(0.0, 2 * np.pi, rho.size)
    top = 2 * r + np.tan(np.radians(slope_deg)) * (0.12 - rho) - r  # surface centres on the cone
    z = rng.uniform(2 * r, np.maximum(top, 2 * r))
    x = np.column_stack([centre[0] + rho * np.cos(phi), centre[1] + rho * np.sin(phi), z])
    strays = np.column_stack([centre[0] + np.linspace(0.5, 0.9, 40), np.full(40, centre[1]), np.full(40, 3 * r)])
    angle, profile = mod.repose_angle(np.concatenate([x, strays]), r, centre)
    assert angle == pytest.approx(slope_deg, abs=2.0)
    assert profile[:, 0].max() < 0.2  # the strays are left out of the profile


@pytest.mark.slow
def test_buried_push_cli_json():
    out = subprocess.run([sys.executable, str(EXAMPLES / "buried_push.py"), "--object", "cube", "--json",
                          "--steps", "10"],
                         capture_output=True, text=True, check=True, timeout=1200)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["object"] == "cube" and res["max_force_n"] > 1.0 and res["object_displacement_m"] > 0.005
