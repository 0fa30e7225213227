"""Decoding the MP4s the renders write, the way a viewer would: imageio-ffmpeg's own ffmpeg; and the frame
test, which judges a decoded frame by its pixels alone (the overlays' boxes come from the frame size).

Colour classes (levels 0-255 of the decoded RGB; H.264's 4:2:0 chroma blurs a saturated line's colour into
its neighbours, so each class asks for a lead of one channel group over the rest, not an exact colour):

* robot blue (the MuJoCo robot and its trails): blue leads red and green by > 50. Measured on the main
  job's videos: the robot's darkest lit face leads by 95, the floor and grid by 0-6.
* rigid orange: red leads blue by > 120 and green by > 50 (the colour is 255, 140, 0).
* paper green: green leads red and blue by > 50 (13, 204, 38).
* reference magenta: red and blue lead green by > 50 (204, 26, 179).
* Drake dark grey: every channel below 100 and within 30 of the others (38, 38, 38). A neutral dark lives in
  the full-resolution luma, which 4:2:0 does not blur; no blend of the light floor with the other colours is
  that dark and grey (the robot's darkest blue face: max 61, spread 54 in fig9's real-physics video).

No other colour of a frame comes near these: the floor and grid lead by 0-6, the robot's blue and the
rigid orange lead the other way, and a blur of the two (their mean, 140, 108, 128) leads by none.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["read_video", "CLASSES", "colour_mask", "FrameReport", "frame_report", "TRAIL_MIN_PX"]


def read_video(path: str | Path) -> tuple[dict, list[np.ndarray]]:
    """(ffmpeg's metadata of the file: size, fps, duration; every frame, (height, width, 3) uint8 RGB)."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = gen.__next__()
    w, h = meta["size"]
    frames = [np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in gen]
    return meta, frames


CLASSES = ("robot", "rigid", "paper", "reference", "drake")


def colour_mask(img: np.ndarray, cls: str) -> np.ndarray:
    """(h, w) pixels of ``img`` in colour class ``cls`` (see the module doc)."""
    r, g, b = (img[..., k].astype(np.int16) for k in range(3))
    if cls == "robot":
        return b - np.maximum(r, g) > 50
    if cls == "rigid":
        return (r - b > 120) & (r - g > 50)
    if cls == "paper":
        return g - np.maximum(r, b) > 50
    if cls == "reference":
        return np.minimum(r, b) - g > 50
    if cls == "drake":
        hi, lo = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
        return (hi < 100) & (hi - lo < 30)
    raise ValueError(f"colour class {cls!r}; known: {', '.join(CLASSES)}")


#: a trail colour counts as present with at least this many pixels of its class in the main view, off the
#: robot and the ghosts' outlines around it. Nothing else makes them: in frames where every trail still
#: lies under the robot each class counts 0 (fig9's fast run, frames 170-190); a 4-pixel dashed trail
#: leaving the robot counts 40-60 in its first frames and hundreds after
TRAIL_MIN_PX = 20
#: how far around the robot's silhouette a ghost's outline may reach [pixels] (its halo is at most 5)
OUTLINE_PX = 12


@dataclass(frozen=True)
class FrameReport:
    """What the frame test measures in one frame.

    Attributes:
        robot_span: rows the MuJoCo robot (its blue blob, trails removed) spans, as a fraction of the height.
        uncovered: fraction of the robot's silhouette (the blob with its holes filled) still robot blue.
        covered: fraction of it in a ghost's colour.
        trail_px: class -> pixels of that colour in the main view off the robot and its ghosts' outlines.
    """

    robot_span: float
    uncovered: float
    covered: float
    trail_px: dict


def frame_report(img: np.ndarray, boxes: list, ghosts: tuple[str, ...]) -> FrameReport:
    """Measure one decoded frame; ``boxes``: the overlays (render.video_layout), left out of the main view;
    ``ghosts``: the colour classes of the ghosts (and their trails) the video has."""
    from scipy import ndimage

    h, w = img.shape[:2]
    view = np.ones((h, w), bool)
    for b in boxes:
        view[b.v0:b.v1, b.u0:b.u1] = False
    blue = colour_mask(img, "robot") & view
    # the robot is a blob; its trails are lines at most 7 px wide, which an opening by 9 x 9 removes
    blob = ndimage.binary_opening(blue, structure=np.ones((9, 9), bool))
    lab, n = ndimage.label(blob)
    if n == 0:
        return FrameReport(0.0, 0.0, 0.0, {})
    sizes = ndimage.sum(blob, lab, range(1, n + 1))
    robot = lab == 1 + int(np.argmax(sizes))
    rows = np.flatnonzero(robot.any(axis=1))
    area = ndimage.binary_fill_holes(ndimage.binary_closing(robot, structure=np.ones((5, 5), bool)))
    ghost_px = np.zeros((h, w), bool)
    for g in ghosts:
        ghost_px |= colour_mask(img, g)
    near = ndimage.binary_dilation(area, iterations=OUTLINE_PX)
    trail = {c: int(np.count_nonzero(colour_mask(img, c) & view & ~near)) for c in ("robot",) + tuple(ghosts)}
    return FrameReport((rows[-1] - rows[0] + 1) / h, float(np.mean(blue[area])), float(np.mean(ghost_px[area])),
                       trail)
