"""DINOv2 ViT-S/14 and ViT-B/14 in flax.linen: patch features as a feature map for RoIAlign.

The architecture is Hugging Face's ``Dinov2Model`` (the layout of its ``model.safetensors``
files, which :mod:`gp_jax.model.dinov2_weights` imports): a 14x14 patch convolution, a CLS
token, learned position embeddings of the pre-training grid (518 / 14 = 37 per side) that
are resized to the image's patch grid by bicubic interpolation (``align_corners=False``, as
``torch.nn.functional.interpolate`` computes it: Keys' cubic with a = -0.75, border samples
repeated), pre-norm transformer blocks with LayerScale, and a final LayerNorm.

The predicate network reads the final LayerNorm's patch tokens reshaped to the patch grid,
``[B, H // 14, W // 14, C]``; image rows and columns past the last whole patch are left out,
as the patch convolution does. Images are NHWC, normalised (ImageNet mean and std, the
``Dinov2Model`` image processor's).

``dtype`` is the compute dtype (bfloat16: mixed precision); LayerNorm statistics, the softmax
and the position-embedding interpolation run in float32, parameters are float32 always.
"""

from __future__ import annotations

import functools
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

#: Hugging Face's facebook/dinov2-small and -base: hidden size, layers, heads, MLP ratio,
#: pre-training image size (position grid 518 / 14 = 37), patch size.
ARCHS: dict[str, dict[str, int]] = {
    "dinov2_vits14": {
        "hidden_size": 384, "num_layers": 12, "num_heads": 6, "mlp_ratio": 4,
        "image_size": 518, "patch_size": 14,
    },
    "dinov2_vitb14": {
        "hidden_size": 768, "num_layers": 12, "num_heads": 12, "mlp_ratio": 4,
        "image_size": 518, "patch_size": 14,
    },
}  # fmt: skip
LAYER_NORM_EPS = 1e-6
CUBIC_A = -0.75  # torch's bicubic (non-antialiased) coefficient


def is_dinov2(arch: str) -> bool:
    """Whether ``arch`` names a DINOv2 backbone (:data:`ARCHS`)."""
    return str(arch).startswith("dinov2")


def arch_config(arch: str) -> dict[str, int]:
    """The sizes of ``arch`` (a copy of :data:`ARCHS`'s entry)."""
    if arch not in ARCHS:
        raise ValueError(f"unknown DINOv2 architecture {arch!r}; expected one of {sorted(ARCHS)}")
    return dict(ARCHS[arch])


def _cubic(x: np.ndarray) -> np.ndarray:
    """Keys' cubic convolution kernel (a = :data:`CUBIC_A`) at distances ``x``."""
    a = CUBIC_A
    x = np.abs(x)
    near = ((a + 2) * x - (a + 3)) * x * x + 1
    far = ((a * x - 5 * a) * x + 8 * a) * x - 4 * a
    return np.where(x <= 1, near, np.where(x < 2, far, 0.0))


@functools.lru_cache(maxsize=64)
def bicubic_matrix(size_in: int, size_out: int) -> np.ndarray:
    """[size_out, size_in] float64: 1-D bicubic resampling, ``align_corners=False``.

    Output sample i reads the source position ``(i + 0.5) * size_in / size_out - 0.5``
    from its four neighbours, indices clamped to the border (torch's ``upsample_bicubic2d``).
    """
    scale = size_in / size_out
    out = np.zeros((size_out, size_in))
    for i in range(size_out):
        src = (i + 0.5) * scale - 0.5
        x0 = min(int(np.floor(src)), size_in - 1)
        t = min(max(src - x0, 0.0), 1.0)
        taps = _cubic(np.array([t + 1.0, t, 1.0 - t, 2.0 - t]))
        for k, w in enumerate(taps):
            out[i, min(max(x0 - 1 + k, 0), size_in - 1)] += w
    return out


def interpolate_positions(pos: Array, grid_h: int, grid_w: int, square_image: bool) -> Array:
    """Position embeddings [1, 1 + S * S, C] -> [1, 1 + grid_h * grid_w, C] (float32).

    Kept as they are when the grid is the pre-training one and the image square (as
    ``Dinov2Model`` does), otherwise the S x S patch part is resized bicubically.
    """
    num_positions = pos.shape[1] - 1
    side = int(round(num_positions**0.5))
    if side * side != num_positions:
        raise ValueError(f"position embeddings: {num_positions} patches is not a square grid")
    if num_positions == grid_h * grid_w and square_image:
        return pos
    cls_pos, patch_pos = pos[:, :1], pos[0, 1:].reshape(side, side, -1).astype(jnp.float32)
    wh = jnp.asarray(bicubic_matrix(side, grid_h), jnp.float32)
    ww = jnp.asarray(bicubic_matrix(side, grid_w), jnp.float32)
    hp = jax.lax.Precision.HIGHEST
    resized = jnp.einsum("hi,ijc->hjc", wh, patch_pos, precision=hp)
    resized = jnp.einsum("wj,hjc->hwc", ww, resized, precision=hp)
    resized = resized.reshape(1, grid_h * grid_w, -1).astype(pos.dtype)
    return jnp.concatenate([cls_pos, resized], axis=1)


class Block(nn.Module):
    """Pre-norm transformer block: x + ls1 * attn(norm1(x)); x + ls2 * mlp(norm2(x))."""

    hidden_size: int
    num_heads: int
    mlp_ratio: int
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x: Array) -> Array:
        """[B, T, C] -> [B, T, C]."""
        b, t, c = x.shape
        heads, head_dim = self.num_heads, c // self.num_heads
        dense = functools.partial(nn.Dense, dtype=self.dtype)
        norm = functools.partial(nn.LayerNorm, epsilon=LAYER_NORM_EPS, dtype=self.dtype)
        ones = nn.initializers.ones

        h = norm(name="norm1")(x)
        q, k, v = (
            dense(c, name=n)(h).reshape(b, t, heads, head_dim) for n in ("query", "key", "value")
        )
        logits = jnp.einsum("bqhd,bkhd->bhqk", q, k) * head_dim**-0.5
        attn = jax.nn.softmax(logits.astype(jnp.float32), axis=-1).astype(self.dtype)
        h = jnp.einsum("bhqk,bkhd->bqhd", attn, v).reshape(b, t, c)
        h = dense(c, name="out")(h)
        x = x + h * self.param("layer_scale1", ones, (c,)).astype(self.dtype)

        h = norm(name="norm2")(x)
        h = dense(c * self.mlp_ratio, name="fc1")(h)
        h = dense(c, name="fc2")(jax.nn.gelu(h, approximate=False))
        return x + h * self.param("layer_scale2", ones, (c,)).astype(self.dtype)


class Dinov2(nn.Module):
    """DINOv2 ViT (module docstring). Sizes from :data:`ARCHS` or given (tiny tests).

    Attributes:
      hidden_size, num_layers, num_heads, mlp_ratio, image_size, patch_size: the ViT's sizes
        (``image_size // patch_size`` is the side of the position-embedding grid).
      frozen: stop gradients at the output (no weight of the backbone learns).
      dtype: compute dtype; parameters are float32.
    """

    hidden_size: int = 384
    num_layers: int = 12
    num_heads: int = 6
    mlp_ratio: int = 4
    image_size: int = 518
    patch_size: int = 14
    frozen: bool = True
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x: Array) -> dict[str, Array]:
        """Images [B, H, W, 3] (normalised) -> {"last_hidden_state": [B, 1 + Hp * Wp, C],
        "patch_map": [B, Hp, Wp, C]} with Hp = H // patch_size, Wp = W // patch_size."""
        b, height, width, _ = x.shape
        p, c = self.patch_size, self.hidden_size
        gh, gw = height // p, width // p
        if gh < 1 or gw < 1:
            raise ValueError(f"Dinov2: images must be at least {p} x {p}, got {height} x {width}")
        side = self.image_size // p
        init = nn.initializers.truncated_normal(0.02)
        cls_token = self.param("cls_token", init, (1, 1, c))
        # Used by DINOv2's masked pre-training only; kept so that every tensor of a
        # Dinov2Model file has its place.
        self.param("mask_token", nn.initializers.zeros, (1, c))
        pos = self.param("position_embeddings", init, (1, 1 + side * side, c))

        patches = nn.Conv(
            c, (p, p), strides=(p, p), padding="VALID", dtype=self.dtype, name="patch_embed"
        )(x[:, : gh * p, : gw * p].astype(self.dtype))  # [B, Hp, Wp, C]
        tokens = jnp.concatenate(
            [jnp.broadcast_to(cls_token.astype(self.dtype), (b, 1, c)),
             patches.reshape(b, gh * gw, c)], axis=1,
        )  # fmt: skip
        tokens = tokens + interpolate_positions(pos, gh, gw, height == width).astype(self.dtype)
        for i in range(self.num_layers):
            tokens = Block(c, self.num_heads, self.mlp_ratio, self.dtype, name=f"layer{i}")(tokens)
        out = nn.LayerNorm(epsilon=LAYER_NORM_EPS, dtype=self.dtype, name="layernorm")(tokens)
        outputs = {"last_hidden_state": out, "patch_map": out[:, 1:].reshape(b, gh, gw, c)}
        if self.frozen:
            outputs = jax.tree_util.tree_map(jax.lax.stop_gradient, outputs)
        return outputs
