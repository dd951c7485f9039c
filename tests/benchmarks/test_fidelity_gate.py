"""The success gate's comparison of two evaluation results (benchmarks/fidelity_gate.py)."""

import importlib.util
import json
import math
from pathlib import Path

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "fidelity_gate", Path(__file__).resolve().parents[2] / "benchmarks" / "fidelity_gate.py")
gate = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(gate)


def _result(rates, trials=20, **kw):
    return {"method": "a2g", "mode": "granular", "physics": "fast", "trials_per_object": trials, "seed": 0,
            "per_object": dict(rates), "average": sum(rates.values()) / len(rates), "complete": True, **kw}


def test_difference_within_two_standard_errors_passes_and_beyond_fails(tmp_path):
    base = _result({"cube": 0.35, "ball": 0.75})  # average 0.55 over 40 trials
    se = math.sqrt(2 * 0.55 * 0.45 / 40)  # ~0.111 for two averages of 0.55
    close = gate.compare(base, _result({"cube": 0.30, "ball": 0.70}))
    assert close["difference"] == pytest.approx(-0.05)
    assert close["se_difference"] == pytest.approx(math.sqrt(0.55 * 0.45 / 40 + 0.5 * 0.5 / 40))
    assert close["passes"]
    far = gate.compare(base, _result({"cube": 0.05, "ball": 0.25}))
    assert abs(far["difference"]) > 2 * se and not far["passes"]
    # the CLI's exit status is the verdict
    a, b, c = (tmp_path / n for n in ("a.json", "b.json", "c.json"))
    a.write_text(json.dumps(base))
    b.write_text(json.dumps(_result({"cube": 0.30, "ball": 0.70})))
    c.write_text(json.dumps(_result({"cube": 0.05, "ball": 0.25})))
    assert gate.main([str(a), str(b), "--markdown"]) == 0
    assert gate.main([str(a), str(c)]) == 1


def test_unlike_results_are_refused():
    base = _result({"cube": 0.35})
    with pytest.raises(ValueError, match="seed differs"):
        gate.compare(base, _result({"cube": 0.35}, seed=1))
    with pytest.raises(ValueError, match="partial"):
        gate.compare(base, _result({"cube": 0.35}, complete=False))
    with pytest.raises(ValueError, match="objects differ"):
        gate.compare(base, _result({"ball": 0.35}))
