"""Base training configuration (``ml_collections.ConfigDict``), paper defaults.

Experiments start from :func:`get_config` and override single values, e.g.
``config.batch_size = 8`` or ``--config.num_epochs=2`` on their command line.
The model sub-config comes from :func:`gp_jax.model.model_config`.

Fields:
  seed: seeds parameter init, the step rng and the per-epoch shuffling seeds.
  model_name / model: ``model.model_config(model_name)``.
  backbone_weights: path of a torchvision ResNet export (``.safetensors``/``.npz``/``.pth``);
    empty = random init (warned about loudly and recorded in the checkpoint metadata).
  num_epochs, batch_size: 20 epochs as in the paper's code; batch_size is informative
    (batches come from the caller's source, whose shapes decide).
  learning_rate, weight_decay: AdamW (torch defaults of the original code: 1e-4, 0.01).
  lr_decay_factor, lr_decay_epochs: step decay x0.5 every 4 epochs.
  grad_clip_norm: clip_by_global_norm; <= 0 disables.
  loss_weighting: "none" (DNF CE) or "class_balanced" (DNF WCE, Cui et al.);
    cb_beta: beta of the class-balanced weights, < 0 = from the geometric mean of the counts.
  mask_invalid: leave propositions of invalid combinations (an argument absent from the
    image) out of loss and metrics.
  eval_target: "labels" (partial labels, 20BN) or "state" (full states, Gridworld test).
  log_every_steps: train metrics + NaN check cadence (steps).
  checkpoint_max_to_keep: checkpoints kept (one per epoch).
  progress: show tqdm bars.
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
    config.num_epochs = 20
    config.batch_size = 8
    config.learning_rate = 1e-4
    config.weight_decay = 0.01
    config.lr_decay_factor = 0.5
    config.lr_decay_epochs = 4
    config.grad_clip_norm = 1.0
    config.loss_weighting = "none"
    config.cb_beta = -1.0
    config.mask_invalid = True
    config.eval_target = "labels"
    config.log_every_steps = 50
    config.checkpoint_max_to_keep = 3
    config.progress = True
    return config
