"""Training: TrainState, jit-compiled train/eval steps and the ``fit`` loop (DESIGN.md section 4).

Axis names: B batch, H W image size, O objects, C combinations, M max arity, P predicates,
N propositions.

The domain enters as plain arrays plus names, a :class:`Layout` (built from
``gp_jax.pddl.combos.Combinations`` or from checkpoint metadata); training never needs a
``Pddl`` object.

Batches (``gp_jax.data.pipeline``)::

    images  uint8   [B, 2, H, W, 3]   (pre, post) keyframe
    boxes   float32 [B, 2, O, 4]      x1 y1 x2 y2 in pixels
    present bool    [B, 2, O]
    labels  bool    [B, 2, 2, N]      (pre | post, pos | neg, N): what is trained on
    state   bool    [B, 2, N]         full states (optional; eval_target = "state")
    mask    float32 [B]               1 real example, 0 padding

Label modes need no change here: the caller builds ``labels`` (full states turned into
pos/neg labels for an Oracle, one image's rows cleared for Half DNF, ...). Entries a step
does not use (``state`` unless ``config.eval_target == "state"``, ids, ...) are dropped
before the jitted call; a missing ``mask`` means all rows are real.

With ``config.mask_invalid`` (default) propositions of an invalid combination (an argument
without a box in that image) count neither in the loss nor in the metrics.

Usage::

    layout = Layout.from_combinations(cb, pddl)
    steps = make_steps(config, layout, steps_per_epoch, loss_weights)
    state = create_train_state(config, rng, layout, example_batch, steps_per_epoch)
    state, m = steps.train_step(state, batch)     # one jitted function, state donated
    m = steps.eval_step(state, batch)             # one jitted function
    # or all of it, with checkpoints, logs and resume:
    state = fit(config, workdir, train_source, {"val": val_source}, layout, steps_per_epoch=S)

Step metrics are device values: ``loss`` (mean over real examples), ``loss_sum``,
``num_examples``, ``grad_norm``, ``learning_rate`` (train only) and ``counts``
(:data:`gp_jax.metrics.Counts`, summed over the batch).

``fit`` writes, under its workdir: ``checkpoints/<epoch>`` (:mod:`gp_jax.checkpoint`),
``metrics.jsonl`` (one JSON object a line: ``{"kind": "train_step", "epoch", "step",
"loss", "grad_norm", "learning_rate"}`` every ``config.log_every_steps`` steps and
``{"kind": "epoch", "split", "epoch", "step", "loss", "num_examples", "overall_f1",
"overall_accuracy", "average_f1", "metrics": gp_jax.metrics.summarize(...)}`` per split
and epoch, "train" being the running counts of the epoch's steps) and ``tensorboard/``
(tensorboardX events of the same scalars). On resume, log records past the restored
step are dropped, so the log reads as one run; a fresh run (no checkpoint yet) starts a
new ``metrics.jsonl``.

Compiled code is shared: steps are module-level ``jax.jit`` functions whose static part
is a hashable :class:`StepSpec`, so equal configs (e.g. an interrupted and a resumed
run, or several experiments in one process) compile once per batch shape.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import optax
from flax import struct

from gp_jax import loss as loss_lib
from gp_jax import metrics as metrics_lib

__all__ = [
    "Batch",
    "BatchSource",
    "Layout",
    "METADATA_FORMAT",
    "NonFiniteLossError",
    "OptimizerSpec",
    "StepSpec",
    "Steps",
    "TrainState",
    "abstract_train_state",
    "build_net",
    "checkpoint_metadata",
    "create_train_state",
    "epoch_seed",
    "evaluate",
    "fit",
    "learning_rate_schedule",
    "make_optimizer",
    "make_steps",
    "resolve_loss_weights",
]

METADATA_FORMAT = "gp_jax.train/1"
Batch = Mapping[str, Any]
# A factory of one epoch's batches, called with the epoch's seed (shuffling, keyframe draws).
BatchSource = Callable[[int], Iterable[Batch]]


class NonFiniteLossError(FloatingPointError):
    """Raised by :func:`fit` when a training step produced a NaN or infinite loss/gradient."""


# ---------------------------------------------------------------------------------------
# Domain layout


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """Index arrays and names of a domain; everything training and inference need.

    Attributes:
      propositions: N proposition strings, index order.
      predicates: P predicate names, index order.
      objects: O object names (box order of the batches).
      table: ``[C, M]`` int32 object indices of each argument combination, -1 = unused slot.
      prop_predicate: ``[N]`` int32 predicate index of each proposition.
      prop_combination: ``[N]`` int32 combination index of each proposition.
    """

    propositions: tuple[str, ...]
    predicates: tuple[str, ...]
    objects: tuple[str, ...]
    table: np.ndarray
    prop_predicate: np.ndarray
    prop_combination: np.ndarray

    def __post_init__(self) -> None:
        for name in ("propositions", "predicates", "objects"):
            object.__setattr__(self, name, tuple(str(s) for s in getattr(self, name)))
        for name in ("table", "prop_predicate", "prop_combination"):
            arr = np.asarray(getattr(self, name))
            if arr.dtype.kind not in "iu":
                raise ValueError(f"Layout.{name}: expected integers, got dtype {arr.dtype}")
            arr = arr.astype(np.int32)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        n, p, o = len(self.propositions), len(self.predicates), len(self.objects)
        if self.table.ndim != 2:
            raise ValueError(f"Layout.table: expected [C, M], got shape {self.table.shape}")
        if self.table.size and (self.table.min() < -1 or self.table.max() >= o):
            raise ValueError(
                f"Layout.table: object indices must be in [-1, {o}), got "
                f"[{self.table.min()}, {self.table.max()}]"
            )
        for name, bound in (("prop_predicate", p), ("prop_combination", self.table.shape[0])):
            arr = getattr(self, name)
            if arr.shape != (n,):
                raise ValueError(f"Layout.{name}: expected shape [{n}], got {arr.shape}")
            if n and (arr.min() < 0 or arr.max() >= bound):
                raise ValueError(f"Layout.{name}: indices must be in [0, {bound})")

    @property
    def num_propositions(self) -> int:
        """N."""
        return len(self.propositions)

    @property
    def num_predicates(self) -> int:
        """P."""
        return len(self.predicates)

    @property
    def num_combinations(self) -> int:
        """C."""
        return int(self.table.shape[0])

    @classmethod
    def from_combinations(cls, combinations: Any, pddl: Any) -> Layout:
        """From a ``gp_jax.pddl.combos.Combinations`` and the ``Pddl`` it was built from."""
        return cls(
            propositions=pddl.propositions,
            predicates=pddl.predicates,
            objects=pddl.objects,
            table=combinations.table,
            prop_predicate=combinations.prop_predicate,
            prop_combination=combinations.prop_combination,
        )

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (lists), the inverse of :meth:`from_json`."""
        return {
            "propositions": list(self.propositions),
            "predicates": list(self.predicates),
            "objects": list(self.objects),
            "table": self.table.tolist(),
            "prop_predicate": self.prop_predicate.tolist(),
            "prop_combination": self.prop_combination.tolist(),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any], where: str = "metadata") -> Layout:
        """Rebuilds a layout from :meth:`to_json` output; ``where`` names the source in errors."""
        keys = (
            "propositions",
            "predicates",
            "objects",
            "table",
            "prop_predicate",
            "prop_combination",
        )
        missing = [k for k in keys if k not in data]
        if missing:
            raise ValueError(f"{where}: missing layout keys {missing}")
        table = np.asarray(data["table"], np.int64).reshape(len(data["table"]), -1)
        try:
            return cls(
                propositions=tuple(data["propositions"]),
                predicates=tuple(data["predicates"]),
                objects=tuple(data["objects"]),
                table=table,
                prop_predicate=np.asarray(data["prop_predicate"], np.int64),
                prop_combination=np.asarray(data["prop_combination"], np.int64),
            )
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from e


# ---------------------------------------------------------------------------------------
# State and optimizer


class TrainState(struct.PyTreeNode):
    """Everything that changes during training: a pytree of arrays, checkpointed whole.

    The model and optimizer are not part of it: they are rebuilt from the config (a
    :class:`StepSpec`), so equal configs share compiled steps.

    Attributes:
      step: int32 scalar, optimizer steps taken.
      params: model parameters (``variables["params"]``).
      batch_stats: BatchNorm statistics (``variables["batch_stats"]``, ``{}`` if none).
        Frozen layers (the backbone) keep theirs fixed; trainable head layers update them.
      opt_state: optax state of :func:`make_optimizer`.
      rng: ``[2]`` uint32 key, split once per step (dropout etc.).
    """

    step: jax.Array
    params: Any
    batch_stats: Any
    opt_state: Any
    rng: jax.Array

    @property
    def variables(self) -> dict[str, Any]:
        """``{"params", "batch_stats"}`` for ``net.apply`` (no batch_stats when empty)."""
        if self.batch_stats:
            return {"params": self.params, "batch_stats": self.batch_stats}
        return {"params": self.params}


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


def make_optimizer(
    config: ml_collections.ConfigDict, steps_per_epoch: int, params: Any
) -> optax.GradientTransformation:
    """clip_by_global_norm(config.grad_clip_norm) -> AdamW with the step-decay schedule.

    Parameters of a backbone that ``config.model`` freezes (``gp_jax.model.backbone_mask``)
    get no update at all.
    """
    return OptimizerSpec.from_config(config, steps_per_epoch).build(params)


def build_net(config: ml_collections.ConfigDict, layout: Layout) -> nn.Module:
    """The ``PredicateNet`` of ``config.model`` with P outputs."""
    from gp_jax import model as model_lib

    return model_lib.build_model(config.model, num_predicates=layout.num_predicates)


def _split_images(batch: Batch) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``[B, 2, ...]`` -> ``[2B, ...]`` (pre and post of an example adjacent)."""
    images = jnp.asarray(batch["images"])
    b = images.shape[0]
    boxes = jnp.asarray(batch["boxes"], jnp.float32)
    present = jnp.asarray(batch["present"], bool)
    return (
        images.reshape((2 * b, *images.shape[2:])),
        boxes.reshape((2 * b, *boxes.shape[2:])),
        present.reshape((2 * b, *present.shape[2:])),
    )


@functools.partial(jax.jit, static_argnums=0)
def _init_variables(net: nn.Module, rng, images, boxes, present, table):
    # Jitted and cached per (equal) module: eager init of a ResNet is far slower to run.
    return net.init(rng, images, boxes, present, table, train=False)


def create_train_state(
    config: ml_collections.ConfigDict,
    rng: jax.Array,
    layout: Layout,
    example_batch: Batch,
    steps_per_epoch: int,
    net: nn.Module | None = None,
    variables: Mapping[str, Any] | None = None,
) -> TrainState:
    """Initialises the model and optimizer.

    Args:
      config: training config (:func:`gp_jax.configs.get_config`).
      rng: a PRNG key (raw uint32 ``[2]`` or typed).
      layout: the domain's :class:`Layout`.
      example_batch: a batch (or arrays of the same shapes); only shapes are used.
      steps_per_epoch: for the learning-rate schedule.
      net: the model; default :func:`build_net`.
      variables: initial variables (e.g. with imported backbone weights); default ``net.init``.
    """
    net = build_net(config, layout) if net is None else net
    if jax.dtypes.issubdtype(rng.dtype, jax.dtypes.prng_key):
        rng = jax.random.key_data(rng)  # raw uint32 keys checkpoint as plain arrays
    init_rng, state_rng = jax.random.split(rng)
    if variables is None:
        images, boxes, present = _split_images(example_batch)
        variables = _init_variables(
            net,
            init_rng,
            jnp.zeros((1, *images.shape[1:]), jnp.float32),
            boxes[:1],
            present[:1],
            jnp.asarray(layout.table),
        )
    variables = dict(variables)
    params = variables["params"]
    tx = make_optimizer(config, steps_per_epoch, params)
    state = TrainState(
        step=jnp.zeros((), jnp.int32),
        params=params,
        batch_stats=variables.get("batch_stats", {}),
        opt_state=tx.init(params),
        rng=state_rng,
    )
    # Committed like a restored state, so fresh and resumed runs share the compiled steps.
    return jax.device_put(state, jax.local_devices()[0])


def abstract_train_state(
    config: ml_collections.ConfigDict,
    layout: Layout,
    example_batch: Batch,
    steps_per_epoch: int,
    net: nn.Module | None = None,
) -> TrainState:
    """The TrainState's structure with ``jax.ShapeDtypeStruct`` leaves, computed without
    running (or compiling) the initialisers: the target for restoring a checkpoint."""
    shapes = {
        k: jax.ShapeDtypeStruct(np.shape(v), np.asarray(v).dtype)
        for k, v in example_batch.items()
        if k in ("images", "boxes", "present")
    }
    return jax.eval_shape(
        lambda rng, b: create_train_state(config, rng, layout, b, steps_per_epoch, net),
        jax.ShapeDtypeStruct((2,), jnp.uint32),
        shapes,
    )


# ---------------------------------------------------------------------------------------
# Steps


class Steps(NamedTuple):
    """The two jitted step functions of one configuration."""

    train_step: Callable[[TrainState, Batch], tuple[TrainState, dict[str, Any]]]
    eval_step: Callable[[TrainState, Batch], dict[str, Any]]


def resolve_loss_weights(
    config: ml_collections.ConfigDict, counts: np.ndarray | None
) -> np.ndarray | None:
    """``[2, P]`` weights for ``config.loss_weighting`` from the training split's label counts.

    ``"none"`` gives None (DNF CE); ``"class_balanced"`` gives Cui et al.'s weights with
    ``config.cb_beta`` (< 0: beta from the geometric mean of the counts).
    """
    mode = config.loss_weighting
    if mode == "none":
        return None
    if mode != "class_balanced":
        raise ValueError(
            f"config.loss_weighting: expected 'none' or 'class_balanced', got {mode!r}"
        )
    if counts is None:
        raise ValueError("config.loss_weighting='class_balanced' needs the training label counts")
    beta = config.cb_beta if config.cb_beta >= 0 else loss_lib.beta_from_counts(counts)
    return loss_lib.class_balanced_weights(counts, beta)


@dataclasses.dataclass(frozen=True)
class StepSpec:
    """Everything static about the steps, hashable: equal specs share compiled steps."""

    net: nn.Module
    optimizer: OptimizerSpec
    table: tuple[tuple[int, ...], ...]
    prop_predicate: tuple[int, ...]
    prop_combination: tuple[int, ...]
    num_predicates: int
    loss_weights: tuple[tuple[float, ...], ...] | None
    mask_invalid: bool
    eval_target: str

    def __post_init__(self) -> None:
        # jit hashes static arguments on every call: compute the hash once.
        fields = tuple(getattr(self, f.name) for f in dataclasses.fields(self))
        object.__setattr__(self, "_hash", hash(fields))

    def __hash__(self) -> int:
        return self._hash  # type: ignore[attr-defined]


def _forward(spec: StepSpec, variables, batch: Batch, rng, train: bool):
    """-> logits_props [B, 2, N], entry_mask [B, 2, N] | None, new batch_stats."""
    from gp_jax import model as model_lib

    images, boxes, present = _split_images(batch)
    b = images.shape[0] // 2
    x = model_lib.normalize_images(images)
    args = (x, boxes, present, jnp.asarray(spec.table, jnp.int32))
    batch_stats = variables.get("batch_stats", {})
    if train and batch_stats:
        (logits, valid), updates = spec.net.apply(
            variables, *args, train=True, mutable=["batch_stats"], rngs={"dropout": rng}
        )
        batch_stats = updates["batch_stats"]
    else:
        logits, valid = spec.net.apply(variables, *args, train=train, rngs={"dropout": rng})
    pc = np.asarray(spec.prop_combination, np.int32)
    pp = np.asarray(spec.prop_predicate, np.int32)
    logits = logits.reshape((b, 2, *logits.shape[1:]))  # [B, 2, C, P]
    props = logits[:, :, pc, pp].astype(jnp.float32)  # [B, 2, N]
    entry_mask = None
    if spec.mask_invalid:
        entry_mask = valid.reshape((b, 2, valid.shape[-1]))[:, :, pc]  # [B, 2, N]
    return props, entry_mask, batch_stats


def _batch_mask(batch: Batch) -> jax.Array:
    return jnp.asarray(batch["mask"], jnp.float32)


def _weights(spec: StepSpec):
    return None if spec.loss_weights is None else np.asarray(spec.loss_weights, np.float32)


@functools.partial(jax.jit, static_argnames="spec", donate_argnums=0)
def _train_step(state: TrainState, batch: Batch, *, spec: StepSpec):
    mask = _batch_mask(batch)
    rng, step_rng = jax.random.split(state.rng)
    tx = spec.optimizer.build(state.params)
    pp = np.asarray(spec.prop_predicate, np.int32)

    def loss_fn(params):
        variables = {**state.variables, "params": params}
        props, entry_mask, new_stats = _forward(spec, variables, batch, step_rng, train=True)
        value = loss_lib.dnf_cross_entropy(
            props, batch["labels"], _weights(spec), pp, mask=mask, entry_mask=entry_mask
        )
        return value, (props, entry_mask, new_stats)

    (value, (props, entry_mask, new_stats)), grads = jax.value_and_grad(loss_fn, has_aux=True)(
        state.params
    )
    updates, opt_state = tx.update(grads, state.opt_state, state.params)
    params = optax.apply_updates(state.params, updates)
    num = mask.sum()
    metrics = {
        "loss": value,
        "loss_sum": value * jnp.maximum(num, 1.0),
        "num_examples": num,
        "grad_norm": optax.tree.norm(grads),
        "learning_rate": spec.optimizer.schedule()(state.step),
        "counts": metrics_lib.counts_from_labels(
            props, batch["labels"], pp, spec.num_predicates, mask, entry_mask
        ),
    }
    new_state = state.replace(
        step=state.step + 1, params=params, batch_stats=new_stats, opt_state=opt_state, rng=rng
    )
    return new_state, metrics


@functools.partial(jax.jit, static_argnames="spec")
def _eval_step(state: TrainState, batch: Batch, *, spec: StepSpec):
    mask = _batch_mask(batch)
    pp = np.asarray(spec.prop_predicate, np.int32)
    props, entry_mask, _ = _forward(spec, state.variables, batch, state.rng, train=False)
    num = mask.sum()
    value = loss_lib.dnf_cross_entropy(
        props, batch["labels"], _weights(spec), pp, mask=mask, entry_mask=entry_mask
    )
    if spec.eval_target == "state":
        counts = metrics_lib.counts_from_state(
            props, batch["state"], pp, spec.num_predicates, mask, entry_mask
        )
    else:
        counts = metrics_lib.counts_from_labels(
            props, batch["labels"], pp, spec.num_predicates, mask, entry_mask
        )
    return {
        "loss": value,
        "loss_sum": value * jnp.maximum(num, 1.0),
        "num_examples": num,
        "counts": counts,
    }


def make_steps(
    config: ml_collections.ConfigDict,
    layout: Layout,
    steps_per_epoch: int,
    loss_weights: np.ndarray | None = None,
    net: nn.Module | None = None,
) -> Steps:
    """``train_step(state, batch) -> (state, metrics)`` and ``eval_step(state, batch) -> metrics``.

    Each is one ``jax.jit`` function (the train step donates the state), compiled once per
    batch shape; configs that agree share the compiled code. Layout arrays and loss
    weights are compile-time constants. Pre and post images run through the model as one
    ``[2B]`` batch; images are normalised inside the step.

    Args:
      config: training config (optimizer values, ``mask_invalid``, ``eval_target``).
      layout: the domain's :class:`Layout`.
      steps_per_epoch: for the learning-rate schedule.
      loss_weights: ``[2, P]`` (pos row, neg row) or None (:func:`resolve_loss_weights`).
      net: the model; default :func:`build_net`.
    """
    if config.eval_target not in ("labels", "state"):
        raise ValueError(
            f"config.eval_target: expected 'labels' or 'state', got {config.eval_target!r}"
        )
    p = layout.num_predicates
    weights = None
    if loss_weights is not None:
        w = np.asarray(loss_weights, np.float32)
        if w.shape != (2, p):
            raise ValueError(f"loss_weights: expected shape [2, {p}], got {w.shape}")
        weights = tuple(tuple(float(v) for v in row) for row in w)
    spec = StepSpec(
        net=build_net(config, layout) if net is None else net,
        optimizer=OptimizerSpec.from_config(config, steps_per_epoch),
        table=tuple(tuple(int(v) for v in row) for row in layout.table),
        prop_predicate=tuple(int(v) for v in layout.prop_predicate),
        prop_combination=tuple(int(v) for v in layout.prop_combination),
        num_predicates=p,
        loss_weights=weights,
        mask_invalid=bool(config.mask_invalid),
        eval_target=str(config.eval_target),
    )
    eval_keys = _TRAIN_KEYS + (("state",) if spec.eval_target == "state" else ())

    def train_step(state: TrainState, batch: Batch) -> tuple[TrainState, dict[str, Any]]:
        return _train_step(state, _select(batch, _TRAIN_KEYS), spec=spec)

    def eval_step(state: TrainState, batch: Batch) -> dict[str, Any]:
        return _eval_step(state, _select(batch, eval_keys), spec=spec)

    return Steps(train_step=train_step, eval_step=eval_step)


_TRAIN_KEYS = ("images", "boxes", "present", "labels", "mask")


def _select(batch: Batch, keys: tuple[str, ...]) -> dict[str, Any]:
    """The entries a step uses (so extra entries neither recompile nor travel to the device)."""
    missing = [k for k in keys if k not in batch and k != "mask"]
    if missing:
        why = " (config.eval_target='state' needs full states)" if "state" in missing else ""
        raise KeyError(f"batch lacks {missing}{why}; it has {sorted(batch)}")
    out = {k: batch[k] for k in keys if k in batch}
    if "mask" not in out:
        out["mask"] = np.ones((np.shape(batch["images"])[0],), np.float32)
    return out


# ---------------------------------------------------------------------------------------
# Fit loop


def shard_batches(mesh: jax.sharding.Mesh, batches: Iterable[Mapping]) -> Iterator[dict]:
    """Puts each batch on ``mesh``, split along its first (batch) axis."""
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    for batch in batches:
        yield jax.device_put(dict(batch), sharding)


def _sharded_source(mesh: jax.sharding.Mesh, source: BatchSource) -> BatchSource:
    return lambda seed: shard_batches(mesh, source(seed))


def epoch_seed(seed: int, epoch: int) -> int:
    """The shuffling seed of epoch ``epoch`` (0-based) of a run seeded ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(epoch)]).generate_state(1)[0])


def _tree_sum(acc: Any, new: Any) -> Any:
    return new if acc is None else jax.tree.map(jnp.add, acc, new)


def _to_host(tree: Any) -> Any:
    return jax.tree.map(lambda x: np.asarray(x), jax.device_get(tree))


def _summary_record(sums: Mapping[str, Any], predicates: tuple[str, ...]) -> dict[str, Any]:
    """Host-side epoch record: mean loss, Overall/Average scores and per-predicate table."""
    sums = _to_host(sums)
    num = float(sums["num_examples"])
    table = metrics_lib.summarize(sums["counts"], predicates)
    return {
        "loss": float(sums["loss_sum"]) / max(num, 1.0),
        "num_examples": int(num),
        "overall_f1": table["Overall"]["f1"],
        "overall_accuracy": table["Overall"]["accuracy"],
        "average_f1": table["Average"]["f1"],
        "metrics": table,
    }


def evaluate(
    steps: Steps, state: TrainState, source: Iterable[Batch], predicates: tuple[str, ...]
) -> dict[str, Any]:
    """Runs ``eval_step`` over ``source``; returns the :func:`_summary_record` of the split."""
    sums = None
    for batch in source:
        m = steps.eval_step(state, batch)
        sums = _tree_sum(sums, {k: m[k] for k in ("loss_sum", "num_examples", "counts")})
    if sums is None:
        raise ValueError("evaluate: the evaluation source yielded no batches")
    return _summary_record(sums, predicates)


class _MetricsLog:
    """JSON lines in ``workdir/metrics.jsonl``; on resume, drops records past the restored step."""

    def __init__(self, path: str, resume_step: int | None) -> None:
        self.path = path
        if resume_step is not None and os.path.exists(path):
            kept = []
            with open(path, encoding="utf-8") as f:
                for line in f:
                    try:
                        if json.loads(line).get("step", 0) <= resume_step:
                            kept.append(line)
                    except json.JSONDecodeError:
                        continue  # a line cut short by the interruption
            with open(path, "w", encoding="utf-8") as f:
                f.writelines(kept)
        elif resume_step is None and os.path.exists(path):
            os.remove(path)

    def write(self, record: Mapping[str, Any]) -> None:
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")


def _check_finite(pending: list[tuple[int, Any]], epoch: int) -> None:
    """Raises NonFiniteLossError naming the first step whose loss or gradient is not finite."""
    if not pending:
        return
    values = jax.device_get([(m["loss"], m["grad_norm"]) for _, m in pending])
    for (step, _), (value, gnorm) in zip(pending, values, strict=True):
        if not (math.isfinite(float(value)) and math.isfinite(float(gnorm))):
            raise NonFiniteLossError(
                f"training diverged at step {step} (epoch {epoch + 1}): loss={float(value)}, "
                f"grad_norm={float(gnorm)}. Lower config.learning_rate or check the batch "
                "(labels, boxes) of that step; the last good checkpoint is kept."
            )


def _json_config(config: ml_collections.ConfigDict) -> dict[str, Any]:
    return json.loads(config.to_json())


def checkpoint_metadata(
    config: ml_collections.ConfigDict,
    layout: Layout,
    *,
    steps_per_epoch: int,
    loss_weights: np.ndarray | None = None,
    backbone_weights_loaded: bool = False,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The JSON metadata saved beside each checkpoint (see :mod:`gp_jax.checkpoint`).

    ``extra`` (e.g. ``{"domain_hash": ...}``) is merged in last and may override keys.
    """
    weights_path = str(config.get("backbone_weights", "") or "")
    out = {
        "format": METADATA_FORMAT,
        "config": _json_config(config),
        **layout.to_json(),
        "backbone_weights": weights_path or None,
        "backbone_weights_loaded": bool(backbone_weights_loaded),
        "loss_weights": None if loss_weights is None else np.asarray(loss_weights).tolist(),
        "steps_per_epoch": int(steps_per_epoch),
        "domain_hash": None,
    }
    if extra:
        out.update(dict(extra))
    return out


def fit(
    config: ml_collections.ConfigDict,
    workdir: str | os.PathLike[str],
    train_source: BatchSource,
    eval_sources: Mapping[str, BatchSource],
    layout: Layout,
    *,
    steps_per_epoch: int,
    label_counts: np.ndarray | None = None,
    metadata: Mapping[str, Any] | None = None,
    net: nn.Module | None = None,
    variables: Mapping[str, Any] | None = None,
    example_batch: Batch | None = None,
    mesh: jax.sharding.Mesh | None = None,
) -> TrainState:
    """Trains ``config.num_epochs`` epochs with per-epoch evaluation and checkpoints.

    Resumes from the latest checkpoint in ``workdir/checkpoints`` if there is one; a run
    interrupted after epoch k and restarted continues exactly as if never stopped (same
    seeds per epoch, same step rng, same optimizer state).

    Args:
      config: training config (:func:`gp_jax.configs.get_config`).
      workdir: output folder: ``checkpoints/``, ``metrics.jsonl``, ``tensorboard/``.
      train_source: ``train_source(epoch_seed) -> iterable of batches`` for one epoch.
      eval_sources: ``{split: source}``, each called with ``config.seed`` every epoch
        ("train" is taken: it names the running metrics of the epoch's training steps).
      layout: the domain's :class:`Layout`.
      steps_per_epoch: number of batches ``train_source`` yields per epoch (schedule).
      label_counts: ``[2, P]`` training label counts (:func:`gp_jax.loss.label_counts`),
        needed for ``config.loss_weighting = "class_balanced"``.
      metadata: extra JSON metadata for the checkpoints (e.g. ``domain_hash``).
      net, variables: a model and initial variables instead of :func:`build_net` and
        random init; without variables, ``config.backbone_weights`` is imported if set.
      example_batch: a batch of the training shapes (only shapes are used); default: the
        first batch of ``train_source(epoch_seed(config.seed, 0))``.
      mesh: a 1-D ``jax.sharding.Mesh`` (axis "batch") to split every batch over its
        devices, the state replicated (data parallelism); None runs on one device.

    Returns:
      The final TrainState.

    Raises:
      NonFiniteLossError: a step produced a non-finite loss or gradient norm.
    """
    import tensorboardX
    from tqdm.auto import tqdm

    from gp_jax import checkpoint as ckpt_lib

    workdir = os.fspath(workdir)
    os.makedirs(workdir, exist_ok=True)
    loss_weights = resolve_loss_weights(config, label_counts)
    net = build_net(config, layout) if net is None else net
    if "train" in eval_sources:
        raise ValueError(
            "fit: eval_sources may not be named 'train' (the running training metrics are); "
            "use e.g. 'train_eval'"
        )
    example = example_batch
    if example is None:
        first_iter = iter(train_source(epoch_seed(config.seed, 0)))
        try:
            example = next(first_iter)
        except StopIteration:
            raise ValueError("fit: the training source yielded no batches") from None
        del first_iter

    manager = ckpt_lib.Checkpointer(
        os.path.join(workdir, "checkpoints"), max_to_keep=config.checkpoint_max_to_keep
    )
    weights_path = str(config.get("backbone_weights", "") or "")
    backbone_loaded = variables is not None or bool(weights_path)
    latest = manager.latest_step()
    start_epoch = 0
    resume_step = None
    if latest is not None:
        # Resume: the abstract target gives optax's state back as its own pytree types.
        template = abstract_train_state(config, layout, example, steps_per_epoch, net)
        state, saved = manager.restore(template, latest)
        if saved.get("propositions") != list(layout.propositions):
            manager.close()
            raise ValueError(
                f"fit: {manager.directory} holds checkpoints of another domain (its "
                "propositions differ from the layout's); use a new workdir"
            )
        backbone_loaded = bool(saved.get("backbone_weights_loaded", backbone_loaded))
        start_epoch = latest
        resume_step = int(state.step)
    else:
        rng = jax.random.PRNGKey(config.seed)
        if variables is None and weights_path:
            from gp_jax import model as model_lib

            init = create_train_state(config, rng, layout, example, steps_per_epoch, net)
            variables = model_lib.weights.load_torchvision(
                weights_path, init.variables, config.model
            )
        elif variables is None and config.get("expect_pretrained", True):
            from gp_jax.model import weights as weights_lib

            weights_lib.warn_missing_weights(config.model)
        state = create_train_state(config, rng, layout, example, steps_per_epoch, net, variables)
    # Restored arrays come back committed to a device, as create_train_state's; jit keys its
    # cache on that, so a resumed run reuses the compiled steps.
    if mesh is None:
        state = jax.device_put(state, jax.local_devices()[0])
    else:
        state = jax.device_put(
            state, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
        )
        train_source = _sharded_source(mesh, train_source)
        eval_sources = {k: _sharded_source(mesh, v) for k, v in eval_sources.items()}
        metadata = {**dict(metadata or {}), "num_devices": int(mesh.size)}
    steps = make_steps(config, layout, steps_per_epoch, loss_weights, net)

    full_metadata = checkpoint_metadata(
        config,
        layout,
        steps_per_epoch=steps_per_epoch,
        loss_weights=loss_weights,
        backbone_weights_loaded=backbone_loaded,
        extra=metadata,
    )
    log = _MetricsLog(os.path.join(workdir, "metrics.jsonl"), resume_step)
    writer = tensorboardX.SummaryWriter(
        os.path.join(workdir, "tensorboard"), purge_step=resume_step
    )
    log_every = max(1, int(config.log_every_steps))
    try:
        for epoch in range(start_epoch, int(config.num_epochs)):
            sums = None
            pending: list[tuple[int, Any]] = []
            step = epoch_start_step = int(state.step)
            bar = tqdm(
                train_source(epoch_seed(config.seed, epoch)),
                total=steps_per_epoch,
                desc=f"epoch {epoch + 1}/{config.num_epochs}",
                disable=not config.progress,
                leave=False,
            )
            for batch in bar:
                state, m = steps.train_step(state, batch)
                step += 1
                pending.append((step, m))
                sums = _tree_sum(sums, {k: m[k] for k in ("loss_sum", "num_examples", "counts")})
                if step % log_every == 0:
                    _check_finite(pending, epoch)
                    last = _to_host({k: m[k] for k in ("loss", "grad_norm", "learning_rate")})
                    record = {"kind": "train_step", "epoch": epoch + 1, "step": step}
                    record.update({k: float(v) for k, v in last.items()})
                    log.write(record)
                    for k, v in last.items():
                        writer.add_scalar(f"train/{k}", float(v), step)
                    bar.set_postfix(loss=f"{record['loss']:.4f}")
                    pending = []
            _check_finite(pending, epoch)
            if sums is None:
                raise ValueError(
                    f"fit: the training source yielded no batches in epoch {epoch + 1}"
                )
            taken = step - int(epoch_start_step)
            if taken != steps_per_epoch:
                warnings.warn(
                    f"fit: epoch {epoch + 1} had {taken} batches, steps_per_epoch is "
                    f"{steps_per_epoch}: the learning-rate schedule assumes the latter",
                    stacklevel=2,
                )
            records = {"train": _summary_record(sums, layout.predicates)}
            for name, source in eval_sources.items():
                records[name] = evaluate(steps, state, source(config.seed), layout.predicates)
            for name, rec in records.items():
                log.write({"kind": "epoch", "split": name, "epoch": epoch + 1, "step": step, **rec})
                for k in ("loss", "overall_f1", "overall_accuracy", "average_f1"):
                    writer.add_scalar(f"{name}/{k}", rec[k], step)
            writer.flush()
            manager.save(epoch + 1, state, {**full_metadata, "epoch": epoch + 1})
    finally:
        writer.close()
        manager.close()
    return state
