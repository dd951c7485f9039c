"""Neighbour search: a per-env cell grid (serial counting sort) and per-bead Verlet lists with a skin.

The grid of env e is rebuilt by one thread in bead-index order, so the beads of a cell are always in
ascending index order and every list comes out in the same order whatever the thread count. A list
keeps every bead within 2r + skin; it is rebuilt when some bead of the env has moved more than
skin / 2 since the last build. Tangential history follows its partner through a rebuild.
"""


import taichi as ti

from .guards import report_guard

__all__ = ["cell_coords", "build_grid_env", "build_list_bead", "ERR_LIST_OVERFLOW"]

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
def build_grid_env(st: ti.template(), e, par):
    """Counting sort of env e's beads into cells (one thread; ascending bead index within a cell)."""
    for c in range(st.n_cells + 1):
        st.cell_start[e, c] = 0
    for i in range(st.n_beads):
        cx, cy, cz = cell_coords(st, st.x[par, e, i])
        c = (cz * st.ncell_y + cy) * st.ncell_x + cx
        st.bead_cell[e, i] = c
        st.cell_start[e, c + 1] += 1
    for c in range(st.n_cells):
        st.cell_start[e, c + 1] += st.cell_start[e, c]
    for c in range(st.n_cells):
        st.cell_fill[e, c] = st.cell_start[e, c]
    for i in range(st.n_beads):
        c = st.bead_cell[e, i]
        st.cell_beads[e, st.cell_fill[e, c]] = i
        st.cell_fill[e, c] += 1


@ti.func
def build_list_bead(st: ti.template(), e, i, par):
    """Rebuild bead i's Verlet list from the grid, carrying tangential history over to kept partners."""
    n_old = st.nbr_count[e, i]
    for k in range(n_old):
        st.old_nbr[e, i, k] = st.nbr[e, i, k]
        st.old_shear[e, i, k] = st.shear[e, i, k]
    xi = st.x[par, e, i]
    cx, cy, cz = cell_coords(st, xi)
    x_lo = ti.max(cx - 1, 0)
    x_hi = ti.min(cx + 1, st.ncell_x - 1)
    cnt = 0
    for dz in ti.static(range(-1, 2)):
        for dy in ti.static(range(-1, 2)):
            zz = cz + dz
            yy = cy + dy
            if 0 <= zz < st.ncell_z and 0 <= yy < st.ncell_y:
                row = (zz * st.ncell_y + yy) * st.ncell_x
                for s in range(st.cell_start[e, row + x_lo], st.cell_start[e, row + x_hi + 1]):
                    j = st.cell_beads[e, s]
                    d = st.x[par, e, j] - xi
                    if j != i and d.dot(d) < st.list_cut2:
                        if cnt < st.max_nbr:
                            st.nbr[e, i, cnt] = j
                        cnt += 1
    if cnt > st.max_nbr:
        report_guard(st, ERR_LIST_OVERFLOW, e, i, ti.cast(cnt, ti.f32))
        cnt = st.max_nbr
    st.nbr_count[e, i] = cnt
    for k in range(cnt):
        j = st.nbr[e, i, k]
        kept = ti.Vector([0.0, 0.0, 0.0])
        for m in range(n_old):
            if st.old_nbr[e, i, m] == j:
                kept = st.old_shear[e, i, m]
        st.shear[e, i, k] = kept
    st.x_ref[e, i] = xi
