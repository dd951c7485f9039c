"""The retrieval task's configuration: :class:`TaskConfig` on the ``paper`` and ``fast`` physics
presets (:mod:`geodem.presets`), and the object-list grammar shared by every CLI.

Units are SI (m, N, s, rad); the action interface alone speaks cm and degrees (as in the paper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import geodem
from geodem.config import ObjectConfig, SceneConfig
from geodem.errors import ConfigError
from geodem.layout import POSES, EpisodeLayout
from geodem.presets import PHYSICS_PRESETS, PRESET_NOTES, preset_scene
from geodem import shapes
from geodem.shapes import ALL_OBJECTS, TRAIN_OBJECTS, UNSEEN_OBJECTS

from .thresholds import calibrated_threshold
from .terms import REWARD_OFFSET_M, SUCCESS_RISE_M

__all__ = ["add_scene_arguments", "TaskConfig", "DEFAULT_SCENES", "default_scene", "default_task", "PHYSICS_PRESETS",
           "MODES", "parse_objects", "scene_config", "PRESET_NOTES"]

MODES = ("tabletop", "granular")

# The threshold of the force filter in granular media per physics preset is calibrated
# (``python -m geodem_rl.calibrate``: the smallest integer above the largest grouped contact force
# over 10 beds of that preset) and stored with its physics version (geodem_rl/calibration.json).
# On the table there are no ubiquitous (bead) contacts: whatever the finger feels is the object, and
# sliding a 0.1 kg cube takes only ~0.4 N, so the table's filter only drops noise.
TABLETOP_THRESHOLD_N = 0.1



def parse_objects(spec) -> tuple[str, ...]:
    """``train`` | ``unseen`` | ``all`` | ``NAME[,NAME…]`` (built-in names of :mod:`geodem.shapes` or
    names given to :func:`geodem.shapes.register`) → names. A list or tuple may also hold
    :class:`geodem.shapes.RigidShape` objects, registered under their ``.name`` (as ``ObjectConfig`` does)."""
    if not isinstance(spec, str):
        names = tuple(shapes.register(s.name, s, field="objects").name if isinstance(s, shapes.RigidShape) else s
                      for s in spec)
    elif spec == "train":
        return TRAIN_OBJECTS
    elif spec == "unseen":
        return UNSEEN_OBJECTS
    elif spec == "all":
        return ALL_OBJECTS
    else:
        names = tuple(n.strip() for n in spec.split(",") if n.strip())
    known = shapes.names()
    bad = [n for n in names if not isinstance(n, str) or n not in known]
    if not names or bad:
        raise ConfigError(f"objects = {spec!r} is out of range: allowed train, unseen, all or a comma-separated list "
                          f"of object names: {shapes.allowed_names()}")
    return names


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines a retrieval task (defaults: the paper's task on the plain scene, docs/task.md;
    :func:`default_task` puts it on its mode's default scene, as the CLIs do).

    mode: ``tabletop`` (no beads, the object rests on the table) or ``granular`` (buried in beads).
    objects: object names (built-in or :func:`geodem.shapes.register`-ed; :func:`parse_objects`), one
        drawn per episode (uniformly, by the task's generator).
    physics: ``paper`` or ``fast`` (see ``PRESET_NOTES``); scene: optional SceneConfig overriding the
    preset's (for tests and studies). beads: beads per env in granular mode.
    history: observation history h (the last h steps). max_episode_steps: time limit.
    force_threshold_n: the pushing-contact filter, N (None: the preset's calibrated value in granular
    media, 0.1 N on the table).
    force_filter: ``grouped`` (the largest grouped contact must exceed the threshold; the paper's
    simulation) or ``net`` (the net force must; the DISCO-like sensor, with the largest contact's point).
    location_noise_m / force_noise_n: half-widths of the uniform noise per element.
    reward_alpha / reward_beta: the reward's distance gain and success bonus; reward_offset_m: the
        distance reward's offset c, m (:func:`geodem_rl.terms.distance_reward`).
    success_rise_m: the object's least rise in a successful grasp, m
        (:func:`geodem_rl.terms.lifted_between_fingers`).
    beds_per_object: settled beds banked per object (granular); the bank cycles the two sides.
    max_redraws: approach misses allowed in a row before a reset is declared impossible.
    object_rolling_friction: rolling resistance (cdt) of the object's contacts with the table or
        container floor and walls, applied at the clump spheres' radius (0: the reference default;
        0.1 resists a rolling ball like 0.1 × 5 mm / 30 mm ≈ 0.017 of its own radius). It sets the
        preset scene's ``pairs.object_wall``; a given ``scene`` keeps its own pairs.
    travel_speed_m_s: the gripper's speed in its moves and the approach, m/s (None: the physics
        preset's, ``fast`` 0.2, ``paper`` 0.1, the reference); its rotation speed follows at the
        preset's ratio (15 rad/s per m/s). It sets the preset scene's gripper; a given ``scene`` keeps
        its own.
    closing_speed_m_s: each finger's closing speed in a grasp, m/s (None: the physics preset's,
        ``fast`` 0.10, ``paper`` 0.05, the reference). It sets the preset scene's gripper; a given
        ``scene`` keeps its own.
    layout.pose: how the object is set down (``stable``: lowest centre of mass, the reference default;
        ``largest-face``: on its largest flat face, so the tomato can stands on its end; tabletop only).
    draw_seed: seed of the task's own draws (objects, layouts, bank beds, noise); None: ``seed``. The
        scene and the bed bank keep ``seed``, so a resumed training run draws a fresh stream on the
        same banked beds.
    privileged_critic: append the true state (:data:`geodem_rl.sensing.PRIVILEGED`) to the critic's
    observation (an asymmetric actor-critic; the policy's observation is unchanged).
    cache_approach: granular: run each bank bed's approach once and start later episodes on that bed
        from its end state (the same episodes, bit for bit, without the approach's substeps).
    store_approach: with ``cache_approach``, also keep those end states on disk beside the bed bank
        (:mod:`geodem_rl.approach_store`), so that later runs and evaluations on the same bank start
        from them too.
    """

    mode: str = "tabletop"
    objects: tuple[str, ...] = ("cube",)
    num_envs: int = 1
    seed: int = 0
    draw_seed: int | None = None
    physics: str = "fast"
    beads: int = 4000
    history: int = 10
    max_episode_steps: int = 100
    force_threshold_n: float | None = None
    force_filter: str = "grouped"
    location_noise_m: float = 0.01
    force_noise_n: float = 0.2
    reward_alpha: float = 20.0
    reward_beta: float = 800.0
    reward_offset_m: float = REWARD_OFFSET_M
    success_rise_m: float = SUCCESS_RISE_M
    step_m: float = 0.01
    step_rad: float = math.radians(15.0)
    beds_per_object: int = 8
    max_redraws: int = 20
    privileged_critic: bool = False
    cache_approach: bool = True
    store_approach: bool = True
    object_rolling_friction: float = 0.0
    travel_speed_m_s: float | None = None
    closing_speed_m_s: float | None = None
    layout: EpisodeLayout = field(default_factory=EpisodeLayout)
    scene: SceneConfig | None = None

    @property
    def threshold_n(self) -> float:
        if self.force_threshold_n is not None:
            return float(self.force_threshold_n)
        return calibrated_threshold(self.physics) if self.mode == "granular" else TABLETOP_THRESHOLD_N


MAX_TRAVEL_SPEED_M_S = 0.5  # the fast preset's 0.2 m/s already launches a rolling ball
MAX_CLOSING_SPEED_M_S = 0.5  # per finger; the fast preset closes at 0.1 m/s


def validate_task(cfg: TaskConfig) -> TaskConfig:
    """Check the fields (ConfigError naming the field and the allowed range); returns cfg with the
    object list parsed."""
    def check(ok, name, value, allowed):
        if not ok:
            raise ConfigError(f"{name} = {value!r} is out of range: allowed {allowed}")

    check(cfg.mode in MODES, "mode", cfg.mode, " or ".join(MODES))
    check(cfg.physics in PHYSICS_PRESETS, "physics", cfg.physics, " or ".join(PHYSICS_PRESETS))
    check(cfg.force_filter in ("grouped", "net"), "force_filter", cfg.force_filter, "grouped or net")
    for name, lo in (("num_envs", 1), ("history", 1), ("max_episode_steps", 1), ("beds_per_object", 1),
                     ("max_redraws", 1), ("beads", 1)):
        v = getattr(cfg, name)
        check(isinstance(v, int) and not isinstance(v, bool) and v >= lo, name, v, f"an integer >= {lo}")
    d = cfg.draw_seed
    check(d is None or (isinstance(d, int) and not isinstance(d, bool) and d >= 0), "draw_seed", d,
          "None (the seed's) or an integer >= 0")
    check(cfg.layout.pose in POSES, "layout.pose", cfg.layout.pose, " or ".join(POSES))
    # the banked beds bury each object in its stable pose, under a bed sized for that pose (docs/task.md)
    check(cfg.mode == "tabletop" or cfg.layout.pose == "stable", "layout.pose", cfg.layout.pose,
          "stable in granular mode (largest-face is a tabletop option)")
    for name in ("location_noise_m", "force_noise_n", "reward_alpha", "reward_beta", "object_rolling_friction",
                 "success_rise_m"):
        v = getattr(cfg, name)
        check(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, name, v, "a finite number >= 0")
    v = cfg.reward_offset_m
    check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, "reward_offset_m", v, "a finite number > 0 (m)")
    v = cfg.travel_speed_m_s
    check(v is None or (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v <= MAX_TRAVEL_SPEED_M_S),
          "travel_speed_m_s", v, f"None (the preset's) or a number in (0, {MAX_TRAVEL_SPEED_M_S:g}] (m/s)")
    v = cfg.closing_speed_m_s
    check(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                        and 0 < v <= MAX_CLOSING_SPEED_M_S),
          "closing_speed_m_s", v, f"None (the preset's) or a number in (0, {MAX_CLOSING_SPEED_M_S:g}] (m/s)")
    check(isinstance(cfg.privileged_critic, bool), "privileged_critic", cfg.privileged_critic, "True or False")
    check(isinstance(cfg.cache_approach, bool), "cache_approach", cfg.cache_approach, "True or False")
    t = cfg.force_threshold_n
    check(t is None or (isinstance(t, (int, float)) and math.isfinite(t) and t > 0), "force_threshold_n", t,
          "None (calibrated) or a finite number > 0 (N)")
    cfg.threshold_n  # granular without a threshold given: a calibration of this physics version must exist
    return replace(cfg, objects=parse_objects(cfg.objects))


def scene_config(cfg: TaskConfig) -> SceneConfig:
    """The SceneConfig of a task (its ``scene`` override, or the physics preset's), with the task's
    objects, env count and seed."""
    if cfg.scene is not None:
        base = cfg.scene
    else:
        preset = preset_scene(cfg.physics, granular=cfg.mode == "granular", beads=cfg.beads)
        grip = preset.gripper
        if cfg.travel_speed_m_s is not None:
            ratio = grip.rotation_speed_rad_s / grip.travel_speed_m_s
            grip = replace(grip, travel_speed_m_s=float(cfg.travel_speed_m_s),
                           rotation_speed_rad_s=ratio * float(cfg.travel_speed_m_s))
        if cfg.closing_speed_m_s is not None:
            grip = replace(grip, closing_speed_m_s=float(cfg.closing_speed_m_s))
        pairs = replace(preset.pairs, object_wall=replace(preset.pairs.object_wall,
                                                          rolling_friction=float(cfg.object_rolling_friction)))
        base = replace(preset, gripper=grip, pairs=pairs)
    bed = base.bed
    if cfg.mode == "granular":
        bed = replace(bed, bank_size=cfg.beds_per_object * len(cfg.objects), initial="settled")
    sim = replace(base.sim, num_envs=cfg.num_envs, seed=cfg.seed)
    return replace(base, bed=bed, sim=sim, objects=replace(base.objects or ObjectConfig(), shapes=tuple(cfg.objects)),
                   gripper=replace(base.gripper, enabled=True), layout=cfg.layout)


def build_scene(cfg: TaskConfig, progress: bool = True) -> geodem.Scene:
    geodem.init()
    return geodem.Scene(scene_config(cfg), progress=progress)


# The default scene of each mode: what `train`, `evaluate` and :func:`default_task` run when no scene
# option is given, and where the README's headline figures are measured (why: docs/task.md, "Default
# scene"). On the table the tomato can stands on its end, the object's contacts with the table resist
# rolling (0.1) and the gripper travels at 0.1 m/s; in granular media the object lies in its stable pose
# (the banked beds bury it so) at the preset's speeds. The campaign pins its scene with explicit flags.
DEFAULT_SCENES = {
    "tabletop": {"pose": "largest-face", "object_rolling_friction": 0.1, "travel_speed_m_s": 0.1,
                 "closing_speed_m_s": None},
    "granular": {"pose": "stable", "object_rolling_friction": 0.0, "travel_speed_m_s": None,
                 "closing_speed_m_s": None},
}


def default_scene(mode: str, pose: str | None = None, object_rolling_friction: float | None = None,
                  travel_speed_m_s: float | None = None, closing_speed_m_s: float | None = None) -> dict:
    """The scene options of ``mode`` (``tabletop`` or ``granular``) as :func:`scene_record` writes them:
    each one given, else the mode's default (:data:`DEFAULT_SCENES`; None speeds: the preset's)."""
    if mode not in DEFAULT_SCENES:
        raise ConfigError(f"mode = {mode!r} is out of range: allowed {' or '.join(MODES)}")
    given = {"pose": pose, "object_rolling_friction": object_rolling_friction, "travel_speed_m_s": travel_speed_m_s,
             "closing_speed_m_s": closing_speed_m_s}
    return scene_record(**{**DEFAULT_SCENES[mode], **{k: v for k, v in given.items() if v is not None}})


def default_task(mode: str = "tabletop", **fields) -> TaskConfig:
    """A :class:`TaskConfig` of ``mode`` on its default scene (:data:`DEFAULT_SCENES`), the scene the
    CLIs run; ``fields`` override any field, the scene's too. (``TaskConfig(...)`` alone keeps the
    plain scene: stable pose, no rolling resistance, the preset's speeds.)"""
    return TaskConfig(mode=mode, **{**scene_fields(**default_scene(mode)), **fields})


def add_scene_arguments(ap) -> None:
    """The CLIs' options of the scene beyond the physics preset (defaults: the mode's default scene,
    :data:`DEFAULT_SCENES`)."""
    tab, gran = DEFAULT_SCENES["tabletop"], DEFAULT_SCENES["granular"]
    ap.add_argument("--pose", choices=sorted(POSES), default=None,
                    help="how objects are set down: stable (lowest centre of mass) or largest-face (the tomato "
                         f"can stands on its end; tabletop only). Default: {tab['pose']} on the table, "
                         f"{gran['pose']} in granular media")
    ap.add_argument("--object-rolling-friction", type=float, default=None, metavar="MU",
                    help="rolling resistance of the object on the table/floor (cdt at the clump spheres). "
                         f"Default: {tab['object_rolling_friction']:g} on the table, "
                         f"{gran['object_rolling_friction']:g} in granular media")
    ap.add_argument("--travel-speed", type=float, default=None, metavar="M_S",
                    help="the gripper's travel speed in moves and the approach, m/s (rotation follows at the "
                         f"preset's ratio). Default: {tab['travel_speed_m_s']:g} on the table; in granular media "
                         "the preset's (fast 0.2, paper 0.1)")
    ap.add_argument("--closing-speed", type=float, default=None, metavar="M_S",
                    help="each finger's closing speed in a grasp, m/s (default: the preset's, fast 0.1, paper 0.05)")


def scene_record(pose: str = "stable", object_rolling_friction: float = 0.0,
                 travel_speed_m_s: float | None = None, closing_speed_m_s: float | None = None) -> dict:
    """The scene options as results record them (``pose``, ``object_rolling_friction``,
    ``travel_speed_m_s``, ``closing_speed_m_s``); its own defaults are the plain scene (what results
    written before the options existed ran on), not a mode's default scene."""
    return {"pose": pose, "object_rolling_friction": float(object_rolling_friction),
            "travel_speed_m_s": None if travel_speed_m_s is None else float(travel_speed_m_s),
            "closing_speed_m_s": None if closing_speed_m_s is None else float(closing_speed_m_s)}


def scene_options(args, mode: str) -> dict:
    """:func:`default_scene` of ``mode`` with :func:`add_scene_arguments`' options given."""
    return default_scene(mode, args.pose, args.object_rolling_friction, args.travel_speed,
                         getattr(args, "closing_speed", None))


def scene_fields(**options) -> dict:
    """The :class:`TaskConfig` fields (``layout``, ``object_rolling_friction``, ``travel_speed_m_s``,
    ``closing_speed_m_s``) of
    the scene options (keywords of :func:`scene_record`)."""
    record = scene_record(**options)
    return {"layout": EpisodeLayout(pose=record.pop("pose")), **record}
