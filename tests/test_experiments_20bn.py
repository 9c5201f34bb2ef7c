"""The 20BN experiments: missing data, the config files and their overrides, the smoke run
(train -> report -> predict figures) of the paper preset, the DINOv2 preset, the restored
predictor on a raw frame, and the comparison of runs. (The original preset's runs on one
device, two devices and two processes: tests/test_experiments_20bn_devices.py; resume after
an interruption under its choices: tests/test_train_fit.py, on the synthetic source.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from absl import flags
from ml_collections import config_flags

from configs import twentybn as twentybn_config
from gp_jax import configs
from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import experiment as tb
from gp_jax.envs.twentybn import report as tb_report
from gp_jax.pddl.combos import Layout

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
# The same under the original preset (every training choice of the original code).
ORIGINAL_SMALL = [f"--config={REPO / 'configs' / '20bn_wce.py'}:original,quick", *SMALL[1:]]


def parse_config(loss: str, *args: str):
    """The config of ``python -m experiments.20bn_{loss} ARGS`` (config flags only)."""
    values = flags.FlagValues()
    argv = ["prog", *args]
    path = str(REPO / "configs" / f"20bn_{loss}.py")
    config_flags.DEFINE_config_file("config", path, flag_values=values, sys_argv=argv)
    values(argv)
    return configs.validate(values.config, "twentybn")


def run_config(config, data_dir: Path, mode: str = "train"):
    """``config`` for the records at ``data_dir`` in ``mode``, locked as a command line's."""
    config.data_dir = str(data_dir)
    config.mode = mode
    return configs.lock(config)


def small_config(loss: str, *overrides: str, preset: str = "paper"):
    """SMALL's config (of ``preset``), plus ``--config.KEY=VALUE`` overrides."""
    config = parse_config(
        loss, f"--config={REPO / 'configs' / f'20bn_{loss}.py'}:{preset},quick",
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
def data_dir(twentybn_data) -> Path:
    """make_sample -> build_shards: 20 videos, 12 train, 2 val, 4 test."""
    return twentybn_data


def _run(
    loss: str, data_dir: Path, workdir: Path, *overrides: str, mode: str = "train",
    preset: str = "paper",
) -> int:  # fmt: skip
    return tb.run(
        run_config(small_config(loss, *overrides, preset=preset), data_dir, mode), workdir
    )


@pytest.fixture(scope="module")
def smoke(data_dir, tmp_path_factory) -> Path:
    """Two epochs in one go, then --mode=predict: the reference run."""
    work = tmp_path_factory.mktemp("wce")
    assert _run("wce", data_dir, work, "--config.num_epochs=2") == 0
    assert _run("wce", data_dir, work, "--config.predict.count=2", mode="predict") == 0
    return work


def _restore(workdir: Path, step: int | None = None):
    from gp_jax.infer import Predictor

    return Predictor.restore(workdir / "checkpoints", step)


def _restore_params(workdir: Path, step: int | None = None):
    return _restore(workdir, step).variables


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
    rc = tb.run(run_config(twentybn_config.quick(twentybn_config.get_config("wce")), data), work)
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
        tb.TwentyBnRecords(run_config(small_config("wce"), other), tmp_path / "run")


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
        assert (c.preset, c.absent_objects, m.backbone.batch_norm) == ("paper", "mask", "frozen")
        assert (c.data.train_frames, c.loss_reduction) == ("uniform", "mean")


def test_original_preset_switches_every_choice_to_the_original_codes():
    path = {loss: REPO / "configs" / f"20bn_{loss}.py" for loss in ("wce", "ce")}
    for loss, batch in (("wce", 32), ("ce", 16)):
        c = parse_config(loss, f"--config={path[loss]}:original")
        assert c.preset == "original" and c.model.preset == "paper"
        assert (c.absent_objects, c.model.backbone.batch_norm) == ("score", "adapted")
        assert (c.data.train_frames, c.loss_reduction) == ("skewed", "sum")
        assert (c.data.eval_frames, c.batch_size, c.num_epochs) == ("first", batch, 20)
        assert c.model.backbone.frozen and c.loss_weighting == parse_config(loss).loss_weighting
    # the smoke-run size keeps every choice (the tiny model's BatchNorm adapts too)
    q = parse_config("wce", f"--config={path['wce']}:original,quick")
    assert q.model.preset == "tiny" and (q.num_epochs, q.batch_size) == (2, 8)
    assert (q.preset, q.absent_objects, q.model.backbone.batch_norm) == (
        "original",
        "score",
        "adapted",
    )
    assert (q.data.train_frames, q.loss_reduction) == ("skewed", "sum")
    assert (
        parse_config("wce", f"--config={path['wce']}:paper").to_dict()
        == parse_config("wce").to_dict()
    )
    for bad in ("fast", "original,paper", "quick,quick"):
        with pytest.raises(flags.IllegalFlagValueError, match="expected none or comma-sep"):
            parse_config("wce", f"--config={path['wce']}:{bad}")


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
    # the command line's check: the key and its nearest valid spelling
    with pytest.raises(configs.ConfigError, match="'num_epoch'; did you mean 'num_epochs'"):
        configs.check_overrides(parse_config("ce"), ["--config.num_epoch=3"], "20bn_ce.py")
    with pytest.raises(configs.ConfigError, match="did you mean 'predict.videos'"):
        configs.check_overrides(parse_config("ce"), ["--config.predict.video=a"], "20bn_ce.py")
    # locked: values change, a mistyped key is never added
    locked = configs.lock(parse_config("ce"))
    locked.num_epochs = 4
    with pytest.raises(AttributeError, match="num_epoch"):
        locked.num_epoch = 3
    with pytest.warns(FutureWarning, match="--data-dir is deprecated"):
        # the rewritten override goes last: absl takes --config.KEY only after --config=FILE
        assert configs.replace_deprecated(["--data-dir", "D", "--config=F", "--quick"]) == [
            "--config=F",
            "--quick",
            "--config.data_dir=D",
        ]
    for bad in ("--config.num_epochs=three", "--config.progress=maybe"):
        with pytest.raises(flags.IllegalFlagValueError):
            parse_config("ce", bad)
    with pytest.raises(ValueError, match="preset is chosen in the config file"):
        parse_config("ce", "--config.model_name=tiny")


def test_command_line_rejects_bad_values_and_unknown_flags(data_dir, monkeypatch, capsys, tmp_path):
    # three command lines: absl's usage error and ours (a key, a value), each a message and no
    # traceback, before anything is written
    path = REPO / "configs" / "20bn_ce.py"
    workdir = tmp_path / "run"
    cases = {("--config.num_epochs=x",): "num_epochs"}
    cases[("--config.num_epoch=3",)] = "unknown key 'num_epoch'; did you mean 'num_epochs'?"
    cases[(f"--config={path}:quick", "--config.learning_rate=-1", f"--workdir={workdir}")] = (
        "error: config.learning_rate=-1.0: expected a finite number > 0\n"
    )
    procs = {  # side by side: each is mostly start-up
        bad: subprocess.Popen(
            [sys.executable, "-m", "experiments.20bn_ce", *bad, f"--config.data_dir={data_dir}"],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for bad in cases
    }
    # the rest in this process, through the same flag definition as the command line's
    in_process = {
        (f"--config={path}:original", "--quick"): "--quick with --config=",
        ("--config.data.eval_frame=all",): "did you mean 'data.eval_frames'?",
        # with the config file named, as the worked example always does
        (f"--config={path}", "--config.num_epoch=3"): "did you mean 'num_epochs'?",
        ("--config", str(path), "--config.data.num_workrs=2"): "did you mean 'data.num_workers'?",
        (f"--config={path}:quick", "--noconfig.progres"): "did you mean 'progress'?",
        (f"--config={path}:bogus",): "config argument 'bogus': expected none or",
        (f"--config={tmp_path / 'nope.py'}",): "nope.py: no such config file",
    }
    for args, why in in_process.items():
        monkeypatch.setattr(sys, "argv", ["prog", *args, f"--config.data_dir={data_dir}"])
        values = flags.FlagValues()
        with pytest.raises(SystemExit) as stop:
            configs.define_config_flag(path, flag_values=values)
            values(sys.argv)
        err = capsys.readouterr().err
        assert stop.value.code == 2 and err.startswith("error: ") and why in err, (args, err)
        assert err.count("\n") == 1, err
    values = flags.FlagValues()
    monkeypatch.setattr(sys, "argv", ["prog", "--epochs=3"])
    configs.define_config_flag(path, flag_values=values)
    with pytest.raises(flags.UnrecognizedFlagError, match="epochs"):
        values(sys.argv)
    for bad, proc in procs.items():
        _, err = proc.communicate(timeout=120)
        assert proc.returncode != 0 and cases[bad] in err, (bad, err[-2000:])
        assert "Traceback" not in err, (bad, err[-2000:])
    assert not workdir.exists()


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
    predicates = twentybn.load_pddl().predicates
    dist = [float(r[1]) for r in rows if r[0].strip() in predicates]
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


def _labelled_entries(data_dir: Path, split: str) -> tuple[int, int]:
    """(all, with every object boxed) labelled entries of ``split`` at the first keyframes:
    what Table I counts under absent_objects "score" and "mask" (brute force)."""
    from gp_jax.data import records

    layout = Layout.from_pddl(twentybn.load_pddl())
    objects = [[o for o in layout.table[c] if o >= 0] for c in layout.prop_combination]
    total = boxed = 0
    for ex in records.open_split(data_dir, split):
        labelled = np.asarray(ex["labels"], bool).any(axis=1)  # [2, N]
        for p, phase in enumerate(("pre", "post")):
            present = np.asarray(ex[f"{phase}_present"][0], bool)
            ok = np.array([present[objs].all() for objs in objects])
            total += int(labelled[p].sum())
            boxed += int((labelled[p] & ok).sum())
    return total, boxed


def test_paper_smoke_run_states_its_setup_and_masks_absent_objects(smoke, data_dir):
    head = (smoke / "report.md").read_text().split("\nRecords ")[0]
    for line in ("- preset: paper", "- absent objects: mask", "- backbone BatchNorm: frozen"):
        assert line + "\n" in head, line
    assert "- training frames: uniform\n" in head and "- loss reduction: mean\n" in head
    # Table I counts only the labelled entries of boxed objects under "mask" (the original
    # preset's "score" counts all: tests/test_experiments_20bn_devices.py)
    total, boxed = _labelled_entries(data_dir, "test")
    got = json.loads((smoke / "results.json").read_text())["test"]["metrics"]["Overall"]
    assert got["count"] == boxed and total > boxed


def test_predict_rejects_unknown_video_ids(smoke, data_dir, capsys):
    rc = _run("wce", data_dir, smoke, "--config.predict.videos=nope", mode="predict")
    assert rc == 1 and "'nope'" in capsys.readouterr().err


def test_predict_writes_an_id_that_is_a_path_inside_its_folder(
    smoke, data_dir, tmp_path, monkeypatch
):
    import shutil

    from gp_jax.data import records

    work = tmp_path / "odd_ids"
    shutil.copytree(smoke, work)
    shutil.rmtree(work / "predict")
    real = records.SplitSource.__getitem__

    def path_like_ids(self, index):
        ex = real(self, index)
        if isinstance(ex, dict):
            ex["id"] = "../" + ex["id"]  # an id such as '../x' must not write outside
        return ex

    monkeypatch.setattr(records.SplitSource, "__getitem__", path_like_ids)
    before = sorted(work.rglob("*"))
    assert _run("wce", data_dir, work, "--config.predict.count=2", mode="predict") == 0
    new = [p for p in sorted(work.rglob("*")) if p not in before]
    assert new and all(work / "predict" in (p, p.parent) for p in new), new  # nothing beside
    preds = json.loads((work / "predict" / "predictions.json").read_text())
    assert len(preds) == 2
    for vid, entry in preds.items():
        assert vid.startswith("../") and "/" not in entry["figure"]
        _assert_png(work / "predict" / entry["figure"])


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


def test_predictor_on_a_raw_frame_sees_what_the_training_pipeline_saw(
    smoke, data_dir, tmp_path, capsys
):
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
    # The command line's main, on the raw frame as a file (PNG: the same pixels); in this
    # process: a subprocess would add only its start-up (tests/test_records_experiment.py
    # runs the same main on the worked example).
    Image.fromarray(raw).save(tmp_path / "frame.png")
    (tmp_path / "boxes.json").write_text(json.dumps(boxes))
    capsys.readouterr()
    rc = infer.main(["--checkpoint", str(smoke), "--image", str(tmp_path / "frame.png"),
                     "--boxes", str(tmp_path / "boxes.json")])  # fmt: skip
    assert rc == 0
    rows = [r.split("|") for r in capsys.readouterr().out.splitlines()[2:] if r.startswith("|")]
    printed = {r[1].strip(): float(r[2]) for r in rows}
    assert set(printed) == set(got)
    for prop, p in printed.items():
        assert p == pytest.approx(got[prop], abs=5e-5)  # printed with 4 decimals


@pytest.mark.timeout(600)  # two compilations of a new model (train, predict) on a busy CPU
def test_dinov2_preset_trains_and_predicts_on_the_smoke_data(data_dir, tmp_path):
    """``:dinov2,quick``: a tiny random DINOv2 under the same heads; one epoch; the
    checkpoint records the ViT and its normalisation, and the restored Predictor scores a raw
    test frame (the paper smoke run tests --mode=predict, which is the same for every
    backbone)."""
    from gp_jax.data import images, records
    from gp_jax.infer import Predictor

    full = parse_config("wce", f"--config={REPO / 'configs' / '20bn_wce.py'}:dinov2")
    assert full.preset == "dinov2" and full.model.backbone.arch == "dinov2_vits14"
    assert full.model.backbone.frozen and full.model.head_width == 2048
    assert full.input.height == 240  # the paper's frames, patch grid 17 x 35
    work = tmp_path / "dinov2"
    assert _run("wce", data_dir, work, "--config.num_epochs=1", preset="dinov2") == 0
    predictor = Predictor.restore(work / "checkpoints")
    meta = predictor.metadata
    assert meta["config"]["model"]["backbone"]["arch"] == "dinov2_vits14"
    assert meta["config"]["model"]["backbone"]["vit"]["hidden_size"] == 16  # tiny
    assert meta["normalization"] == {"mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225]}
    assert meta["input"] == {"height": 48, "width": 48, "target_height": 48}
    assert (
        predictor.net.vit is not None and "cls_token" in predictor.variables["params"]["backbone"]
    )
    results = json.loads((work / "results.json").read_text())
    assert results["step"] == 3 and np.isfinite(results["test"]["overall_f1"])
    ex = records.open_split(data_dir, "test")[0]
    boxes = {
        o: [float(v) for v in ex["pre_boxes"][0][i]]
        for i, o in enumerate(predictor.layout.objects)
        if ex["pre_present"][0][i]
    }
    probs = predictor.predict(images.decode_jpeg(ex["pre_frames"][0]), boxes)
    assert probs and all(0.0 <= p <= 1.0 for p in probs.values())
    # every scored proposition names only boxed objects
    for prop in probs:
        args = prop[prop.index("(") + 1 : -1].split(", ") if "(" in prop else []
        assert set(args) <= set(boxes), prop


def test_smoke_run_calibrates_and_decodes_states_that_obey_the_domain(smoke, data_dir):
    """After training: temperatures fitted on val stored in the checkpoint, ECE before and
    after in the report, calibration.png, thresholded vs decoded rows, and predict_state
    through the restored checkpoint breaks no axiom."""
    from gp_jax import infer
    from gp_jax.data import images, records
    from gp_jax.pddl import consistent

    results = json.loads((smoke / "results.json").read_text())
    pddl = twentybn.load_pddl()
    cal = results["calibration"]
    assert set(cal["temperatures"]) == set(pddl.predicates) and cal["val_entries"] > 0
    assert cal["ece_before"]["overall"] is not None and cal["ece_after"]["overall"] is not None
    decoded = results["decoded"]
    assert decoded["calibrated"] is True
    assert decoded["decoded"]["num_breaking"] == 0
    assert decoded["threshold"]["num_states"] == decoded["decoded"]["num_states"] == 2 * 4
    # the threshold row counts what Table I counts (temperatures keep every logit's sign)
    assert decoded["threshold"]["overall_f1"] == pytest.approx(results["test"]["overall_f1"])
    report = (smoke / "report.md").read_text()
    for heading in ("## Consistent states", "## Calibration", "| most likely consistent state |"):
        assert heading in report
    _assert_png(smoke / "calibration.png")
    predictor = infer.Predictor.restore(smoke)
    assert predictor.calibrated
    assert predictor.metadata["temperatures"] == cal["temperatures"]
    assert predictor.metadata["box_evidence"]["visible"] == "visible"
    assert list(predictor.pddl.propositions) == list(pddl.propositions)
    for ex in records.open_split(data_dir, "test"):
        for phase in ("pre", "post"):
            raw = images.decode_jpeg(ex[f"{phase}_frames"][0])
            boxes = {
                o: [float(v) for v in ex[f"{phase}_boxes"][0][i]]
                for i, o in enumerate(predictor.layout.objects)
                if ex[f"{phase}_present"][0][i]
            }
            state, probs = predictor.decode_state(raw, boxes)
            assert not consistent.breaks_axioms(pddl, state[None])[0], consistent.broken_clauses(
                pddl, state
            )
            named = predictor.predict_state(raw, boxes)
            assert set(named) == {
                p for p, q in zip(pddl.propositions, probs, strict=True) if not np.isnan(q)
            }
            for o in boxes:
                assert named[f"visible({o})"] is True  # box evidence
