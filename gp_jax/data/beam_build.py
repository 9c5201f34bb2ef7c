"""The build as an Apache Beam pipeline: the same records and report as the local build.

`build_beam` builds SSv2 + Something-Else (as `build.build`), `build_beam_manifest` a JSON
Lines manifest (as `build.build_manifest`: the driver reads the manifest and each chunk's
task file carries its videos' boxes, so steps 1-2's box streaming and join are left out).

    pip install -e '.[beam]'

Steps (the planning and the metadata are the local build's own code):

1. The driver plans as the local build does (`build.start_build`): label files, action
   calls, splits, chunks of `videos_per_shard` videos, and which chunks are done already. It
   streams the box files once to learn which videos have boxes, but keeps none of them.
2. The pipeline: the pending tasks (read by workers from one file per chunk that the driver
   writes under `<out>/beam_tasks/`), keyed by video id, are joined (`CoGroupByKey`) with the
   boxes that workers stream out of the part files (one part per worker, only the videos of
   the tasks kept). Each joined video is decoded, keyframed and encoded by
   `build.process_video`; the results are grouped by chunk and each chunk's shard and
   summary are written by a worker (`build.write_chunk`, atomic: temporary name, renamed).
3. The driver reads the chunk summaries back and finalises the metadata once
   (`build.finish_build`): readable by `tfds.builder_from_directory` without TensorFlow.

Failed work is redone in two ways. The runner retries a failed bundle (writing a shard is
atomic and gives the same bytes, so a retried write is harmless). A failed job rerun with
`--resume` on the same output plans again and runs only the chunks whose shard or summary is
missing.

The output folder and the videos must be paths every worker can open (a local disk for the
DirectRunner, a shared mount on a cluster): shards are written with array_record's file
writer.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import shutil
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from gp_jax.data import build as bd
from gp_jax.data import ssv2
from gp_jax.data.listing import VideoBoxes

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
    "dataflow": "DataflowRunner",
    "flink": "FlinkRunner",
    "spark": "SparkRunner",
}
_METRICS = "gp_jax.build"
TASKS_DIR = "beam_tasks"  # under the output folder while a Beam build runs


def _write_tasks(
    task_dir: Path, split: str, index: int, chunk: Sequence[bd._Task], keep_boxes: bool = False
) -> str:
    """Pickles a chunk's tasks, without their per-call labels (and boxes, unless
    `keep_boxes`: no join will bring them); returns the path."""
    task_dir.mkdir(parents=True, exist_ok=True)
    path = task_dir / f"{split}-{index:05d}.pkl"
    slim = [
        dataclasses.replace(t, labels=None, lits=None, boxes=t.boxes if keep_boxes else None)
        for t in chunk
    ]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(pickle.dumps(slim, protocol=pickle.HIGHEST_PROTOCOL))
    os.replace(tmp, path)
    return str(path)


def _read_tasks(path: str) -> Iterator[tuple[str, tuple[int, bd._Task]]]:
    """A chunk's task file -> (video id, (position in the chunk, task))."""
    with open(path, "rb") as f:
        for pos, task in enumerate(pickle.load(f)):
            yield task.id, (pos, task)


class _ReadPart(beam.DoFn):
    """One part file -> (video id, (part index, VideoBoxes)) for the kept ids, streamed."""

    def __init__(self, objects: Sequence[str], categories: Mapping[str, str]):
        self.objects, self.categories = tuple(objects), dict(categories)

    def process(
        self, part: tuple[int, str], keep: Iterable[str]
    ) -> Iterator[tuple[str, tuple[int, VideoBoxes]]]:
        index, path = part
        keep = set(keep)
        for _, vid, vb in ssv2.iter_boxes([path], self.objects, self.categories, keep):
            yield vid, (index, vb)


class _ProcessVideo(beam.DoFn):
    """(video id, {task, boxes}) -> ((split, chunk), (position, _Result)): one video's work."""

    def __init__(self, per_call: Mapping[str, tuple[Any, Any]]):
        self.per_call = dict(per_call)  # action call -> (labels [2, 2, N], box literals)

    def process(
        self, element: tuple[str, Mapping[str, Iterable]]
    ) -> Iterator[tuple[tuple[str, int], tuple[int, Any]]]:
        _vid, joined = element
        parts = sorted(joined["boxes"], key=lambda x: x[0])  # file order, as read_boxes
        for pos, task in joined["task"]:
            boxes = task.boxes  # carried by the task, or joined from the part files
            for _, vb in parts:  # a video in two parts: merged as the local build does
                boxes = vb if boxes is None else ssv2.merge_boxes(boxes, vb)
            if boxes is None:  # the box files changed since planning
                res = bd._Result(task.id, task.split, task.shard, None, "no_boxes")
            else:
                labels, lits = self.per_call[task.call]
                full = dataclasses.replace(task, labels=labels, lits=lits, boxes=boxes)
                res = bd.process_video(full)
            Metrics.counter(_METRICS, "videos").inc()
            if res.reason:
                Metrics.counter(_METRICS, f"skipped_{res.reason}").inc()
            yield (task.split, task.shard), (pos, res)


class _WriteShard(beam.DoFn):
    """((split, chunk), [(position, _Result)]) -> the chunk's shard and summary, written."""

    def __init__(self, out: str, num_propositions: int, num_objects: int):
        self.out, self.n, self.o = out, num_propositions, num_objects

    def setup(self) -> None:
        from gp_jax.data import records  # tfds: imported on the worker, once

        self.feats = records.features(num_propositions=self.n, num_objects=self.o)

    def process(self, element: tuple[tuple[str, int], Iterable]) -> Iterator[tuple[str, int, int]]:
        (split, index), items = element
        results = [r for _, r in sorted(items, key=lambda x: x[0])]  # chunk order
        summary = bd.write_chunk(Path(self.out), split, index, results, self.feats)
        Metrics.counter(_METRICS, "shards").inc()
        yield split, index, len(summary["written"])


def pipeline_options(
    runner: str, pipeline_args: Sequence[str], workers: int
) -> Any:  # apache_beam.options.pipeline_options.PipelineOptions
    """Beam options from the runner name and the runner's own flags.

    The DirectRunner runs in multi_processing mode with `workers` processes unless
    `--direct_running_mode` or `--direct_num_workers` say otherwise: the local build's
    `--workers` carries over.
    """
    from apache_beam.options.pipeline_options import PipelineOptions

    if runner not in RUNNERS:
        raise bd.BuildError(f"--runner must be one of {', '.join(RUNNERS)}, got {runner!r}")
    args = list(pipeline_args)
    if runner == "direct":
        if not any(a.startswith("--direct_running_mode") for a in args):
            args.append("--direct_running_mode=multi_processing")
        if not any(a.startswith("--direct_num_workers") for a in args):
            args.append(f"--direct_num_workers={workers}")
    return PipelineOptions(args, runner=RUNNERS[runner])


def _watch(
    out: Path, pending: list[tuple[str, int, list]], progress: bool, stop: threading.Event
) -> None:
    """Progress from the chunk summaries workers write: videos/s and time left (tqdm)."""
    from tqdm import tqdm

    left = {(s, i): len(c) for s, i, c in pending}
    total = sum(left.values())
    with tqdm(total=total, unit="video", desc="videos (beam)", disable=not progress) as bar:
        while left and not stop.is_set():
            for key in [k for k in left if bd._summary_path(out, *k).is_file()]:
                bar.update(left.pop(key))
            stop.wait(1.0)
        for key in [k for k in left if bd._summary_path(out, *k).is_file()]:
            bar.update(left.pop(key))


def build_beam(
    labels_dir: str | os.PathLike,
    videos_dir: str | os.PathLike,
    box_paths: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    domain: bd.Domain,
    config: bd.BuildConfig | None = None,
    resume: bool = False,
    progress: bool = True,
    runner: str = "direct",
    pipeline_args: Sequence[str] = (),
) -> dict[str, Any]:
    """Runs the SSv2 build on Beam and returns the report (as `build.build`'s, also written
    to `out/build_report.json`); `timing.workers` names the runner.
    """
    config = config or bd.BuildConfig()
    options = pipeline_options(runner, pipeline_args, config.workers)
    listing = bd.ssv2_listing(labels_dir, videos_dir, box_paths, domain, with_boxes=False)
    parts = list(enumerate(str(p) for p in ssv2.box_files(box_paths)))
    return _run(listing, parts, out, domain, config, resume, progress, runner, options)


def build_beam_manifest(
    manifest_path: str | os.PathLike,
    out: str | os.PathLike,
    domain: bd.Domain,
    config: bd.BuildConfig | None = None,
    resume: bool = False,
    progress: bool = True,
    runner: str = "direct",
    pipeline_args: Sequence[str] = (),
) -> dict[str, Any]:
    """Runs a manifest build on Beam (as `build.build_manifest`'s); the driver reads the
    manifest, and each chunk's task file carries its videos' boxes (no join)."""
    from gp_jax.data import manifest

    config = config or bd.BuildConfig()
    options = pipeline_options(runner, pipeline_args, config.workers)
    listing = manifest.listing(manifest_path, domain.pddl)
    return _run(listing, None, out, domain, config, resume, progress, runner, options)


def _run(
    listing: Any,
    parts: list[tuple[int, str]] | None,
    out: str | os.PathLike,
    domain: bd.Domain,
    config: bd.BuildConfig,
    resume: bool,
    progress: bool,
    runner: str,
    options: Any,
) -> dict[str, Any]:
    """The pipeline over a listing; `parts`: the box files to join by video id (SSv2), or
    None when the tasks carry their boxes."""
    st = bd.start_build(listing, out, domain, config, resume)
    per_call = {t.call: (t.labels, t.lits) for _, _, c in st.pending for t in c}
    # the tasks of each chunk go to a file beside the shards, so that the pipeline itself
    # carries only chunk names (a graph of 130,000 tasks is too big for a job submission)
    task_dir = st.out / TASKS_DIR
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
            with beam.Pipeline(options=options) as p:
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
                            _ReadPart(domain.pddl.objects, domain.categories),
                            keep=beam.pvalue.AsList(ids),
                        )
                    )
                    joined = {"task": keyed, "boxes": boxes} | "Join" >> beam.CoGroupByKey()
                _ = (
                    joined
                    | "Process" >> beam.ParDo(_ProcessVideo(per_call))
                    | "ByChunk" >> beam.GroupByKey()
                    | "Write" >> beam.ParDo(_WriteShard(str(st.out), n, o))
                )
        finally:
            stop.set()
            watcher.join()
    process_s = time.perf_counter() - t_process
    shutil.rmtree(task_dir, ignore_errors=True)
    timing = {"decode_s": 0.0, "encode_s": 0.0, "video_s": 0.0, "write_s": 0.0}
    for s, i, _chunk in st.pending:
        path = bd._summary_path(st.out, s, i)
        if not path.is_file():
            raise bd.BuildError(f"{path}: the pipeline finished without writing this chunk")
        summary = json.loads(path.read_text())
        for k, v in summary.get("timing", {}).items():
            timing[k] += v
        st.add_chunk(s, summary)
    return bd.finish_build(
        st, domain, config, timing, process_s, num_pending, workers=f"beam:{runner}"
    )
