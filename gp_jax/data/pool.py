"""The local runner's worker pool: one function over chunks of items, in order.

Kept apart from the build so that it knows nothing of videos: `map_chunks(fn, chunks)`
yields `[fn(x) for x in chunk]` for each chunk, computed in `workers` spawned processes
(`fn` and the items must pickle), with a progress bar over the items.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from typing import Any


def map_chunks(
    fn: Callable[[Any], Any],
    chunks: Sequence[Sequence[Any]],
    workers: int,
    progress: bool,
    desc: str = "videos",
) -> Iterator[list[Any]]:
    """Yields the results of each chunk, in order (a chunk as soon as its last item is done)."""
    from tqdm import tqdm

    total = sum(len(c) for c in chunks)
    bar = tqdm(total=total, unit="video", desc=desc, disable=not progress, smoothing=0.1)

    def by_chunk(results: Iterator[Any]) -> Iterator[list[Any]]:
        for chunk in chunks:
            out = []
            for _ in chunk:
                out.append(next(results))
                bar.update(1)
            yield out

    flat = (x for chunk in chunks for x in chunk)
    try:
        if workers <= 1:
            yield from by_chunk(map(fn, flat))
            return
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(workers) as p:
            yield from by_chunk(p.imap(fn, flat, chunksize=4))
    finally:
        bar.close()
