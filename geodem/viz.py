"""Draw one env of a :class:`geodem.Scene` in meshcat: live, or as a self-contained HTML replay.

    from geodem import viz

    view = viz.LiveView(scene, env=0)      # starts meshcat's server, prints its URL; open it yourself
    view.update(scene)                     # after each action step
    view.close()                           # ends the server process it started

    rec = viz.Recorder(scene, env=0)
    rec.capture(scene)                     # whenever a frame is wanted (each action step, say)
    rec.save("replay.html")                # one file: viewer, data and animation, no network needed

What is drawn: the beads as a point cloud coloured by height (``color_by="depth"``) or speed with a
saturated matplotlib colour map (``"turbo"`` by default), the object as its mesh at its pose, the
fingers as capsules at their frames, and (``forces=True``) an arrow per finger for its tactile net
force, ending at the largest contact (``force_scale_m_per_n`` long per newton). ``section`` cuts the
bed open: beads with y greater than it are not drawn, so that from the default camera (on the +y side)
the object and fingers buried at that y are seen.

The page opens with the camera framing the container and bed. Beads are stored as 16-bit positions
and 8-bit colours: 9 bytes a bead a frame, 12 base64 characters (≈48 kB a frame for 4000 beads, on
top of ≈0.85 MB for the viewer). ``max_beads`` draws a fixed random subset, ``max_frames`` keeps
that many evenly spaced frames of those captured.
"""

from __future__ import annotations

import base64
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ConfigError

__all__ = ["LiveView", "Recorder", "bead_colors", "viewer_html", "screenshot"]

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
    """Unit arrow along +z with its head at the origin (a shaft from z = -1 to -0.25 and a cone)."""
    import trimesh

    shaft = trimesh.creation.cylinder(radius=0.04, height=0.75, sections=12)
    shaft.apply_translation([0.0, 0.0, -0.625])
    head = trimesh.creation.cone(radius=0.11, height=0.25, sections=12)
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


def _matrix(rotation=None, translation=(0.0, 0.0, 0.0), scale: float = 1.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = (np.eye(3) if rotation is None else rotation) * scale
    m[:3, 3] = translation
    return m


class _HtmlWindow:
    """A meshcat window without a server: ``meshcat.Visualizer(window=_HtmlWindow())`` keeps every
    command in order, and its ``static_html()`` returns them with the viewer as one page."""

    def __init__(self):
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))

    def get_scene(self) -> str:
        return viewer_html(self.commands)


def viewer_html(commands=(), title: str = "geodem") -> str:
    """A self-contained meshcat page (the viewer script inlined) that applies ``commands`` (packed
    meshcat commands, bytes) in order when it loads; with none, an empty viewer."""
    from meshcat.servers.zmqserver import VIEWER_ROOT

    js = (Path(VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")
    data = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{margin: 0;}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden;}}</style></head>
<body>
<div id="meshcat-pane"></div>
<script>{js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function (commands) {{  // applied in order, synchronously (base64 msgpack, as meshcat's websocket sends them)
  for (const c of commands) {{
    const s = atob(c), b = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) b[i] = s.charCodeAt(i);
    viewer.handle_command_bytearray(b);
  }}
}})([
{data}]);
</script>
</body>
</html>
"""


# --------------------------------------------------------------------------------------------------
@dataclass
class _Frame:
    """What one frame draws: beads (quantised, coloured), object name and pose, finger and arrow poses."""

    q_pos: np.ndarray  # (n, 3) uint16 over the painter's box
    rgb: np.ndarray  # (n, 3) uint8
    object_name: str | None
    object_pose: np.ndarray | None  # (4, 4) body -> world
    fingers: np.ndarray | None  # (2, 4, 4) finger frame -> world
    arrows: np.ndarray | None  # (2, 4, 4) unit arrow -> world (scaled by its length)


class _Painter:
    """Drawing decisions shared by :class:`LiveView` and :class:`Recorder` (see the module docstring)."""

    def __init__(self, scene, env: int, color_by: str, color_range, cmap: str, max_beads: int | None,
                 section: float | None, forces: bool, force_scale_m_per_n: float, camera_direction):
        if isinstance(env, bool) or not isinstance(env, (int, np.integer)) or not 0 <= env < scene.num_envs:
            raise ConfigError(f"env = {env!r} is out of range: allowed an integer in [0, {scene.num_envs - 1}]")
        if color_by not in ("depth", "speed"):
            raise ConfigError(f"color_by = {color_by!r} is out of range: allowed 'depth' or 'speed'")
        if max_beads is not None and (isinstance(max_beads, bool) or not isinstance(max_beads, (int, np.integer)) or max_beads < 1):
            raise ConfigError(f"max_beads = {max_beads!r} is out of range: allowed None or an integer >= 1")
        if not (np.isfinite(force_scale_m_per_n) and force_scale_m_per_n > 0):
            raise ConfigError(f"force_scale_m_per_n = {force_scale_m_per_n!r} is out of range: allowed a finite number > 0")
        cam = np.asarray(camera_direction, dtype=np.float64)
        if cam.shape != (3,) or not np.isfinite(cam).all() or np.linalg.norm(cam) < 1e-9:
            raise ConfigError(f"camera_direction = {camera_direction!r} is out of range: allowed 3 finite numbers, not all zero")
        bead_colors([], 0.0, 1.0, cmap)  # checks the name
        cfg = scene.config
        self.env, self.color_by, self.cmap, self.section, self.camera_direction = int(env), color_by, cmap, section, cam
        self.has_object, self.has_gripper = bool(cfg.objects.shapes), bool(cfg.gripper.enabled)
        self.forces = forces and self.has_gripper
        self.force_scale = float(force_scale_m_per_n)
        self.radius = cfg.bed.bead_radius_m
        self.container = np.array([cfg.bed.container_x_m, cfg.bed.container_y_m, cfg.bed.container_height_m])
        # quantisation box: the container with room above it for what is lifted out
        self.box_lo = np.array([-0.05, -0.05, -0.05])
        self.box_hi = self.container + np.array([0.05, 0.05, 0.25])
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
    def frame(self, scene) -> _Frame:
        """Read env ``self.env`` of ``scene`` now."""
        from .shapes import quat_to_matrix

        e = self.env
        x = scene.bead_positions()[e]
        v = scene.bead_velocities()[e] if self.color_by == "speed" else None
        if self.subset is not None:
            x, v = x[self.subset], (None if v is None else v[self.subset])
        keep = np.ones(len(x), dtype=bool) if self.section is None else x[:, 1] <= self.section
        x = x[keep]
        value = x[:, 2] if v is None else np.linalg.norm(v[keep], axis=1)
        u = np.clip((x - self.box_lo) / (self.box_hi - self.box_lo), 0.0, 1.0)
        f = _Frame(np.round(u * 65535).astype(np.uint16), bead_colors(value, *self.color_range, self.cmap), None, None,
                   None, None)
        if self.has_object:
            st = scene.object_state()
            f.object_name = scene.object_names[e]
            f.object_pose = _matrix(quat_to_matrix(st["q"][e]), st["x"][e])
        if self.has_gripper:
            origins, axes = scene.finger_frames()
            f.fingers = np.stack([_matrix(axes[e, k].T, origins[e, k]) for k in range(2)])
        if self.forces:
            tac = scene.tactile()
            g = scene.config.gripper
            f.arrows = np.empty((2, 4, 4))
            for k in range(2):
                rot = axes[e, k].T
                head = tac["point"][e, k] if tac["count"][e, k] > 0 else np.array([0.0, 0.0, g.finger_length_m - g.finger_radius_m])
                net = rot @ tac["net"][e, k]
                length = float(np.linalg.norm(net)) * self.force_scale
                d = net / np.linalg.norm(net) if length > 1e-6 else np.array([0.0, 0.0, 1.0])
                f.arrows[k] = _matrix(_rotation_z_to(d), origins[e, k] + rot @ head, max(length, 1e-6))
        return f

    def cloud(self, f: _Frame):
        """The point cloud of frame ``f`` and the transform that places it (unit cube -> box)."""
        mg = _geometry()
        size = 2.0 * self.radius / np.tan(np.radians(0.5 * _FOV_DEG))  # three.js sizes points as at a 90° fov
        obj = mg.Points(_BeadCloud(f.q_pos, f.rgb), mg.PointsMaterial(size=float(size)))
        return obj, _matrix(np.diag(self.box_hi - self.box_lo), self.box_lo)

    def camera(self, aspect: float = 4.0 / 3.0, margin: float = 1.04) -> tuple[np.ndarray, np.ndarray]:
        """Target and camera position (m): looking along -camera_direction, the container up to the
        bed top (or the gripper's palm, if higher) just fits the view of ``aspect`` (width / height)."""
        top = max(self.bed_top, 0.05)
        lo, hi = np.zeros(3), np.array([self.container[0], self.container[1], top])
        target = 0.5 * (lo + hi)
        u = self.camera_direction / np.linalg.norm(self.camera_direction)
        right = np.cross(-u, [0.0, 0.0, 1.0])
        right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0.0, 0.0])
        up = np.cross(right, -u)
        corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])]) - target
        tan_v = np.tan(np.radians(0.5 * _FOV_DEG))
        need = corners @ u + margin * np.maximum(np.abs(corners @ right) / (tan_v * aspect), np.abs(corners @ up) / tan_v)
        return target, target + float(need.max()) * u

    def draw_static(self, vis, scene, object_names) -> None:
        """Background, camera, floor, container edges, object meshes (one node per name), fingers, arrows."""
        mg = _geometry()
        vis["/Axes"].set_property("visible", False)
        vis["/Grid"].set_property("visible", False)
        vis["/Background"].set_property("top_color", [0.97, 0.97, 1.0])
        vis["/Background"].set_property("bottom_color", [0.78, 0.82, 0.9])
        # meshcat 0.3.2's orbit controls always look at the world origin: move the scene instead
        target, eye = self.camera()
        vis["geodem"].set_transform(_matrix(translation=-target))
        vis["/Cameras/default"].set_transform(np.eye(4))
        rel = eye - target  # the camera node is rotated +90° about x (three.js is y-up)
        cam = vis["/Cameras/default/rotated/<object>"]
        cam.set_property("position", [float(rel[0]), float(rel[2]), float(-rel[1])])
        cam.set_property("fov", _FOV_DEG)
        cx, cy, cz = self.container
        vis["geodem/floor"].set_object(mg.Box([cx, cy, 0.004]), mg.MeshLambertMaterial(color=_COLORS["floor"]))
        vis["geodem/floor"].set_transform(_matrix(translation=(0.5 * cx, 0.5 * cy, -0.002)))
        h = max(self.bed_top, 0.05)
        c = np.array([[0, 0], [cx, 0], [cx, cy], [0, cy]], dtype=np.float64)
        segs = [np.r_[c[i], z] for i in range(4) for z in (0.0, h)]  # verticals
        segs += [np.r_[p, z] for z in (0.0, h) for i in range(4) for p in (c[i], c[(i + 1) % 4])]  # rims
        vis["geodem/container"].set_object(mg.LineSegments(mg.PointsGeometry(np.array(segs, np.float32).T),
                                                           mg.LineBasicMaterial(color=_COLORS["edges"])))
        for name in object_names:
            vis[f"geodem/object/{name}"].set_object(_trimesh_geometry(scene.shape(name).mesh),
                                                    mg.MeshLambertMaterial(color=_COLORS["object"]))
        if self.has_gripper:
            g = scene.config.gripper
            capsule = _trimesh_geometry(_capsule(g.finger_radius_m, g.finger_length_m))
            for k in range(2):
                vis[f"geodem/finger/{k}"].set_object(capsule, mg.MeshLambertMaterial(color=_COLORS["finger"]))
        if self.forces:
            arrow = _trimesh_geometry(_arrow())
            for k in range(2):
                vis[f"geodem/force/{k}"].set_object(arrow, mg.MeshLambertMaterial(color=_COLORS["force"]))

    def place(self, vis, f: _Frame, shown_objects) -> None:
        """Set the transforms of frame ``f`` (live view): object, fingers, arrows."""
        for name in shown_objects:
            vis[f"geodem/object/{name}"].set_property("visible", name == f.object_name)
        if f.object_name is not None:
            vis[f"geodem/object/{f.object_name}"].set_transform(f.object_pose)
        for k in range(2 if f.fingers is not None else 0):
            vis[f"geodem/finger/{k}"].set_transform(f.fingers[k])
        for k in range(2 if f.arrows is not None else 0):
            vis[f"geodem/force/{k}"].set_transform(f.arrows[k])


_DEFAULTS = dict(color_by="depth", color_range=None, cmap="turbo", max_beads=None, section=None, forces=True,
                 force_scale_m_per_n=0.004, camera_direction=(0.35, 1.0, 0.55))


# --------------------------------------------------------------------------------------------------
class LiveView:
    """Env ``env`` of a scene in a live meshcat viewer.

    Starts meshcat's server (``meshcat.Visualizer()``, which prints the URL; also :attr:`url`) and
    never opens a browser. :meth:`update` redraws from the scene; :meth:`close` ends the server
    process (meshcat 0.3.2's own ``close()`` does not). Options as :class:`Recorder`.
    """

    def __init__(self, scene, env: int = 0, **options):
        import meshcat

        unknown = set(options) - set(_DEFAULTS)
        if unknown:
            raise ConfigError(f"unknown LiveView options {sorted(unknown)}: allowed {sorted(_DEFAULTS)}")
        self._painter = _Painter(scene, env, **{**_DEFAULTS, **options})
        self.vis = meshcat.Visualizer()
        self._proc = self.vis.window.server_proc
        self._objects: list[str] = []
        self._painter.draw_static(self.vis, scene, [])
        self.update(scene)

    @property
    def url(self) -> str:
        """The viewer's address (http://127.0.0.1:<port>/static/)."""
        return self.vis.url()

    def update(self, scene) -> None:
        """Redraw beads, object, fingers and force arrows from ``scene`` as it is now."""
        p = self._painter
        f = p.frame(scene)
        if f.object_name is not None and f.object_name not in self._objects:
            self._objects.append(f.object_name)
            p.draw_static(self.vis, scene, [f.object_name])
        cloud, placement = p.cloud(f)
        self.vis["geodem/beads"].set_object(cloud)
        self.vis["geodem/beads"].set_transform(placement)
        p.place(self.vis, f, self._objects)

    def close(self) -> None:
        """End the meshcat server process this view started and close the connection (idempotent)."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
        self.vis.window.zmq_socket.close(linger=0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Recorder:
    """Frames of env ``env`` of a scene, saved as one self-contained HTML replay (meshcat viewer with
    an animation; no network needed to open it).

    Call :meth:`capture` whenever a frame is wanted (each action step, or every k substeps), then
    :meth:`save`. Options: ``color_by`` ("depth": bead height, or "speed": bead speed),
    ``color_range`` ((lo, hi) in m or m/s; default 0 to the bed top, or 0 to the gripper's travel
    speed), ``cmap`` (a matplotlib colour map name), ``max_beads`` (a fixed random subset drawn),
    ``max_frames`` (evenly spaced frames kept at save, first and last included), ``fps`` (frames a
    second of playback), ``section`` (m: beads with y above it are not drawn), ``forces`` (tactile
    net-force arrows), ``force_scale_m_per_n`` (arrow length per newton, m/N), ``camera_direction``
    (from the bed's centre towards the camera; the distance is chosen to frame the bed).
    """

    def __init__(self, scene, env: int = 0, max_frames: int | None = None, fps: float = 5.0, **options):
        unknown = set(options) - set(_DEFAULTS)
        if unknown:
            raise ConfigError(f"unknown Recorder options {sorted(unknown)}: allowed {sorted(_DEFAULTS)}")
        if max_frames is not None and (isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 1):
            raise ConfigError(f"max_frames = {max_frames!r} is out of range: allowed None or an integer >= 1")
        if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
            raise ConfigError(f"fps = {fps!r} is out of range: allowed a finite number > 0")
        self._painter = _Painter(scene, env, **{**_DEFAULTS, **options})
        self._scene_ref = scene  # meshes of the objects are read from it at save
        self.max_frames, self.fps = max_frames, float(fps)
        self.frames: list[_Frame] = []

    def __len__(self) -> int:
        """Frames captured."""
        return len(self.frames)

    @property
    def saved_frames(self) -> int:
        """Frames a save writes (all captured, or ``max_frames`` of them)."""
        return len(self._kept())

    def capture(self, scene) -> None:
        """Record the scene as it is now as the next frame."""
        self.frames.append(self._painter.frame(scene))

    def _kept(self) -> list[_Frame]:
        n = len(self.frames)
        if self.max_frames is None or n <= self.max_frames:
            return list(self.frames)
        return [self.frames[i] for i in np.unique(np.round(np.linspace(0, n - 1, self.max_frames)).astype(int))]

    def html(self) -> str:
        """The replay page: viewer, geometry of every frame, and an animation showing one at a time."""
        import meshcat
        from meshcat.animation import Animation

        frames = self._kept()
        if not frames:
            raise ConfigError("Recorder has no frames: call capture(scene) at least once before saving")
        p, n = self._painter, len(frames)
        vis = meshcat.Visualizer(window=_HtmlWindow())
        names = list(dict.fromkeys(f.object_name for f in frames if f.object_name is not None))
        p.draw_static(vis, self._scene_ref, names)
        p.place(vis, frames[-1], names)  # what shows before (or without) the animation: the last frame
        anim = Animation(default_framerate=self.fps)
        for k, f in enumerate(frames):
            cloud, placement = p.cloud(f)
            node = vis[f"geodem/frames/{k:05d}"]
            node["beads"].set_object(cloud)
            node["beads"].set_transform(placement)
            node.set_property("visible", k == n - 1)
            with anim.at_frame(vis, k) as a:
                for name in names if len(names) > 1 else ():
                    a[f"geodem/object/{name}"].set_property("visible", "boolean", name == f.object_name)
                if f.object_name is not None:
                    a[f"geodem/object/{f.object_name}"].set_transform(f.object_pose)
                for k2 in range(2 if f.fingers is not None else 0):
                    a[f"geodem/finger/{k2}"].set_transform(f.fingers[k2])
                for k2 in range(2 if f.arrows is not None else 0):
                    m = f.arrows[k2]
                    scale = float(np.linalg.norm(m[:3, 0]))
                    a[f"geodem/force/{k2}"].set_transform(_matrix(m[:3, :3] / scale, m[:3, 3]))
                    a[f"geodem/force/{k2}"].set_property("scale", "vector3", [scale] * 3)
            # frame k's cloud is visible from its key time to the next one's, hidden otherwise
            for t in sorted({0, k, min(k + 1, n - 1), n - 1}):
                with anim.at_frame(vis, t) as a:
                    a[f"geodem/frames/{k:05d}"].set_property("visible", "boolean", t == k)
        if n > 1:
            vis.window.send(_DiscreteAnimation(anim))
        return vis.static_html()

    def save(self, path) -> int:
        """Write the replay to ``path`` (.html); returns its size in bytes."""
        data = self.html().encode("utf-8")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        return len(data)


class _DiscreteAnimation:
    """meshcat's SetAnimation (played once) with every track stepping, not interpolating, between keys."""

    def __init__(self, animation):
        from meshcat.commands import SetAnimation

        self._cmd = SetAnimation(animation, play=True, repetitions=1)

    def lower(self):
        data = self._cmd.lower()
        for a in data["animations"]:
            for track in a["clip"]["tracks"]:
                track["interpolation"] = _DISCRETE
        return data


# --------------------------------------------------------------------------------------------------
def screenshot(html_path, png_path, size: tuple[int, int] = (800, 600), wait_ms: int = 3000, timeout_s: float = 120.0,
               chromium: str | None = None) -> Path:
    """Render ``html_path`` with headless Chromium (software WebGL) after ``wait_ms`` of page time
    and save a ``size`` (width, height in pixels) PNG at ``png_path``. Raises FileNotFoundError if
    no Chromium is installed (Debian: ``apt-get install chromium``)."""
    exe = chromium or shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if exe is None:
        raise FileNotFoundError("no chromium on PATH: install it (Debian: apt-get install chromium)")
    html_path, png_path = Path(html_path).resolve(), Path(png_path).resolve()
    with tempfile.TemporaryDirectory(prefix="geodem-chromium-") as profile:
        args = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
                f"--virtual-time-budget={int(wait_ms)}", f"--window-size={size[0]},{size[1]}",
                f"--screenshot={png_path}", html_path.as_uri()]
        out = subprocess.run(args, capture_output=True, text=True, timeout=timeout_s, env={**os.environ, "HOME": profile})
    if not png_path.exists():
        raise RuntimeError(f"chromium wrote no screenshot (exit {out.returncode}): {out.stderr[-2000:]}")
    return png_path
