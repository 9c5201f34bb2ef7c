"""The optimizer: AdamW with step decay and gradient clipping; frozen layers get no update.

Defaults follow the paper's code (docs/design.md section 4): AdamW lr 1e-4 (weight decay 0.01),
x0.5 every 4 epochs, clip norm 1. The hyper-parameters form a hashable
:class:`OptimizerSpec`, part of the jitted steps' static argument.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import ml_collections
import optax

__all__ = ["OptimizerSpec", "learning_rate_schedule"]


@dataclasses.dataclass(frozen=True)
class OptimizerSpec:
    """Hashable optimizer hyper-parameters (from the config and the epoch length)."""

    learning_rate: float
    weight_decay: float
    lr_decay_factor: float
    lr_decay_epochs: int
    grad_clip_norm: float
    steps_per_epoch: int
    frozen_backbone: bool

    @classmethod
    def from_config(cls, config: ml_collections.ConfigDict, steps_per_epoch: int) -> OptimizerSpec:
        if int(steps_per_epoch) < 1:
            raise ValueError(f"steps_per_epoch must be >= 1, got {steps_per_epoch}")
        model_cfg = config.get("model", None)
        frozen = bool(model_cfg is not None and model_cfg.backbone.get("frozen", False))
        return cls(
            learning_rate=float(config.learning_rate),
            weight_decay=float(config.weight_decay),
            lr_decay_factor=float(config.lr_decay_factor),
            lr_decay_epochs=int(config.lr_decay_epochs),
            grad_clip_norm=float(config.grad_clip_norm or 0.0),
            steps_per_epoch=int(steps_per_epoch),
            frozen_backbone=frozen,
        )

    def schedule(self) -> optax.Schedule:
        """Step decay: ``lr * factor ** floor(step / (decay_epochs * steps_per_epoch))``."""
        if self.lr_decay_epochs <= 0 or self.lr_decay_factor == 1.0:
            return optax.constant_schedule(self.learning_rate)
        return optax.exponential_decay(
            init_value=self.learning_rate,
            transition_steps=self.lr_decay_epochs * self.steps_per_epoch,
            decay_rate=self.lr_decay_factor,
            staircase=True,
        )

    def build(self, params: Any) -> optax.GradientTransformation:
        """clip_by_global_norm -> AdamW(schedule); a frozen backbone gets no update at all."""
        parts = []
        if self.grad_clip_norm > 0:
            parts.append(optax.clip_by_global_norm(self.grad_clip_norm))
        parts.append(optax.adamw(self.schedule(), weight_decay=self.weight_decay))
        tx = optax.chain(*parts)
        if self.frozen_backbone:
            from gp_jax import model as model_lib

            # With decoupled weight decay a zero gradient would still shrink frozen weights.
            labels = jax.tree.map(
                lambda bb: "frozen" if bb else "train", model_lib.backbone_mask(params)
            )
            if "frozen" in jax.tree.leaves(labels):
                tx = optax.multi_transform({"train": tx, "frozen": optax.set_to_zero()}, labels)
        return tx


def learning_rate_schedule(
    config: ml_collections.ConfigDict, steps_per_epoch: int
) -> optax.Schedule:
    """Step decay: ``lr * factor ** floor(step / (decay_epochs * steps_per_epoch))``."""
    return OptimizerSpec.from_config(config, steps_per_epoch).schedule()
