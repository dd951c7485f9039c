"""Process-wide Taichi runtime: the one place that calls ``ti.init``.

The arch comes from ``GEODEM_ARCH`` (``cpu``, ``cuda`` or ``auto``; default ``auto``), the CPU thread
count from ``GEODEM_THREADS`` (default: every core this process may run on). Taichi can be initialised
once per process, so :func:`init` is idempotent: a second call with compatible arguments returns the
same :class:`RuntimeInfo`; asking for a different arch or thread count afterwards is an error.
"""

from __future__ import annotations

import contextlib
import io
import os
from dataclasses import dataclass

__all__ = ["RuntimeInfo", "init", "runtime_info", "available_cpus"]

_ARCHS = ("cpu", "cuda", "auto")


@dataclass(frozen=True)
class RuntimeInfo:
    """What :func:`init` set up: ``arch`` is ``"cpu"`` or ``"cuda"``; ``threads`` is the CPU pool size."""

    arch: str
    threads: int


_INFO: RuntimeInfo | None = None


def available_cpus() -> int:
    """Number of cores this process may run on (its affinity mask, not the machine's core count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count() or 1


def _requested_arch(arch: str | None) -> str:
    arch = (arch or os.environ.get("GEODEM_ARCH") or "auto").strip().lower()
    if arch not in _ARCHS:
        raise ValueError(f"GEODEM_ARCH / arch must be one of {', '.join(_ARCHS)}; got {arch!r}")
    return arch


def _requested_threads(threads: int | None) -> int:
    if threads is None:
        env = os.environ.get("GEODEM_THREADS")
        if env:
            try:
                threads = int(env)
            except ValueError:
                raise ValueError(f"GEODEM_THREADS must be a positive integer; got {env!r}") from None
    if threads is None:
        return available_cpus()
    if int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be a positive integer; got {threads!r}")
    # The CPU step kernel runs one worker per pool thread that meet at spin barriers: more workers
    # than cores would only make them wait on each other, so the pool is capped at the core count.
    return min(int(threads), available_cpus())


def init(arch: str | None = None, threads: int | None = None, quiet: bool = True) -> RuntimeInfo:
    """Initialise Taichi once for this process and return what was chosen.

    arch: ``"cpu"``, ``"cuda"`` or ``"auto"`` (CUDA if it initialises, else CPU); default from
    ``GEODEM_ARCH``. threads: CPU thread count (capped at the available cores); default from
    ``GEODEM_THREADS``. quiet: hide Taichi's banner and its start-up line.
    """
    global _INFO
    want_arch = _requested_arch(arch)
    want_threads = _requested_threads(threads)
    if _INFO is not None:
        if (arch is not None or "GEODEM_ARCH" in os.environ) and want_arch not in ("auto", _INFO.arch):
            raise RuntimeError(
                f"geodem is already initialised on {_INFO.arch}; Taichi cannot switch to {want_arch} "
                "in the same process (start a new process)"
            )
        if threads is not None and want_threads != _INFO.threads:
            raise RuntimeError(
                f"geodem is already initialised with {_INFO.threads} threads; cannot change to "
                f"{want_threads} in the same process"
            )
        return _INFO
    if quiet:
        os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
    import taichi as ti

    common = dict(
        cpu_max_num_threads=want_threads,
        log_level=ti.ERROR if quiet else ti.WARN,
        default_fp=ti.f32,
        # Taichi otherwise groups a short CPU loop into one task, which would run our per-thread
        # workers one after the other (and deadlock at their first barrier).
        make_cpu_multithreading_loop=False,
        random_seed=0,
    )
    chosen = None
    sink = io.StringIO()
    for candidate in (["cuda", "cpu"] if want_arch == "auto" else [want_arch]):
        ti_arch = ti.cuda if candidate == "cuda" else ti.cpu
        try:
            with contextlib.redirect_stdout(sink) if quiet else contextlib.nullcontext():
                ti.init(arch=ti_arch, **common)
        except Exception:
            if want_arch != "auto":
                raise
            continue
        actual = "cuda" if ti.lang.impl.current_cfg().arch == ti.cuda else "cpu"
        if candidate == "cuda" and actual != "cuda":
            if want_arch == "cuda":
                raise RuntimeError("GEODEM_ARCH=cuda but Taichi found no usable CUDA device")
            # Taichi fell back to CPU by itself: keep that initialisation.
        chosen = actual
        break
    if chosen is None:  # pragma: no cover - ti.init(cpu) does not fail
        raise RuntimeError("Taichi could not be initialised")
    _INFO = RuntimeInfo(arch=chosen, threads=want_threads)
    return _INFO


def runtime_info() -> RuntimeInfo:
    """The active runtime, initialising it with the defaults if nothing has yet."""
    return _INFO if _INFO is not None else init()
