"""Force-threshold calibration: an object-free drag along another trajectory stays below the
calibrated threshold on ≥ 95 % of action steps, while pushing a buried object exceeds it."""

from dataclasses import replace

import numpy as np
import pytest

import geodem
from geodem.calibrate import CALIBRATION_TRAJECTORY, calibrate, calibration_scene_config, drag
from geodem.config import ObjectConfig

# A shallower bed than the default (2200 beads in the same 0.32 m box, ~6.5 cm deep) keeps the test
# fast; the fingers still work 15 mm above the floor, fully submerged, and the drag keeps them as
# far from the walls as on the default bed (a bead squeezed between a finger and a wall would read
# as a pushing contact).
SMALL_BED = geodem.BedConfig(count=2200, settle_time_s=0.6)
# 26 action steps, so that "at least 95 %" means what it says (one step above the threshold is allowed;
# the largest bead force of a step is a noisy quantity, and the calibration's own maximum is one draw)
OTHER_TRAJECTORY = (((1, 0, 0),) * 4 + ((0, -1, 0),) * 2 + ((0, 0, -15),) * 2 + ((-1, 1, 0),) * 2 + ((1, 0, 0),) * 3
                    + ((0, 1, 0),) * 2 + ((0, 0, 15),) * 2 + ((1, 0, 0),) * 4 + ((-1, -1, 0),) * 2 + ((1, 0, 0),) * 3)


@pytest.fixture(scope="module")
def calibration():
    return calibrate(seed=0, bed=SMALL_BED, progress=False)


def test_calibration_reports_the_next_integer(calibration):
    assert calibration["threshold_n"] == int(np.floor(calibration["max_force_n"])) + 1
    assert 0.2 < calibration["max_force_n"] < 20.0  # the drag touched beads, and gently
    assert len(calibration["forces_n"]) == len(CALIBRATION_TRAJECTORY)
    assert calibration["n_beads"] == 2200


def test_object_free_drag_stays_below_threshold(calibration):
    scene = geodem.Scene(calibration_scene_config(0, SMALL_BED), progress=False)  # the same banked bed
    forces = drag(scene, OTHER_TRAJECTORY)
    assert (forces > 0).mean() > 0.5  # the fingers do feel the beads
    assert (forces < calibration["threshold_n"]).mean() >= 0.95


def test_pushing_a_buried_object_exceeds_threshold(calibration):
    cfg = replace(calibration_scene_config(0, SMALL_BED), objects=ObjectConfig(shapes=("cube",)),
                  bed=replace(SMALL_BED, initial="settled", bank_size=1, gripper_inserted=True))
    scene = geodem.Scene(cfg, progress=False)
    x0 = scene.object_state()["x"][0].copy()
    forces = drag(scene, ((1, 0, 0),) * 16)  # the finger meets the cube after ~7 steps, then pushes it
    assert forces.max() > calibration["threshold_n"]
    assert np.linalg.norm(scene.object_state()["x"][0] - x0) > 0.01  # and the push moved it


def test_several_beds_report_each_bed_and_the_threshold_above_all(calibration):
    res = calibrate(seed=0, bed=SMALL_BED, progress=False, beds=2)
    assert res["beds"] == 2 and len(res["per_bed_max_n"]) == 2
    assert res["per_bed_max_n"][0] == round(calibration["max_force_n"], 4)  # bed 0 is the single-bed run's bed
    assert res["max_force_n"] == pytest.approx(max(res["per_bed_max_n"]), abs=1e-4)
    assert res["threshold_n"] == int(np.floor(res["max_force_n"])) + 1
    assert res["per_bed_mean_n"] == pytest.approx(np.mean(res["per_bed_max_n"]), abs=1e-4)
    assert res["physics_version"] == geodem.PHYSICS_VERSION
    with pytest.raises(ValueError, match="beds"):
        calibrate(seed=0, bed=SMALL_BED, progress=False, beds=0)
