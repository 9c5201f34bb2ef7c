"""Reading Something-Something v2 label files and Something-Else box files.

Formats (see docs/data-formats.md): label files under two naming schemes
(`something-something-v2-{labels,train,validation,test}.json` or `{labels,train,...}.json`);
box files `bounding_box_smthsmth_part*.json` (or `.json.gz`), each mapping a video id to per-frame records
whose boxes carry a `standard_category` of `hand`, `0000`, `0001`, `0002`.

`listing` converts both to the build's internal form (`gp_jax.data.listing`) through an
environment's template map. Every malformed file raises `Ssv2FormatError` naming the file and, for JSON syntax errors,
the line, column and character offset; for structural errors the video id and frame.
"""

from __future__ import annotations

import dataclasses
import gzip
import io
import json
import os
import re
import zlib
from collections.abc import Callable, Container, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax.data.boxes import F32_MAX
from gp_jax.data.listing import Candidate, Listing, VideoBoxes, is_plain_file_name

LABEL_SCHEMES = (
    {
        "labels": "something-something-v2-labels.json",
        "train": "something-something-v2-train.json",
        "validation": "something-something-v2-validation.json",
        "test": "something-something-v2-test.json",
    },
    {
        "labels": "labels.json",
        "train": "train.json",
        "validation": "validation.json",
        "test": "test.json",
    },
)
VIDEO_DIRS = ("videos", "20bn-something-something-v2", ".")
BOX_FILE_GLOB = "bounding_box_smthsmth_part*.json"
BOX_FILE_GLOBS = (BOX_FILE_GLOB, BOX_FILE_GLOB + ".gz")
_BOM = "\ufeff"
_BOM_MESSAGE = "starts with a byte order mark (BOM); save it as UTF-8 without one"
# Something-Else standard categories -> PDDL object names of the 20BN problem.
DEFAULT_CATEGORIES = {"hand": "hand", "0000": "a", "0001": "b", "0002": "c"}
_SLOT = re.compile(r"\[[^\[\]]*\]")
_FRAME_NAME = re.compile(r"(?:.*/)?(\d+)\.jpg")
_WS = re.compile(r"[ \t\n\r]*")
_MARGIN = 64  # characters the JSON scanner may need past a token to decide it


class Ssv2FormatError(ValueError):
    """An SSv2 or Something-Else file does not have the documented format."""


def load_json(path: str | os.PathLike) -> Any:
    """json.load with syntax errors reported as `file:line:col (char N): message`."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise Ssv2FormatError(f"{path}: cannot read: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise Ssv2FormatError(f"{path}: not UTF-8 text: {e}") from e
    if text.startswith(_BOM):
        raise Ssv2FormatError(f"{path}: {_BOM_MESSAGE}")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise Ssv2FormatError(
            f"{path}:{e.lineno}:{e.colno} (char {e.pos}): malformed JSON: {e.msg}"
        ) from e


def template_key(template: str) -> str:
    """The labels-file key of a template: its brackets removed."""
    return template.replace("[", "").replace("]", "")


def num_slots(template: str) -> int:
    """Number of bracketed [something] groups of a template."""
    return len(_SLOT.findall(template))


@dataclasses.dataclass(frozen=True)
class VideoEntry:
    """One entry of an SSv2 train/validation/test file (test entries have only an id)."""

    id: str
    split: str  # official split: "train", "validation" or "test"
    template: str | None = None
    label: str | None = None
    placeholders: tuple[str, ...] = ()

    def record(self) -> dict[str, Any]:
        """The entry as the SSv2 JSON object (what `templates.call_for` receives)."""
        out: dict[str, Any] = {"id": self.id}
        if self.template is not None:
            out.update(
                label=self.label, template=self.template, placeholders=list(self.placeholders)
            )
        return out


@dataclasses.dataclass
class Ssv2Labels:
    """The label files of SSv2: class ids and the official splits."""

    classes: dict[str, int]  # template without brackets -> class id
    entries: dict[str, list[VideoEntry]]  # official split -> entries in file order
    files: dict[str, Path]

    def class_id(self, template: str) -> int | None:
        return self.classes.get(template_key(template))


def find_label_files(labels_dir: str | os.PathLike) -> dict[str, Path]:
    """The label files of one naming scheme in `labels_dir` (labels and train required)."""
    d = Path(labels_dir)
    for scheme in LABEL_SCHEMES:
        files = {k: d / v for k, v in scheme.items()}
        if files["labels"].is_file():
            missing = [str(p) for k, p in files.items() if k == "train" and not p.is_file()]
            if missing:
                raise Ssv2FormatError(f"{d}: found {files['labels'].name} but not {missing[0]}")
            return {k: p for k, p in files.items() if p.is_file()}
    names = " or ".join(s["labels"] for s in LABEL_SCHEMES)
    raise Ssv2FormatError(f"{d}: no SSv2 label file ({names})")


def resolve_labels_dir(ssv2: str | os.PathLike) -> Path:
    """The folder holding the label files: `ssv2/labels/` or `ssv2/` itself."""
    root = Path(ssv2)
    for d in (root / "labels", root):
        try:
            find_label_files(d)
            return d
        except Ssv2FormatError:
            continue
    raise Ssv2FormatError(
        f"{root}: no SSv2 label files in {root / 'labels'} or {root} "
        "(expected labels.json or something-something-v2-labels.json); use --labels DIR"
    )


def resolve_videos_dir(ssv2: str | os.PathLike) -> Path:
    """The folder holding `<id>.webm`: `videos/`, `20bn-something-something-v2/` or `ssv2/`."""
    root = Path(ssv2)
    for name in VIDEO_DIRS:
        d = root / name
        if d.is_dir() and any(p.suffix == ".webm" for p in _first_entries(d)):
            return d
    raise Ssv2FormatError(
        f"{root}: no .webm videos in {', '.join(str(root / n) for n in VIDEO_DIRS)}; "
        "use --videos DIR"
    )


def _first_entries(d: Path, n: int = 2000) -> Iterable[Path]:
    with os.scandir(d) as it:
        for i, e in enumerate(it):
            if i >= n:
                return
            yield Path(e.path)


def _entries(path: Path, split: str, data: Any) -> list[VideoEntry]:
    if not isinstance(data, list):
        raise Ssv2FormatError(f"{path}: expected a JSON list of videos, got {type(data).__name__}")
    out = []
    for i, e in enumerate(data):
        if not isinstance(e, Mapping) or "id" not in e:
            raise Ssv2FormatError(f"{path}: entry {i} is not an object with an 'id'")
        vid = str(e["id"])
        if split == "test" or "template" not in e:
            if split != "test":
                raise Ssv2FormatError(f"{path}: entry {i} (id {vid}) has no 'template'")
            out.append(VideoEntry(vid, split))
            continue
        template = e["template"]
        placeholders = e.get("placeholders", [])
        if not isinstance(template, str) or not isinstance(placeholders, list):
            raise Ssv2FormatError(
                f"{path}: entry {i} (id {vid}): 'template' must be a string and "
                "'placeholders' a list"
            )
        if len(placeholders) != num_slots(template):
            raise Ssv2FormatError(
                f"{path}: entry {i} (id {vid}): {len(placeholders)} placeholders for "
                f"{num_slots(template)} slots of {template!r}"
            )
        out.append(
            VideoEntry(vid, split, template, str(e.get("label", "")), tuple(map(str, placeholders)))
        )
    return out


def read_labels(labels_dir: str | os.PathLike) -> Ssv2Labels:
    """Reads the SSv2 label files of either naming scheme from `labels_dir`."""
    files = find_label_files(labels_dir)
    raw = load_json(files["labels"])
    if not isinstance(raw, Mapping):
        raise Ssv2FormatError(f"{files['labels']}: expected an object template -> class id")
    classes = {}
    for k, v in raw.items():
        try:
            classes[str(k)] = int(v)
        except (TypeError, ValueError) as e:
            raise Ssv2FormatError(
                f"{files['labels']}: class id of {k!r} is {v!r}, expected a number string"
            ) from e
    entries = {s: _entries(files[s], s, load_json(files[s])) for s in files if s != "labels"}
    return Ssv2Labels(classes, entries, files)


def parse_video_boxes(
    path: Path,
    video_id: str,
    records: Any,
    objects: Sequence[str],
    categories: Mapping[str, str] = DEFAULT_CATEGORIES,
) -> VideoBoxes:
    """Converts the per-frame records of one video to `VideoBoxes`.

    Several boxes of one category in a frame (two hands) are merged into their union box:
    the object `hand` stands for both hands, and a box disjoint from the union is disjoint
    from each hand (so `not touching` stays sound). Categories that name no object of
    `objects` are ignored. Two records of one frame are merged: the later one's boxes
    where it has them, the earlier one's elsewhere.
    """
    col = {name: i for i, name in enumerate(objects)}
    obj_col = {cat: col[o] for cat, o in categories.items() if o in col}
    o = len(objects)
    where = f"{path}: video {video_id}"
    if not isinstance(records, list):
        raise Ssv2FormatError(f"{where}: expected a list of frame records")
    # frame index -> per object (x1, y1, x2, y2) or None; plain floats until the end (fast)
    by_frame: dict[int, list[tuple[float, float, float, float] | None]] = {}
    lim = F32_MAX  # check_box's rule, inline: this loop reads millions of boxes
    for j, rec in enumerate(records):
        if not isinstance(rec, Mapping) or "name" not in rec or "labels" not in rec:
            raise Ssv2FormatError(f"{where}: frame record {j} lacks 'name' or 'labels'")
        name = str(rec["name"])
        m = _FRAME_NAME.fullmatch(name)
        if not m:
            raise Ssv2FormatError(
                f"{where}: frame record {j} has name {name!r}, expected '<id>/NNNN.jpg'"
            )
        t = int(m[1]) - 1
        if t < 0:
            raise Ssv2FormatError(f"{where}: frame {name!r} numbered 0; numbers start at 1")
        row: list[tuple[float, float, float, float] | None] = [None] * o
        labels = rec["labels"]
        if not isinstance(labels, list):
            raise Ssv2FormatError(f"{where}: frame {name!r}: 'labels' is not a list")
        for box in labels:
            try:
                cat = box["standard_category"]
                b2 = box["box2d"]
                x1, y1 = float(b2["x1"]), float(b2["y1"])
                x2, y2 = float(b2["x2"]), float(b2["y2"])
            except (KeyError, TypeError, ValueError) as e:
                raise Ssv2FormatError(
                    f"{where}: frame {name!r}: box without standard_category and "
                    f"box2d x1 y1 x2 y2 ({e!r})"
                ) from e
            i = obj_col.get(cat if type(cat) is str else str(cat))
            if i is None:
                continue
            if not (-lim <= x1 <= lim and -lim <= y1 <= lim and -lim <= x2 <= lim
                    and -lim <= y2 <= lim):  # fmt: skip
                raise Ssv2FormatError(f"{where}: frame {name!r}: non-finite box {[x1, y1, x2, y2]}")
            if x1 > x2:
                x1, x2 = x2, x1
            if y1 > y2:
                y1, y2 = y2, y1
            prev = row[i]
            if prev is not None:  # a second box of the same thing (two hands): the union
                x1, y1 = min(prev[0], x1), min(prev[1], y1)
                x2, y2 = max(prev[2], x2), max(prev[3], y2)
            row[i] = (x1, y1, x2, y2)
        old = by_frame.get(t)
        if old is not None:  # duplicate frame record: merge, keeping known boxes
            row = [b if b is not None else ob for b, ob in zip(row, old, strict=True)]
        by_frame[t] = row
    ts = sorted(by_frame)
    rows = [by_frame[t] for t in ts]
    zero = (0.0, 0.0, 0.0, 0.0)
    boxes = np.array([[b or zero for b in r] for r in rows], np.float32).reshape(len(ts), o, 4)
    present = np.array([[b is not None for b in r] for r in rows], bool).reshape(len(ts), o)
    return VideoBoxes(frames=np.asarray(ts, np.int32), boxes=boxes, present=present)


def box_files(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Expands folders to their `bounding_box_smthsmth_part*.json` (or `.json.gz`) files."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for g in BOX_FILE_GLOBS for f in p.glob(g))
            if not found:
                raise Ssv2FormatError(f"{p}: no {' or '.join(BOX_FILE_GLOBS)} files")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise Ssv2FormatError(f"{p}: no such box file or folder")
    return out


class _JsonObjectStream:
    """Reads one JSON object `{key: value, ...}` from a text file one member at a time.

    Only the member being parsed and a read-ahead window of `chunk` characters are held in
    memory. Each value is decoded by the C scanner of `json` (`raw_decode`), so values and
    syntax errors are exactly those of `json.loads`, and errors carry the same
    `file:line:col (char N)` position in the whole file.
    """

    def __init__(self, path: Path, f: Any, chunk: int = 1 << 22):
        self.path, self.f, self.chunk = path, f, chunk
        self.buf = ""
        self.i = 0  # position in buf
        self.base = 0  # characters of the file before buf
        self.lines = 0  # newlines before buf
        self.col0 = 0  # characters after the last newline before buf
        self.eof = False
        self.decoder = json.JSONDecoder()

    def _fill(self, need: int) -> None:
        """Makes buf hold at least `need` characters after i (or everything left)."""
        if self.i:  # drop what is consumed, keeping line and column bookkeeping
            done = self.buf[: self.i]
            n = done.count("\n")
            self.lines += n
            self.col0 = len(done) - done.rfind("\n") - 1 if n else self.col0 + len(done)
            self.base += self.i
            self.buf, self.i = self.buf[self.i :], 0
        parts = [self.buf]
        have = len(self.buf)
        while have < need and not self.eof:
            s = self.f.read(max(self.chunk, need - have))
            if not s:
                self.eof = True
            parts.append(s)
            have += len(s)
        self.buf = "".join(parts)

    def error(self, pos: int, msg: str) -> Ssv2FormatError:
        """`file:line:col (char N): malformed JSON: msg` for position `pos` of buf."""
        n = self.buf.count("\n", 0, pos)
        line = self.lines + n + 1
        col = pos - self.buf.rfind("\n", 0, pos) if n else self.col0 + pos + 1
        return Ssv2FormatError(
            f"{self.path}:{line}:{col} (char {self.base + pos}): malformed JSON: {msg}"
        )

    def _skip_ws(self) -> str:
        """The next non-blank character ('' at the end of the file); i points at it."""
        while True:
            m = _WS.match(self.buf, self.i)
            self.i = m.end()
            if self.i < len(self.buf) or self.eof:
                return self.buf[self.i : self.i + 1]
            self._fill(1)

    def _value(self) -> Any:
        """Decodes the JSON value at i, reading more of the file while it may be cut off."""
        need = self.chunk
        while True:
            if len(self.buf) - self.i < need and not self.eof:
                self._fill(need)
            try:
                value, end = self.decoder.raw_decode(self.buf, self.i)
            except json.JSONDecodeError as e:
                # an error near the end of the window (or an unterminated string) may only
                # mean the value goes on past it: read more; elsewhere it is the file's
                if self.eof or (
                    e.pos < len(self.buf) - _MARGIN and not e.msg.startswith("Unterminated")
                ):
                    raise self.error(e.pos, e.msg) from None
                need = 2 * max(need, len(self.buf) - self.i)
                continue
            if end >= len(self.buf) - _MARGIN and not self.eof:  # a number may go on
                need = 2 * max(need, len(self.buf) - self.i)
                self._fill(need)
                value, end = self.decoder.raw_decode(self.buf, self.i)
            self.i = end
            return value

    def members(self) -> Iterator[tuple[str, Any]]:
        """Yields (key, value) of the top-level object in file order."""
        self._fill(self.chunk)
        if self.buf.startswith(_BOM):
            raise Ssv2FormatError(f"{self.path}: {_BOM_MESSAGE}")
        c = self._skip_ws()
        if c != "{":
            raise self.error(self.i, "expected '{' (an object video id -> frame records)")
        self.i += 1
        c = self._skip_ws()
        if c == "}":
            self.i += 1
        else:
            while True:
                if c != '"':
                    raise self.error(self.i, "Expecting property name enclosed in double quotes")
                key = self._value()
                if self._skip_ws() != ":":
                    raise self.error(self.i, "Expecting ':' delimiter")
                self.i += 1
                self._skip_ws()
                yield key, self._value()
                c = self._skip_ws()
                if c == "}":
                    self.i += 1
                    break
                if c != ",":
                    raise self.error(self.i, "Expecting ',' delimiter")
                self.i += 1
                c = self._skip_ws()
        if self._skip_ws():
            raise self.error(self.i, "Extra data")


def iter_boxes(
    paths: Iterable[str | os.PathLike],
    objects: Sequence[str],
    categories: Mapping[str, str] = DEFAULT_CATEGORIES,
    keep: Container[str] | None = None,
    seen: set[str] | None = None,
    progress: Callable[[int], None] | None = None,
) -> Iterator[tuple[int, str, VideoBoxes]]:
    """Streams Something-Else box files: (file index, video id, `VideoBoxes`) in file order.

    One video's JSON is in memory at a time (plus a read-ahead window of a few MB), so the
    memory a part file costs is that of the compact arrays kept, not of its parsed JSON.
    A video listed twice (in two files, or twice in one) is yielded once per listing.
    A file whose name ends in `.gz` is read through gzip.

    Args:
      paths: box files or folders holding them.
      objects: object names in record order (boxes per frame follow it).
      keep: only convert these video ids (the others are checked for JSON syntax only).
      seen: if given, every video id found in the files is added to it.
      progress: if given, called with the bytes of the files read since its last call.
    """
    for index, path in enumerate(box_files(paths)):
        try:
            raw = open(path, "rb")  # noqa: SIM115 (closed by the `with` below)
        except OSError as e:
            raise Ssv2FormatError(f"{path}: cannot read: {e.strerror}") from e
        packed = path.name.endswith(".gz")
        stream = gzip.GzipFile(fileobj=raw, mode="rb") if packed else raw
        done = 0
        with raw, io.TextIOWrapper(stream, encoding="utf-8") as f:
            try:
                for vid, recs in _JsonObjectStream(path, f).members():
                    if seen is not None:
                        seen.add(vid)
                    if progress is not None:
                        progress(raw.tell() - done)
                        done = raw.tell()
                    if keep is not None and vid not in keep:
                        continue
                    yield index, vid, parse_video_boxes(path, vid, recs, objects, categories)
                if progress is not None:
                    progress(raw.tell() - done)
            except UnicodeDecodeError as e:
                raise Ssv2FormatError(f"{path}: not UTF-8 text: {e}") from e
            except (EOFError, zlib.error, gzip.BadGzipFile) as e:  # only a .gz file raises these
                raise Ssv2FormatError(f"{path}: not a complete gzip file: {e}") from e
            except OSError as e:
                raise Ssv2FormatError(f"{path}: cannot read: {e}") from e


def read_boxes(
    paths: Iterable[str | os.PathLike],
    objects: Sequence[str],
    categories: Mapping[str, str] = DEFAULT_CATEGORIES,
    keep: Container[str] | None = None,
    seen: set[str] | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, VideoBoxes]:
    """Reads Something-Else box files into video id -> `VideoBoxes` (streaming, see
    `iter_boxes`); a video in two parts gets the frames of both (the first file's record
    where both have a frame).
    """
    out: dict[str, VideoBoxes] = {}
    for _, vid, vb in iter_boxes(paths, objects, categories, keep, seen, progress):
        out[vid] = merge_boxes(out[vid], vb) if vid in out else vb
    return out


def merge_boxes(a: VideoBoxes, b: VideoBoxes) -> VideoBoxes:
    """The frames of both; where both have a frame, `a`'s."""
    frames = np.concatenate([a.frames, b.frames])
    order = np.argsort(frames, kind="stable")
    frames = frames[order]
    uniq = np.ones(len(frames), bool)
    uniq[1:] = frames[1:] != frames[:-1]
    sel = order[uniq]
    return VideoBoxes(
        frames[uniq],
        np.concatenate([a.boxes, b.boxes])[sel],
        np.concatenate([a.present, b.present])[sel],
    )


def listing(
    labels: Ssv2Labels,
    box_paths: Sequence[str | os.PathLike],
    videos_dir: Path,
    objects: Sequence[str],
    call_for: Callable[[Mapping[str, Any]], str | None],
    categories: Mapping[str, str] = DEFAULT_CATEGORIES,
    with_boxes: bool = True,
    progress: Callable[[int], None] | None = None,
) -> Listing:
    """SSv2 + Something-Else in the build's internal form (`gp_jax.data.listing`).

    `call_for` is the environment's template map (SSv2 record -> ground call, None when the
    template is not modelled, ValueError when it rejects the record). Official train videos
    form the train pool (the build holds `val_fraction` of it out for val), official
    validation videos are the test split, official test videos are skipped (no labels).
    `with_boxes=False`: the boxes are streamed only to learn which videos have any.
    `progress`: called with the bytes of box files read (`iter_boxes`).
    """
    out = Listing([], {}, {}, source="ssv2+something-else")
    listed: set[str] = set()
    cands: dict[str, tuple[VideoEntry, str, int]] = {}  # id -> (entry, call, class id)
    for split in ("train", "validation", "test"):
        for e in labels.entries.get(split, []):
            if e.id in listed:
                out.duplicates += 1  # listed twice: the first listing counts
                continue
            listed.add(e.id)
            if split == "test":
                out.skip("test_split_unlabelled", e.id)
                continue
            if not is_plain_file_name(e.id):  # `<id>.webm` must not reach out of videos_dir
                out.skip("bad_record", e.id, f"id {e.id!r} is not a plain file name (expected "
                         "letters, digits, '.', '_' or '-', no '..'): no video is read for it")  # fmt: skip
                continue
            cid = labels.class_id(e.template or "")
            if cid is None:
                detail = f"template {e.template!r} is not in {labels.files['labels']}"
                out.skip("unknown_template", e.id, detail)
                continue
            try:
                call = call_for(e.record())
            except ValueError as err:  # the table rejects this record: skip it, say why
                out.skip("bad_record", e.id, f"{e.template!r}: {err}")
                continue
            if call is None:
                out.skip("excluded_template", e.id)
                continue
            cands[e.id] = (e, call, cid)
    seen: set[str] = set()
    boxes: dict[str, VideoBoxes] = {}
    if with_boxes:
        boxes = read_boxes(box_paths, objects, categories, cands, seen, progress)
        boxed = {v for v, vb in boxes.items() if vb.frames.size}
    else:  # a video has frames once merged iff one of its listings has
        boxed = {
            v
            for _, v, vb in iter_boxes(box_paths, objects, categories, cands, seen, progress)
            if vb.frames.size
        }
    for vid in seen - listed:
        out.skip("not_in_labels", vid)
    for vid, (e, call, cid) in cands.items():
        split = None if e.split == "train" else "test"
        path = videos_dir / f"{vid}.webm"
        out.candidates.append(Candidate(vid, split, path, call, cid, boxes.get(vid), vid in boxed))
    return out
