"""What a frame of the viewer shows and how: bead colours, meshes, poses, camera (shared by the live
view and the recorder)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["bead_colors", "Frame", "Painter", "DEFAULTS"]

_FOV_DEG = 40.0  # camera's vertical field of view
_DISCRETE = 2300  # THREE.InterpolateDiscrete: an object jumps with the point cloud of its frame
_COLORS = {"object": 0xff2fb4, "finger": 0xf2f2f2, "force": 0x101010, "floor": 0xe6e6e6, "edges": 0x404040}


def bead_colors(values, lo: float, hi: float, cmap: str = "turbo") -> np.ndarray:
    """RGB (N, 3) uint8 of ``values`` (N,) mapped linearly from [lo, hi] (clipped) onto the part
    [0.1, 0.95] of the matplotlib colour map ``cmap`` (its darkest ends left out)."""
    import matplotlib

    if cmap not in matplotlib.colormaps:
        raise ConfigError(f"cmap = {cmap!r} is not a matplotlib colour map: try 'turbo' or 'viridis'")
    t = np.clip((np.asarray(values, dtype=np.float64) - lo) / max(hi - lo, 1e-12), 0.0, 1.0) * 0.85 + 0.1
    return np.round(matplotlib.colormaps[cmap](t)[:, :3] * 255).astype(np.uint8)


# --------------------------------------------------------------------------------------------------
# meshcat pieces
def _geometry():
    import meshcat.geometry as mg

    return mg


class _BeadCloud:
    """Point geometry with normalised 16-bit positions (over the unit cube; the node's transform
    scales it to the world box) and normalised 8-bit colours: 9 bytes a point, not meshcat's 24."""

    def __init__(self, q_pos: np.ndarray, rgb: np.ndarray):
        import uuid

        self.uuid, self.q_pos, self.rgb = str(uuid.uuid1()), q_pos, rgb

    def intrinsic_transform(self):
        return np.eye(4)

    def lower_in_object(self, object_data):
        import umsgpack

        def attr(a, code, name):
            return {"itemSize": 3, "type": name, "array": umsgpack.Ext(code, np.ascontiguousarray(a).tobytes()),
                    "normalized": True}

        object_data.setdefault("geometries", []).append({
            "uuid": self.uuid, "type": "BufferGeometry",
            "data": {"attributes": {"position": attr(self.q_pos, 0x14, "Uint16Array"),
                                    "color": attr(self.rgb, 0x12, "Uint8Array")}}})
        return self.uuid


def _trimesh_geometry(mesh):
    return _geometry().TriangularMeshGeometry(np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32))


def _capsule(radius: float, length: float):
    """Finger capsule in its finger frame: axis from the base (z = 0) to the tip sphere's centre
    (z = length - radius), radius ``radius`` (m), as the contact kernel sees it."""
    import trimesh

    m = trimesh.creation.capsule(height=length - radius, radius=radius, count=[24, 12])
    m.apply_translation([0.0, 0.0, 0.5 * (length - radius)])
    return m


def _arrow():
    """Arrow of unit length along +z with its head at the origin (a shaft from z = -1 to -0.25 and a
    cone), 3 mm thick with an 8 mm head: its node scales z alone."""
    import trimesh

    shaft = trimesh.creation.cylinder(radius=0.0015, height=0.75, sections=12)
    shaft.apply_translation([0.0, 0.0, -0.625])
    head = trimesh.creation.cone(radius=0.004, height=0.25, sections=12)
    head.apply_translation([0.0, 0.0, -0.25])
    return trimesh.util.concatenate([shaft, head])


def _rotation_z_to(d: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) taking +z onto the unit vector d."""
    z = np.array([0.0, 0.0, 1.0])
    c, axis = float(d @ z), np.cross(z, d)
    s = np.linalg.norm(axis)
    if s < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / s
    return np.eye(3) + s * k + (1 - c) * k @ k


def matrix(rotation=None, translation=(0.0, 0.0, 0.0), scale=1.0) -> np.ndarray:
    """4×4 transform: ``rotation`` (3, 3) after a scale (a number or 3 per axis), then ``translation`` (m)."""
    m = np.eye(4)
    m[:3, :3] = (np.eye(3) if rotation is None else rotation) * np.asarray(scale, dtype=np.float64)
    m[:3, 3] = translation
    return m


@dataclass
class Frame:
    """What one frame draws: beads (quantised, coloured), object name and pose, finger and arrow poses."""

    q_pos: np.ndarray  # (n, 3) uint16 over the painter's box
    rgb: np.ndarray  # (n, 3) uint8
    object_name: str | None
    object_pose: np.ndarray | None  # (4, 4) body -> world
    fingers: np.ndarray | None  # (2, 4, 4) finger frame -> world
    arrows: np.ndarray | None  # (2, 4, 4) unit arrow -> world (z scaled to its length in m)


class Painter:
    """Drawing decisions shared by :class:`LiveView` and :class:`Recorder` (see the module docstring)."""

    def __init__(self, scene, env: int, color_by: str, color_range, cmap: str, max_beads: int | None,
                 section: float | None, forces: bool, force_scale_m_per_n: float, camera_direction):
        if isinstance(env, bool) or not isinstance(env, (int, np.integer)) or not 0 <= env < scene.num_envs:
            raise ConfigError(f"env = {env!r} is out of range: allowed an integer in [0, {scene.num_envs - 1}]")
        if color_by not in ("depth", "speed"):
            raise ConfigError(f"color_by = {color_by!r} is out of range: allowed 'depth' or 'speed'")
        if max_beads is not None and (isinstance(max_beads, bool) or not isinstance(max_beads, (int, np.integer))
                                      or max_beads < 1):
            raise ConfigError(f"max_beads = {max_beads!r} is out of range: allowed None or an integer >= 1")
        if not (np.isfinite(force_scale_m_per_n) and force_scale_m_per_n > 0):
            raise ConfigError(f"force_scale_m_per_n = {force_scale_m_per_n!r} is out of range: "
                              f"allowed a finite number > 0")
        cam = np.asarray(camera_direction, dtype=np.float64)
        if cam.shape != (3,) or not np.isfinite(cam).all() or np.linalg.norm(cam) < 1e-9:
            raise ConfigError(f"camera_direction = {camera_direction!r} is out of range: "
                              f"allowed 3 finite numbers, not all zero")
        bead_colors([], 0.0, 1.0, cmap)  # checks the name
        cfg = scene.config
        self.env, self.color_by, self.cmap, self.section, self.camera_direction = int(env), color_by, cmap, section, cam
        self.has_object, self.has_gripper = bool(cfg.objects.shapes), bool(cfg.gripper.enabled)
        self.forces = forces and self.has_gripper
        self.force_scale = float(force_scale_m_per_n)
        self.radius = cfg.bed.bead_radius_m
        self.finger_radius, self.finger_length = cfg.gripper.finger_radius_m, cfg.gripper.finger_length_m
        self.container = np.array([cfg.bed.container_x_m, cfg.bed.container_y_m, cfg.bed.container_height_m])
        # quantisation box: the container with room above it for what is lifted out (without walls,
        # as on the task's table, room around it for what leaves the footprint)
        self.walls = bool(cfg.bed.walls)
        side = 0.05 if self.walls else 0.25
        self.box_lo = np.array([-side, -side, -0.05])
        self.box_hi = self.container + np.array([side, side, 0.25])
        x = scene.bead_positions()[self.env]
        n = len(x)
        self.subset = None
        if max_beads is not None and max_beads < n:
            self.subset = np.sort(np.random.default_rng(0).choice(n, int(max_beads), replace=False))
        self.bed_top = float(x[:, 2].max() + self.radius) if n else 2 * self.radius
        if color_range is None:
            color_range = (0.0, self.bed_top) if color_by == "depth" else (0.0, cfg.gripper.travel_speed_m_s)
        lo, hi = (float(v) for v in color_range)
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ConfigError(f"color_range = {color_range!r} is out of range: allowed (lo, hi) with hi > lo")
        self.color_range = (lo, hi)

    # ----------------------------------------------------------------------------------------------
    def frame(self, scene) -> Frame:
        """Read env ``self.env`` of ``scene`` now."""
        from ..shapes import quat_to_matrix

        e = self.env
        x = scene.bead_positions()[e]
        v = scene.bead_velocities()[e] if self.color_by == "speed" else None
        if self.subset is not None:
            x, v = x[self.subset], (None if v is None else v[self.subset])
        keep = np.ones(len(x), dtype=bool) if self.section is None else x[:, 1] <= self.section
        x = x[keep]
        value = x[:, 2] if v is None else np.linalg.norm(v[keep], axis=1)
        u = np.clip((x - self.box_lo) / (self.box_hi - self.box_lo), 0.0, 1.0)
        f = Frame(np.round(u * 65535).astype(np.uint16), bead_colors(value, *self.color_range, self.cmap), None, None,
                   None, None)
        if self.has_object:
            st = scene.object_state()
            f.object_name = scene.object_names[e]
            f.object_pose = matrix(quat_to_matrix(st["q"][e]), st["x"][e])
        if self.has_gripper:
            origins, axes = scene.finger_frames()
            f.fingers = np.stack([matrix(axes[e, k].T, origins[e, k]) for k in range(2)])
        if self.forces:
            tac = scene.tactile()
            f.arrows = np.empty((2, 4, 4))
            tip = np.array([0.0, 0.0, self.finger_length - self.finger_radius])
            for k in range(2):
                rot = axes[e, k].T
                head = tac["point"][e, k] if tac["count"][e, k] > 0 else tip
                net = rot @ tac["net"][e, k]
                length = float(np.linalg.norm(net)) * self.force_scale
                d = net / np.linalg.norm(net) if length > 1e-6 else np.array([0.0, 0.0, 1.0])
                scale = (1.0, 1.0, length) if length > 1e-4 else 1e-6  # no force: nothing to see
                f.arrows[k] = matrix(_rotation_z_to(d), origins[e, k] + rot @ head, scale)
        return f

    def cloud(self, f: Frame):
        """The point cloud of frame ``f`` and the transform that places it (unit cube -> box)."""
        mg = _geometry()
        size = 2.0 * self.radius / np.tan(np.radians(0.5 * _FOV_DEG))  # three.js sizes points as at a 90° fov
        obj = mg.Points(_BeadCloud(f.q_pos, f.rgb), mg.PointsMaterial(size=float(size)))
        return obj, matrix(np.diag(self.box_hi - self.box_lo), self.box_lo)

    def camera(self, aspect: float = 4.0 / 3.0, margin: float = 1.04) -> tuple[np.ndarray, np.ndarray]:
        """Target and camera position (m): looking along -camera_direction, the container up to the
        bed top just fits a view of ``aspect`` (width / height) with ``margin`` to spare."""
        top = max(self.bed_top, 0.05)
        lo, hi = np.zeros(3), np.array([self.container[0], self.container[1], top])
        target = 0.5 * (lo + hi)
        u = self.camera_direction / np.linalg.norm(self.camera_direction)
        right = np.cross(-u, [0.0, 0.0, 1.0])
        right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
        up = np.cross(right, -u)
        corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])]) - target
        tan_v = np.tan(np.radians(0.5 * _FOV_DEG))
        need = corners @ u + margin * np.maximum(np.abs(corners @ right) / (tan_v * aspect),
                                                 np.abs(corners @ up) / tan_v)
        return target, target + float(need.max()) * u

    def draw_static(self, vis) -> None:
        """Background, camera, floor, container edges (where it has walls), fingers and force arrows."""
        mg = _geometry()
        vis["/Axes"].set_property("visible", False)
        vis["/Grid"].set_property("visible", False)
        vis["/Background"].set_property("top_color", [0.97, 0.97, 1.0])
        vis["/Background"].set_property("bottom_color", [0.78, 0.82, 0.9])
        # meshcat 0.3.2's orbit controls always look at the world origin: move the scene instead
        target, eye = self.camera()
        vis["geodem"].set_transform(matrix(translation=-target))
        vis["/Cameras/default"].set_transform(np.eye(4))
        rel = eye - target  # the camera node is rotated +90° about x (three.js is y-up)
        cam = vis["/Cameras/default/rotated/<object>"]
        cam.set_property("position", [float(rel[0]), float(rel[2]), float(-rel[1])])
        cam.set_property("fov", _FOV_DEG)
        cx, cy = self.container[:2]
        fx, fy = (cx, cy) if self.walls else self.box_hi[:2] - self.box_lo[:2]  # a table: the floor reaches further
        vis["geodem/floor"].set_object(mg.Box([fx, fy, 0.004]), mg.MeshLambertMaterial(color=_COLORS["floor"]))
        vis["geodem/floor"].set_transform(matrix(translation=(0.5 * cx, 0.5 * cy, -0.002)))
        if self.walls:
            h = max(self.bed_top, 0.05)
            c = np.array([[0, 0], [cx, 0], [cx, cy], [0, cy]], dtype=np.float64)
            segs = [np.r_[c[i], z] for i in range(4) for z in (0.0, h)]  # verticals
            segs += [np.r_[p, z] for z in (0.0, h) for i in range(4) for p in (c[i], c[(i + 1) % 4])]  # rims
            vis["geodem/container"].set_object(mg.LineSegments(mg.PointsGeometry(np.array(segs, np.float32).T),
                                                               mg.LineBasicMaterial(color=_COLORS["edges"])))
        if self.has_gripper:
            capsule = _trimesh_geometry(_capsule(self.finger_radius, self.finger_length))
            for k in range(2):
                vis[f"geodem/finger/{k}"].set_object(capsule, mg.MeshLambertMaterial(color=_COLORS["finger"]))
        if self.forces:
            arrow = _trimesh_geometry(_arrow())
            for k in range(2):
                vis[f"geodem/force/{k}"].set_object(arrow, mg.MeshLambertMaterial(color=_COLORS["force"]))

    def draw_objects(self, vis, meshes: dict) -> None:
        """Each object's mesh (``{name: trimesh in the body frame}``), one node per name."""
        mg = _geometry()
        for name, mesh in meshes.items():
            vis[f"geodem/object/{name}"].set_object(_trimesh_geometry(mesh),
                                                    mg.MeshLambertMaterial(color=_COLORS["object"]))

    def place(self, vis, f: Frame, shown_objects) -> None:
        """Set the transforms of frame ``f`` (live view): object, fingers, arrows."""
        for name in shown_objects:
            vis[f"geodem/object/{name}"].set_property("visible", name == f.object_name)
        if f.object_name is not None:
            vis[f"geodem/object/{f.object_name}"].set_transform(f.object_pose)
        for k in range(2 if f.fingers is not None else 0):
            vis[f"geodem/finger/{k}"].set_transform(f.fingers[k])
        for k in range(2 if f.arrows is not None else 0):
            vis[f"geodem/force/{k}"].set_transform(f.arrows[k])


DEFAULTS = dict(color_by="depth", color_range=None, cmap="turbo", max_beads=None, section=None, forces=True,
                 force_scale_m_per_n=0.003, camera_direction=(0.25, 1.0, 0.45))
