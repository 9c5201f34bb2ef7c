"""The build as an Apache Beam pipeline: the same records and report as the local build.

`run` is what `build.build` calls for every runner but the local one: a listing made without
boxes (its `box_source` names the box files and how to read them, as 20BN's source does
with `with_boxes=False`: the boxes are joined by video id in the pipeline), or a manifest (or any listing with boxes) with each chunk's task file carrying
its videos' boxes (no join).

    pip install -e '.[beam]'

Steps (the planning and the metadata are the local build's own code):

1. The driver plans as the local build does (`build_stages.start_build`): label files, action
   calls, splits, chunks of `videos_per_shard` videos, and which chunks are done already. It
   streams the box files once to learn which videos have boxes, but keeps none of them.
2. The pipeline: the pending tasks (read by workers from one file per chunk that the driver
   writes under `<out>/beam_tasks/`), keyed by video id, are joined (`CoGroupByKey`) with the
   boxes that workers stream out of the part files (one part per worker, only the videos of
   the tasks kept). Each joined video is decoded, keyframed and encoded by
   `build_stages.process_video`; the results are grouped by chunk and each chunk's shard and
   summary are written by a worker (`build_stages.write_chunk`: to local scratch, then copied to
   the output, which appears complete or not at all).
3. The driver reads the chunk summaries back and finalises the metadata once
   (`build_stages.finish_build`): readable by `tfds.builder_from_directory` without TensorFlow.

Runners: the DirectRunner (`--direct_num_workers`, default `--workers`), Dask
(`apache_beam.runners.dask`, on `dask.distributed`: `Runner.dask_address` joins a running
scheduler, else a `LocalCluster` of `--workers` processes is started and closed at the
end), and Dataflow, Flink and Spark with their own flags. Metrics: each video and shard
increments the `gp_jax.build` counters; runners that collect metrics (Direct, Dataflow)
report them at the end, Beam's Dask runner collects none.

Failed work is redone in two ways. The runner retries a failed bundle (writing a shard is
atomic and gives the same bytes, so a retried write is harmless). A failed job rerun with
`--resume` on the same output plans again and runs only the chunks whose shard or summary is
missing.

The output may be a local folder or a URL on any Beam filesystem (`gs://...`,
`gp_jax.data.storage`); the videos and box files must be paths every worker can open (a
local disk for the DirectRunner, a shared mount on a cluster).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import pickle
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from gp_jax.data import build_files as files
from gp_jax.data import build_stages as stages
from gp_jax.data import storage
from gp_jax.data.listing import BoxSource, Listing, VideoBoxes

try:
    import apache_beam as beam
    from apache_beam.metrics import Metrics
except ImportError as e:  # the local build needs no Beam; this module does
    raise ImportError(
        f"the Beam build needs Apache Beam: pip install -e '.[beam]' ({e}); "
        "without --runner the build runs locally"
    ) from e

RUNNERS = {
    "direct": "DirectRunner",
    "dask": "apache_beam.runners.dask.dask_runner.DaskRunner",
    "dataflow": "DataflowRunner",
    "flink": "FlinkRunner",
    "spark": "SparkRunner",
}
_METRICS = "gp_jax.build"
TASKS_DIR = "beam_tasks"  # under the output folder while a Beam build runs


def _write_tasks(
    task_dir: str, split: str, index: int, chunk: Sequence[stages._Task], keep_boxes: bool = False
) -> str:
    """Pickles a chunk's tasks, without their per-call labels and literals (and boxes,
    unless `keep_boxes`: no join will bring them); returns the path."""
    path = storage.join(task_dir, f"{split}-{index:05d}.pkl")
    slim = [
        dataclasses.replace(
            t, labels=None, lits=None, contact_lits=None, boxes=t.boxes if keep_boxes else None
        )
        for t in chunk
    ]
    storage.write_bytes(path, pickle.dumps(slim, protocol=pickle.HIGHEST_PROTOCOL))
    return path


def _read_tasks(path: str) -> Iterator[tuple[str, tuple[int, stages._Task]]]:
    """A chunk's task file -> (video id, (position in the chunk, task))."""
    for pos, task in enumerate(pickle.loads(storage.read_bytes(path))):
        yield task.id, (pos, task)


class _ReadPart(beam.DoFn):
    """One box file -> (video id, (file index, VideoBoxes)) for the kept ids, streamed by
    the listing's `BoxSource`."""

    def __init__(self, source: BoxSource):
        self.source = source

    def process(
        self, part: tuple[int, str], keep: Iterable[str]
    ) -> Iterator[tuple[str, tuple[int, VideoBoxes]]]:
        index, path = part
        keep = set(keep)
        for vid, vb in self.source.read(path, keep):
            yield vid, (index, vb)


class _ProcessVideo(beam.DoFn):
    """(video id, {task, boxes}) -> ((split, chunk), (position, _Result)): one video's work."""

    def __init__(self, per_call: Mapping[str, tuple[Any, Any, Any]], source: BoxSource | None):
        # action call -> (labels [2, 2, N], box literals, those under `contact`)
        self.per_call = dict(per_call)
        self.source = source  # merges a video's boxes from several files (None: no join)

    def process(
        self, element: tuple[str, Mapping[str, Iterable]]
    ) -> Iterator[tuple[tuple[str, int], tuple[int, Any]]]:
        _vid, joined = element
        parts = sorted(joined["boxes"], key=lambda x: x[0])  # file order, as the source reads
        for pos, task in joined["task"]:
            boxes = task.boxes  # carried by the task, or joined from the box files
            for _, vb in parts:  # a video in two files: merged as the local build does
                boxes = vb if boxes is None else self.source.merge(boxes, vb)
            if boxes is None:  # the box files changed since planning
                res = stages._Result(task.id, task.split, task.shard, None, "no_boxes")
            else:
                labels, lits, strict = self.per_call[task.call]
                full = dataclasses.replace(
                    task, labels=labels, lits=lits, contact_lits=strict, boxes=boxes
                )
                res = stages.process_video(full)
            Metrics.counter(_METRICS, "videos").inc()
            if res.reason:
                Metrics.counter(_METRICS, f"skipped_{res.reason}").inc()
            yield (task.split, task.shard), (pos, res)


class _WriteShard(beam.DoFn):
    """((split, chunk), [(position, _Result)]) -> the chunk's shard and summary, written."""

    def __init__(self, out: str, num_propositions: int, num_objects: int, domain_hash: str):
        self.out, self.n, self.o = out, num_propositions, num_objects
        self.domain_hash = domain_hash

    def setup(self) -> None:
        from gp_jax.data import records  # tfds: imported on the worker, once

        self.feats = records.features(num_propositions=self.n, num_objects=self.o)

    def process(self, element: tuple[tuple[str, int], Iterable]) -> Iterator[tuple[str, int, int]]:
        (split, index), items = element
        results = [r for _, r in sorted(items, key=lambda x: x[0])]  # chunk order
        summary = stages.write_chunk(self.out, split, index, results, self.feats, self.domain_hash)
        Metrics.counter(_METRICS, "shards").inc()
        yield split, index, len(summary["written"])


def pipeline_options(runner: stages.Runner, workers: int, dask_address: str | None = None) -> Any:
    """Beam options (apache_beam's PipelineOptions) from the runner and its own flags.

    The DirectRunner runs in multi_processing mode with `workers` processes unless
    `--direct_running_mode` or `--direct_num_workers` say otherwise: the local build's
    `--workers` carries over. Dask joins `dask_address` (else `runner.dask_address`); on
    Dask a chunk (`videos_per_shard` videos) is the unit of parallel work.
    """
    from apache_beam.options.pipeline_options import PipelineOptions

    if runner.name not in RUNNERS:
        raise stages.BuildError(
            f"--runner must be one of {', '.join(RUNNERS)}, got {runner.name!r}"
        )
    args = list(runner.pipeline_args)
    if runner.name == "direct":
        if not any(a.startswith("--direct_running_mode") for a in args):
            args.append("--direct_running_mode=multi_processing")
        if not any(a.startswith("--direct_num_workers") for a in args):
            args.append(f"--direct_num_workers={workers}")
    if runner.name == "dask":
        address = dask_address or runner.dask_address
        if address:
            args.append(f"--dask_client_address={address}")
        # a created collection becomes one Dask partition per element (Beam's default packs
        # 128 into one, and the shuffles keep the partition count): chunks run in parallel
        if not any(a.startswith(("--dask_npartitions", "--dask_partition_size")) for a in args):
            args.append("--dask_partition_size=1")
    return PipelineOptions(args, runner=RUNNERS[runner.name])


@contextlib.contextmanager
def _dask_scheduler(runner: stages.Runner, workers: int) -> Iterator[str | None]:
    """The Dask scheduler's address: the given one, or a LocalCluster's for the build (none
    when Beam's own `--dask_client_address` or `--dask_scheduler_file` names the cluster)."""
    own = ("--dask_client_address", "--dask_scheduler_file")
    if (
        runner.name != "dask"
        or runner.dask_address
        or any(a.startswith(own) for a in runner.pipeline_args)
    ):
        yield runner.dask_address
        return
    try:
        from dask.distributed import LocalCluster
    except ImportError as e:
        raise stages.BuildError(
            f"--runner dask needs dask.distributed: pip install -e '.[beam]' ({e})"
        ) from e

    # one thread per process: decoding and JPEG encoding hold the GIL in places
    with LocalCluster(
        n_workers=max(workers, 1), threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster.scheduler_address


def _watch(
    out: str, pending: list[tuple[str, int, list]], progress: bool, stop: threading.Event
) -> None:
    """Progress from the chunk summaries workers write: videos/s and time left (tqdm)."""
    from tqdm import tqdm

    left = {files.summary_path(out, s, i).rsplit("/", 1)[-1]: len(c) for s, i, c in pending}
    total = sum(left.values())

    def tick(bar: Any) -> None:  # one listing of parts/ per poll
        for name in files.done_summaries(out) & set(left):
            bar.update(left.pop(name))

    with tqdm(total=total, unit="video", desc="videos (beam)", disable=not progress) as bar:
        while left and not stop.is_set():
            tick(bar)
            stop.wait(1.0)
        tick(bar)


def _counters(result: Any) -> dict[str, int] | None:
    """The `gp_jax.build` counters of a finished pipeline, or None (the runner keeps none)."""
    from apache_beam.metrics.metric import MetricsFilter

    try:
        found = result.metrics().query(MetricsFilter().with_namespace(_METRICS))["counters"]
    except NotImplementedError:  # Beam's Dask runner collects no metrics
        return None
    return {c.key.metric.name: int(c.committed or c.attempted or 0) for c in found}


def run(
    listing: Listing,
    out: str | os.PathLike,
    domain: stages.Domain,
    config: stages.BuildConfig,
    runner: stages.Runner,
    resume: bool = False,
    progress: bool = True,
    t_start: float | None = None,
) -> dict[str, Any]:
    """Runs the build of a listing as a Beam pipeline on `runner`; returns the report (as
    the local build's, also written to `out/build_report.json`); `timing.workers` names the
    runner. A listing with a `box_source` has its boxes joined by video id in the pipeline.
    """
    source = listing.box_source
    parts = list(enumerate(source.files)) if source is not None and source.files else None
    st = stages.start_build(listing, out, domain, config, resume)
    if t_start is not None:  # the report's total includes reading the source
        st.t_start = t_start
    per_call = {t.call: (t.labels, t.lits, t.contact_lits) for _, _, c in st.pending for t in c}
    # the tasks of each chunk go to a file beside the shards, so that the pipeline itself
    # carries only chunk names (a graph of 130,000 tasks is too big for a job submission)
    task_dir = storage.join(st.out, TASKS_DIR)
    chunks = []
    for s, i, chunk in st.pending:
        chunks.append(_write_tasks(task_dir, s, i, chunk, keep_boxes=parts is None))
    n, o = len(domain.pddl.propositions), len(domain.pddl.objects)
    num_pending = st.num_pending
    t_process = time.perf_counter()
    if chunks:
        stop = threading.Event()
        watcher = threading.Thread(
            target=_watch, args=(st.out, st.pending, progress, stop), daemon=True
        )
        watcher.start()
        try:
            with _dask_scheduler(runner, config.workers) as address:
                options = pipeline_options(runner, config.workers, address)
                p = beam.Pipeline(options=options)
                keyed = (
                    p
                    | "Chunks" >> beam.Create(chunks, reshuffle=True)
                    | "Tasks" >> beam.FlatMap(_read_tasks)
                )
                if parts is None:
                    joined = keyed | "Wrap" >> beam.MapTuple(
                        lambda vid, task: (vid, {"task": [task], "boxes": []})
                    )
                else:
                    ids = keyed | "Ids" >> beam.Keys()
                    boxes = (
                        p
                        | "Parts" >> beam.Create(parts)
                        | "SpreadParts" >> beam.Reshuffle()
                        | "ReadParts"
                        >> beam.ParDo(
                            _ReadPart(source),
                            keep=beam.pvalue.AsList(ids),
                        )
                    )
                    joined = {"task": keyed, "boxes": boxes} | "Join" >> beam.CoGroupByKey()
                _ = (
                    joined
                    | "Process" >> beam.ParDo(_ProcessVideo(per_call, source))
                    | "ByChunk" >> beam.GroupByKey()
                    | "Write" >> beam.ParDo(_WriteShard(st.out, n, o, domain.hash))
                )
                result = p.run()
                try:
                    result.wait_until_finish()
                finally:
                    client = getattr(result, "client", None)  # Dask's: closed before its cluster
                    if client is not None:
                        client.close()
            counters = _counters(result)
            if counters is not None:
                logging.info("beam counters (%s): %s", _METRICS, counters)
        finally:
            stop.set()
            watcher.join()
    process_s = time.perf_counter() - t_process
    storage.delete([storage.join(task_dir, name) for name in storage.list_files(task_dir)])
    if not storage.is_remote(task_dir):
        with contextlib.suppress(OSError):
            Path(task_dir).rmdir()
    timing = {"decode_s": 0.0, "encode_s": 0.0, "video_s": 0.0, "write_s": 0.0}
    done = files.done_summaries(st.out)
    for s, i, _chunk in st.pending:
        path = files.summary_path(st.out, s, i)
        if path.rsplit("/", 1)[-1] not in done:
            raise stages.BuildError(f"{path}: the pipeline finished without writing this chunk")
        summary = files.read_json(path)
        for k, v in summary.get("timing", {}).items():
            timing[k] += v
        st.add_chunk(s, i, summary)
    return stages.finish_build(
        st, domain, config, timing, process_s, num_pending, workers=f"beam:{runner.name}"
    )
