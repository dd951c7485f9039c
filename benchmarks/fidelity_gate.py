"""The success part of the fidelity gate: two evaluation results (``geodem_rl.evaluate --json``) of
the same method, seeds, beds and layouts, one without and one with a change, compared per object and
on average. The change passes when the two averages lie within 2 standard errors of their difference
(each average's standard error from its binomial trials; the two taken as independent, which is
conservative for paired trials).

    python benchmarks/fidelity_gate.py docs/results/gate_closing_0.1.json docs/results/gate_closing_0.2.json
    python benchmarks/fidelity_gate.py BASE.json CHANGED.json --markdown    # the table as Markdown
"""

from __future__ import annotations

import argparse
import json
import math


def compare(base: dict, changed: dict) -> dict:
    """Per-object rates, averages, their difference and its standard error, and the verdict."""
    for key in ("method", "mode", "physics", "trials_per_object", "seed"):
        if base.get(key) != changed.get(key):
            raise ValueError(f"{key} differs: {base.get(key)!r} against {changed.get(key)!r} "
                             "(the gate compares like with like)")
    if not (base.get("complete", True) and changed.get("complete", True)):
        raise ValueError("a partial result (\"complete\": false): finish both evaluations first")
    objects = list(base["per_object"])
    if list(changed["per_object"]) != objects:
        raise ValueError(f"objects differ: {objects} against {list(changed['per_object'])}")
    n = int(base["trials_per_object"]) * len(objects)
    a, b = float(base["average"]), float(changed["average"])
    se = math.sqrt(a * (1 - a) / n + b * (1 - b) / n)
    diff = b - a
    return {"objects": objects, "per_object": {o: (base["per_object"][o], changed["per_object"][o]) for o in objects},
            "trials": n, "average": (a, b), "difference": diff, "se_difference": se,
            "passes": abs(diff) <= 2 * se}


def markdown(res: dict, labels=("without", "with")) -> str:
    rows = [f"| object | {labels[0]} | {labels[1]} |", "|---|---|---|"]
    rows += [f"| {o} | {x:.2f} | {y:.2f} |" for o, (x, y) in res["per_object"].items()]
    a, b = res["average"]
    rows.append(f"| **average** ({res['trials']} trials) | **{a:.3f}** | **{b:.3f}** |")
    verdict = "passes" if res["passes"] else "fails"
    rows.append("")
    rows.append(f"Difference {res['difference']:+.3f}, standard error {res['se_difference']:.3f}: "
                f"{abs(res['difference']) / res['se_difference']:.2f} SE, the gate (≤ 2 SE) {verdict}.")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("base", help="evaluate --json result without the change")
    ap.add_argument("changed", help="evaluate --json result with the change")
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    args = ap.parse_args(argv)
    with open(args.base) as f:
        base = json.load(f)
    with open(args.changed) as f:
        changed = json.load(f)
    res = compare(base, changed)
    if args.markdown:
        print(markdown(res))
    else:
        print(json.dumps(res))
    return 0 if res["passes"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
