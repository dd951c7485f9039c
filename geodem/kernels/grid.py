"""Neighbour search: a per-env cell grid (serial counting sort) and Verlet lists with a skin.

Items of env e are its beads (0 … N−1) and the spheres of its object's clump (N … N+S−1). The grid
of an env is rebuilt by one thread in item order, so the items of a cell are always in ascending
order and every list comes out in the same order whatever the thread count. A bead's list keeps
every bead within 2r + skin and every clump sphere within r + r_c + skin; a clump sphere's list keeps
the beads within r + r_c + skin. Lists are rebuilt when some item of the env has moved more than
skin / 2 since the last build; tangential history follows its partner through a rebuild.
"""

import taichi as ti

from .guards import report_guard
from .rigid import clump_world

__all__ = ["cell_coords", "build_grid_env", "build_list_bead", "build_list_clump", "ERR_LIST_OVERFLOW"]

ERR_LIST_OVERFLOW = 3


@ti.func
def cell_coords(st: ti.template(), p):
    """Integer cell (cx, cy, cz) of point p; points outside the grid fall into its border cells."""
    q = p * st.inv_cell
    cx = ti.cast(ti.min(ti.max(q[0], 0.0), st.ncell_x - 0.5), ti.i32)
    cy = ti.cast(ti.min(ti.max(q[1], 0.0), st.ncell_y - 0.5), ti.i32)
    cz = ti.cast(ti.min(ti.max(q[2], 0.0), st.ncell_z - 0.5), ti.i32)
    return cx, cy, cz


@ti.func
def _item_pos(st: ti.template(), e, j, par):
    p = ti.Vector([0.0, 0.0, 0.0])
    if j < st.n_beads:
        p = st.x[par, e, j]
    else:
        if ti.static(st.has_object):
            p, _, _ = clump_world(st, e, j - st.n_beads, par)
    return p


@ti.func
def _n_items(st: ti.template(), e):
    n = st.n_beads
    if ti.static(st.has_object):
        n += st.clump_count[e]
    return n


@ti.func
def build_grid_env(st: ti.template(), e, par):
    """Counting sort of env e's items into cells (one thread; ascending item index within a cell)."""
    n = _n_items(st, e)
    st.rebuilds[e] += 1
    for c in range(st.n_cells + 1):
        st.cell_start[e, c] = 0
    for j in range(n):
        cx, cy, cz = cell_coords(st, _item_pos(st, e, j, par))
        c = (cz * st.ncell_y + cy) * st.ncell_x + cx
        st.item_cell[e, j] = c
        st.cell_start[e, c + 1] += 1
    for c in range(st.n_cells):
        st.cell_start[e, c + 1] += st.cell_start[e, c]
    for c in range(st.n_cells):
        st.cell_fill[e, c] = st.cell_start[e, c]
    for j in range(n):
        c = st.item_cell[e, j]
        st.cell_items[e, st.cell_fill[e, c]] = j
        st.cell_fill[e, c] += 1


@ti.func
def _gather(st: ti.template(), e, self_j, pos, par, nbr: ti.template(), row, cap: ti.template(), beads_only: ti.template()):
    """Write into nbr[e, row, :] the items near pos (ascending cell, then item order); return the count."""
    cx, cy, cz = cell_coords(st, pos)
    x_lo = ti.max(cx - 1, 0)
    x_hi = ti.min(cx + 1, st.ncell_x - 1)
    cnt = 0
    for dz in ti.static(range(-1, 2)):
        for dy in ti.static(range(-1, 2)):
            zz = cz + dz
            yy = cy + dy
            if 0 <= zz < st.ncell_z and 0 <= yy < st.ncell_y:
                base = (zz * st.ncell_y + yy) * st.ncell_x
                for s in range(st.cell_start[e, base + x_lo], st.cell_start[e, base + x_hi + 1]):
                    j = st.cell_items[e, s]
                    if j != self_j:
                        cut2 = st.list_cut2
                        keep = True
                        if ti.static(st.has_object):
                            if j >= st.n_beads:
                                keep = not beads_only
                                cut2 = st.list_cut2_bc
                            elif beads_only:
                                cut2 = st.list_cut2_bc
                        if keep:
                            d = _item_pos(st, e, j, par) - pos
                            if d.dot(d) < cut2:
                                if cnt < cap:
                                    nbr[e, row, cnt] = j
                                cnt += 1
    return cnt


@ti.func
def _carry_history(nbr: ti.template(), count: ti.template(), shear: ti.template(), old_nbr: ti.template(),
                   old_shear: ti.template(), e, row, cnt, n_old):
    """New list of ``row`` has ``cnt`` entries: give each the history it had in the old list.

    Only contacts that were closed carry history (non-zero), so the search runs over those few.
    """
    count[e, row] = cnt
    for k in range(cnt):
        shear[e, row, k] = ti.Vector([0.0, 0.0, 0.0])
    for m in range(n_old):
        s = old_shear[e, row, m]
        if s[0] != 0.0 or s[1] != 0.0 or s[2] != 0.0:
            j = old_nbr[e, row, m]
            for k in range(cnt):
                if nbr[e, row, k] == j:
                    shear[e, row, k] = s


@ti.func
def build_list_bead(st: ti.template(), e, i, par):
    """Rebuild bead i's Verlet list from the grid, carrying tangential history over to kept partners."""
    n_old = st.nbr_count[e, i]
    for k in range(n_old):
        st.old_nbr[e, i, k] = st.nbr[e, i, k]
        st.old_shear[e, i, k] = st.shear[e, i, k]
    xi = st.x[par, e, i]
    cnt = _gather(st, e, i, xi, par, st.nbr, i, st.max_nbr, False)
    if cnt > st.max_nbr:
        report_guard(st, ERR_LIST_OVERFLOW, e, i, ti.cast(cnt, ti.f32))
        cnt = st.max_nbr
    _carry_history(st.nbr, st.nbr_count, st.shear, st.old_nbr, st.old_shear, e, i, cnt, n_old)
    st.x_ref[e, i] = xi


@ti.func
def build_list_clump(st: ti.template(), e, s, par):
    """Rebuild clump sphere s's list of nearby beads (its own contact history, kept across rebuilds)."""
    if s < st.clump_count[e]:
        n_old = st.cl_nbr_count[e, s]
        for k in range(n_old):
            st.cl_old_nbr[e, s, k] = st.cl_nbr[e, s, k]
            st.cl_old_shear[e, s, k] = st.cl_shear[e, s, k]
        p, _, _ = clump_world(st, e, s, par)
        cnt = _gather(st, e, st.n_beads + s, p, par, st.cl_nbr, s, st.max_nbr_clump, True)
        if cnt > st.max_nbr_clump:
            report_guard(st, ERR_LIST_OVERFLOW, e, st.n_beads + s, ti.cast(cnt, ti.f32))
            cnt = st.max_nbr_clump
        _carry_history(st.cl_nbr, st.cl_nbr_count, st.cl_shear, st.cl_old_nbr, st.cl_old_shear, e, s, cnt, n_old)
        st.cl_x_ref[e, s] = p
