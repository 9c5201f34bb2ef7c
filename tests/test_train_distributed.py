"""The process group of a multi-process run, from the config and the cluster's environment,
and the survivors of a lost process (the two-process training run itself is in
test_experiments_20bn.py)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest

from gp_jax.train import distributed

CFG = distributed.config()


def test_one_process_unless_the_config_or_the_environment_says_more():
    assert distributed.resolve(CFG, {}) == distributed.ProcessGroup(1)
    assert distributed.resolve(CFG, {"SLURM_NTASKS": "1"}).num_processes == 1


def test_the_environment_fills_what_the_config_leaves_open():
    env = {
        "JAX_NUM_PROCESSES": "4",
        "JAX_PROCESS_ID": "3",
        "JAX_COORDINATOR_ADDRESS": "10.0.0.1:1234",
        "SLURM_NTASKS": "8",  # JAX_NUM_PROCESSES is read first
    }
    assert distributed.resolve(CFG, env) == distributed.ProcessGroup(4, "10.0.0.1:1234", 3)
    # a SLURM job: the count from SLURM, id and address left to jax's cluster detection
    assert distributed.resolve(CFG, {"SLURM_NTASKS": "8"}) == distributed.ProcessGroup(8)
    given = {"coordinator_address": "h:1", "num_processes": 2, "process_id": 1}
    assert distributed.resolve(given, env) == distributed.ProcessGroup(2, "h:1", 1)


def test_bad_values_name_their_source():
    with pytest.raises(ValueError, match=r"\$JAX_NUM_PROCESSES: expected an integer, got 'two'"):
        distributed.resolve(CFG, {"JAX_NUM_PROCESSES": "two"})
    with pytest.raises(ValueError, match="process id 2 is out of range for 2 processes"):
        distributed.resolve({"num_processes": 2, "process_id": 2}, {})
    with pytest.raises(ValueError, match=r"\$SLURM_NTASKS: expected >= 1, got -1"):
        distributed.resolve(CFG, {"SLURM_NTASKS": "-1"})


# -- a lost process: the survivor's exit ----------------------------------------------------


def kill_after_first_checkpoint(
    procs: list[subprocess.Popen], work: Path, victim: int, timeout: float = 500
) -> tuple[float, str, int]:
    """SIGKILLs process ``victim`` once a checkpoint is complete; returns the survivor's
    seconds from the kill to its exit, its output and its exit status."""
    deadline = time.monotonic() + timeout
    while distributed.last_complete_step(work / "checkpoints") < 1:
        assert all(p.poll() is None for p in procs), [p.communicate()[0][-3000:] for p in procs]
        assert time.monotonic() < deadline, "no checkpoint in time"
        time.sleep(0.2)
    procs[victim].send_signal(signal.SIGKILL)
    t0 = time.monotonic()
    survivor = procs[1 - victim]
    out, _ = survivor.communicate(timeout=120)
    seconds = time.monotonic() - t0
    procs[victim].communicate()
    return seconds, out, survivor.returncode


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    from test_experiments_20bn import make_records

    return make_records(tmp_path_factory.mktemp("20bn"))


def test_a_lost_process_ends_its_peer_at_once_with_one_clear_message(data_dir, tmp_path):
    work = tmp_path / "run"
    from test_experiments_20bn import start_two_processes

    procs = start_two_processes(data_dir, work, "--config.num_epochs=100")
    try:
        seconds, out, rc = kill_after_first_checkpoint(procs, work, victim=1)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    step = distributed.last_complete_step(work / "checkpoints")
    assert rc == distributed.LOST_PEER_EXIT, out[-3000:]
    assert seconds < 30, (seconds, out[-3000:])
    lines = [x for x in out.splitlines() if x.startswith("error: ")]
    assert len(lines) == 1, out[-3000:]
    assert lines[0].startswith("error: process 0 of 2: process 1 was lost")
    assert f"Last complete checkpoint: step {step} in {work / 'checkpoints'}" in lines[0]
    assert "Rerunning the same command on every process resumes from it" in lines[0]
    assert "Traceback" not in out, out[-3000:]
