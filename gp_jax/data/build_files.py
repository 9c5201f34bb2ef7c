"""The files a build keeps in its output folder, on a local disk or any Beam filesystem.

    <out>/parts/<split>-<index:05d>.array_record   a chunk's shard
    <out>/parts/<split>-<index:05d>.json           its summary, written after the shard
    <out>/build_config.json, build_report.json     the settings to resume with, the report
    <out>/dataset_info.json, features.json, metadata.json and the tfds-named shards

All of it goes through `gp_jax.data.storage`, so `out` may be a path or a URL (`gs://...`).
Shards are written to local scratch by array_record and then copied to the output.
"""

from __future__ import annotations

import json
import re
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from gp_jax.data import records, storage

_PART_RE = re.compile(r"^(?P<split>[A-Za-z0-9_]+)-(?P<index>\d{5,})\.array_record$")


def part_path(out: storage.PathLike, split: str, index: int) -> str:
    return storage.join(out, records.PARTS_DIR, records.part_path("", split, index).name)


def summary_path(out: storage.PathLike, split: str, index: int) -> str:
    return part_path(out, split, index)[: -len(".array_record")] + ".json"


def write_json(path: storage.PathLike, data: Any) -> None:
    storage.write_text(path, json.dumps(data, indent=1, sort_keys=True))


def read_json(path: storage.PathLike) -> Any:
    return json.loads(storage.read_text(path))


def list_parts(out: storage.PathLike) -> dict[str, dict[int, int]]:
    """The complete shards under `parts/`: split -> {index: size in bytes}."""
    found: dict[str, dict[int, int]] = {}
    for name, size in storage.list_files(storage.join(out, records.PARTS_DIR)).items():
        m = _PART_RE.match(name)
        if m:
            found.setdefault(m["split"], {})[int(m["index"])] = size
    return {s: dict(sorted(v.items())) for s, v in sorted(found.items())}


def done_summaries(out: storage.PathLike) -> set[str]:
    """Names of the chunk summaries under `parts/` (`train-00003.json`)."""
    return set(storage.list_files(storage.join(out, records.PARTS_DIR), "*.json"))


def write_shard(
    out: storage.PathLike,
    split: str,
    index: int,
    examples: Iterable[Mapping],
    feats: Any,
    domain_hash: str,
) -> None:
    """One shard (`records.write_shard`, every record stamped with `domain_hash`): written
    in place on a local disk, else to local scratch and copied."""
    if not storage.is_remote(out):
        records.write_shard(out, split, index, examples, feats, domain_hash=domain_hash)
        return
    with tempfile.TemporaryDirectory(prefix="gp_jax_shard_") as scratch:
        records.write_shard(scratch, split, index, examples, feats, domain_hash=domain_hash)
        storage.put_file(records.part_path(scratch, split, index), part_path(out, split, index))


def finalize(
    out: storage.PathLike,
    feats: Any,
    metadata: Mapping[str, Any],
    shard_counts: Mapping[str, Mapping[int, int]],
) -> dict[str, int]:
    """`records.finalize` for any output: on a URL the tfds files are made in local scratch
    and uploaded, the shards copied to their tfds names on the filesystem itself.

    `shard_counts`: split -> {shard index: examples} (from the chunk summaries; a URL's
    shards are not read back). Returns split -> number of examples.
    """
    if not storage.is_remote(out):
        return records.finalize(out, feats, metadata)
    tfds = records._tfds()
    parts = list_parts(out)
    old = [n for n in storage.list_files(out) if records._FINAL_RE.match(n)]
    storage.delete([storage.join(out, n) for n in old])
    split_infos, counts, final_names = [], {}, []
    for split, sizes in parts.items():
        if list(sizes) != list(range(len(sizes))):
            raise records.RecordError(
                f"{storage.join(out, records.PARTS_DIR)}: shards of split {split!r} are not "
                f"numbered 0..{len(sizes) - 1} (found {list(sizes)})"
            )
        nonempty = [i for i in sizes if shard_counts.get(split, {}).get(i, 0) > 0]
        for j, i in enumerate(nonempty):
            name = f"{records.DATASET_NAME}-{split}.array_record-{j:05d}-of-{len(nonempty):05d}"
            storage.copy(part_path(out, split, i), storage.join(out, name))
            final_names.append(name)
        lengths = [shard_counts[split][i] for i in nonempty]
        counts[split] = sum(lengths)
        if lengths:
            nbytes = sum(sizes[i] for i in nonempty)
            split_infos.append(
                tfds.core.SplitInfo(name=split, shard_lengths=lengths, num_bytes=nbytes)
            )
    if not split_infos:
        raise records.RecordError(f"{out}: every shard is empty; nothing to finalize")
    n, o, with_state = records.feature_sizes(feats)
    meta = records._jsonable(dict(metadata))
    for k, v in (("num_propositions", n), ("num_objects", o), ("with_state", with_state)):
        meta.setdefault(k, v)
    meta["split_sizes"] = counts
    with tempfile.TemporaryDirectory(prefix="gp_jax_meta_") as scratch:
        for name in final_names:  # tfds infers the file name pattern from their names
            (Path(scratch) / name).touch()
        tfds.folder_dataset.write_metadata(
            data_dir=scratch, features=feats, split_infos=split_infos, filename_template=None,
            check_data=False, description="gp_jax action-labelled keyframes",
            metadata=tfds.core.MetadataDict(meta),
        )  # fmt: skip
        for p in sorted(Path(scratch).iterdir()):
            if p.is_file() and p.name not in final_names:
                storage.put_file(p, storage.join(out, p.name))
    return counts
