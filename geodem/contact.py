"""Contact laws as Taichi functions: Hertz–Mindlin with tangential history (LIGGGHTS ``hertz``).

One law serves every sphere contact (bead–bead, bead–plane); :class:`PairLaw` holds the constants of
one pair of materials, computed once in Python. The law follows LIGGGHTS 3.8's ``gran model hertz
tangential history`` (and ``rolling_friction cdt`` when the rolling coefficient is non-zero):

- normal: F_n = k_n δ + γ_n v_n, k_n = 4/3 E* √(R* δ), γ_n = −2 √(5/6) β √(S_n m*), S_n = 2 E* √(R* δ),
  β = ln e / √(ln² e + π²); no clamp at zero (LIGGGHTS' default), so a separating contact may pull;
- tangential: history ξ += v_t dt, projected onto the tangent plane; F_t = −k_t ξ − γ_t v_t with
  k_t = S_t = 8 G* √(R* δ), γ_t = −2 √(5/6) β √(S_t m*); Coulomb cap |F_t| ≤ μ |F_n| (while sliding
  the spring is reset to the cap and no damping is added);
- rolling (cdt): torque −μ_r k_n δ R* ω_rel/|ω_rel| with its twisting part removed.
"""


import math
from dataclasses import dataclass

import taichi as ti

from .config import MaterialConfig

__all__ = ["PairLaw", "pair_law", "hertz_mindlin", "hertz_mindlin_parts", "hertz_mindlin_sized",
           "hertz_mindlin_parts_sized", "clear_history"]


@dataclass(frozen=True)
class PairLaw:
    """Constants of the contact law for one pair (SI)."""

    e_star: float  # effective Young's modulus E*, Pa
    g_star: float  # effective shear modulus G*, Pa
    r_star: float  # effective radius R*, m
    m_star: float  # effective mass m*, kg
    damp: float  # −2 √(5/6) β (dimensionless, ≥ 0)
    mu: float  # sliding friction
    mu_roll: float  # rolling friction


def pair_law(mat_i: MaterialConfig, mat_j: MaterialConfig, r_star: float, m_star: float,
             coefficients: MaterialConfig | None = None) -> PairLaw:
    """PairLaw for two materials; restitution and friction come from ``coefficients`` (default mat_j)."""
    c = coefficients or mat_j
    e_star = 1.0 / ((1 - mat_i.poisson_ratio**2) / mat_i.youngs_modulus_pa
                    + (1 - mat_j.poisson_ratio**2) / mat_j.youngs_modulus_pa)
    g_star = 1.0 / (
        2 * (2 - mat_i.poisson_ratio) * (1 + mat_i.poisson_ratio) / mat_i.youngs_modulus_pa
        + 2 * (2 - mat_j.poisson_ratio) * (1 + mat_j.poisson_ratio) / mat_j.youngs_modulus_pa
    )
    log_e = math.log(c.restitution)
    beta = log_e / math.sqrt(log_e**2 + math.pi**2)
    return PairLaw(e_star, g_star, r_star, m_star, -2.0 * math.sqrt(5.0 / 6.0) * beta, c.sliding_friction,
                   c.rolling_friction)


@ti.func
def hertz_mindlin(n, delta, v_rel, w_rel, shear, arm, dt: ti.template(), law: ti.template()):
    """Force and torque on body i from one contact, and the updated tangential history.

    n: unit normal from i towards the other body; delta: overlap (m, > 0); v_rel: velocity of i's
    contact point relative to the other's (m/s); w_rel: ω_i − ω_j (rad/s); shear: tangential history
    (m); arm: distance from i's centre to the contact point (m). Returns (force N, torque N·m, shear m).
    """
    force, t_slide, t_roll, s = hertz_mindlin_parts(n, delta, v_rel, w_rel, shear, arm, dt, law)
    return force, t_slide - t_roll, s


@ti.func
def hertz_mindlin_sized(n, delta, v_rel, w_rel, shear, arm, dt: ti.template(), law: ti.template(), r_star, m_star):
    """:func:`hertz_mindlin` for a pair whose effective radius ``r_star`` (m) and mass ``m_star`` (kg)
    are known only at run time (polydisperse beads); ``law`` gives the rest."""
    force, t_slide, t_roll, s = hertz_mindlin_parts_sized(n, delta, v_rel, w_rel, shear, arm, dt, law, r_star, m_star)
    return force, t_slide - t_roll, s


@ti.func
def hertz_mindlin_parts(n, delta, v_rel, w_rel, shear, arm, dt: ti.template(), law: ti.template()):
    """:func:`hertz_mindlin` with the torque in its two parts: (force, tangential torque arm n × F_t,
    rolling torque τ_r, shear); the torque on i is their difference. Seen from the other body, an
    equal-arm pair has the same tangential torque and τ_r reversed, so its torque is their sum."""
    return hertz_mindlin_parts_sized(n, delta, v_rel, w_rel, shear, arm, dt, law, law.r_star, law.m_star)


@ti.func
def hertz_mindlin_parts_sized(n, delta, v_rel, w_rel, shear, arm, dt: ti.template(), law: ti.template(), r_star,
                              m_star):
    """:func:`hertz_mindlin_parts` with the pair's effective radius (m) and mass (kg) given."""
    sqrt_rd = ti.sqrt(r_star * delta)
    kn = (4.0 / 3.0) * law.e_star * sqrt_rd
    kt = 8.0 * law.g_star * sqrt_rd
    gamma_n = law.damp * ti.sqrt(2.0 * law.e_star * sqrt_rd * m_star)
    gamma_t = law.damp * ti.sqrt(kt * m_star)
    vn = v_rel.dot(n)
    fn = kn * delta + gamma_n * vn  # repulsive when positive
    vt = v_rel - vn * n
    s = shear + vt * dt
    s -= s.dot(n) * n
    ft = -kt * s
    ft_cap = law.mu * ti.abs(fn)
    ft2 = ft.dot(ft)
    if ft2 > ft_cap * ft_cap:
        ft *= ft_cap / ti.sqrt(ft2)
        s = -ft / kt
    else:
        ft -= gamma_t * vt
    force = -fn * n + ft
    torque = arm * n.cross(ft)
    tr = ti.Vector([0.0, 0.0, 0.0])
    if ti.static(law.mu_roll > 0.0):
        wmag2 = w_rel.dot(w_rel)
        if wmag2 > 0.0:
            tr = (law.mu_roll * kn * delta * r_star / ti.sqrt(wmag2)) * w_rel
            tr -= tr.dot(n) * n
    return force, torque, tr, s


@ti.func
def clear_history(hist: ti.template(), e, i, k):
    """Reset the tangential history ``hist[e, i, k]`` of a contact that is open; written only when
    it is not already zero (a read is much cheaper than a store on every substep)."""
    s = hist[e, i, k]
    if s[0] != 0.0 or s[1] != 0.0 or s[2] != 0.0:
        hist[e, i, k] = ti.Vector([0.0, 0.0, 0.0])
