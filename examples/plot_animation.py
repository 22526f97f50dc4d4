"""
A picture that moves
====================

A sheet registered on the fly at 500 mm/s with edge sensing, drawn as
``sheetsteer animate`` draws it: the outline through the nips, the wheels at their
steering angles, the edge sensors and their readings (filled: a reading on that sample),
the observer's estimate (dashed), the feeder and the transfer nip. Here one frame, in
the middle of the correction; :func:`sheetsteer.viz.write_movie` writes them all as a
GIF (or an MP4 with ffmpeg).
"""

import tempfile
from pathlib import Path

from PIL import Image

from sheetsteer import on_the_fly_scenario, simulate
from sheetsteer.viz import frame_figure, track_of_result, write_movie

sc = on_the_fly_scenario(500.0, y0_mm=5.0, phi0_deg=2.0, control_rate_hz=2000.0,
                         sensing="edges", t_end_s=0.2)
track = track_of_result(simulate(sc))

# %%
# The frame at t = 40 ms: q1 steers both wheels, two sensors read the edges.
frame_figure(track, 0.04)

# %%
# Six frames of the movie, 40 ms of the run per frame, as a GIF read back by Pillow.
with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) / "fly.gif"
    n = write_movie(track, out, fps=10, speed=0.4, frames=6, dpi=40)
    with Image.open(out) as im:
        print(f"{out.name}: {im.n_frames} frames of {im.size[0]} x {im.size[1]} pixels")
