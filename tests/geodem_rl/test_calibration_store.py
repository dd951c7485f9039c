"""The task's stored force thresholds: calibrated for this physics version, refused for another."""

import json

import pytest

import geodem
from geodem.errors import ConfigError
from geodem_rl.calibrate import CALIBRATION_FILE, calibrated_threshold
from geodem_rl.config import TaskConfig, validate_task


@pytest.mark.parametrize("physics", ["paper", "fast"])
def test_each_preset_is_calibrated_for_this_physics_version(physics):
    entry = json.loads(CALIBRATION_FILE.read_text())[physics]
    assert entry["physics_version"] == geodem.PHYSICS_VERSION  # re-run the calibration after a physics change
    assert entry["beds"] >= 10 and len(entry["per_bed_max_n"]) == entry["beds"]
    assert entry["threshold_n"] == int(max(entry["per_bed_max_n"]) // 1) + 1
    assert TaskConfig(mode="granular", physics=physics).threshold_n == entry["threshold_n"]


def test_a_calibration_of_another_physics_version_is_refused(tmp_path):
    stale = tmp_path / "calibration.json"
    stale.write_text(json.dumps({"fast": {"physics_version": geodem.PHYSICS_VERSION - 1, "threshold_n": 4}}))
    with pytest.raises(ConfigError, match="python -m geodem_rl.calibrate --physics fast"):
        calibrated_threshold("fast", stale)
    with pytest.raises(ConfigError, match="physics = 'paper'"):
        calibrated_threshold("paper", stale)
    assert validate_task(TaskConfig(mode="granular", force_threshold_n=3.0)).threshold_n == 3.0  # given: not read


def test_the_documented_thresholds_are_the_stored_calibration():
    """docs/task.md quotes each preset's stored calibration; a re-calibration that is not written up
    there (or a doc edit that is not a calibration) fails here."""
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "task.md").read_text()
    stored = json.loads(CALIBRATION_FILE.read_text())
    version = re.search(r"At physics version (\d+):", doc)
    assert version and int(version.group(1)) == geodem.PHYSICS_VERSION
    quoted = {m.group(1): m.groups()[1:] for m in re.finditer(
        r"`(fast|paper)` \*\*(\d+) N\*\* \((?:per-bed maxima )?([\d.]+) ± ([\d.]+) N,\s+largest ([\d.]+) N\)", doc)}
    assert set(quoted) == {"fast", "paper"}
    for physics, (threshold, mean, std, largest) in quoted.items():
        entry = stored[physics]
        assert int(threshold) == entry["threshold_n"]
        assert (mean, std, largest) == (f"{entry['per_bed_mean_n']:.2f}", f"{entry['per_bed_std_n']:.2f}",
                                        f"{entry['max_force_n']:.2f}")
