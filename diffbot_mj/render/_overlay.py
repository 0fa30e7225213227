"""What Pillow draws over a frame: a still's legend, scale bar, clock and title (:func:`annotate`,
:func:`text_patch`), and a video's overlays (:func:`video_layout`: where they are; :class:`VideoLegend`:
each robot's trail sample and label; :class:`OverviewInset`: the whole path from above)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ._scene import TRACK_COLUMNS, Actor, Projector


__all__ = ["nice_length", "Box", "Overlay", "annotate", "text_patch", "video_layout", "video_font_px",
           "SUPERSAMPLE", "OverviewInset", "VideoLegend"]

#: supersampling of what Pillow draws in a video (the floor, its grid, the trails, the inset and the
#: legend), then box-filtered down: anti-aliased lines
SUPERSAMPLE = 2


def _font(size: int):

    return ImageFont.load_default(size=size)


def nice_length(target: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``target`` [m] (a scale bar's length).

    Args:
        target: the longest the bar may be [m], > 0.

    Returns:
        The bar's length [m].

    Raises:
        ValueError: ``target`` is not > 0.
    """
    if not target > 0:
        raise ValueError(f"nice_length: target is {target}; must be > 0")
    k = math.floor(math.log10(target))
    return max(m * 10.0 ** k for m in (1, 2, 5) if m * 10.0 ** k <= target * (1 + 1e-12))


def _fmt_m(x: float) -> str:
    return f"{x * 100:g} cm" if x < 1 else f"{x:g} m"


@dataclass(frozen=True)
class Box:
    """A pixel rectangle drawn over a frame: columns [u0, u1), rows [v0, v1).

    Attributes:
        u0: the first column [px].
        v0: the first row [px].
        u1: one past the last column [px].
        v1: one past the last row [px].
    """

    u0: int
    v0: int
    u1: int
    v1: int

    def contains(self, uv: np.ndarray) -> np.ndarray:
        """(n,) whether pixels (n, 2) lie inside."""
        uv = np.atleast_2d(uv)
        return (uv[:, 0] >= self.u0) & (uv[:, 0] < self.u1) & (uv[:, 1] >= self.v0) & (uv[:, 1] < self.v1)


@dataclass(frozen=True)
class Overlay:
    """What :func:`annotate` drew, and where (tests check the frame outside these boxes).

    Attributes:
        boxes: the boxes drawn (legend and scale bar, clock and title).
        scale_m: the scale bar's length [m]; None: no scale bar.
        scale_px: and in pixels; None: no scale bar.
    """

    boxes: tuple[Box, ...] = ()
    scale_m: float | None = None       # the scale bar's length [m]
    scale_px: float | None = None      # and in pixels


def _legend_size(legend, font, pad, swatch) -> tuple[int, int]:
    w = max(int(font.getlength(label)) for label, _ in legend) + swatch + 3 * pad
    h = len(legend) * (swatch + pad) + pad
    return w, h


def annotate(img: np.ndarray, proj: Projector | None, legend: list[tuple[str, tuple]], *,
             scale_bar: bool = False, clock: str | None = None, title: str | None = None,
             avoid: np.ndarray | None = None, font_px: int | None = None) -> tuple[np.ndarray, Overlay]:
    """Draw a legend, optionally a scale bar (orthographic frames only), a clock and a title.

    Args:
        img: (h, w, 3) uint8 frame.
        proj: the frame's projector (for the scale bar and ``avoid``).
        legend: (label, rgba) entries, one colour swatch each.
        scale_bar: draw a scale bar under the legend (needs an orthographic ``proj``).
        clock: the clock's text, top left under the title; None: no clock.
        title: the title's text, top left; None: no title.
        avoid: (n, 2) pixels the legend and scale bar should not cover (the traces):
            they go into the image corner holding the fewest.
        font_px: the font size [pixels]; None: ``max(12, h // 40)``.

    Returns:
        the annotated (h, w, 3) uint8 frame and an :class:`Overlay` saying where the boxes are.

    Raises:
        ValueError: a scale bar without an orthographic frame's projector.
    """

    h, w = img.shape[:2]
    fs = font_px or max(12, h // 40)
    font = _font(fs)
    pad, sw = fs // 2, fs
    im = Image.fromarray(img)
    dr = ImageDraw.Draw(im, "RGBA")
    boxes = []
    lw, lh = _legend_size(legend, font, pad, sw) if legend else (0, 0)
    bar_m = bar_px = None
    if scale_bar:
        if proj is None or not proj.orthographic:
            raise ValueError("annotate: a scale bar needs an orthographic frame's projector")
        mpp = proj.metres_per_pixel()
        bar_m = nice_length(0.25 * w * mpp)
        bar_px = bar_m / mpp
        lw = max(lw, int(bar_px) + 2 * pad)
        lh += fs + 3 * pad
    corners = {"bl": (pad, h - pad - lh), "br": (w - pad - lw, h - pad - lh), "tl": (pad, pad),
               "tr": (w - pad - lw, pad)}
    if clock is not None or title is not None:
        corners.pop("tl")               # the clock and title live there
    if avoid is not None and len(avoid):
        counts = {k: int(Box(u, v, u + lw, v + lh).contains(avoid).sum()) for k, (u, v) in corners.items()}
        where = min(counts, key=lambda k: (counts[k], list(corners).index(k)))
    else:
        where = next(iter(corners))
    if legend or scale_bar:
        u, v = corners[where]
        box = Box(u, v, u + lw, v + lh)
        boxes.append(box)
        dr.rectangle([box.u0, box.v0, box.u1 - 1, box.v1 - 1], fill=(255, 255, 255, 255), outline=(60, 60, 60, 255))
        y = v + pad
        for label, rgba in legend:
            c = tuple(int(round(255 * x)) for x in rgba[:3])
            dr.rectangle([u + pad, y, u + pad + sw - 1, y + sw - 1], fill=c + (255,))
            dr.text((u + 2 * pad + sw, y + sw // 2), label, fill=(0, 0, 0, 255), font=font, anchor="lm")
            y += sw + pad
        if scale_bar:
            yb = y + pad
            dr.rectangle([u + pad, yb, u + pad + bar_px, yb + max(3, fs // 4)], fill=(0, 0, 0, 255))
            dr.text((u + pad, yb + max(3, fs // 4) + pad // 2), _fmt_m(bar_m), fill=(0, 0, 0, 255), font=font)
    out = np.asarray(im).copy()
    if clock is not None or title is not None:
        patch = text_patch([s for s in (title, clock) if s is not None], fs)
        box = Box(pad, pad, pad + patch.shape[1], pad + patch.shape[0])
        boxes.append(box)
        out[box.v0:box.v1, box.u0:box.u1] = patch
    return out, Overlay(tuple(boxes), bar_m, bar_px)


def text_patch(lines: list[str], font_px: int, width: int | None = None) -> np.ndarray:
    """(h, w, 3) uint8 white box with a grey border holding ``lines`` of black text (the clock and title).

    Args:
        lines: the text, one entry a line.
        font_px: the font size [pixels].
        width: fixes the box's width [pixels] (a clock's box keeps its size while the digits change); None: the
            longest line's.

    Returns:
        The (h, w, 3) uint8 box.
    """

    font = _font(font_px)
    pad = font_px // 2
    tw = width or max(int(font.getlength(s)) for s in lines) + 2 * pad
    th = len(lines) * (font_px + pad) + pad
    im = Image.new("RGB", (tw, th), (255, 255, 255))
    dr = ImageDraw.Draw(im)
    dr.rectangle([0, 0, tw - 1, th - 1], outline=(60, 60, 60))
    for i, s in enumerate(lines):
        dr.text((pad, pad + i * (font_px + pad)), s, fill=(0, 0, 0), font=font, anchor="lt")
    return np.asarray(im)


def video_layout(width: int, height: int) -> dict[str, Box]:
    """Where a video's overlays are, from its size alone (a test of a decoded file needs nothing else).

    ``title`` (title and clock, top left), ``inset`` (the overview of the whole path, top right) and
    ``legend`` (bottom left).

    Args:
        width: the video's width [px].
        height: the video's height [px].

    Returns:
        "title", "inset" and "legend" -> its box.
    """
    fs = video_font_px(height)
    pad = fs // 2
    side = int(0.40 * height)
    title_h = 2 * (fs + pad) + pad
    legend_h = 3 * (fs + pad) + pad
    return {"title": Box(pad, pad, int(0.52 * width), pad + title_h),
            "inset": Box(width - pad - side, pad, width - pad, pad + side),
            "legend": Box(pad, height - pad - legend_h, int(0.60 * width), height - pad)}


def video_font_px(height: int) -> int:
    """The font size [pixels] of a video ``height`` pixels tall (its title, clock, legend and inset).

    Args:
        height: the video's height [px].

    Returns:
        The font size [px], at least 11.
    """
    return max(11, height // 40)


class OverviewInset:
    """The overview: every actor's path of B from above.

    The whole MuJoCo path faint, each actor's travelled part in its colour and style, the robots now, and the floor
    the main view shows.

    Args:
        box: where the inset goes in the frame (its size).
        actors: the robots shown, the MuJoCo robot first (its whole path is drawn faint).
        font_px: the font size [pixels].
        ss: the supersampling of the drawing made once (its frame marks are drawn at 1 x).
    """

    def __init__(self, box: Box, actors: list[Actor], font_px: int, ss: int = SUPERSAMPLE):

        self.box, self.ss = box, ss
        w, h = box.u1 - box.u0, box.v1 - box.v0
        pts = np.vstack([a.track.xy(k) for a in actors for k in "BLPK"])
        lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
        span = max(float(np.max(hi - lo)), 0.2) * 1.15
        self.scale = min(w, h - font_px * 2) / span            # inset pixels a metre
        self.centre = 0.5 * (lo + hi)
        self.w, self.h, self.top = w, h, font_px * 2
        self.paths = [(a, a.track.xy("B"), a.track.col("t")) for a in actors]
        base = Image.new("RGB", (w * ss, h * ss), (255, 255, 255))
        pen = ImageDraw.Draw(base)
        pen.rectangle([0, 0, w * ss - 1, h * ss - 1], outline=(60, 60, 60), width=ss)
        font = _font(font_px * ss)
        pen.text((ss * font_px // 2, ss * font_px // 3), "overview: the whole path of B", fill=(0, 0, 0), font=font)
        mj = self.paths[0][1]
        pen.line(self.uv(mj).ravel().tolist(), fill=(190, 200, 235), width=ss)
        bar = nice_length(0.3 * w / self.scale)
        y = (h - font_px // 2 - 4) * ss
        x = font_px // 2 * ss
        pen.rectangle([x, y, x + bar * self.scale * ss, y + 2 * ss], fill=(0, 0, 0))
        pen.text((x, y - ss * 2), _fmt_m(bar), fill=(0, 0, 0), font=_font(int(font_px * 0.8) * ss), anchor="lb")
        # drawn supersampled once; each frame's marks go onto the 1 x copy (a small map: 2 ms less a frame)
        self.base = base.reduce(ss)
        self.ss = 1

    def uv(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) world [m] -> inset canvas pixels (north up)."""
        u = (xy[:, 0] - self.centre[0]) * self.scale + 0.5 * self.w
        v = (self.top + 0.5 * (self.h - self.top)) - (xy[:, 1] - self.centre[1]) * self.scale
        return np.column_stack([u, v]) * self.ss

    def draw(self, t: float, rows: list[np.ndarray], view: np.ndarray) -> np.ndarray:
        """(h, w, 3) uint8 inset at time ``t`` [s]: each actor's path travelled so far and its robot at its
        :class:`~diffbot_mj.render._scene.Track` row of ``rows``, and ``view`` ((2, 2) world bounds [m]) outlined."""
        im = self.base.copy()
        pen = ImageDraw.Draw(im)
        ss = self.ss
        x0, y0 = view[0]
        x1, y1 = view[1]
        quad = self.uv(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]))
        pen.line(quad.ravel().tolist(), fill=(120, 120, 120), width=ss)
        iB = TRACK_COLUMNS.index("x_B")
        for k, ((a, xy, ts), row) in enumerate(zip(self.paths, rows)):
            n = int(np.searchsorted(ts, t, side="right"))
            pts = np.vstack([xy[:n], row[iB:iB + 2]])
            c = tuple(int(round(255 * x)) for x in a.rgba[:3])
            if len(pts) > 1:
                pen.line(self.uv(pts).ravel().tolist(), fill=c, width=max(1, 3 - k) * ss)
            u, v = self.uv(row[None, iB:iB + 2])[0]
            rad = (4 if not a.ghost else 3) * ss
            if a.ghost:
                pen.ellipse([u - rad, v - rad, u + rad, v + rad], outline=c, width=ss)
            else:
                pen.ellipse([u - rad, v - rad, u + rad, v + rad], fill=c)
        return np.asarray(im)


class VideoLegend:
    """The legend: per actor a sample of its trail (its colour, width and dashes) and its label, drawn once.

    Per frame only each ghost's distance from the robot (:meth:`draw`).

    Args:
        box: where the legend goes in the frame (its size).
        actors: the robots, one row each.
        font_px: the font size [pixels].
        ss: the supersampling of the drawing (box-filtered down once).
    """

    def __init__(self, box: Box, actors: list[Actor], font_px: int, ss: int = SUPERSAMPLE):

        w, h = box.u1 - box.u0, box.v1 - box.v0
        im = Image.new("RGB", (w * ss, h * ss), (255, 255, 255))
        pen = ImageDraw.Draw(im)
        pen.rectangle([0, 0, w * ss - 1, h * ss - 1], outline=(60, 60, 60), width=ss)
        font = _font(font_px * ss)
        pad = font_px // 2
        sw = 3 * font_px
        self.rows = []
        for i, a in enumerate(actors):
            y = pad + i * (font_px + pad) + font_px // 2
            c = tuple(int(round(255 * x)) for x in a.rgba[:3])
            x0, x1 = pad * ss, (pad + sw) * ss
            on, off = a.dash if a.dash is not None else (1.0, 0.0)
            k = sw * ss / 2.5 / (on + off)            # two and a half dash periods in the swatch
            x = x0
            while x < x1:
                pen.line([x, y * ss, min(x + on * k, x1), y * ss], fill=c, width=a.trail_px * ss)
                x += (on + off) * k
            pen.text(((2 * pad + sw) * ss, y * ss), a.label, fill=(0, 0, 0), font=font, anchor="lm")
            self.rows.append(y)
        self.x = 3 * pad + sw + max(int(_font(font_px).getlength(a.label)) for a in actors)
        self.base = im.reduce(ss)
        self.font = _font(font_px)

    def draw(self, readouts: list[str | None]) -> np.ndarray:
        """(h, w, 3) uint8 legend with each actor's ``readouts`` entry (None: nothing) after its label."""
        im = self.base.copy()
        pen = ImageDraw.Draw(im)
        for y, text in zip(self.rows, readouts):
            if text:
                pen.text((self.x, y), text, fill=(0, 0, 0), font=self.font, anchor="lm")
        return np.asarray(im)
