"""Train state and the jit-compiled train / eval steps (docs/design.md section 4).

Axis names: B batch, H W image size, O objects, C combinations, M max arity, P predicates,
N propositions.

The domain enters as a :class:`gp_jax.pddl.combos.Layout` (names plus index arrays, from
``Layout.from_pddl`` or the checkpoint metadata); training never needs a ``Pddl`` object.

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

``config.absent_objects`` decides the propositions of an invalid combination (an argument
without a box in that image): "mask" (default) counts them neither in the loss nor in the
metrics; "score" (the original code's) trains and scores them on the network's zero features
for the absent argument, with the action's labels as usual.

``config.constraint_weight`` (default 0: no term) adds that weight times
:func:`gp_jax.loss.constraint_loss`, the expected number of the domain's ground axiom
clauses each example's images break, to the objective; the clauses (:class:`gp_jax.loss.Clauses`)
come from the caller (:func:`setup`'s ``clauses``), and the step metrics gain ``constraint``
(its per-example mean, unweighted).

``config.loss_reduction`` is what is differentiated: "mean" (default) the loss averaged over
the real examples of the batch, "sum" (the original code's) summed over them, so gradient
clipping sees a batch-size times larger gradient. The logged ``loss`` is the per-example mean
either way.

Step metrics are device values: ``loss`` (mean over real examples), ``loss_sum``,
``num_examples``, ``grad_norm``, ``learning_rate`` (train only) and ``counts``
(:data:`gp_jax.metrics.Counts`, summed over the batch); the eval step's also hold the rows'
``logits`` and ``valid`` ``[B, 2, N]`` (:func:`gp_jax.train.evaluate_outputs`).

Compiled code is shared: steps are module-level ``jax.jit`` functions whose static part
is a hashable :class:`StepSpec`, so equal configs (e.g. an interrupted and a resumed
run, or several experiments in one process) compile once per batch shape.

The config enters here once: :func:`setup` reads it (the net, the loss weights, the
optimizer spec, the backbone's weights file) into a :class:`TrainSetup`, which holds only
derived values; the state, its abstract twin and the steps are made from that object
(``create_train_state``, ``make_steps``, ... are the same from a config, for callers that
need one of them alone).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Mapping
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
from gp_jax.pddl.combos import Layout
from gp_jax.train.optimizer import OptimizerSpec

__all__ = [
    "Batch",
    "StepSpec",
    "Steps",
    "TrainSetup",
    "TrainState",
    "abstract_train_state",
    "build_net",
    "create_train_state",
    "make_steps",
    "resolve_loss_weights",
    "restore_template",
    "setup",
]

Batch = Mapping[str, Any]


class TrainState(struct.PyTreeNode):
    """Everything that changes during training: a pytree of arrays, checkpointed whole.

    The model and optimizer are not part of it: they are rebuilt from the config (a
    :class:`StepSpec`), so equal configs share compiled steps.

    Attributes:
      step: int32 scalar, optimizer steps taken.
      params: model parameters (``variables["params"]``).
      batch_stats: BatchNorm statistics (``variables["batch_stats"]``, ``{}`` if none).
        Frozen layers (the backbone) keep theirs fixed; trainable head layers update them.
      opt_state: optax state of :meth:`OptimizerSpec.build`'s optimizer.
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


LOSS_REDUCTIONS = ("mean", "sum")


def absent_objects(config: ml_collections.ConfigDict) -> str:
    """``config.absent_objects``, checked ("mask" for configs written before the option)."""
    from gp_jax import model as model_lib

    mode = str(config.get("absent_objects", "mask"))
    if mode not in model_lib.ABSENT_MODES:
        raise ValueError(
            f"config.absent_objects: expected one of {model_lib.ABSENT_MODES}, got {mode!r}"
        )
    return mode


def build_net(config: ml_collections.ConfigDict, layout: Layout) -> nn.Module:
    """The ``PredicateNet`` of ``config.model`` with P outputs, ``config.absent_objects``, and
    computing in ``config.dtype`` ("float32" when the config has none; parameters are float32
    either way)."""
    from gp_jax import model as model_lib

    dtype = model_lib.compute_dtype(str(config.get("dtype", "float32")))
    return model_lib.build_model(
        config.model,
        num_predicates=layout.num_predicates,
        absent=absent_objects(config),
        dtype=dtype,
    )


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


def _init(net: nn.Module, rng, images, boxes, present, table):
    return net.init(rng, images, boxes, present, table, train=False)


# Jitted and cached per (equal) module: eager init of a ResNet is far slower to run. Init
# runs once, so on CPU it compiles at LLVM level 1: a tiny ResNet's init compiles in 5.5 s
# instead of 27 s (2 cores), to bitwise the same variables (checked for the tiny ResNet and
# DINOv2), unless XLA_FLAGS sets a level. Under a trace (`abstract_state`'s eval_shape)
# nothing compiles, and jax refuses compiler options on a nested jit.
_init_jit = jax.jit(_init, static_argnums=0)
_init_jit_cpu = jax.jit(
    _init, static_argnums=0, compiler_options={"xla_backend_optimization_level": 1}
)


def _init_variables(net: nn.Module, rng, images, boxes, present, table):
    chosen = "xla_backend_optimization_level" in os.environ.get("XLA_FLAGS", "")
    traced = any(isinstance(x, jax.core.Tracer) for x in (rng, images, boxes, present, table))
    if jax.default_backend() == "cpu" and not chosen and not traced:
        return _init_jit_cpu(net, rng, images, boxes, present, table)
    return _init_jit(net, rng, images, boxes, present, table)


@dataclasses.dataclass(frozen=True)
class BackboneWeights:
    """The weights file a fresh state's backbone starts from, read from the config.

    Attributes:
      path: ``config.backbone_weights`` ("" for none).
      arch: ``config.model.backbone.arch`` (which importer; named in errors).
      frozen: ``config.model.backbone.frozen`` (named in the missing-weights warning).
      expect: ``config.expect_pretrained``: without a file, warn loudly.
    """

    path: str
    arch: str
    frozen: bool
    expect: bool

    @classmethod
    def from_config(cls, config: ml_collections.ConfigDict) -> BackboneWeights:
        model = config.get("model", None)  # None: a net given in its place
        return cls(
            path=str(config.get("backbone_weights", "") or ""),
            arch="" if model is None else str(model.backbone.arch),
            frozen=model is not None and bool(model.backbone.get("frozen", False)),
            expect=bool(config.get("expect_pretrained", True)),
        )

    def load(self, variables: Any) -> Any:
        """``variables`` with the file's backbone imported, or a loud warning without one."""
        from gp_jax.model import dinov2
        from gp_jax.model import weights as weights_lib

        if self.path and dinov2.is_dinov2(self.arch):
            from gp_jax.model import dinov2_weights

            return dinov2_weights.load_dinov2(self.path, variables, arch=self.arch)
        if self.path:
            return weights_lib.load_torchvision(self.path, variables, arch=self.arch)
        if self.expect:
            weights_lib.warn_missing_weights(arch=self.arch, frozen=self.frozen)
        return variables


@dataclasses.dataclass(frozen=True, eq=False)
class TrainSetup:
    """A run's model, optimizer and steps, read from its config once (:func:`setup`): the
    state, its abstract twin and the steps are made from it, never from the config again.

    Attributes:
      spec: the steps' static part (net, optimizer spec, layout, loss weights, modes).
      loss_weights: ``[2, P]`` as resolved (unrounded, for the checkpoint metadata) or None.
      backbone: the weights file a fresh state's backbone starts from.
    """

    spec: StepSpec
    loss_weights: np.ndarray | None
    backbone: BackboneWeights

    @property
    def net(self) -> nn.Module:
        return self.spec.net

    @property
    def layout(self) -> Layout:
        return self.spec.layout

    @property
    def normalization(self) -> dict[str, list[float]]:
        """``{"mean", "std"}`` per RGB channel the net normalises pixels with (the checkpoint
        metadata's, which inference applies too)."""
        from gp_jax import model as model_lib

        net = self.spec.net
        return {
            "mean": [float(v) for v in getattr(net, "pixel_mean", model_lib.IMAGENET_MEAN)],
            "std": [float(v) for v in getattr(net, "pixel_std", model_lib.IMAGENET_STD)],
        }

    def init_state(
        self,
        rng: jax.Array,
        example_batch: Batch,
        variables: Mapping[str, Any] | None = None,
        *,
        pretrained: bool = False,
    ) -> TrainState:
        """Initialises the model and optimizer.

        Args:
          rng: a PRNG key (raw uint32 ``[2]`` or typed).
          example_batch: a batch (or arrays of the same shapes); only shapes are used.
          variables: initial variables; default ``net.init``.
          pretrained: without ``variables``, import the backbone's weights file into the
            initialised ones (or warn when the config expects weights and names none).
        """
        layout = self.spec.layout
        if jax.dtypes.issubdtype(rng.dtype, jax.dtypes.prng_key):
            rng = jax.random.key_data(rng)  # raw uint32 keys checkpoint as plain arrays
        init_rng, state_rng = jax.random.split(rng)
        if variables is None:
            images, boxes, present = _split_images(example_batch)
            variables = _init_variables(
                self.spec.net,
                init_rng,
                jnp.zeros((1, *images.shape[1:]), jnp.float32),
                boxes[:1],
                present[:1],
                jnp.asarray(layout.table),
            )
            if pretrained:
                variables = self.backbone.load(variables)
        variables = dict(variables)
        params = variables["params"]
        tx = self.spec.optimizer.build(params)
        state = TrainState(
            step=jnp.zeros((), jnp.int32),
            params=params,
            batch_stats=variables.get("batch_stats", {}),
            opt_state=tx.init(params),
            rng=state_rng,
        )
        # Committed like a restored state, so fresh and resumed runs share the compiled steps.
        return jax.device_put(state, jax.local_devices()[0])

    def abstract_state(self, example_batch: Batch) -> TrainState:
        """The TrainState's structure with ``jax.ShapeDtypeStruct`` leaves, computed without
        running (or compiling) the initialisers: the target for restoring a checkpoint."""
        shapes = {
            k: jax.ShapeDtypeStruct(np.shape(v), np.asarray(v).dtype)
            for k, v in example_batch.items()
            if k in ("images", "boxes", "present")
        }
        return jax.eval_shape(
            lambda rng, b: self.init_state(rng, b),
            jax.ShapeDtypeStruct((2,), jnp.uint32),
            shapes,
        )

    def restore_template(self) -> TrainState:
        """The abstract TrainState to restore a checkpoint into, for any image size (parameter
        shapes do not depend on it)."""
        o = len(self.spec.layout.objects)
        shapes = {
            "images": np.zeros((1, 2, 32, 32, 3), np.uint8),
            "boxes": np.zeros((1, 2, o, 4), np.float32),
            "present": np.ones((1, 2, o), bool),
        }
        return self.abstract_state(shapes)

    def steps(self) -> Steps:
        """``train_step(state, batch) -> (state, metrics)`` and ``eval_step(state, batch) ->
        metrics`` (:func:`make_steps`)."""
        spec = self.spec
        if spec.constraint_weight > 0.0 and spec.clauses is None:
            raise ValueError(
                f"config.constraint_weight={spec.constraint_weight} needs the domain's axiom "
                "clauses, and this run has none (records without the domain text: rebuild "
                "them with python -m data_prep.build_shards)"
            )
        eval_keys = _TRAIN_KEYS + (("state",) if spec.eval_target == "state" else ())

        def train_step(state: TrainState, batch: Batch) -> tuple[TrainState, dict[str, Any]]:
            return _train_step(state, _select(batch, _TRAIN_KEYS), spec=spec)

        def eval_step(state: TrainState, batch: Batch) -> dict[str, Any]:
            return _eval_step(state, _select(batch, eval_keys), spec=spec)

        return Steps(train_step=train_step, eval_step=eval_step)


def setup(
    config: ml_collections.ConfigDict,
    layout: Layout,
    steps_per_epoch: int,
    label_counts: np.ndarray | None = None,
    net: nn.Module | None = None,
    clauses: loss_lib.Clauses | None = None,
) -> TrainSetup:
    """The one reading of a training config: the net (:func:`build_net`, unless given), the
    loss weights of ``config.loss_weighting`` from the training split's ``label_counts``
    ``[2, P]`` (:func:`resolve_loss_weights`), the optimizer spec, the modes and the
    backbone's weights file, checked. ``clauses``: the domain's ground axiom clauses over
    ``layout.propositions``, which ``config.constraint_weight > 0`` needs."""
    weights = resolve_loss_weights(config, label_counts)
    return _setup(config, layout, steps_per_epoch, weights, net, clauses)


def _setup(
    config: ml_collections.ConfigDict,
    layout: Layout,
    steps_per_epoch: int,
    loss_weights: np.ndarray | None,
    net: nn.Module | None,
    clauses: loss_lib.Clauses | None = None,
) -> TrainSetup:
    """:func:`setup` with the loss weights given (``[2, P]`` or None)."""
    if config.eval_target not in ("labels", "state"):
        raise ValueError(
            f"config.eval_target: expected 'labels' or 'state', got {config.eval_target!r}"
        )
    reduction = str(config.get("loss_reduction", "mean"))
    if reduction not in LOSS_REDUCTIONS:
        raise ValueError(
            f"config.loss_reduction: expected one of {LOSS_REDUCTIONS}, got {reduction!r}"
        )
    p = layout.num_predicates
    weights = None
    if loss_weights is not None:
        w = np.asarray(loss_weights, np.float32)
        if w.shape != (2, p):
            raise ValueError(f"loss_weights: expected shape [2, {p}], got {w.shape}")
        weights = tuple(tuple(float(v) for v in row) for row in w)
    constraint = float(config.get("constraint_weight", 0.0))  # 0 for configs before the key
    if not (np.isfinite(constraint) and constraint >= 0.0):
        raise ValueError(f"config.constraint_weight: expected a number >= 0, got {constraint}")
    if (
        constraint > 0.0
        and clauses is not None
        and (clauses.num_propositions != layout.num_propositions)
    ):
        raise ValueError(
            f"clauses over {clauses.num_propositions} propositions, the layout has "
            f"{layout.num_propositions}"
        )
    spec = StepSpec(
        net=build_net(config, layout) if net is None else net,
        optimizer=OptimizerSpec.from_config(config, steps_per_epoch),
        layout=layout,
        loss_weights=weights,
        absent_objects=absent_objects(config),
        loss_reduction=reduction,
        eval_target=str(config.eval_target),
        constraint_weight=constraint,
        clauses=clauses if constraint > 0.0 else None,
    )
    return TrainSetup(spec, loss_weights, BackboneWeights.from_config(config))


def create_train_state(
    config: ml_collections.ConfigDict,
    rng: jax.Array,
    layout: Layout,
    example_batch: Batch,
    steps_per_epoch: int,
    net: nn.Module | None = None,
    variables: Mapping[str, Any] | None = None,
    *,
    pretrained: bool = False,
) -> TrainState:
    """Initialises the model and optimizer (:meth:`TrainSetup.init_state` of the config).

    Args:
      config: training config (:func:`gp_jax.configs.get_config`).
      rng: a PRNG key (raw uint32 ``[2]`` or typed).
      layout: the domain's :class:`gp_jax.pddl.combos.Layout`.
      example_batch: a batch (or arrays of the same shapes); only shapes are used.
      steps_per_epoch: for the learning-rate schedule.
      net: the model; default :func:`build_net`.
      variables: initial variables; default ``net.init``.
      pretrained: without ``variables``, import ``config.backbone_weights`` into the
        initialised ones (or warn when the config expects weights and names none).
    """
    return _setup(config, layout, steps_per_epoch, None, net).init_state(
        rng, example_batch, variables, pretrained=pretrained
    )


def abstract_train_state(
    config: ml_collections.ConfigDict,
    layout: Layout,
    example_batch: Batch,
    steps_per_epoch: int,
    net: nn.Module | None = None,
) -> TrainState:
    """:meth:`TrainSetup.abstract_state` of the config: the restore target of a checkpoint."""
    return _setup(config, layout, steps_per_epoch, None, net).abstract_state(example_batch)


def restore_template(
    config: ml_collections.ConfigDict,
    layout: Layout,
    steps_per_epoch: int,
    net: nn.Module | None = None,
) -> TrainState:
    """:meth:`TrainSetup.restore_template` of the config: the abstract TrainState to restore a
    checkpoint into, for any image size (parameter shapes do not depend on it)."""
    return _setup(config, layout, steps_per_epoch, None, net).restore_template()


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
    layout: Layout
    loss_weights: tuple[tuple[float, ...], ...] | None
    absent_objects: str
    loss_reduction: str
    eval_target: str
    constraint_weight: float = 0.0
    clauses: loss_lib.Clauses | None = None  # set when constraint_weight > 0

    def __post_init__(self) -> None:
        # jit hashes static arguments on every call: compute the hash once.
        fields = tuple(getattr(self, f.name) for f in dataclasses.fields(self))
        object.__setattr__(self, "_hash", hash(fields))

    def __hash__(self) -> int:
        return self._hash  # type: ignore[attr-defined]


def _forward(spec: StepSpec, variables, batch: Batch, rng, train: bool):
    """-> logits_props [B, 2, N], entry_mask [B, 2, N] | None, valid [B, 2, N] (scored: no
    absent argument), new batch_stats."""
    from gp_jax import model as model_lib

    images, boxes, present = _split_images(batch)
    b = images.shape[0] // 2
    image_mask = jnp.repeat(_batch_mask(batch) > 0, 2)  # [2B], pre and post adjacent
    props, valid, batch_stats = model_lib.proposition_logits(
        spec.net, variables, images, boxes, present, spec.layout, train=train, rng=rng,
        image_mask=image_mask,
    )  # fmt: skip
    props = props.reshape((b, 2, props.shape[-1]))  # [B, 2, N]
    valid = jnp.broadcast_to(valid, (2 * b, props.shape[-1])).reshape(props.shape)
    entry_mask = valid if spec.absent_objects == "mask" else None
    return props, entry_mask, valid, batch_stats


def _batch_mask(batch: Batch) -> jax.Array:
    return jnp.asarray(batch["mask"], jnp.float32)


def _weights(spec: StepSpec):
    return None if spec.loss_weights is None else np.asarray(spec.loss_weights, np.float32)


@functools.partial(jax.jit, static_argnames="spec", donate_argnums=0)
def _train_step(state: TrainState, batch: Batch, *, spec: StepSpec):
    mask = _batch_mask(batch)
    rng, step_rng = jax.random.split(state.rng)
    tx = spec.optimizer.build(state.params)
    pp = spec.layout.prop_predicate

    def loss_fn(params):
        variables = {**state.variables, "params": params}
        props, entry_mask, _, new_stats = _forward(spec, variables, batch, step_rng, train=True)
        objective = loss_lib.dnf_cross_entropy(
            props, batch["labels"], _weights(spec), pp, mask=mask, entry_mask=entry_mask,
            reduction=spec.loss_reduction,
        )  # fmt: skip
        constraint = None
        if spec.constraint_weight > 0.0:  # static: the default step is today's exactly
            constraint = loss_lib.constraint_loss(
                props, spec.clauses, mask=mask, entry_mask=entry_mask,
                reduction=spec.loss_reduction,
            )  # fmt: skip
            objective = objective + spec.constraint_weight * constraint
        return objective, (props, entry_mask, new_stats, constraint)

    (objective, (props, entry_mask, new_stats, constraint)), grads = jax.value_and_grad(
        loss_fn, has_aux=True
    )(state.params)
    updates, opt_state = tx.update(grads, state.opt_state, state.params)
    params = optax.apply_updates(state.params, updates)
    num = mask.sum()
    if spec.loss_reduction == "sum":
        value, total = objective / jnp.maximum(num, 1.0), objective
    else:
        value, total = objective, objective * jnp.maximum(num, 1.0)
    metrics = {
        "loss": value,
        "loss_sum": total,
        "num_examples": num,
        "grad_norm": optax.tree.norm(grads),
        "learning_rate": spec.optimizer.schedule()(state.step),
        "counts": metrics_lib.counts_from_labels(
            props, batch["labels"], pp, spec.layout.num_predicates, mask, entry_mask
        ),
    }
    if constraint is not None:  # per real example, unweighted, whatever the reduction
        metrics["constraint"] = (
            constraint / jnp.maximum(num, 1.0) if spec.loss_reduction == "sum" else constraint
        )
    new_state = state.replace(
        step=state.step + 1, params=params, batch_stats=new_stats, opt_state=opt_state, rng=rng
    )
    return new_state, metrics


@functools.partial(jax.jit, static_argnames="spec")
def _eval_step(state: TrainState, batch: Batch, *, spec: StepSpec):
    mask = _batch_mask(batch)
    pp = spec.layout.prop_predicate
    props, entry_mask, valid, _ = _forward(spec, state.variables, batch, state.rng, train=False)
    num = mask.sum()
    value = loss_lib.dnf_cross_entropy(
        props, batch["labels"], _weights(spec), pp, mask=mask, entry_mask=entry_mask
    )
    out = {"loss": value, "loss_sum": value * jnp.maximum(num, 1.0), "num_examples": num}
    # per row too, for what scores the final state beyond the counts (calibration, decoding)
    out["logits"], out["valid"] = props, valid
    if spec.eval_target == "state":
        out["counts"] = metrics_lib.counts_from_state(
            props, batch["state"], pp, spec.layout.num_predicates, mask, entry_mask
        )
        # per proposition too: the full-state scores of subsets and the errors per proposition
        out["prop_counts"] = metrics_lib.proposition_counts_from_state(
            props, batch["state"], mask, entry_mask
        )
    else:
        out["counts"] = metrics_lib.counts_from_labels(
            props, batch["labels"], pp, spec.layout.num_predicates, mask, entry_mask
        )
    return out


def make_steps(
    config: ml_collections.ConfigDict,
    layout: Layout,
    steps_per_epoch: int,
    loss_weights: np.ndarray | None = None,
    net: nn.Module | None = None,
    clauses: loss_lib.Clauses | None = None,
) -> Steps:
    """``train_step(state, batch) -> (state, metrics)`` and ``eval_step(state, batch) -> metrics``.

    Each is one ``jax.jit`` function (the train step donates the state), compiled once per
    batch shape; configs that agree share the compiled code. Layout arrays and loss
    weights are compile-time constants. Pre and post images run through the model as one
    ``[2B]`` batch; images are normalised inside the step.

    Args:
      config: training config (optimizer values, ``absent_objects``, ``loss_reduction``,
        ``eval_target``).
      layout: the domain's :class:`Layout`.
      steps_per_epoch: for the learning-rate schedule.
      loss_weights: ``[2, P]`` (pos row, neg row) or None (:func:`resolve_loss_weights`).
      net: the model; default :func:`build_net`.
      clauses: the domain's ground axiom clauses (``config.constraint_weight > 0`` needs them).
    """
    return _setup(config, layout, steps_per_epoch, loss_weights, net, clauses).steps()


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
