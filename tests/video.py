"""Decoding the MP4s the renders write, the way a viewer would: imageio-ffmpeg's own ffmpeg."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["read_video"]


def read_video(path: str | Path) -> tuple[dict, list[np.ndarray]]:
    """(ffmpeg's metadata of the file: size, fps, duration; every frame, (height, width, 3) uint8 RGB)."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = gen.__next__()
    w, h = meta["size"]
    frames = [np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in gen]
    return meta, frames
