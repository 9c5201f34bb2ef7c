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

import dataclasses
import os
from collections.abc import Mapping
from typing import Any

import jax
import ml_collections
import numpy as np

__all__ = [
    "ProcessGroup",
    "config",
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
    )
    return group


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
