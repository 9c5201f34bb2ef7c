"""PredicateNet: image + object boxes -> predicate logits for every argument combination.

docs/design.md section 3. For a batch of B images with O object boxes each and a combination table
``combos [C, M]`` (object indices, -1 for an unused slot):

1. The backbone (ResNet stages up to stride 16, or a DINOv2 ViT's patch tokens on the 1/14
   patch grid, :mod:`gp_jax.model.dinov2`) runs **once per image**: ``[B, Hf, Wf, Cf]``.
2. RoIAlign (7x7) of every object box and of every combination's union box, from that one
   feature map: O + C rois per image, computed together (vmapped over the batch).
3. Per combination: ``[union roi (Cf) | box channels (M * box_channels) | argument rois (M * Cf)]``
   on the 7x7 grid. The box channel of slot m is the fraction of each union-box bin covered by
   argument m's box (the exact, continuous version of the original code's RoIAlign of a binary box
   mask), repeated ``box_channels`` times. Unused slots and absent objects give zeros.
4. Head: three bottleneck blocks (ResNet ``layer4`` shape, ``head_width`` wide, no stride) ->
   global average pool -> Dense(P). BatchNorm statistics of the head are computed over valid
   combinations only.

Output logits ``[B, C, P]`` (zero where invalid) and validity ``[B, C]``: a combination is valid
when it uses at least one slot and every object it names is present.

Absent objects (``absent``, :data:`ABSENT_MODES`): ``"mask"`` (default) zeroes the logits of
invalid combinations and leaves them out of the head's BatchNorm statistics, so they can be
neither trained nor scored. ``"score"`` is the original code's: an absent argument contributes
zero features (its roi, its box channels; the union roi too when no argument has a box), and
the head classifies that combination like any other (``not visible(a)`` before "moving
something into view" is learnable); ``valid`` still says which combinations had every box.

The first head layer (two 1x1 convolutions) is computed by parts (:class:`CombinationInput`):
the argument-roi part once per object rather than once per combination, the repeated box channels
through the sum of their kernel rows. This is exactly the 1x1 convolution of the concatenated
channels (``factorized_head_input=False`` computes it that way, for tests and benchmarks).

``dtype`` is the compute dtype (``config.dtype``): with bfloat16 the convolutions, the RoIAlign
inputs (the feature map; RoIAlign itself interpolates in float32) and the matmuls run in
bfloat16, parameters stay float32 and the logits are returned in float32 (loss and metrics are
float32).

``paper_dataflow=True`` gives the original code's data flow for benchmarks: the backbone is
re-run on a copy of the image for every (image, combination) row and the head's input is
concatenated. The parameters are the same; only the cost differs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from jax import Array

from gp_jax.model import dinov2
from gp_jax.model.resnet import ResNet, check_batch_norm, conv_init
from gp_jax.model.roi_align import roi_align

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

PRESETS = ("tiny", "cpu", "paper")
#: What the network does with a combination whose argument has no box (module docstring).
ABSENT_MODES = ("mask", "score")
DTYPES = ("float32", "bfloat16")
#: ``model.backbone.vit`` of the tiny DINOv2 configuration (tests, smoke runs): a 4 x 4
#: position grid, two 16-wide layers.
TINY_VIT = {
    "hidden_size": 16, "num_layers": 2, "num_heads": 2, "mlp_ratio": 2,
    "image_size": 56, "patch_size": 14,
}  # fmt: skip
_VIT_FIELDS = ("hidden_size", "num_layers", "num_heads", "mlp_ratio", "image_size", "patch_size")


def compute_dtype(name: str) -> Any:
    """``config.dtype`` ("float32" | "bfloat16") -> the jnp dtype the network computes in."""
    if name not in DTYPES:
        raise ValueError(f"config.dtype: expected one of {DTYPES}, got {name!r}")
    return jnp.dtype(name)


def model_config(preset: str = "paper") -> ml_collections.ConfigDict:
    """Model hyper-parameters for a preset.

    * ``paper``: ResNet-50 conv1..layer3 (stride 16, 1024 channels), frozen; 256 box channels per
      slot; 2048-wide head. The original code's model (whose frozen backbone adapted its
      BatchNorm statistics: ``backbone.batch_norm = "adapted"``).
    * ``cpu``: ResNet-18 conv1..layer3 (256 channels), trainable, small head: Gridworld on CPU.
    * ``tiny``: a few-channel ResNet-18 cut with one block per stage, frozen, 16-wide head: tests.
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown model preset {preset!r}; expected one of {PRESETS}")
    cfg = ml_collections.ConfigDict()
    cfg.preset = preset
    cfg.backbone = ml_collections.ConfigDict()
    cfg.backbone.arch = "resnet50"
    cfg.backbone.width = 64
    cfg.backbone.num_stages = 3  # stride-16 cut: conv1 .. layer3
    cfg.backbone.blocks = ml_collections.FieldReference(None, field_type=tuple)
    cfg.backbone.frozen = True
    cfg.backbone.batch_norm = "frozen"  # or "adapted" (gp_jax.model.resnet.BATCH_NORM_MODES)
    cfg.roi_size = 7
    cfg.sampling_ratio = -1  # torchvision's default, as in the original code: adaptive
    cfg.aligned = False  # torchvision's default, as in the original code
    cfg.box_channels = 256
    cfg.head_width = 2048
    cfg.head_blocks = 3
    if preset == "cpu":
        cfg.backbone.arch = "resnet18"
        cfg.backbone.frozen = False
        cfg.box_channels = 32
        cfg.head_width = 256
    elif preset == "tiny":
        cfg.backbone.arch = "resnet18"
        cfg.backbone.width = 4
        cfg.backbone.blocks = (1, 1, 1)
        cfg.box_channels = 4
        cfg.head_width = 16
    return cfg


def dinov2_model_config(
    cfg: ml_collections.ConfigDict, arch: str = "dinov2_vits14", tiny: bool = False
) -> ml_collections.ConfigDict:
    """``cfg`` (a :func:`model_config`) with a frozen DINOv2 backbone ``arch`` instead of the
    ResNet: ``backbone.vit`` holds sizes that override the arch's (:data:`TINY_VIT` when
    ``tiny``; empty otherwise, so ``--config.model.backbone.arch`` alone picks the model),
    ``pixel_mean`` / ``pixel_std`` the normalisation its weights expect (ImageNet's, as
    ``Dinov2Model``'s image processor). RoIAlign, box channels and head are ``cfg``'s."""
    dinov2.arch_config(arch)  # a known arch
    sizes = dict(TINY_VIT) if tiny else {}
    cfg = ml_collections.ConfigDict(cfg.to_dict())
    cfg.backbone.arch = arch
    cfg.backbone.frozen = True
    cfg.backbone.batch_norm = "frozen"  # a ViT has no BatchNorm
    cfg.backbone.vit = ml_collections.ConfigDict(sizes)
    cfg.pixel_mean = IMAGENET_MEAN
    cfg.pixel_std = IMAGENET_STD
    return cfg


def normalization(cfg: ml_collections.ConfigDict) -> dict[str, list[float]]:
    """``{"mean", "std"}`` per RGB channel (0..1 pixels) a model config normalises with
    (ImageNet's for configs without ``pixel_mean`` / ``pixel_std``)."""
    return {
        "mean": [float(v) for v in cfg.get("pixel_mean", None) or IMAGENET_MEAN],
        "std": [float(v) for v in cfg.get("pixel_std", None) or IMAGENET_STD],
    }


def build_model(cfg: ml_collections.ConfigDict, num_predicates: int, **overrides) -> PredicateNet:
    """The PredicateNet for a config from :func:`model_config` (overrides: e.g. paper_dataflow,
    absent, dtype). ``backbone.batch_norm`` defaults to "frozen" (configs written before it)."""
    if num_predicates < 1:
        raise ValueError(f"build_model: num_predicates must be >= 1, got {num_predicates}")
    blocks = cfg.backbone.get("blocks", None)
    check_batch_norm(str(cfg.backbone.get("batch_norm", "frozen")), bool(cfg.backbone.frozen))
    vit = None
    if dinov2.is_dinov2(cfg.backbone.arch):
        if cfg.backbone.get("batch_norm", "frozen") != "frozen":
            raise ValueError(
                "backbone.batch_norm='adapted' is for a ResNet; a ViT has no BatchNorm"
            )
        sizes = {**dinov2.arch_config(cfg.backbone.arch), **dict(cfg.backbone.get("vit") or {})}
        vit = tuple(int(sizes[k]) for k in _VIT_FIELDS)
    norm = normalization(cfg)
    return PredicateNet(
        num_predicates=int(num_predicates),
        arch=cfg.backbone.arch,
        width=int(cfg.backbone.width),
        num_stages=int(cfg.backbone.num_stages),
        blocks=None if blocks is None else tuple(int(b) for b in blocks),
        frozen=bool(cfg.backbone.frozen),
        batch_norm=str(cfg.backbone.get("batch_norm", "frozen")),
        roi_size=int(cfg.roi_size),
        sampling_ratio=int(cfg.sampling_ratio),
        aligned=bool(cfg.aligned),
        box_channels=int(cfg.box_channels),
        head_width=int(cfg.head_width),
        head_blocks=int(cfg.head_blocks),
        vit=vit,
        pixel_mean=tuple(norm["mean"]),
        pixel_std=tuple(norm["std"]),
        **overrides,
    )


def normalize_images(
    images: Array,
    mean: Sequence[float] = IMAGENET_MEAN,
    std: Sequence[float] = IMAGENET_STD,
) -> Array:
    """uint8 [..., 3] RGB in 0..255 -> float32 [..., 3], mean/std normalised (ImageNet's by
    default)."""
    x = jnp.asarray(images).astype(jnp.float32) / 255.0
    return (x - jnp.asarray(mean, jnp.float32)) / jnp.asarray(std, jnp.float32)


def proposition_logits(
    net: nn.Module,
    variables: Mapping[str, Any],
    images: Array,
    boxes: Array,
    present: Array,
    layout: Any,
    *,
    train: bool = False,
    rng: Array | None = None,
    image_mask: Array | None = None,
) -> tuple[Array, Array, Any]:
    """The forward pass from raw pixels to proposition logits: normalise, run ``net`` on
    ``layout``'s combinations, gather ``logits[..., pc, pp]``.

    Args:
      net: a :class:`PredicateNet`.
      variables: ``{"params", "batch_stats"?}``.
      images: uint8 [B, H, W, 3] RGB.
      boxes: float32 [B, O, 4] x1 y1 x2 y2 pixels; present: bool [B, O].
      layout: a ``gp_jax.pddl.combos.Layout`` (anything with ``table [C, M]`` and
        ``gather``).
      train: training mode; BatchNorm statistics of trainable layers (and of an adapted
        backbone) then update.
      rng: the dropout key (training).
      image_mask: bool [B], the real images (False: padding), which alone enter the batch
        statistics of an adapted backbone and, under absent "score", of the head; None: all.

    Returns:
      logits float32 [B, N], valid bool [B, N] (every argument of the proposition has a
      box) and the batch_stats (updated in training, else those of ``variables``).
    """
    x = normalize_images(
        images, getattr(net, "pixel_mean", IMAGENET_MEAN), getattr(net, "pixel_std", IMAGENET_STD)
    )
    args = (x, boxes, present, jnp.asarray(layout.table, jnp.int32))
    rngs = None if rng is None else {"dropout": rng}
    kwargs = {} if image_mask is None else {"image_mask": image_mask}
    batch_stats = variables.get("batch_stats", {})
    if train and batch_stats:
        (logits, valid), updates = net.apply(
            variables, *args, train=True, mutable=["batch_stats"], rngs=rngs, **kwargs
        )
        batch_stats = updates["batch_stats"]
    else:
        logits, valid = net.apply(variables, *args, train=train, rngs=rngs, **kwargs)
    return (
        layout.gather(logits).astype(jnp.float32),
        valid[..., layout.prop_combination],
        batch_stats,
    )


def combination_boxes(
    boxes: Array, present: Array, combos: Array
) -> tuple[Array, Array, Array, Array]:
    """Argument boxes, union boxes and masks of every combination.

    Args:
      boxes: [B, O, 4] x1 y1 x2 y2 pixels.
      present: [B, O] bool.
      combos: [C, M] int32 object indices, -1 for an unused slot.

    Returns:
      arg_boxes [B, C, M, 4], arg_mask [B, C, M] (slot used and object present),
      union [B, C, 4] (the whole image box's stand-in [0, 0, 1, 1] where invalid),
      valid [B, C] (at least one slot used and every named object present).
    """
    used = combos >= 0  # [C, M]
    idx = jnp.maximum(combos, 0)
    arg_boxes = boxes[:, idx]  # [B, C, M, 4]
    arg_present = present[:, idx]  # [B, C, M]
    arg_mask = arg_present & used[None]
    valid = jnp.all(arg_present | ~used[None], axis=-1) & jnp.any(used, axis=-1)[None]
    big = jnp.asarray(jnp.finfo(boxes.dtype).max, boxes.dtype)
    lo = jnp.where(arg_mask[..., None], arg_boxes[..., :2], big).min(axis=2)
    hi = jnp.where(arg_mask[..., None], arg_boxes[..., 2:], -big).max(axis=2)
    union = jnp.concatenate([lo, hi], axis=-1)
    union = jnp.where(valid[..., None], union, jnp.asarray([0.0, 0.0, 1.0, 1.0], boxes.dtype))
    return arg_boxes, arg_mask, union, valid


def box_coverage(union: Array, arg_boxes: Array, grid: int) -> Array:
    """Fraction of each union-box bin covered by each argument box.

    Args:
      union: [..., 4] union boxes.
      arg_boxes: [..., M, 4] argument boxes.
      grid: bins per side.

    Returns:
      [..., M, grid, grid] coverage in [0, 1] (rows y, columns x).
    """

    def axis(u0: Array, u1: Array, a0: Array, a1: Array) -> Array:
        # u0, u1: [..., 1]; a0, a1: [..., M] -> [..., M, grid]
        size = jnp.maximum(u1 - u0, 1e-6) / grid
        edges = u0[..., None] + size[..., None] * jnp.arange(grid + 1, dtype=u0.dtype)
        lo = jnp.maximum(edges[..., :-1], a0[..., None])
        hi = jnp.minimum(edges[..., 1:], a1[..., None])
        return jnp.clip(hi - lo, 0.0) / size[..., None]

    u = union[..., None, :]
    cov_y = axis(u[..., 1], u[..., 3], arg_boxes[..., 1], arg_boxes[..., 3])
    cov_x = axis(u[..., 0], u[..., 2], arg_boxes[..., 0], arg_boxes[..., 2])
    return jnp.clip(cov_y[..., :, None] * cov_x[..., None, :], 0.0, 1.0)


class CombinationInput(NamedTuple):
    """The head's input ``[B * C, h, w, Cin]`` kept in factors (never concatenated).

    ``Cin = Cf + M * box_channels + M * Cf``: union roi, box channels (slot-major, each slot's
    coverage repeated ``box_channels`` times), argument rois (slot-major). A 1x1 convolution of the
    concatenation equals, exactly, a sum of per-part products: the argument part is computed once
    per *object* and gathered per combination (O instead of C rows), and the repeated box channels
    multiply the sum of their kernel rows. Same function, same parameters, fewer multiply-adds.
    """

    union: Array  # [B, C, h, w, Cf]
    cover: Array  # [B, C, h, w, M] slot coverage, masked, before the box_channels repeat
    objects: Array  # [B, O, h, w, Cf] roi features of every object
    select: Array  # [B, C, M, O] float: one-hot of combination c's slot-m object, 0 if masked
    box_channels: int

    def astype(self, dtype: Any) -> CombinationInput:
        """The factors in ``dtype`` (the one-hot and coverage factors come as float32)."""
        return self._replace(
            union=self.union.astype(dtype),
            cover=self.cover.astype(dtype),
            objects=self.objects.astype(dtype),
            select=self.select.astype(dtype),
        )

    @property
    def channels(self) -> int:
        cf, m = self.union.shape[-1], self.cover.shape[-1]
        return cf + m * self.box_channels + m * cf

    def dense(self) -> Array:
        """The concatenated input [B * C, h, w, Cin]."""
        b, c, h, w, cf = self.union.shape
        m = self.cover.shape[-1]
        cover = jnp.repeat(self.cover, self.box_channels, axis=-1)
        args = jnp.einsum("bcmo,bohwf->bchwmf", self.select, self.objects).reshape(
            b, c, h, w, m * cf
        )
        x = jnp.concatenate([self.union, cover, args], axis=-1)
        return x.reshape(b * c, h, w, x.shape[-1])

    def project(self, kernel: Array) -> Array:
        """``dense() @ kernel`` for kernel [Cin, F] -> [B * C, h, w, F], computed by parts."""
        b, c, h, w, cf = self.union.shape
        m, kb = self.cover.shape[-1], self.box_channels
        out = kernel.shape[-1]
        k_union = kernel[:cf]
        k_cover = kernel[cf : cf + m * kb].reshape(m, kb, out).sum(axis=1)
        k_args = kernel[cf + m * kb :].reshape(m, cf, out)
        y = jnp.einsum("bchwf,fo->bchwo", self.union, k_union)
        y = y + jnp.einsum("bchwm,mo->bchwo", self.cover, k_cover)
        per_object = jnp.einsum("bnhwf,mfo->bmnhwo", self.objects, k_args)  # [B, M, O, h, w, F]
        y = y + jnp.einsum("bcmn,bmnhwo->bchwo", self.select, per_object)
        return y.reshape(b * c, h, w, out)


class Conv1x1(nn.Module):
    """Bias-free 1x1 convolution (kernel [1, 1, Cin, F] as nn.Conv) that also accepts a
    :class:`CombinationInput`."""

    features: int
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x: Array | CombinationInput) -> Array:
        factored = isinstance(x, CombinationInput)
        cin = x.channels if factored else x.shape[-1]
        kernel = self.param("kernel", conv_init, (1, 1, cin, self.features))[0, 0]
        kernel = kernel.astype(self.dtype)
        if factored:
            return x.astype(self.dtype).project(kernel)
        return jnp.einsum("rhwi,io->rhwo", x.astype(self.dtype), kernel)


class Head(nn.Module):
    """Bottleneck blocks (ResNet ``layer4`` shape, no stride) -> global average pool.

    Named ``0``, ``1``, ... like a torchvision stage; the first block projects its input.
    """

    width: int = 2048
    num_blocks: int = 3
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(
        self, x: Array | CombinationInput, train: bool, mask: Array | None = None
    ) -> Array:
        """[R, h, w, Cin] (or its factors) -> [R, width]. ``mask`` [R] selects rows for
        BatchNorm statistics."""
        bn_mask = None if mask is None else mask[:, None, None, None]
        for i in range(self.num_blocks):
            block = HeadBlock(
                self.width // 4, self.width, downsample=i == 0, dtype=self.dtype, name=str(i)
            )
            x = block(x, not train, bn_mask)
        return x.mean(axis=(1, 2))


class HeadBlock(nn.Module):
    """Stride-1 bottleneck (1x1 -> 3x3 -> 1x1, torchvision names) whose BatchNorm statistics
    use only the rows selected by ``mask``. ``bn3`` starts at zero scale, as in the original head.
    """

    planes: int
    out_features: int
    downsample: bool = False
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(
        self, x: Array | CombinationInput, use_running_average: bool, mask: Array | None = None
    ) -> Array:
        """[R, h, w, Cin] (or its factors, first block only) -> [R, h, w, out_features]."""

        def bn(name: str, zero: bool = False) -> nn.BatchNorm:
            return nn.BatchNorm(
                momentum=0.9,
                epsilon=1e-5,
                scale_init=nn.initializers.zeros if zero else nn.initializers.ones,
                dtype=self.dtype,
                name=name,
            )

        def conv(features: int, kernel: int, name: str) -> nn.Conv:
            pad = (kernel - 1) // 2
            return nn.Conv(
                features,
                (kernel, kernel),
                padding=((pad, pad), (pad, pad)),
                use_bias=False,
                kernel_init=conv_init,
                dtype=self.dtype,
                name=name,
            )

        ura = use_running_average
        if isinstance(x, CombinationInput) and not self.downsample:
            raise ValueError("HeadBlock: a factored input needs the projection shortcut")
        out = nn.relu(bn("bn1")(Conv1x1(self.planes, self.dtype, name="conv1")(x), ura, mask=mask))
        out = nn.relu(bn("bn2")(conv(self.planes, 3, "conv2")(out), ura, mask=mask))
        out = bn("bn3", zero=True)(conv(self.out_features, 1, "conv3")(out), ura, mask=mask)
        identity = x
        if self.downsample:
            identity = bn("downsample_bn")(
                Conv1x1(self.out_features, self.dtype, name="downsample_conv")(x), ura, mask=mask
            )
        return nn.relu(out + identity)


class PredicateNet(nn.Module):
    """Image + boxes -> logits [B, C, P] for every argument combination (module docstring)."""

    num_predicates: int
    arch: str = "resnet50"
    width: int = 64
    num_stages: int = 3
    blocks: Sequence[int] | None = None
    frozen: bool = True
    batch_norm: str = "frozen"  # of a frozen backbone: "frozen" | "adapted" (ResNet)
    roi_size: int = 7
    sampling_ratio: int = -1
    aligned: bool = False
    box_channels: int = 256
    head_width: int = 2048
    head_blocks: int = 3
    absent: str = "mask"  # ABSENT_MODES: "mask" | "score" (module docstring)
    paper_dataflow: bool = False  # benchmarks only: backbone once per (image, combination) row
    factorized_head_input: bool = True  # first head layer by parts (CombinationInput); exact
    dtype: Any = jnp.float32  # compute dtype (module docstring); parameters are float32
    # A DINOv2 backbone's sizes (gp_jax.model.dinov2: hidden, layers, heads, MLP ratio,
    # image size, patch size) when ``arch`` is one; None for a ResNet.
    vit: tuple[int, ...] | None = None
    pixel_mean: tuple[float, ...] = IMAGENET_MEAN  # normalisation of proposition_logits
    pixel_std: tuple[float, ...] = IMAGENET_STD

    def setup(self) -> None:
        self.head = Head(self.head_width, self.head_blocks, self.dtype)
        self.classifier = nn.Dense(self.num_predicates, dtype=self.dtype)
        if self.vit is not None:
            hidden, layers, heads, mlp_ratio, image_size, patch = self.vit
            self.backbone = dinov2.Dinov2(
                hidden, layers, heads, mlp_ratio, image_size, patch, self.frozen, self.dtype
            )
            return
        self.backbone = ResNet(
            arch=self.arch,
            width=self.width,
            num_stages=self.num_stages,
            blocks=self.blocks,
            frozen=self.frozen,
            batch_norm=self.batch_norm,
            dtype=self.dtype,
        )

    def features(
        self, images: Array, train: bool = False, image_mask: Array | None = None
    ) -> Array:
        """Backbone: [N, H, W, 3] -> [N, Hf, Wf, Cf] (gradient-stopped when frozen);
        ``image_mask`` [N]: the images of an adapted backbone's BatchNorm batch statistics.

        A trainable backbone's BatchNorm still sees every row, padding included, as before
        the mask existed (so the measured runs of such models stay reproducible)."""
        if self.vit is not None:  # [N, H // 14, W // 14, C] patch tokens
            return self.backbone(images)["patch_map"]
        mask = image_mask if self.batch_norm == "adapted" else None
        return self.backbone(images, train=train, mask=mask)[f"layer{self.num_stages}"]

    def __call__(
        self,
        images: Array,
        boxes: Array,
        present: Array,
        combos: Array,
        train: bool = False,
        image_mask: Array | None = None,
    ) -> tuple[Array, Array]:
        """Predicate logits of every combination.

        Args:
          images: [B, H, W, 3] float32, normalised (:func:`normalize_images`).
          boxes: [B, O, 4] float32 x1 y1 x2 y2 in pixels of ``images``.
          present: [B, O] bool, object has a box in this image.
          combos: [C, M] int32 object indices (-1 = unused slot), e.g. ``Layout.table``.
          train: batch statistics for trainable BatchNorms (mutable=["batch_stats"]).
          image_mask: [B] bool, real images (False: batch padding, kept out of the batch
            statistics of an adapted backbone and, under absent "score", of the head); None:
            all. Under "mask" the head's statistics use the valid combinations (padding has
            no boxes).

        Returns:
          logits [B, C, P] float32 (0 where not valid under absent="mask") and valid [B, C]
          bool (every object the combination names has a box).
        """
        if self.absent not in ABSENT_MODES:
            raise ValueError(
                f"PredicateNet: absent must be one of {ABSENT_MODES}, got {self.absent!r}"
            )
        images = jnp.asarray(images)
        if images.ndim != 4 or images.shape[-1] != 3:
            raise ValueError(f"PredicateNet: images must be [B, H, W, 3], got {images.shape}")
        boxes = jnp.asarray(boxes, jnp.float32)
        present = jnp.asarray(present, bool)
        combos = jnp.asarray(combos, jnp.int32)
        b, height = images.shape[0], images.shape[1]
        if boxes.shape[:1] != (b,) or boxes.shape[-1] != 4 or present.shape != boxes.shape[:2]:
            raise ValueError(
                f"PredicateNet: expected boxes [B, O, 4] and present [B, O] with B={b}, got "
                f"boxes {boxes.shape}, present {present.shape}"
            )
        if combos.ndim != 2:
            raise ValueError(f"PredicateNet: combos must be [C, M] int32, got {combos.shape}")
        c, m = combos.shape
        num_objects = boxes.shape[1]
        if not isinstance(combos, jax.core.Tracer):
            bad = np.argwhere((np.asarray(combos) < -1) | (np.asarray(combos) >= num_objects))
            if len(bad):
                i, j = bad[0]
                raise ValueError(
                    f"PredicateNet: combos[{i}, {j}] = {int(combos[i, j])} is not an object index "
                    f"in 0..{num_objects - 1} (or -1 for an unused slot)"
                )

        # Boxes of absent objects may hold anything (NaN too): they must not reach any sum.
        boxes = jnp.where(present[..., None], boxes, 0.0)
        arg_boxes, arg_mask, union, valid = combination_boxes(boxes, present, combos)
        out = self.roi_size

        def pool(feats: Array, rois: Array) -> Array:
            # A ViT's patch grid is 1 / patch of the image (pixels past the last patch are
            # dropped); a ResNet's stride-16 map covers the image rounded up.
            scale = 1.0 / self.vit[-1] if self.vit is not None else feats.shape[0] / height
            return roi_align(feats, rois, out, scale, self.sampling_ratio, self.aligned)

        slot = arg_mask.astype(jnp.float32)  # [B, C, M]
        cover = box_coverage(union, arg_boxes, out) * slot[..., None, None]  # [B, C, M, out, out]
        cover = jnp.moveaxis(cover, 2, -1)  # [B, C, out, out, M]
        # "score": a combination none of whose arguments has a box gets a zero union roi (not
        # the roi of the stand-in box); its other parts are zero already.
        has_box = jnp.any(arg_mask, axis=-1).astype(jnp.float32)[..., None, None, None]
        if not self.paper_dataflow:
            feats = self.features(images, train, image_mask)  # [B, Hf, Wf, Cf], once per image
            rois = jnp.concatenate([union, boxes], axis=1)  # [B, C + O, 4]
            pooled = jax.vmap(pool)(feats, rois)  # [B, C + O, out, out, Cf]
            select = jax.nn.one_hot(jnp.maximum(combos, 0), num_objects) * slot[..., None]
            union_f = pooled[:, :c] * has_box if self.absent == "score" else pooled[:, :c]
            x = CombinationInput(union_f, cover, pooled[:, c:], select, self.box_channels)
            if not self.factorized_head_input:
                x = x.dense()
        else:
            # The original data flow: one backbone pass per (image, combination) row, then the
            # concatenated channels [union | box channels | argument rois].
            rows = jnp.repeat(images, c, axis=0)  # [B * C, H, W, 3]
            row_mask = None if image_mask is None else jnp.repeat(image_mask, c, axis=0)
            feats = self.features(rows, train, row_mask)  # [B * C, Hf, Wf, Cf]
            rois = jnp.concatenate([union[:, :, None], arg_boxes], axis=2).reshape(b * c, m + 1, 4)
            pooled = jax.vmap(pool)(feats, rois).reshape(b, c, m + 1, out, out, -1)
            cf = pooled.shape[-1]
            arg_f = pooled[:, :, 1:] * slot[..., None, None, None]  # [B, C, M, out, out, Cf]
            arg_f = jnp.moveaxis(arg_f, 2, -2).reshape(b, c, out, out, m * cf)
            union_f = pooled[:, :, 0]
            if self.absent == "score":
                union_f = union_f * has_box.astype(pooled.dtype)
            box = jnp.repeat(cover.astype(pooled.dtype), self.box_channels, axis=-1)
            x = jnp.concatenate([union_f, box, arg_f.astype(pooled.dtype)], axis=-1)
            x = x.reshape(b * c, out, out, x.shape[-1])

        if self.absent == "score":  # every combination of a real image is classified
            real = jnp.ones((b,), bool) if image_mask is None else jnp.asarray(image_mask, bool)
            rows_valid = jnp.broadcast_to(real[:, None], (b, c)).reshape(b * c)
        else:
            rows_valid = valid.reshape(b * c)
        # With no valid row at all, fall back to every row (avoids empty-batch statistics).
        bn_rows = rows_valid | ~jnp.any(rows_valid)
        h = self.head(x, train, bn_rows)  # [B * C, head_width]
        logits = self.classifier(h).reshape(b, c, self.num_predicates).astype(jnp.float32)
        if self.absent == "mask":
            logits = jnp.where(valid[..., None], logits, 0.0)
        return logits, valid


def backbone_mask(params: dict) -> dict:
    """Pytree of bools over ``params``: True for backbone leaves, e.g. for ``optax.masked``."""
    return {
        k: jax.tree_util.tree_map(lambda _, is_bb=k == "backbone": is_bb, v)
        for k, v in params.items()
    }


def trainable_mask(params: dict, cfg: ml_collections.ConfigDict) -> dict:
    """Pytree of bools over ``params``: False for a frozen backbone's leaves.

    Use with ``optax.masked`` (or ``optax.multi_transform``) so that weight decay does not shrink
    frozen weights, whose gradients are zero.
    """
    frozen = bool(cfg.backbone.frozen)
    return jax.tree_util.tree_map(
        lambda is_backbone: not (frozen and is_backbone), backbone_mask(params)
    )


def count_params(tree: dict) -> int:
    """Number of scalars in a pytree of arrays."""
    return int(sum(np.prod(np.shape(x)) for x in jax.tree_util.tree_leaves(tree)))
