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

Damaged steps: after orbax has finished a step, :meth:`Checkpointer.save` writes
``DIR/<step>/files.json``, the size of every file under ``state/``. :func:`step_damage`
checks a step from its files alone, whatever template restores it: both item folders, the
metadata as a JSON object, and every state file at its written size (a step written before
steps had ``files.json``: orbax's tree structure file ``state/_METADATA`` as JSON).
:meth:`Checkpointer.latest_step`, and so every restore without a step (resumes,
``Predictor.restore``, the calibration's :func:`update_metadata`), is the newest complete
step: each newer damaged one is skipped with one warning line on stderr. A damaged step
asked for by number, or damaged steps and no complete one, are a :class:`CheckpointError`
that names the step and the repair. A resumed run that saves a damaged step's number again
first moves the damaged folder aside to ``DIR/<step>.damaged``.

Restoring a TrainState needs an abstract target (``jax.ShapeDtypeStruct`` leaves of the
same pytree): without one, orbax returns optax's NamedTuple states as plain lists.
:meth:`Checkpointer.restore` builds it from a template state.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

__all__ = [
    "CheckpointError",
    "Checkpointer",
    "read_metadata",
    "step_damage",
    "update_metadata",
]

ITEMS = ("state", "metadata")
FILES = "files.json"  # DIR/<step>/files.json: {path under state/: size in bytes}
DAMAGED_SUFFIX = ".damaged"


# (folder, step, why) of the damaged steps a warning has named in this process: once each,
# however many times the folder is opened (a run's resume, then its calibration)
_warned: set[tuple[str, int, str]] = set()


class CheckpointError(FileNotFoundError):
    """A checkpoint folder is missing, empty or incomplete, or a step in it is damaged."""


def _json_file(path: Path, what: str) -> tuple[Any, str | None]:
    """(the JSON value of ``path``, None), or (None, why it is unusable)."""
    try:
        return json.loads(path.read_text(encoding="utf-8")), None
    except FileNotFoundError:
        return None, f"{what} is missing"
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        return None, f"{what} is unreadable or not JSON ({e})"


def _state_files(state: Path) -> dict[str, int]:
    """``{path relative to state/: size}`` of every file under ``state``."""
    return {
        p.relative_to(state).as_posix(): p.stat().st_size
        for p in sorted(state.rglob("*"))
        if p.is_file()
    }


def step_damage(step_dir: str | os.PathLike[str]) -> str | None:
    """Why the checkpoint step folder ``step_dir`` (``DIR/<step>``) cannot be restored, from
    its files alone; None when it is complete (module docstring)."""
    step = Path(step_dir)
    if not step.is_dir():
        return "it is not a folder"
    for item in ITEMS:
        if not (step / item).is_dir():
            return f"its {item}/ folder is missing"
    meta, why = _json_file(step / "metadata" / "metadata", "metadata/metadata")
    if why is None and not isinstance(meta, dict):
        why = "metadata/metadata is not a JSON object"
    if why is not None:
        return why
    if not (step / FILES).exists():
        # written before steps listed their files: orbax's tree structure file, at least
        return _json_file(step / "state" / "_METADATA", "state/_METADATA")[1]
    written, why = _json_file(step / FILES, FILES)
    if why is not None:
        return why
    if not isinstance(written, dict):
        return f"{FILES} is not a JSON object"
    present = _state_files(step / "state")
    wrong = []
    for name, size in written.items():
        if name not in present:
            wrong.append(f"state/{name} is missing")
        elif present[name] != size:
            wrong.append(f"state/{name} is {present[name]} bytes, {size} were written")
    if not wrong:
        return None
    more = f", and {len(wrong) - 1} more state files differ" if len(wrong) > 1 else ""
    return wrong[0] + more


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
        if os.path.exists(self.directory) and not os.path.isdir(self.directory):
            raise CheckpointError(f"checkpoint folder {self.directory} is a file, not a folder")
        if not create and not os.path.isdir(self.directory):
            raise CheckpointError(f"checkpoint folder {self.directory} does not exist")
        options = ocp.CheckpointManagerOptions(
            max_to_keep=max_to_keep,
            create=create,
            # Synchronous: fit donates the state buffers to the next step right after saving.
            enable_async_checkpointing=False,
        )
        self._manager = ocp.CheckpointManager(self.directory, options=options, item_names=ITEMS)
        # {step: why} of the damaged steps latest_step found (save moves them aside)
        self.damaged: dict[int, str] = {}

    def _step_dir(self, step: int) -> Path:
        return Path(self.directory) / str(int(step))

    def latest_step(self) -> int | None:
        """The newest complete step, None if there is no step at all.

        Newer damaged steps (:func:`step_damage`) are skipped, each with one warning line on
        stderr (once per process), and kept in :attr:`damaged`.

        Raises:
          CheckpointError: there are steps, and every one is damaged.
        """
        found: dict[int, str] = {}
        for step in reversed(self.all_steps()):
            why = step_damage(self._step_dir(step))
            if why is None:
                for bad, reason in found.items():
                    if (self.directory, bad, reason) not in _warned:
                        _warned.add((self.directory, bad, reason))
                        print(
                            f"warning: checkpoint step {bad} in {self.directory} is damaged "
                            f"({reason}): skipped, step {step} is used instead",
                            file=sys.stderr,
                        )
                self.damaged.update(found)
                return step
            found[step] = why
        if not found:
            return None
        self.damaged.update(found)
        listed = "; ".join(f"step {s} is damaged ({why})" for s, why in found.items())
        folders = ", ".join(str(self._step_dir(s)) for s in found)
        raise CheckpointError(
            f"no complete checkpoint in {self.directory}: {listed}. Delete {folders} and "
            "rerun the training (it starts again from the first epoch)"
        )

    def all_steps(self) -> list[int]:
        """Steps of the checkpoints orbax finished writing (damaged ones included), ascending."""
        return sorted(self._manager.all_steps())

    def save(self, step: int, state: Any, metadata: dict[str, Any]) -> None:
        """Saves ``state`` (any pytree, e.g. a TrainState) and JSON ``metadata`` at ``step``,
        then the sizes of its state files (``files.json``). A damaged folder of that step
        (:attr:`damaged`, e.g. the step a resumed run skipped) is first moved aside."""
        step = int(step)
        if step in self.damaged:
            self._set_aside(step)
        self._manager.save(
            step,
            args=ocp.args.Composite(
                state=ocp.args.StandardSave(state),
                metadata=ocp.args.JsonSave(metadata),
            ),
            force=True,
        )
        self._manager.wait_until_finished()
        if jax.process_index() == 0:  # the process that finished the step, as orbax has it
            folder = self._step_dir(step)
            tmp = folder / f"{FILES}.tmp"
            tmp.write_text(json.dumps(_state_files(folder / "state")), encoding="utf-8")
            os.replace(tmp, folder / FILES)

    def _set_aside(self, step: int) -> None:
        """Moves the damaged ``DIR/<step>`` to ``DIR/<step>.damaged`` (process 0; every
        process of a group calls it alike, from the same :attr:`damaged`)."""
        folder = self._step_dir(step)
        if jax.process_index() == 0 and folder.is_dir():
            target, n = Path(f"{folder}{DAMAGED_SUFFIX}"), 1
            while target.exists():
                target, n = Path(f"{folder}{DAMAGED_SUFFIX}.{n}"), n + 1
            folder.rename(target)
            print(
                f"warning: moved the damaged checkpoint step {folder} to {target} to save "
                f"step {step} again",
                file=sys.stderr,
            )
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            multihost_utils.sync_global_devices(f"gp_jax checkpoint set aside {step}")
        self._manager.reload()
        del self.damaged[step]

    def _step_or_latest(self, step: int | None) -> int:
        if step is None:
            step = self.latest_step()
            if step is None:
                raise CheckpointError(f"no checkpoint in {self.directory}")
            return step
        step = int(step)
        if step not in self._manager.all_steps():
            raise CheckpointError(
                f"no checkpoint for step {step} in {self.directory} (available: {self.all_steps()})"
            )
        why = step_damage(self._step_dir(step))
        if why is not None:
            raise CheckpointError(
                f"checkpoint step {step} in {self.directory} is damaged ({why}); delete "
                f"{self._step_dir(step)}, or restore another step (available: "
                f"{self.all_steps()})"
            )
        return step

    def restore(self, template: Any, step: int | None = None) -> tuple[Any, dict[str, Any]]:
        """Restores (state, metadata) at ``step`` (default: the newest complete step,
        :meth:`latest_step`).

        Args:
          template: a pytree of the saved structure (concrete arrays or ShapeDtypeStructs),
            e.g. :meth:`gp_jax.train.TrainSetup.abstract_state`; only its structure, shapes,
            dtypes and shardings are used.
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
        """Only the JSON metadata at ``step`` (default: the newest complete)."""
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
    """The metadata of the checkpoint at ``step`` (default: the newest complete step) in
    ``directory``."""
    with Checkpointer(directory, max_to_keep=None, create=False) as ckpt:
        return ckpt.restore_metadata(step)


def update_metadata(
    directory: str | os.PathLike[str], updates: dict[str, Any], step: int | None = None
) -> dict[str, Any]:
    """Merges ``updates`` into the JSON metadata of the checkpoint at ``step`` (default: the
    newest complete) in place and returns the new metadata; the state is untouched.

    Orbax writes ``ocp.args.JsonSave`` as the file ``DIR/<step>/metadata/metadata``; it is
    replaced by write-then-rename, so a reader sees the old or the new metadata, never half.

    Raises:
      CheckpointError: no such checkpoint, or its metadata is not where orbax writes it.
    """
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
