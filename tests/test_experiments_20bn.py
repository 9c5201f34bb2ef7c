"""The 20BN experiments: missing data, the config files and their overrides, the smoke run
(train -> report -> predict figures), resume after an interruption, sharded == unsharded
and two processes == one (through the command line), and the comparison of runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from absl import flags
from ml_collections import config_flags

from gp_jax import configs
from gp_jax.data import build as bd
from gp_jax.data import ssv2
from gp_jax.data import ssv2_sample as smp
from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import experiment as tb
from gp_jax.envs.twentybn import report as tb_report

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# The CI version of the BUILD.md smoke run: tiny model, 48 px frames, batches of 4.
SMALL = [
    "--quick",
    "--no-progress",
    "--config.batch_size=4",
    "--config.input.height=48",
    "--config.input.width=48",
    "--config.input.target_height=48",
    "--config.log_every_steps=1",
]


def parse_config(loss: str, *args: str):
    """The config of ``python -m experiments.20bn_{loss} ARGS`` (config flags only)."""
    values = flags.FlagValues()
    argv = ["prog", *args]
    path = str(REPO / "configs" / f"20bn_{loss}.py")
    config_flags.DEFINE_config_file("config", path, flag_values=values, sys_argv=argv)
    values(argv)
    return configs.check(values.config)


def small_config(loss: str, *overrides: str):
    """SMALL's config, plus ``--config.KEY=VALUE`` overrides."""
    config = parse_config(
        loss, f"--config={REPO / 'configs' / f'20bn_{loss}.py'}:quick",
        *(a for a in SMALL if a.startswith("--config.")), *overrides,
    )  # fmt: skip
    config.progress = False
    return config


def _assert_png(path: Path) -> None:
    from PIL import Image

    assert path.is_file(), path
    assert path.read_bytes()[:8] == PNG_MAGIC
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size[0] > 100 and im.size[1] > 100


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    """make_sample -> build_shards: 20 videos, 12 train, 2 val, 4 test."""
    root = tmp_path_factory.mktemp("20bn")
    sample, out = root / "sample", root / "records"
    smp.make_sample(sample, videos=20, seed=1, seconds=1.0, width=160)
    bd.build(
        ssv2.resolve_labels_dir(sample),
        ssv2.resolve_videos_dir(sample),
        [sample / "boxes"],
        out,
        domain=twentybn.build_domain(),
        config=bd.BuildConfig(frames_per_phase=2),
        progress=False,
    )
    return out


@pytest.fixture(scope="module", autouse=True)
def sharded_run(data_dir, tmp_path_factory):
    """The 1-epoch run on 2 (forced host) devices, in a subprocess started first so that its
    compiles overlap the in-process runs; yields (workdir, Popen)."""
    work = tmp_path_factory.mktemp("sharded")
    env = dict(os.environ)
    env["XLA_FLAGS"] = env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    env["JAX_PLATFORMS"] = "cpu"
    args = ["--data-dir", str(data_dir), "--workdir", str(work), *SMALL, "--config.num_epochs=1"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiments.20bn_wce", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    yield work, proc
    if proc.poll() is None:
        proc.kill()
    proc.communicate()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def two_process_run(data_dir, tmp_path_factory):
    """The sharded run again as two processes with one CPU device each (jax's multi-process
    runtime, a coordinator on 127.0.0.1); yields (workdir, [Popen]). Started when its test
    starts, not with the module: overlapping the in-process runs on 2 cores gains nothing and
    slows the fixtures that time out."""
    work = tmp_path_factory.mktemp("two_processes")
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAX_PLATFORMS"] = "cpu"
    group = ["--config.distributed.num_processes=2",
             f"--config.distributed.coordinator_address=127.0.0.1:{_free_port()}"]  # fmt: skip
    args = ["--data-dir", str(data_dir), "--workdir", str(work), *SMALL, "--config.num_epochs=1"]
    procs = [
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
    yield work, procs
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def _run(loss: str, data_dir: Path, workdir: Path, *overrides: str, mode: str = "train") -> int:
    return tb.run(small_config(loss, *overrides), data_dir, workdir, mode)


@pytest.fixture(scope="module")
def smoke(data_dir, tmp_path_factory) -> Path:
    """Two epochs in one go, then --mode=predict: the reference run."""
    work = tmp_path_factory.mktemp("wce")
    assert _run("wce", data_dir, work, "--config.num_epochs=2") == 0
    assert _run("wce", data_dir, work, "--config.predict.count=2", mode="predict") == 0
    return work


@pytest.fixture(scope="module")
def one_epoch(data_dir, tmp_path_factory) -> Path:
    """The same run stopped after its first epoch (an interruption), on one device."""
    work = tmp_path_factory.mktemp("one_epoch")
    assert _run("wce", data_dir, work, "--config.num_epochs=1") == 0
    return work


def _restore_params(workdir: Path, step: int | None = None):
    from gp_jax.infer import Predictor

    return Predictor.restore(workdir / "checkpoints", step).variables


def _epoch_rows(workdir: Path) -> list[dict]:
    rows = [json.loads(line) for line in (workdir / "metrics.jsonl").read_text().splitlines()]
    return [r for r in rows if r["kind"] == "epoch"]


# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("missing", ["absent", "empty"])
def test_missing_records_stop_with_build_instructions(tmp_path, capsys, missing):
    data = tmp_path / "data"
    if missing == "empty":
        data.mkdir()
    work = tmp_path / "work"
    rc = tb.run(tb.quick(tb.get_config("wce")), data, work)
    err = capsys.readouterr().err
    assert rc == 2
    assert f"no 20BN records at {data}" in err
    assert "python -m data_prep.build_shards --ssv2" in err
    assert "python -m data_prep.make_sample --out" in err
    assert not (work / "checkpoints").exists()  # never trains on nothing


def test_records_of_another_domain_are_refused(data_dir, tmp_path):
    import shutil

    other = tmp_path / "other"
    shutil.copytree(data_dir, other)
    meta = json.loads((other / "metadata.json").read_text())
    meta["propositions"] = meta["propositions"][:-1]
    (other / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="another 20BN domain"):
        tb.check_records(other, twentybn.load_pddl())


def test_paper_defaults():
    wce, ce = parse_config("wce"), parse_config("ce")
    assert (wce.batch_size, ce.batch_size) == (32, 16)
    assert (wce.loss_weighting, ce.loss_weighting) == ("class_balanced", "none")
    for c in (wce, ce):
        m = c.model
        assert (m.backbone.arch, m.backbone.num_stages, m.backbone.frozen) == ("resnet50", 3, True)
        assert (m.head_width, m.roi_size) == (2048, 7)
        assert (c.learning_rate, c.lr_decay_factor, c.lr_decay_epochs) == (1e-4, 0.5, 4)
        assert c.num_epochs == 20 and c.backbone_weights == ""
        assert c.data.eval_frames == "first"  # the original's evaluation frames


def test_config_overrides_are_typed_and_checked():
    c = parse_config(
        "wce",
        "--config.model.head_width=64",
        "--config.num_epochs=3",
        "--config.learning_rate=3e-4",
        "--config.progress=false",
        "--config.backbone_weights=/w/resnet50.safetensors",
        "--config.model.backbone.blocks=(1, 1, 1)",
        "--config.input.target_height=120",
    )
    assert c.model.head_width == 64 and c.model.backbone.blocks == (1, 1, 1)
    assert c.num_epochs == 3 and isinstance(c.num_epochs, int)
    assert c.learning_rate == 3e-4 and c.progress is False
    assert c.backbone_weights == "/w/resnet50.safetensors" and c.input.target_height == 120
    quick = parse_config("ce", f"--config={REPO / 'configs' / '20bn_ce.py'}:quick")
    assert quick.model.preset == "tiny" and quick.num_epochs == 2 and quick.input.height == 64
    with pytest.raises(AttributeError, match='Did you mean "num_epochs"'):
        parse_config("ce", "--config.num_epoch=3")
    for bad in ("--config.num_epochs=three", "--config.progress=maybe"):
        with pytest.raises(flags.IllegalFlagValueError):
            parse_config("ce", bad)
    with pytest.raises(ValueError, match="preset is chosen in the config file"):
        parse_config("ce", "--config.model_name=tiny")


def test_command_line_rejects_bad_values_and_unknown_flags(data_dir):
    for bad, why in (("--config.num_epochs=x", "num_epochs"), ("--epochs=3", "epochs")):
        out = subprocess.run(
            [sys.executable, "-m", "experiments.20bn_ce", "--data-dir", str(data_dir), bad],
            cwd=REPO, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert out.returncode != 0 and why in out.stderr, out.stderr[-2000:]


def test_missing_backbone_weights_file_is_named(data_dir, tmp_path, capsys):
    missing = tmp_path / "resnet50.safetensors"
    rc = _run("ce", data_dir, tmp_path / "w", f"--config.backbone_weights={missing}")
    err = capsys.readouterr().err
    assert rc == 1 and f"{missing}: file not found" in err
    assert "python -m gp_jax.model.weights export" in err


def test_entry_points_are_thin_shells_of_the_library():
    for loss in ("wce", "ce"):
        text = (REPO / "experiments" / f"20bn_{loss}.py").read_text()
        assert f'main("{loss}")' in text and len(text.splitlines()) < 30
        assert (REPO / "configs" / f"20bn_{loss}.py").is_file()


def test_smoke_run_writes_the_report_and_figures(smoke, data_dir):
    report = (smoke / "report.md").read_text()
    assert (
        "| Predicate | Dist | Pos. frac. | P | R | F1 | Random F1 | Labels | Paper F1 |" in report
    )
    for row in ("| **Average** |", "| **Overall** |", "| *Random* |", "| visible |"):
        assert row in report
    rows = [line.strip("|").split("|") for line in report.splitlines() if line.startswith("| ")]
    dist = [float(r[1]) for r in rows if r[0].strip() in twentybn.load_pddl().predicates]
    assert len(dist) == 35 and sum(dist) == pytest.approx(1.0, abs=35 * 0.005)  # 2 digits
    results = json.loads((smoke / "results.json").read_text())
    assert results["loss"] == "wce" and results["step"] == 2 * 3  # 12 videos, batches of 4
    from gp_jax.infer import Predictor

    rule = Predictor.restore(smoke / "checkpoints").metadata["label_rule"]
    assert rule == {
        "frame": "stated",
        "volatile": ["visible"],
        "derived": ["empty", "under", "infront"],
    }
    test = results["test"]
    assert test["num_examples"] == 4
    # report.md opens with its setup: label rule and domain hash of the records, the
    # evaluation frames, the backbone weights
    meta = json.loads((data_dir / "metadata.json").read_text())
    head = report.split("\nRecords ")[0]
    assert "- label rule: frame stated; volatile visible; derived empty, under, infront" in head
    assert f"- domain hash: `{meta['domain_hash']}`" in head and meta["domain_hash"]
    assert "- evaluation frames: first\n" in head
    assert "- backbone weights: none (random init)" in head
    assert results["label_rule"] == meta["label_rule"] == rule
    assert f"**Overall F1 {test['overall_f1']:.3f}" in report
    assert [r["epoch"] for r in _epoch_rows(smoke) if r["split"] == "val"] == [1, 2]
    for name in ("per_predicate_f1.png", "curves.png"):
        _assert_png(smoke / name)
    figures = sorted((smoke / "predict").glob("*.png"))
    assert len(figures) == 2
    for f in figures:
        _assert_png(f)
    preds = json.loads((smoke / "predict" / "predictions.json").read_text())
    assert {f"{k}.png" for k in preds} == {f.name for f in figures}
    for entry in preds.values():
        assert entry["pre"] and entry["post"]
        for text, p, ok in entry["pre"] + entry["post"]:
            assert ok is None or (0.0 <= p <= 1.0 and ok == (p > 0.5)), (text, p, ok)


def test_predict_rejects_unknown_video_ids(smoke, data_dir, capsys):
    rc = _run("wce", data_dir, smoke, "--config.predict.videos=nope", mode="predict")
    assert rc == 1 and "'nope'" in capsys.readouterr().err


def test_resume_after_interruption_continues_as_if_never_stopped(
    smoke, data_dir, tmp_path, monkeypatch
):
    """Interrupted in the middle of epoch 2 (Ctrl-C while a batch is read), then restarted."""
    real = tb.pipeline.epoch_batches

    def interrupted(source, epoch, cfg):
        for i, batch in enumerate(real(source, epoch, cfg)):
            if cfg.shuffle and epoch == 1 and i == 1:
                raise KeyboardInterrupt
            yield batch

    work = tmp_path / "resumed"
    monkeypatch.setattr(tb.pipeline, "epoch_batches", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _run("wce", data_dir, work, "--config.num_epochs=2")
    monkeypatch.setattr(tb.pipeline, "epoch_batches", real)
    assert [r["epoch"] for r in _epoch_rows(work)] == [1, 1]  # train and val of epoch 1
    assert _run("wce", data_dir, work, "--config.num_epochs=2") == 0
    a, b = _restore_params(smoke), _restore_params(work)
    import jax

    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    ra, rb = _epoch_rows(smoke), _epoch_rows(work)
    assert [(r["split"], r["epoch"], r["step"]) for r in ra] == [
        (r["split"], r["epoch"], r["step"]) for r in rb
    ]
    for x, y in zip(ra, rb, strict=True):
        assert x["loss"] == pytest.approx(y["loss"], rel=1e-6)
        assert x["metrics"] == y["metrics"]
    ta = json.loads((smoke / "results.json").read_text())["test"]
    tb_ = json.loads((work / "results.json").read_text())["test"]
    assert ta["metrics"] == tb_["metrics"]


def test_compare_writes_the_side_by_side_table(smoke, tmp_path):
    import shutil

    ce = tmp_path / "ce"
    shutil.copytree(smoke, ce, ignore=shutil.ignore_patterns("checkpoints", "predict"))
    r = json.loads((ce / "results.json").read_text())
    r.update(loss="ce", title="DNF CE")
    r["config"]["data"]["eval_frames"] = "random"
    (ce / "results.json").write_text(json.dumps(r))
    text = tb_report.compare([ce, smoke], tmp_path / "cmp")
    assert text == (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| Setup | DNF CE | DNF WCE |" in text
    assert "| evaluation frames (differs) | random | first |" in text
    assert f"| domain hash | `{r['domain_hash']}` | `{r['domain_hash']}` |" in text
    assert "| label rule | frame stated;" in text  # the same in both: not flagged
    assert "**The runs differ in: evaluation frames.**" in text
    assert "| Predicate | Dist | Pos. frac. | DNF CE P | DNF CE R | DNF CE F1 | DNF WCE P |" in text
    assert "Paper DNF CE F1 | Paper DNF WCE F1 |" in text
    assert "| is-holdable |" in text and text.index("is-holdable") < text.index("| visible |")
    _assert_png(tmp_path / "cmp" / "per_predicate_f1.png")
    with pytest.raises(ValueError, match="missing/results.json: not found"):
        tb_report.compare([tmp_path / "missing", smoke], tmp_path / "cmp2")


def test_sharded_run_equals_the_single_device_run(one_epoch, sharded_run):
    single, (sharded, proc) = one_epoch, sharded_run
    out, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, out[-3000:]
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
    sharded_run, two_process_run, smoke, data_dir, tmp_path
):
    """Two processes (one device each) give the parameters of one process with two devices
    (the same global batches, the same SPMD program; only the all-reduce differs), process 0
    alone writes the logs and the report, and their checkpoint resumes in one process on one
    device to the run that was never split."""
    import shutil

    import jax

    (work, procs), (sharded, ref) = two_process_run, sharded_run
    for i, proc in enumerate(procs):
        out, _ = proc.communicate(timeout=240)
        assert proc.returncode == 0, f"process {i}:\n{out[-3000:]}"
    assert ref.wait(timeout=240) == 0  # its output: test_sharded_run_equals_the_single_...
    results = json.loads((work / "results.json").read_text())
    assert (results["timing"]["processes"], results["timing"]["devices"]) == (2, 2)
    a, b = _restore_params(sharded), _restore_params(work)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-5, atol=0)
    # one writer: the log has each record once, as the one-process run's
    rows, want = _epoch_rows(work), _epoch_rows(sharded)
    assert [(r["split"], r["step"]) for r in rows] == [(r["split"], r["step"]) for r in want]
    for x, y in zip(rows, want, strict=True):
        assert x["loss"] == pytest.approx(y["loss"], rel=1e-5)
    assert len(list((work / "tensorboard").iterdir())) == 1
    test = json.loads((sharded / "results.json").read_text())["test"]
    assert results["test"]["loss"] == pytest.approx(test["loss"], rel=1e-5)
    assert results["test"]["num_examples"] == test["num_examples"]

    # epoch 2 in one process on one device, from the checkpoint the two processes saved
    resumed = tmp_path / "resumed"
    shutil.copytree(work, resumed)
    assert _run("wce", data_dir, resumed, "--config.num_epochs=2") == 0
    a, b = _restore_params(smoke), _restore_params(resumed)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        # 1 device vs 2 in epoch 1: the tolerance of test_sharded_run_equals_the_single_device_run
        np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-4, atol=1e-5)
    assert [(r["split"], r["epoch"]) for r in _epoch_rows(resumed)] == [
        (r["split"], r["epoch"]) for r in _epoch_rows(smoke)
    ]
    final = json.loads((resumed / "results.json").read_text())["test"]
    smoke_test = json.loads((smoke / "results.json").read_text())["test"]
    assert final["loss"] == pytest.approx(smoke_test["loss"], rel=1e-4)


def test_predictor_on_a_raw_frame_sees_what_the_training_pipeline_saw(smoke, data_dir, tmp_path):
    """Item of the user promise "restore for inference": a raw SSv2-size frame given to the
    restored predictor (and to ``python -m gp_jax.infer``) is resized and padded as the
    training pipeline did, boxes included."""
    from PIL import Image
    from test_train_support import network_on

    from gp_jax import infer
    from gp_jax.data import images, pipeline, records

    predictor = infer.Predictor.restore(smoke)
    assert predictor.input_size == {"height": 48, "width": 48, "target_height": 48}
    ex = records.open_split(data_dir, "test")[0]
    raw = images.decode_jpeg(ex["pre_frames"][0])
    assert raw.shape[0] > 48 and raw.shape[1] > 48  # the network never saw this size
    view = pipeline.phase_view(
        ex, "pre", 0, pipeline.from_config(small_config("wce"), 1, shuffle=False)
    )
    want = network_on(predictor, *view)
    present = view[2]
    boxes = {
        o: [float(v) for v in ex["pre_boxes"][0][i]]
        for i, o in enumerate(predictor.layout.objects)
        if present[i]
    }
    got = predictor.predict(raw, boxes)
    assert set(got) == {
        p for p, w in zip(predictor.layout.propositions, want, strict=True) if not np.isnan(w)
    }
    for n, prop in enumerate(predictor.layout.propositions):
        if prop in got:
            assert got[prop] == pytest.approx(float(want[n]), abs=1e-5), prop
    # The command line, on the raw frame as a file (PNG: the same pixels).
    Image.fromarray(raw).save(tmp_path / "frame.png")
    (tmp_path / "boxes.json").write_text(json.dumps(boxes))
    out = subprocess.run(
        [sys.executable, "-m", "gp_jax.infer", "--checkpoint", str(smoke), "--image",
         str(tmp_path / "frame.png"), "--boxes", str(tmp_path / "boxes.json")],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [r.split("|") for r in out.stdout.splitlines()[2:] if r.startswith("|")]
    printed = {r[1].strip(): float(r[2]) for r in rows}
    assert set(printed) == set(got)
    for prop, p in printed.items():
        assert p == pytest.approx(got[prop], abs=5e-5)  # printed with 4 decimals
