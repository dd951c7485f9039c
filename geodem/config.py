"""Configuration dataclasses (SI units) and their validation.

``SceneConfig`` bundles a bead ``MaterialConfig``, a wall ``MaterialConfig``, a ``BedConfig`` and a
``SimConfig``. Every value is checked by :func:`validate`, which raises :class:`ConfigError` naming
the field and its allowed range; the time step is checked against the beads' Rayleigh time step.
Defaults are the reference parameters (docs/physics.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
from dataclasses import dataclass, field

from .errors import ConfigError
from .layout import EpisodeLayout

__all__ = [
    "MaterialConfig",
    "CylinderWall",
    "BeadSizes",
    "BedConfig",
    "PairConfig",
    "PairsConfig",
    "ObjectConfig",
    "GripperConfig",
    "SimConfig",
    "SceneConfig",
    "rayleigh_time_step",
    "validate",
    "config_hash",
    "lattice_shape",
]


@dataclass(frozen=True)
class MaterialConfig:
    """Elastic and frictional properties of one material.

    For a pair of materials the effective moduli combine both (Hertz–Mindlin); restitution and
    friction of a bead–wall contact are the wall material's.
    """

    youngs_modulus_pa: float = 5e6  # softened plastic (real ~1e9 Pa), usual DEM practice
    poisson_ratio: float = 0.3
    restitution: float = 0.5  # coefficient of restitution, in (0, 1]
    sliding_friction: float = 0.5  # Coulomb coefficient
    rolling_friction: float = 0.0  # constant directional torque model (LIGGGHTS "cdt")
    density_kg_m3: float = 1050.0


# A field added after the bank keys were first written: it stays out of every key while it has its
# default, so that scenes that do not use it keep their banked beds and caches.
_KEY_IF_SET = {"key": "if_set"}


@dataclass(frozen=True)
class CylinderWall:
    """A vertical cylinder wall of infinite height about the axis (center_x_m, center_y_m), radius
    ``radius_m`` standing on ``bottom_m``: a thin tube (beads inside are held in, beads outside kept
    out), or with ``solid`` a solid post (beads kept out). It has the wall material; each env can
    remove it and put it back between steps (:meth:`geodem.Scene.set_wall`), starting enabled if
    ``enabled``."""

    center_x_m: float = 0.16
    center_y_m: float = 0.16
    radius_m: float = 0.05
    solid: bool = False
    enabled: bool = True
    bottom_m: float = 0.0  # its lower rim: beads (and clump spheres) centred below it do not feel it


@dataclass(frozen=True)
class BeadSizes:
    """Polydisperse beads: ``radii_m`` with number ``fractions`` (each bead gets one of the radii, in
    those proportions), or, with ``uniform``, each bead's radius uniform in [radii_m[0], radii_m[1]].
    A bead's mass and inertia follow from its radius and the bead density; every contact uses the
    pair's effective radius and mass. Radii are drawn per env (seeded by sim.seed and the env)."""

    radii_m: tuple[float, ...] = (0.005, 0.007)
    fractions: tuple[float, ...] = (0.5, 0.5)  # by number; () with ``uniform``
    uniform: bool = False


@dataclass(frozen=True)
class BedConfig:
    """The granular bed: beads in an open-top box with its floor at z = 0; monodisperse, or of
    several sizes (``sizes``, whose largest radius may not exceed ``bead_radius_m``).

    The initial state is a lattice of pitch 2r + gap with uniform jitter, filled layer by layer
    (x fastest, then y, then z), centred in the box footprint, first layer at z = r + gap.
    ``lattice`` (nx, ny, nz) fixes the lattice; by default rows are as long as the box allows.
    """

    bead_radius_m: float = 0.007  # with ``sizes``, the largest radius allowed: it sets the lattice and the grid
    count: int = 4000
    container_x_m: float = 0.32
    container_y_m: float = 0.32
    container_height_m: float = 0.30  # extent of the neighbour grid; the box has no lid
    lattice_gap_m: float = 0.0005
    lattice_jitter_m: float = 0.0002
    lattice: tuple[int, int, int] | None = None
    floor: bool = True
    walls: bool = True
    initial: str = "lattice"  # what reset() restores: "lattice" (unsettled) or "settled" (from the bank)
    bank_size: int = 8  # settled beds kept per configuration
    gripper_inserted: bool = False  # banked beds settle around the gripper at its episode start pose
    settle_time_s: float = 1.0  # settling time before a bed is banked
    # vertical cylinder walls beside the box's planes (history slots after the planes')
    cylinders: tuple[CylinderWall, ...] = field(default=(), metadata=_KEY_IF_SET)
    # beads may be fixed (Scene.set_fixed_beads): not integrated, no gravity, still pushing on the others
    fixed_beads: bool = field(default=False, metadata=_KEY_IF_SET)
    # polydisperse beads (None: all of bead_radius_m)
    sizes: BeadSizes | None = field(default=None, metadata=_KEY_IF_SET)


@dataclass(frozen=True)
class SimConfig:
    """Integration and batching settings."""

    dt_s: float = 1e-4
    num_envs: int = 1
    seed: int = 0
    gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, -9.81)
    dt_safety: float = 0.3  # dt must not exceed this fraction of the Rayleigh time step
    skin_fraction: float = 0.15  # Verlet skin as a fraction of the bead diameter
    max_neighbors: int = 24  # Verlet list / contact history slots per bead
    bead_rotation: bool = True  # False locks bead spins (a sphere that cannot roll)
    max_speed_m_s: float = 20.0  # guard: a bead faster than this stops the run
    # guard: overlap above this fraction of r stops the run (a kinematic finger pressing 20–40 N
    # through one softened bead reaches 0.3–0.45 r, which is still a valid contact)
    max_overlap_fraction: float = 0.5
    # bead–bead contacts: "half" evaluates each pair once (the lower bead index owns it and its
    # tangential history; each bead then sums its pairs in list order), "full" evaluates it from
    # both beads (the reference); both give the same forces, bit for bit on CPU
    contact_lists: str = "half"


@dataclass(frozen=True)
class PairConfig:
    """Restitution and friction of one contact pair (the elastic moduli come from both materials)."""

    restitution: float = 0.5
    sliding_friction: float = 0.3
    rolling_friction: float = 0.0


@dataclass(frozen=True)
class PairsConfig:
    """Contact pairs beyond bead–bead (the bead material) and bead–wall (the wall material)."""

    bead_object: PairConfig = field(default_factory=lambda: PairConfig(0.5, 0.3, 0.0))
    bead_finger: PairConfig = field(default_factory=lambda: PairConfig(0.5, 0.3, 0.0))
    object_wall: PairConfig = field(default_factory=lambda: PairConfig(0.3, 0.4, 0.0))
    object_finger: PairConfig = field(default_factory=lambda: PairConfig(0.3, 0.8, 0.0))  # rubber-like skin


@dataclass(frozen=True)
class ObjectConfig:
    """The rigid object of each env: one of ``shapes`` (names from :mod:`geodem.shapes`), chosen per
    env when it is placed, as a clump of spheres of radius ``sphere_radius_m`` about ``spacing_m``
    apart. An empty ``shapes`` means no object.

    ``shapes`` holds built-in names, names given to :func:`geodem.shapes.register`, or
    :class:`geodem.shapes.RigidShape` objects: each of those is registered under its ``.name`` when
    the config is made and stored as that name, so the config stays plain names (hashable, and
    keyed like any other)."""

    shapes: tuple[str, ...] = ()
    sphere_radius_m: float = 0.005  # surface bumps ≈ 0.7 mm; a 7 mm bead cannot slip between spheres
    spacing_m: float = 0.005
    material: MaterialConfig = field(default_factory=MaterialConfig)  # E and ν of the object's surface
    max_neighbors: int = 16  # bead list slots per clump sphere
    bead_slots: int = 48  # list slots per bead for nearby clump spheres (a list of their own)

    def __post_init__(self):
        from .shapes import RigidShape, register

        if isinstance(self.shapes, (list, tuple)) and any(isinstance(s, RigidShape) for s in self.shapes):
            names = tuple(register(s.name, s, field="objects.shapes").name if isinstance(s, RigidShape) else s
                          for s in self.shapes)
            object.__setattr__(self, "shapes", names)


@dataclass(frozen=True)
class GripperConfig:
    """The kinematic parallel gripper with two capsule fingers (reference defaults, docs/physics.md)."""

    enabled: bool = False
    finger_radius_m: float = 0.014
    finger_length_m: float = 0.12  # below the palm, tip included
    max_opening_m: float = 0.143  # finger-centre distance, fully open
    travel_speed_m_s: float = 0.10
    rotation_speed_rad_s: float = 1.5
    closing_speed_m_s: float = 0.05  # per finger
    force_limit_n: float = 20.0
    stall_force_n: float = 40.0  # protective stop: a move ends where a finger meets this force (object or bead)
    lift_height_m: float = 0.15
    lift_speed_m_s: float = 0.10
    material: MaterialConfig = field(default_factory=MaterialConfig)  # E and ν of the finger skin
    # also keep the tactile reading averaged over the substeps of each step() (Scene.tactile(mean=True))
    tactile_mean: bool = field(default=False, metadata=_KEY_IF_SET)


@dataclass(frozen=True)
class SceneConfig:
    """Everything a :class:`geodem.Scene` is built from."""

    bead: MaterialConfig = field(default_factory=MaterialConfig)
    wall: MaterialConfig = field(default_factory=MaterialConfig)
    bed: BedConfig = field(default_factory=BedConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    objects: ObjectConfig = field(default_factory=ObjectConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    pairs: PairsConfig = field(default_factory=PairsConfig)
    # where a fresh bed's object and gripper start (geodem.layout); a bank is settled, and keyed, with it
    layout: EpisodeLayout = field(default_factory=EpisodeLayout)


def rayleigh_time_step(radius_m: float, material: MaterialConfig) -> float:
    """Rayleigh time step T_R = π R √(ρ/G) / (0.1631 ν + 0.8766), G = E / (2(1+ν)), in s."""
    nu = material.poisson_ratio
    shear_modulus = material.youngs_modulus_pa / (2.0 * (1.0 + nu))
    return math.pi * radius_m * math.sqrt(material.density_kg_m3 / shear_modulus) / (0.1631 * nu + 0.8766)


def object_contact_time_step(sphere_radius_m: float, material: MaterialConfig, other: MaterialConfig, mass_kg: float,
                             force_n: float) -> float:
    """Oscillation period 2π √(m/k) of an object of ``mass_kg`` on one clump sphere (radius
    ``sphere_radius_m``, Hertz against a flat of ``other``'s material) loaded with ``force_n``:
    k = dF/dδ = 1.5 F^(1/3) (4/3 E* √R)^(2/3). The step that sets dt where there are no beads, s."""
    e_star = 1.0 / ((1 - material.poisson_ratio**2) / material.youngs_modulus_pa
                    + (1 - other.poisson_ratio**2) / other.youngs_modulus_pa)
    stiff = 4.0 / 3.0 * e_star * math.sqrt(sphere_radius_m)
    k = 1.5 * force_n ** (1.0 / 3.0) * stiff ** (2.0 / 3.0)
    return 2.0 * math.pi * math.sqrt(mass_kg / k)


# A grasped object touches each finger with a column of clump spheres and can twist between them:
# the stiffest mode is ~10x faster than one sphere carrying the whole mass. Measured with
# examples/tabletop_grasp.py (fast speeds): dt = 5e-4 s blows the cube up at the force limit,
# 2.5e-4 s lifts all 7 training objects; the limit below is 4.6e-4 s for the cube.
_GRASP_MODE_FACTOR = 10.0


def validate_object_step(cfg: "SceneConfig", lightest_mass_kg: float) -> None:
    """Where the gripper can squeeze an object (or there are no beads), dt must not exceed ``sim.dt_safety`` ×
    the object's contact period at the
    gripper's force limit (the largest designed load) for the lightest object of the scene, divided
    by the grasp-mode factor (10, measured). Applies beside the beads' check when a gripper can grasp."""
    if cfg.bed.count > 0 and not cfg.gripper.enabled:
        return
    t_c = object_contact_time_step(cfg.objects.sphere_radius_m, cfg.objects.material, cfg.gripper.material,
                                   lightest_mass_kg, max(cfg.gripper.force_limit_n, 1.0)) / _GRASP_MODE_FACTOR
    limit = cfg.sim.dt_safety * t_c
    if cfg.sim.dt_s > limit:
        raise ConfigError(
            f"sim.dt_s = {cfg.sim.dt_s:g} s is above the stable step: allowed (0, {limit:.3g}] s (= sim.dt_safety "
            f"{cfg.sim.dt_safety:g} × grasp contact period {t_c:.3g} s of the lightest object, "
            f"{lightest_mass_kg:g} kg, "
            f"at the gripper's force limit)")


def _finite(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def _check(ok: bool, name: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"{name} = {value!r} is out of range: allowed {allowed}")


def _positive(name: str, v) -> None:
    _check(_finite(v) and v > 0, name, v, "a finite number > 0")


def _integer(name: str, v, lo: int, hi: int | None = None) -> None:
    ok = isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= lo and (hi is None or v <= hi)
    _check(ok, name, v,
           f"an integer in [{lo}, {hi if hi is not None else '∞'})" if hi is None else f"an integer in [{lo}, {hi}]")


def _validate_material(prefix: str, m: MaterialConfig) -> None:
    _positive(f"{prefix}.youngs_modulus_pa", m.youngs_modulus_pa)
    _check(_finite(m.poisson_ratio) and 0.0 <= m.poisson_ratio < 0.5, f"{prefix}.poisson_ratio", m.poisson_ratio,
           "[0, 0.5)")
    _check(_finite(m.restitution) and 0.0 < m.restitution <= 1.0, f"{prefix}.restitution", m.restitution, "(0, 1]")
    _check(_finite(m.sliding_friction) and m.sliding_friction >= 0.0, f"{prefix}.sliding_friction", m.sliding_friction,
           "[0, ∞)")
    _check(_finite(m.rolling_friction) and m.rolling_friction >= 0.0, f"{prefix}.rolling_friction", m.rolling_friction,
           "[0, ∞)")
    _positive(f"{prefix}.density_kg_m3", m.density_kg_m3)


def lattice_shape(bed: BedConfig) -> tuple[int, int, int]:
    """(nx, ny, nz) of the initial lattice for ``bed`` (validated beforehand)."""
    if bed.lattice is not None:
        return tuple(int(n) for n in bed.lattice)
    pitch = 2.0 * bed.bead_radius_m + bed.lattice_gap_m
    nx = int((bed.container_x_m - 2.0 * (bed.bead_radius_m + bed.lattice_jitter_m)) // pitch) + 1
    ny = int((bed.container_y_m - 2.0 * (bed.bead_radius_m + bed.lattice_jitter_m)) // pitch) + 1
    nz = -(-bed.count // (nx * ny)) if bed.count > 0 else 0
    return nx, ny, nz


def _validate_bed(bed: BedConfig) -> None:
    _positive("bed.bead_radius_m", bed.bead_radius_m)
    _integer("bed.count", bed.count, 0, 10_000_000)
    r = bed.bead_radius_m
    for name in ("container_x_m", "container_y_m", "container_height_m"):
        v = getattr(bed, name)
        _check(_finite(v) and v > 2 * r, f"bed.{name}", v, f"> 2 × bead_radius_m = {2 * r:g} m")
    _check(_finite(bed.lattice_gap_m) and bed.lattice_gap_m >= 0, "bed.lattice_gap_m", bed.lattice_gap_m, "[0, ∞)")
    _check(
        _finite(bed.lattice_jitter_m) and 0 <= bed.lattice_jitter_m <= 0.5 * bed.lattice_gap_m,
        "bed.lattice_jitter_m", bed.lattice_jitter_m,
        f"[0, lattice_gap_m / 2 = {0.5 * bed.lattice_gap_m:g}] (no initial overlap)",
    )
    _check(bed.initial in ("lattice", "settled"), "bed.initial", bed.initial, '"lattice" or "settled"')
    _integer("bed.bank_size", bed.bank_size, 1, 4096)
    _positive("bed.settle_time_s", bed.settle_time_s)
    _check(isinstance(bed.fixed_beads, bool), "bed.fixed_beads", bed.fixed_beads, "True or False")
    if bed.sizes is not None:
        _validate_sizes(bed.sizes, r)
    _check(isinstance(bed.cylinders, tuple) and len(bed.cylinders) <= 16, "bed.cylinders", bed.cylinders,
           "a tuple of at most 16 CylinderWall")
    for k, cyl in enumerate(bed.cylinders):
        name = f"bed.cylinders[{k}]"
        _check(isinstance(cyl, CylinderWall), name, cyl, "a CylinderWall")
        for fld in ("center_x_m", "center_y_m", "bottom_m"):
            _check(_finite(getattr(cyl, fld)), f"{name}.{fld}", getattr(cyl, fld), "a finite number (m)")
        _check(_finite(cyl.radius_m) and cyl.radius_m > 0.0, f"{name}.radius_m", cyl.radius_m, "> 0 m")
        for fld in ("solid", "enabled"):
            _check(isinstance(getattr(cyl, fld), bool), f"{name}.{fld}", getattr(cyl, fld), "True or False")
    if bed.lattice is not None:
        ok = len(bed.lattice) == 3 and all(isinstance(n, numbers.Integral) and n >= 1 for n in bed.lattice)
        _check(ok, "bed.lattice", bed.lattice, "None or three positive integers (nx, ny, nz)")
    nx, ny, nz = lattice_shape(bed)
    pitch = 2 * r + bed.lattice_gap_m
    span_x = (nx - 1) * pitch + 2 * (r + bed.lattice_jitter_m)
    span_y = (ny - 1) * pitch + 2 * (r + bed.lattice_jitter_m)
    if bed.count > 0:
        _check(nx >= 1 and span_x <= bed.container_x_m, "bed.container_x_m", bed.container_x_m,
               f">= {span_x:g} m for a lattice row of {nx} beads")
        _check(ny >= 1 and span_y <= bed.container_y_m, "bed.container_y_m", bed.container_y_m,
               f">= {span_y:g} m for a lattice row of {ny} beads")
        _check(nx * ny * nz >= bed.count, "bed.count", bed.count,
               f"<= {nx * ny * nz} (sites of lattice {nx}×{ny}×{nz})")


def _validate_sizes(sz: "BeadSizes", r_max: float) -> None:
    _check(isinstance(sz, BeadSizes), "bed.sizes", sz, "None or a BeadSizes")
    ok = isinstance(sz.radii_m, tuple) and len(sz.radii_m) >= (2 if sz.uniform else 1) \
        and all(_finite(v) and 0 < v <= r_max for v in sz.radii_m)
    _check(ok, "bed.sizes.radii_m", sz.radii_m,
           f"{'two radii (low, high)' if sz.uniform else 'one or more radii'} in (0, bed.bead_radius_m = {r_max:g}] m")
    _check(isinstance(sz.uniform, bool), "bed.sizes.uniform", sz.uniform, "True or False")
    if sz.uniform:
        _check(len(sz.radii_m) == 2 and sz.radii_m[0] < sz.radii_m[1], "bed.sizes.radii_m", sz.radii_m,
               "(low, high) with low < high when uniform")
        _check(sz.fractions == (), "bed.sizes.fractions", sz.fractions, "() when uniform")
    else:
        ok = isinstance(sz.fractions, tuple) and len(sz.fractions) == len(sz.radii_m) \
            and all(_finite(f) and f >= 0 for f in sz.fractions) and abs(sum(sz.fractions) - 1.0) < 1e-9
        _check(ok, "bed.sizes.fractions", sz.fractions,
               f"{len(sz.radii_m)} numbers >= 0 (one per radius) that sum to 1")


def bead_radius_range(bed: BedConfig) -> tuple[float, float]:
    """The smallest and largest bead radius of ``bed``, m."""
    if bed.sizes is None:
        return bed.bead_radius_m, bed.bead_radius_m
    return min(bed.sizes.radii_m), max(bed.sizes.radii_m)


def _validate_sim(sim: SimConfig) -> None:
    _positive("sim.dt_s", sim.dt_s)
    _integer("sim.num_envs", sim.num_envs, 1, 1_000_000)
    _integer("sim.seed", sim.seed, 0, 2**63 - 1)
    ok = len(sim.gravity_m_s2) == 3 and all(_finite(g) for g in sim.gravity_m_s2)
    _check(ok, "sim.gravity_m_s2", sim.gravity_m_s2, "three finite numbers (m/s²)")
    _check(_finite(sim.dt_safety) and 0 < sim.dt_safety <= 1.0, "sim.dt_safety", sim.dt_safety, "(0, 1]")
    _check(_finite(sim.skin_fraction) and 0 < sim.skin_fraction <= 1.0, "sim.skin_fraction", sim.skin_fraction,
           "(0, 1] of the bead diameter")
    _integer("sim.max_neighbors", sim.max_neighbors, 1, 128)
    _check(sim.contact_lists in ("half", "full"), "sim.contact_lists", sim.contact_lists, "'half' or 'full'")
    _positive("sim.max_speed_m_s", sim.max_speed_m_s)
    _check(
        _finite(sim.max_overlap_fraction) and 0 < sim.max_overlap_fraction <= 1.0,
        "sim.max_overlap_fraction", sim.max_overlap_fraction, "(0, 1] of the bead radius",
    )


def _validate_parts(cfg: SceneConfig) -> None:
    for name in ("bead_object", "bead_finger", "object_wall", "object_finger"):
        pc = getattr(cfg.pairs, name)
        _check(_finite(pc.restitution) and 0.0 < pc.restitution <= 1.0, f"pairs.{name}.restitution", pc.restitution,
               "(0, 1]")
        _check(_finite(pc.sliding_friction) and pc.sliding_friction >= 0, f"pairs.{name}.sliding_friction",
               pc.sliding_friction, "[0, ∞)")
        _check(_finite(pc.rolling_friction) and pc.rolling_friction >= 0, f"pairs.{name}.rolling_friction",
               pc.rolling_friction, "[0, ∞)")
    ob = cfg.objects
    if ob.shapes:
        from . import shapes as _shapes

        for name in ob.shapes:
            _check(isinstance(name, str) and name in _shapes.names(), "objects.shapes", name,
                   f"object names: {_shapes.allowed_names()}")
    _positive("objects.sphere_radius_m", ob.sphere_radius_m)
    _positive("objects.spacing_m", ob.spacing_m)
    _check(ob.spacing_m <= 2.0 * ob.sphere_radius_m, "objects.spacing_m", ob.spacing_m,
           f"(0, 2 × sphere_radius_m = {2 * ob.sphere_radius_m:g}] so that the clump has no holes")
    _integer("objects.max_neighbors", ob.max_neighbors, 1, 128)
    _integer("objects.bead_slots", ob.bead_slots, 1, 256)
    _validate_material("objects.material", ob.material)
    g = cfg.gripper
    for name in ("finger_radius_m", "finger_length_m", "max_opening_m", "travel_speed_m_s", "rotation_speed_rad_s",
                 "closing_speed_m_s", "force_limit_n", "stall_force_n", "lift_height_m", "lift_speed_m_s"):
        _positive(f"gripper.{name}", getattr(g, name))
    _check(g.finger_length_m > 2 * g.finger_radius_m, "gripper.finger_length_m", g.finger_length_m,
           f"> 2 × finger_radius_m = {2 * g.finger_radius_m:g}")
    _check(g.max_opening_m > 2 * g.finger_radius_m, "gripper.max_opening_m", g.max_opening_m,
           f"> 2 × finger_radius_m = {2 * g.finger_radius_m:g}")
    _validate_material("gripper.material", g.material)
    _check(isinstance(g.tactile_mean, bool), "gripper.tactile_mean", g.tactile_mean, "True or False")
    vmax = cfg.sim.max_speed_m_s  # fingers no faster than the beads' speed guard (finger_near)
    for name in ("travel_speed_m_s", "closing_speed_m_s", "lift_speed_m_s"):
        _check(getattr(g, name) <= vmax, f"gripper.{name}", getattr(g, name),
               f"(0, sim.max_speed_m_s = {vmax:g}] m/s")
    arm = finger_reach_m(g)
    _check(g.rotation_speed_rad_s * arm <= vmax, "gripper.rotation_speed_rad_s", g.rotation_speed_rad_s,
           f"(0, sim.max_speed_m_s / {arm:g} m = {vmax / arm:g}] rad/s")


def finger_reach_m(g: "GripperConfig") -> float:
    """Farthest finger surface from the gripper's yaw axis, m (fully open)."""
    return 0.5 * g.max_opening_m + g.finger_radius_m


def _validate_layout(lay: EpisodeLayout) -> None:
    from .layout import POSES

    _check(_finite(lay.ahead_m) and lay.ahead_m > 0, "layout.ahead_m", lay.ahead_m, "> 0 m")
    for name in ("lateral_m", "shake_amplitude_m"):
        v = getattr(lay, name)
        _check(_finite(v) and v >= 0, f"layout.{name}", v, ">= 0 m")
    _check(_finite(lay.tip_height_m) and lay.tip_height_m > 0, "layout.tip_height_m", lay.tip_height_m, "> 0 m")
    _check(_finite(lay.start_x_frac) and 0 < lay.start_x_frac < 1, "layout.start_x_frac", lay.start_x_frac, "(0, 1)")
    _check(_finite(lay.miss_distance_m) and lay.miss_distance_m > 0, "layout.miss_distance_m", lay.miss_distance_m,
           "> 0 m")
    _integer("layout.shake_cycles", lay.shake_cycles, 0, 1000)
    _check(lay.pose in POSES, "layout.pose", lay.pose, " or ".join(POSES))


def validate(cfg: SceneConfig) -> None:
    """Raise :class:`ConfigError` for the first value out of range (naming the field and the range)."""
    if not isinstance(cfg, SceneConfig):
        raise ConfigError(f"config must be a SceneConfig; got {type(cfg).__name__}")
    _validate_material("bead", cfg.bead)
    _validate_material("wall", cfg.wall)
    _validate_bed(cfg.bed)
    _validate_sim(cfg.sim)
    _validate_parts(cfg)
    _validate_layout(cfg.layout)
    if cfg.bed.sizes is not None:  # the reference "full" lists are kept for equal beads only
        _check(cfg.sim.contact_lists == "half", "sim.contact_lists", cfg.sim.contact_lists,
               "'half' with polydisperse beads (bed.sizes)")
    if cfg.bed.count == 0:
        return  # no beads: the object's contact period sets the step (validate_object_step)
    t_r = rayleigh_time_step(bead_radius_range(cfg.bed)[0], cfg.bead)  # the smallest bead's
    limit = cfg.sim.dt_safety * t_r
    if cfg.sim.dt_s > limit:
        raise ConfigError(
            f"sim.dt_s = {cfg.sim.dt_s:g} s is above the stable step: allowed (0, {limit:.3g}] s "
            f"(= sim.dt_safety {cfg.sim.dt_safety:g} × Rayleigh time step {t_r:.3g} s of the beads)"
        )


def with_defaults(cfg, fields):
    """The dataclass ``cfg`` with ``fields`` set to its class's defaults (a key that leaves them out:
    configurations that differ only there get the same key)."""
    default = type(cfg)()
    return dataclasses.replace(cfg, **{f: getattr(default, f) for f in fields})


def config_hash(*parts) -> str:
    """Stable hex digest of dataclasses / plain values (used to key cached beds)."""

    def plain(o):
        if dataclasses.is_dataclass(o):
            return {f.name: plain(getattr(o, f.name)) for f in dataclasses.fields(o)
                    if not (f.metadata.get("key") == "if_set" and getattr(o, f.name) == f.default)}
        if isinstance(o, (list, tuple)):
            return [plain(v) for v in o]
        if isinstance(o, dict):
            return {str(k): plain(v) for k, v in o.items()}
        return o

    blob = json.dumps([plain(p) for p in parts], sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
