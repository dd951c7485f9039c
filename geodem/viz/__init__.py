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

The page opens with the camera framing the container and bed; ``page.html#frame=K`` opens a replay
paused at frame K. Beads are stored as 16-bit positions and 8-bit colours: 9 bytes a bead a frame,
12 base64 characters; with ≈2 kB of animation keys a frame of 4000 beads is ≈50 kB, on top of
0.85 MB for the viewer and 0.04 MB for the meshes. ``max_beads`` draws a fixed random subset,
``max_frames`` keeps that many evenly spaced frames of those captured.
"""

from .draw import bead_colors
from .page import screenshot, viewer_html
from .views import LiveView, Recorder

__all__ = ["LiveView", "Recorder", "bead_colors", "viewer_html", "screenshot"]
