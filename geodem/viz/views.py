"""The live meshcat view and the HTML replay recorder of one env of a scene."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .draw import DEFAULTS, Frame, Painter, matrix
from .page import DiscreteAnimation, HtmlWindow

__all__ = ["LiveView", "Recorder"]


class LiveView:
    """Env ``env`` of a scene in a live meshcat viewer.

    Starts meshcat's server (``meshcat.Visualizer()``, which prints the URL; also :attr:`url`) and
    never opens a browser. :meth:`update` redraws from the scene; :meth:`close` ends the server
    process (meshcat 0.3.2's own ``close()`` does not). Options as :class:`Recorder`.
    """

    def __init__(self, scene, env: int = 0, **options):
        import meshcat

        unknown = set(options) - set(DEFAULTS)
        if unknown:
            raise ConfigError(f"unknown LiveView options {sorted(unknown)}: allowed {sorted(DEFAULTS)}")
        self._painter = Painter(scene, env, **{**DEFAULTS, **options})
        self.vis = meshcat.Visualizer()
        self._proc = self.vis.window.server_proc
        self._objects: list[str] = []
        self._painter.draw_static(self.vis)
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
            p.draw_objects(self.vis, {f.object_name: scene.shape(f.object_name).mesh})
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
        unknown = set(options) - set(DEFAULTS)
        if unknown:
            raise ConfigError(f"unknown Recorder options {sorted(unknown)}: allowed {sorted(DEFAULTS)}")
        if max_frames is not None and (isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer))
                                       or max_frames < 1):
            raise ConfigError(f"max_frames = {max_frames!r} is out of range: allowed None or an integer >= 1")
        if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
            raise ConfigError(f"fps = {fps!r} is out of range: allowed a finite number > 0")
        self._painter = Painter(scene, env, **{**DEFAULTS, **options})
        self.max_frames, self.fps = max_frames, float(fps)
        self.frames: list[Frame] = []
        self._meshes: dict = {}  # object name -> body-frame mesh, of the objects seen

    def __len__(self) -> int:
        """Frames captured."""
        return len(self.frames)

    @property
    def saved_frames(self) -> int:
        """Frames a save writes (all captured, or ``max_frames`` of them)."""
        return len(self._kept())

    def capture(self, scene) -> None:
        """Record the scene as it is now as the next frame."""
        f = self._painter.frame(scene)
        if f.object_name is not None and f.object_name not in self._meshes:
            self._meshes[f.object_name] = scene.shape(f.object_name).mesh
        self.frames.append(f)

    def _kept(self) -> list[Frame]:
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
        vis = meshcat.Visualizer(window=HtmlWindow(fps=self.fps))
        names = list(dict.fromkeys(f.object_name for f in frames if f.object_name is not None))
        p.draw_static(vis)
        p.draw_objects(vis, {name: self._meshes[name] for name in names})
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
                    scale = np.linalg.norm(m[:3, :3], axis=0)  # per axis: the rotation's columns are unit
                    a[f"geodem/force/{k2}"].set_transform(matrix(m[:3, :3] / scale, m[:3, 3]))
                    a[f"geodem/force/{k2}"].set_property("scale", "vector3", [float(v) for v in scale])
            # frame k's cloud is visible from its key time to the next one's, hidden otherwise
            for t in sorted({0, k, min(k + 1, n - 1), n - 1}):
                with anim.at_frame(vis, t) as a:
                    a[f"geodem/frames/{k:05d}"].set_property("visible", "boolean", t == k)
        if n > 1:
            vis.window.send(DiscreteAnimation(anim))
        return vis.static_html()

    def save(self, path) -> int:
        """Write the replay to ``path`` (.html); returns its size in bytes."""
        data = self.html().encode("utf-8")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        return len(data)
