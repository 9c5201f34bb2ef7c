"""The 20BN experiment commands: missing data, config overrides, the smoke run (train ->
report -> predict figures), resume after an interruption, and sharded == unsharded."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiments import compare_20bn
from experiments import twentybn as tb
from gp_jax import configs
from gp_jax.data import build as bd
from gp_jax.data import ssv2
from gp_jax.data import ssv2_sample as smp

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# The CI version of the BUILD.md smoke run: tiny model, 48 px frames, batches of 4.
SMALL = [
    "--quick",
    "--no-progress",
    "--config.batch_size=4",
    "--config.data.height=48",
    "--config.data.width=48",
    "--config.data.target_height=48",
    "--config.log_every_steps=1",
]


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
        domain=bd.twentybn_domain(),
        config=bd.BuildConfig(frames_per_phase=2),
        progress=False,
    )
    return out


_SHARDED = """
import sys
import jax
assert jax.device_count() == 2, jax.devices()
from experiments import twentybn
sys.exit(twentybn.main("wce", sys.argv[1:]))
"""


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
        [sys.executable, "-c", _SHARDED, *args],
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


def _run(loss: str, data_dir: Path, workdir: Path, *extra: str) -> int:
    return tb.main(loss, ["--data-dir", str(data_dir), "--workdir", str(workdir), *SMALL, *extra])


@pytest.fixture(scope="module")
def smoke(data_dir, tmp_path_factory) -> Path:
    """Two epochs in one go, then --mode=predict: the reference run."""
    work = tmp_path_factory.mktemp("wce")
    assert _run("wce", data_dir, work, "--config.num_epochs=2") == 0
    assert _run("wce", data_dir, work, "--mode=predict", "--config.predict.count=2") == 0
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
    rc = tb.main("wce", ["--data-dir", str(data), "--workdir", str(work), "--quick"])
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
    from gp_jax.envs import twentybn

    with pytest.raises(ValueError, match="another 20BN domain"):
        tb.check_records(other, twentybn.load_pddl())


def test_paper_defaults():
    wce, ce = tb.get_config("wce"), tb.get_config("ce")
    assert (wce.batch_size, ce.batch_size) == (32, 16)
    assert (wce.loss_weighting, ce.loss_weighting) == ("class_balanced", "none")
    for c in (wce, ce):
        m = c.model
        assert (m.backbone.arch, m.backbone.num_stages, m.backbone.frozen) == ("resnet50", 3, True)
        assert (m.head_width, m.roi_size) == (2048, 7)
        assert (c.learning_rate, c.lr_decay_factor, c.lr_decay_epochs) == (1e-4, 0.5, 4)
        assert c.num_epochs == 20 and c.backbone_weights == ""


def test_config_overrides_are_typed_and_checked():
    c = tb.get_config("wce")
    configs.apply_overrides(
        c,
        [
            "model.head_width=64",  # applied after the preset below, whatever the order
            "model_name=tiny",
            "num_epochs=3",
            "learning_rate=3e-4",
            "progress=false",
            "backbone_weights=/w/resnet50.safetensors",
            "model.backbone.blocks=(1, 1, 1)",
            "data.target_height=120",
        ],
    )
    assert c.model.preset == "tiny" and c.model.backbone.arch == "resnet18"
    assert c.model.head_width == 64 and c.model.backbone.blocks == (1, 1, 1)
    assert c.num_epochs == 3 and isinstance(c.num_epochs, int)
    assert c.learning_rate == 3e-4 and c.progress is False
    assert c.backbone_weights == "/w/resnet50.safetensors" and c.data.target_height == 120
    for bad, why in [
        ("num_epoch=3", "no field 'num_epoch'"),
        ("num_epochs=three", "expected int"),
        ("progress=maybe", "expected true or false"),
        ("nodata.height=1", "no config group 'nodata'"),
        ("model_name=huge", "unknown model preset"),
        ("data=3", "is a group"),
        ("num_epochs", "expected --config.KEY=VALUE"),
    ]:
        with pytest.raises(ValueError, match=why):
            configs.apply_overrides(tb.get_config("ce"), [bad])


def test_command_line_rejects_unknown_flags(data_dir, capsys):
    with pytest.raises(SystemExit):
        tb.main("ce", ["--data-dir", str(data_dir), "--config.num_epochs=x"])
    assert "expected int" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        tb.main("ce", ["--data-dir", str(data_dir), "--epochs=3"])


def test_missing_backbone_weights_file_is_named(data_dir, tmp_path, capsys):
    missing = tmp_path / "resnet50.safetensors"
    rc = _run("ce", data_dir, tmp_path / "w", f"--config.backbone_weights={missing}")
    err = capsys.readouterr().err
    assert rc == 1 and f"{missing}: file not found" in err
    assert "python -m gp_jax.model.weights export" in err


def test_entry_points_exist():
    for name, loss in (("experiments.20bn_wce", "wce"), ("experiments.20bn_ce", "ce")):
        mod = importlib.import_module(name)
        assert mod.main is tb.main
        assert f'main("{loss}"' in Path(mod.__file__).read_text()


def test_smoke_run_writes_the_report_and_figures(smoke):
    report = (smoke / "report.md").read_text()
    assert "| Predicate | Dist | P | R | F1 | Random F1 | Labels | Paper F1 |" in report
    for row in ("| **Average** |", "| **Overall** |", "| *Random* |", "| visible |"):
        assert row in report
    results = json.loads((smoke / "results.json").read_text())
    assert results["loss"] == "wce" and results["step"] == 2 * 3  # 12 videos, batches of 4
    test = results["test"]
    assert test["num_examples"] == 4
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
    rc = _run("wce", data_dir, smoke, "--mode=predict", "--config.predict.videos=nope")
    assert rc == 1 and "'nope'" in capsys.readouterr().err


def test_resume_after_interruption_continues_as_if_never_stopped(
    smoke, data_dir, tmp_path, monkeypatch
):
    """Interrupted in the middle of epoch 2 (Ctrl-C while a batch is read), then restarted."""
    from gp_jax import train

    real = tb.pipeline.epoch_batches
    second_epoch = train.epoch_seed(0, 1)

    def interrupted(source, epoch, cfg):
        for i, batch in enumerate(real(source, epoch, cfg)):
            if cfg.shuffle and cfg.seed == second_epoch and i == 1:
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
    (ce / "results.json").write_text(json.dumps(r))
    assert compare_20bn.main([str(ce), str(smoke), "--out", str(tmp_path / "cmp")]) == 0
    text = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| Predicate | Dist | DNF CE P | DNF CE R | DNF CE F1 | DNF WCE P |" in text
    assert "Paper DNF CE F1 | Paper DNF WCE F1 |" in text
    assert "| is-holdable |" in text and text.index("is-holdable") < text.index("| visible |")
    _assert_png(tmp_path / "cmp" / "per_predicate_f1.png")
    assert compare_20bn.main([str(tmp_path / "missing"), str(smoke)]) == 1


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
