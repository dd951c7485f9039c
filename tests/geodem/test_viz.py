"""geodem.viz: the replay page is self-contained and renders the scene in a real headless Chromium;
the live view's server process is ended by close()."""

import os
import re
import shutil
from html.parser import HTMLParser

import numpy as np
import pytest

import geodem
from geodem import ConfigError, viz
from geodem.config import GripperConfig, ObjectConfig


@pytest.fixture(scope="module")
def scene():
    """A few hundred beads around the inserted gripper with a cube ahead of the left finger."""
    cfg = geodem.SceneConfig(bed=geodem.BedConfig(count=300, gripper_inserted=True),
                             objects=ObjectConfig(shapes=("cube",)),
                             gripper=GripperConfig(enabled=True))
    s = geodem.Scene(cfg)
    s.step(200)
    return s


@pytest.fixture(scope="module")
def replay(scene, tmp_path_factory):
    """A two-frame replay (a 1 cm move between them) and its size."""
    rec = viz.Recorder(scene)
    rec.capture(scene)
    scene.step(scene.move_gripper(None, (0.01, 0.0, 0.0)))
    rec.capture(scene)
    path = tmp_path_factory.mktemp("viz") / "replay.html"
    return path, rec.save(path), rec


class _Loads(HTMLParser):
    """Every URL the page would fetch from its markup: src/href/data/poster/srcset and CSS url()/@import."""

    def __init__(self):
        super().__init__()
        self.urls, self._style = [], False

    def handle_starttag(self, tag, attrs):
        self._style = tag == "style"
        for key, value in attrs:
            if value and key in ("src", "href", "data", "poster", "srcset", "action", "background", "manifest"):
                self.urls.append(value)
            if value and key == "style":
                self.urls += re.findall(r"url\(\s*['\"]?([^'\")]+)", value)

    def handle_data(self, data):
        if self._style:
            self.urls += re.findall(r"url\(\s*['\"]?([^'\")]+)", data) + re.findall(r"@import\s+['\"]([^'\"]+)", data)

    def handle_endtag(self, tag):
        self._style = False


def test_replay_is_self_contained(replay):
    path, size, rec = replay
    html = path.read_text(encoding="utf-8")
    assert size == len(html.encode("utf-8")) and len(rec) == rec.saved_frames == 2
    parser = _Loads()
    parser.feed(html)
    remote = [u for u in parser.urls if re.match(r"\s*(https?:)?//", u, re.I)]
    assert remote == [], remote
    # the one script tag is inline, and the data travels base64-encoded inside the page
    assert re.findall(r"<script[^>]*\bsrc\s*=", html, re.I) == []
    assert "viewer.handle_command_bytearray" in html


def _chromium_or_skip():
    if shutil.which("chromium") is None:
        pytest.skip("chromium is not installed and could not be "
                    "(Debian: apt-get install chromium; .ci/run installs it)")


def test_chromium_renders_the_replay(replay, tmp_path):
    from PIL import Image

    _chromium_or_skip()
    path = replay[0]
    empty = tmp_path / "empty.html"
    empty.write_text(viz.viewer_html(), encoding="utf-8")  # meshcat's viewer with nothing in it
    shot = np.asarray(Image.open(viz.screenshot(path, tmp_path / "replay.png", size=(640, 480))).convert("RGB"),
                      dtype=int)
    base = np.asarray(Image.open(viz.screenshot(empty, tmp_path / "empty.png", size=(640, 480))).convert("RGB"),
                      dtype=int)
    assert shot.shape == base.shape == (480, 640, 3)
    differ = (np.abs(shot - base).sum(axis=2) > 60).mean()
    assert differ > 0.05, f"only {differ:.1%} of the pixels differ from an empty viewer"
    # the beads are drawn in saturated colours (turbo), not grey
    saturation = shot.max(axis=2) - shot.min(axis=2)
    assert (saturation > 100).mean() > 0.05


def _meshcat_servers() -> list[int]:
    """Pids of meshcat server processes whose parent is this process."""
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read()
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except OSError:
            continue
        if b"meshcat.servers.zmqserver" in cmd and ppid == os.getpid():
            pids.append(int(d))
    return pids


def test_live_view_starts_and_closes_its_server(scene, capsys):
    before = set(_meshcat_servers())
    view = viz.LiveView(scene, env=0, max_beads=100)
    try:
        pid = view._proc.pid
        assert view._proc.poll() is None and pid in _meshcat_servers()
        assert re.match(r"http://127\.0\.0\.1:\d+/static/", view.url)
        assert view.url in capsys.readouterr().out  # meshcat prints where to look; no browser is opened
        scene.step(100)
        view.update(scene)
    finally:
        proc = view._proc
        view.close()
    assert proc.returncode is not None and pid not in _meshcat_servers()
    assert set(_meshcat_servers()) == before
    view.close()  # a second close is harmless


def test_options_and_frames(scene):
    with pytest.raises(ConfigError, match="env"):
        viz.Recorder(scene, env=1)
    with pytest.raises(ConfigError, match="color_by"):
        viz.Recorder(scene, color_by="temperature")
    with pytest.raises(ConfigError, match="unknown"):
        viz.Recorder(scene, colour="depth")
    with pytest.raises(ConfigError, match="no frames"):
        viz.Recorder(scene).html()
    rec = viz.Recorder(scene, max_beads=50, max_frames=3, section=0.16, color_by="speed")
    for _ in range(7):
        rec.capture(scene)
    assert len(rec) == 7 and rec.saved_frames == 3
    rgb = rec.frames[0].rgb.astype(int)
    assert 0 < len(rgb) <= 50 and len(rgb) == len(rec.frames[0].q_pos)
    assert (rgb.max(axis=1) - rgb.min(axis=1) >= 30).all()  # saturated, never grey
    assert len(rec.html()) < 1.2e6


@pytest.mark.slow
def test_replay_episode_example(tmp_path):
    """examples/replay_episode.py on a small bed: a page with one frame per action step, and its figures
    (slow: ~10 s of simulation, plus ~35 s of Taichi compilation for its bed bank when not cached)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "replay_episode.py"
    spec = importlib.util.spec_from_file_location("replay_episode", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.run(tmp_path / "ep.html", beads=300, forward=2, max_frames=10, progress=False)
    steps = res["steps"]
    assert res["captured"] == 1 + sum(steps.values()) and res["frames"] == 10
    assert steps["swing"] == 6 and steps["lift"] == 15 and 1 <= steps["forward"] <= 2
    assert res["bytes"] == (tmp_path / "ep.html").stat().st_size and 0 < res["bytes_per_frame"] < 20_000
