"""Decoding video frames with PyAV, only as far as needed.

WebM streams report 0 frames, so frames are counted by decoding; a file that ends before
the duration its container header announces is reported as truncated.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np


class VideoError(Exception):
    """A video file cannot be decoded (corrupt or truncated)."""


def read_frames(
    path: str | os.PathLike, indices: Iterable[int], tolerance: int = 2, through: int = -1
) -> tuple[dict[int, np.ndarray], int]:
    """Decodes the frames `indices` (0-based) of a video (or of a folder of frame images).

    Decoding stops after the largest requested index, or after frame `through` if that
    comes later (to learn whether the video has it). Returns the frames found,
    index -> uint8 [h, w, 3], and the number of frames decoded (a folder: its number of
    images). A request past the end of an intact video returns fewer frames; a video that
    ends more than `tolerance` frames before the duration in its header, or that fails to
    decode, raises `VideoError`.
    """
    if os.path.isdir(path):
        return _read_image_folder(path, indices)
    import av

    wanted = sorted(set(int(i) for i in indices))
    last = max(wanted[-1] if wanted else -1, int(through))
    if last < 0:
        return {}, 0
    want = set(wanted)
    out: dict[int, np.ndarray] = {}
    n = 0
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise VideoError(f"{path}: no video stream")
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            rate = float(stream.average_rate or stream.guessed_rate or 0)
            duration_s = (container.duration or 0) / 1e6
            for frame in container.decode(stream):
                if n in want:
                    out[n] = frame.to_ndarray(format="rgb24")
                n += 1
                if n > last:
                    return out, n
    except VideoError:
        raise
    except (av.FFmpegError, OSError, ValueError) as e:
        raise VideoError(f"{path}: decoding failed after {n} frames: {e}") from e
    announced = int(round(duration_s * rate))
    if rate > 0 and announced - n > tolerance:
        raise VideoError(f"{path}: truncated: decoded {n} frames, its header announces {announced}")
    return out, n


FRAME_SUFFIXES = (".jpg", ".jpeg", ".png")


def _read_image_folder(
    path: str | os.PathLike, indices: Iterable[int]
) -> tuple[dict[int, np.ndarray], int]:
    """A folder of frame images as a video: frame i is the i-th image file by name."""
    from PIL import Image, UnidentifiedImageError

    files = sorted(
        e.name for e in os.scandir(path) if e.is_file() and e.name.lower().endswith(FRAME_SUFFIXES)
    )
    out: dict[int, np.ndarray] = {}
    for i in sorted(set(int(i) for i in indices)):
        if i >= len(files):
            break
        f = os.path.join(path, files[i])
        try:
            with Image.open(f) as im:
                out[i] = np.asarray(im.convert("RGB"), np.uint8)
        except (UnidentifiedImageError, OSError) as e:
            raise VideoError(f"{f}: frame {i} is not a readable image ({e})") from e
    return out, len(files)


def write_webm(
    path: str | os.PathLike, frames: Iterable[np.ndarray], fps: int = 12, crf: int = 32
) -> None:
    """Encodes uint8 [h, w, 3] frames as a VP9 WebM (realtime settings: quick to write)."""
    import av

    frames = iter(frames)
    first = next(frames)
    h, w = first.shape[:2]
    with av.open(str(path), "w", format="webm") as container:
        stream = container.add_stream("libvpx-vp9", rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.options = {"deadline": "realtime", "cpu-used": "8", "crf": str(crf), "b:v": "0"}
        for img in (first, *frames):
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
