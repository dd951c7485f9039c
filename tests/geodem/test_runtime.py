"""The process-wide Taichi runtime: one init per process, incompatible requests are errors."""

import os
import subprocess
import sys

import pytest

import geodem
from geodem.runtime import available_cpus, runtime_info


def test_init_is_idempotent(geodem_runtime):
    info = geodem.init()
    assert info is geodem_runtime
    assert geodem.init(arch="cpu") is info
    assert geodem.init(arch="auto") is info  # "auto" accepts what is running
    assert geodem.init(threads=info.threads) is info
    assert runtime_info() is info
    assert isinstance(info, geodem.RuntimeInfo)
    assert info.arch == "cpu"
    assert 1 <= info.threads <= available_cpus()


def test_different_thread_count_is_an_error(geodem_runtime):
    if available_cpus() < 2:
        pytest.skip("needs two cores to ask for a different thread count")
    other = 1 if geodem_runtime.threads != 1 else 2
    with pytest.raises(RuntimeError, match=f"already initialised with {geodem_runtime.threads} threads"):
        geodem.init(threads=other)
    assert geodem.init() is geodem_runtime  # nothing changed


def test_thread_request_is_capped_at_the_cores(geodem_runtime):
    if geodem_runtime.threads != available_cpus():
        pytest.skip("the session runtime does not use every core")
    assert geodem.init(threads=10_000) is geodem_runtime


def test_switching_arch_is_an_error(geodem_runtime):
    with pytest.raises(RuntimeError, match="cannot switch to cuda"):
        geodem.init(arch="cuda")


@pytest.mark.parametrize("threads", [0, -2, 1.5])
def test_bad_thread_count(threads):
    with pytest.raises(ValueError, match="threads must be a positive integer"):
        geodem.init(threads=threads)


def _fresh_python(code: str, **env):
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("GEODEM_")}
    full_env.update(env)
    return subprocess.run([sys.executable, "-c", code], env=full_env, capture_output=True, text=True, timeout=120)


def test_bogus_arch_from_the_environment():
    code = (
        "import geodem\n"
        "try:\n"
        "    geodem.init()\n"
        "except ValueError as e:\n"
        "    print('ValueError:', e)\n"
        "else:\n"
        "    print('no error')\n"
    )
    out = _fresh_python(code, GEODEM_ARCH="bogus")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ValueError:") and "GEODEM_ARCH" in out.stdout and "'bogus'" in out.stdout


def test_bogus_thread_count_from_the_environment():
    code = (
        "import geodem\n"
        "try:\n"
        "    geodem.init(arch='cpu')\n"
        "except ValueError as e:\n"
        "    print('ValueError:', e)\n"
    )
    out = _fresh_python(code, GEODEM_THREADS="many")
    assert out.returncode == 0, out.stderr
    assert "ValueError: GEODEM_THREADS must be a positive integer" in out.stdout


def test_fresh_process_takes_arch_and_threads_from_the_environment():
    code = "import geodem\ninfo = geodem.init()\nprint(info.arch, info.threads, geodem.init() is info)\n"
    out = _fresh_python(code, GEODEM_ARCH="cpu", GEODEM_THREADS="1")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["cpu", "1", "True"]
