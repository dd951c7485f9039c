"""Test session setup: one Taichi init for the whole session (CPU, 2 threads) and a private bed cache."""

import os

import pytest

os.environ.setdefault("GEODEM_ARCH", "cpu")


@pytest.fixture(scope="session", autouse=True)
def geodem_runtime(tmp_path_factory):
    os.environ["GEODEM_CACHE"] = str(tmp_path_factory.mktemp("geodem-cache"))
    import geodem

    # GEODEM_THREADS=1 when another busy process shares the cores (spinning workers need their cores)
    threads = int(os.environ.get("GEODEM_THREADS", 0)) or min(2, os.cpu_count() or 1)
    return geodem.init(arch="cpu", threads=threads)


@pytest.fixture
def clean_shape_registry():
    """The test starts and ends with the shape registry it found (the registry is process-wide)."""
    from geodem import shapes

    before = dict(shapes._REGISTRY)
    yield
    shapes._REGISTRY.clear()
    shapes._REGISTRY.update(before)
