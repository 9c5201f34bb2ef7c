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
    domain_hash   str                    the domain the labels were computed from (stamped by
                                         `write_shard`; every record of a folder carries the
                                         `domain_hash` of its metadata.json)

Layout of a data directory (tfds ArrayRecord, readable with `tfds.builder_from_directory`):

    <out>/parts/<split>-<index:05d>.array_record   shards as written (atomic: temp + rename)
    <out>/gp_jax-<split>.array_record-XXXXX-of-YYYYY  hard links made by `finalize`
    <out>/dataset_info.json, features.json, metadata.json

Every record carries its domain hash, so a shard of another domain in a folder (same shape,
other labels) is refused by the reader (`SplitSource` checks the first record of every shard
when it opens a split, and every record it reads) and listed by `check_folder`, which also
checks the three metadata files. Records of the earlier format without `domain_hash`
(`RECORD_FORMAT` 1) are refused with a message to rebuild them.

Shards are written under `parts/` because their final tfds names carry the total shard count,
which a streaming or resumable build only knows at the end. `finalize` links the non-empty
parts under their tfds names and writes the metadata (`tfds.folder_dataset.write_metadata` with
hand-made `SplitInfo`s; `compute_split_info` would need Apache Beam).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import json
import os
import re
import shutil
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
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
DOMAIN_HASH_KEY = "domain_hash"
#: The record format: 2 stamps every record with its domain hash (1, without it, is refused).
RECORD_FORMAT = 2
METADATA_FILES = ("dataset_info.json", "features.json", METADATA_FILE)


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
    spec[DOMAIN_HASH_KEY] = tf.Text()
    return tf.FeaturesDict(spec)


def feature_sizes(feats) -> tuple[int, int, bool]:
    """(N, O, with_state) of a FeaturesDict made by `features`."""
    n = int(feats["labels"].shape[-1])
    o = int(feats["objects"].shape[0])
    return n, o, "state" in feats


def _shown(value: Any, limit: int = 80) -> str:
    """`repr(value)`, cut to `limit` characters (a hostile file may hold anything)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _check_domain_hash(value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise RecordError(f"domain_hash must be a non-empty string, got {_shown(value)}")
    return value


def _check_example(
    example: Mapping[str, Any], n: int, o: int, with_state: bool, domain_hash: str
) -> dict:
    """Validates one example dict and returns it with numpy dtypes fixed, stamped with
    `domain_hash` (an example may carry it already, e.g. one read back, but not another)."""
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
    extra = set(example) - keys - set(FRAME_INDEX_KEYS) - {DOMAIN_HASH_KEY}
    if extra:
        fail(f"unexpected keys {sorted(extra)} (with_state={with_state})")
    if example.get(DOMAIN_HASH_KEY, domain_hash) != domain_hash:
        fail(f"domain_hash is {example[DOMAIN_HASH_KEY]!r}, the shard's is {domain_hash!r}")
    out: dict[str, Any] = {
        DOMAIN_HASH_KEY: domain_hash,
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
    *,
    domain_hash: str,
) -> int:
    """Writes one shard atomically: to a temporary name, renamed when complete.

    A shard that exists is complete; an interrupted write leaves only a `*.tmp` file, which
    the next write of the same shard replaces. Every record is stamped with `domain_hash`
    (the `domain_hash` that `finalize` will write to metadata.json). Returns the number of
    examples written.
    """
    from array_record.python import array_record_module

    n, o, with_state = feature_sizes(features)
    domain_hash = _check_domain_hash(domain_hash)
    path = part_path(out_dir, split, index)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    serialize = _deterministic_serializer(features)
    writer = array_record_module.ArrayRecordWriter(str(tmp), _WRITER_OPTIONS)
    count = 0
    try:
        for example in examples:
            writer.write(serialize(_check_example(example, n, o, with_state, domain_hash)))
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
    *,
    domain_hash: str,
) -> int:
    """Writes a whole split as shards of `examples_per_shard` examples (each atomic), every
    record stamped with `domain_hash`.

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
        total += write_shard(out_dir, split, index, chunk, features, domain_hash=domain_hash)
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
    (the given `metadata`, which must hold the `domain_hash` the shards were written with and
    should hold `propositions`, `objects` and `predicates`). Returns split -> number of
    examples.
    """
    tfds = _tfds()
    out = Path(out_dir)
    _check_domain_hash(metadata.get(DOMAIN_HASH_KEY))  # the hash the records carry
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
    """The metadata given to `finalize` (plus num_propositions, num_objects, split_sizes).

    Raises:
      RecordError: metadata.json is missing, unreadable, or not a JSON object.
    """
    path = Path(data_dir) / METADATA_FILE
    if not path.is_file():
        raise RecordError(f"{path}: not found; is {data_dir} a finalized gp_jax data directory?")
    return _read_json_object(path)


def _short(error: BaseException) -> str:
    """An exception as one short line (the libraries' messages may span many lines)."""
    text = " ".join(str(error).split()) or "no message"
    return text if len(text) <= 200 else text[:197] + "..."


def _read_json_object(path: Path) -> dict[str, Any]:
    """The JSON object in `path`; RecordError naming the file and what is wrong with it."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise RecordError(f"{path}: not found") from None
    except OSError as e:
        raise RecordError(f"{path}: cannot be read ({e.strerror or e})") from e
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise RecordError(f"{path}: not UTF-8 text (byte {e.start})") from None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        where = f"line {e.lineno}, column {e.colno}: {e.msg}"
        raise RecordError(f"{path}: not valid JSON ({where})") from None
    except RecursionError:
        raise RecordError(f"{path}: JSON nested too deeply to read") from None
    if not isinstance(value, dict):
        raise RecordError(f"{path}: expected a JSON object, found {type(value).__name__}")
    return value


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


def _features_json(feats) -> dict[str, Any]:
    """The content `finalize` writes to features.json for `feats` (tfds's `save_config`)."""
    from google.protobuf import json_format

    return json_format.MessageToDict(feats.to_proto())


def _first_difference(got: Any, want: Any, where: str = "") -> str:
    """Where two JSON values first differ, e.g. `/featuresDict/features/labels/... is [2, 9]`."""
    if isinstance(got, dict) and isinstance(want, dict):
        for k in sorted(set(got) | set(want)):
            if k not in got:
                return f"{where}/{k} is missing"
            if k not in want:
                return f"{where}/{k} is not expected"
            if got[k] != want[k]:
                return _first_difference(got[k], want[k], f"{where}/{k}")
    if isinstance(got, list) and isinstance(want, list) and len(got) == len(want):
        for j, (a, b) in enumerate(zip(got, want, strict=True)):
            if a != b:
                return _first_difference(a, b, f"{where}/{j}")

    def shown(value: Any) -> str:
        text = json.dumps(value)
        return text if len(text) <= 80 else text[:77] + "..."

    return f"{where or '/'} is {shown(got)}, expected {shown(want)}"


@dataclasses.dataclass(frozen=True)
class BrokenFile:
    """A metadata file of a data directory that is missing or wrong: why, and the repair
    (what to do, e.g. "run the same build_shards command again with --resume ...")."""

    path: Path
    why: str
    repair: str

    def __str__(self) -> str:
        return f"{self.path}: {self.why}; to repair it, {self.repair}"


_FINALIZE_AGAIN = (
    "run the same build_shards command again with --resume, which writes dataset_info.json, "
    "features.json and metadata.json again"
)
_REBUILD = (
    "rebuild the records with this version into a new folder: the build_shards command with "
    "a new --out (a --resume of this folder is refused); Gridworld's: delete the folder, the "
    "experiment writes it again"
)


def _is_count(value: Any, least: int = 0) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= least


def _check_meta(meta: Mapping[str, Any]) -> None:
    """The entries of metadata.json the reader relies on; RecordError says which is wrong."""
    _check_domain_hash(meta.get(DOMAIN_HASH_KEY))
    for key in ("num_propositions", "num_objects"):
        if not _is_count(meta.get(key), least=1):
            raise RecordError(f"{key} must be a positive integer, got {_shown(meta.get(key))}")
    if not isinstance(meta.get("with_state"), bool):
        raise RecordError(f"with_state must be true or false, got {_shown(meta.get('with_state'))}")
    sizes = meta.get("split_sizes")
    if not isinstance(sizes, dict) or not all(_is_count(v) for v in sizes.values()):
        raise RecordError(f"split_sizes must map split names to counts, got {_shown(sizes)}")


def _shard_lengths(info: Mapping[str, Any]) -> dict[str, list[int]]:
    """split -> records per shard of a dataset_info.json's content, checked as tfds reads it."""
    from google.protobuf import json_format
    from tensorflow_datasets.core.proto import dataset_info_pb2

    try:
        proto = json_format.ParseDict(info, dataset_info_pb2.DatasetInfo())
    except json_format.ParseError as e:
        raise RecordError(f"not a tfds dataset info ({_short(e)})") from None
    if proto.name != DATASET_NAME or proto.file_format != "array_record":
        raise RecordError(
            f"describes dataset {proto.name!r} in format {proto.file_format!r}, expected "
            f"{DATASET_NAME!r} in 'array_record'"
        )
    lengths: dict[str, list[int]] = {}
    for split in proto.splits:
        if split.name in lengths or not re.fullmatch(r"[A-Za-z0-9_]+", split.name):
            raise RecordError(f"split name {split.name!r} is repeated or not letters, digits, '_'")
        if any(c < 0 for c in split.shard_lengths):
            raise RecordError(f"split {split.name!r} has negative shard lengths")
        lengths[split.name] = [int(c) for c in split.shard_lengths]
    return lengths


@dataclasses.dataclass
class _Folder:
    """What the metadata files of a data directory say, where they are valid."""

    meta: dict[str, Any] | None = None  # metadata.json
    shard_lengths: dict[str, list[int]] | None = None  # dataset_info.json: split -> [records]
    features: Any = None  # the FeaturesDict of features.json, when it is this version's
    broken: list[BrokenFile] = dataclasses.field(default_factory=list)


def _read_folder(data_dir: str | os.PathLike) -> _Folder:
    """Reads and checks dataset_info.json, features.json and metadata.json of a data
    directory against each other; every problem becomes a `BrokenFile`."""
    out = Path(data_dir)
    folder = _Folder()
    contents: dict[str, dict[str, Any]] = {}
    for name in METADATA_FILES:
        try:
            contents[name] = _read_json_object(out / name)
        except RecordError as e:
            why = str(e).removeprefix(f"{out / name}: ")
            folder.broken.append(BrokenFile(out / name, why, _FINALIZE_AGAIN))

    def broken(name: str, why: str, repair: str = _FINALIZE_AGAIN) -> None:
        folder.broken.append(BrokenFile(out / name, why, repair))

    if METADATA_FILE in contents:
        try:
            _check_meta(contents[METADATA_FILE])
            folder.meta = contents[METADATA_FILE]
        except RecordError as e:
            broken(METADATA_FILE, str(e))
    if "dataset_info.json" in contents:
        try:
            folder.shard_lengths = _shard_lengths(contents["dataset_info.json"])
        except RecordError as e:
            broken("dataset_info.json", str(e))
    meta, lengths = folder.meta, folder.shard_lengths
    if meta is not None and lengths is not None:
        sizes = meta["split_sizes"]
        found = {s: sum(c) for s, c in lengths.items()}
        if {s: n for s, n in found.items() if n} != {s: n for s, n in sizes.items() if n}:
            why = f"its splits hold {_shown(found)}, metadata.json says {_shown(sizes)}"
            broken("dataset_info.json", why)
            folder.shard_lengths = None
    if meta is not None and "features.json" in contents:
        n, o, with_state = meta["num_propositions"], meta["num_objects"], meta["with_state"]
        feats = features(n, o, with_state)
        want, got = _features_json(feats), contents["features.json"]
        old = copy.deepcopy(want)  # the earlier format: no domain hash
        old.get("featuresDict", {}).get("features", {}).pop(DOMAIN_HASH_KEY, None)
        if got == want:
            folder.features = feats
        elif got == old:
            broken(
                "features.json",
                f"records of an earlier gp_jax format, without a per-record {DOMAIN_HASH_KEY}",
                _REBUILD,
            )
        else:
            broken(
                "features.json",
                f"does not describe the records of metadata.json (N={n}, O={o}, "
                f"with_state={with_state}): {_first_difference(got, want)}",
            )
    return folder


def check_metadata(data_dir: str | os.PathLike) -> list[BrokenFile]:
    """The problems of a data directory's dataset_info.json, features.json and metadata.json:
    missing, unreadable, not UTF-8 JSON objects, wrong entries, or not describing each other
    (split sizes, N, O, the record format). Empty when the reader can rely on them."""
    return _read_folder(data_dir).broken


class _BadRecord(Exception):
    """A record that does not parse or carries another domain hash (`why` says which)."""

    def __init__(self, why: str):
        super().__init__(why)
        self.why = why


# What tfds's NumPy parser raises for bytes of another schema (a shape that does not
# reshape, a missing or mistyped feature; it rewraps some as RuntimeError), and protobuf
# for bytes that are no tf.train.Example.
def _parse_errors() -> tuple[type[BaseException], ...]:
    from google.protobuf.message import DecodeError

    return (DecodeError, ValueError, KeyError, TypeError, AttributeError, RuntimeError)


def _decode_record(feats, decoders: Any, raw: bytes, domain_hash: str) -> dict[str, Any]:
    """A record's bytes -> its numpy example; `_BadRecord` when they do not parse with
    `feats` or carry another domain hash than `domain_hash`."""
    try:
        ex = dict(feats.deserialize_example_np(raw, decoders=decoders))
    except _parse_errors() as e:
        raise _BadRecord(
            f"does not parse with the folder's features.json ({_short(e)}): it was written for "
            "another domain or schema"
        ) from e
    got = _to_str(ex.get(DOMAIN_HASH_KEY, ""))
    if got != domain_hash:
        raise _BadRecord(
            f"was built from another domain: its domain_hash is {got or 'empty'}, "
            f"metadata.json's is {domain_hash}"
        )
    ex[DOMAIN_HASH_KEY] = got
    return ex


def _final_path(data_dir: str | os.PathLike, split: str, j: int, n: int) -> Path:
    """The tfds name of shard `j` of `n` of a split (as `finalize` links it)."""
    return Path(data_dir) / f"{DATASET_NAME}-{split}.array_record-{j:05d}-of-{n:05d}"


class ShardError(RecordError):
    """A record of a shard cannot be used: the shard file, the record in it, and why."""

    def __init__(self, message: str, shard: Path, record: int, why: str):
        super().__init__(message)
        self.shard, self.record, self.why = shard, record, why

    def __reduce__(self) -> tuple:  # raised in a grain worker, unpickled in the trainer
        return type(self), (str(self), self.shard, self.record, self.why)


class SplitSource(Sequence):
    """Random access to one split: `len(src)`, `src[i]` -> numpy example dict.

    Strings come back as `str` (`objects` as a `[O]` str array), frames as lists of JPEG
    bytes (or `[h, w, 3]` uint8 arrays with `decode_frames=True`). Picklable, so grain
    workers can hold it.

    Opening checks the metadata files (`check_metadata`) and the first record of every
    shard of the split; every record read is checked too. A record that cannot be read, does
    not parse or carries another domain hash than metadata.json's raises `ShardError`,
    which names the shard file and the repair; shards of another domain found on opening
    are named all in one `RecordError`.
    """

    def __init__(self, data_dir: str | os.PathLike, split: str, decode_frames: bool = False):
        self.data_dir = str(data_dir)
        self.split = split
        self.decode_frames = decode_frames
        self._source = self._features = self._decoders = None
        folder = _read_folder(self.data_dir)
        if folder.broken:
            raise RecordError(str(folder.broken[0]))
        assert folder.meta is not None and folder.shard_lengths is not None  # none broken
        self.domain_hash: str = folder.meta[DOMAIN_HASH_KEY]
        lengths = folder.shard_lengths.get(split)
        if lengths is None and folder.meta["split_sizes"].get(split) != 0:
            raise RecordError(
                f"{self.data_dir}: no split {split!r}; splits are {sorted(folder.shard_lengths)}"
            )
        lengths = lengths or []  # an empty split (tfds cannot describe a split without files)
        self._shards = [
            (_final_path(self.data_dir, split, j, len(lengths)), c) for j, c in enumerate(lengths)
        ]
        self._len = sum(lengths)
        self._check_first_records()

    def _check_first_records(self) -> None:
        """Reads record 0 of every shard: a shard of another domain or schema is refused
        when the split opens, not when an epoch reaches it."""
        bad, start = [], 0
        for _, count in self._shards:
            if count:
                try:
                    self._read(start)
                except ShardError as e:
                    bad.append(e)
            start += count
        if len(bad) == 1:
            raise bad[0]
        if bad:
            raise RecordError(
                f"{self.data_dir}: {len(bad)} shards of split {self.split!r} cannot be used: "
                + "; ".join(f"{e.shard}: record {e.record} {e.why}" for e in bad)
                + "; to repair them, delete those shards and run the same build_shards command "
                "again with --resume, which rewrites missing shards"
            )

    def _src(self):
        if self._source is None and self._len > 0:
            tfds = _tfds()
            builder = tfds.builder_from_directory(self.data_dir)
            self._features = builder.info.features
            if not self.decode_frames:
                self._decoders = {k: _keep_jpeg_decoder() for k in FRAME_KEYS}
            self._source = builder.as_data_source(
                self.split, deserialize_method=tfds.decode.DeserializeMethod.RAW_BYTES
            )
        return self._source

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_source"] = state["_features"] = state["_decoders"] = None  # reopened
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        # Open now, in the unpickling thread: tfds's lazy imports, first touched from
        # several of grain's prefetch threads at once, can deadlock on an import lock.
        self._src()

    def __len__(self) -> int:
        return self._len

    def _shard_error(self, index: int, why: str) -> ShardError:
        """`why` record `index` cannot be used, naming its shard (the `parts/` file the
        finalized file links to) and the repair."""
        start = 0
        for final, count in self._shards:
            if index < start + count:
                part, record = _part_of(self.data_dir, final), index - start
                return ShardError(
                    f"{part}: record {record} (example {index} of split {self.split!r}) {why}; "
                    f"{repair_hint(self.data_dir, part)}",
                    part, record, why,
                )  # fmt: skip
            start += count
        raise IndexError(index)

    def _read(self, i: int) -> dict[str, Any]:
        src = self._src()
        try:
            raw = src[i]
        except (RuntimeError, OSError) as e:  # array_record's error names no file
            why = (
                f"cannot be read: the shard is truncated or corrupt ({type(e).__name__}: "
                f"{str(e) or 'no message'})"
            )
            raise self._shard_error(i, why) from e
        try:
            return _decode_record(self._features, self._decoders, raw, self.domain_hash)
        except _BadRecord as e:
            raise self._shard_error(i, e.why) from e

    def __getitem__(self, index):  # type: ignore[override]
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self._len))]
        i = int(index)
        if i < 0:
            i += self._len
        if not 0 <= i < self._len:
            raise IndexError(f"index {index} out of range for split {self.split!r} ({self._len})")
        ex = self._read(i)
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


@dataclasses.dataclass(frozen=True)
class BrokenShard:
    """A shard that cannot be read whole: its file, the first bad record, and why."""

    path: Path
    record: int
    why: str


def _check_shard(
    path: Path, expected: int | None, decode: Callable[[bytes], Any] | None
) -> tuple[int, BrokenShard | None]:
    """(records in the shard, the first problem): every record read, and decoded with
    `decode` (which raises `_BadRecord`) when given."""
    from array_record.python import array_record_module

    if not path.is_file():
        return 0, BrokenShard(path, 0, "the file is missing (or not a file)")
    try:
        reader = array_record_module.ArrayRecordReader(str(path))
    except (RuntimeError, OSError, ValueError) as e:
        return 0, BrokenShard(path, 0, f"cannot be opened: {_short(e)}")
    n = 0
    try:
        n = int(reader.num_records())
        want = n if expected is None else expected
        for j in range(want):
            try:
                got = reader.read([j]) if j < n else []
            except (RuntimeError, OSError, ValueError) as e:
                return n, BrokenShard(path, j, f"record {j} cannot be read: {_short(e)}")
            if len(got) != 1 or not got[0]:
                return n, BrokenShard(path, j, f"record {j} is missing ({n} of {want} readable)")
            if decode is not None:
                try:
                    decode(got[0])
                except _BadRecord as e:
                    return n, BrokenShard(path, j, f"record {j} {e.why}")
        if not reader.ok():
            return n, BrokenShard(path, n, "the reader reports a corrupt file")
        if n != want:
            return n, BrokenShard(path, min(n, want), f"holds {n} records, expected {want}")
    finally:
        with contextlib.suppress(RuntimeError):  # closing a corrupt file raises too
            reader.close()
    return n, None


@dataclasses.dataclass(frozen=True)
class FolderCheck:
    """What `check_folder` found: the shard files and records it read, and the problems."""

    shards: int
    records: int
    broken_files: list[BrokenFile]
    broken_shards: list[BrokenShard]


def check_folder(data_dir: str | os.PathLike) -> FolderCheck:
    """Checks a data directory whole: its metadata files (`check_metadata`), and every record
    of every shard, read and (when features.json and metadata.json are valid) parsed and
    compared with metadata.json's domain hash.

    The record counts to expect come from `dataset_info.json` and from the build's chunk
    summaries (`parts/<split>-<index>.json`). Both the shards under `parts/` and finalized
    files that are no link of one are read.
    """
    out = Path(data_dir)
    if not out.is_dir():
        raise RecordError(f"{out}: {'not a folder' if out.exists() else 'no such folder'}")
    folder = _read_folder(out)
    finals = [
        (_final_path(out, split, j, len(lengths)), c)
        for split, lengths in (folder.shard_lengths or {}).items()
        for j, c in enumerate(lengths)
    ]
    decode = None
    if folder.features is not None and folder.meta is not None:
        decoders = {k: _keep_jpeg_decoder() for k in FRAME_KEYS}
        want_hash, feats = folder.meta[DOMAIN_HASH_KEY], folder.features

        def decode(raw: bytes) -> Any:
            return _decode_record(feats, decoders, raw, want_hash)

    def same(a: Path, b: Path) -> bool:
        with contextlib.suppress(OSError):
            return os.path.samefile(a, b)
        return False

    checked: list[tuple[Path, int | None]] = []
    for shards in list_parts(out).values():
        for _, p in shards:
            count = next((c for f, c in finals if same(f, p)), None)
            with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
                count = len(json.loads(p.with_suffix(".json").read_text())["written"])
            checked.append((p, count))
    # finalized files that are no link of a part (copies, or missing)
    checked += [(f, c) for f, c in finals if not any(same(f, p) for p, _ in checked)]
    total, broken = 0, []
    for p, c in checked:
        n, problem = _check_shard(p, c, decode)
        total += n
        if problem is not None:
            broken.append(problem)
    return FolderCheck(len(checked), total, folder.broken, broken)


def open_split(data_dir: str | os.PathLike, split: str, decode_frames: bool = False) -> SplitSource:
    """Random-access reader of one split of a finalized data directory."""
    return SplitSource(data_dir, split, decode_frames=decode_frames)


def splits(data_dir: str | os.PathLike) -> dict[str, int]:
    """split -> number of examples of a finalized data directory."""
    return dict(read_metadata(data_dir).get("split_sizes", {}))
