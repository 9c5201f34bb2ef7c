"""Generated data sets built once per test run, however many pytest-xdist workers ask for
them: the first to ask builds under a file lock, the others wait for it and reuse it."""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest


def shared(
    tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], Path]
) -> Path:
    """``build(root)``'s result, built once per run under a folder of the run's temporary
    root (the workers' roots share their parent)."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent
    target, done = root / f"shared-{name}", root / f"shared-{name}.done"
    with open(root / f"shared-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not done.is_file():
            shutil.rmtree(target, ignore_errors=True)
            target.mkdir()
            done.write_text(str(build(target)))
        return Path(done.read_text())


def twentybn_records(root: Path) -> Path:
    """make_sample -> build_shards: 20 videos of the 20BN domain, 12 train, 2 val, 4 test."""
    from gp_jax.data import build as bd
    from gp_jax.envs import twentybn
    from gp_jax.envs.twentybn import sample as smp
    from gp_jax.envs.twentybn import source, ssv2

    sample, out = root / "sample", root / "records"
    smp.make_sample(sample, videos=20, seed=1, seconds=1.0, width=160)
    domain = twentybn.build_domain()
    listing = source.ssv2_listing(
        ssv2.resolve_labels_dir(sample), ssv2.resolve_videos_dir(sample), [sample / "boxes"], domain
    )
    bd.build(listing, out, domain, bd.BuildConfig(frames_per_phase=2), progress=False)
    return out
