"""The kinematic two-finger gripper: capsule geometry, sphere–capsule contact, motion, tactile readout.

Gripper state per env: tip-level centre c = (x, y, z_tip) between the fingers, yaw about z, opening
(distance between finger centres). Finger 0 (left) sits at +opening/2 along the gripper's y axis,
finger 1 (right) at −opening/2; each is a vertical capsule of radius r_f from z_tip (its lowest point)
to z_tip + L (the palm). Finger frame: origin at the centre of the finger base (the palm end), z along
the finger axis towards the tip, x along the closing axis towards the other finger, y = z × x.
"""

import taichi as ti

from ..contact import clear_history, hertz_mindlin_sized
from .guards import flag_rebuild

__all__ = ["BEAD_PUSH_SCALE", "finger_axes", "set_axes", "finger_centre", "finger_segment", "finger_near",
           "finger_contact", "finger_contact_sized", "update_gripper", "finger_frame", "read_tactile",
           "add_bead_tactile", "add_object_tactile", "read_tactile_mean"]

BEAD_PUSH_SCALE = 1.0e4  # fixed-point units per N of the beads' summed push on a finger (0.1 mN)


@ti.func
def finger_axes(st: ti.template(), e):
    """Gripper forward (x) and closing (y) axes in the world (kept in ``gr_axes`` as the yaw
    changes, so that no bead evaluates a trigonometric function)."""
    a = st.gr_axes[e]
    return ti.Vector([a[1], -a[0], 0.0]), a


@ti.func
def set_axes(st: ti.template(), e):
    yaw = st.gr_yaw[e]
    st.gr_axes[e] = ti.Vector([-ti.sin(yaw), ti.cos(yaw), 0.0])


@ti.func
def finger_centre(st: ti.template(), e, fi: ti.template()):
    """Tip-level centre of finger fi (world, m)."""
    sign = 1.0 if ti.static(fi == 0) else -1.0
    return st.gr_pos[e] + sign * 0.5 * st.gr_open[e] * st.gr_axes[e]


@ti.func
def finger_segment(md: ti.template(), st: ti.template(), e, fi: ti.template()):
    """Lower and upper end of finger fi's axis segment (world) and its side sign (+1 left, −1 right)."""
    sign = 1.0 if ti.static(fi == 0) else -1.0
    _, ey = finger_axes(st, e)
    c = st.gr_pos[e] + sign * 0.5 * st.gr_open[e] * ey
    lower = ti.Vector([c[0], c[1], c[2] + md.finger_radius])
    upper = ti.Vector([c[0], c[1], c[2] + md.finger_length])
    return lower, upper, sign


@ti.func
def finger_near(md: ti.template(), st: ti.template(), e, fi: ti.template(), p, radius):
    """Whether a sphere at p (radius) may touch finger fi within one substep: its horizontal distance
    from the finger axis is below radius + r_f + ``finger_margin`` (2 × the speed bound × dt, more
    than any sphere and finger can close in one substep). A sphere beyond it has no contact and a
    zero history with this finger (cleared when it was last near, or when the gripper was placed),
    so its evaluation can be skipped without changing any result."""
    c = finger_centre(st, e, fi)
    dx = p[0] - c[0]
    dy = p[1] - c[1]
    reach = radius + md.finger_radius + md.finger_margin
    return dx * dx + dy * dy < reach * reach


@ti.func
def finger_contact(md: ti.template(), st: ti.template(), e, fi: ti.template(), p, vp, wp, radius, shear: ti.template(),
                   idx, law: ti.template()):
    """Contact of a sphere (centre p, velocity vp, spin wp, radius) with finger fi.

    Updates the history ``shear[e, idx, fi]``. Returns (force on the sphere, torque on it about its
    centre, contact point on the finger surface, overlap); zeros when apart.
    """
    return finger_contact_sized(md, st, e, fi, p, vp, wp, radius, shear, idx, law, law.r_star, law.m_star)


@ti.func
def finger_contact_sized(md: ti.template(), st: ti.template(), e, fi: ti.template(), p, vp, wp, radius,
                         shear: ti.template(), idx, law: ti.template(), r_star, m_star):
    """:func:`finger_contact` with the pair's effective radius (m) and mass (kg) given (a bead of its own size)."""
    lower, upper, sign = finger_segment(md, st, e, fi)
    t = ti.min(ti.max((p[2] - lower[2]) / (upper[2] - lower[2]), 0.0), 1.0)
    axis_pt = lower + t * (upper - lower)
    d = p - axis_pt
    dist = d.norm()
    force = ti.Vector([0.0, 0.0, 0.0])
    torque = ti.Vector([0.0, 0.0, 0.0])
    point = ti.Vector([0.0, 0.0, 0.0])
    delta = radius + md.finger_radius - dist
    if delta > 0.0 and dist > 0.0:
        n = -d / dist  # from the sphere towards the finger axis
        point = axis_pt - md.finger_radius * n
        _, ey = finger_axes(st, e)
        w_g = ti.Vector([0.0, 0.0, st.gr_yaw_rate[e]])
        v_finger = st.gr_vel[e] + w_g.cross(point - st.gr_pos[e]) + sign * 0.5 * st.gr_open_rate[e] * ey
        v_rel = vp + radius * wp.cross(n) - v_finger
        force, torque, s = hertz_mindlin_sized(n, delta, v_rel, wp - w_g, shear[e, idx, fi], radius, md.dt, law,
                                               r_star, m_star)
        shear[e, idx, fi] = s
    else:
        clear_history(shear, e, idx, fi)
        delta = 0.0
    return force, torque, point, delta


@ti.func
def update_gripper(md: ti.template(), st: ti.template(), e):
    """Advance env e's gripper by one substep of its commanded motion (kinematic, velocity-driven).

    A translation/rotation runs for ``gr_steps_left`` substeps, or stops early when a finger meets
    more than ``gripper.stall_force_n`` (the object's total force, or one bead's while the fingers
    do not grip). Closing is a force-controlled motor, as a real parallel gripper's: each finger's
    load is the object's force on it (magnitude) plus the beads' summed push outwards along the
    closing axis; the fingers close while the two loads together are below twice
    ``gripper.force_limit_n`` and neither carries the stall force, and hold otherwise — through the
    lift too, closing further whenever the grip relaxes. The closing *command* ends (``closing``
    false) once both fingers carry the force limit or the fingers are fully closed. A finger
    carrying more than the stall force back-drives the motor: the fingers open at the closing speed
    until it carries less (a wedged object would otherwise be crushed by kinematic fingers).
    """
    if st.gr_steps_left[e] > 0:
        # protective stop (as an arm's): a move ends where an open finger meets more than the stall
        # force from the object, or a finger not gripping from one bead; a held object and the
        # beads pinched in a grip (their squeeze, and the jerk of the lift starting) do not count
        stall = 0.0
        if st.gr_open_rate[e] == 0.0:
            stall = ti.max(st.gr_bead_max[e, 0], st.gr_bead_max[e, 1])
        if st.gr_open[e] >= md.max_opening - 1e-6:  # open: any object force (a wedged object too)
            stall = ti.max(stall, ti.max(st.gr_object_force[e, 0].norm(), st.gr_object_force[e, 1].norm()))
        if stall >= md.stall_force:
            st.gr_steps_left[e] = 1
            st.gr_vel[e] = ti.Vector([0.0, 0.0, 0.0])
            st.gr_yaw_rate[e] = 0.0
            st.gr_stalls[e] += 1
    if st.gr_steps_left[e] > 0:
        st.gr_pos[e] += st.gr_vel[e] * md.dt
        st.gr_yaw[e] += st.gr_yaw_rate[e] * md.dt
        set_axes(st, e)
        st.gr_steps_left[e] -= 1
        if st.gr_steps_left[e] == 0:
            st.gr_vel[e] = ti.Vector([0.0, 0.0, 0.0])
            st.gr_yaw_rate[e] = 0.0
    if st.gr_open_rate[e] != 0.0:  # the closing motor is engaged (from close_gripper until the gripper is placed)
        # each finger's load: the object's whole force on it (a ball pressed into the floor pushes
        # back mostly downwards) plus the beads' push against the closing
        f0 = st.gr_object_force[e, 0].norm() + st.gr_bead_push[e, 0] / BEAD_PUSH_SCALE
        f1 = st.gr_object_force[e, 1].norm() + st.gr_bead_push[e, 1] / BEAD_PUSH_SCALE
        closed = st.gr_open[e] <= md.min_opening
        # the closing ends at a grip, a load on *both* fingers (one finger alone only pushes, and its
        # impact spike must not end it), or fully closed
        if (ti.min(f0, f1) >= md.force_limit) or closed:
            st.gr_closing[e] = 0
        # force control: the motor closes while the fingers' loads together are below twice the
        # force limit and neither finger carries the stall force, and holds still otherwise; it
        # goes on closing whenever the load relaxes (beads flowing away, during the lift too)
        if f0 + f1 < 2.0 * md.force_limit and ti.max(f0, f1) < md.stall_force and not closed:
            st.gr_open[e] = ti.max(st.gr_open[e] + st.gr_open_rate[e] * md.dt, md.min_opening)
        # overloaded (an object wedged between the fingers as it turns): the motor is back-driven and
        # gives way, opening at the closing speed while a finger carries more than the stall force
        if ti.max(f0, f1) > md.stall_force:
            st.gr_open[e] = ti.min(st.gr_open[e] - st.gr_open_rate[e] * md.dt, md.max_opening)
    for fi in ti.static(range(2)):
        st.gr_bead_push[e, fi] = 0
        st.gr_bead_max[e, fi] = 0.0
        if ti.static(md.has_object):
            # which clump spheres are near a finger is decided at a list build (build_list_clump):
            # rebuild before a finger has moved more than half_skin_clump sideways since
            moved = finger_centre(st, e, fi) - st.gr_fc_ref[e, fi]
            if moved[0] * moved[0] + moved[1] * moved[1] > md.half_skin_clump * md.half_skin_clump:
                flag_rebuild(st, e)


@ti.func
def finger_frame(md: ti.template(), st: ti.template(), e, fi: ti.template()):
    """Finger fi's frame: the rotation from world to finger axes (rows x, y, z) and its origin, the
    centre of the finger base (world, m)."""
    _, upper, sign = finger_segment(md, st, e, fi)
    _, ey = finger_axes(st, e)
    ax = -sign * ey  # towards the other finger
    az = ti.Vector([0.0, 0.0, -1.0])  # towards the tip
    ay = az.cross(ax)
    return ti.Matrix.rows([ax, ay, az]), upper


@ti.func
def _object_contact(st: ti.template(), e, fi: ti.template()):
    """The object's clump spheres on finger fi as one contact: their summed force (N, world), their
    points weighted by the force's magnitude (N m) and the weights' sum (N)."""
    fo = ti.Vector([0.0, 0.0, 0.0])
    po = ti.Vector([0.0, 0.0, 0.0])
    wsum = 0.0
    for s in range(st.clump_count[e]):
        f = st.cl_finger_force[e, s, fi]
        fm = f.norm()
        if fm > 0.0:
            fo += f
            po += fm * st.cl_finger_point[e, s, fi]
            wsum += fm
    return fo, po, wsum


@ti.func
def read_tactile(md: ti.template(), st: ti.template(), e, fi: ti.template()):
    """Reduce finger fi's contacts of the last substep into its tactile reading (finger frame).

    Contacts are grouped per touching body: each bead is one contact; the clump spheres of the
    object form one contact (summed force, force-weighted centroid). Writes the net force, the
    largest grouped contact's force and point, and the number of grouped contacts.
    """
    to_frame, upper = finger_frame(md, st, e, fi)
    net = ti.Vector([0.0, 0.0, 0.0])
    best_f = ti.Vector([0.0, 0.0, 0.0])
    best_p = ti.Vector([0.0, 0.0, 0.0])
    best2 = 0.0
    count = 0
    for i in range(md.n_beads):
        f = st.bf_force[e, i, fi]
        f2 = f.dot(f)
        if f2 > 0.0:
            net += f
            count += 1
            if f2 > best2:
                best2 = f2
                best_f = f
                best_p = st.bf_point[e, i, fi]
    if ti.static(md.has_object):
        fo, po, wsum = _object_contact(st, e, fi)
        if wsum > 0.0:
            net += fo
            count += 1
            if fo.dot(fo) > best2:
                best2 = fo.dot(fo)
                best_f = fo
                best_p = po / wsum
    st.tac_net[e, fi] = to_frame @ net
    st.tac_force[e, fi] = to_frame @ best_f
    point = ti.Vector([0.0, 0.0, 0.0])
    if best2 > 0.0:
        point = to_frame @ (best_p - upper)
    st.tac_point[e, fi] = point
    st.tac_count[e, fi] = count


@ti.func
def _add_sample(fsum: ti.template(), psum: ti.template(), idx, to_frame, origin, f, p):
    """Add one substep's contact (force f on the finger and its point p, world) to a step sum in the
    finger frame: the force, and the point weighted by the force's magnitude."""
    ff = to_frame @ f
    pf = to_frame @ (p - origin)
    m = ff.norm()
    fsum[idx] += ff
    psum[idx] += ti.Vector([m * pf[0], m * pf[1], m * pf[2], m])


@ti.func
def add_bead_tactile(md: ti.template(), st: ti.template(), e, i, fi: ti.template(), f, p):
    """Add bead i's force f on finger fi (world, N) at point p (m) this substep to the step sums."""
    to_frame, origin = finger_frame(md, st, e, fi)
    _add_sample(st.bf_sum, st.bf_psum, (e, i, fi), to_frame, origin, f, p)


@ti.func
def add_object_tactile(md: ti.template(), st: ti.template(), e):
    """Add the object's grouped contact with each finger this substep (summed force, force-weighted
    centroid of its clump spheres' points) to the step sums, and count the substep."""
    if ti.static(md.has_object):
        for fi in ti.static(range(2)):
            fo, po, wsum = _object_contact(st, e, fi)
            if wsum > 0.0:
                to_frame, origin = finger_frame(md, st, e, fi)
                _add_sample(st.obj_fsum, st.obj_psum, (e, fi), to_frame, origin, fo, po / wsum)
    st.tac_substeps[e] += 1


@ti.func
def read_tactile_mean(md: ti.template(), st: ti.template(), e, fi: ti.template()):
    """Finger fi's reading averaged over the substeps of the last step (``gripper.tactile_mean``), as
    :func:`read_tactile` groups it: each touching body's mean force (zero over the substeps it did not
    touch), their sum, the largest one with its force-weighted mean point, and how many touched."""
    inv_n = 1.0 / ti.max(st.tac_substeps[e], 1)
    net = ti.Vector([0.0, 0.0, 0.0])
    best_f = ti.Vector([0.0, 0.0, 0.0])
    best_p = ti.Vector([0.0, 0.0, 0.0, 0.0])
    best2 = 0.0
    count = 0
    for i in range(md.n_beads):
        f = st.bf_sum[e, i, fi]
        pw = st.bf_psum[e, i, fi]
        if pw[3] > 0.0:
            net += f
            count += 1
            if f.dot(f) > best2:
                best2 = f.dot(f)
                best_f = f
                best_p = pw
    if ti.static(md.has_object):
        f = st.obj_fsum[e, fi]
        pw = st.obj_psum[e, fi]
        if pw[3] > 0.0:
            net += f
            count += 1
            if f.dot(f) > best2:
                best2 = f.dot(f)
                best_f = f
                best_p = pw
    st.tacm_net[e, fi] = net * inv_n
    st.tacm_force[e, fi] = best_f * inv_n
    point = ti.Vector([0.0, 0.0, 0.0])
    if best_p[3] > 0.0:
        point = ti.Vector([best_p[0], best_p[1], best_p[2]]) / best_p[3]
    st.tacm_point[e, fi] = point
    st.tacm_count[e, fi] = count
