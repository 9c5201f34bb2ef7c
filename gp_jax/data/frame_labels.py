"""Frame-level labels from the annotations alone: what a build would write, with no video.

The build picks its keyframes from the boxes only (`gp_jax.data.keyframes`), so which
frames of a video it would store and what it would label them can be computed without
decoding a frame. `export_labels` plans a source's listing with the build's own planning
(`build.plan_listing`: the same splits, skips and per-call labels), picks each video's
keyframes with the build's rule (`keyframes.select`) and writes JSON Lines, gzip, one line
per video the build would write, after one header line:

    {"format": "gp_jax.frame_labels", "version": 1, "domain": "twentybn",
     "domain_hash": "...", "label_rule": {...}, "keyframe_rule": {...},
     "frames_per_phase": 4, "val_fraction": 0.15, "split_seed": 0, "source": "..."}
    {"id": "1234", "split": "train", "action_id": 93, "action": "put-into(a, b)",
     "objects": {"hand": "hand", "a": "0000", "b": "0001", "c": "0002"},
     "pre_frames": [3, 4, 6, 7], "post_frames": [30, 31, 33, 34],
     "pre": ["visible(a)", "not in(a, b)", ...], "post": ["in(a, b)", ...]}

`objects` maps each domain object to its box track (20BN: the box files' category
ids); `pre_frames`/`post_frames` are 0-based frame indices of the source video (a 20BN
box file's frame `NNNN.jpg` is index NNNN - 1), the records'
`pre_frame_index`/`post_frame_index`; `pre`/`post` are the known literals of the records'
`labels` by name (`p` true, `not p` false; every other proposition unknown).

Skips are the build's, with its reasons and details, except what only the videos tell
(`NOT_KNOWN`); the report (`report_path`) lists every video by reason.
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax.data import build_stages as stages
from gp_jax.data import keyframes as kf
from gp_jax.data import pool
from gp_jax.data.listing import Listing, sorted_ids

FORMAT = "gp_jax.frame_labels"
VERSION = 1
_CHUNK = 1024  # videos per chunk: lines are written as each chunk is done
_SEP = (",", ":")

#: What the build learns from the videos and an export from annotations cannot.
NOT_KNOWN = {
    "missing_file": "a video file that does not exist (checked only when the videos' folder "
    "is given); the build also holds val out of the train pool after dropping missing "
    "files, so without the folder the splits are the build's when every video exists",
    "corrupt_video": "a video PyAV cannot decode, or one that ends before its announced "
    "length: the build skips it, the export lists it",
    "boxes_past_end": "boxes on frames past the video's last frame: the build drops them "
    "(or the video) and may pick other keyframes; the export keeps them",
}


def literal_names(propositions: Sequence[str], label: np.ndarray) -> list[str]:
    """The known literals of one phase label `bool [2, N]` (true, false) by name, in
    proposition order: `p` for a true proposition, `not p` for a false one."""
    pos, neg = np.asarray(label[0], bool), np.asarray(label[1], bool)
    return [p if pos[n] else f"not {p}" for n, p in enumerate(propositions) if pos[n] or neg[n]]


@dataclasses.dataclass(frozen=True)
class _Picked:
    """One video's keyframes (frame indices of the source video), or why it has none."""

    id: str
    pre: tuple[int, ...] = ()
    post: tuple[int, ...] = ()
    detail: str | None = None  # set: skipped as `no_usable_keyframes`


def pick_keyframes(task: Any) -> _Picked:
    """The keyframes the build would pick for one planned video (a `build` task)."""
    vb = task.boxes
    sel = kf.select(task.lits, vb.boxes, vb.present, vb.frames, task.k, task.span)
    if sel is None:
        detail = stages.no_keyframes_detail(task, vb)
        return _Picked(task.id, detail=f"{task.where}: {detail}" if task.where else detail)
    pre, post = (tuple(int(t) for t in vb.frames[pos]) for pos in sel)
    return _Picked(task.id, pre, post)


def report_path(out: str | os.PathLike) -> Path:
    """Where the report of an export to `out` goes: `x.jsonl.gz` -> `x.report.json`."""
    out = Path(out)
    stem = out.name.removesuffix(".gz").removesuffix(".jsonl")
    return out.with_name(stem + ".report.json")


def export_labels(
    listing: Listing,
    domain: stages.Domain,
    config: stages.BuildConfig,
    out: str | os.PathLike,
    tracks: Mapping[str, str] | None = None,
    check_files: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Writes the frame-level labels of `listing`'s videos to `out` (JSON Lines, gzip) and
    the report beside it (`report_path`); returns the report.

    Args:
      listing: a source's listing with its boxes (`with_boxes=True`).
      tracks: domain object -> box track (None: each object's track is its own name).
      check_files: skip missing videos as the build does (`missing_file`).
      progress: progress bar over the videos; `config.workers` processes pick keyframes.
    """
    if listing.box_source is not None:
        raise stages.BuildError("export needs a listing with its boxes (with_boxes=True)")
    plan = stages.plan_listing(listing, domain, config, check_files=check_files)
    p = domain.pddl
    objects = list(p.objects)
    tracks = {o: (tracks or {}).get(o, o) for o in objects}
    header = {
        "format": FORMAT,
        "version": VERSION,
        "domain": domain.name,
        "domain_hash": domain.hash,
        "label_rule": getattr(p, "label_rule", None),
        "keyframe_rule": config.keyframe_rule.to_json(),
        "frames_per_phase": config.frames_per_phase,
        "val_fraction": config.val_fraction,
        "split_seed": config.split_seed,
        "source": plan.source,
    }
    skipped = {r: list(v) for r, v in plan.skipped.items()}
    details = dict(plan.details)
    exported: dict[str, list[str]] = {s: [] for s in stages.SPLITS}
    labels: dict[str, str] = {}  # call -> the end of its lines (the literals), as JSON
    objects_json = json.dumps(tracks, separators=_SEP)
    tasks = [t for s in stages.SPLITS for c in plan.chunks[s] for t in c]
    out = Path(out)
    tmp = out.with_name(out.name + ".tmp")
    with gzip.open(tmp, "wt", encoding="utf-8", compresslevel=6) as f:
        f.write(json.dumps(header) + "\n")
        chunks = [tasks[i : i + _CHUNK] for i in range(0, len(tasks), _CHUNK)]
        picked = pool.map_chunks(pick_keyframes, chunks, config.workers, progress, "keyframes")
        for task, got in zip(tasks, (g for c in picked for g in c), strict=True):
            if got.detail is not None:
                skipped["no_usable_keyframes"].append(task.id)
                details[task.id] = got.detail
                continue
            if task.call not in labels:  # the same for every video of a call: once
                pre, post = (literal_names(p.propositions, task.labels[j]) for j in (0, 1))
                labels[task.call] = json.dumps({"pre": pre, "post": post}, separators=_SEP)[1:]
            head = {"id": task.id, "split": task.split, "action_id": task.action_id,
                    "action": task.call}  # fmt: skip
            f.write(
                f'{json.dumps(head, separators=_SEP)[:-1]},"objects":{objects_json},'
                f'"pre_frames":[{",".join(map(str, got.pre))}],'
                f'"post_frames":[{",".join(map(str, got.post))}],{labels[task.call]}\n'
            )
            exported[task.split].append(task.id)
    os.replace(tmp, out)
    skipped = {r: sorted_ids(v) for r, v in skipped.items()}
    report = {
        **header,
        "out": str(out),
        "counts": {
            "videos": sum(map(len, exported.values())) + sum(map(len, skipped.values())),
            "exported": sum(map(len, exported.values())),
            "exported_by_split": {s: len(v) for s, v in exported.items()},
            "skipped": sum(map(len, skipped.values())),
            "skipped_by_reason": {r: len(v) for r, v in skipped.items()},
            "duplicate_listings": plan.duplicate_listings,
        },
        "skipped": skipped,
        "details": details,
        "not_known": {
            k: v for k, v in NOT_KNOWN.items() if not (check_files and k == "missing_file")
        },
    }
    report_path(out).write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    return report


def read_labels(path: str | os.PathLike) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """An export read back: (header, video lines in file order)."""
    with gzip.open(path, "rt", encoding="utf-8") as f:
        header = json.loads(f.readline())
        return header, [json.loads(line) for line in f]


def format_summary(report: Mapping[str, Any]) -> str:
    """A few lines for the terminal."""
    c = report["counts"]
    by_split = ", ".join(f"{k} {v}" for k, v in c["exported_by_split"].items())
    skips = ", ".join(f"{k} {v}" for k, v in c["skipped_by_reason"].items() if v) or "none"
    return (
        f"videos: {c['videos']}  exported: {c['exported']} ({by_split})  skipped: {c['skipped']}"
        f"\nskipped: {skips}\nnot known without the videos: {', '.join(report['not_known'])}"
    )
