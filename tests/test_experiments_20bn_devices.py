"""The 20BN smoke run under the original preset, on one device (in this process), on two
(forced host) devices and as two processes (jax's multi-process runtime), the last two
through the command line: sharded == unsharded, two processes == one process on two
devices, their checkpoint resumed in one process, the survivor's exit when one of the two
processes is killed, and the original preset's report and comparison. Apart from
tests/test_experiments_20bn.py so that two test workers run the two halves side by side;
the records are shared (tests/shared_data.py)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_experiments_20bn import (
    ORIGINAL_SMALL,
    REPO,
    _epoch_rows,
    _labelled_entries,
    _restore,
    _restore_params,
    _run,
    run_config,
    small_config,
)

from gp_jax.envs.twentybn import report as tb_report
from gp_jax.train import distributed


@pytest.fixture(scope="module")
def data_dir(twentybn_data) -> Path:
    return twentybn_data


def _start_sharded(data_dir: Path, work: Path) -> subprocess.Popen:
    """``python -m experiments.20bn_wce`` of the original preset's smoke run (BUILD.md's
    command) on 2 (forced host) devices, started in the background."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    env["JAX_PLATFORMS"] = "cpu"
    # the deprecated spelling of --config.data_dir, still accepted (with a warning)
    args = ["--data-dir", str(data_dir), "--workdir", str(work), *ORIGINAL_SMALL]
    return subprocess.Popen(
        [sys.executable, "-m", "experiments.20bn_wce", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


@pytest.fixture(scope="module", autouse=True)
def sharded_run(data_dir, tmp_path_factory):
    """The original preset's smoke run on 2 (forced host) devices, in a subprocess started
    first so that it uses the core the in-process runs leave idle; yields (workdir, Popen)."""
    work = tmp_path_factory.mktemp("sharded")
    proc = _start_sharded(data_dir, work)
    yield work, proc
    if proc.poll() is None:
        proc.kill()
    proc.communicate()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_two_processes(data_dir: Path, work: Path, *extra: str) -> list[subprocess.Popen]:
    """The original preset's smoke run as two processes with one CPU device each (a
    coordinator on 127.0.0.1) with ``extra`` flags, started in the background."""
    env = dict(os.environ)
    # one CPU device each: no forced host device count (the session's other flags stay)
    env["XLA_FLAGS"] = " ".join(
        f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f
    )
    env["JAX_PLATFORMS"] = "cpu"
    group = ["--config.distributed.num_processes=2",
             f"--config.distributed.coordinator_address=127.0.0.1:{_free_port()}"]  # fmt: skip
    args = ["--workdir", str(work), *ORIGINAL_SMALL, f"--config.data_dir={data_dir}", *extra]
    return [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "experiments.20bn_wce",
                *args,
                *group,
                f"--config.distributed.process_id={i}",
            ],
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )  # fmt: skip
        for i in range(2)
    ]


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
def two_process_run(data_dir, tmp_path_factory):
    """The sharded run again as two processes with one CPU device each (jax's multi-process
    runtime, a coordinator on 127.0.0.1), process 1 killed once the epoch 1 checkpoint is
    complete; returns (workdir, the survivor's seconds from the kill to its exit, its
    output, its exit status). Started when its test starts, not with the module:
    overlapping the in-process runs on 2 cores gains nothing and slows the fixtures that
    time out."""
    work = tmp_path_factory.mktemp("two_processes")
    procs = start_two_processes(data_dir, work, "--config.num_epochs=100")
    try:
        seconds, out, rc = kill_after_first_checkpoint(procs, work, victim=1)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    return work, seconds, out, rc


@pytest.fixture(scope="module")
def sharded(sharded_run) -> Path:
    """The sharded run, finished; started with the deprecated --data-dir: it ran, and said
    what to write instead."""
    work, proc = sharded_run
    output, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, output[-3000:]
    assert "--data-dir is deprecated" in output
    return work


@pytest.fixture(scope="module")
def original(data_dir, tmp_path_factory) -> Path:
    """The smoke run of the original preset (``:original,quick``), two epochs, one device, in
    this process (the resume below reuses its compiled steps)."""
    work = tmp_path_factory.mktemp("single")
    assert _run("wce", data_dir, work, preset="original") == 0
    return work


# ---------------------------------------------------------------------------------------


def test_original_smoke_run_states_its_setup_and_scores_absent_objects(original, data_dir):
    report = (original / "report.md").read_text()
    head = report.split("\nRecords ")[0]
    for line in (
        "- preset: original",
        "- absent objects: score",
        "- backbone BatchNorm: adapted",
        "- training frames: skewed",
        "- loss reduction: sum",
        "- evaluation frames: first",
    ):
        assert line + "\n" in head, line
    # Table I counts every labelled entry under "score" (the paper preset's "mask" counts
    # those of boxed objects only: tests/test_experiments_20bn.py)
    total, boxed = _labelled_entries(data_dir, "test")
    got = json.loads((original / "results.json").read_text())["test"]["metrics"]["Overall"]
    assert got["count"] == total and total > boxed
    assert "of every combination, those with an object without a box" in report


def test_compare_shows_the_original_presets_differences(original, data_dir, tmp_path):
    """Beside the paper preset's config (its results are the original run's, edited): the
    setup rows name every choice the presets differ in."""
    import shutil

    paper = tmp_path / "paper"
    shutil.copytree(original, paper, ignore=shutil.ignore_patterns("checkpoints", "predict"))
    r = json.loads((paper / "results.json").read_text())
    r["config"] = json.loads(run_config(small_config("wce"), data_dir).to_json())
    (paper / "results.json").write_text(json.dumps(r))
    text = tb_report.compare([paper, original], tmp_path / "cmp")
    for row in (
        "| preset (differs) | paper | original |",
        "| absent objects (differs) | mask | score |",
        "| backbone BatchNorm (differs) | frozen | adapted |",
        "| training frames (differs) | uniform | skewed |",
        "| loss reduction (differs) | mean | sum |",
        "| evaluation frames | first | first |",
    ):
        assert row in text, row
    assert (
        "**The runs differ in: preset, absent objects, backbone BatchNorm, training frames, "
        "loss reduction.**" in text
    )


def test_an_examples_eval_logits_do_not_depend_on_the_examples_batched_beside_it():
    """The original preset's network (fresh weights, random pixels) in the eval step on a
    last batch like val's (two examples, two padding rows): each real row gets the logits it
    gets alone, as one device's share of a sharded batch does, so the sharded run's val loss
    can equal the single-device run's (below). XLA's CPU backend of jaxlib 0.10.2 at LLVM
    level 0 with the legacy fusion emitters gives row 0 here logits up to 1.5 away from its
    own (tests/conftest.py leaves those emitters out); every other row, compile setting
    and batch size agrees with a float64 forward pass within 1e-6."""
    import jax

    from gp_jax import train
    from gp_jax.envs import twentybn
    from gp_jax.pddl.combos import Layout

    layout = Layout.from_pddl(twentybn.load_pddl())
    counts = np.full((2, layout.num_predicates), 5)  # [2, P] training label counts
    run = train.setup(small_config("wce", preset="original"), layout, 1, label_counts=counts)
    # [B, 2, O, 4] x1 y1 x2 y2: the float32 boxes of the sample's val videos to the last
    # digit (their last bits decided whether the miscompiled program went wrong), absent
    # objects and the padding rows as zeros
    boxes = np.zeros((4, 2, 4, 4), np.float32)
    boxes[0, 0, :2] = [[0.0, 0.0, 9.92, 4.874], [2.96, 2.714, 11.12, 10.874]]
    boxes[0, 1, 1:] = [[2.96, 32.16, 11.12, 40.320004], [6.8800006, 25.920002, 25.12, 40.320004],
                       [20.880001, 0.0, 29.039999, 5.1419997]]  # fmt: skip
    boxes[1, 0, :3] = [[3.0540001, 12.174, 13.614, 21.774], [6.6540003, 19.614, 14.814, 27.774],
                       [13.92, 25.920002, 32.0, 40.320004]]  # fmt: skip
    boxes[1, 1, :3] = [[5.992, 4.0880003, 16.552, 13.688001], [18.960001, 29.039999, 27.12, 37.2],
                       [13.92, 25.920002, 32.0, 40.320004]]  # fmt: skip
    images = np.random.default_rng(0).integers(0, 256, (4, 2, 48, 48, 3), dtype=np.uint8)
    batch = {
        "images": images,  # [B, 2, H, W, 3]
        "boxes": boxes,
        "present": boxes[..., 2] > 0,  # [B, 2, O]
        "labels": np.zeros((4, 2, 2, len(layout.propositions)), bool),  # [B, 2, 2, N]
        "mask": np.asarray([1, 1, 0, 0], np.float32),
    }
    state = run.init_state(jax.random.PRNGKey(0), batch)
    eval_step = run.steps().eval_step
    together = np.asarray(eval_step(state, batch)["logits"])  # [B, 2, N]
    for i in range(2):
        alone = np.asarray(eval_step(state, {k: v[i : i + 1] for k, v in batch.items()})["logits"])
        np.testing.assert_allclose(together[i], alone[0], atol=1e-5, err_msg=f"row {i}")


def test_sharded_run_equals_the_single_device_run(original, sharded):
    """Under the original preset: the adapted backbone's batch statistics span both devices."""
    single = original
    results = json.loads((sharded / "results.json").read_text())
    assert results["timing"]["devices"] == 2
    a, b = _restore_params(single), _restore_params(sharded)
    import jax

    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-4, atol=1e-5)
    for x, y in zip(_epoch_rows(single), _epoch_rows(sharded), strict=True):
        assert (x["split"], x["step"]) == (y["split"], y["step"])
        assert x["loss"] == pytest.approx(y["loss"], rel=1e-4)
    ta = json.loads((single / "results.json").read_text())["test"]
    assert results["test"]["loss"] == pytest.approx(ta["loss"], rel=1e-4)
    assert results["test"]["num_examples"] == ta["num_examples"]


def test_two_processes_train_like_one_process_on_two_devices_and_resume_in_one(
    sharded, two_process_run, original, data_dir, tmp_path
):
    """Under the original preset: two processes (one device each) give the parameters of one
    process with two devices after epoch 1 (the same global batches, the same SPMD program,
    the adapted BatchNorm's statistics over both; only the all-reduce differs), process 0
    alone writes the logs, and their checkpoint resumes in one process on one device to the
    run that was never split."""
    import shutil

    import jax

    work = two_process_run[0]
    meta = _restore(work, 1).metadata
    assert (meta["num_processes"], meta["num_devices"]) == (2, 2)
    a, b = _restore_params(sharded, 1), _restore_params(work, 1)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        # rtol 1e-5 of each tensor's scale: the all-reduce sums in another order across
        # processes, and the summed loss and adapted BatchNorm carry that to ~1e-8 in every
        # entry, which elementwise is 2e-5 of a bias entry at 5e-4 (measured)
        x, y = np.asarray(x), np.asarray(y)
        np.testing.assert_allclose(y, x, rtol=1e-5, atol=1e-5 * float(np.abs(x).max()))
    # one writer: the log has each record of epoch 1 once, as the one-process run's
    rows = [r for r in _epoch_rows(work) if r["epoch"] == 1]
    want = [r for r in _epoch_rows(sharded) if r["epoch"] == 1]
    assert [(r["split"], r["step"]) for r in rows] == [(r["split"], r["step"]) for r in want]
    for x, y in zip(rows, want, strict=True):
        assert x["loss"] == pytest.approx(y["loss"], rel=1e-5)
    assert len(list((work / "tensorboard").iterdir())) == 1

    # epoch 2 in one process on one device, from the checkpoint the two processes saved
    resumed = tmp_path / "resumed"
    shutil.copytree(work, resumed)
    for later in (resumed / "checkpoints").iterdir():  # the survivor may have begun more
        head = later.name.split(".")[0]
        if head.isdigit() and int(head) > 1:
            shutil.rmtree(later)
    assert _run("wce", data_dir, resumed, "--config.num_epochs=2", preset="original") == 0
    a, b = _restore_params(original), _restore_params(resumed)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        # 1 device vs 2 in epoch 1: the tolerance of test_sharded_run_equals_the_single_device_run
        np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-4, atol=1e-5)
    assert [(r["split"], r["epoch"]) for r in _epoch_rows(resumed)] == [
        (r["split"], r["epoch"]) for r in _epoch_rows(original)
    ]
    final = json.loads((resumed / "results.json").read_text())["test"]
    single_test = json.loads((original / "results.json").read_text())["test"]
    assert final["loss"] == pytest.approx(single_test["loss"], rel=1e-4)
    assert final["num_examples"] == single_test["num_examples"]


def test_a_lost_process_ends_its_peer_at_once_with_one_clear_message(two_process_run):
    """Process 1 of the two-process run was SIGKILLed after its first checkpoint: process 0
    exits within seconds, with one error line that names the checkpoint to resume from."""
    work, seconds, out, rc = two_process_run
    step = distributed.last_complete_step(work / "checkpoints")
    assert rc == distributed.LOST_PEER_EXIT, out[-3000:]
    assert seconds < 30, (seconds, out[-3000:])
    lines = [x for x in out.splitlines() if x.startswith("error: ")]
    assert len(lines) == 1, out[-3000:]
    assert lines[0].startswith("error: process 0 of 2: process 1 was lost")
    assert f"Last complete checkpoint: step {step} in {work / 'checkpoints'}" in lines[0]
    assert "Rerunning the same command on every process resumes from it" in lines[0]
    assert "Traceback" not in out, out[-3000:]
