"""A Beam FileSystem that keeps its files in this process's memory, under `memtest://`.

Like an object store it has no folders and makes a file visible only when its upload is
closed, and nothing under it is a local path: a build that touches the output with `open`
or `os` instead of `FileSystems` fails or writes elsewhere.
"""

from __future__ import annotations

import io
from collections.abc import Iterator

from apache_beam.io.filesystem import CompressionTypes, FileMetadata, FileSystem

FILES: dict[str, bytes] = {}


class _Upload(io.BytesIO):
    def __init__(self, path: str):
        super().__init__()
        self.path = path

    def close(self) -> None:
        if not self.closed:
            FILES[self.path] = self.getvalue()
        super().close()


class MemoryFileSystem(FileSystem):
    @classmethod
    def scheme(cls) -> str:
        return "memtest"

    def join(self, basepath: str, *paths: str) -> str:
        return "/".join([basepath.rstrip("/"), *paths])

    def split(self, path: str) -> tuple[str, str]:
        head, _, tail = path.rpartition("/")
        return head, tail

    def mkdirs(self, path: str) -> None:
        pass

    def has_dirs(self) -> bool:
        return False

    def _list(self, dir_or_prefix: str) -> Iterator[FileMetadata]:
        for path, data in sorted(FILES.items()):
            if path.startswith(dir_or_prefix):
                yield FileMetadata(path, len(data))

    def create(self, path, mime_type="application/octet-stream", compression_type=None):
        assert compression_type == CompressionTypes.UNCOMPRESSED, compression_type
        return _Upload(path)

    def open(self, path, mime_type="application/octet-stream", compression_type=None):
        return io.BytesIO(FILES[path])

    def copy(self, source_file_names, destination_file_names) -> None:
        for s, d in zip(source_file_names, destination_file_names, strict=True):
            FILES[d] = FILES[s]

    def rename(self, source_file_names, destination_file_names) -> None:
        for s, d in zip(source_file_names, destination_file_names, strict=True):
            FILES[d] = FILES.pop(s)

    def exists(self, path: str) -> bool:
        return path in FILES

    def size(self, path: str) -> int:
        return len(FILES[path])

    def last_updated(self, path: str) -> float:
        return 0.0

    def checksum(self, path: str) -> str:
        return str(hash(FILES[path]))

    def metadata(self, path: str) -> FileMetadata:
        return FileMetadata(path, len(FILES[path]))

    def delete(self, paths) -> None:
        for p in paths:
            del FILES[p]
