"""``python -m geodem``: points to the command-line tools."""

print("geodem tools: python -m geodem.calibrate [--json]; python benchmarks/steps_per_sec.py --help")
