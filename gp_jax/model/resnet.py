"""ResNet-18/34/50 in flax.linen with torchvision's layer layout and names.

Module names follow torchvision's ``state_dict`` keys, so ``layer2.0.downsample.1.running_mean``
lives at ``batch_stats/.../layer2/0/downsample/1/mean`` and the importer in
:mod:`gp_jax.model.weights` is a plain rename (plus OIHW -> HWIO for conv kernels). Blocks are
torchvision v1.5 (stride on the 3x3 conv of a bottleneck). Images are NHWC.

``num_stages=3`` is the stride-16 cut (``conv1 .. layer3``) that the predicate network uses.
``width`` scales every stage (64 is torchvision's); tests use tiny widths.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from jax import Array

# Block type and blocks per stage of torchvision's ResNets.
ARCHS: dict[str, tuple[str, tuple[int, ...]]] = {
    "resnet18": ("basic", (2, 2, 2, 2)),
    "resnet34": ("basic", (3, 4, 6, 3)),
    "resnet50": ("bottleneck", (3, 4, 6, 3)),
}

#: BatchNorm of a frozen backbone: ImageNet statistics kept, or adapted to the data in training.
BATCH_NORM_MODES = ("frozen", "adapted")

# torchvision's kaiming_normal_(mode="fan_out", nonlinearity="relu").
conv_init = nn.initializers.variance_scaling(2.0, "fan_out", "normal")


def _conv(features: int, kernel: int, stride: int, name: str, dtype: Any) -> nn.Conv:
    pad = (kernel - 1) // 2
    return nn.Conv(
        features,
        (kernel, kernel),
        strides=(stride, stride),
        padding=((pad, pad), (pad, pad)),
        use_bias=False,
        kernel_init=conv_init,
        dtype=dtype,
        name=name,
    )


def _bn(name: str, dtype: Any, zero_scale: bool = False) -> nn.BatchNorm:
    # torch: eps 1e-5, momentum 0.1 (running = 0.9 * running + 0.1 * batch). Statistics are
    # reduced in float32 whatever ``dtype`` (flax's force_float32_reductions).
    return nn.BatchNorm(
        momentum=0.9,
        epsilon=1e-5,
        scale_init=nn.initializers.zeros if zero_scale else nn.initializers.ones,
        dtype=dtype,
        name=name,
    )


def check_batch_norm(batch_norm: str, frozen: bool) -> None:
    """Raises ValueError unless ``batch_norm`` is a mode of :data:`BATCH_NORM_MODES` that
    applies (``"adapted"`` needs a frozen backbone)."""
    if batch_norm not in BATCH_NORM_MODES:
        raise ValueError(
            f"backbone.batch_norm: expected one of {BATCH_NORM_MODES}, got {batch_norm!r}"
        )
    if batch_norm == "adapted" and not frozen:
        raise ValueError(
            "backbone.batch_norm='adapted' is for a frozen backbone (a trainable one always "
            "trains its BatchNorm); set backbone.frozen=True or batch_norm='frozen'"
        )


class Downsample(nn.Module):
    """Projection shortcut: torchvision's ``downsample`` Sequential (``0`` conv, ``1`` bn)."""

    features: int
    stride: int
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x: Array, use_running_average: bool, mask: Array | None = None) -> Array:
        x = _conv(self.features, 1, self.stride, "0", self.dtype)(x)
        return _bn("1", self.dtype)(x, use_running_average=use_running_average, mask=mask)


class BasicBlock(nn.Module):
    """Two 3x3 convs (ResNet-18/34). Output channels = ``planes``."""

    planes: int
    stride: int = 1
    downsample: bool = False
    zero_init_residual: bool = False
    dtype: Any = jnp.float32

    expansion = 1

    @nn.compact
    def __call__(self, x: Array, use_running_average: bool, mask: Array | None = None) -> Array:
        """[N, H, W, Cin] -> [N, H / stride, W / stride, planes]; ``mask`` [N, 1, 1, 1]: the
        images BatchNorm statistics are computed over (training mode only)."""
        ura = use_running_average
        dt = self.dtype
        out = _conv(self.planes, 3, self.stride, "conv1", dt)(x)
        out = nn.relu(_bn("bn1", dt)(out, use_running_average=ura, mask=mask))
        out = _conv(self.planes, 3, 1, "conv2", dt)(out)
        out = _bn("bn2", dt, self.zero_init_residual)(out, use_running_average=ura, mask=mask)
        identity = (
            Downsample(self.planes, self.stride, dt, name="downsample")(x, ura, mask)
            if self.downsample
            else x
        )
        return nn.relu(out + identity)


class Bottleneck(nn.Module):
    """1x1 -> 3x3 (stride) -> 1x1 bottleneck (ResNet-50). Output channels = ``4 * planes``."""

    planes: int
    stride: int = 1
    downsample: bool = False
    zero_init_residual: bool = False
    out_features: int | None = None  # default 4 * planes
    dtype: Any = jnp.float32

    expansion = 4

    @nn.compact
    def __call__(self, x: Array, use_running_average: bool, mask: Array | None = None) -> Array:
        """[N, H, W, Cin] -> [N, H / stride, W / stride, out_features] (``mask`` as in
        :class:`BasicBlock`)."""
        ura = use_running_average
        out_features = self.out_features or self.planes * self.expansion
        dt = self.dtype
        out = _conv(self.planes, 1, 1, "conv1", dt)(x)
        out = nn.relu(_bn("bn1", dt)(out, use_running_average=ura, mask=mask))
        out = _conv(self.planes, 3, self.stride, "conv2", dt)(out)
        out = nn.relu(_bn("bn2", dt)(out, use_running_average=ura, mask=mask))
        out = _conv(out_features, 1, 1, "conv3", dt)(out)
        out = _bn("bn3", dt, self.zero_init_residual)(out, use_running_average=ura, mask=mask)
        identity = (
            Downsample(out_features, self.stride, dt, name="downsample")(x, ura, mask)
            if self.downsample
            else x
        )
        return nn.relu(out + identity)


class Stage(nn.Module):
    """torchvision's ``layerN``: a sequence of blocks named ``0``, ``1``, ..."""

    block: str
    planes: int
    num_blocks: int
    stride: int
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x: Array, use_running_average: bool, mask: Array | None = None) -> Array:
        cls = BasicBlock if self.block == "basic" else Bottleneck
        out_features = self.planes * cls.expansion
        for i in range(self.num_blocks):
            stride = self.stride if i == 0 else 1
            needs_proj = i == 0 and (stride != 1 or x.shape[-1] != out_features)
            x = cls(self.planes, stride, needs_proj, dtype=self.dtype, name=str(i))(
                x, use_running_average, mask
            )
        return x


def stage_channels(arch: str, width: int = 64, num_stages: int = 4) -> int:
    """Channels of the last stage's output, e.g. 1024 for resnet50 cut at layer3."""
    block, _ = _arch(arch)
    expansion = 1 if block == "basic" else 4
    return width * 2 ** (num_stages - 1) * expansion


def _arch(arch: str) -> tuple[str, tuple[int, ...]]:
    if arch not in ARCHS:
        raise ValueError(f"unknown ResNet architecture {arch!r}; expected one of {sorted(ARCHS)}")
    return ARCHS[arch]


class ResNet(nn.Module):
    """ResNet stages ``conv1 .. layer{num_stages}``; returns every stage's features.

    Attributes:
      arch: "resnet18" | "resnet34" | "resnet50".
      width: planes of layer1 (64 in torchvision); stage i has ``width * 2**i`` planes.
      num_stages: 1..4; 3 is the stride-16 cut (conv1 .. layer3).
      blocks: optional override of blocks per stage (tests); default the arch's.
      frozen: stop gradients at every output (no weight of the backbone learns).
      batch_norm: BatchNorm of a frozen backbone (:data:`BATCH_NORM_MODES`): "frozen" always
        normalises with the running (ImageNet) statistics, never updating them; "adapted"
        runs BatchNorm in training mode when ``train`` (batch statistics, running statistics
        updated), as the original code's frozen backbone did. A trainable backbone always
        trains its BatchNorm; "adapted" with it is refused.
      dtype: compute dtype of the convolutions and BatchNorm outputs (bfloat16: mixed
        precision); parameters are float32 always.
    """

    arch: str = "resnet50"
    width: int = 64
    num_stages: int = 4
    blocks: Sequence[int] | None = None
    frozen: bool = False
    batch_norm: str = "frozen"
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(
        self, x: Array, train: bool = False, mask: Array | None = None
    ) -> dict[str, Array]:
        """Images [N, H, W, 3] (normalised) -> {"stem": [N, H/4, W/4, width], "layer1": ...,
        "layer{k}": [N, H / 2**(k+1), W / 2**(k+1), channels]} (spatial sizes rounded up).

        ``mask`` [N] bool: the images whose batch statistics BatchNorm uses in training
        (padding rows left out); None: all."""
        block, default_blocks = _arch(self.arch)
        blocks = tuple(self.blocks) if self.blocks is not None else default_blocks
        if not 1 <= self.num_stages <= 4 or len(blocks) < self.num_stages:
            raise ValueError(
                f"ResNet: num_stages must be 1..4 with a block count per stage, got "
                f"num_stages={self.num_stages}, blocks={blocks}"
            )
        check_batch_norm(self.batch_norm, self.frozen)
        ura = (self.frozen and self.batch_norm == "frozen") or not train
        bn_mask = None if mask is None else jnp.asarray(mask, bool)[:, None, None, None]
        outputs: dict[str, Array] = {}
        x = _conv(self.width, 7, 2, "conv1", self.dtype)(x)
        x = nn.relu(_bn("bn1", self.dtype)(x, use_running_average=ura, mask=bn_mask))
        x = nn.max_pool(x, (3, 3), strides=(2, 2), padding=((1, 1), (1, 1)))
        outputs["stem"] = x
        for i in range(self.num_stages):
            x = Stage(
                block, self.width * 2**i, blocks[i], 1 if i == 0 else 2, self.dtype,
                name=f"layer{i + 1}",
            )(x, ura, bn_mask)  # fmt: skip
            outputs[f"layer{i + 1}"] = x
        if self.frozen:
            outputs = jax.tree_util.tree_map(jax.lax.stop_gradient, outputs)
        return outputs
