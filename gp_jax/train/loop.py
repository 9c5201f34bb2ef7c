"""The fit loop: epochs of jitted steps, per-epoch evaluation, checkpoints, logs, resume.

``fit`` writes, under its workdir: ``checkpoints/<epoch>`` (:mod:`gp_jax.checkpoint`, with
the metadata of :func:`checkpoint_metadata`), ``metrics.jsonl`` (one JSON object a line:
``{"kind": "train_step", "epoch", "step", "loss", "grad_norm", "learning_rate"}`` every
``config.log_every_steps`` steps and ``{"kind": "epoch", "split", "epoch", "step", ...}``
per split and epoch: "train" the running counts of the epoch's steps (with ``loss``,
``overall_f1``, ``overall_accuracy``, ``average_f1``, ``metrics`` and the epoch's training
``seconds``), each ``eval_sources`` split likewise, and each ``evaluators`` entry with what
it returns) and ``tensorboard/`` (tensorboardX events of the same scalars). On resume, log
records past the restored step are dropped, so the log reads as one run; a fresh run (no
checkpoint yet) starts a new ``metrics.jsonl``. :func:`read_metrics` reads it back. While it
runs, ``fit`` holds the workdir (``run.lock``, :mod:`gp_jax.workdir`): a second run into it
is refused before it writes anything.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from gp_jax import loss as loss_lib
from gp_jax import metrics as metrics_lib
from gp_jax import model as model_lib
from gp_jax import workdir as workdir_lib
from gp_jax.pddl.combos import Layout
from gp_jax.train import distributed
from gp_jax.train.steps import Batch, Steps, TrainState, setup

__all__ = [
    "METADATA_FORMAT",
    "BatchSource",
    "Evaluator",
    "FitResult",
    "NonFiniteLossError",
    "OUTPUTS",
    "checkpoint_metadata",
    "evaluate",
    "evaluate_outputs",
    "fit",
    "read_metrics",
    "shard_batches",
]

METADATA_FORMAT = "gp_jax.train/1"
# The batches of one epoch, called with the epoch (0-based; shuffling, keyframe draws), or
# with None for a fixed evaluation view (the same batches every epoch).
BatchSource = Callable[[int | None], Iterable[Batch]]
# An evaluation of the state with the run's compiled steps: returns a record of the split it
# measures (its float entries go to TensorBoard too).
Evaluator = Callable[[TrainState, Steps], Mapping[str, Any]]
METRICS_FILE = "metrics.jsonl"
# The key of an evaluator record's arrays (per-row outputs, :func:`evaluate_outputs`): kept in
# FitResult.final, never logged.
OUTPUTS = "outputs"


@dataclasses.dataclass(frozen=True)
class FitResult:
    """What :func:`fit` leaves its caller.

    state: the final TrainState.
    steps: the run's compiled steps (the ones the training used).
    history: every ``metrics.jsonl`` record of the run, in memory (a resumed run's earlier
      epochs included, as the file holds them).
    final: ``{split: record}`` of the ``final_sources`` and ``final_evaluators``, each with
      its evaluation ``seconds`` (and the :data:`OUTPUTS` an evaluator returned).
    start_step: the step training started from (0, or the restored checkpoint's).
    train_seconds: the wall time of the training epochs and their evaluations.
    """

    state: TrainState
    steps: Steps
    history: list[dict[str, Any]]
    final: dict[str, dict[str, Any]]
    start_step: int
    train_seconds: float

    def epochs(self, split: str) -> dict[int, dict[str, Any]]:
        """``{epoch: record}`` of one split's per-epoch records (the latest of each epoch)."""
        return {
            r["epoch"]: r for r in self.history if r.get("kind") == "epoch" and r["split"] == split
        }


class NonFiniteLossError(FloatingPointError):
    """Raised by :func:`fit` when a training step produced a NaN or infinite loss/gradient."""


def shard_batches(mesh: jax.sharding.Mesh, batches: Iterable[Mapping]) -> Iterator[dict]:
    """Puts each batch on ``mesh``, split along its first (batch) axis; with several
    processes each batch is this process's rows of the global batch
    (:func:`gp_jax.train.distributed.global_batch`)."""
    for batch in batches:
        yield distributed.global_batch(mesh, batch)


def _sharded_source(mesh: jax.sharding.Mesh, source: BatchSource) -> BatchSource:
    return lambda epoch: shard_batches(mesh, source(epoch))


def _tree_sum(acc: Any, new: Any) -> Any:
    return new if acc is None else jax.tree.map(jnp.add, acc, new)


def _to_host(tree: Any) -> Any:
    return jax.tree.map(lambda x: np.asarray(x), jax.device_get(tree))


def _summary_record(sums: Mapping[str, Any], predicates: tuple[str, ...]) -> dict[str, Any]:
    """Host-side epoch record: mean loss, Overall/Average scores and per-predicate table."""
    sums = _to_host(sums)
    num = float(sums["num_examples"])
    table = metrics_lib.summarize(sums["counts"], predicates)
    record = {
        "loss": float(sums["loss_sum"]) / max(num, 1.0),
        "num_examples": int(num),
        "overall_f1": table["Overall"]["f1"],
        "overall_accuracy": table["Overall"]["accuracy"],
        "average_f1": table["Average"]["f1"],
        "metrics": table,
    }
    if "prop_counts" in sums:  # eval_target "state": the confusion of every proposition [N]
        record["proposition_counts"] = {k: v.tolist() for k, v in sums["prop_counts"].items()}
    return record


def evaluate(
    steps: Steps, state: TrainState, source: Iterable[Batch], predicates: tuple[str, ...]
) -> dict[str, Any]:
    """Runs ``eval_step`` over ``source``; returns the :func:`_summary_record` of the split
    (with ``proposition_counts``, ``{"tp", "fp", "fn", "tn"}`` lists ``[N]``, when the steps
    score against full states)."""
    return _evaluate(steps, state, source, predicates, keep_rows=False)[0]


def evaluate_outputs(
    steps: Steps, state: TrainState, source: Iterable[Batch], predicates: tuple[str, ...]
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """:func:`evaluate`, and what the same pass computed for every real row (E of them), on
    the host: ``logits float32 [E, 2, N]``, ``valid bool [E, 2, N]`` (scored: no absent
    argument), ``labels bool [E, 2, 2, N]``, ``boxes [E, 2, O, 4]``, ``present [E, 2, O]``
    and, when the batches carry it, ``state bool [E, 2, N]``. One process only (the rows of
    a multi-process batch are not all on this host)."""
    return _evaluate(steps, state, source, predicates, keep_rows=True)


def _evaluate(
    steps: Steps,
    state: TrainState,
    source: Iterable[Batch],
    predicates: tuple[str, ...],
    keep_rows: bool,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    sums = None
    rows: dict[str, list[np.ndarray]] = {}
    for batch in source:
        m = steps.eval_step(state, batch)
        keys = ("loss_sum", "num_examples", "counts", "prop_counts")
        sums = _tree_sum(sums, {k: m[k] for k in keys if k in m})
        if keep_rows:
            real = np.asarray(batch["mask"]) > 0
            for k in ("logits", "valid"):
                rows.setdefault(k, []).append(np.asarray(m[k])[real])
            for k in ("labels", "boxes", "present", "state"):
                if k in batch:
                    rows.setdefault(k, []).append(np.asarray(batch[k])[real])
    if sums is None:
        raise ValueError("evaluate: the evaluation source yielded no batches")
    return _summary_record(sums, predicates), {k: np.concatenate(v) for k, v in rows.items()}


class _MetricsLog:
    """JSON lines in ``workdir/metrics.jsonl``, also kept in memory (``records``); on
    resume, drops records past the restored step and the previous ``final`` ones.

    ``enabled=False`` (processes other than 0) writes nothing (but reads and keeps)."""

    def __init__(self, path: str, resume_step: int | None, enabled: bool = True) -> None:
        self.path = path
        self.enabled = enabled
        self.records: list[dict[str, Any]] = []
        if resume_step is not None and os.path.exists(path):
            kept = []
            with open(path, encoding="utf-8") as f:
                for line in f:
                    try:
                        record = json.loads(line)
                    except json.JSONDecodeError:
                        continue  # a line cut short by the interruption
                    if record.get("step", 0) <= resume_step and record.get("kind") != "final":
                        kept.append(line if line.endswith("\n") else line + "\n")
                        self.records.append(record)
            if enabled:
                with open(path, "w", encoding="utf-8") as f:
                    f.writelines(kept)
        elif resume_step is None and os.path.exists(path) and enabled:
            os.remove(path)

    def write(self, record: Mapping[str, Any]) -> None:
        self.records.append(json.loads(json.dumps(record)))  # as read back from the file
        if not self.enabled:
            return
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")


class _NoWriter:
    """The TensorBoard writer of processes other than 0."""

    def add_scalar(self, *args: Any, **kwargs: Any) -> None:
        pass

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def read_metrics(workdir: str | os.PathLike[str], kind: str | None = None) -> list[dict[str, Any]]:
    """The records of ``workdir/metrics.jsonl`` (of one ``kind``, e.g. "epoch"); [] if none."""
    path = os.path.join(os.fspath(workdir), METRICS_FILE)
    rows = []
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as f:
            for line in f:
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    continue  # a blank line, or one cut short by an interruption
    return [r for r in rows if kind is None or r.get("kind") == kind]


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
    normalization: Mapping[str, Sequence[float]] | None = None,
) -> dict[str, Any]:
    """The JSON metadata saved beside each checkpoint (see :mod:`gp_jax.checkpoint`), the one
    place it is put together: the config, the layout, ``input`` (``config.input``), ...

    ``extra`` (e.g. ``{"domain_hash": ...}``) is merged in last and may override keys.
    ``normalization``: the net's pixel normalisation (:attr:`TrainSetup.normalization`;
    default: ``config.model``'s).
    """
    if normalization is None:
        normalization = model_lib.normalization(config.model)
    weights_path = str(config.get("backbone_weights", "") or "")
    size = config.get("input", None)
    out = {
        "format": METADATA_FORMAT,
        "config": _json_config(config),
        **layout.to_json(),
        # the training frames' size, which inference resizes and pads to (gp_jax.infer)
        "input": None
        if size is None
        else {
            "height": int(size.height),
            "width": int(size.width),
            "target_height": int(size.target_height) or None,
        },
        # the pixel normalisation of the backbone's weights, which inference applies too
        "normalization": {k: [float(v) for v in vs] for k, vs in normalization.items()},
        "backbone_weights": weights_path or None,
        "backbone_weights_loaded": bool(backbone_weights_loaded),
        "loss_weights": None if loss_weights is None else np.asarray(loss_weights).tolist(),
        "steps_per_epoch": int(steps_per_epoch),
        # the compute dtype trained in; parameters are float32, so either dtype restores
        "dtype": str(config.get("dtype", "float32")),
        "domain_hash": None,
    }
    if extra:
        out.update(dict(extra))
    return out


def _holding_workdir(fn: Callable[..., FitResult]) -> Callable[..., FitResult]:
    """``fn(config, workdir, ...)`` run while this run holds ``workdir``
    (:func:`gp_jax.workdir.lock`, which also makes the folder)."""

    @functools.wraps(fn)
    def held(
        config: ml_collections.ConfigDict, workdir: str | os.PathLike[str], *args: Any, **kw: Any
    ) -> FitResult:
        with workdir_lib.lock(workdir):
            return fn(config, workdir, *args, **kw)

    return held


@_holding_workdir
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
    evaluators: Mapping[str, Evaluator] | None = None,
    final_sources: Mapping[str, BatchSource] | None = None,
    final_evaluators: Mapping[str, Evaluator] | None = None,
    train: bool = True,
    clauses: loss_lib.Clauses | None = None,
) -> FitResult:
    """Trains ``config.num_epochs`` epochs with per-epoch evaluation and checkpoints, then
    evaluates the final state once (e.g. on the test split).

    Resumes from the latest complete checkpoint in ``workdir/checkpoints`` if there is one
    (newer damaged steps are skipped with a warning, :mod:`gp_jax.checkpoint`); a run
    interrupted after epoch k and restarted continues exactly as if never stopped (same
    seeds per epoch, same step rng, same optimizer state). The run holds ``workdir`` while
    it lasts (:func:`gp_jax.workdir.lock`; with several processes, process 0 holds it for
    all).

    Args:
      config: training config (:func:`gp_jax.configs.get_config`).
      workdir: output folder: ``checkpoints/``, ``metrics.jsonl``, ``tensorboard/``.
      train_source: ``train_source(epoch) -> iterable of batches`` of epoch ``epoch``
        (0-based), e.g. ``pipeline.epoch_batches(examples, epoch, cfg)``.
      eval_sources: ``{split: source}``, each called with None (a fixed view) every epoch
        ("train" is taken: it names the running metrics of the epoch's training steps).
      layout: the domain's :class:`Layout`.
      steps_per_epoch: number of batches ``train_source`` yields per epoch (schedule).
      label_counts: ``[2, P]`` training label counts (:func:`gp_jax.loss.label_counts`),
        needed for ``config.loss_weighting = "class_balanced"``.
      metadata: extra JSON metadata for the checkpoints (e.g. ``domain_hash``).
      net, variables: a model and initial variables instead of
        :func:`gp_jax.train.build_net` and random init; without variables,
        ``config.backbone_weights`` is imported if set.
      example_batch: a batch of the training shapes (only shapes are used); default: the
        first batch of ``train_source(0)``.
      mesh: a 1-D ``jax.sharding.Mesh`` (axis "batch") to split every batch over its
        devices, the state replicated (data parallelism); None runs on one device. With
        several processes (:mod:`gp_jax.train.distributed`) it is the global mesh, every
        process calls ``fit`` alike with its own rows of each batch, all of them save the
        checkpoints (one shared ``workdir``) and process 0 alone writes the logs.
      evaluators: ``{split: evaluator(state, steps) -> record}`` run after every epoch
        (after ``eval_sources``), e.g. scores against full states; the records are logged
        (all but their :data:`OUTPUTS`, which a final evaluator leaves in ``FitResult.final``,
        e.g. the per-row outputs of :func:`evaluate_outputs` that calibration and decoding
        score).
      final_sources, final_evaluators: as ``eval_sources`` and ``evaluators``, run once on
        the final state (logged as ``{"kind": "final", "split", "step", "seconds", ...}``;
        a resumed run replaces the earlier final records).
      train: False evaluates the latest checkpoint without training (a finished run's
        report); there must be one.
      clauses: the domain's ground axiom clauses over ``layout.propositions``
        (:meth:`gp_jax.loss.Clauses.from_pddl`), which ``config.constraint_weight > 0``
        trains against.

    Returns:
      A :class:`FitResult`: the state, the steps, the run's metrics and the final records.

    Raises:
      NonFiniteLossError: a step produced a non-finite loss or gradient norm.
      WorkdirError: ``workdir`` is a file, or another run holds it.
      CheckpointError: there are checkpoints, and every one is damaged.
    """
    import tensorboardX
    from tqdm.auto import tqdm

    from gp_jax import checkpoint as ckpt_lib

    workdir = os.fspath(workdir)
    # the config's one entry into the steps: net, loss weights, optimizer spec, weights file
    run = setup(config, layout, steps_per_epoch, label_counts, net, clauses)
    evaluators = dict(evaluators or {})
    final_sources = dict(final_sources or {})
    final_evaluators = dict(final_evaluators or {})
    if "train" in {*eval_sources, *evaluators, *final_sources, *final_evaluators}:
        raise ValueError(
            "fit: eval_sources and evaluators may not be named 'train' (the running training "
            "metrics are); use e.g. 'train_eval'"
        )
    example = example_batch
    if example is None:
        first_iter = iter(train_source(0))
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
        template = run.abstract_state(example)
        if mesh is not None:
            # restored straight onto the mesh: any process count restores any checkpoint
            template = distributed.replicated_target(template, mesh)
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
    elif not train:
        manager.close()
        raise ValueError(f"fit: no checkpoint in {manager.directory} to evaluate")
    else:
        state = run.init_state(jax.random.PRNGKey(config.seed), example, variables, pretrained=True)
    # Restored arrays come back committed to a device, as create_train_state's; jit keys its
    # cache on that, so a resumed run reuses the compiled steps.
    if mesh is None:
        state = jax.device_put(state, jax.local_devices()[0])
    else:
        state = distributed.replicate(state, mesh)
        train_source = _sharded_source(mesh, train_source)
        eval_sources = {k: _sharded_source(mesh, v) for k, v in eval_sources.items()}
        final_sources = {k: _sharded_source(mesh, v) for k, v in final_sources.items()}
        metadata = {
            **dict(metadata or {}),
            "num_devices": int(mesh.size),
            "num_processes": jax.process_count(),
        }
    steps = run.steps()

    full_metadata = checkpoint_metadata(
        config,
        layout,
        steps_per_epoch=steps_per_epoch,
        loss_weights=run.loss_weights,
        backbone_weights_loaded=backbone_loaded,
        extra=metadata,
        normalization=run.normalization,
    )
    main = distributed.is_main_process()
    log = _MetricsLog(os.path.join(workdir, METRICS_FILE), resume_step, enabled=main)
    writer = (
        tensorboardX.SummaryWriter(os.path.join(workdir, "tensorboard"), purge_step=resume_step)
        if main
        else _NoWriter()
    )
    log_every = max(1, int(config.log_every_steps))
    start_step = int(state.step)
    t_start = time.perf_counter()
    final: dict[str, dict[str, Any]] = {}
    try:
        for epoch in range(start_epoch, int(config.num_epochs) if train else start_epoch):
            sums = None
            pending: list[tuple[int, Any]] = []
            step = epoch_start_step = int(state.step)
            t0 = time.perf_counter()
            bar = tqdm(
                train_source(epoch),
                total=steps_per_epoch,
                desc=f"epoch {epoch + 1}/{config.num_epochs}",
                disable=not (config.progress and main),
                leave=False,
            )
            for batch in bar:
                state, m = steps.train_step(state, batch)
                step += 1
                pending.append((step, m))
                sums = _tree_sum(sums, {k: m[k] for k in ("loss_sum", "num_examples", "counts")})
                if step % log_every == 0:
                    _check_finite(pending, epoch)
                    logged = ("loss", "grad_norm", "learning_rate", "constraint")
                    last = _to_host({k: m[k] for k in logged if k in m})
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
            jax.block_until_ready(state)
            records["train"]["seconds"] = time.perf_counter() - t0
            for name, source in eval_sources.items():
                records[name] = evaluate(steps, state, source(None), layout.predicates)
            for name, evaluator in evaluators.items():
                records[name] = {k: v for k, v in evaluator(state, steps).items() if k != OUTPUTS}
            for name, rec in records.items():
                log.write({"kind": "epoch", "split": name, "epoch": epoch + 1, "step": step, **rec})
                for k, v in rec.items():
                    if isinstance(v, float | int) and not isinstance(v, bool) and k != "seconds":
                        writer.add_scalar(f"{name}/{k}", float(v), step)
            writer.flush()
            manager.save(epoch + 1, state, {**full_metadata, "epoch": epoch + 1})
        train_seconds = time.perf_counter() - t_start
        jobs = {
            **{k: functools.partial(_evaluate_source, v, layout) for k, v in final_sources.items()},
            **final_evaluators,
        }
        for name, job in jobs.items():
            t0 = time.perf_counter()
            rec = dict(job(state, steps))
            final[name] = {**rec, "seconds": time.perf_counter() - t0}
            logged = {k: v for k, v in final[name].items() if k != OUTPUTS}
            log.write({"kind": "final", "split": name, "step": int(state.step), **logged})
    finally:
        writer.close()
        manager.close()
    return FitResult(state, steps, log.records, final, start_step, train_seconds)


def _evaluate_source(
    source: BatchSource, layout: Layout, state: TrainState, steps: Steps
) -> dict[str, Any]:
    return evaluate(steps, state, source(None), layout.predicates)
