"""Training (docs/design.md section 4): state and steps, the optimizer, the fit loop.

* :mod:`gp_jax.train.steps`: ``TrainState``, the jitted ``train_step`` / ``eval_step``;
  :func:`setup` reads a config once into a ``TrainSetup`` (net, loss weights, optimizer
  spec, weights file) that makes the state and the steps (``create_train_state``,
  ``make_steps``, ... do the same from a config);
* :mod:`gp_jax.train.optimizer`: AdamW with step decay and clipping;
* :mod:`gp_jax.train.loop`: :func:`fit` (epochs, evaluation, checkpoints, metrics.jsonl,
  TensorBoard, resume) and the checkpoint metadata;
* :mod:`gp_jax.train.distributed`: several processes (hosts): the process group, the global
  mesh, per-process input, global batches, the replicated state.

Usage::

    layout = Layout.from_pddl(pddl)                      # gp_jax.pddl.combos
    run = setup(config, layout, steps_per_epoch, label_counts)
    steps, state = run.steps(), run.init_state(rng, example_batch)
    state, m = steps.train_step(state, batch)     # one jitted function, state donated
    m = steps.eval_step(state, batch)             # one jitted function
    # or all of it, with checkpoints, logs and resume:
    result = fit(config, workdir, lambda epoch: ..., {"val": lambda _: ...}, layout,
                 steps_per_epoch=S, final_sources={"test": lambda _: ...})
    result.state, result.steps, result.history, result.final["test"]
"""

from gp_jax.train.loop import (
    METADATA_FORMAT,
    OUTPUTS,
    BatchSource,
    Evaluator,
    FitResult,
    NonFiniteLossError,
    checkpoint_metadata,
    evaluate,
    evaluate_outputs,
    fit,
    read_metrics,
    shard_batches,
)
from gp_jax.train.optimizer import OptimizerSpec, learning_rate_schedule
from gp_jax.train.steps import (
    Batch,
    Steps,
    StepSpec,
    TrainSetup,
    TrainState,
    abstract_train_state,
    build_net,
    create_train_state,
    make_steps,
    resolve_loss_weights,
    restore_template,
    setup,
)

__all__ = [
    "METADATA_FORMAT",
    "OUTPUTS",
    "Batch",
    "BatchSource",
    "Evaluator",
    "FitResult",
    "NonFiniteLossError",
    "OptimizerSpec",
    "StepSpec",
    "Steps",
    "TrainSetup",
    "TrainState",
    "abstract_train_state",
    "build_net",
    "checkpoint_metadata",
    "create_train_state",
    "evaluate",
    "evaluate_outputs",
    "fit",
    "learning_rate_schedule",
    "make_steps",
    "read_metrics",
    "resolve_loss_weights",
    "restore_template",
    "setup",
    "shard_batches",
]
