"""Training (docs/design.md section 4): state and steps, the optimizer, the fit loop.

* :mod:`gp_jax.train.steps`: ``TrainState``, ``create_train_state``, the jitted
  ``train_step`` / ``eval_step`` (:func:`make_steps`);
* :mod:`gp_jax.train.optimizer`: AdamW with step decay and clipping;
* :mod:`gp_jax.train.loop`: :func:`fit` (epochs, evaluation, checkpoints, metrics.jsonl,
  TensorBoard, resume) and the checkpoint metadata;
* :mod:`gp_jax.train.distributed`: several processes (hosts): the process group, the global
  mesh, per-process input, global batches, the replicated state.

Usage::

    layout = Layout.from_pddl(pddl)                      # gp_jax.pddl.combos
    steps = make_steps(config, layout, steps_per_epoch, loss_weights)
    state = create_train_state(config, rng, layout, example_batch, steps_per_epoch)
    state, m = steps.train_step(state, batch)     # one jitted function, state donated
    m = steps.eval_step(state, batch)             # one jitted function
    # or all of it, with checkpoints, logs and resume:
    result = fit(config, workdir, lambda epoch: ..., {"val": lambda _: ...}, layout,
                 steps_per_epoch=S, final_sources={"test": lambda _: ...})
    result.state, result.steps, result.history, result.final["test"]
"""

from gp_jax.train.loop import (
    METADATA_FORMAT,
    BatchSource,
    Evaluator,
    FitResult,
    NonFiniteLossError,
    checkpoint_metadata,
    evaluate,
    fit,
    read_metrics,
    shard_batches,
)
from gp_jax.train.optimizer import OptimizerSpec, learning_rate_schedule, make_optimizer
from gp_jax.train.steps import (
    Batch,
    Steps,
    StepSpec,
    TrainState,
    abstract_train_state,
    build_net,
    create_train_state,
    make_steps,
    resolve_loss_weights,
    restore_template,
)

__all__ = [
    "METADATA_FORMAT",
    "Batch",
    "BatchSource",
    "Evaluator",
    "FitResult",
    "NonFiniteLossError",
    "OptimizerSpec",
    "StepSpec",
    "Steps",
    "TrainState",
    "abstract_train_state",
    "build_net",
    "checkpoint_metadata",
    "create_train_state",
    "evaluate",
    "fit",
    "learning_rate_schedule",
    "make_optimizer",
    "make_steps",
    "read_metrics",
    "resolve_loss_weights",
    "restore_template",
    "shard_batches",
]
