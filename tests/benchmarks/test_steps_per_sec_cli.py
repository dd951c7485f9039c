"""The throughput benchmark's command line refuses what it would otherwise ignore (before it runs anything)."""

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "steps_per_sec.py"


@pytest.mark.parametrize("flags, message", [
    (["--series", "--scene", "gripper-4000"], "it takes no --scene"),
    (["--series", "--num-envs", "4", "--vs-bed"], "it takes no --num-envs, --vs-bed"),
    (["--series", "--repeats", "2"], "allowed >= 3"),
    (["--vs-bed", "--repeats", "1"], "allowed >= 3"),
    (["--scene", "gripper-4000", "--anchor", "liggghts"], "bed-only scenes"),
    (["--num-envs", "0"], "must be >= 1"),
])
def test_conflicting_flags_are_refused(flags, message):
    out = subprocess.run([sys.executable, str(SCRIPT), *flags], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and message in out.stderr
