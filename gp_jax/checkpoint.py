"""Orbax checkpoints of a TrainState plus JSON metadata (docs/design.md section 4).

Layout on disk: ``DIR/<step>/state`` (``ocp.args.StandardSave`` of the TrainState
pytree) and ``DIR/<step>/metadata`` (``ocp.args.JsonSave``). :func:`gp_jax.train.fit`
saves one checkpoint per epoch with step = number of epochs completed.

The metadata written by ``fit`` holds everything needed to rebuild the model without
the dataset or the PDDL files:

* ``config``: the training config as a dict (``config.model`` rebuilds the network);
* ``propositions``, ``predicates``, ``objects``, ``table`` ``[C, M]``,
  ``prop_predicate`` ``[N]``, ``prop_combination`` ``[N]`` (a ``gp_jax.pddl.combos.Layout``);
* ``domain_hash`` (given by the caller), ``backbone_weights`` (path or null) and
  ``backbone_weights_loaded`` (false = the backbone was random, a warned-about run),
  ``loss_weights``, ``steps_per_epoch``, ``epoch``, ``format``;
* ``dtype``: the compute dtype trained in (``config.dtype``; the parameters are float32, so
  ``Predictor.restore(dir, dtype=...)`` predicts in either);
* ``input`` = ``{"height", "width", "target_height"}``, the frame size of the training
  pipeline (``config.input``), which :class:`gp_jax.infer.Predictor` resizes and pads
  images to, as in training;
* ``normalization`` = ``{"mean", "std"}`` per RGB channel (0..1 pixels), the backbone
  weights' normalisation (``config.model.pixel_mean`` / ``pixel_std``, ImageNet's by
  default), which the Predictor applies to frames as training did;
* whatever the caller adds through ``fit(metadata=...)`` (``env``, ``domain_hash``, the
  domain's ``pddl`` text and ``label_rule``, ``box_evidence``, ...);
* ``temperatures`` (``{predicate: T}``), added after training by :func:`update_metadata`
  (:mod:`gp_jax.calibration`); checkpoints without them restore uncalibrated.

Restoring a TrainState needs an abstract target (``jax.ShapeDtypeStruct`` leaves of the
same pytree): without one, orbax returns optax's NamedTuple states as plain lists.
:meth:`Checkpointer.restore` builds it from a template state.
"""

from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

__all__ = ["CheckpointError", "Checkpointer", "read_metadata", "update_metadata"]


class CheckpointError(FileNotFoundError):
    """A checkpoint folder is missing, empty or incomplete."""


def _abstract(tree: Any) -> Any:
    """``jax.ShapeDtypeStruct`` for every array leaf of ``tree``.

    Shardings of the template are kept; leaves without one (``jax.eval_shape`` output,
    NumPy arrays) go to this process's first device. Restores therefore never depend on
    the device layout the checkpoint was saved from (e.g. a multi-device run restored on
    one CPU).
    """
    default = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])

    def one(x: Any) -> Any:
        if not (hasattr(x, "shape") and hasattr(x, "dtype")):
            return x
        sharding = (
            getattr(x, "sharding", None)
            if isinstance(x, jax.Array | jax.ShapeDtypeStruct)
            else None
        )
        return jax.ShapeDtypeStruct(np.shape(x), x.dtype, sharding=sharding or default)

    return jax.tree.map(one, tree)


class Checkpointer:
    """A thin wrapper over ``ocp.CheckpointManager`` with items ``state`` and ``metadata``.

    Args:
      directory: the checkpoint folder (created when ``create``).
      max_to_keep: newest checkpoints kept; None keeps all.
      create: create the folder; False (read-only use) requires it to exist.
    """

    def __init__(
        self, directory: str | os.PathLike[str], max_to_keep: int | None = 3, create: bool = True
    ) -> None:
        self.directory = os.path.abspath(os.fspath(directory))
        if not create and not os.path.isdir(self.directory):
            raise CheckpointError(f"checkpoint folder {self.directory} does not exist")
        options = ocp.CheckpointManagerOptions(
            max_to_keep=max_to_keep,
            create=create,
            # Synchronous: fit donates the state buffers to the next step right after saving.
            enable_async_checkpointing=False,
        )
        self._manager = ocp.CheckpointManager(
            self.directory, options=options, item_names=("state", "metadata")
        )

    def latest_step(self) -> int | None:
        """The newest complete checkpoint's step, None if there is none."""
        return self._manager.latest_step()

    def all_steps(self) -> list[int]:
        """Steps of the complete checkpoints, ascending."""
        return sorted(self._manager.all_steps())

    def save(self, step: int, state: Any, metadata: dict[str, Any]) -> None:
        """Saves ``state`` (any pytree, e.g. a TrainState) and JSON ``metadata`` at ``step``."""
        self._manager.save(
            int(step),
            args=ocp.args.Composite(
                state=ocp.args.StandardSave(state),
                metadata=ocp.args.JsonSave(metadata),
            ),
            force=True,
        )
        self._manager.wait_until_finished()

    def _step_or_latest(self, step: int | None) -> int:
        if step is None:
            step = self.latest_step()
            if step is None:
                raise CheckpointError(f"no checkpoint in {self.directory}")
        elif int(step) not in self._manager.all_steps():
            raise CheckpointError(
                f"no checkpoint for step {step} in {self.directory} (available: {self.all_steps()})"
            )
        return int(step)

    def restore(self, template: Any, step: int | None = None) -> tuple[Any, dict[str, Any]]:
        """Restores (state, metadata) at ``step`` (default: latest).

        Args:
          template: a pytree of the saved structure (concrete arrays or ShapeDtypeStructs),
            e.g. a freshly created TrainState; its non-pytree fields (apply_fn, tx) are
            kept, its array values are replaced.
        """
        step = self._step_or_latest(step)
        restored = self._manager.restore(
            step,
            args=ocp.args.Composite(
                state=ocp.args.StandardRestore(_abstract(template)),
                metadata=ocp.args.JsonRestore(),
            ),
        )
        return restored["state"], dict(restored["metadata"])

    def restore_metadata(self, step: int | None = None) -> dict[str, Any]:
        """Only the JSON metadata at ``step`` (default: latest)."""
        step = self._step_or_latest(step)
        restored = self._manager.restore(
            step, args=ocp.args.Composite(metadata=ocp.args.JsonRestore())
        )
        return dict(restored["metadata"])

    def close(self) -> None:
        """Waits for pending writes and releases the manager."""
        self._manager.close()

    def __enter__(self) -> Checkpointer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_metadata(directory: str | os.PathLike[str], step: int | None = None) -> dict[str, Any]:
    """The metadata of the checkpoint at ``step`` (default: latest) in ``directory``."""
    with Checkpointer(directory, max_to_keep=None, create=False) as ckpt:
        return ckpt.restore_metadata(step)


def update_metadata(
    directory: str | os.PathLike[str], updates: dict[str, Any], step: int | None = None
) -> dict[str, Any]:
    """Merges ``updates`` into the JSON metadata of the checkpoint at ``step`` (default:
    latest) in place and returns the new metadata; the state is untouched.

    Orbax writes ``ocp.args.JsonSave`` as the file ``DIR/<step>/metadata/metadata``; it is
    replaced by write-then-rename, so a reader sees the old or the new metadata, never half.

    Raises:
      CheckpointError: no such checkpoint, or its metadata is not where orbax writes it.
    """
    import json

    with Checkpointer(directory, max_to_keep=None, create=False) as ckpt:
        step = ckpt._step_or_latest(step)
        meta = ckpt.restore_metadata(step)
        path = os.path.join(ckpt.directory, str(step), "metadata", "metadata")
    if not os.path.isfile(path):
        raise CheckpointError(f"{path}: the checkpoint's metadata file is missing")
    meta.update(updates)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(meta, f)
    os.replace(tmp, path)
    return meta


def checkpoint_dir(path: str | os.PathLike[str]) -> str:
    """The checkpoint folder of ``path``: ``path/checkpoints`` for a fit workdir, else ``path``."""
    path = os.fspath(path)
    nested = os.path.join(path, "checkpoints")
    return nested if os.path.isdir(nested) else path


def latest_step(directory: str | os.PathLike[str]) -> int:
    """The newest checkpoint's step (epochs completed by ``fit``) in ``directory``, 0 if none."""
    if not os.path.isdir(directory):
        return 0
    with Checkpointer(directory, max_to_keep=None, create=False) as ckpt:
        return int(ckpt.latest_step() or 0)
