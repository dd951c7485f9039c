"""Forces and integration of one bead for one substep (reads buffer ``par``, writes ``1 - par``).

Bead–bead contacts, ``sim.contact_lists``:
- ``half`` (default): each pair is evaluated once, by its lower-index bead (:func:`pair_forces`),
  which owns the pair's tangential history and writes its result into both beads' rows: its own slot
  (force and torque on itself) and the partner's slot for it (``mirror``: the force negated, the
  partner's torque); then every bead sums its own row in list order (:func:`advance_bead`);
- ``full``: every bead evaluates each of its pairs itself, from its own side (the reference).
Both give the same forces: a pair evaluated from the other side gets exactly negated inputs, so an
exactly negated force. There is no floating-point atomic in the accumulation and the result does
not depend on the thread count. Integration is semi-implicit (symplectic) Euler:
v ← v + (F/m + g) dt, ω ← ω + τ/I dt, x ← x + v dt.
"""

import taichi as ti

from ..contact import clear_history, hertz_mindlin, hertz_mindlin_parts, hertz_mindlin_parts_sized, hertz_mindlin_sized
from .gripper import BEAD_PUSH_SCALE, add_bead_tactile, finger_contact_sized, finger_near
from .guards import flag_rebuild, report_guard
from .planes import wall_gap
from .rigid import clump_forces, clump_world

__all__ = ["pair_forces", "advance_bead", "advance_clump", "ERR_SPEED", "ERR_OVERLAP"]

ERR_SPEED = 1
ERR_OVERLAP = 2


@ti.func
def pair_forces(md: ti.template(), st: ti.template(), e, i, par):
    """Evaluate the contacts of bead i of env e with its list partners of higher index (``half``
    lists): slot k of such a partner j gets (force on i, overlap) in ``pair_f`` (overlap −1 when
    apart) and the torque on i in ``pair_t``; j's slot for i (``mirror``) gets the force on j (the
    same, negated, so exactly what j would compute), the overlap and the torque on j (the rolling
    part reversed); the pair's tangential history stays in i's slot. Each slot has one writer."""
    if ti.static(md.poly):
        _pair_forces_sized(md, st, e, i, par)
    else:
        _pair_forces_equal(md, st, e, i, par)


@ti.func
def _pair_forces_equal(md: ti.template(), st: ti.template(), e, i, par):
    r = md.radius
    xi = st.x[par, e, i]
    vi = st.v[par, e, i]
    wi = st.w[par, e, i]
    for k in range(st.nbr_count[e, i]):
        j = st.nbr[e, i, k]
        if j > i:
            m = st.mirror[e, i, k]  # j's slot for i (max_nbr: j's overflowing list lacks i)
            d = st.x[par, e, j] - xi
            d2 = d.dot(d)
            if d2 < md.contact2:
                dist = ti.sqrt(d2)
                n = d / dist
                delta = 2.0 * r - dist
                wj = st.w[par, e, j]
                v_rel = vi - st.v[par, e, j] + r * (wi + wj).cross(n)
                f, t_slide, t_roll, s = hertz_mindlin_parts(n, delta, v_rel, wi - wj, st.shear[e, i, k], r, md.dt,
                                                            md.law_bb)
                st.shear[e, i, k] = s
                st.pair_f[e, i, k] = ti.Vector([f[0], f[1], f[2], delta])
                st.pair_t[e, i, k] = t_slide - t_roll
                if m < md.max_nbr:  # the partner's slot: the force reversed, the rolling part reversed
                    st.pair_f[e, j, m] = ti.Vector([-f[0], -f[1], -f[2], delta])
                    st.pair_t[e, j, m] = t_slide + t_roll
            else:
                st.pair_f[e, i, k] = ti.Vector([0.0, 0.0, 0.0, -1.0])
                if m < md.max_nbr:
                    st.pair_f[e, j, m] = ti.Vector([0.0, 0.0, 0.0, -1.0])
                clear_history(st.shear, e, i, k)


@ti.func
def _pair_forces_sized(md: ti.template(), st: ti.template(), e, i, par):
    """:func:`pair_forces` for beads of their own sizes: each pair's reach, overlap, lever arms and
    effective radius and mass are the two beads'; the tangential torque scales with each bead's arm."""
    ri = st.rad[e, i]
    mi = st.mass[e, i]
    xi = st.x[par, e, i]
    vi = st.v[par, e, i]
    wi = st.w[par, e, i]
    for k in range(st.nbr_count[e, i]):
        j = st.nbr[e, i, k]
        if j > i:
            m = st.mirror[e, i, k]
            rj = st.rad[e, j]
            d = st.x[par, e, j] - xi
            d2 = d.dot(d)
            if d2 < (ri + rj) * (ri + rj):
                dist = ti.sqrt(d2)
                n = d / dist
                delta = ri + rj - dist
                wj = st.w[par, e, j]
                mj = st.mass[e, j]
                v_rel = vi - st.v[par, e, j] + (ri * wi + rj * wj).cross(n)
                f, nxf, t_roll, s = hertz_mindlin_parts_sized(n, delta, v_rel, wi - wj, st.shear[e, i, k], 1.0, md.dt,
                                                              md.law_bb, ri * rj / (ri + rj), mi * mj / (mi + mj))
                st.shear[e, i, k] = s
                st.pair_f[e, i, k] = ti.Vector([f[0], f[1], f[2], delta])
                st.pair_t[e, i, k] = ri * nxf - t_roll
                if m < md.max_nbr:
                    st.pair_f[e, j, m] = ti.Vector([-f[0], -f[1], -f[2], delta])
                    st.pair_t[e, j, m] = rj * nxf + t_roll
            else:
                st.pair_f[e, i, k] = ti.Vector([0.0, 0.0, 0.0, -1.0])
                if m < md.max_nbr:
                    st.pair_f[e, j, m] = ti.Vector([0.0, 0.0, 0.0, -1.0])
                clear_history(st.shear, e, i, k)


@ti.func
def advance_bead(md: ti.template(), st: ti.template(), gd: ti.template(), e, i, par, record):
    """Sum the contact forces on bead i of env e at buffer ``par`` and integrate it into ``1 - par``.
    With ``record`` (the last substep of a step) its finger contacts are kept for the tactile readout."""
    r = md.radius
    mi = md.mass
    if ti.static(md.poly):  # this bead's own size (full lists need equal beads: config.validate)
        r = st.rad[e, i]
        mi = st.mass[e, i]
    xi = st.x[par, e, i]
    vi = st.v[par, e, i]
    wi = st.w[par, e, i]
    force = md.mass * md.gravity
    if ti.static(md.poly):
        force = mi * md.gravity
    torque = ti.Vector([0.0, 0.0, 0.0])
    max_delta = 0.0
    for k in range(st.nbr_count[e, i]):
        j = st.nbr[e, i, k]
        if ti.static(md.half_lists):
            # the pair's slot in this bead's own row, written by the pair's owner (the lower index)
            pf = st.pair_f[e, i, k]
            if pf[3] >= 0.0:  # in contact (the overlap; −1 when apart)
                force += ti.Vector([pf[0], pf[1], pf[2]])
                torque += st.pair_t[e, i, k]
                max_delta = ti.max(max_delta, pf[3])
        else:
            d = st.x[par, e, j] - xi
            d2 = d.dot(d)
            if d2 < md.contact2:
                dist = ti.sqrt(d2)
                n = d / dist
                delta = 2.0 * r - dist
                wj = st.w[par, e, j]
                v_rel = vi - st.v[par, e, j] + r * (wi + wj).cross(n)
                f, t, s = hertz_mindlin(n, delta, v_rel, wi - wj, st.shear[e, i, k], r, md.dt, md.law_bb)
                st.shear[e, i, k] = s
                force += f
                torque += t
                max_delta = ti.max(max_delta, delta)
            else:
                clear_history(st.shear, e, i, k)
    # the effective radius and mass of this bead's contacts with a clump sphere, a wall and a finger
    reach2_bc = md.contact2_bc
    rs_bo = md.law_bo.r_star
    rs_bw = md.law_bw.r_star
    rs_bf = md.law_bf.r_star
    ms = md.law_bw.m_star  # the bead's mass: the other bodies are walls, or far heavier (docs: model.py)
    if ti.static(md.poly):
        reach2_bc = (r + md.clump_radius) * (r + md.clump_radius)
        rs_bo = r * md.clump_radius / (r + md.clump_radius)
        rs_bw = r
        rs_bf = r * md.finger_radius / (r + md.finger_radius)
        ms = mi
    if ti.static(md.has_object):
        for k in range(st.bc_count[e, i]):
            pc, vp, _ = clump_world(st, e, st.bc_nbr[e, i, k], par)
            d = pc - xi
            d2 = d.dot(d)
            if d2 < reach2_bc:
                dist = ti.sqrt(d2)
                n = d / dist
                delta = r + md.clump_radius - dist
                wo = st.obj_w[par, e]
                v_rel = vi - vp + (md.clump_radius * wo + r * wi).cross(n)
                f, t, s = hertz_mindlin_sized(n, delta, v_rel, wi - wo, st.bc_shear[e, i, k], r, md.dt, md.law_bo,
                                              rs_bo, ms)
                st.bc_shear[e, i, k] = s
                force += f
                torque += t
                max_delta = ti.max(max_delta, delta)
            else:
                clear_history(st.bc_shear, e, i, k)
    for p in ti.static(range(md.n_walls)):
        normal, gap, on = wall_gap(md, st, e, p, xi)
        if on != 0 and gap < r:
            n = -normal
            delta = r - gap
            v_rel = vi + r * wi.cross(n)
            f, t, s = hertz_mindlin_sized(n, delta, v_rel, wi, st.wall_shear[e, i, p], r, md.dt, md.law_bw, rs_bw, ms)
            st.wall_shear[e, i, p] = s
            force += f
            torque += t
            max_delta = ti.max(max_delta, delta)
        else:
            clear_history(st.wall_shear, e, i, p)
    if ti.static(md.has_gripper):
        for fi in ti.static(range(2)):
            if record or finger_near(md, st, e, fi, xi, r):  # a recording substep also clears old readings
                f, t, point, delta = finger_contact_sized(md, st, e, fi, xi, vi, wi, r, st.bead_finger_shear, i,
                                                          md.law_bf, rs_bf, ms)
                if delta > 0.0:
                    # the largest bead force on this finger, and the beads' total push outwards along
                    # the closing axis (a max and an integer sum are order-independent: bit-identical
                    # for any thread count)
                    ey = st.gr_axes[e]
                    push = -f.dot(ey) if fi == 0 else f.dot(ey)
                    ti.atomic_add(st.gr_bead_push[e, fi], ti.cast(ti.round(push * BEAD_PUSH_SCALE), ti.i32))
                    ti.atomic_max(st.gr_bead_max[e, fi], f.norm())
                if ti.static(md.tactile_mean):
                    if delta > 0.0:
                        add_bead_tactile(md, st, e, i, fi, -f, point)
                if record:
                    if delta > 0.0:
                        st.bf_force[e, i, fi] = -f
                        st.bf_point[e, i, fi] = point
                    else:
                        clear_history(st.bf_force, e, i, fi)
                force += f
                torque += t
                max_delta = ti.max(max_delta, delta)
    v_new = vi + force * (md.dt / md.mass)
    w_new = ti.Vector([0.0, 0.0, 0.0])
    if ti.static(md.rotation):
        w_new = wi + torque * (md.dt / md.inertia)
    if ti.static(md.poly):
        v_new = vi + force * (md.dt / mi)
        if ti.static(md.rotation):
            w_new = wi + torque * (md.dt / (0.4 * mi * r * r))
    x_new = xi + v_new * md.dt
    if ti.static(md.has_fixed):
        if st.fixed[e, i] != 0:  # a fixed bead stays where it is, at rest (its contacts still push the others)
            v_new = ti.Vector([0.0, 0.0, 0.0])
            w_new = ti.Vector([0.0, 0.0, 0.0])
            x_new = xi
    st.x[1 - par, e, i] = x_new
    st.v[1 - par, e, i] = v_new
    st.w[1 - par, e, i] = w_new
    speed2 = v_new.dot(v_new)
    if not (speed2 <= md.max_speed2):  # also catches NaN
        report_guard(md, gd, ERR_SPEED, e, i, ti.sqrt(speed2))
    max_overlap = md.max_overlap
    if ti.static(md.poly):
        max_overlap = md.max_overlap_fraction * r
    if max_delta > max_overlap:
        report_guard(md, gd, ERR_OVERLAP, e, i, max_delta)
    moved = x_new - st.x_ref[e, i]
    if moved.dot(moved) > md.half_skin2:
        flag_rebuild(st, e)


@ti.func
def advance_clump(md: ti.template(), st: ti.template(), gd: ti.template(), e, s, par, record):
    """Forces on clump sphere s of env e's object (the object integrates after all spheres). Only
    spheres marked active at the last list build are evaluated: the others have no contact until
    the next build (see :func:`geodem.kernels.grid.build_list_clump`). The skin rule of the object
    is checked once per object, in :func:`geodem.kernels.rigid.integrate_object`."""
    if s < st.clump_count[e] and st.cl_active[e, s]:
        _, overlap_frac = clump_forces(md, st, e, s, par, record)
        if overlap_frac > md.max_overlap_fraction:
            report_guard(md, gd, ERR_OVERLAP, e, md.n_beads + s, overlap_frac * md.clump_radius)
