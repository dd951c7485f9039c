"""Rigid objects as multi-sphere clumps: quaternion helpers, clump-sphere kinematics and contacts,
and the 6-DOF integration of one object per env.

Quaternions are (w, x, y, z), rotating body-frame vectors into the world. An object's state is its
centre of mass x, orientation q, velocity v and angular momentum L (world frame); the angular velocity
ω = R I⁻¹ Rᵀ L is kept beside it. Integrating L (not ω) makes a torque-free body conserve its angular
momentum to round-off; the orientation advances by the exact rotation exp(½ ω dt).
"""

import taichi as ti

from ..contact import clear_history, hertz_mindlin, hertz_mindlin_sized
from .gripper import finger_contact, finger_near
from .guards import flag_rebuild
from .planes import wall_gap

__all__ = ["quat_rotate", "quat_rotate_inv", "quat_mul", "update_clump_sphere", "clump_world", "clump_forces",
           "integrate_object"]


@ti.func
def quat_mul(a, b):
    """Hamilton product a ⊗ b of (w, x, y, z) quaternions."""
    return ti.Vector([
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ])


@ti.func
def quat_rotate(q, v):
    """Rotate vector v by unit quaternion q."""
    u = ti.Vector([q[1], q[2], q[3]])
    t = 2.0 * u.cross(v)
    return v + q[0] * t + u.cross(t)


@ti.func
def quat_rotate_inv(q, v):
    """Rotate vector v by the inverse of unit quaternion q."""
    u = ti.Vector([-q[1], -q[2], -q[3]])
    t = 2.0 * u.cross(v)
    return v + q[0] * t + u.cross(t)


@ti.func
def update_clump_sphere(st: ti.template(), e, s, par, every):
    """Store the world position and velocity of clump sphere s from the object state at ``par``
    (done once per substep, before any force is computed): of every sphere when ``every`` (a list
    build may follow), else of the active ones only (no other sphere is read until the next build)."""
    if s < st.clump_count[e] and (every or st.cl_active[e, s]):
        arm = quat_rotate(st.obj_q[par, e], st.clump_local[e, s])
        st.cl_pos[e, s] = st.obj_x[par, e] + arm
        st.cl_vel[e, s] = st.obj_v[par, e] + st.obj_w[par, e].cross(arm)


@ti.func
def clump_world(st: ti.template(), e, s, par):
    """World position, velocity and lever arm (from the centre of mass) of clump sphere s."""
    p = st.cl_pos[e, s]
    return p, st.cl_vel[e, s], p - st.obj_x[par, e]


@ti.func
def clump_forces(md: ti.template(), st: ti.template(), e, s, par, record):
    """Forces on clump sphere s from beads, walls and fingers; stores its force and torque about
    the centre of mass, and the force it exerts on each finger (for the tactile readout)."""
    rc = md.clump_radius
    r = md.radius
    p, vp, arm = clump_world(st, e, s, par)
    wo = st.obj_w[par, e]
    force = ti.Vector([0.0, 0.0, 0.0])
    torque = ti.Vector([0.0, 0.0, 0.0])
    max_delta = 0.0
    for k in range(st.cl_nbr_count[e, s]):
        j = st.cl_nbr[e, s, k]
        d = st.x[par, e, j] - p
        d2 = d.dot(d)
        reach2 = md.contact2_bc
        rs = md.law_bo.r_star
        ms = md.law_bo.m_star
        if ti.static(md.poly):  # bead j's own size
            r = st.rad[e, j]
            reach2 = (r + rc) * (r + rc)
            rs = r * rc / (r + rc)
            ms = st.mass[e, j]
        if d2 < reach2:
            dist = ti.sqrt(d2)
            n = d / dist
            delta = r + rc - dist
            wj = st.w[par, e, j]
            # same expression as the bead's side, so that the pair is exactly antisymmetric
            v_rel = vp - st.v[par, e, j] + (rc * wo + r * wj).cross(n)
            f, t, sh = hertz_mindlin_sized(n, delta, v_rel, wo - wj, st.cl_shear[e, s, k], rc, md.dt, md.law_bo, rs,
                                           ms)
            st.cl_shear[e, s, k] = sh
            force += f
            torque += t
            max_delta = ti.max(max_delta, delta / r)
        else:
            clear_history(st.cl_shear, e, s, k)
    for pl in ti.static(range(md.n_walls)):
        normal, gap, on = wall_gap(md, st, e, pl, p)
        if on != 0 and gap < rc:
            n = -normal
            delta = rc - gap
            v_rel = vp + rc * wo.cross(n)
            f, t, sh = hertz_mindlin(n, delta, v_rel, wo, st.cl_plane_shear[e, s, pl], rc, md.dt, md.law_ow)
            st.cl_plane_shear[e, s, pl] = sh
            force += f
            torque += t
            max_delta = ti.max(max_delta, delta / rc)
        else:
            clear_history(st.cl_plane_shear, e, s, pl)
    if ti.static(md.has_gripper):
        for fi in ti.static(range(2)):
            # every substep (the closing controller reads it); a far sphere's force stays zero
            if finger_near(md, st, e, fi, p, rc):
                f, t, point, delta = finger_contact(md, st, e, fi, p, vp, wo, rc, st.cl_finger_shear, s, md.law_of)
                st.cl_finger_force[e, s, fi] = -f
                if record or ti.static(md.tactile_mean):  # every substep for the step-mean reading
                    st.cl_finger_point[e, s, fi] = point
                force += f
                torque += t
                max_delta = ti.max(max_delta, delta / rc)
    st.cl_force[e, s] = force
    st.cl_torque[e, s] = torque + arm.cross(force)
    return p, max_delta


@ti.func
def integrate_object(md: ti.template(), st: ti.template(), e, par):
    """Sum the forces of env e's active clump spheres (in sphere order; the others carry none) and
    integrate the object into 1 - par. Also the object's skin rule: lists are rebuilt before any
    clump sphere has moved more than ``half_skin_clump`` from where it was at the last build."""
    force = st.obj_mass[e] * md.gravity
    torque = ti.Vector([0.0, 0.0, 0.0])
    for s in range(st.clump_count[e]):
        if st.cl_active[e, s]:
            force += st.cl_force[e, s]
            torque += st.cl_torque[e, s]
    if ti.static(md.has_gripper):
        for fi in ti.static(range(2)):
            grip = ti.Vector([0.0, 0.0, 0.0])
            for s in range(st.clump_count[e]):
                if st.cl_active[e, s]:
                    grip += st.cl_finger_force[e, s, fi]
            st.gr_object_force[e, fi] = grip
    q = st.obj_q[par, e]
    v = st.obj_v[par, e]
    L = st.obj_L[par, e]
    if st.obj_free[e]:
        v += force * (md.dt / st.obj_mass[e])
        L += torque * md.dt
    w = quat_rotate(q, quat_rotate_inv(q, L) / st.obj_inertia[e])
    angle = w.norm() * md.dt
    if angle > 0.0:
        axis = w / w.norm()
        half = 0.5 * angle
        dq = ti.Vector([ti.cos(half), axis[0] * ti.sin(half), axis[1] * ti.sin(half), axis[2] * ti.sin(half)])
        q = quat_mul(dq, q)
        q /= q.norm()
    st.obj_x[1 - par, e] = st.obj_x[par, e] + v * md.dt
    st.obj_v[1 - par, e] = v
    st.obj_q[1 - par, e] = q
    st.obj_L[1 - par, e] = L
    st.obj_w[1 - par, e] = quat_rotate(q, quat_rotate_inv(q, L) / st.obj_inertia[e])
    # a sphere at ρ ≤ r_max from the centre has moved at most |Δx| + 2 ρ sin(θ/2) since the build,
    # θ the rotation q ⊗ q_ref⁻¹ (whose vector part has length sin(θ/2))
    qr = st.obj_q_ref[e]
    dq = quat_mul(q, ti.Vector([qr[0], -qr[1], -qr[2], -qr[3]]))
    moved = ((st.obj_x[1 - par, e] - st.obj_x_ref[e]).norm()
             + 2.0 * st.obj_rmax[e] * ti.Vector([dq[1], dq[2], dq[3]]).norm())
    if moved > md.half_skin_clump:
        flag_rebuild(st, e)
