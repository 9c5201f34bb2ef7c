"""Build compact sharded records from action-labelled videos with object boxes.

Flow: a source -> its videos in the internal form (`gp_jax.data.listing`: one candidate per
video with its ground call and boxes) -> splits and chunks -> keyframes chosen from
box-decidable literals (`gp_jax.data.keyframes`) or the action's given boundaries -> decode
through the last annotated frame, converting only the keyframes (PyAV) -> JPEG -> ArrayRecord shards (`gp_jax.data.records`), one
shard per fixed chunk of candidate videos. Sources: a JSON Lines manifest over any domain
(`gp_jax.data.manifest.listing`) and an environment's reader of a published collection
(20BN's: `gp_jax.envs.twentybn.source`); everything after the
listing is the same code. One entry point, `build(listing, out, domain, options, runner)`:
the local runner processes the videos in `options.workers` local processes; every other
runner (`Runner.name`: direct, dask, dataflow, flink, spark) runs the same per-video work
(`process_video`, `write_chunk`) as an Apache Beam pipeline (`gp_jax.data.beam_build`).
Both run the stages of `gp_jax.data.build_stages`, which defines the settings (`Domain`,
`BuildConfig`, `Runner`), the skip reasons and the report.
`out` is a local folder or a URL on any Beam filesystem (`gp_jax.data.storage`).

Every listed video (and every boxed video that no label file lists) ends in exactly one
place of `build_report.json`: `written[split]` or `skipped[reason]`. Reasons:

    malformed_line          manifest line that breaks the schema (`<manifest>:<line>`)
    not_in_domain           manifest call or object that the domain does not have
    object_without_boxes    manifest maps an object to a track no frame has a box for
    test_split_unlabelled   official test split (no labels, no boxes)
    unknown_template        template not in the labels file
    excluded_template       the domain's template table does not model it
    bad_record              the template table rejects the record (ValueError, e.g. slots),
                            or its id is not a plain file name (`../x`)
    no_boxes                no boxes for the video in the source's box files
    not_in_labels           boxes for a video no label file lists
    missing_file            no video file (or frame folder) where the listing says
    corrupt_video           PyAV cannot decode it, or it ends before its announced length
    boxes_past_end          boxes on frames past the video's last frame: the annotations and
                            the decoded frames do not line up, so no frame's boxes can be trusted
    no_usable_keyframes     no pre and post frame consistent with the box literals
    over_limit              left out by --limit

Resuming: the candidates of each split are cut into fixed chunks of `videos_per_shard`; a
chunk is done when its shard and its summary (`parts/<split>-<index>.json`, written after
the shard) exist. A resumed build redoes only unfinished chunks; the configuration is stored
in `build_config.json` and must match.

Splits: a manifest line's own split, else the train pool, of which `val_fraction` (15%)
goes to val by a seeded permutation. A source may set splits itself (20BN as in the paper:
test = the official validation split; the official train split is the train pool).
"""

from __future__ import annotations

import os
import time
from typing import Any

from gp_jax.data import pool
from gp_jax.data.build_stages import (
    BuildConfig,
    BuildError,
    Domain,
    Runner,
    finish_build,
    process_video,
    start_build,
    write_chunk,
)
from gp_jax.data.listing import Listing


def build(
    listing: Listing,
    out: str | os.PathLike,
    domain: Domain,
    options: BuildConfig = BuildConfig(),
    runner: Runner = Runner(),
    resume: bool = False,
    progress: bool = True,
    t_start: float | None = None,
) -> dict[str, Any]:
    """Builds a source's listing (`manifest.listing`, an environment's) on `runner`; returns
    the report (also written to `out/build_report.json`). `t_start`: when reading the
    source began (the report's total includes it).
    """
    if runner.name != "local":
        try:
            from gp_jax.data import beam_build
        except ImportError as e:  # Beam not installed: say how to get it
            raise BuildError(str(e)) from e
        return beam_build.run(listing, out, domain, options, runner, resume, progress, t_start)
    if listing.box_source is not None:
        raise BuildError("a listing made without boxes (with_boxes=False) is for a Beam runner")
    st = start_build(listing, out, domain, options, resume)
    if t_start is not None:
        st.t_start = t_start
    timing = {"decode_s": 0.0, "encode_s": 0.0, "video_s": 0.0, "write_s": 0.0}
    num_pending = st.num_pending
    t_process = time.perf_counter()
    chunks = [c for _, _, c in st.pending]
    for res_chunk, (s, i, _chunk) in zip(
        pool.map_chunks(process_video, chunks, options.workers, progress), st.pending, strict=True
    ):
        summary = write_chunk(st.out, s, i, res_chunk, st.feats, domain.hash)
        for k, v in summary["timing"].items():
            timing[k] += v
        st.add_chunk(s, i, summary)
    process_s = time.perf_counter() - t_process
    return finish_build(st, domain, options, timing, process_s, num_pending)
