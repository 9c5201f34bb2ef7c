"""Host-side image operations: JPEG coding, resizing with boxes, padding (boxes are clipped
to their frame before, `gp_jax.data.boxes`)."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image


def encode_jpeg(image: np.ndarray, quality: int = 90) -> bytes:
    """uint8 [h, w, 3] -> JPEG bytes."""
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[-1] != 3:
        raise ValueError(f"encode_jpeg expects uint8 [h, w, 3], got {image.dtype} {image.shape}")
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def decode_jpeg(data: bytes) -> np.ndarray:
    """JPEG bytes -> uint8 [h, w, 3]."""
    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGB"), dtype=np.uint8)


def fit_scale(h: int, w: int, target_height: int | None, max_height: int, max_width: int) -> float:
    """Scale that resizes an [h, w] image to `target_height` (if given) and into the pad size.

    An image that would still be larger than (max_height, max_width) is shrunk further so
    that nothing is cropped (boxes stay inside the image).
    """
    s = 1.0 if target_height is None else target_height / h
    s = min(s, max_height / h, max_width / w)
    return float(s)


def resize_and_pad(
    image: np.ndarray,
    boxes: np.ndarray,
    height: int,
    width: int,
    target_height: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Resizes (bilinear) and zero-pads an image to [height, width, 3], scaling its boxes.

    Args:
      image: uint8 [h, w, 3].
      boxes: float32 [O, 4], x1 y1 x2 y2 in pixels of `image`.
      height, width: the static output size (padding at the bottom and right).
      target_height: resize to this height first (keeping the aspect ratio), if given.
    Returns:
      uint8 [height, width, 3] and float32 [O, 4] in pixels of the output.
    """
    h, w = image.shape[:2]
    s = fit_scale(h, w, target_height, height, width)
    if s != 1.0:
        nh, nw = max(1, round(h * s)), max(1, round(w * s))
        image = np.asarray(Image.fromarray(image).resize((nw, nh), Image.BILINEAR))
        sx, sy = nw / w, nh / h
        boxes = np.asarray(boxes, np.float32) * np.array([sx, sy, sx, sy], np.float32)
    out = np.zeros((height, width, 3), np.uint8)
    out[: image.shape[0], : image.shape[1]] = image
    return out, np.asarray(boxes, np.float32)


def prepare_frame(
    image: np.ndarray,
    boxes: np.ndarray,
    present: np.ndarray,
    height: int,
    width: int,
    target_height: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A frame as the network sees it, in training and in inference alike: resized and
    padded (`resize_and_pad`), the boxes scaled with it and zero where the object is absent.

    Args:
      image: uint8 [h, w, 3]; boxes: float32 [O, 4] pixels of `image`; present: bool [O].
      height, width, target_height: as in `resize_and_pad`.
    Returns:
      uint8 [height, width, 3] and float32 [O, 4].
    """
    image, boxes = resize_and_pad(image, boxes, height, width, target_height)
    present = np.asarray(present, bool)
    return image, np.where(present[:, None], boxes, 0.0).astype(np.float32)
