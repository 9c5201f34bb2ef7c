"""Where a box becomes a model input: one rule for the build and for inference.

A box is ``x1 y1 x2 y2`` in pixels of its frame. On its way to the network it is

1. checked (:func:`check_box`): four numbers, finite once cast to float32 (the records' and
   the network's type), ``x1 <= x2`` and ``y1 <= y2``;
2. clipped to its frame and zeroed where the object is absent (:func:`frame_boxes`): what
   the records hold, and what :class:`gp_jax.infer.Predictor` makes of a user's boxes;
3. scaled with the frame to the network's input size
   (:func:`gp_jax.data.images.prepare_frame`, in the training pipeline and the Predictor).

A source with conventions of its own maps its boxes onto step 1's rule as it reads them
(an environment's reader may swap the corners of a collection's flipped boxes).
"""

from __future__ import annotations

import reprlib
from collections.abc import Sequence
from numbers import Real
from typing import Any

import numpy as np

#: The largest finite float32: a coordinate beyond it would be infinite in the records.
F32_MAX = float(np.finfo(np.float32).max)


class BoxError(ValueError):
    """A box that cannot be a model input; the message names it and says why."""


def check_box(box: Any, where: str) -> tuple[float, float, float, float]:
    """One box ``[x1, y1, x2, y2]`` -> its four floats, or BoxError naming ``where``.

    Accepted: a sequence of four real numbers (not bools, not strings), each of magnitude at
    most the largest float32, with ``x1 <= x2`` and ``y1 <= y2`` (empty boxes are boxes).
    """
    values = _numbers(box)
    if values is None:
        raise BoxError(
            f"{where}: expected a box [x1, y1, x2, y2] of 4 numbers, got {reprlib.repr(box)}"
        )
    try:
        x1, y1, x2, y2 = (float(v) for v in values)
    except OverflowError:  # an integer past any float
        x1 = y1 = x2 = y2 = float("inf")
    if not all(abs(v) <= F32_MAX for v in (x1, y1, x2, y2)):  # NaN fails too
        raise BoxError(
            f"{where}: box {_shown(values)} is not finite as float32 "
            f"(expected coordinates of magnitude <= {F32_MAX!r}, the largest float32)"
        )
    if x2 < x1 or y2 < y1:
        raise BoxError(
            f"{where}: box {_shown(values)} has x2 < x1 or y2 < y1 "
            "(expected [x1, y1, x2, y2] with x1 <= x2 and y1 <= y2)"
        )
    return x1, y1, x2, y2


def _numbers(box: Any) -> list[Any] | None:
    """The four numbers of a box given as a sequence or an array, None if it is not one."""
    if isinstance(box, str | bytes):
        return None
    if isinstance(box, Sequence):
        values = list(box)
    elif hasattr(box, "__array__"):
        arr = np.asarray(box)
        values = list(arr) if arr.ndim == 1 and arr.dtype.kind in "iuf" else None
    else:
        values = None
    if values is None or len(values) != 4:
        return None
    if all(type(v) is float or type(v) is int for v in values):  # JSON's numbers, quickly
        return values
    ok = all(isinstance(v, Real) and not isinstance(v, bool | np.bool_) for v in values)
    return values if ok else None


def _shown(values: Sequence[Any]) -> str:
    """A box for a message: its numbers as given (a huge integer abbreviated)."""
    out = []
    for v in values:
        s = repr(v.item() if isinstance(v, np.generic) else v)
        out.append(s if len(s) <= 40 else f"{s[:12]}...({len(s)} digits)")
    return "[" + ", ".join(out) + "]"


def clip_boxes(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """Boxes ``[..., 4]`` (x1 y1 x2 y2 pixels) clipped to the frame [0, width] x [0, height],
    as float32 (a box wholly outside becomes an empty box on the nearest edge)."""
    b = np.asarray(boxes, dtype=np.float32).copy()
    b[..., 0::2] = np.clip(b[..., 0::2], 0.0, float(width))
    b[..., 1::2] = np.clip(b[..., 1::2], 0.0, float(height))
    return b


def frame_boxes(boxes: np.ndarray, present: np.ndarray, width: int, height: int) -> np.ndarray:
    """The boxes a record holds for frames of ``width`` x ``height`` pixels: float32
    ``[..., O, 4]`` clipped to the frame, zero where the object is absent (``present [..., O]``
    false). The boxes must have passed :func:`check_box`."""
    present = np.asarray(present, bool)
    return np.where(present[..., None], clip_boxes(boxes, width, height), 0.0).astype(np.float32)
