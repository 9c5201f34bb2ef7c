"""The schema of the 20BN runs (``python -m experiments.20bn_wce`` / ``20bn_ce``, paper Sec.
V-B, Table I); ``configs/20bn_ce.py`` and ``configs/20bn_wce.py`` pick the loss.

Model ``paper``: ResNet-50 conv1..layer3 (stride 16), frozen, ImageNet weights from
``backbone_weights`` (a local torchvision export, see ``gp_jax.model.weights``), 2048-wide
head. AdamW 1e-4 (weight decay 0.01), step decay x0.5 every 4 epochs, clip norm 1, 20
epochs; batch 32 (WCE) or 16 (CE). WCE: class-balanced weights with beta from the
geometric mean of the training label counts (``cb_beta = -1``).

The fields are :mod:`configs.records`' (data_dir, preset, loss, data.*, sharding,
distributed), with frames padded to 240 x 496 (SSv2: 240 high, <= 494 wide), ``mode``
"predict" besides "train" and "report", and:
  predict.videos: comma-separated test video ids for ``--mode=predict`` ("" = spread
    ``predict.count`` over the test split); predict.split; predict.step (-1: latest).
"""

from __future__ import annotations

import ml_collections

from configs import base, records
from gp_jax.envs.twentybn import BOX_EVIDENCE


def get_config(loss: str = "wce") -> ml_collections.ConfigDict:
    """The paper's 20BN configuration for ``loss`` ("ce" = DNF CE, "wce" = DNF WCE)."""
    config = records.get_config(loss)
    config.input = base.input_config(240, 496)
    # visible iff boxed; contact relations need close boxes
    config.box_evidence.visible = BOX_EVIDENCE.visible
    config.box_evidence.contact = ",".join(BOX_EVIDENCE.contact)
    config.box_evidence.margin = BOX_EVIDENCE.margin
    config.predict = ml_collections.ConfigDict(
        {"videos": "", "count": 4, "split": "test", "step": -1}
    )
    return config


def quick(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """The ``--quick`` smoke-run version: the ``tiny`` model on 64 x 128 frames, 2 epochs.

    The tiny backbone is random (no weights file) and frozen, so only the head learns; the
    numbers of such a run say that the pipeline works, not how well the method does. The
    backbone's BatchNorm mode is kept (``:original,quick`` adapts it, as the preset does).
    """
    config = records.quick(config)
    config.input = base.input_config(64, 128, target_height=64)
    config.num_epochs = 2
    config.lr_decay_epochs = 1
    return config


def variant(loss: str, arg: str) -> ml_collections.ConfigDict:
    """``configs/20bn_{loss}.py``'s ``get_config(arg)``: "" (paper), "quick", "original" or
    "original,quick"."""
    from gp_jax import configs

    return configs.variant(get_config(loss), arg, quick, records.presets())
