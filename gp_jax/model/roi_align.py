"""RoIAlign as a pure JAX function with torchvision semantics.

torchvision's ``roi_align`` (``torchvision/csrc/ops/cpu/roi_align_kernel.cpp``) computes, for
every output bin, the average of bilinear samples of the feature map on a regular grid of
``grid_h x grid_w`` points inside the bin. Both the sample grid and bilinear interpolation are
tensor products of a y part and an x part, and so is the rule that zeroes samples outside
``[-1, H] x [-1, W]``. The whole operation is therefore separable:

    out[k, i, j, c] = sum_{y, x} Wy[k, i, y] * Wx[k, j, x] * features[y, x, c]

where ``Wy[k, i, :]`` is the average over the bin's y samples of the 1-D linear interpolation
weights onto the H rows (and likewise ``Wx``). We build these small interpolation matrices and
contract them with two matrix products: no gathers, exact gradients for free, and jit/vmap work
without special cases.

**Adaptive sampling under jit.** With ``sampling_ratio <= 0`` torchvision uses
``ceil(roi_h / out_h)`` samples per bin along y (and likewise x), which depends on the box. Shapes
must be static under jit, so each axis gets a static maximum sample count ``S`` and samples past the
box's own count are masked out. By default ``S = ceil(size / out) + 1`` for that axis, where
``size`` is the feature map's height (or width); this covers every box that lies within the image
(the usual case, the data pipeline clips boxes), and the result then equals torchvision exactly.
A box whose roi along an axis is longer than ``S * out`` feature cells (far past the image edge)
gets ``S`` samples per bin along that axis instead of ``ceil(roi / out)``: still an average of
bilinear samples over the bin, but not torchvision's value. Pass ``max_samples`` to raise the bound.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax import Array


def _pair(value: int | tuple[int, int], name: str) -> tuple[int, int]:
    if isinstance(value, int):
        value = (value, value)
    if len(value) != 2 or not all(isinstance(v, int) and v > 0 for v in value):
        raise ValueError(
            f"roi_align: {name} must be a positive int or a pair of them, got {value!r}"
        )
    return value[0], value[1]


def _axis_weights(
    start: Array, bin_size: Array, grid: Array, num_samples: int, out: int, size: int
) -> Array:
    """1-D averaged interpolation weights along one axis.

    Args:
      start: [K] roi start in feature coordinates.
      bin_size: [K] bin length in feature coordinates.
      grid: [K] int32 samples per bin (torchvision's ``roi_bin_grid``); samples with index
        ``>= grid`` are masked out.
      num_samples: static number of sample slots per bin (>= max of ``grid`` for exactness).
      out: number of output bins along this axis.
      size: feature map length along this axis.

    Returns:
      [K, out, size] weights: entry (k, i, r) is the mean over bin i's samples of the linear
      interpolation weight on feature row r (zero for samples outside [-1, size]).
    """
    dtype = start.dtype
    bins = jnp.arange(out, dtype=dtype)[None, :, None]
    samples = jnp.arange(num_samples, dtype=dtype)[None, None, :]
    g = grid.astype(dtype)[:, None, None]
    b = bin_size[:, None, None]
    # Same order of float operations as torchvision: start + i * bin + (s + .5) * bin / grid.
    pos = start[:, None, None] + bins * b + (samples + 0.5) * b / jnp.maximum(g, 1.0)
    inside = (samples < g) & (pos >= -1.0) & (pos <= size)
    p = jnp.maximum(pos, 0.0)
    low = jnp.floor(p).astype(jnp.int32)
    at_edge = low >= size - 1
    low = jnp.where(at_edge, size - 1, low)
    high = jnp.where(at_edge, size - 1, low + 1)
    p = jnp.where(at_edge, low.astype(dtype), p)
    frac = p - low.astype(dtype)
    rows = jnp.arange(size)
    weight = (rows == low[..., None]) * (1.0 - frac)[..., None] + (rows == high[..., None]) * frac[
        ..., None
    ]
    weight = weight * inside[..., None]
    # Average over this axis' samples; a zero count gives zero output as in torchvision.
    return weight.sum(axis=2) / jnp.maximum(g, 1.0)


def default_max_samples(
    feature_hw: tuple[int, int], output_size: int | tuple[int, int]
) -> tuple[int, int]:
    """Static per-axis sample bound used for adaptive sampling: ``ceil(size / out) + 1``."""
    out_h, out_w = _pair(output_size, "output_size")
    return math.ceil(feature_hw[0] / out_h) + 1, math.ceil(feature_hw[1] / out_w) + 1


def roi_align(
    features: Array,
    boxes: Array,
    output_size: int | tuple[int, int],
    spatial_scale: float,
    sampling_ratio: int = -1,
    aligned: bool = False,
    max_samples: int | tuple[int, int] | None = None,
) -> Array:
    """RoIAlign of one feature map (torchvision semantics, channels last).

    Args:
      features: [H, W, Cf] feature map.
      boxes: [K, 4] float boxes x1, y1, x2, y2 in input (image) coordinates.
      output_size: out or (out_h, out_w) bins.
      spatial_scale: feature coordinates per image coordinate (e.g. feature H / image H).
      sampling_ratio: samples per bin along each axis; <= 0 means adaptive ``ceil(roi / out)``.
      aligned: if True, shift boxes by -0.5 feature pixels (pixel-centre alignment) and allow
        rois smaller than one cell; if False, rois are at least 1x1 feature cells.
      max_samples: static per-axis bound on adaptive samples (see module docstring); ignored when
        ``sampling_ratio > 0``.

    Returns:
      [K, out_h, out_w, Cf] pooled features, in ``features``' dtype.
    """
    if features.ndim != 3:
        raise ValueError(f"roi_align: features must be [H, W, Cf], got shape {features.shape}")
    if boxes.ndim != 2 or boxes.shape[-1] != 4:
        raise ValueError(f"roi_align: boxes must be [K, 4] (x1, y1, x2, y2), got {boxes.shape}")
    out_h, out_w = _pair(output_size, "output_size")
    height, width = features.shape[0], features.shape[1]
    dtype = jnp.promote_types(features.dtype, jnp.float32)
    boxes = boxes.astype(dtype)

    offset = 0.5 if aligned else 0.0
    x1 = boxes[:, 0] * spatial_scale - offset
    y1 = boxes[:, 1] * spatial_scale - offset
    roi_w = boxes[:, 2] * spatial_scale - offset - x1
    roi_h = boxes[:, 3] * spatial_scale - offset - y1
    if not aligned:
        roi_w = jnp.maximum(roi_w, 1.0)
        roi_h = jnp.maximum(roi_h, 1.0)
    bin_h = roi_h / out_h
    bin_w = roi_w / out_w

    if sampling_ratio > 0:
        s_h = s_w = int(sampling_ratio)
        grid_h = jnp.full(boxes.shape[:1], s_h, jnp.int32)
        grid_w = jnp.full(boxes.shape[:1], s_w, jnp.int32)
    else:
        if max_samples is None:
            s_h, s_w = default_max_samples((height, width), (out_h, out_w))
        else:
            s_h, s_w = _pair(max_samples, "max_samples")
        # Negative rois (aligned, x2 < x1) have no samples: torchvision's loops do not run.
        grid_h = jnp.clip(jnp.ceil(roi_h / out_h), 0, s_h).astype(jnp.int32)
        grid_w = jnp.clip(jnp.ceil(roi_w / out_w), 0, s_w).astype(jnp.int32)

    wy = _axis_weights(y1, bin_h, grid_h, s_h, out_h, height)  # [K, out_h, H]
    wx = _axis_weights(x1, bin_w, grid_w, s_w, out_w, width)  # [K, out_w, W]
    feats = features.astype(dtype)
    # Full float32 products (no TF32/bf16 passes on accelerators): RoIAlign is a small share of
    # the model's work, and its values should not depend on the device.
    hi = jax.lax.Precision.HIGHEST
    # Contract the longer spatial axis first (fewer multiply-adds in the second product).
    if width >= height:
        tmp = jnp.einsum("kjx,yxc->kjyc", wx, feats, precision=hi)  # [K, out_w, H, Cf]
        out = jnp.einsum("kiy,kjyc->kijc", wy, tmp, precision=hi)
    else:
        tmp = jnp.einsum("kiy,yxc->kixc", wy, feats, precision=hi)  # [K, out_h, W, Cf]
        out = jnp.einsum("kjx,kixc->kijc", wx, tmp, precision=hi)
    return out.astype(features.dtype)
