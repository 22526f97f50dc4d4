"""Pictures that move: a run or a train of sheets through the nips, as a GIF or an MP4.

* :mod:`~sheetsteer.viz.track`: what an animation shows, read from a run
  (:func:`track_of_result`), from the folder ``simulate --out`` wrote
  (:func:`track_of_folder`) or from sheets of a train, simulated again
  (:func:`track_of_train`);
* :mod:`~sheetsteer.viz.frames`: the geometry of one frame (the sheet's outline, the
  wheels at their steering angles, the edge sensors and their readings), plain numbers;
* :mod:`~sheetsteer.viz.movie`: the frames drawn by Matplotlib and written by its
  animation writers (Pillow for ``.gif``, FFmpeg for ``.mp4``), atomically.

The figures read results only; they never reach back into the numerics, except to run
a train's sheets again with the library's own functions.
"""

from __future__ import annotations

from sheetsteer.viz.frames import Frame, frame_at, frame_times, sheet_corners, wheel_segment
from sheetsteer.viz.movie import MOVIE_SUFFIXES, check_movie_path, frame_figure, write_movie
from sheetsteer.viz.track import (
    SheetSpan,
    Track,
    track_of_folder,
    track_of_result,
    track_of_train,
)

__all__ = ["MOVIE_SUFFIXES", "Frame", "SheetSpan", "Track", "check_movie_path", "frame_at",
           "frame_figure", "frame_times", "sheet_corners", "track_of_folder", "track_of_result",
           "track_of_train", "wheel_segment", "write_movie"]
