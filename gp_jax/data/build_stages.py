"""The stages of a build that every runner shares (`gp_jax.data.build` runs them locally,
`gp_jax.data.beam_build` as a Beam pipeline): the build's settings (`Domain`, `BuildConfig`,
`Runner`), the plan of a listing (`plan_listing`, `start_build`), one video's work
(`process_video`), one chunk's shard and summary (`write_chunk`) and the metadata and report
written once at the end (`finish_build`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax.data import build_files as files
from gp_jax.data import keyframe_audit as kfa
from gp_jax.data import keyframes as kf
from gp_jax.data import records, storage
from gp_jax.data.boxes import frame_boxes
from gp_jax.data.images import encode_jpeg
from gp_jax.data.listing import Candidate, Listing, VideoBoxes, sorted_ids
from gp_jax.data.video import VideoError, read_frames
from gp_jax.pddl.combos import Layout
from gp_jax.pddl.limits import PddlLimits

REPORT_FILE = "build_report.json"
CONFIG_FILE = "build_config.json"
SPLITS = ("train", "val", "test")
REASONS = (
    "malformed_line",
    "not_in_domain",
    "object_without_boxes",
    "test_split_unlabelled",
    "unknown_template",
    "excluded_template",
    "bad_record",
    "no_boxes",
    "not_in_labels",
    "missing_file",
    "corrupt_video",
    "boxes_past_end",
    "no_usable_keyframes",
    "over_limit",
)


class BuildError(RuntimeError):
    """The build cannot go on (bad input, or a resume that does not match)."""


@dataclasses.dataclass
class Domain:
    """What the build needs of an environment: its Pddl and its template table.

    Attributes:
      pddl: a `gp_jax.pddl.Pddl` (objects, propositions, predicates, partial_states, hash).
      call_for: the environment's template map for a source whose records name their
        action by a template: record dict -> ground action call, or None when the template
        is not modelled (None: a manifest names its calls itself).
      name: a short name stored in the metadata.
      categories: a box source's category names -> object names (empty: the source's own).
      visible_predicate, touching_predicate: the predicates boxes can decide.
    """

    pddl: Any
    call_for: Callable[[Mapping[str, Any]], str | None] | None = None
    name: str = "custom"
    categories: Mapping[str, str] = dataclasses.field(default_factory=dict)
    visible_predicate: str = "visible"
    touching_predicate: str = "touching"

    @property
    def hash(self) -> str:
        h = getattr(self.pddl, "hash", None)
        if h:
            return str(h)
        text = "\n".join(self.pddl.propositions)
        return hashlib.sha256(text.encode()).hexdigest()


def domain_from_files(
    domain_path: str | os.PathLike,
    problem_path: str | os.PathLike,
    volatile: Sequence[str] = (),
    derived: Sequence[str] = (),
    frame: str = "stated",
    visible_predicate: str = "visible",
    touching_predicate: str = "touching",
    limits: PddlLimits | None = None,
) -> Domain:
    """A user's PDDL domain and problem as the build takes them (for a manifest build).

    `distinct_arguments=True`: the network's grid holds distinct objects only. The frame
    rule, volatile and derived predicates become the label rule recorded with the records.
    `limits`: a `gp_jax.pddl.PddlLimits` (None: the defaults), stored with the text.
    """
    from gp_jax.pddl import Pddl

    pddl = Pddl.load(
        domain_path, problem_path, volatile=volatile, derived=derived, frame=frame,
        distinct_arguments=True, limits=limits,
    )  # fmt: skip
    return Domain(
        pddl, None, pddl.domain_name, {}, visible_predicate=visible_predicate,
        touching_predicate=touching_predicate,
    )  # fmt: skip


@dataclasses.dataclass(frozen=True)
class BuildConfig:
    """Settings of a build (all but `workers`, `limit`-free parts are checked on resume)."""

    frames_per_phase: int = 4  # K
    jpeg_quality: int = 90
    val_fraction: float = 0.15
    split_seed: int = 0
    videos_per_shard: int = 256
    workers: int = 1
    limit: int | None = None
    keyframe_rule: kf.Rule = kf.Rule()  # `kf.OVERLAP`: the first rule, by name


RUNNERS = ("local", "direct", "dask", "dataflow", "flink", "spark")


@dataclasses.dataclass(frozen=True)
class Runner:
    """Where the per-video work runs.

    Attributes:
      name: "local" (processes on this machine, no Beam needed) or a Beam runner: "direct",
        "dask", "dataflow", "flink", "spark" (`gp_jax.data.beam_build`).
      pipeline_args: the Beam runner's own flags (`--project=...`, `--direct_num_workers=8`).
      dask_address: the Dask scheduler to join (`tcp://host:8786`); None starts a local
        cluster of `BuildConfig.workers` processes for the build.
    """

    name: str = "local"
    pipeline_args: tuple[str, ...] = ()
    dask_address: str | None = None

    def __post_init__(self) -> None:
        if self.name not in RUNNERS:
            raise BuildError(f"--runner must be one of {', '.join(RUNNERS)}, got {self.name!r}")


@dataclasses.dataclass(frozen=True)
class _Task:
    """Everything a worker needs to process one video (picklable, no Pddl)."""

    id: str
    split: str
    shard: int
    path: str
    call: str
    action_id: int
    objects: tuple[str, ...]
    labels: np.ndarray  # bool [2, 2, N]
    lits: tuple[kf.BoxLiterals, kf.BoxLiterals]
    boxes: VideoBoxes | None  # None until joined (distributed build)
    k: int
    quality: int
    span: tuple[int, int] | None = None  # the action's (start, end) frames, when known
    where: str = ""  # the video's place in its source (`Candidate.where`)
    # the literals under the `contact` rule, for the keyframe audit (`keyframe_audit`)
    contact_lits: tuple[kf.BoxLiterals, kf.BoxLiterals] | None = None


@dataclasses.dataclass
class _Result:
    id: str
    split: str
    shard: int
    example: dict | None
    reason: str | None = None
    detail: str = ""
    decode_s: float = 0.0
    encode_s: float = 0.0
    total_s: float = 0.0
    audit: kfa.Audit | None = None  # the keyframe audit of its boxes (None: no boxes)


def _select(task: _Task, vb: VideoBoxes) -> tuple[np.ndarray, np.ndarray] | None:
    return kf.select(task.lits, vb.boxes, vb.present, vb.frames, task.k, task.span)


def no_keyframes_detail(task: _Task, vb: VideoBoxes) -> str:
    """Why a video with boxes `vb` has no keyframes (the `no_usable_keyframes` detail)."""
    return "no pre and post keyframes: " + kf.why_no_keyframes(
        task.lits, vb.boxes, vb.present, vb.frames, task.objects, task.span
    )


def process_video(task: _Task) -> _Result:
    """Keyframes of one video -> a record example, or a skip reason (its detail starts with
    the video's place in its source)."""
    res = _process_video(task)
    if task.where:
        res.detail = res.detail and f"{task.where}: {res.detail}"
    return res


def _process_video(task: _Task) -> _Result:
    t0 = time.perf_counter()
    res = _Result(task.id, task.split, task.shard, None)
    vb = task.boxes
    sel = _select(task, vb)
    strict = task.contact_lits or task.lits
    res.audit = kfa.audit_video(
        task.call, task.lits, strict, vb.boxes, vb.present, task.objects, sel
    )
    wanted = [] if sel is None else vb.frames[np.concatenate(sel)].tolist()
    # decoded through the last annotated frame, whatever the keyframes: a box past the
    # video's end means the annotations do not line up with the frames anywhere
    last = int(vb.frames[-1]) if vb.frames.size else -1
    td = time.perf_counter()
    try:
        frames, n = read_frames(task.path, wanted, through=last)
    except VideoError as e:
        res.reason, res.detail = "corrupt_video", str(e)
        frames, n = {}, last + 1
    res.decode_s = time.perf_counter() - td
    if res.reason is None and n <= last:
        past = vb.frames[vb.frames >= n].tolist()
        shown = ", ".join(map(str, past[:5])) + (f", ... ({len(past)} frames)" * (len(past) > 5))
        res.reason = "boxes_past_end"
        res.detail = (
            f"{task.path}: boxes on frames {shown} past the video's last frame {n - 1}: the "
            "annotations and the decoded frames do not line up (frames extracted at another "
            f"rate?); expected boxes on frames 0 to {n - 1} only"
        )
    elif res.reason is None and sel is None:
        res.reason = "no_usable_keyframes"
        res.detail = no_keyframes_detail(task, vb)
    if res.reason is not None:
        res.total_s = time.perf_counter() - t0
        return res
    te = time.perf_counter()
    ex: dict[str, Any] = {
        "id": task.id,
        "action": task.call,
        "action_id": task.action_id,
        "objects": list(task.objects),
        "labels": task.labels,
    }
    for phase, pos in zip(("pre", "post"), sel, strict=True):
        imgs = [frames[int(t)] for t in vb.frames[pos]]
        h, w = imgs[0].shape[:2]
        ex[f"{phase}_frames"] = [encode_jpeg(im, task.quality) for im in imgs]
        present = vb.present[pos]
        ex[f"{phase}_boxes"] = frame_boxes(vb.boxes[pos], present, w, h)
        ex[f"{phase}_present"] = present
        ex[f"{phase}_frame_index"] = vb.frames[pos].astype(np.int32)  # source frames
    res.encode_s = time.perf_counter() - te
    res.example = ex
    res.total_s = time.perf_counter() - t0
    return res


@dataclasses.dataclass
class _Plan:
    """What happens to every video before any decoding."""

    skipped: dict[str, list[str]]
    details: dict[str, str]
    chunks: dict[str, list[list[_Task]]]  # split -> chunk -> tasks
    duplicate_listings: int = 0  # entries naming a video listed before (first one counts)
    source: str = "manifest"


def plan_listing(
    listing: Listing, domain: Domain, config: BuildConfig, check_files: bool = True
) -> _Plan:
    """Classifies every candidate, assigns splits and chunks; labels computed once per call.

    Splits: a candidate's own split, or for the train pool (split None) train, with
    `val_fraction` of the pool (sorted ids, seeded permutation) held out as val.
    `check_files=False` (labels without videos): no `missing_file` skips.
    """
    p = domain.pddl
    objects = tuple(p.objects)
    skipped: dict[str, list[str]] = {r: [] for r in REASONS}
    for r, ids in listing.skipped.items():
        if r not in skipped:
            raise BuildError(f"internal error: unknown skip reason {r!r}")
        skipped[r].extend(ids)
    details = dict(listing.details)
    ready: dict[str | None, list[str]] = {None: [], "train": [], "val": [], "test": []}
    cands: dict[str, Candidate] = {}
    for c in listing.candidates:
        if not c.has_boxes:
            skipped["no_boxes"].append(c.id)
        elif check_files and not c.path.exists():
            skipped["missing_file"].append(c.id)
            details[c.id] = (f"{c.where}: " if c.where else "") + f"{c.path} does not exist"
        else:
            ready[c.split].append(c.id)
            cands[c.id] = c
    pool = sorted_ids(ready[None])
    perm = np.random.default_rng(config.split_seed).permutation(len(pool))
    n_val = int(round(config.val_fraction * len(pool)))
    val_set = {pool[i] for i in perm[:n_val]}
    split_ids = {
        "train": sorted_ids(ready["train"] + [v for v in pool if v not in val_set]),
        "val": sorted_ids(ready["val"] + [v for v in pool if v in val_set]),
        "test": sorted_ids(ready["test"]),
    }
    if config.limit is not None:
        budget = config.limit
        for s in SPLITS:
            take = split_ids[s][: max(budget, 0)]
            skipped["over_limit"].extend(split_ids[s][len(take) :])
            split_ids[s] = take
            budget -= len(take)
    # labels and box literals (under the build's rule and under `contact`, for the keyframe
    # audit) once per action call
    Lits = tuple[kf.BoxLiterals, kf.BoxLiterals]
    per_call: dict[str, tuple[np.ndarray, Lits, Lits]] = {}

    def literals(lab: np.ndarray, rule: kf.Rule) -> Lits:
        return tuple(
            kf.box_literals(
                p.propositions, lab[j], objects, domain.visible_predicate,
                domain.touching_predicate, rule,
            )
            for j in (0, 1)
        )  # fmt: skip

    chunks: dict[str, list[list[_Task]]] = {}
    for s in SPLITS:
        tasks = []
        for i, vid in enumerate(split_ids[s]):
            c = cands[vid]
            if c.call not in per_call:
                lab = np.asarray(p.partial_states(c.call), bool)
                lits = literals(lab, config.keyframe_rule)
                strict = lits if config.keyframe_rule == kf.CONTACT else literals(lab, kf.CONTACT)
                per_call[c.call] = (lab, lits, strict)
            lab, lits, strict = per_call[c.call]
            tasks.append(
                _Task(
                    vid, s, i // config.videos_per_shard, str(c.path), c.call, c.action_id,
                    objects, lab, lits, c.boxes, config.frames_per_phase, config.jpeg_quality,
                    c.span, c.where, strict,
                )
            )  # fmt: skip
        n = config.videos_per_shard
        chunks[s] = [tasks[j : j + n] for j in range(0, len(tasks), n)]
    for r in skipped:
        skipped[r] = sorted_ids(skipped[r])
    return _Plan(skipped, details, chunks, listing.duplicates, listing.source)


def _fingerprint(plan: _Plan, domain: Domain, config: BuildConfig) -> dict[str, Any]:
    chunk_ids = {s: [[t.id for t in c] for c in cs] for s, cs in plan.chunks.items()}
    digest = hashlib.sha256(json.dumps(chunk_ids, sort_keys=True).encode()).hexdigest()
    return {
        "domain_hash": domain.hash,
        "frames_per_phase": config.frames_per_phase,
        "jpeg_quality": config.jpeg_quality,
        "val_fraction": config.val_fraction,
        "split_seed": config.split_seed,
        "videos_per_shard": config.videos_per_shard,
        "limit": config.limit,
        "keyframe_rule": config.keyframe_rule.to_json(),
        "chunks_sha256": digest,
        "record_format": records.RECORD_FORMAT,  # shards of another format cannot be mixed in
    }


@dataclasses.dataclass
class _Started:
    """A build after planning: what is done already and what remains (see `start_build`)."""

    out: str  # a local folder or a URL (`gp_jax.data.storage`)
    plan: _Plan
    feats: Any  # the tfds FeaturesDict of the records
    written: dict[str, list[str]]
    skipped: dict[str, list[str]]
    details: dict[str, str]
    pending: list[tuple[str, int, list[_Task]]]  # (split, chunk index, tasks) to process
    t_start: float
    shard_counts: dict[str, dict[int, int]] = dataclasses.field(default_factory=dict)
    keyframes: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)  # per action

    @property
    def num_pending(self) -> int:
        return sum(len(c) for _, _, c in self.pending)

    def add_chunk(self, split: str, index: int, summary: Mapping[str, Any]) -> None:
        """Counts a finished chunk's summary (written ids, skips, details, keyframe audit)."""
        self.shard_counts.setdefault(split, {})[index] = len(summary["written"])
        self.written[split].extend(summary["written"])
        for r, ids in summary["skipped"].items():
            self.skipped[r].extend(ids)
        self.details.update(summary.get("details", {}))
        kfa.merge(self.keyframes, summary.get("keyframes", {}))


def _check_output_folder(out: Path) -> None:
    """`BuildError` when a file stands where the output folder or one of its parents should
    be (the file is left as it is)."""
    for p in (out, *out.parents):
        if p.exists():
            if not p.is_dir():
                what = "is a file" if p == out else f"is inside {p}, which is a file"
                raise BuildError(
                    f"--out {out} {what}, not a folder (left as it is); give a folder to build into"
                )
            return


def start_build(
    listing: Listing,
    out: str | os.PathLike,
    domain: Domain,
    config: BuildConfig,
    resume: bool,
) -> _Started:
    """Plans the build of a source's listing, checks a resumed one matches, and lists the
    chunks still to do (a listing made without boxes leaves `_Task.boxes` None: a
    distributed build joins them to the tasks itself).
    """
    t_start = time.perf_counter()
    out = str(out)
    if not storage.is_remote(out):
        _check_output_folder(Path(out))
    plan = plan_listing(listing, domain, config)
    fp = _fingerprint(plan, domain, config)
    cfg_path = storage.join(out, CONFIG_FILE)
    parts = files.list_parts(out)
    if storage.exists(cfg_path) or parts or files.done_summaries(out):
        if not resume:
            raise BuildError(
                f"{out} already holds a build; pass --resume to continue it or remove the folder"
            )
        if storage.exists(cfg_path):
            old = files.read_json(cfg_path)
            diff = {k: (old.get(k), v) for k, v in fp.items() if old.get(k) != v}
            if diff:
                raise BuildError(
                    f"{cfg_path}: the build to resume was made with other settings or inputs: "
                    + ", ".join(f"{k} was {a!r}, now {b!r}" for k, (a, b) in diff.items())
                )
    if not storage.is_remote(out):
        try:
            Path(out).mkdir(parents=True, exist_ok=True)
        except OSError as e:  # e.g. no permission
            raise BuildError(f"--out {out}: cannot create the output folder: {e}") from None
        for stale in (Path(out) / records.PARTS_DIR).glob("*.tmp"):  # an interrupted write
            stale.unlink()
    files.write_json(cfg_path, fp)
    n, o = len(domain.pddl.propositions), len(domain.pddl.objects)
    started = _Started(
        out, plan, records.features(num_propositions=n, num_objects=o),
        {s: [] for s in SPLITS}, {r: list(v) for r, v in plan.skipped.items()},
        dict(plan.details), [], t_start,
    )  # fmt: skip
    summaries = files.done_summaries(out)  # listed once: one request on an object store
    for s, cs in plan.chunks.items():
        for i, chunk in enumerate(cs):
            summary = files.summary_path(out, s, i)
            if summary.rsplit("/", 1)[-1] in summaries and i in parts.get(s, {}):
                started.add_chunk(s, i, files.read_json(summary))
            else:
                started.pending.append((s, i, chunk))
        # shards beyond this plan's chunks (none unless the inputs changed): remove
        stale = [i for i in parts.get(s, {}) if i >= len(cs)]
        storage.delete([files.part_path(out, s, i) for i in stale])
        storage.delete([files.summary_path(out, s, i) for i in stale])
    return started


def write_chunk(
    out: str | os.PathLike,
    split: str,
    index: int,
    results: Sequence[_Result],
    feats: Any,
    domain_hash: str,
) -> dict[str, Any]:
    """Writes one chunk's shard (its records stamped with `domain_hash`), then its summary
    (the mark that the chunk is done).

    `results` are in chunk order. Returns the summary: written ids, skipped ids per reason,
    details, and the seconds spent (decode, encode, per video, writing).
    """
    exs, chunk_skips, chunk_details, chunk_keyframes = [], {}, {}, {}
    timing = {"decode_s": 0.0, "encode_s": 0.0, "video_s": 0.0, "write_s": 0.0}
    for r in results:
        timing["decode_s"] += r.decode_s
        timing["encode_s"] += r.encode_s
        timing["video_s"] += r.total_s
        if r.audit is not None:
            kfa.add(chunk_keyframes, r.audit)
        if r.example is not None:
            exs.append(r.example)
        else:
            chunk_skips.setdefault(r.reason, []).append(r.id)
            if r.detail:
                chunk_details[r.id] = r.detail
    tw = time.perf_counter()
    files.write_shard(out, split, index, exs, feats, domain_hash)
    timing["write_s"] = time.perf_counter() - tw
    summary = {
        "written": [e["id"] for e in exs],
        "skipped": chunk_skips,
        "details": chunk_details,
        "keyframes": chunk_keyframes,
        "timing": timing,
    }
    files.write_json(files.summary_path(out, split, index), summary)
    return summary


def finish_build(
    st: _Started,
    domain: Domain,
    config: BuildConfig,
    timing: Mapping[str, float],
    process_s: float,
    num_pending: int,
    workers: int | str | None = None,
) -> dict[str, Any]:
    """Writes the metadata (once, after every chunk is done) and the report."""
    out, plan, feats = st.out, st.plan, st.feats
    written, skipped, details, t_start = st.written, st.skipped, st.details, st.t_start
    # a split without candidates still gets an (empty) shard, so every split is readable
    for s in SPLITS:
        if not plan.chunks[s] and not storage.exists(files.part_path(out, s, 0)):
            files.write_shard(out, s, 0, [], feats, domain.hash)
    p = domain.pddl
    metadata = {
        "source": plan.source,
        "domain": domain.name,
        "domain_hash": domain.hash,
        # frame rule, volatile and derived predicates: the labels depend on them
        "label_rule": getattr(p, "label_rule", None),
        "propositions": list(p.propositions),
        "distinct_arguments": bool(getattr(p, "distinct_arguments", False)),
        "objects": list(p.objects),
        "predicates": list(p.predicates),
        "static": np.asarray(p.static, bool).tolist(),
        "frames_per_phase": config.frames_per_phase,
        "jpeg_quality": config.jpeg_quality,
        "val_fraction": config.val_fraction,
        "split_seed": config.split_seed,
        "keyframe_rule": config.keyframe_rule.to_json(),
        # split -> action call -> written examples: class counts without reading records
        "action_counts": _action_counts(plan, written),
    }
    # the PDDL text, so that the models trained on these records can decode states
    if getattr(p, "texts", ("", ""))[0]:
        from gp_jax.pddl.stored import stored_text

        metadata["pddl"] = stored_text(p)
    # the network's grid, so that training needs no code of the domain (none for domains
    # with propositions over a repeated object: the grid holds distinct objects)
    with contextlib.suppress(ValueError):
        metadata["layout"] = Layout.from_pddl(p).to_json()
    if any(written.values()):
        counts_by_split = files.finalize(out, feats, metadata, st.shard_counts)
    else:  # nothing to read: no tfds metadata, the report says why
        counts_by_split = {s: 0 for s in SPLITS}
    for s in SPLITS:
        written[s] = sorted_ids(written[s])
    skipped = {r: sorted_ids(v) for r, v in skipped.items()}
    bytes_written = sum(n for sizes in files.list_parts(out).values() for n in sizes.values())
    total_written = sum(len(v) for v in written.values())
    all_ids = [v for ids in written.values() for v in ids] + [
        v for ids in skipped.values() for v in ids
    ]
    if len(all_ids) != len(set(all_ids)):
        dup = sorted({v for v in all_ids if all_ids.count(v) > 1})[:10]
        raise BuildError(f"internal error: videos accounted for twice: {dup}")
    if counts_by_split != {s: len(written[s]) for s in SPLITS}:
        raise BuildError(f"internal error: shards hold {counts_by_split}, report has "
                         f"{ {s: len(written[s]) for s in SPLITS} }")  # fmt: skip
    counts = {
        "videos": len(all_ids),
        "written": total_written,
        "skipped": sum(len(v) for v in skipped.values()),
        "written_by_split": {s: len(written[s]) for s in SPLITS},
        "skipped_by_reason": {r: len(v) for r, v in skipped.items()},
        "processed_this_run": num_pending,
        "bytes": bytes_written,
        "bytes_per_written_video": bytes_written / total_written if total_written else 0.0,
        "duplicate_listings": plan.duplicate_listings,
        "action_calls": len({t.call for cs in plan.chunks.values() for c in cs for t in c}),
    }
    report = {
        "domain_hash": domain.hash,
        "label_rule": metadata["label_rule"],
        "written": written,
        "skipped": skipped,
        "counts": counts,
        "details": details,
        "keyframes": kfa.summarize(st.keyframes, config.keyframe_rule),
        "timing": {
            **{k: round(v, 4) for k, v in timing.items()},
            "process_s": round(process_s, 4),
            "total_s": round(time.perf_counter() - t_start, 4),
            "workers": config.workers if workers is None else workers,
        },
    }
    files.write_json(storage.join(out, REPORT_FILE), report)
    return report


def _action_counts(plan: _Plan, written: Mapping[str, list[str]]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for s, cs in plan.chunks.items():
        done = set(written[s])
        counts: dict[str, int] = {}
        for c in cs:
            for t in c:
                if t.id in done:
                    counts[t.call] = counts.get(t.call, 0) + 1
        out[s] = dict(sorted(counts.items()))
    return out


def format_summary(report: Mapping[str, Any]) -> str:
    """A few lines for the terminal."""
    c = report["counts"]
    lines = [
        f"videos: {c['videos']}  written: {c['written']}  skipped: {c['skipped']}",
        "written by split: " + ", ".join(f"{k} {v}" for k, v in c["written_by_split"].items()),
        "skipped: "
        + (", ".join(f"{k} {v}" for k, v in c["skipped_by_reason"].items() if v) or "none"),
        f"size: {c['bytes'] / 1e6:.2f} MB, {c['bytes_per_written_video'] / 1e3:.1f} kB per video",
    ]
    return "\n".join(lines)
