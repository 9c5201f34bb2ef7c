"""Multi-process (multi-host) data parallelism: the process group, the global mesh, global
batches and replicated state (docs/design.md section 7).

JAX's multi-controller runtime runs one process per host; every process runs the same
program on its own devices. ``config.distributed`` (:func:`config`) names the group:

* ``coordinator_address`` ("host:port" of process 0), else ``$JAX_COORDINATOR_ADDRESS``;
* ``num_processes`` (0: ``$JAX_NUM_PROCESSES``, ``$SLURM_NTASKS`` or
  ``$OMPI_COMM_WORLD_SIZE``, else 1);
* ``process_id`` (-1: ``$JAX_PROCESS_ID``, else what ``jax.distributed.initialize``
  detects, e.g. ``$SLURM_PROCID``).

With one process nothing is initialised and the code is the single-process code. With
several, :func:`initialize` calls ``jax.distributed.initialize`` before any computation;
then :func:`global_mesh` spans every device of every process, each process's input pipeline
reads its own rows of every global batch (``gp_jax.data.pipeline.PipelineConfig``'s
``shard_index`` / ``shard_count``, set by :func:`process_shard`), :func:`global_batch`
joins the per-process rows into one global array, and :func:`replicate` puts the train
state on every device.

Usage::

    distributed.initialize(config.distributed)    # first, before any jax computation
    mesh = distributed.global_mesh()               # 1-D, axis "batch"
    cfg = distributed.process_shard(pipeline_cfg)  # this process's rows of each batch
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import jax
import ml_collections
import numpy as np

__all__ = [
    "LOST_PEER_EXIT",
    "ProcessGroup",
    "config",
    "exit_when_a_peer_is_lost",
    "global_batch",
    "global_mesh",
    "initialize",
    "is_main_process",
    "process_shard",
    "replicate",
    "replicated_target",
    "resolve",
]

# Variables that give the number of processes, in the order they are read.
NUM_PROCESSES_ENV = ("JAX_NUM_PROCESSES", "SLURM_NTASKS", "OMPI_COMM_WORLD_SIZE")
#: The exit status of a process whose peer was lost (EX_TEMPFAIL: rerunning resumes).
LOST_PEER_EXIT = 75
# Seconds without a heartbeat before the coordination service declares a process dead
# (jax's default is 100): a backstop for a survivor that is not in a collective.
HEARTBEAT_TIMEOUT_S = 20


def config() -> ml_collections.ConfigDict:
    """``config.distributed``: empty / 0 / -1 read the environment (module docstring)."""
    return ml_collections.ConfigDict(
        {"coordinator_address": "", "num_processes": 0, "process_id": -1}
    )


@dataclasses.dataclass(frozen=True)
class ProcessGroup:
    """The resolved process group; None fields are left to ``jax.distributed.initialize``'s
    cluster detection (SLURM, Open MPI, Kubernetes, Cloud TPU)."""

    num_processes: int
    coordinator_address: str | None = None
    process_id: int | None = None


def resolve(
    cfg: ml_collections.ConfigDict | Mapping[str, Any] | None,
    environ: Mapping[str, str] | None = None,
) -> ProcessGroup:
    """``config.distributed`` completed from the environment.

    Raises:
      ValueError: a value that is not a count / an id in range, naming its source.
    """
    cfg = dict(cfg or {})
    environ = os.environ if environ is None else environ

    def integer(value: Any, where: str) -> int:
        try:
            return int(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: expected an integer, got {value!r}") from None

    num, where = integer(cfg.get("num_processes", 0), "config.distributed.num_processes"), None
    if num <= 0:
        num, where = 1, None
        for var in NUM_PROCESSES_ENV:
            if environ.get(var):
                num, where = integer(environ[var], f"${var}"), f"${var}"
                break
    if num < 1:
        raise ValueError(f"{where or 'config.distributed.num_processes'}: expected >= 1, got {num}")
    address = str(cfg.get("coordinator_address", "") or "") or environ.get(
        "JAX_COORDINATOR_ADDRESS"
    )
    pid = integer(cfg.get("process_id", -1), "config.distributed.process_id")
    if pid < 0 and environ.get("JAX_PROCESS_ID"):
        pid = integer(environ["JAX_PROCESS_ID"], "$JAX_PROCESS_ID")
    if pid >= num:
        raise ValueError(f"process id {pid} is out of range for {num} processes (0..{num - 1})")
    return ProcessGroup(num, address or None, pid if pid >= 0 else None)


def initialize(cfg: ml_collections.ConfigDict | Mapping[str, Any] | None) -> ProcessGroup:
    """Joins the process group of ``config.distributed`` (a no-op for one process, or when
    this process has joined already). Call it before any JAX computation."""
    group = resolve(cfg)
    if group.num_processes == 1 or jax.distributed.is_initialized():
        return group
    # Cross-process collectives on CPU (the tests' two local processes) need an
    # implementation; jax < 0.5 had none by default. GPUs and TPUs ignore this setting.
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator_address=group.coordinator_address,
        num_processes=group.num_processes,
        process_id=group.process_id,
        heartbeat_timeout_seconds=HEARTBEAT_TIMEOUT_S,
    )
    return group


def last_complete_step(checkpoints: str | os.PathLike) -> int:
    """The newest complete checkpoint step in ``checkpoints`` (0: none), read from the files
    alone: orbax writes a step under a temporary name and renames it when finished, and
    :func:`gp_jax.checkpoint.step_damage` finds the finished steps damaged since (no orbax
    call, which would wait for the lost process at a barrier)."""
    from gp_jax.checkpoint import step_damage

    path = Path(checkpoints)
    steps = [int(p.name) for p in path.iterdir() if p.name.isdigit()] if path.is_dir() else []
    return next((s for s in sorted(steps, reverse=True) if step_damage(path / str(s)) is None), 0)


def lost_peer_message(checkpoints: str | os.PathLike, error: BaseException) -> str:
    """What a survivor says: which process was lost, where the run stands, how to go on."""
    n, me = jax.process_count(), jax.process_index()
    others = [i for i in range(n) if i != me]
    # The failed collective names an address, not a process; with two, it is the other one.
    who = f"process {others[0]}" if len(others) == 1 else f"one of processes {others}"
    step = last_complete_step(checkpoints)
    where = f"step {step}" if step else "none yet (the run starts from scratch)"
    first = str(error).strip().splitlines()[0][:300] if str(error).strip() else type(error).__name__
    return (
        f"error: process {me} of {n}: {who} was lost (the runtime reported: "
        f"{first}). Last complete checkpoint: {where} in {checkpoints}. Rerunning the same "
        "command on every process resumes from it."
    )


@contextlib.contextmanager
def exit_when_a_peer_is_lost(checkpoints: str | os.PathLike) -> Iterator[None]:
    """In a multi-process run, a runtime error of a collective whose peer is gone ends
    this process at once with `LOST_PEER_EXIT` and one message (`lost_peer_message`).

    Exiting at once skips ``jax.distributed.shutdown``, which would wait for the lost
    process until the heartbeat timeout and then abort. One process: errors pass through.
    """
    try:
        yield
    except Exception as e:
        if jax.process_count() == 1 or not _is_lost_peer(e):
            raise
        print(lost_peer_message(checkpoints, e), file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(LOST_PEER_EXIT)


# Words of the runtime's errors when a peer is gone (Gloo on CPU, NCCL on GPU, the
# coordination service); an out-of-memory error, say, is not a lost peer.
_LOST_PEER_MARKS = ("Gloo", "NCCL", "Connection reset", "Connection closed", "heartbeat",
                    "UNAVAILABLE", "DEADLINE_EXCEEDED", "coordination service")  # fmt: skip


def _is_lost_peer(e: BaseException) -> bool:
    """A runtime error of a collective or of the coordination service (the runtime raises it
    as `jax.errors.JaxRuntimeError` or, from some calls, as ValueError)."""
    return isinstance(e, RuntimeError | ValueError) and any(m in str(e) for m in _LOST_PEER_MARKS)


def is_main_process() -> bool:
    """Process 0 writes the logs, metrics and reports (every process saves checkpoints)."""
    return jax.process_index() == 0


def global_mesh() -> jax.sharding.Mesh:
    """A 1-D mesh (axis "batch") over every device of every process, process by process."""
    return jax.sharding.Mesh(np.asarray(jax.devices()), ("batch",))


def process_shard(cfg: Any) -> Any:
    """A ``PipelineConfig`` that yields this process's rows of every global batch (itself
    for one process): ``shard_index`` = process index, ``shard_count`` = process count."""
    count = jax.process_count()
    if count == 1:
        return cfg
    return dataclasses.replace(cfg, shard_index=jax.process_index(), shard_count=count)


def global_batch(mesh: jax.sharding.Mesh, batch: Mapping[str, Any]) -> dict[str, jax.Array]:
    """A batch split along its first axis over ``mesh``.

    One process: ``batch`` is the whole batch, put on the mesh. Several: ``batch`` is this
    process's rows ([B / processes, ...]); the global array has them in process order.
    """
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    if jax.process_count() == 1:
        return jax.device_put(dict(batch), sharding)
    return {
        k: jax.make_array_from_process_local_data(sharding, np.asarray(v)) for k, v in batch.items()
    }


def replicate(tree: Any, mesh: jax.sharding.Mesh) -> Any:
    """Every array of ``tree`` copied to every device of ``mesh`` (the same values in every
    process, e.g. a train state created from the same seed or restored from a checkpoint)."""
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    if jax.process_count() == 1:
        return jax.device_put(tree, sharding)

    def one(x: Any) -> jax.Array:
        if isinstance(x, jax.Array) and x.sharding == sharding:
            return x
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

    return jax.tree.map(one, tree)


def replicated_target(template: Any, mesh: jax.sharding.Mesh) -> Any:
    """``jax.ShapeDtypeStruct`` leaves of ``template`` replicated on ``mesh``: a restore
    target that orbax fills on every process directly (whatever process count saved it)."""
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    return jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype, sharding=sharding), template
    )
