"""Record schema, atomic ArrayRecord shard writing and TensorFlow-free reading.

One example is one action instance (one video, one Gridworld sample):

    id            str
    action        str                    ground action call, e.g. "put-into(a, b)"
    action_id     int32                  index of the action (20BN: template id)
    objects       [O] str                object names in Pddl order
    pre_frames    [K] JPEG bytes         keyframes before the action (K >= 1, may vary)
    post_frames   [K'] JPEG bytes        keyframes after the action
    pre_boxes     [K, O, 4] float32      x1 y1 x2 y2 in pixels of the frame
    post_boxes    [K', O, 4] float32
    pre_present   [K, O] bool            object visible with a box
    post_present  [K', O] bool
    pre_frame_index  [K] int32           source video frame of each keyframe (-1: none, e.g.
    post_frame_index [K'] int32          a rendered scene; optional when writing)
    labels        [2, 2, N] bool         (pre | post, pos | neg, proposition)
    state         [2, N] bool            full (pre, post) state, only `with_state=True`

Layout of a data directory (tfds ArrayRecord, readable with `tfds.builder_from_directory`):

    <out>/parts/<split>-<index:05d>.array_record   shards as written (atomic: temp + rename)
    <out>/gp_jax-<split>.array_record-XXXXX-of-YYYYY  hard links made by `finalize`
    <out>/dataset_info.json, features.json, metadata.json

Shards are written under `parts/` because their final tfds names carry the total shard count,
which a streaming or resumable build only knows at the end. `finalize` links the non-empty
parts under their tfds names and writes the metadata (`tfds.folder_dataset.write_metadata` with
hand-made `SplitInfo`s; `compute_split_info` would need Apache Beam).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import re
import shutil
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

DATASET_NAME = "gp_jax"
PARTS_DIR = "parts"
METADATA_FILE = "metadata.json"
_PART_RE = re.compile(r"^(?P<split>[A-Za-z0-9_]+)-(?P<index>\d{5,})\.array_record$")
_FINAL_RE = re.compile(
    rf"^{DATASET_NAME}-(?P<split>[A-Za-z0-9_]+)\.array_record-\d{{5,}}-of-\d{{5,}}$"
)
# One record per group: random access reads one example without decoding its neighbours.
_WRITER_OPTIONS = "group_size:1,uncompressed"  # JPEG bytes do not compress

FRAME_KEYS = ("pre_frames", "post_frames")
FRAME_INDEX_KEYS = ("pre_frame_index", "post_frame_index")


class RecordError(ValueError):
    """An example or a data directory does not match the record schema."""


def _tfds():
    import tensorflow_datasets as tfds  # imported lazily: slow, and only needed here

    return tfds


def features(num_propositions: int, num_objects: int, with_state: bool = False):
    """The tfds FeaturesDict of one example (see the module docstring for the schema).

    Args:
      num_propositions: N, the number of propositions of the domain.
      num_objects: O, the number of objects (boxes per frame).
      with_state: include the full state `state [2, N]` (Gridworld).
    """
    tfds = _tfds()
    tf = tfds.features
    n, o = int(num_propositions), int(num_objects)
    if n <= 0 or o <= 0:
        raise RecordError(f"features() needs N > 0 and O > 0, got N={n}, O={o}")
    spec: dict[str, Any] = {
        "id": tf.Text(),
        "action": tf.Text(),
        "action_id": tf.Scalar(dtype=np.int32),
        "objects": tf.Tensor(shape=(o,), dtype=np.str_),
        "labels": tf.Tensor(shape=(2, 2, n), dtype=np.bool_),
    }
    for phase in ("pre", "post"):
        spec[f"{phase}_frames"] = tf.Sequence(
            tf.Image(shape=(None, None, 3), encoding_format="jpeg")
        )
        spec[f"{phase}_boxes"] = tf.Tensor(shape=(None, o, 4), dtype=np.float32)
        spec[f"{phase}_present"] = tf.Tensor(shape=(None, o), dtype=np.bool_)
        spec[f"{phase}_frame_index"] = tf.Tensor(shape=(None,), dtype=np.int32)
    if with_state:
        spec["state"] = tf.Tensor(shape=(2, n), dtype=np.bool_)
    return tf.FeaturesDict(spec)


def feature_sizes(feats) -> tuple[int, int, bool]:
    """(N, O, with_state) of a FeaturesDict made by `features`."""
    n = int(feats["labels"].shape[-1])
    o = int(feats["objects"].shape[0])
    return n, o, "state" in feats


def _check_example(example: Mapping[str, Any], n: int, o: int, with_state: bool) -> dict:
    """Validates one example dict and returns it with numpy dtypes fixed."""
    eid = example.get("id", "<no id>")

    def fail(msg: str) -> None:
        raise RecordError(f"example {eid!r}: {msg}")

    keys = {"id", "action", "action_id", "objects", "labels"}
    keys |= {f"{p}_{k}" for p in ("pre", "post") for k in ("frames", "boxes", "present")}
    if with_state:
        keys.add("state")
    missing = keys - set(example)
    if missing:
        fail(f"missing keys {sorted(missing)}")
    extra = set(example) - keys - set(FRAME_INDEX_KEYS)
    if extra:
        fail(f"unexpected keys {sorted(extra)} (with_state={with_state})")
    out: dict[str, Any] = {
        "id": str(example["id"]),
        "action": str(example["action"]),
        "action_id": np.int32(example["action_id"]),
        "objects": np.asarray([str(x) for x in example["objects"]], dtype=object),
    }
    if out["objects"].shape != (o,):
        fail(f"objects has {out['objects'].shape[0]} names, expected O={o}")
    labels = np.asarray(example["labels"], dtype=bool)
    if labels.shape != (2, 2, n):
        fail(f"labels has shape {labels.shape}, expected (2, 2, {n})")
    out["labels"] = labels
    if with_state:
        state = np.asarray(example["state"], dtype=bool)
        if state.shape != (2, n):
            fail(f"state has shape {state.shape}, expected (2, {n})")
        out["state"] = state
    for phase in ("pre", "post"):
        frames = list(example[f"{phase}_frames"])
        k = len(frames)
        if k == 0:
            fail(f"{phase}_frames is empty; every example needs at least one keyframe")
        for j, f in enumerate(frames):
            if not isinstance(f, (bytes, bytearray, memoryview)):
                fail(
                    f"{phase}_frames[{j}] is {type(f).__name__}; pass JPEG bytes "
                    "(tfds would encode arrays through TensorFlow)"
                )
            if bytes(f[:2]) != b"\xff\xd8":
                fail(f"{phase}_frames[{j}] is not JPEG data (no FF D8 start marker)")
        boxes = np.asarray(example[f"{phase}_boxes"], dtype=np.float32)
        present = np.asarray(example[f"{phase}_present"], dtype=bool)
        if boxes.shape != (k, o, 4):
            fail(f"{phase}_boxes has shape {boxes.shape}, expected ({k}, {o}, 4)")
        if present.shape != (k, o):
            fail(f"{phase}_present has shape {present.shape}, expected ({k}, {o})")
        out[f"{phase}_frames"] = [bytes(f) for f in frames]
        out[f"{phase}_boxes"] = boxes
        out[f"{phase}_present"] = present
        index = np.asarray(example.get(f"{phase}_frame_index", np.full(k, -1)))
        if index.shape != (k,) or not np.issubdtype(index.dtype, np.integer):
            fail(
                f"{phase}_frame_index has shape {index.shape} ({index.dtype}), expected ({k},) int"
            )
        out[f"{phase}_frame_index"] = index.astype(np.int32)
    return out


def _parts_dir(out_dir: str | os.PathLike) -> Path:
    return Path(out_dir) / PARTS_DIR


def part_path(out_dir: str | os.PathLike, split: str, index: int) -> Path:
    """Path of shard `index` of `split` as written (before `finalize`)."""
    if not re.fullmatch(r"[A-Za-z0-9_]+", split):
        raise RecordError(f"split name {split!r} must be letters, digits or '_'")
    return _parts_dir(out_dir) / f"{split}-{int(index):05d}.array_record"


def _deterministic_serializer(features) -> Any:
    """example dict -> `tf.train.Example` bytes, the same bytes in every process.

    `features.serialize_example` writes the proto's feature map in hash order, which
    changes from process to process: equal records, different shard bytes.
    """
    from tensorflow_datasets.core import example_serializer

    serializer = example_serializer.ExampleSerializer(features.get_serialized_info())

    def serialize(example: Mapping[str, Any]) -> bytes:
        proto = serializer.get_tf_example(features.encode_example(example))
        return proto.SerializeToString(deterministic=True)

    return serialize


def write_shard(
    out_dir: str | os.PathLike,
    split: str,
    index: int,
    examples: Iterable[Mapping[str, Any]],
    features,
) -> int:
    """Writes one shard atomically: to a temporary name, renamed when complete.

    A shard that exists is complete; an interrupted write leaves only a `*.tmp` file, which
    the next write of the same shard replaces. Returns the number of examples written.
    """
    from array_record.python import array_record_module

    n, o, with_state = feature_sizes(features)
    path = part_path(out_dir, split, index)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    serialize = _deterministic_serializer(features)
    writer = array_record_module.ArrayRecordWriter(str(tmp), _WRITER_OPTIONS)
    count = 0
    try:
        for example in examples:
            writer.write(serialize(_check_example(example, n, o, with_state)))
            count += 1
    except BaseException:
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    writer.close()
    os.replace(tmp, path)
    return count


def list_parts(out_dir: str | os.PathLike) -> dict[str, list[tuple[int, Path]]]:
    """The complete shards under `parts/`: split -> [(index, path)] sorted by index."""
    found: dict[str, list[tuple[int, Path]]] = {}
    parts = _parts_dir(out_dir)
    if not parts.is_dir():
        return found
    for p in parts.iterdir():
        m = _PART_RE.match(p.name)
        if m:
            found.setdefault(m["split"], []).append((int(m["index"]), p))
    return {s: sorted(v) for s, v in sorted(found.items())}


def remove_split_parts(out_dir: str | os.PathLike, split: str) -> None:
    """Deletes the written shards of `split` (to rewrite the split from scratch)."""
    for _, p in list_parts(out_dir).get(split, []):
        p.unlink()


def write_split(
    out_dir: str | os.PathLike,
    split: str,
    examples: Iterable[Mapping[str, Any]],
    features,
    examples_per_shard: int = 512,
) -> int:
    """Writes a whole split as shards of `examples_per_shard` examples (each atomic).

    Shards left from an earlier write of this split are removed first. Call `finalize`
    once every split is written. Returns the number of examples written.
    """
    if examples_per_shard <= 0:
        raise RecordError(f"examples_per_shard must be positive, got {examples_per_shard}")
    remove_split_parts(out_dir, split)
    total, index = 0, 0
    it = iter(examples)
    while True:
        chunk = []
        for example in it:
            chunk.append(example)
            if len(chunk) == examples_per_shard:
                break
        if not chunk and index > 0:
            break
        total += write_shard(out_dir, split, index, chunk, features)
        index += 1
        if len(chunk) < examples_per_shard:
            break
    return total


def _num_records(path: Path) -> int:
    from array_record.python import array_record_module

    reader = array_record_module.ArrayRecordReader(str(path))
    try:
        return int(reader.num_records())
    finally:
        reader.close()


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def finalize(
    out_dir: str | os.PathLike,
    features,
    metadata: Mapping[str, Any],
    description: str = "gp_jax action-labelled keyframes",
) -> dict[str, int]:
    """Makes `out_dir` a tfds data directory from the shards under `parts/`.

    Links each split's non-empty shards under their tfds names (replacing links of an
    earlier `finalize`), writes `dataset_info.json`, `features.json` and `metadata.json`
    (the given `metadata`, which should hold `propositions`, `objects`, `predicates` and
    `domain_hash`). Returns split -> number of examples.
    """
    tfds = _tfds()
    out = Path(out_dir)
    parts = list_parts(out)
    if not parts:
        raise RecordError(f"{out}: no shards under {PARTS_DIR}/ to finalize")
    for p in out.iterdir():
        if _FINAL_RE.match(p.name):
            p.unlink()
    split_infos = []
    counts: dict[str, int] = {}
    for split, shards in parts.items():
        indices = [i for i, _ in shards]
        if indices != list(range(len(indices))):
            raise RecordError(
                f"{out / PARTS_DIR}: shards of split {split!r} are not numbered 0..{len(indices) - 1}"
                f" (found {indices}); rewrite the split"
            )
        nonempty = [(p, c) for _, p in shards if (c := _num_records(p)) > 0]
        lengths, nbytes = [], 0
        for j, (p, c) in enumerate(nonempty):
            final = out / f"{DATASET_NAME}-{split}.array_record-{j:05d}-of-{len(nonempty):05d}"
            try:
                os.link(p, final)
            except OSError:  # file systems without hard links: copy
                shutil.copyfile(p, final)
            lengths.append(c)
            nbytes += p.stat().st_size
        counts[split] = sum(lengths)
        if lengths:  # tfds wants files for every split it lists; empty splits live in metadata
            split_infos.append(
                tfds.core.SplitInfo(name=split, shard_lengths=lengths, num_bytes=nbytes)
            )
    if not split_infos:
        raise RecordError(f"{out}: every shard is empty; nothing to finalize")
    meta = _jsonable(dict(metadata))
    meta.setdefault("num_propositions", feature_sizes(features)[0])
    meta.setdefault("num_objects", feature_sizes(features)[1])
    meta.setdefault("with_state", feature_sizes(features)[2])
    meta["split_sizes"] = counts
    tfds.folder_dataset.write_metadata(
        data_dir=out,
        features=features,
        split_infos=split_infos,
        filename_template=None,
        check_data=False,  # its check reads through tf.data
        description=description,
        metadata=tfds.core.MetadataDict(meta),
    )
    return counts


def read_metadata(data_dir: str | os.PathLike) -> dict[str, Any]:
    """The metadata given to `finalize` (plus num_propositions, num_objects, split_sizes)."""
    path = Path(data_dir) / METADATA_FILE
    if not path.is_file():
        raise RecordError(f"{path}: not found; is {data_dir} a finalized gp_jax data directory?")
    with open(path) as f:
        return json.load(f)


def domain_hash(*texts: str) -> str:
    """sha256 of the domain (and problem) text, to check data and model agree."""
    h = hashlib.sha256()
    for t in texts:
        h.update(t.encode())
        h.update(b"\0")
    return h.hexdigest()


def _keep_jpeg_decoder():
    tfds = _tfds()

    class KeepJpeg(tfds.decode.Decoder):
        """Leaves a Sequence(Image) as its JPEG bytes (the pipeline decodes what it samples)."""

        def decode_example(self, serialized_example):
            return serialized_example

        def decode_example_np(self, serialized_example):
            return bytes(serialized_example)

        def decode_batch_example_np(self, serialized_batch):
            return [bytes(x) for x in serialized_batch]

    return KeepJpeg()


def _to_str(x: Any) -> str:
    return x.decode() if isinstance(x, (bytes, np.bytes_)) else str(x)


class SplitSource(Sequence):
    """Random access to one split: `len(src)`, `src[i]` -> numpy example dict.

    Strings come back as `str` (`objects` as a `[O]` str array), frames as lists of JPEG
    bytes (or `[h, w, 3]` uint8 arrays with `decode_frames=True`). Picklable, so grain
    workers can hold it.
    """

    def __init__(self, data_dir: str | os.PathLike, split: str, decode_frames: bool = False):
        self.data_dir = str(data_dir)
        self.split = split
        self.decode_frames = decode_frames
        self._source = None
        self._len = self._open_len()

    def _open_len(self) -> int:
        tfds = _tfds()
        path = Path(self.data_dir)
        if not (path / "dataset_info.json").is_file():
            raise RecordError(f"{path}: no dataset_info.json; run records.finalize first")
        builder = tfds.builder_from_directory(self.data_dir)
        if (
            self.split not in builder.info.splits
            and read_metadata(path).get("split_sizes", {}).get(self.split) == 0
        ):
            return 0  # an empty split (tfds cannot describe a split without files)
        if self.split not in builder.info.splits:
            raise RecordError(
                f"{path}: no split {self.split!r}; splits are {sorted(builder.info.splits)}"
            )
        return int(builder.info.splits[self.split].num_examples)

    def _src(self):
        if self._source is None and self._len > 0:
            tfds = _tfds()
            builder = tfds.builder_from_directory(self.data_dir)
            decoders = None
            if not self.decode_frames:
                decoders = {k: _keep_jpeg_decoder() for k in FRAME_KEYS}
            self._source = builder.as_data_source(self.split, decoders=decoders)
        return self._source

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_source"] = None  # reopened in each process
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        # Open now, in the unpickling thread: tfds's lazy imports, first touched from
        # several of grain's prefetch threads at once, can deadlock on an import lock.
        self._src()

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, index):  # type: ignore[override]
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self._len))]
        i = int(index)
        if i < 0:
            i += self._len
        if not 0 <= i < self._len:
            raise IndexError(f"index {index} out of range for split {self.split!r} ({self._len})")
        try:
            ex = dict(self._src()[i])
        except (RuntimeError, OSError) as e:  # array_record's error names no file
            raise _unreadable(self.data_dir, self.split, i, e) from e
        ex["id"] = _to_str(ex["id"])
        ex["action"] = _to_str(ex["action"])
        ex["action_id"] = np.int32(ex["action_id"])
        ex["objects"] = np.asarray([_to_str(x) for x in ex["objects"]], dtype=np.str_)
        for k in FRAME_KEYS:
            ex[k] = list(ex[k])
        return ex

    def __iter__(self) -> Iterator[dict]:
        for i in range(self._len):
            yield self[i]

    def __repr__(self) -> str:
        return f"SplitSource({self.data_dir!r}, {self.split!r}, len={self._len})"


def _final_shards(data_dir: str | os.PathLike, split: str) -> list[tuple[Path, int]]:
    """The finalized shard files of a split with their record counts, in order."""
    tfds = _tfds()
    lengths = list(tfds.builder_from_directory(str(data_dir)).info.splits[split].shard_lengths)
    n = len(lengths)
    out = Path(data_dir)
    return [
        (out / f"{DATASET_NAME}-{split}.array_record-{j:05d}-of-{n:05d}", c)
        for j, c in enumerate(lengths)
    ]


def _part_of(data_dir: str | os.PathLike, final: Path) -> Path:
    """The `parts/` shard a finalized file links to (itself when it is not a link of one)."""
    for shards in list_parts(data_dir).values():
        for _, p in shards:
            with contextlib.suppress(OSError):
                if os.path.samefile(p, final):
                    return p
    return final


def repair_hint(data_dir: str | os.PathLike, shard: Path) -> str:
    """How to repair a broken shard: the build rewrites the shards that are missing."""
    return (
        f"to repair it, delete {shard} and run the same build_shards command again with "
        f"--resume, which rewrites missing shards (python -m data_prep.check_records {data_dir} "
        "lists every broken shard)"
    )


def _unreadable(data_dir: str, split: str, index: int, error: Exception) -> RecordError:
    start = 0
    for final, count in _final_shards(data_dir, split):
        if index < start + count:
            part = _part_of(data_dir, final)
            return RecordError(
                f"{part}: record {index - start} (example {index} of split {split!r}) cannot "
                f"be read: the shard is truncated or corrupt ({type(error).__name__}: "
                f"{str(error) or 'no message'}); {repair_hint(data_dir, part)}"
            )
        start += count
    return RecordError(f"{data_dir}: example {index} of split {split!r} cannot be read: {error}")


@dataclasses.dataclass(frozen=True)
class BrokenShard:
    """A shard that cannot be read whole: its file, the first bad record, and why."""

    path: Path
    record: int
    why: str


def _check_shard(path: Path, expected: int | None) -> BrokenShard | None:
    from array_record.python import array_record_module

    try:
        reader = array_record_module.ArrayRecordReader(str(path))
    except (RuntimeError, OSError, ValueError) as e:
        return BrokenShard(path, 0, f"cannot be opened: {e}")
    try:
        n = int(reader.num_records())
        want = n if expected is None else expected
        for j in range(want):
            try:
                got = reader.read([j]) if j < n else []
            except (RuntimeError, OSError, ValueError) as e:
                return BrokenShard(path, j, f"record {j} cannot be read: {e}")
            if len(got) != 1 or not got[0]:
                return BrokenShard(path, j, f"record {j} is missing ({n} of {want} readable)")
        if not reader.ok():
            return BrokenShard(path, n, "the reader reports a corrupt file")
        if n != want:
            return BrokenShard(path, min(n, want), f"holds {n} records, expected {want}")
    finally:
        with contextlib.suppress(RuntimeError):  # closing a corrupt file raises too
            reader.close()
    return None


def check_shards(data_dir: str | os.PathLike) -> tuple[int, list[BrokenShard]]:
    """Reads every record of every shard of a data directory.

    The record counts to expect come from `dataset_info.json` and from the build's chunk
    summaries (`parts/<split>-<index>.json`). Returns the number of shard files checked
    and the broken ones.
    """
    out = Path(data_dir)
    finals: list[tuple[Path, int]] = []
    if (out / "dataset_info.json").is_file():
        for split in read_metadata(out).get("split_sizes", {}):
            with contextlib.suppress(KeyError, ValueError):
                finals.extend(_final_shards(out, split))

    def same(a: Path, b: Path) -> bool:
        with contextlib.suppress(OSError):
            return os.path.samefile(a, b)
        return False

    checked: list[tuple[Path, int | None]] = []
    for shards in list_parts(out).values():
        for _, p in shards:
            count = next((c for f, c in finals if same(f, p)), None)
            with contextlib.suppress(OSError, ValueError, KeyError):
                count = len(json.loads(p.with_suffix(".json").read_text())["written"])
            checked.append((p, count))
    # finalized files that are no link of a part (copies, or missing)
    checked += [(f, c) for f, c in finals if not any(same(f, p) for p, _ in checked)]
    broken = [b for p, c in checked if (b := _check_shard(p, c)) is not None]
    return len(checked), broken


def open_split(data_dir: str | os.PathLike, split: str, decode_frames: bool = False) -> SplitSource:
    """Random-access reader of one split of a finalized data directory."""
    return SplitSource(data_dir, split, decode_frames=decode_frames)


def splits(data_dir: str | os.PathLike) -> dict[str, int]:
    """split -> number of examples of a finalized data directory."""
    return dict(read_metadata(data_dir).get("split_sizes", {}))
