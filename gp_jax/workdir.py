"""One run at a time in a workdir: an operating-system lock on ``WORKDIR/run.lock``.

Two runs writing into one workdir overwrite each other's checkpoints, ``metrics.jsonl`` and
report, or one removes the other's temporary checkpoint folder. :func:`lock` makes the
folder and takes an exclusive ``fcntl.flock`` on ``WORKDIR/run.lock``; the holder writes
its pid, host, start time and command into the file, which a refused run names. The kernel
drops the lock when the holder's process ends, however it ends (SIGKILL included), so a
stale file never blocks a resume; the file itself stays (removing it would let a run that
opened it just before lock a file no longer in the folder).

Several processes of one run (:mod:`gp_jax.train.distributed`) share one workdir on one
shared file system, and every process writes into it: the group takes one lock, held by
process 0 (the process that writes the logs and reports). An exclusive lock has one holder,
so a lock per process would make the group refuse itself, and a lock file per host would not
see a second run whose processes sit on other hosts. Process 0 tells the others whether it
got the lock (a broadcast), so the whole group refuses together, each process with the same
message. Across hosts the lock holds where the shared file system supports ``flock`` across
clients (NFS does; Lustre with ``-o flock``); where it has no locks at all a warning says the
run goes on unguarded.

The lock is reentrant within one thread of one process: an experiment holds its workdir for
the whole run and :func:`gp_jax.train.fit` takes it again on the same folder. Children forked
while it is held do not keep it (their copy of the file is closed), so a data-loading worker
that outlives its parent does not block the next run.

Usage::

    with workdir.lock("runs/mine"):    # WorkdirError: a file, unusable, or another run's
        ...
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import errno
import fcntl
import json
import os
import socket
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

__all__ = ["LOCK_FILE", "WorkdirError", "lock", "prepare"]

LOCK_FILE = "run.lock"
# errno of flock on a file system without locks: warn and go on unguarded
_NO_LOCKS = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL}
_COMMAND_CHARS = 200  # of the holder's command line, in a refusal


class WorkdirError(ValueError):
    """The workdir is a file, cannot be made or opened, or another run holds it."""


@dataclasses.dataclass
class _Hold:
    """This process's hold on one workdir."""

    file: TextIO | None  # the open, locked file; None in processes of a group other than 0
    thread: int  # the holding thread
    depth: int = 1  # nested holds


_held: dict[str, _Hold] = {}  # by the workdir's real path
_held_guard = threading.Lock()


def _close_in_child() -> None:
    # A forked child's copy of the lock file would keep the lock after the parent ends;
    # closing the copy leaves the parent's lock as it is (flock belongs to the open file).
    for hold in _held.values():
        if hold.file is not None:
            with contextlib.suppress(OSError):
                hold.file.close()
    _held.clear()


os.register_at_fork(after_in_child=_close_in_child)


def prepare(workdir: str | os.PathLike[str]) -> Path:
    """Makes the folder ``workdir`` (and its parents) and returns it.

    Raises:
      WorkdirError: ``workdir`` or a parent of it is a file (which is kept), or the folder
        cannot be made (no permission, a read-only file system).
    """
    path = Path(workdir)
    if path.exists() and not path.is_dir():
        what = "is a file, not a folder" if path.is_file() else "is not a folder"
        raise WorkdirError(f"workdir {path}: {what} (it is kept); give a folder's path")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise WorkdirError(
            f"workdir {path}: a parent of it is a file, not a folder; give another path"
        ) from None
    except OSError as e:
        raise WorkdirError(f"workdir {path}: cannot make the folder: {e.strerror}") from None
    return path


def _process() -> tuple[int, int]:
    """(this process's index, the process count) of the JAX process group."""
    jax = sys.modules.get("jax")  # a process that has not imported JAX is in no group
    if jax is None or not jax.distributed.is_initialized():
        return 0, 1
    return jax.process_index(), jax.process_count()


def _holder(path: Path) -> str:
    """The holder of the lock file ``path`` as a refusal names it."""
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        command = str(info.get("command", ""))
        if len(command) > _COMMAND_CHARS:
            command = command[:_COMMAND_CHARS] + " ..."
        return f"pid {info['pid']} on host {info['host']}, started {info['started']}" + (
            f": {command}" if command else ""
        )
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return f"its process is not named in {path}"  # being written, or not ours


def _busy(path: Path, by: str) -> WorkdirError:
    return WorkdirError(
        f"workdir {path.parent} is in use by another run ({by}); wait for it to end or stop "
        "it, or give another workdir"
    )


def _try_lock(path: Path) -> TextIO | None:
    """The open, locked file ``path``, its holder written in it; None when another process
    holds it. On a file system without locks: a warning line, and the file open unlocked.

    Raises:
      WorkdirError: the file cannot be opened (a folder of that name, no permission).
    """
    try:
        f = os.fdopen(os.open(path, os.O_RDWR | os.O_CREAT, 0o644), "r+", encoding="utf-8")
    except OSError as e:
        raise WorkdirError(f"{path}: cannot open the workdir's lock file: {e.strerror}") from None
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        return None
    except OSError as e:
        if e.errno not in _NO_LOCKS:
            f.close()
            raise
        print(
            f"warning: {path.parent}: its file system has no file locks; running without "
            "the workdir lock (a second run into it would overwrite this one's files)",
            file=sys.stderr,
        )
        return f
    info = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
    }
    f.truncate(0)
    f.write(json.dumps(info) + "\n")
    f.flush()
    return f


# What process 0 of a group tells the others (a broadcast int32).
_GOT, _BUSY, _FAILED = 1, 0, 2


def _broadcast(code: int) -> int:
    """Process 0's ``code`` in every process of the group (a collective: all call it)."""
    import numpy as np
    from jax.experimental import multihost_utils

    return int(multihost_utils.broadcast_one_to_all(np.int32(code)))


def _acquire(path: Path) -> TextIO | None:
    """Takes the lock file ``path`` for this process's group: the open file (process 0, or
    the only process) or None (another process of the group).

    Raises:
      WorkdirError: another run holds it, or process 0 could not open it.
    """
    index, count = _process()
    if count == 1:
        f = _try_lock(path)
        if f is None:
            raise _busy(path, _holder(path))
        return f
    f, failure = None, None
    if index == 0:
        try:
            f = _try_lock(path)
        except WorkdirError as e:
            failure = e
    code = _broadcast(_FAILED if failure else (_GOT if f is not None else _BUSY))
    if failure is not None:
        raise failure
    if code == _FAILED:
        raise WorkdirError(f"{path}: process 0 could not open the workdir's lock file")
    if code == _BUSY:
        raise _busy(path, _holder(path))  # the shared file, read alike by every process
    return f


@contextlib.contextmanager
def lock(workdir: str | os.PathLike[str]) -> Iterator[Path]:
    """Holds ``workdir`` (made by :func:`prepare`) for this run while the block runs; yields
    its path. Reentrant in the thread that holds it; in a JAX process group, every process
    calls it alike (module docstring).

    Raises:
      WorkdirError: ``workdir`` is a file or cannot be made, or another run (or another
        thread of this process) holds it; the message names the holder.
    """
    path = prepare(workdir)
    key = os.path.realpath(path)
    me = threading.get_ident()
    with _held_guard:
        hold = _held.get(key)
        if hold is not None:
            if hold.thread != me:
                raise _busy(path / LOCK_FILE, f"another thread of this process, pid {os.getpid()}")
            hold.depth += 1
    if hold is None:
        hold = _Hold(_acquire(path / LOCK_FILE), me)
        with _held_guard:
            _held[key] = hold
    try:
        yield path
    finally:
        with _held_guard:
            hold.depth -= 1
            if hold.depth == 0:
                _held.pop(key, None)
                if hold.file is not None:
                    hold.file.close()  # closing the file drops the lock
