"""roi_align against a loop-based NumPy reference written from torchvision's definition."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from gp_jax.model.roi_align import default_max_samples, roi_align

# Jitted once per static configuration (op-by-op execution is slow to dispatch).
jit_roi_align = jax.jit(
    roi_align,
    static_argnames=("output_size", "spatial_scale", "sampling_ratio", "aligned", "max_samples"),
)


def _bilinear(feat: np.ndarray, y: np.float32, x: np.float32) -> np.ndarray:
    """torchvision's bilinear_interpolate for one point, all channels (float32 arithmetic)."""
    height, width = feat.shape[:2]
    if y < -1.0 or y > height or x < -1.0 or x > width:
        return np.zeros(feat.shape[2], np.float32)
    y = max(y, np.float32(0.0))
    x = max(x, np.float32(0.0))
    y_low, x_low = int(y), int(x)
    if y_low >= height - 1:
        y_high = y_low = height - 1
        y = np.float32(y_low)
    else:
        y_high = y_low + 1
    if x_low >= width - 1:
        x_high = x_low = width - 1
        x = np.float32(x_low)
    else:
        x_high = x_low + 1
    ly, lx = np.float32(y - y_low), np.float32(x - x_low)
    hy, hx = np.float32(1.0 - ly), np.float32(1.0 - lx)
    return (
        hy * hx * feat[y_low, x_low]
        + hy * lx * feat[y_low, x_high]
        + ly * hx * feat[y_high, x_low]
        + ly * lx * feat[y_high, x_high]
    )


def reference_roi_align(
    feat: np.ndarray,
    boxes: np.ndarray,
    out: tuple[int, int],
    scale: float,
    sampling_ratio: int,
    aligned: bool,
) -> np.ndarray:
    """Straight transcription of torchvision's CPU roi_align forward, one sample at a time."""
    f32 = np.float32
    scale = f32(scale)
    offset = f32(0.5 if aligned else 0.0)
    out_h, out_w = out
    result = np.zeros((len(boxes), out_h, out_w, feat.shape[2]), np.float32)
    for k, box in enumerate(boxes.astype(np.float32)):
        start_w = f32(box[0] * scale - offset)
        start_h = f32(box[1] * scale - offset)
        end_w = f32(box[2] * scale - offset)
        end_h = f32(box[3] * scale - offset)
        roi_w, roi_h = f32(end_w - start_w), f32(end_h - start_h)
        if not aligned:
            roi_w, roi_h = max(roi_w, f32(1.0)), max(roi_h, f32(1.0))
        bin_h, bin_w = f32(roi_h / f32(out_h)), f32(roi_w / f32(out_w))
        grid_h = sampling_ratio if sampling_ratio > 0 else math.ceil(f32(roi_h / f32(out_h)))
        grid_w = sampling_ratio if sampling_ratio > 0 else math.ceil(f32(roi_w / f32(out_w)))
        count = max(grid_h * grid_w, 1)
        for ph in range(out_h):
            for pw in range(out_w):
                acc = np.zeros(feat.shape[2], np.float32)
                for iy in range(grid_h):
                    y = f32(start_h + f32(ph) * bin_h + f32(f32(iy + 0.5) * bin_h / f32(grid_h)))
                    for ix in range(grid_w):
                        x = f32(
                            start_w + f32(pw) * bin_w + f32(f32(ix + 0.5) * bin_w / f32(grid_w))
                        )
                        acc = acc + _bilinear(feat, y, x)
                result[k, ph, pw] = acc / f32(count)
    return result


H, W, CF = 9, 13, 3
IMG_H, IMG_W = 36, 52  # spatial scale 1/4

# Boxes in image coordinates: interior, whole image, borders, tiny (< 1 feature cell), zero size,
# partly and wholly past every edge, inverted (x2 < x1).
BOXES = np.array(
    [
        [5.3, 7.1, 30.2, 25.9],
        [0.0, 0.0, IMG_W, IMG_H],
        [0.0, 0.0, 8.0, 8.0],
        [IMG_W - 6.0, IMG_H - 5.0, IMG_W, IMG_H],
        [10.1, 10.3, 10.9, 11.2],
        [20.0, 20.0, 20.0, 20.0],
        [-6.0, -3.0, 14.0, 12.0],
        [40.0, 28.0, IMG_W + 9.0, IMG_H + 7.0],
        [-30.0, -20.0, -9.0, -6.0],
        [IMG_W + 5.0, 3.0, IMG_W + 20.0, 30.0],
        [18.0, 14.0, 11.0, 9.0],
        [0.2, 33.0, 51.7, 35.9],
    ],
    np.float32,
)

CASES = [
    (out, sampling_ratio, aligned)
    for out, ratios in [((7, 7), (-1, 2)), ((3, 5), (-1, 1))]
    for sampling_ratio in ratios
    for aligned in [False, True]
]


@pytest.fixture(scope="module")
def features() -> np.ndarray:
    return np.random.default_rng(0).normal(size=(H, W, CF)).astype(np.float32)


@pytest.mark.parametrize("out,sampling_ratio,aligned", CASES)
def test_roi_align_matches_torchvision_reference(features, out, sampling_ratio, aligned):
    scale = H / IMG_H
    # The adaptive-sampling bound must cover every box here for exact equality.
    bound = default_max_samples((H, W), out)
    fn = jax.jit(
        lambda f, b: roi_align(f, b, out, scale, sampling_ratio, aligned, max_samples=(8, 8))
    )
    got = np.asarray(fn(features, BOXES))
    want = reference_roi_align(features, BOXES, out, scale, sampling_ratio, aligned)
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=1e-5)
    # The default bound gives the same values for the boxes within the image.
    inside = (
        (BOXES[:, 0] >= 0) & (BOXES[:, 2] <= IMG_W) & (BOXES[:, 1] >= 0) & (BOXES[:, 3] <= IMG_H)
    )
    default = jax.jit(lambda f, b: roi_align(f, b, out, scale, sampling_ratio, aligned))
    got_default = np.asarray(default(features, BOXES[inside]))
    np.testing.assert_allclose(got_default, want[inside], atol=1e-5, rtol=1e-5)
    assert bound[0] * out[0] >= H and bound[1] * out[1] >= W


def test_roi_align_caps_adaptive_samples_at_the_bound(features):
    """A roi far larger than the bound allows is sampled with the bound (documented behaviour)."""
    box = np.array([[-50.0, -50.0, 50.0, 50.0]], np.float32)
    scale = H / IMG_H
    exact = reference_roi_align(features, box, (2, 2), scale, -1, False)
    capped = np.asarray(jit_roi_align(features, box, 2, scale, -1, False, max_samples=3))
    with_fixed = reference_roi_align(features, box, (2, 2), scale, 3, False)
    np.testing.assert_allclose(capped, with_fixed, atol=1e-5)
    np.testing.assert_allclose(
        np.asarray(jit_roi_align(features, box, 2, scale, -1, False, max_samples=13)),
        exact,
        atol=1e-5,
    )


def test_roi_align_vmaps_over_a_batch_of_feature_maps(features):
    batch = np.stack([features, 2.0 * features[::-1]])
    boxes = np.stack([BOXES[:4], BOXES[4:8]])
    scale = H / IMG_H
    got = jax.jit(jax.vmap(lambda f, b: roi_align(f, b, 7, scale)))(batch, boxes)
    for i in range(2):
        want = reference_roi_align(batch[i], boxes[i], (7, 7), scale, -1, False)
        np.testing.assert_allclose(np.asarray(got[i]), want, atol=1e-5)


def test_roi_align_gradients_match_finite_differences(features):
    boxes = BOXES[[0, 4, 6]]
    scale = H / IMG_H

    f = jax.jit(lambda feat: roi_align(feat, boxes, 3, scale, -1, True))
    check_grads(f, (features,), order=1, modes=["rev"], atol=1e-2, rtol=1e-2)
    # The gradient of a sum over one output bin spreads exactly the bilinear weights, summing to 1
    # for a bin whose samples all lie inside the map.
    g = jax.grad(lambda feat: f(feat)[0, 1, 1].sum())(jnp.asarray(features))
    np.testing.assert_allclose(float(g.sum()), CF * 1.0, rtol=1e-5)
    # Box coordinates get finite gradients too (torchvision gives none; ours are a bonus).
    gb = jax.jit(jax.grad(lambda b: roi_align(jnp.asarray(features), b, 3, scale).sum()))(boxes)
    assert np.all(np.isfinite(np.asarray(gb)))


def test_roi_align_rejects_bad_shapes(features):
    with pytest.raises(ValueError, match=r"boxes must be \[K, 4\]"):
        roi_align(features, np.zeros((3, 5), np.float32), 7, 1.0)
    with pytest.raises(ValueError, match=r"features must be \[H, W, Cf\]"):
        roi_align(features[None], BOXES, 7, 1.0)
