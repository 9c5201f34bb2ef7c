"""Base training configuration (``ml_collections.ConfigDict``), paper defaults.

Experiments start from :func:`get_config` and override single values, e.g.
``config.batch_size = 8``; each run has its config file under ``configs/`` (loaded with
``ml_collections.config_flags``, :func:`define_config_flag`), whose values the command line
overrides one by one (``--config.num_epochs=2``).
The model sub-config comes from :func:`gp_jax.model.model_config`.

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
  absent_objects: propositions of a combination whose argument has no box in the image:
    "mask" (leave them out of loss and metrics) or "score" (the original code's: zero
    features for the absent argument, trained and scored with the action's labels).
  loss_reduction: "mean" (the loss averaged over the batch's examples) or "sum" (the
    original code's: summed, so clipping at grad_clip_norm is nearly always active).
  eval_target: "labels" (partial labels, 20BN) or "state" (full states, Gridworld test).
  log_every_steps: train metrics + NaN check cadence (steps).
  checkpoint_max_to_keep: checkpoints kept (one per epoch).
  progress: show tqdm bars.
  input: the frame size the network sees (:func:`input_config`), which every experiment
    sets and the checkpoint metadata keeps as ``input`` for inference.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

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
    config.absent_objects = "mask"
    config.loss_reduction = "mean"
    config.eval_target = "labels"
    config.log_every_steps = 50
    config.checkpoint_max_to_keep = 3
    config.progress = True
    return config


def input_config(height: int, width: int, target_height: int = 0) -> ml_collections.ConfigDict:
    """``config.input``: frames are resized to ``target_height`` (0: kept) and zero-padded
    to ``[height, width]`` (shrunk further if still larger), boxes scaled alike."""
    return ml_collections.ConfigDict(
        {"height": int(height), "width": int(width), "target_height": int(target_height)}
    )


def variant(
    config: ml_collections.ConfigDict,
    arg: str,
    quick: Callable[[ml_collections.ConfigDict], ml_collections.ConfigDict],
    presets: Mapping[str, Callable[[ml_collections.ConfigDict], ml_collections.ConfigDict]]
    | None = None,
) -> ml_collections.ConfigDict:
    """A config file's ``get_config(arg)``: ``arg`` is "" (``config``) or comma-separated
    words, at most one preset name of ``presets`` and "quick": the preset is applied first,
    then ``quick`` (e.g. ``FILE:original,quick``, the smoke-run size of the preset)."""
    presets = dict(presets or {})
    words = [w.strip() for w in arg.split(",") if w.strip()]
    allowed = ["quick", *presets]
    unknown = [w for w in words if w not in allowed]
    chosen = [w for w in words if w in presets]
    if unknown or len(chosen) > 1 or len(set(words)) < len(words):
        raise ValueError(
            f"config argument {arg!r}: expected none or comma-separated words of {allowed} "
            "with at most one preset (FILE:quick, FILE:PRESET, FILE:PRESET,quick)"
        )
    for name in chosen:
        config = presets[name](config)
    return quick(config) if "quick" in words else config


def define_config_flag(path: str | os.PathLike[str]) -> Any:
    """``--config=FILE[:ARG]`` (``ml_collections.config_flags``) with default ``path`` (a
    ``configs/*.py`` file), every value overridable as ``--config.KEY=VALUE``; and
    ``--quick``, shorthand for ``--config=path:quick``. Returns the flag holder (``.value``).

    Call it at import time of a ``__main__`` module, before absl parses the command line.
    """
    from absl import flags
    from ml_collections import config_flags

    # --quick picks the config file's argument, which absl parses before any flag's value is
    # known: read it from the command line itself.
    quick = "--quick" in sys.argv[1:]
    explicit = [a for a in sys.argv[1:] if a == "--config" or a.startswith("--config=")]
    if quick and explicit:
        # absl would take the explicit file and drop --quick without a word
        sys.exit(
            f"error: --quick with {explicit[0]}: give the file's argument instead, e.g. "
            f"--config={os.fspath(path)}:quick or FILE:PRESET,quick"
        )
    flags.DEFINE_bool("quick", False, f"shorthand for --config={os.fspath(path)}:quick")
    return config_flags.DEFINE_config_file(
        "config",
        os.fspath(path) + (":quick" if quick else ""),
        "a configs/*.py file, FILE:ARG passes ARG to its get_config; --config.KEY=VALUE "
        "overrides one value",
    )


def command_config(
    config_flag: Any, argv: Sequence[str], no_progress: bool
) -> ml_collections.ConfigDict:
    """An experiment command line's config (absl ``main(argv)``): no positional arguments,
    :func:`check`'s errors as usage errors, ``--no-progress`` applied. Sets absl's logging
    to WARNING (its default INFO would print every checkpoint)."""
    from absl import app, logging

    if len(argv) > 1:
        raise app.UsageError(f"unexpected arguments {list(argv[1:])}")
    logging.set_verbosity(logging.WARNING)
    try:
        config = check(config_flag.value)
    except ValueError as e:
        raise app.UsageError(str(e)) from None
    if no_progress:
        config.progress = False
    return config


def check(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """``config`` after checking what ``--config.KEY=VALUE`` cannot fix on its own."""
    preset = config.get("model", {}).get("preset", config.get("model_name"))
    if config.get("model_name") != preset:
        raise ValueError(
            f"config.model_name={config.model_name!r} but config.model is the {preset!r} "
            "preset: a preset is chosen in the config file, not by --config.model_name"
        )
    return config
