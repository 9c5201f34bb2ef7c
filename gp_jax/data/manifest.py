"""A JSON Lines manifest of action-labelled videos with boxes, for any PDDL domain.

One video per line (the JSON Schema ships as `gp_jax/data/schemas/manifest.schema.json`,
`schema()`):

    {"id": "v1", "video": "videos/v1.webm", "call": "put-into(a, b)",
     "objects": {"a": "cup", "b": "bowl"},
     "boxes": {"0": {"hand": [10, 20, 60, 90], "cup": [100, 40, 150, 120]}, "1": {...}},
     "split": "train", "start": 12, "end": 30}

* `video`: a file PyAV decodes or a folder of frame images; paths are relative to the
  manifest's folder.
* `call`: the ground action call in the user's domain.
* `objects`: domain object -> box track; left out, each object's track is its own name.
* `boxes`: frame index -> track -> `[x1, y1, x2, y2]` pixels, inline or a JSON side file
  (read and checked once, however many lines name it). Several frames may be left out; an
  object without a box in a frame is absent there.
* `split` ("train", "val", "test"; left out: the train pool), `start`/`end` (the action's
  frames, when known), `action_id` (left out: the action's index in the domain).

`listing` reads a manifest into the build's internal form (`gp_jax.data.listing`). A line
that breaks the format is skipped, counted under a reason and described in the build
report with its place (`file:line` and what was expected), never fatal to the other lines:

    malformed_line        not UTF-8, not JSON, against the schema, a box with x2 < x1 or not finite,
                          start > end, a frame index >= 2**31, nesting deeper than `MAX_DEPTH`,
                          an unreadable boxes file, an id already used,
                          two objects mapped to one track
                          (skipped as `<manifest name>:<line>` when the id is not usable)
    not_in_domain         a call the domain does not have (unknown action, object, type,
                          or a precondition that cannot hold), or an object not in it
    object_without_boxes  an object mapped to a track that no frame has a box for
    no_boxes              no frame has any box (build), or a boxes file that does not exist
    missing_file          the video file or frame folder does not exist
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax.data.boxes import BoxError, check_box
from gp_jax.data.listing import Candidate, Listing, VideoBoxes, empty_boxes
from gp_jax.pddl import PddlError
from gp_jax.pddl.domain import normalize_call, parse_call
from gp_jax.pddl.labels import pre_terms

SCHEMA_FILE = "manifest.schema.json"
_I32_MAX = int(np.iinfo(np.int32).max)
#: The deepest nesting of arrays and objects read from a line or a side file. A valid line
#: nests 5 (line, boxes, frame, track, box); a deeper value is skipped before the schema is
#: checked, since checking and describing it recurse once per level.
MAX_DEPTH = 32
_MAX_DIGITS = 100  # an integer literal longer than this is no frame, id or coordinate
_MESSAGE_CHARS = 300  # a schema message quotes the value: a long one is cut


class ManifestError(ValueError):
    """The manifest file itself cannot be read (each bad line is skipped, not raised)."""


@functools.cache
def schema() -> dict[str, Any]:
    """The manifest line's JSON Schema (draft 2020-12), as shipped with the package."""
    text = resources.files("gp_jax.data").joinpath("schemas", SCHEMA_FILE).read_text("utf-8")
    return json.loads(text)


@functools.cache
def _validators() -> tuple[Any, Any]:
    """Validators of a whole line and of a boxes object (the side file's format)."""
    import jsonschema

    line = jsonschema.Draft202012Validator(schema())
    frames = jsonschema.Draft202012Validator({"$ref": "#/$defs/frames", "$defs": schema()["$defs"]})
    return line, frames


def _schema_error(validator: Any, value: Any) -> str | None:
    """The most relevant schema violation, as 'at PATH: MESSAGE (expected: ...)', or None."""
    import jsonschema

    err = jsonschema.exceptions.best_match(validator.iter_errors(value))
    if err is None:
        return None
    expected = err.schema.get("description") if isinstance(err.schema, Mapping) else None
    if err.validator == "required":  # say what the missing field is, not what a line is
        missing = [k for k in err.validator_value if k not in err.instance]
        expected = err.schema["properties"][missing[0]].get("description") if missing else None
    message = err.message
    if len(message) > _MESSAGE_CHARS:
        message = message[: _MESSAGE_CHARS - 5] + " ... " + message[-40:]
    text = f"at {err.json_path}: {message}"
    return f"{text} (expected: {expected})" if expected else text


class _LineError(Exception):
    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason, self.message = reason, message


def _parse_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > _MAX_DIGITS:
        raise _LineError(
            "malformed_line", f"an integer of {digits} digits (expected at most {_MAX_DIGITS})"
        )
    return int(text)


def _too_deep(value: Any) -> bool:
    """Whether a parsed JSON value nests arrays and objects more than `MAX_DEPTH` deep
    (iterative: the value may be as deep as the JSON reader allows)."""
    stack = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        items = v.values() if isinstance(v, dict) else v
        if depth > MAX_DEPTH:
            return True
        stack.extend((x, depth + 1) for x in items if isinstance(x, (dict, list)))
    return False


_LINE_LEVELS = "5: line, boxes, frame, track, box"


def _read_json(text: str, levels: str = _LINE_LEVELS) -> Any:
    """A line's or side file's JSON value; `_LineError` (no place) when it holds an integer
    too long for any field or nests deeper than `MAX_DEPTH` (`levels`: how deep a valid one
    nests, for the message).

    Raises:
      json.JSONDecodeError: not JSON (the caller names the place).
    """
    too_deep = f"a value nested more than {MAX_DEPTH} levels deep (expected at most {levels})"
    try:
        value = json.loads(text, parse_int=_parse_int)
    except RecursionError:  # deeper than the JSON reader itself can go
        raise _LineError("malformed_line", too_deep) from None
    if isinstance(value, (dict, list)) and _too_deep(value):
        raise _LineError("malformed_line", too_deep)
    return value


def check_call(pddl: Any, call: str) -> str:
    """The normalized call if the domain has it (typed objects, satisfiable precondition);
    `_LineError("not_in_domain", ...)` saying what is wrong otherwise."""
    try:
        name, args = parse_call(call)
        call = normalize_call(call)
        ground = pddl.ground(call)
    except PddlError as e:
        raise _LineError("not_in_domain", f"call {call!r}: {e.message}") from None
    terms, _ = pre_terms(ground, pddl.closure)
    if not terms:
        raise _LineError(
            "not_in_domain",
            f"call {call!r}: its precondition cannot hold with the domain's axioms "
            f"(action '{name}' over {', '.join(args) or 'no objects'})",
        )
    try:  # labels computed now (cached): an under-specified action costs only its lines
        pddl.partial_states(call)
    except PddlError as e:
        raise _LineError("not_in_domain", f"call {call!r}: no labels: {e}") from None
    return call


def _frames_boxes(
    frames: Mapping[str, Mapping[str, Sequence[float]]],
    tracks: Mapping[str, str],
    objects: Sequence[str],
    what: str,
) -> VideoBoxes:
    """Validated frames object -> `VideoBoxes` over `objects` (tracks: object -> track), its
    arrays read-only (lines with one side file share them); `_LineError` messages start
    with `what` ("boxes", "boxes file F")."""
    col = {tracks[o]: i for i, o in enumerate(objects) if o in tracks}
    ts = sorted(int(t) for t in frames)
    if ts and ts[-1] > _I32_MAX:
        raise _LineError(
            "malformed_line", f"{what}: frame {ts[-1]} (expected a frame index below 2**31)"
        )
    boxes = np.zeros((len(ts), len(objects), 4), np.float32)
    present = np.zeros((len(ts), len(objects)), bool)
    for f, t in enumerate(ts):
        for track, box in frames[str(t)].items():
            try:
                x1, y1, x2, y2 = check_box(box, f"{what} frame {t} track {track!r}")
            except BoxError as e:
                raise _LineError("malformed_line", str(e)) from None
            i = col.get(track)
            if i is not None:  # tracks no object maps to are other things in the scene
                boxes[f, i] = (x1, y1, x2, y2)
                present[f, i] = True
    vb = VideoBoxes(np.asarray(ts, np.int32), boxes, present)
    for a in (vb.frames, vb.boxes, vb.present):
        a.flags.writeable = False
    return vb


def _read_side_file(path: Path) -> Mapping[str, Any]:
    """A side box file's frames object, checked against the schema; `_LineError` whose
    message names the file (the line that points to it is added by the caller)."""
    _, frames_validator = _validators()
    try:
        exists = path.is_file()
        text = path.read_text(encoding="utf-8-sig") if exists else ""
    except (OSError, UnicodeDecodeError) as e:
        raise _LineError("malformed_line", f"boxes file {path}: cannot read: {e}") from None
    if not exists:
        raise _LineError("no_boxes", f"boxes file {path} does not exist")
    try:
        data = _read_json(text, "4: boxes, frame, track, box")
    except json.JSONDecodeError as e:
        raise _LineError(
            "malformed_line", f"{path}:{e.lineno}:{e.colno}: malformed JSON: {e.msg}"
        ) from None
    except _LineError as e:
        raise _LineError(e.reason, f"{path}: {e.message}") from None
    problem = _schema_error(frames_validator, data)
    if problem:
        raise _LineError("malformed_line", f"{path}: {problem}")
    return data


class _Reader:
    """Turns one manifest's schema-valid lines into candidates. Each side box file and each
    call is read and checked once, however many lines name it (large manifests share them)."""

    def __init__(self, pddl: Any, root: Path):
        self.pddl, self.root = pddl, root
        self.objects = tuple(pddl.objects)
        self._side: dict[Path, Mapping[str, Any] | _LineError] = {}
        self._side_boxes: dict[tuple[Path, tuple[tuple[str, str], ...]], VideoBoxes] = {}
        self._calls: dict[str, str | _LineError] = {}

    def call(self, call: str) -> str:
        """`check_call` of the domain, once per call text."""
        if call not in self._calls:
            try:
                self._calls[call] = check_call(self.pddl, call)
            except _LineError as e:
                self._calls[call] = e
        found = self._calls[call]
        if isinstance(found, _LineError):  # a fresh error: a raised one collects tracebacks
            raise _LineError(found.reason, found.message)
        return found

    def side_boxes(self, path: Path, tracks: Mapping[str, str]) -> VideoBoxes:
        """A side file's boxes over the objects, read and checked once per file (and
        converted once per track map)."""
        if path not in self._side:
            try:
                self._side[path] = _read_side_file(path)
            except _LineError as e:
                self._side[path] = e
        frames = self._side[path]
        if isinstance(frames, _LineError):
            raise _LineError(frames.reason, frames.message)
        key = (path, tuple(sorted(tracks.items())))
        if key not in self._side_boxes:
            self._side_boxes[key] = _frames_boxes(
                frames, tracks, self.objects, f"boxes file {path}"
            )
        return self._side_boxes[key]

    def candidate(self, entry: Mapping[str, Any], where: str) -> Candidate:
        """A schema-valid line -> its candidate, or `_LineError` naming its place `where`."""
        try:
            return self._candidate(entry, where)
        except _LineError as e:
            raise _LineError(e.reason, f"{where}: {e.message}") from None

    def _candidate(self, entry: Mapping[str, Any], where: str) -> Candidate:
        call, objects, root = self.call(entry["call"]), self.objects, self.root
        tracks = dict(entry.get("objects", {o: o for o in objects}))
        shared = [t for t in set(tracks.values()) if list(tracks.values()).count(t) > 1]
        if shared:
            raise _LineError(
                "malformed_line",
                f"objects {sorted(o for o, t in tracks.items() if t == shared[0])} all map "
                f"to track {shared[0]!r} (expected one track per object)",
            )
        unknown = [o for o in tracks if o not in objects]
        if unknown:
            raise _LineError(
                "not_in_domain",
                f"'objects' maps {unknown[0]!r}, which is not an object of the domain "
                f"(objects: {', '.join(objects)})",
            )
        raw = entry["boxes"]
        if isinstance(raw, str):
            vb = self.side_boxes(Path(os.path.normpath(root / raw)), tracks)
        else:
            vb = _frames_boxes(raw, tracks, objects, "boxes")
        if "objects" in entry:  # a track named on purpose must exist
            for i, o in enumerate(objects):
                if o in tracks and not vb.present[:, i].any():
                    raise _LineError(
                        "object_without_boxes",
                        f"object {o!r} is mapped to track {tracks[o]!r}, but no frame "
                        f"has a box for {tracks[o]!r}",
                    )
        span = None
        if "start" in entry:
            span = (int(entry["start"]), int(entry["end"]))
            if span[0] > span[1]:
                raise _LineError("malformed_line", f"start {span[0]} is after end {span[1]}")
        action = parse_call(call)[0]
        action_id = int(entry.get("action_id", list(self.pddl.actions).index(action)))
        video = root / entry["video"]
        try:
            found = video.exists()
        except OSError as e:  # e.g. a name longer than the filesystem allows
            raise _LineError("missing_file", f"video {video}: cannot be opened: {e}") from None
        if not found:
            raise _LineError("missing_file", f"video {video} does not exist")
        return Candidate(
            str(entry["id"]), entry.get("split"), video, call, action_id, vb,
            bool(vb.frames.size), span, where,
        )  # fmt: skip


def listing(path: str | os.PathLike, pddl: Any) -> Listing:
    """Reads a manifest into the internal form; bad lines are skipped with their place.

    Raises:
      ManifestError: the manifest file cannot be read at all.
    """
    path = Path(path)
    line_validator, _ = _validators()
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ManifestError(f"{path}: cannot read the manifest: {e}") from None
    # Files from common Windows tools start with a UTF-8 byte-order mark.
    data = data.removeprefix(b"\xef\xbb\xbf")
    out = Listing([], {}, {}, source="manifest")
    first_line: dict[str, int] = {}
    reader = _Reader(pddl, path.parent)
    # Split the bytes, so that a line of invalid UTF-8 costs only that line; b"\n" only:
    # splitting text at U+2028 too would cut JSON strings that hold it.
    for lineno, raw in enumerate(data.split(b"\n"), 1):
        where = f"{path}:{lineno}"
        key = f"{path.name}:{lineno}"
        try:
            line = raw.decode("utf-8").removesuffix("\r")
        except UnicodeDecodeError as e:
            out.skip("malformed_line", key, f"{where}: not valid UTF-8 at byte {e.start + 1} "
                     f"of the line (0x{raw[e.start]:02x}; expected UTF-8 encoded JSON)")  # fmt: skip
            continue
        if not line.strip():
            continue  # blank lines carry nothing
        try:
            entry = _read_json(line)
        except json.JSONDecodeError as e:
            out.skip("malformed_line", key, f"{where}:{e.colno}: malformed JSON: {e.msg}")
            continue
        except _LineError as e:
            out.skip(e.reason, key, f"{where}: {e.message}")
            continue
        problem = _schema_error(line_validator, entry)
        if problem:
            out.skip("malformed_line", key, f"{where}: {problem}")
            continue
        vid = entry["id"]
        if vid in first_line:
            out.skip("malformed_line", key, f"{where}: id {vid!r} is already used on line "
                     f"{first_line[vid]}; ids must be unique")  # fmt: skip
            continue
        first_line[vid] = lineno
        try:
            cand = reader.candidate(entry, f"{where} (id {vid!r})")
        except _LineError as e:
            out.skip(e.reason, vid, e.message)
            continue
        out.candidates.append(cand)
    return out


def write_line(
    f: Any,
    vid: str,
    video: str,
    call: str,
    boxes: Mapping[int, Mapping[str, Sequence[float]]] | str,
    objects: Mapping[str, str] | None = None,
    split: str | None = None,
    span: tuple[int, int] | None = None,
    action_id: int | None = None,
) -> None:
    """Writes one manifest line to the text file `f` (the inverse of reading one)."""
    entry: dict[str, Any] = {"id": vid, "video": video, "call": call}
    if objects is not None:
        entry["objects"] = dict(objects)
    if isinstance(boxes, str):
        entry["boxes"] = boxes
    else:
        entry["boxes"] = {
            str(int(t)): {k: [float(v) for v in b] for k, b in fb.items()}
            for t, fb in boxes.items()
        }
    if split is not None:
        entry["split"] = split
    if span is not None:
        entry["start"], entry["end"] = int(span[0]), int(span[1])
    if action_id is not None:
        entry["action_id"] = int(action_id)
    f.write(json.dumps(entry, separators=(",", ":")) + "\n")


def write_manifest(listing_: Listing, objects: Sequence[str], path: str | os.PathLike) -> int:
    """Writes a listing's candidates (of any source) as a manifest; returns the lines written.

    Every candidate with boxes needs them read (a listing made with boxes). Track names are the object
    names; video paths are written relative to the manifest's folder where they lie below
    it. The listing's early skips have no call and are not written.

    Raises:
      ManifestError: the file cannot be written (a folder or a file stands in the way, ...).
    """
    path = Path(path)
    root = path.parent.resolve()
    tmp = path.with_name(path.name + ".tmp")
    if path.is_dir():
        raise ManifestError(f"{path}: is a folder; give the manifest file to write")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        f = open(tmp, "w", encoding="utf-8")  # noqa: SIM115 (closed below)
    except OSError as e:  # a file where a folder should be, no permission, ...
        raise ManifestError(f"{path}: cannot write the manifest: {e}") from None
    with f:
        for c in listing_.candidates:
            if c.boxes is None and c.has_boxes:
                raise ManifestError(f"candidate {c.id!r}: its boxes were not read")
            video = Path(c.path).resolve()
            rel = os.path.relpath(video, root) if video.is_relative_to(root) else str(video)
            vb = c.boxes or empty_boxes(len(objects))  # no boxes: an empty object
            frames = {
                int(t): {
                    o: vb.boxes[j, i].tolist() for i, o in enumerate(objects) if vb.present[j, i]
                }
                for j, t in enumerate(vb.frames)
            }
            write_line(f, c.id, rel, c.call, frames, None, c.split, c.span, c.action_id)
    os.replace(tmp, path)
    return len(listing_.candidates)
