"""The schema of ``python -m experiments.train`` (DNF CE / DNF WCE on any records), the
paper's settings; ``configs/dnf_ce.py`` and ``configs/dnf_wce.py`` pick the loss.

The model, optimizer and schedule are the paper's 20BN ones (ResNet-50 to stride 16,
frozen, ``backbone_weights`` from a local export; AdamW 1e-4, x0.5 every 4 epochs, clip 1,
20 epochs; batch 32 for WCE, 16 for CE; WCE weights class-balanced with beta from the
geometric mean of the training label counts).

Fields beyond :mod:`configs.base`:
  data_dir: the records folder (required; ``--config.data_dir=DIR`` on every command line).
  mode: "train" (train, resuming, then the test report) or "report" (only the test report
    of the latest checkpoint); ``--mode=MODE`` is its shorthand on the command line.
  preset: "paper" (these defaults), "original" (:func:`original`) or "dinov2"
    (:func:`dinov2`), as the config file
    was asked for (``FILE:original``); reports state it.
  loss: "ce" or "wce" (sets ``loss_weighting``).
  input.height, input.width, input.target_height: the padded frame size (0: keep).
  data.*: the input pipeline (:func:`configs.base.data_config`); ``data.eval_frames``
    "first" is the original's protocol (the first pre keyframe and the earliest stored post
    keyframe).
  box_evidence: what an image's boxes decide for sure, given to the state decoder
    (``gp_jax.pddl.evidence.BoxEvidence``, docs/design.md section 8): ``visible``, a unary
    predicate that holds iff the object has a box, and ``contact``, comma-separated binary
    predicates that are false between objects whose boxes are more than ``margin`` pixels
    apart ("" for none). A user's domain names its own; the default decides nothing.
  sharding: "auto" (split batches over all devices when there are several) or "none".
  distributed: the process group of a multi-host run (``coordinator_address``,
    ``num_processes``, ``process_id``; empty / 0 / -1 read the cluster's environment, see
    :mod:`gp_jax.train.distributed`); one process by default.
"""

from __future__ import annotations

from collections.abc import Callable

import ml_collections

from configs import base
from gp_jax.configs import LOSS_TITLES


def get_config(loss: str = "wce") -> ml_collections.ConfigDict:
    """DNF CE ("ce") or DNF WCE ("wce") on the records at ``data_dir``."""
    if loss not in LOSS_TITLES:
        raise ValueError(f"loss: expected one of {tuple(LOSS_TITLES)}, got {loss!r}")
    config = base.get_config("paper")
    config.data_dir = ""
    config.mode = "train"
    config.preset = "paper"
    config.loss = loss
    config.loss_weighting = "class_balanced" if loss == "wce" else "none"
    config.batch_size = 32 if loss == "wce" else 16
    config.num_epochs = 20
    config.log_every_steps = 50
    config.input = base.input_config(240, 432, target_height=240)
    config.data = base.data_config()
    config.box_evidence = ml_collections.ConfigDict({"visible": "", "contact": "", "margin": 10.0})
    config.sharding = "auto"
    config.distributed = ml_collections.ConfigDict(
        {"coordinator_address": "", "num_processes": 0, "process_id": -1}
    )
    return config


def original(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """The ``original`` preset (``configs/20bn_wce.py:original``, ``configs/dnf_wce.py:original``):
    every training choice of the original code where ours differs, to reproduce Table I as
    closely as it allows.

    * ``absent_objects = "score"``: combinations whose argument has no box are trained and
      scored on zero features;
    * ``model.backbone.batch_norm = "adapted"``: the frozen backbone's BatchNorm runs in
      training mode, its running statistics adapting to the data;
    * ``data.train_frames = "skewed"``: the cosine keyframe draw;
    * ``loss_reduction = "sum"``: the loss summed over the batch;
    * ``data.eval_frames = "first"`` (also our default), batch 16 (CE) / 32 (WCE), 20 epochs.
    """
    config = ml_collections.ConfigDict(config.to_dict())
    config.preset = "original"
    config.absent_objects = "score"
    config.model.backbone.batch_norm = "adapted"
    config.data.train_frames = "skewed"
    config.data.eval_frames = "first"
    config.loss_reduction = "sum"
    config.batch_size = 32 if config.loss == "wce" else 16
    config.num_epochs = 20
    return config


def dinov2(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """The ``dinov2`` preset (``configs/20bn_wce.py:dinov2``, ``configs/dnf_wce.py:dinov2``):
    the paper's settings with a frozen DINOv2 ViT-S/14 backbone
    (``gp_jax.model.dinov2_model_config``) instead of ResNet-50; weights from a Hugging Face
    ``Dinov2Model`` ``model.safetensors`` (``--config.backbone_weights``), ViT-B/14 by
    ``--config.model.backbone.arch=dinov2_vitb14``. ``:dinov2,quick`` is the smoke-run size
    with a tiny random DINOv2 (:func:`quick`)."""
    from gp_jax import model as model_lib

    config = ml_collections.ConfigDict(config.to_dict())
    config.preset = "dinov2"
    config.model = model_lib.dinov2_model_config(config.model, "dinov2_vits14")
    return config


def presets() -> dict[str, Callable[[ml_collections.ConfigDict], ml_collections.ConfigDict]]:
    """A config file's ``FILE:PRESET``: "paper" (the defaults), "original" (:func:`original`)
    or "dinov2" (:func:`dinov2`), for :func:`gp_jax.configs.variant`."""
    return {"paper": lambda config: config, "original": original, "dinov2": dinov2}


def quick(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """A CPU-sized run: the ``tiny`` model (random frozen backbone; a tiny random DINOv2 under
    the ``dinov2`` preset) on 96 x 128 frames for 3 epochs; its figures say that the pipeline
    works, not how well the method does. The backbone's BatchNorm mode is kept
    (``:original,quick`` adapts it, as the preset does)."""
    from gp_jax import model as model_lib

    batch_norm = config.model.backbone.get("batch_norm", "frozen")
    arch = str(config.model.backbone.arch)
    config = ml_collections.ConfigDict(config.to_dict())
    config.model_name = "tiny"
    config.model = model_lib.model_config("tiny")
    config.model.backbone.batch_norm = batch_norm
    if model_lib.dinov2.is_dinov2(arch):
        config.model = model_lib.dinov2_model_config(config.model, arch, tiny=True)
    config.input = base.input_config(96, 128)
    config.num_epochs = 3
    config.batch_size = 8
    config.learning_rate = 1e-3  # the head learns from scratch
    config.lr_decay_epochs = 2
    config.log_every_steps = 2
    config.checkpoint_max_to_keep = 2
    return config


def variant(loss: str, arg: str) -> ml_collections.ConfigDict:
    """``configs/dnf_{loss}.py``'s ``get_config(arg)``: "", "quick", "original",
    "original,quick" (or "paper...")."""
    from gp_jax import configs

    return configs.variant(get_config(loss), arg, quick, presets())
