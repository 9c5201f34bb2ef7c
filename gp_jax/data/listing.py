"""The internal form every video collection is converted to before a build.

A source (`gp_jax.data.manifest.listing` for a JSON Lines manifest, or an environment's own
reader of a published collection) reads its own files and yields one `Candidate` per video it
can build, plus the videos it already rejects, by reason. Everything after that (splits, chunks,
keyframes, decoding, shards, report) is the same code for every source (`gp_jax.data.build`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
from collections.abc import Iterable, Iterator, Set
from pathlib import Path
from typing import Protocol

import numpy as np


@dataclasses.dataclass(frozen=True)
class VideoBoxes:
    """Boxes of one video in compact arrays (F annotated frames, O objects).

    frames:   int32   [F]         0-based frame indices, increasing
    boxes:    float32 [F, O, 4]   x1 y1 x2 y2 in pixels of the original frame (not clipped)
    present:  bool    [F, O]
    """

    frames: np.ndarray
    boxes: np.ndarray
    present: np.ndarray


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One video that a source can build, as the build sees it.

    Attributes:
      id: the video id (unique in the collection).
      split: "train", "val", "test", or None for the train pool.
      path: the video file (any container PyAV decodes) or a folder of frame images.
      call: the ground action call, normalized (`put-into(a, b)`).
      action_id: the action's index (20BN: the template id).
      boxes: the video's boxes, or None when a distributed build joins them later.
      has_boxes: whether any frame has a box (what the plan needs when `boxes` is None).
      span: (start, end) frames of the action when known: pre keyframes come from frames
        <= start, post keyframes from frames >= end; None = the box literals decide.
      where: the candidate's place in its source (a manifest's `file:line (id ...)`),
        which every skip or warning detail of the build starts with; "" = none.
    """

    id: str
    split: str | None
    path: Path
    call: str
    action_id: int
    boxes: VideoBoxes | None
    has_boxes: bool
    span: tuple[int, int] | None = None
    where: str = ""


class BoxSource(Protocol):
    """Where a distributed build finds the boxes of candidates listed without them.

    The source's box files are read by the workers, one file each, and joined to the
    candidates by video id. An implementation must pickle (it travels to the workers):
    a module-level class whose fields are plain data.
    """

    files: tuple[str, ...]  # the box files, in the order their records take precedence

    def read(self, path: str, keep: Set[str]) -> Iterator[tuple[str, VideoBoxes]]:
        """One of `files`: (video id, boxes) for the videos in `keep`, in file order."""
        ...

    def merge(self, a: VideoBoxes, b: VideoBoxes) -> VideoBoxes:
        """The boxes of a video listed twice (`a` from the earlier file or listing)."""
        ...


@dataclasses.dataclass
class Listing:
    """A source's videos before planning: candidates in listing order and early skips.

    `skipped` maps a reason of `gp_jax.data.build.REASONS` to ids, `details` an id to why.
    `duplicates` counts listings of an id seen before (the first one counts).
    `box_source`: when the candidates carry no boxes (`boxes` None), where a distributed
    build reads them from, joined by video id.
    """

    candidates: list[Candidate]
    skipped: dict[str, list[str]]
    details: dict[str, str]
    duplicates: int = 0
    source: str = "manifest"
    box_source: BoxSource | None = None

    def skip(self, reason: str, vid: str, detail: str = "") -> None:
        self.skipped.setdefault(reason, []).append(vid)
        if detail:
            self.details[vid] = detail


def empty_boxes(num_objects: int) -> VideoBoxes:
    return VideoBoxes(
        np.zeros((0,), np.int32),
        np.zeros((0, num_objects, 4), np.float32),
        np.zeros((0, num_objects), bool),
    )


def sorted_ids(ids: Iterable[str]) -> list[str]:
    """Numeric order for digit ids, then by text."""
    return sorted(ids, key=lambda s: (len(s), s))


# A video id that is a file name as it stands: no separator, no "..", nothing odd.
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]{0,199}")


def is_plain_file_name(vid: str) -> bool:
    """Whether an id can name a file as it stands (no folder part, no '..', no odd byte)."""
    return bool(_PLAIN_NAME.fullmatch(vid)) and ".." not in vid


def id_file_name(vid: str, suffix: str) -> str:
    """A file name for something written per video id, never a path out of its folder.

    A plain id is kept (`123.png`); any other (`../x`, `a/b`) becomes its plain characters
    plus a digest of the whole id, so that distinct ids never share a file.
    """
    if is_plain_file_name(vid):
        return vid + suffix
    plain = re.sub(r"[^A-Za-z0-9_-]+", "_", vid).strip("_")[:80] or "id"
    return f"{plain}-{hashlib.sha256(vid.encode()).hexdigest()[:12]}{suffix}"
