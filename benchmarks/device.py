"""What the benchmarks measure about the device: its matmul rate, a compiled step's FLOPs and
memory, the peak memory the backend reports, and the input pipeline's rate on JPEG records."""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


def flops_of(compiled: Any) -> float:
    """FLOPs of one call of a compiled function (XLA's cost analysis; NaN if unknown)."""
    cost = compiled.cost_analysis()
    if isinstance(cost, Sequence):  # older jax: one dict per device
        cost = cost[0]
    return float((cost or {}).get("flops", float("nan")))


def compiled_bytes(compiled: Any) -> int | None:
    """Arguments + outputs + temporaries of a compiled function (XLA's memory analysis), the
    footprint one call needs on its device; None where the backend does not say."""
    try:
        m = compiled.memory_analysis()
    except Exception:  # not every backend implements it
        return None
    if m is None:
        return None
    parts = ("argument_size_in_bytes", "output_size_in_bytes", "temp_size_in_bytes")
    return int(sum(getattr(m, p, 0) for p in parts) - getattr(m, "alias_size_in_bytes", 0))


def peak_device_bytes(device: Any) -> int | None:
    """The backend's peak bytes in use on ``device`` so far in this process (GPU, TPU);
    None on CPU, whose backend keeps no such count."""
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    return int(stats.get("peak_bytes_in_use", 0)) or None if stats else None


def matmul_step(n: int, dtype: Any) -> tuple[Any, float]:
    """A compiled ``[n, n] @ [n, n]`` in ``dtype`` (float32 accumulation) and its FLOPs."""
    key = jax.random.key(0)
    a = jax.random.normal(key, (n, n), jnp.float32).astype(dtype)
    b = jax.random.normal(jax.random.fold_in(key, 1), (n, n), jnp.float32).astype(dtype)
    compiled = (
        jax.jit(lambda x, y: jnp.matmul(x, y, preferred_element_type=jnp.float32))
        .lower(a, b)
        .compile()
    )
    return (lambda: compiled(a, b)), 2.0 * n**3


def jpeg_records(
    num: int, height: int, width: int, num_objects: int, num_propositions: int, seed: int = 0
) -> list[dict[str, Any]]:
    """``num`` in-memory records of the pipeline's schema with 4 pre and 4 post JPEG frames of
    ``height x width``: smooth random images (bilinear upsampling of 1/8-size noise), which
    encode and decode like camera frames rather than like pixel noise."""
    from PIL import Image

    from gp_jax.data.images import encode_jpeg

    rng = np.random.default_rng(seed)

    def frame() -> bytes:
        small = rng.integers(0, 256, (max(1, height // 8), max(1, width // 8), 3), np.uint8)
        big = Image.fromarray(small).resize((width, height), Image.BILINEAR)
        return encode_jpeg(np.asarray(big))

    def boxes() -> np.ndarray:
        xy = rng.uniform(0, 0.5, (4, num_objects, 2)) * (width, height)
        wh = rng.uniform(0.1, 0.5, (4, num_objects, 2)) * (width, height)
        return np.concatenate([xy, xy + wh], -1).astype(np.float32)

    frames = [frame() for _ in range(8)]  # shared: decoding, not encoding, is measured
    return [
        {
            "pre_frames": frames[:4],
            "post_frames": frames[4:],
            "pre_boxes": boxes(),
            "post_boxes": boxes(),
            "pre_present": np.ones((4, num_objects), bool),
            "post_present": np.ones((4, num_objects), bool),
            "labels": rng.random((2, 2, num_propositions)) < 0.1,
        }
        for _ in range(num)
    ]


def pipeline_rate(
    records: list[dict[str, Any]], batch: int, height: int, width: int, workers: int
) -> float:
    """Examples/s of the grain input pipeline (JPEG decode, resize, pad, collate) over one
    epoch of ``records`` with ``workers`` processes (0: in this process)."""
    from gp_jax.data import pipeline

    cfg = pipeline.PipelineConfig(batch_size=batch, height=height, width=width, num_workers=workers)
    start = time.perf_counter()
    n = sum(int(b["mask"].sum()) for b in pipeline.epoch_batches(records, 0, cfg))
    return n / (time.perf_counter() - start)


def median_seconds(fn: Any, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return statistics.median(times)
