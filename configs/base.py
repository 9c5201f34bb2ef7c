"""The training values every experiment shares (``ml_collections.ConfigDict``), paper defaults.

Each experiment kind's schema (:mod:`configs.records`, :mod:`configs.twentybn`,
``configs/gridworld.py``) starts from :func:`get_config` and sets its own values. The model
sub-config is a preset of :func:`gp_jax.model.model_config`.

Fields:
  seed: seeds parameter init, the step rng and the per-epoch shuffling seeds.
  model_name / model: ``model.model_config(model_name)``.
  backbone_weights: path of a torchvision ResNet export (``.safetensors``/``.npz``/``.pth``);
    empty = random init (warned about loudly and recorded in the checkpoint metadata).
  dtype: the compute dtype, "float32" or "bfloat16" (mixed precision: convolutions, RoIAlign
    inputs and matmuls in bfloat16; parameters, optimizer state, loss and metrics float32).
    Checkpoints record it; any checkpoint restores for inference in either dtype.
  expect_pretrained: warn when no backbone weights are given; False for experiments that
    train from scratch by design (Gridworld). The checkpoint metadata records it either way.
  num_epochs, batch_size: 20 epochs as in the paper's code; batch_size is informative
    (batches come from the caller's source, whose shapes decide).
  learning_rate, weight_decay: AdamW (torch defaults of the original code: 1e-4, 0.01).
  lr_decay_factor, lr_decay_epochs: step decay x0.5 every 4 epochs.
  grad_clip_norm: clip_by_global_norm; <= 0 disables.
  loss_weighting: "none" (DNF CE) or "class_balanced" (DNF WCE, Cui et al.);
    cb_beta: beta of the class-balanced weights, < 0 = from the geometric mean of the counts.
  constraint_weight: weight of the constraint loss (``gp_jax.loss.constraint_loss``: the
    expected number of the domain's ground axiom clauses each example's images break,
    under independent Bernoullis); 0 (default) trains without it.
  absent_objects: propositions of a combination whose argument has no box in the image:
    "mask" (leave them out of loss and metrics) or "score" (the original code's: zero
    features for the absent argument, trained and scored with the action's labels).
  loss_reduction: "mean" (the loss averaged over the batch's examples) or "sum" (the
    original code's: summed, so clipping at grad_clip_norm is nearly always active).
  eval_target: what evaluation scores against: "labels" (the actions' partial labels) or
    "state" (the full ground-truth states, Gridworld; the evaluation also counts every
    proposition's confusion, ``gp_jax.train.evaluate``).
  log_every_steps: train metrics + NaN check cadence (steps).
  checkpoint_max_to_keep: checkpoints kept (one per epoch).
  progress: show tqdm bars.
  input: the frame size the network sees (:func:`input_config`), which every experiment
    kind sets (it has no default: the frames decide) and the checkpoint metadata keeps as
    ``input`` for inference.
  data: the input pipeline (:func:`data_config`): ``num_workers`` (grain decoding
    processes, 0: in this process), ``eval_batch_size`` (0: ``batch_size``),
    ``eval_frames`` (the keyframes evaluation sees, ``gp_jax.data.pipeline.EVAL_FRAMES``:
    "first", "all" or "random") and ``train_frames`` (the training keyframe draw,
    ``gp_jax.data.pipeline.TRAIN_FRAMES``: "uniform" or "skewed").
"""

from __future__ import annotations

import ml_collections


def get_config(model_name: str = "tiny") -> ml_collections.ConfigDict:
    """The base training config with the paper's defaults and model ``model_name``."""
    from gp_jax import model  # local import: configs stay importable without building models

    config = ml_collections.ConfigDict()
    config.seed = 0
    config.model_name = model_name
    config.model = model.model_config(model_name)
    config.backbone_weights = ""
    config.dtype = "float32"
    config.expect_pretrained = True
    config.num_epochs = 20
    config.batch_size = 8
    config.learning_rate = 1e-4
    config.weight_decay = 0.01
    config.lr_decay_factor = 0.5
    config.lr_decay_epochs = 4
    config.grad_clip_norm = 1.0
    config.loss_weighting = "none"
    config.cb_beta = -1.0
    config.constraint_weight = 0.0
    config.absent_objects = "mask"
    config.loss_reduction = "mean"
    config.eval_target = "labels"
    config.log_every_steps = 50
    config.checkpoint_max_to_keep = 3
    config.progress = True
    config.data = data_config()
    return config


def input_config(height: int, width: int, target_height: int = 0) -> ml_collections.ConfigDict:
    """``config.input``: frames are resized to ``target_height`` (0: kept) and zero-padded
    to ``[height, width]`` (shrunk further if still larger), boxes scaled alike."""
    return ml_collections.ConfigDict(
        {"height": int(height), "width": int(width), "target_height": int(target_height)}
    )


def data_config(
    num_workers: int = 0,
    eval_batch_size: int = 0,
    eval_frames: str = "first",
    train_frames: str = "uniform",
) -> ml_collections.ConfigDict:
    """``config.data``: the input pipeline's settings (module docstring)."""
    return ml_collections.ConfigDict(
        {
            "num_workers": int(num_workers),
            "eval_batch_size": int(eval_batch_size),
            "eval_frames": str(eval_frames),
            "train_frames": str(train_frames),
        }
    )
