"""Golden state hashes: the engine's results on three small scenes (a bed, a gripper grasping the
buried cube, the tabletop; ``benchmarks/state_hashes.py``) are the committed ones, bit for bit.

A refactor of the engine (model / state / solver, new bead types that leave monodisperse scenes as
they are) must keep them; a physics change bumps ``PHYSICS_VERSION`` and records new ones. The
hashes hold for any thread count, but LLVM compiles for the host CPU (its family and model choose
the instruction schedule and where multiply-adds fuse), so each record names the CPU it was made
on, and the hashes are compared only on such a CPU (skipped, saying so, on another). Seen: two
"AMD EPYC" hosts with the same flags gave the same bed and table hashes and different gripper ones."""

import json
import sys
from pathlib import Path

import pytest

import geodem

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = json.loads((Path(__file__).with_name("golden_state_hashes.json")).read_text())
_FLAGS = {"avx", "avx2", "avx512f", "avx512vl", "fma", "sse4_2"}


def cpu_fingerprint() -> dict:
    """The host CPU's model name, family and model number, and the instruction-set flags that change
    what LLVM emits."""
    info, flags = {}, set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("model name", "cpu family", "model") and key not in info:
                info[key] = value.strip()
            elif key == "flags" and not flags:
                flags = set(value.split()) & _FLAGS
    except OSError:
        pass
    return {"model": info.get("model name", ""), "family": info.get("cpu family", ""),
            "model_number": info.get("model", ""), "flags": sorted(flags)}


def test_the_recorded_hashes_belong_to_this_physics_version():
    assert GOLDEN["physics_version"] == geodem.PHYSICS_VERSION, \
        "a physics change: record new golden hashes (python benchmarks/state_hashes.py)"
    assert GOLDEN["records"] and all(set(r["cpu"]) == set(cpu_fingerprint()) for r in GOLDEN["records"])


def test_state_hashes_are_the_golden_ones():
    here = cpu_fingerprint()
    record = next((r for r in GOLDEN["records"] if r["cpu"] == here), None)
    if record is None:
        pytest.skip(f"golden hashes were recorded on {[r['cpu'] for r in GOLDEN['records']]}; this CPU is {here}")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import state_hashes
    finally:
        sys.path.pop(0)
    assert state_hashes.scenes() == record["hashes"]
