"""Test session setup: one Taichi init for the whole session (CPU, 2 threads) and a private bed cache."""

import os

import pytest

os.environ.setdefault("GEODEM_ARCH", "cpu")


@pytest.fixture(scope="session", autouse=True)
def geodem_runtime(tmp_path_factory):
    os.environ["GEODEM_CACHE"] = str(tmp_path_factory.mktemp("geodem-cache"))
    import geodem

    return geodem.init(arch="cpu", threads=min(2, os.cpu_count() or 1))
