"""Tests of gp_jax.workdir: one run at a time in a workdir (no JAX: the holders are small
Python processes)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from gp_jax import workdir

REPO = Path(__file__).resolve().parents[1]

# Holds the workdir argv[1] until its stdin closes; with argv[2] == "fork", forks a child
# that sleeps on (a data worker outliving its parent), prints its pid and ends.
_HOLDER = """
import os, sys, time
from gp_jax import workdir
with workdir.lock(sys.argv[1]):
    if sys.argv[2:] == ["fork"]:
        child = os.fork()
        if child == 0:
            quiet = os.open(os.devnull, os.O_RDWR)
            os.dup2(quiet, 0)
            os.dup2(quiet, 1)
            time.sleep(60)
            os._exit(0)
        print("forked", child, flush=True)
        os._exit(0)
    print("held", flush=True)
    sys.stdin.read()
"""


def hold(path: Path, *extra: str) -> tuple[subprocess.Popen, list[str]]:
    """A process holding ``path``, started and holding when this returns, and what it said."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(path), *extra],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    said = proc.stdout.readline().split()
    assert said[:1] in (["held"], ["forked"]), said
    return proc, said


def test_a_second_run_into_a_held_workdir_is_refused_naming_the_holder(tmp_path):
    proc, _ = hold(tmp_path / "run")
    try:
        with pytest.raises(workdir.WorkdirError) as e, workdir.lock(tmp_path / "run"):
            pass
        message = str(e.value)
        assert f"workdir {tmp_path / 'run'} is in use by another run" in message
        assert f"pid {proc.pid} on host {socket.gethostname()}, started " in message
        assert "\n" not in message
    finally:
        proc.communicate("")
    assert proc.returncode == 0


def test_a_killed_runs_lock_does_not_block_the_next_run(tmp_path):
    proc, _ = hold(tmp_path)
    proc.send_signal(signal.SIGKILL)  # no cleanup runs: the lock file stays
    proc.communicate()
    assert (tmp_path / workdir.LOCK_FILE).is_file()
    with workdir.lock(tmp_path):
        holder = json.loads((tmp_path / workdir.LOCK_FILE).read_text())
        assert holder["pid"] == os.getpid()


def test_a_child_forked_by_the_holder_does_not_keep_the_lock(tmp_path):
    proc, said = hold(tmp_path, "fork")
    child = int(said[1])
    try:
        proc.communicate()
        os.kill(child, 0)  # the child lives on
        with workdir.lock(tmp_path):
            pass
    finally:
        os.kill(child, signal.SIGKILL)


def test_the_lock_is_reentrant_in_its_thread_only(tmp_path):
    errors = []

    def other_thread():
        try:
            with workdir.lock(tmp_path):
                pass
        except workdir.WorkdirError as e:
            errors.append(str(e))

    with workdir.lock(tmp_path), workdir.lock(tmp_path / "."):
        thread = threading.Thread(target=other_thread)
        thread.start()
        thread.join()
    assert len(errors) == 1 and f"another thread of this process, pid {os.getpid()}" in errors[0]
    with workdir.lock(tmp_path):  # released by the outer block
        pass


def test_a_workdir_that_is_a_file_is_refused_and_kept(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("mine")
    with pytest.raises(workdir.WorkdirError, match=r"notes.txt: is a file, not a folder"):
        workdir.prepare(path)
    with pytest.raises(workdir.WorkdirError, match=r"a parent of it is a file"):
        workdir.prepare(path / "run")
    assert path.read_text() == "mine"


def test_in_a_process_group_process_0_alone_takes_the_lock(tmp_path, monkeypatch):
    """Another process of the group does not contend for the file (its process 0 holds it
    for all); told that process 0 found it held, it refuses with the holder's name."""
    proc, _ = hold(tmp_path)  # in the part of process 0 of this run
    try:
        monkeypatch.setattr(workdir, "_process", lambda: (1, 2))
        monkeypatch.setattr(workdir, "_broadcast", lambda code: workdir._GOT)
        with workdir.lock(tmp_path):
            pass
        monkeypatch.setattr(workdir, "_broadcast", lambda code: workdir._BUSY)
        with (
            pytest.raises(workdir.WorkdirError, match=f"pid {proc.pid} on host"),
            workdir.lock(tmp_path),
        ):
            pass
    finally:
        proc.communicate("")


def test_gridworld_and_the_closed_loop_refuse_a_file_workdir_before_their_work(tmp_path):
    """Refused at once (no data generated, no episodes run), the file kept."""
    from configs import closed_loop, gridworld
    from gp_jax.closed_loop.experiment import ClosedLoopExperiment
    from gp_jax.envs.gridworld.experiment import GridworldExperiment

    path = tmp_path / "results"
    path.write_text("mine")
    with pytest.raises(workdir.WorkdirError, match="results: is a file"):
        GridworldExperiment().run(gridworld.get_config(), path)
    config = closed_loop.get_config()
    config.perceiver, config.progress = "true", False
    with pytest.raises(workdir.WorkdirError, match="results: is a file"):
        ClosedLoopExperiment().run(config, path)
    assert path.read_text() == "mine" and sorted(os.listdir(tmp_path)) == ["results"]
