"""Neighbour search: a per-env cell grid (serial counting sort) and Verlet lists with a skin.

Items of env e are its beads (0 … N−1) and the spheres of its object's clump (N … N+S−1). The grid
of an env is rebuilt by one thread in item order, so the items of a cell are always in ascending
order (a cell's beads before its clump spheres, ``cell_bead_end`` marking where they end) and every
list comes out in the same order whatever the thread count. A bead has two lists:
``nbr`` keeps every bead within 2r + skin, ``bc_nbr`` every clump sphere within r + r_c + skin (kept
apart so that the bead–bead list, read by every bead every substep, stays ``sim.max_neighbors``
wide; most beads have no clump sphere near). A clump sphere's list keeps the beads within
r + r_c + skin. Lists are rebuilt when some item of the env has moved more than skin / 2 since the
last build; tangential history follows its partner through a rebuild.
"""

import taichi as ti

from .gripper import finger_centre, finger_near
from .guards import report_guard
from .planes import wall_gap
from .rigid import clump_world

__all__ = ["CELL_REACH", "cell_coords", "build_grid_env", "build_list_bead", "build_mirror", "build_list_clump",
           "ERR_LIST_OVERFLOW",
           "ERR_SLOT_OVERFLOW"]

# Cells are 1 / CELL_REACH of the list cut-off wide and a list scans CELL_REACH cells each way.
# Half-size cells (2) scan (5/2)³ ≈ 15.6 cut-off cubes instead of 3³ = 27, but measured on the
# gripper-4000 bed (one thread) the lists took as long (2.09 ms against 1.93 ms) and the serial
# grid build over 8.6× the cells five times longer (0.98 ms against 0.18 ms): 1 is faster.
CELL_REACH = 1
ERR_LIST_OVERFLOW = 3  # a bead list (bead–bead, or a clump sphere's beads) is full
ERR_SLOT_OVERFLOW = 4  # a bead's clump-sphere list (objects.bead_slots) is full


@ti.func
def cell_coords(md: ti.template(), p):
    """Integer cell (cx, cy, cz) of point p; points outside the grid fall into its border cells."""
    q = p * md.inv_cell
    cx = ti.cast(ti.min(ti.max(q[0], 0.0), md.ncell_x - 0.5), ti.i32)
    cy = ti.cast(ti.min(ti.max(q[1], 0.0), md.ncell_y - 0.5), ti.i32)
    cz = ti.cast(ti.min(ti.max(q[2], 0.0), md.ncell_z - 0.5), ti.i32)
    return cx, cy, cz


@ti.func
def _item_pos(md: ti.template(), st: ti.template(), e, j, par):
    p = ti.Vector([0.0, 0.0, 0.0])
    if j < md.n_beads:
        p = st.x[par, e, j]
    else:
        if ti.static(md.has_object):
            p, _, _ = clump_world(st, e, j - md.n_beads, par)
    return p


@ti.func
def _n_items(md: ti.template(), st: ti.template(), e):
    n = md.n_beads
    if ti.static(md.has_object):
        n += st.clump_count[e]
    return n


@ti.func
def build_grid_env(md: ti.template(), st: ti.template(), e, par):
    """Counting sort of env e's items into cells (one thread; ascending item index within a cell)."""
    n = _n_items(md, st, e)
    st.rebuilds[e] += 1
    if ti.static(md.has_object):  # the poses the skin rules of the object and the fingers start from
        st.obj_x_ref[e] = st.obj_x[par, e]
        st.obj_q_ref[e] = st.obj_q[par, e]
        if ti.static(md.has_gripper):
            for fi in ti.static(range(2)):
                st.gr_fc_ref[e, fi] = finger_centre(st, e, fi)
    # Without beads (the tabletop) no list has anything to find: no grid. Otherwise a counting sort.
    if ti.static(md.n_beads > 0):
        for c in range(md.n_cells + 1):
            st.cell_start[e, c] = 0
        for j in range(n):
            cx, cy, cz = cell_coords(md, _item_pos(md, st, e, j, par))
            c = (cz * md.ncell_y + cy) * md.ncell_x + cx
            st.item_cell[e, j] = c
            st.cell_start[e, c + 1] += 1
        for c in range(md.n_cells):
            st.cell_start[e, c + 1] += st.cell_start[e, c]
        for c in range(md.n_cells):
            st.cell_fill[e, c] = st.cell_start[e, c]
        _fill_cells(st, e, 0, md.n_beads)
        if ti.static(md.has_object):
            for c in range(md.n_cells):
                st.cell_bead_end[e, c] = st.cell_fill[e, c]
            _fill_cells(st, e, md.n_beads, n)


@ti.func
def _fill_cells(st: ti.template(), e, lo, hi):
    """Append items lo … hi − 1 of env e to their cells, in item order."""
    for j in range(lo, hi):
        c = st.item_cell[e, j]
        st.cell_items[e, st.cell_fill[e, c]] = j
        st.cell_fill[e, c] += 1


@ti.func
def _gather(md: ti.template(), st: ti.template(), e, self_j, pos, par, row, for_clump: ti.template()):
    """The items near pos (ascending cell, then item order), written into row ``row`` of the lists.

    For a bead (``for_clump`` False): beads into ``nbr``, clump spheres into ``bc_nbr``; for a clump
    sphere: beads into ``cl_nbr``. Returns the two counts (beads, clump spheres), which may exceed
    the list widths (the caller reports an overflow)."""
    cx, cy, cz = cell_coords(md, pos)
    x_lo = ti.max(cx - CELL_REACH, 0)
    x_hi = ti.min(cx + CELL_REACH, md.ncell_x - 1)
    cnt = 0
    cnt_c = 0
    cut2 = md.list_cut2_bc if ti.static(for_clump) else md.list_cut2
    # without beads there is no grid (build_grid_env) and nothing to find
    for dz in ti.static(range(-CELL_REACH, CELL_REACH + 1) if md.n_beads > 0 else range(0)):
        for dy in ti.static(range(-CELL_REACH, CELL_REACH + 1)):
            zz = cz + dz
            yy = cy + dy
            if ti.static(for_clump):
                # a clump sphere lists beads only: each cell's beads, not the clump spheres after them
                # (a cell by the object holds many of its spheres)
                if 0 <= zz < md.ncell_z and 0 <= yy < md.ncell_y:
                    base = (zz * md.ncell_y + yy) * md.ncell_x
                    for c in range(base + x_lo, base + x_hi + 1):
                        for s in range(st.cell_start[e, c], st.cell_bead_end[e, c]):
                            j = st.cell_items[e, s]
                            d = st.x[par, e, j] - pos
                            if d.dot(d) < cut2:
                                if cnt < md.max_nbr_clump:
                                    st.cl_nbr[e, row, cnt] = j
                                cnt += 1
            elif 0 <= zz < md.ncell_z and 0 <= yy < md.ncell_y:
                base = (zz * md.ncell_y + yy) * md.ncell_x
                for s in range(st.cell_start[e, base + x_lo], st.cell_start[e, base + x_hi + 1]):
                    j = st.cell_items[e, s]
                    if j < md.n_beads:
                        if j != self_j:
                            d = st.x[par, e, j] - pos
                            if d.dot(d) < cut2:
                                if cnt < md.max_nbr:
                                    st.nbr[e, row, cnt] = j
                                cnt += 1
                    else:
                        if ti.static(md.has_object):
                            d = st.cl_pos[e, j - md.n_beads] - pos
                            if d.dot(d) < md.list_cut2_bc:
                                if cnt_c < md.max_bc:
                                    st.bc_nbr[e, row, cnt_c] = j - md.n_beads
                                cnt_c += 1
    return cnt, cnt_c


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
def build_list_bead(md: ti.template(), st: ti.template(), gd: ti.template(), e, i, par):
    """Rebuild bead i's lists from the grid, carrying tangential history over to kept partners."""
    n_old = st.nbr_count[e, i]
    for k in range(n_old):
        st.old_nbr[e, i, k] = st.nbr[e, i, k]
        st.old_shear[e, i, k] = st.shear[e, i, k]
    n_old_c = 0
    if ti.static(md.has_object):
        n_old_c = st.bc_count[e, i]
        for k in range(n_old_c):
            st.bc_old_nbr[e, i, k] = st.bc_nbr[e, i, k]
            st.bc_old_shear[e, i, k] = st.bc_shear[e, i, k]
    xi = st.x[par, e, i]
    cnt, cnt_c = _gather(md, st, e, i, xi, par, i, False)
    if cnt > md.max_nbr:
        report_guard(md, gd, ERR_LIST_OVERFLOW, e, i, ti.cast(cnt, ti.f32))
        cnt = md.max_nbr
    _carry_history(st.nbr, st.nbr_count, st.shear, st.old_nbr, st.old_shear, e, i, cnt, n_old)
    if ti.static(md.has_object):
        if cnt_c > md.max_bc:
            report_guard(md, gd, ERR_SLOT_OVERFLOW, e, i, ti.cast(cnt_c, ti.f32))
            cnt_c = md.max_bc
        _carry_history(st.bc_nbr, st.bc_count, st.bc_shear, st.bc_old_nbr, st.bc_old_shear, e, i, cnt_c, n_old_c)
    st.x_ref[e, i] = xi


@ti.func
def build_mirror(md: ti.template(), st: ti.template(), e, i):
    """``half`` lists: for each partner j in bead i's list, the slot of i in j's list (the owner of
    a pair writes the partner's result there), after every list of env e is built;
    ``sim.max_neighbors`` if j's list lacks i, which only an overflowing list can cause (then the
    pair reads "apart" on both sides)."""
    for k in range(st.nbr_count[e, i]):
        j = st.nbr[e, i, k]
        m = md.max_nbr
        for q in range(st.nbr_count[e, j]):
            if st.nbr[e, j, q] == i:
                m = q
        st.mirror[e, i, k] = m
        if j < i and m == md.max_nbr:
            st.pair_f[e, i, k] = ti.Vector([0.0, 0.0, 0.0, -1.0])


@ti.func
def build_list_clump(md: ti.template(), st: ti.template(), gd: ti.template(), e, s, par):
    """Rebuild clump sphere s's list of nearby beads (its own contact history, kept across rebuilds),
    and decide whether it is active until the next build: whether it has a bead in its list, or lies
    within r_c + skin of a plane, or within the finger reach of :func:`finger_near` widened by the skin.
    Until the next build the sphere and each finger move at most ``half_skin_clump`` (0.45 skin)
    from where they are now, so an inactive sphere touches nothing and is not evaluated; its
    tangential histories are zero (it was evaluated, and out of contact, when it was last near)."""
    if s < st.clump_count[e]:
        n_old = st.cl_nbr_count[e, s]
        for k in range(n_old):
            st.cl_old_nbr[e, s, k] = st.cl_nbr[e, s, k]
            st.cl_old_shear[e, s, k] = st.cl_shear[e, s, k]
        p, _, _ = clump_world(st, e, s, par)
        cnt, _ = _gather(md, st, e, md.n_beads + s, p, par, s, True)
        if cnt > md.max_nbr_clump:
            report_guard(md, gd, ERR_LIST_OVERFLOW, e, md.n_beads + s, ti.cast(cnt, ti.f32))
            cnt = md.max_nbr_clump
        _carry_history(st.cl_nbr, st.cl_nbr_count, st.cl_shear, st.cl_old_nbr, st.cl_old_shear, e, s, cnt, n_old)
        st.cl_x_ref[e, s] = p
        rc = md.clump_radius
        active = cnt > 0
        for pl in ti.static(range(md.n_walls)):
            _, gap, on = wall_gap(md, st, e, pl, p)
            if on != 0 and gap < rc + md.skin:
                active = True
        if ti.static(md.has_gripper):
            for fi in ti.static(range(2)):
                if finger_near(md, st, e, fi, p, rc + md.skin):
                    active = True
        st.cl_active[e, s] = ti.cast(active, ti.i32)
