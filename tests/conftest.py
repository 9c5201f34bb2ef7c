"""The test session: one XLA compilation cache and one XLA optimisation level shared by every
test and subprocess."""

from __future__ import annotations

import os
import shutil
import sys
import tempfile

import pytest
from shared_data import shared, twentybn_records

_CACHE_ENV = "JAX_COMPILATION_CACHE_DIR"
_made_cache: str | None = None
# LLVM at -O0: the tests' networks are tiny, so compiling them costs far more than running
# them (a tiny ResNet's init: 24 s to compile at the default level, 2.4 s at 0, on 2 cores).
# Not the legacy CPU fusion emitters (--xla_cpu_use_fusion_emitters=false) beside it, though
# faster to compile: with jaxlib 0.10.2 the two together compute wrong logits for one row of
# the original preset's eval batch (test_experiments_20bn_devices.py). Every test and
# subprocess of the session compiles alike, so runs they compare agree.
FAST_COMPILE = "--xla_backend_optimization_level=0"


def pytest_configure(config: pytest.Config) -> None:
    # The tests compile the same tiny networks again and again, in this process and in the
    # command-line runs they start (each a fresh process): compiling dominates the suite's
    # time on CPU. A cache that lives for this session only compiles each program once and
    # cannot hand a test a program of another version of the code.
    global _made_cache
    flags = os.environ.get("XLA_FLAGS", "").split()
    named = {f.split("=")[0] for f in flags}  # a caller's own setting of one stays
    flags += [f for f in FAST_COMPILE.split() if f.split("=")[0] not in named]
    os.environ["XLA_FLAGS"] = " ".join(flags)
    if os.environ.get(_CACHE_ENV):
        return  # the caller chose a cache
    _made_cache = tempfile.mkdtemp(prefix="gp_jax_test_xla_cache_")
    os.environ[_CACHE_ENV] = _made_cache
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
    if "jax" in sys.modules:  # imported before this hook: its config has read the environment
        import jax

        jax.config.update("jax_compilation_cache_dir", _made_cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def pytest_unconfigure(config: pytest.Config) -> None:
    if _made_cache is not None:
        shutil.rmtree(_made_cache, ignore_errors=True)


# The modules that take longest, in the order two workers should start them (each worker
# starts with two modules; the third here is short so the first worker's second module
# does not stack onto the longest one). Measured with --durations on 2 cores.
LONGEST_FIRST = (
    "test_experiments_20bn.py",
    "test_experiments_20bn_devices.py",
    "test_imports.py",
    "test_gridworld_experiment.py",
    "test_build_shards.py",
    "test_records_experiment.py",
    "test_checkpoint.py",
    "test_data_records.py",
    "test_train_fit.py",
    "test_infer.py",
    "test_model_dinov2.py",
    "test_closed_loop_predictor.py",
    "test_closed_loop.py",
)


def pytest_collection_modifyitems(
    session: pytest.Session, config: pytest.Config, items: list[pytest.Item]
) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep order


@pytest.fixture(scope="session")
def twentybn_data(tmp_path_factory: pytest.TempPathFactory):
    """The 20BN sample's records (`shared_data.twentybn_records`), once per run."""
    return shared(tmp_path_factory, "20bn", twentybn_records)
