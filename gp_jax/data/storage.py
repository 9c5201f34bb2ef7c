"""The build's output folder: a local path, or a URL on any Apache Beam filesystem.

A plain path (`/data/records`) is read and written with the operating system: files are
written to a temporary name and renamed, so a file that exists is complete. A URL with a
scheme (`gs://bucket/records`, `s3://...`, `hdfs://...`, or any scheme a registered
`apache_beam.io.filesystem.FileSystem` subclass serves) goes through
`apache_beam.io.filesystems.FileSystems` (`pip install -e '.[beam]'`, plus the scheme's own
extra, e.g. `apache-beam[gcp]`). Object stores make an object visible only when its upload
is closed, so a file there that exists is complete too.

Shards are always written to local scratch first (array_record writes local files) and then
copied with `put_file`; training reads local or mounted folders (BUILD.md).
"""

from __future__ import annotations

import fnmatch
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

PathLike = str | os.PathLike


def is_remote(path: PathLike) -> bool:
    """True for a URL with a scheme (`gs://...`): the path goes through Beam's filesystems."""
    return "://" in str(path)


def _fs() -> Any:  # apache_beam.io.filesystems.FileSystems
    try:
        from apache_beam.io.filesystems import FileSystems
    except ImportError as e:
        raise ImportError(
            f"an output URL needs Apache Beam's filesystems: pip install -e '.[beam]' ({e})"
        ) from e
    return FileSystems


def _uncompressed() -> Any:
    from apache_beam.io.filesystem import CompressionTypes

    return CompressionTypes.UNCOMPRESSED


def join(base: PathLike, *parts: str) -> str:
    """`base/part/...` as a string (a URL keeps its `scheme://`)."""
    if is_remote(base):
        return "/".join([str(base).rstrip("/"), *parts])
    return str(Path(base, *parts))


def exists(path: PathLike) -> bool:
    return _fs().exists(str(path)) if is_remote(path) else Path(path).exists()


def read_bytes(path: PathLike) -> bytes:
    if not is_remote(path):
        return Path(path).read_bytes()
    with _fs().open(str(path), compression_type=_uncompressed()) as f:
        return f.read()


def read_text(path: PathLike) -> str:
    return read_bytes(path).decode()


def write_bytes(path: PathLike, data: bytes) -> None:
    """Writes a whole file; it appears complete or not at all."""
    if is_remote(path):
        with _fs().create(str(path), compression_type=_uncompressed()) as f:
            f.write(data)
        return
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + f".{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, p)


def write_text(path: PathLike, text: str) -> None:
    write_bytes(path, text.encode())


def put_file(local: PathLike, path: PathLike) -> None:
    """Copies a finished local file to `path` (same guarantee as `write_bytes`)."""
    if not is_remote(path):
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(p.name + f".{os.getpid()}.tmp")
        shutil.copyfile(local, tmp)
        os.replace(tmp, p)
        return
    with open(local, "rb") as src, _fs().create(str(path), compression_type=_uncompressed()) as f:
        shutil.copyfileobj(src, f, length=8 << 20)


def copy(src: PathLike, dst: PathLike) -> None:
    """Copies a file within one filesystem (server-side on object stores)."""
    if is_remote(src):
        _fs().copy([str(src)], [str(dst)])
    else:
        shutil.copyfile(src, dst)


def list_files(folder: PathLike, pattern: str = "*") -> dict[str, int]:
    """File name -> size in bytes of the files directly in `folder` matching `pattern`."""
    if not is_remote(folder):
        d = Path(folder)
        if not d.is_dir():
            return {}
        return {
            p.name: p.stat().st_size
            for p in d.iterdir()
            if p.is_file() and fnmatch.fnmatchcase(p.name, pattern)
        }
    base = str(folder).rstrip("/") + "/"
    (result,) = _fs().match([base + pattern])
    found = {}
    for m in result.metadata_list:
        name = m.path[len(base) :]
        if "/" not in name:
            found[name] = int(m.size_in_bytes)
    return found


def delete(paths: Sequence[PathLike]) -> None:
    """Deletes files that exist (missing ones are not an error)."""
    if not paths:
        return
    if is_remote(paths[0]):
        there = [str(p) for p in paths if _fs().exists(str(p))]
        if there:
            _fs().delete(there)
        return
    for p in paths:
        Path(p).unlink(missing_ok=True)
