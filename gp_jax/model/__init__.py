"""The predicate classifier: RoIAlign, ResNet or DINOv2 backbone, PredicateNet, weight import.

```python
from gp_jax import model
cfg = model.model_config("tiny" | "cpu" | "paper")
net = model.build_model(cfg, num_predicates=P)
variables = net.init(rng, images, boxes, present, combos, train=False)
logits, valid = net.apply(variables, images, boxes, present, combos)   # [B, C, P], [B, C]
# or, from uint8 pixels to proposition logits [B, N] of a gp_jax.pddl.combos.Layout:
logits, valid, _ = model.proposition_logits(net, variables, images, boxes, present, layout)
```
"""

import importlib
from typing import Any

from gp_jax.model import dinov2
from gp_jax.model.predicate_net import (
    ABSENT_MODES,
    DTYPES,
    IMAGENET_MEAN,
    IMAGENET_STD,
    PredicateNet,
    backbone_mask,
    box_coverage,
    build_model,
    combination_boxes,
    compute_dtype,
    count_params,
    dinov2_model_config,
    model_config,
    normalization,
    normalize_images,
    proposition_logits,
    trainable_mask,
)
from gp_jax.model.resnet import ResNet, stage_channels
from gp_jax.model.roi_align import roi_align

__all__ = [
    "ABSENT_MODES",
    "DTYPES",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "PredicateNet",
    "ResNet",
    "backbone_mask",
    "box_coverage",
    "build_model",
    "combination_boxes",
    "compute_dtype",
    "count_params",
    "dinov2",
    "dinov2_model_config",
    "model_config",
    "normalization",
    "normalize_images",
    "proposition_logits",
    "roi_align",
    "stage_channels",
    "trainable_mask",
    "weights",
]


def __getattr__(name: str) -> Any:
    # `weights` is imported on first use, so that `python -m gp_jax.model.weights` runs it once.
    if name == "weights":
        return importlib.import_module("gp_jax.model.weights")
    raise AttributeError(f"module 'gp_jax.model' has no attribute {name!r}")
