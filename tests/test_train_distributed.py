"""The process group of a multi-process run, from the config and the cluster's environment
(the two-process training run, and its survivor's exit when the other process is killed,
are in test_experiments_20bn.py)."""

from __future__ import annotations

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
