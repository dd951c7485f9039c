"""The package's structure: no import cycle inside geodem/ (function-level imports included), and
neither geodem/ nor the engine's own benchmarks import the task package geodem_rl."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ENGINE_BENCHMARKS = ("steps_per_sec.py", "contact_law.py", "preset_fidelity.py", "state_hashes.py")


def _imports(path: Path) -> set[str]:
    """Modules ``path`` imports (absolute names), at any depth of the file."""
    base = list(path.relative_to(ROOT).with_suffix("").parts[:-1])  # the package a relative import starts in
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            parent = base[: len(base) - node.level + 1] if node.level else []
            name = ".".join(parent + ([node.module] if node.module else []))
            out.add(name)
            # "from . import x" / "from .kernels import grid": the submodules, when they are ones
            out |= {f"{name}.{a.name}" for a in node.names}
    return out


def _graph(package: str) -> dict[str, set[str]]:
    files = sorted((ROOT / package).rglob("*.py"))
    names = {".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): f for f in files}
    return {m: {i for i in _imports(f) if i in names and i != m} for m, f in names.items()}


def test_no_import_cycle_inside_geodem():
    graph = _graph("geodem")
    graph["geodem"] = set()  # the package's __init__ re-exports the modules; they never need it
    state: dict[str, int] = {}

    def visit(m, path):
        state[m] = 1
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                pytest.fail("import cycle: " + " -> ".join(path + [m, n]))
            if n not in state:
                visit(n, path + [m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])


ENGINE_FILES = sorted((ROOT / "geodem").rglob("*.py")) + [ROOT / "benchmarks" / b for b in ENGINE_BENCHMARKS]


@pytest.mark.parametrize("path", ENGINE_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_engine_does_not_import_the_task(path):
    assert not {i for i in _imports(path) if i == "geodem_rl" or i.startswith("geodem_rl.")}
