"""Throughput and memory of a 20BN training configuration on real batches.

    python -m benchmarks.experiment_20bn --config.data_dir=DATA [--steps 5] [--warmup 1] \\
        [--dtype float32,bfloat16] [--batch-sizes 16,32] [--config=configs/20bn_ce.py] \\
        [--config.KEY=VALUE ...]

Uses the config of ``python -m experiments.20bn_wce`` (``configs/20bn_wce.py``, or another
with ``--config``; the paper's: ResNet-50 stride-16 frozen backbone, 2048-wide head, batch
32 WCE / 16 CE) with the same ``--config.*`` overrides, e.g. ``--config.batch_size=2`` on a CPU;
``--dtype`` and ``--batch-sizes`` (comma lists) run every combination of compute dtype
(``config.dtype``) and batch size in one go. Prints, for each, examples/s overall and per
device, seconds per step, FLOPs per step (XLA's cost analysis) and the achieved FLOP/s against
the rate of a matmul of the same dtype measured here, the host pipeline's examples/s (one
process) next to the step's (is the device fed?), the time of the first (compiling) steps, peak
host RSS and peak device memory where the backend reports it (the process's peak so far), and
the hours one epoch of ``--epoch-examples`` training videos would take at that speed.
Timings on a shared machine are noisy: say so when quoting them.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import jax
import ml_collections
from absl import app, flags, logging

from benchmarks import device as device_lib
from gp_jax import configs, train
from gp_jax import experiment as records_experiment
from gp_jax.envs.twentybn import experiment


def _peak_rss_bytes() -> int:
    import resource

    # ru_maxrss is in kilobytes on Linux
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def benchmark(
    config: ml_collections.ConfigDict,
    steps: int = 5,
    warmup: int = 1,
) -> dict[str, Any]:
    """Times the configured training on real batches of ``config.data_dir``'s train split.

    Batches are prepared first (host pipeline time measured on its own), then ``warmup``
    steps (compile) and ``steps`` timed steps of the jitted train step, split over all
    devices when several are visible. Nothing is written to disk.

    Returns:
      examples/s overall and per device, seconds per step, host pipeline examples/s (one
      process, ``data.num_workers`` = 0), compile seconds, peak host RSS and (where the
      backend reports it) peak device memory.
    """
    exp = experiment.TwentyBnRecords(config, os.devnull)
    records_experiment.check_weights(config)
    mesh = records_experiment.make_mesh(config)
    b = int(config.batch_size)
    total = warmup + steps
    t0 = time.perf_counter()
    batches: list[dict] = []
    epoch = 0
    source = records_experiment.batch_source(config, exp.split("train"), b, True)
    while len(batches) < total:
        for batch in source(epoch):
            batches.append(batch)
            if len(batches) == total:
                break
        epoch += 1
    host_seconds = time.perf_counter() - t0
    counts = None
    if config.loss_weighting == "class_balanced":
        counts = records_experiment.train_label_counts(exp.split("train"), exp.layout, None, None)
    weights = train.resolve_loss_weights(config, counts)
    net = train.build_net(config, exp.layout)
    state = train.create_train_state(
        config, jax.random.PRNGKey(config.seed), exp.layout, batches[0], exp.steps_per_epoch,
        net, pretrained=True,
    )  # fmt: skip
    devices = jax.local_devices() if mesh is None else list(mesh.devices.flat)
    if mesh is None:
        state = jax.device_put(state, devices[0])
        placed = [jax.device_put(x, devices[0]) for x in batches]
    else:
        state = jax.device_put(
            state, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
        )
        placed = list(train.shard_batches(mesh, batches))
    step_fns = train.make_steps(config, exp.layout, exp.steps_per_epoch, weights, net)
    flops = device_lib.flops_of(jax.jit(step_fns.train_step).lower(state, placed[0]).compile())
    matmul, matmul_flops = device_lib.matmul_step(2048, config.get("dtype", "float32"))
    jax.block_until_ready(matmul())
    matmul_rate = matmul_flops / device_lib.median_seconds(matmul, 5)
    t0 = time.perf_counter()
    for batch in placed[:warmup]:
        state, m = step_fns.train_step(state, batch)
    jax.block_until_ready(m["loss"])
    compile_seconds = time.perf_counter() - t0
    t0 = time.perf_counter()
    for batch in placed[warmup:]:
        state, m = step_fns.train_step(state, batch)
    jax.block_until_ready(m["loss"])
    seconds = time.perf_counter() - t0
    n = len(devices)
    return {
        "model": str(config.model_name),
        "dtype": str(config.get("dtype", "float32")),
        "batch_size": b,
        "image": [int(config.input.height), int(config.input.width)],
        "devices": n,
        "device_kind": devices[0].device_kind,
        "timed_steps": steps,
        "seconds_per_step": seconds / steps,
        "examples_per_second": steps * b / seconds,
        "examples_per_second_per_device": steps * b / seconds / n,
        "flops_per_step": flops,
        "flops_per_second": flops * steps / seconds,
        "matmul_flops_per_second": matmul_rate,
        "matmul_fraction": flops * steps / seconds / matmul_rate,
        "host_pipeline_examples_per_second": total * b / host_seconds,
        "pipeline_vs_step": total * b / host_seconds / (steps * b / seconds),
        "first_steps_seconds": compile_seconds,
        "peak_host_rss_bytes": _peak_rss_bytes(),
        "peak_device_bytes": device_lib.peak_device_bytes(devices[0]),
        "final_loss": float(m["loss"]),
    }


_CONFIG = configs.define_config_flag(Path(__file__).parents[1] / "configs" / "20bn_wce.py")
_STEPS = flags.DEFINE_integer("steps", 5, "timed steps")
_WARMUP = flags.DEFINE_integer("warmup", 1, "untimed first steps (compile)")
_EPOCH = flags.DEFINE_integer("epoch-examples", 100_000, "training videos per epoch (projection)")
_DTYPE = flags.DEFINE_list("dtype", [], "compute dtypes to run (default: config.dtype)")
_BATCHES = flags.DEFINE_list("batch-sizes", [], "batch sizes to run (default: config.batch_size)")
_JSON = flags.DEFINE_string("json", None, "also write the figures to this file")


def main(argv: list[str]) -> int:
    if len(argv) > 1:
        raise app.UsageError(f"unexpected arguments {argv[1:]}")
    logging.set_verbosity(logging.WARNING)
    try:
        base = configs.validate(_CONFIG.value, "twentybn")
    except configs.ConfigError as e:
        configs.usage_error(e)
    if not base.data_dir:
        raise app.UsageError("--config.data_dir=DIR is required")
    base.progress = False
    runs = []
    for dtype in _DTYPE.value or [str(base.dtype)]:
        for b in _BATCHES.value or [str(base.batch_size)]:
            config = ml_collections.ConfigDict(base.to_dict())
            config.dtype, config.batch_size = dtype, int(b)
            try:
                out = benchmark(config, _STEPS.value, _WARMUP.value)
            except (FileNotFoundError, ValueError) as e:
                print(f"error: {e}", file=sys.stderr)
                return 1
            out["epoch_hours_projected"] = _EPOCH.value / out["examples_per_second"] / 3600
            out["epoch_examples"] = _EPOCH.value
            print(f"--- dtype {dtype}, batch {b}")
            for k, v in out.items():
                print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
            runs.append(out)
    if _JSON.value:
        with open(_JSON.value, "w", encoding="utf-8") as f:
            json.dump(runs if len(runs) > 1 else runs[0], f, indent=1)
    return 0


if __name__ == "__main__":
    app.run(lambda argv: sys.exit(main(argv)))
