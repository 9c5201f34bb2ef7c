"""Base training configuration (``ml_collections.ConfigDict``), paper defaults.

Experiments start from :func:`get_config` and override single values, e.g.
``config.batch_size = 8`` or ``--config.num_epochs=2`` on their command line.
The model sub-config comes from :func:`gp_jax.model.model_config`.

Fields:
  seed: seeds parameter init, the step rng and the per-epoch shuffling seeds.
  model_name / model: ``model.model_config(model_name)``.
  backbone_weights: path of a torchvision ResNet export (``.safetensors``/``.npz``/``.pth``);
    empty = random init (warned about loudly and recorded in the checkpoint metadata).
  expect_pretrained: warn when no backbone weights are given; False for experiments that
    train from scratch by design (Gridworld). The checkpoint metadata records it either way.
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

import ast
from collections.abc import Sequence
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
    config.mask_invalid = True
    config.eval_target = "labels"
    config.log_every_steps = 50
    config.checkpoint_max_to_keep = 3
    config.progress = True
    return config


def _parse_value(item: str, old: Any, text: str) -> Any:
    if isinstance(old, bool):
        if text.lower() not in ("true", "false", "1", "0"):
            raise ValueError(f"--config.{item}: expected true or false, got {text!r}")
        return text.lower() in ("true", "1")
    try:
        if isinstance(old, int):
            return int(text)
        if isinstance(old, float):
            return float(text)
    except ValueError:
        raise ValueError(f"--config.{item}: expected {type(old).__name__}, got {text!r}") from None
    if isinstance(old, str):
        return text
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        raise ValueError(
            f"--config.{item}: expected a Python literal (e.g. (1, 1, 1)), got {text!r}"
        ) from None


def apply_overrides(config: ml_collections.ConfigDict, items: Sequence[str]) -> None:
    """Applies ``KEY=VALUE`` overrides (``KEY`` dotted, e.g. ``model.head_width``) in place.

    Values are typed like the field they replace; ``model_name=PRESET`` first replaces
    ``config.model`` by that preset, so later ``model.*`` overrides apply to it.
    """
    from gp_jax import model as model_lib

    pairs: list[tuple[str, str]] = []
    for item in items:
        if "=" not in item:
            raise ValueError(f"--config.{item}: expected --config.KEY=VALUE")
        pairs.append(tuple(item.split("=", 1)))
    # the preset first: it replaces the whole model sub-config
    pairs.sort(key=lambda kv: kv[0] != "model_name")
    for key, text in pairs:
        node = config
        parts = key.split(".")
        for i, p in enumerate(parts[:-1]):
            if p not in node or not isinstance(node[p], ml_collections.ConfigDict):
                where = ".".join(parts[: i + 1])
                raise ValueError(f"--config.{key}: no config group {where!r}")
            node = node[p]
        name = parts[-1]
        if name not in node:
            raise ValueError(
                f"--config.{key}: no field {name!r}; fields here: {', '.join(sorted(node))}"
            )
        if key == "model_name":
            config.model = model_lib.model_config(text)  # ValueError names the presets
            config.model_name = text
            continue
        old = node[name]
        if isinstance(old, ml_collections.ConfigDict):
            raise ValueError(f"--config.{key}: is a group; set one of its fields")
        node[name] = _parse_value(key, old, text)


def split_overrides(args: Sequence[str]) -> list[str]:
    """``["--config.a.b=1", ...]`` -> ``["a.b=1", ...]``; anything else is a ValueError."""
    out = []
    for item in args:
        if not item.startswith("--config."):
            raise ValueError(f"unrecognized argument {item!r} (config values: --config.KEY=VALUE)")
        out.append(item[len("--config.") :])
    return out
