"""The replay page: meshcat's viewer inlined with the commands that draw the scene, and a headless
Chromium screenshot of a page."""

from __future__ import annotations

import base64
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["HtmlWindow", "DiscreteAnimation", "viewer_html", "screenshot"]

_DISCRETE = 2300  # THREE.InterpolateDiscrete: an object jumps with the point cloud of its frame


class HtmlWindow:
    """A meshcat window without a server: ``meshcat.Visualizer(window=HtmlWindow())`` keeps every
    command in order, and its ``static_html()`` returns them with the viewer as one page (``fps``:
    the animation's, for the page's ``#frame=K``)."""

    def __init__(self, fps: float | None = None):
        self.commands: list[bytes] = []
        self.fps = fps

    def send(self, command) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))

    def get_scene(self) -> str:
        return viewer_html(self.commands, fps=self.fps)


def viewer_html(commands=(), title: str = "geodem", fps: float | None = None) -> str:
    """A self-contained meshcat page (the viewer script inlined) that applies ``commands`` (packed
    meshcat commands, bytes) in order when it loads; with none, an empty viewer.

    A page with an animation opens paused at a moment given in its address: ``page.html#t=1.5``
    (seconds) or, with the animation's ``fps``, ``page.html#frame=7`` (frames count from 0)."""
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
(function (fps) {{  // page.html#frame=K or #t=SECONDS: open paused there
  const m = /(frame|t)=([0-9.]+)/.exec(location.hash), a = viewer.animator;
  if (!m || !a.actions.length || (m[1] === "frame" && !fps)) return;
  a.pause();
  a.seek(m[1] === "t" ? Number(m[2]) : (Number(m[2]) + 0.5) / fps);
}})({fps or 0});
</script>
</body>
</html>
"""



class DiscreteAnimation:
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


def screenshot(html_path, png_path, size: tuple[int, int] = (800, 600), wait_ms: int = 3000, fragment: str = "",
               timeout_s: float = 120.0, chromium: str | None = None) -> Path:
    """Render ``html_path`` with headless Chromium (software WebGL) after ``wait_ms`` of page time
    and save a ``size`` (width, height in pixels) PNG at ``png_path``; ``fragment`` is added to the
    address (``"frame=7"``: a replay paused at frame 7). Raises FileNotFoundError if no Chromium is
    installed (Debian: ``apt-get install chromium``)."""
    exe = chromium or shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if exe is None:
        raise FileNotFoundError("no chromium on PATH: install it (Debian: apt-get install chromium)")
    html_path, png_path = Path(html_path).resolve(), Path(png_path).resolve()
    png_path.unlink(missing_ok=True)
    url = html_path.as_uri() + (f"#{fragment}" if fragment else "")
    with tempfile.TemporaryDirectory(prefix="geodem-chromium-") as profile:
        args = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
                f"--virtual-time-budget={int(wait_ms)}", f"--window-size={size[0]},{size[1]}",
                f"--screenshot={png_path}", url]
        out = subprocess.run(args, capture_output=True, text=True, timeout=timeout_s,
                             env={**os.environ, "HOME": profile})
    if not png_path.exists():
        raise RuntimeError(f"chromium wrote no screenshot (exit {out.returncode}): {out.stderr[-2000:]}")
    return png_path
