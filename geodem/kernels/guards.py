"""Guards and flags raised from inside a substep.

A kernel that finds a run going wrong records a code and where it happened. What is recorded does
not depend on thread timing: per code, the lowest (env, bead) that tripped it and the largest value
seen (both order-independent atomics), in the solver's :class:`geodem.engine.Guards` (``gd``).
:func:`flag_rebuild` asks for an env's lists to be rebuilt before the next substep (the state's
``need_rebuild`` and ``n_need``).
"""

import taichi as ti

__all__ = ["report_guard", "flag_rebuild"]


@ti.func
def report_guard(md: ti.template(), gd: ti.template(), code: ti.template(), e, i, value):
    """Raise guard ``code`` (severity = code) for item i of env e (a bead, or clump sphere i − N)."""
    ti.atomic_min(gd.err_where[code], e * (md.n_beads + md.n_clump_items) + i)
    ti.atomic_max(gd.err_value[code], value)
    ti.atomic_max(gd.err_code[None], code)


@ti.func
def flag_rebuild(st: ti.template(), e):
    """Rebuild env e's lists at the start of the next substep."""
    if ti.atomic_max(st.need_rebuild[e], 1) == 0:
        ti.atomic_add(st.n_need[None], 1)
