"""Golden state hashes: the engine's results on three small scenes (a bed, a gripper grasping the
buried cube, the tabletop; ``benchmarks/state_hashes.py``) are the committed ones, bit for bit.

A refactor of the engine (model / state / solver, new bead types that leave monodisperse scenes as
they are) must keep them; a physics change bumps ``PHYSICS_VERSION`` and records new ones. The
hashes hold for any thread count, but LLVM compiles for the host CPU (vector width, FMA), so they
are compared on a CPU like the one they were recorded on, and skipped, saying so, on another."""

import json
import sys
from pathlib import Path

import pytest

import geodem

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = json.loads((Path(__file__).with_name("golden_state_hashes.json")).read_text())
_FLAGS = {"avx", "avx2", "avx512f", "avx512vl", "fma", "sse4_2"}


def cpu_fingerprint() -> dict:
    """The host CPU's model name and the instruction-set flags that change what LLVM emits."""
    model, flags = "", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and not model:
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = set(value.split()) & _FLAGS
    except OSError:
        pass
    return {"model": model, "flags": sorted(flags)}


def test_the_recorded_hashes_belong_to_this_physics_version():
    assert GOLDEN["physics_version"] == geodem.PHYSICS_VERSION, \
        "a physics change: record new golden hashes (python benchmarks/state_hashes.py)"


def test_state_hashes_are_the_golden_ones():
    here = cpu_fingerprint()
    if here != GOLDEN["cpu"]:
        pytest.skip(f"golden hashes were recorded on {GOLDEN['cpu']}; this CPU is {here}")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import state_hashes
    finally:
        sys.path.pop(0)
    assert state_hashes.scenes() == GOLDEN["hashes"]
