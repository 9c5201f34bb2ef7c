"""The Gridworld experiment end to end at tiny scale: data, every model, report, resume."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from configs import base as base_config
from configs import gridworld as gridworld_config
from gp_jax import configs, train
from gp_jax.data import pipeline
from gp_jax.envs.gridworld import experiment, load_pddl
from gp_jax.envs.gridworld import report as report_lib


def tiny_config():
    config = gridworld_config.get_config()
    m = config.model
    m.backbone.width = 4
    m.box_channels = 2
    m.head_width = 8
    config.generate.train = 16
    config.generate.test = 12
    config.generate.val = 12
    config.input = base_config.input_config(32, 32)
    config.num_epochs = 1
    config.batch_size = 8
    config.data.eval_batch_size = 8
    config.curve_examples = 8
    config.log_every_steps = 1
    config.progress = False
    return config


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("gridworld_run")
    return workdir, experiment.run(tiny_config(), workdir)


def test_run_writes_report_plot_and_scores_for_every_model(finished):
    workdir, summary = finished
    assert set(summary["models"]) == set(experiment.MODELS)
    report = (workdir / "report.md").read_text()
    for title in report_lib.MODEL_TITLES.values():
        assert f"| {title} |" in report
    assert (workdir / "f1.png").stat().st_size > 1000
    for r in summary["models"].values():
        assert 0.0 <= r["test"]["overall_f1"] <= 1.0
        assert [p["epoch"] for p in r["curve"]] == [1]
        assert r["test_changeable"]["num_propositions"] == summary["data"]["num_changeable"]
        # Every image of the 12 test actions counts, pre and post, every proposition.
        counts = r["test"]["metrics"]["Overall"]["count"]
        assert counts == 12 * 2 * summary["data"]["num_propositions"]
    assert summary["models"]["half_dnf"]["train_actions"] == 32
    shared, own = (summary["models"][m]["labels_per_image"] for m in ("dnf_ce", "dnf_ce_unshared"))
    assert shared > own > 0
    assert summary["models"]["oracle"]["labels_per_image"] == summary["data"]["num_propositions"]
    assert summary["data"]["split_sizes"] == {"train": 16, "train_extra": 16, "test": 12, "val": 12}
    saved = json.loads((workdir / "results.json").read_text())
    assert saved["models"]["oracle"]["test"] == summary["models"]["oracle"]["test"]


def test_a_second_run_resumes_instead_of_retraining(finished, tmp_path):
    """One model again (every model resumes through the same fit call): nothing retrained,
    the same test scores and curve. On a copy: the rerun rewrites report.md for its model."""
    import shutil

    workdir, summary = finished
    copy = tmp_path / "again"
    shutil.copytree(workdir, copy)
    config = tiny_config()
    config.models = "dnf_wce"
    config.data_dir = str(experiment.data_dir_for(tiny_config(), workdir))
    again = experiment.run(config, copy)
    assert set(again["models"]) == {"dnf_wce"}
    for key in ("test", "test_changeable", "test_errors", "curve", "train_seconds"):
        assert again["models"]["dnf_wce"][key] == summary["models"]["dnf_wce"][key], key


def test_label_views(finished):
    workdir, _ = finished
    config = tiny_config()
    data_dir = experiment.data_dir_for(config, workdir)
    train_ex = experiment.load_split(data_dir, "train")
    extra = experiment.load_split(data_dir, "train_extra")
    oracle = experiment.LabelledView(train_ex, "oracle")
    lab = oracle[3]["labels"]
    np.testing.assert_array_equal(lab[:, 0], train_ex[3]["state"])
    np.testing.assert_array_equal(lab[:, 1], ~train_ex[3]["state"])
    unshared = experiment.LabelledView(train_ex, "dnf_ce_unshared")
    np.testing.assert_array_equal(unshared[3]["labels"], train_ex[3]["labels"])
    half = experiment.LabelledView(train_ex, "half_dnf", extra)
    h = half[5]
    assert h["pre_frames"] == train_ex[5]["pre_frames"]
    assert h["post_frames"] == extra[5]["post_frames"]
    np.testing.assert_array_equal(h["state"][1], extra[5]["state"][1])
    own = np.stack([train_ex[5]["labels"][0], extra[5]["labels"][1]])
    assert (h["labels"] >= own).all()
    # Shared labels add to each example's own and agree with its full state.
    pddl = load_pddl()
    for mode in experiment.SHARED:
        view = experiment.LabelledView(train_ex, mode, extra)
        for i in range(len(view)):
            ex = view[i]
            if mode != "half_dnf":
                assert (ex["labels"] >= train_ex[i]["labels"]).all()
            state = np.asarray(ex["state"], bool)
            assert not (ex["labels"][:, 0] & ~state).any(), (mode, i)
            assert not (ex["labels"][:, 1] & state).any(), (mode, i)
        # A static proposition some example's own action labels is known in every image.
        own = np.stack([unshared[i]["labels"] for i in range(len(view))])
        if mode == "half_dnf":
            own = np.stack(
                [
                    np.stack([a["labels"][0], b["labels"][1]])
                    for a, b in zip(train_ex, extra, strict=True)
                ]
            )
        labelled = own.any(axis=(0, 1, 2)) & pddl.static
        assert labelled.any()
        shared = np.stack([view[i]["labels"] for i in range(len(view))])
        assert shared.any(axis=2)[:, :, labelled].all(), mode
    with pytest.raises(ValueError, match="train_extra"):
        experiment.LabelledView(train_ex, "half_dnf", None)


def test_state_scores_count_every_proposition_against_the_full_states(finished):
    """The evaluator's per-proposition confusion (the eval step's, eval_target "state") equals
    a brute-force count from the network's logits, and its per-predicate scores the eval
    step's own."""
    from gp_jax import model as model_lib

    workdir, _ = finished
    config = tiny_config()
    layout = experiment.selected_layout(load_pddl())
    test = experiment.load_split(experiment.data_dir_for(config, workdir), "test")
    cfg = pipeline.from_config(config, 8, shuffle=False, with_state=True)
    batches = list(experiment._source(cfg, test)(None))
    state = train.create_train_state(config, jax.random.PRNGKey(1), layout, batches[0], 4)
    steps = train.make_steps(config, layout, 4)
    want = train.evaluate(steps, state, batches, layout.predicates)
    changeable = np.ones(layout.num_propositions, bool)
    got = experiment.state_scores(lambda _: iter(batches), layout, changeable)(state, steps)
    assert got["test"]["metrics"]["Overall"] == pytest.approx(want["metrics"]["Overall"])
    for p in layout.predicates:
        assert got["test"]["metrics"][p] == pytest.approx(want["metrics"][p])
    net = train.build_net(config, layout)
    logits_of = jax.jit(  # one compilation, not one per op
        lambda v, i, bx, p: model_lib.proposition_logits(net, v, i, bx, p, layout)
    )
    brute = {k: np.zeros(layout.num_propositions, np.int64) for k in ("tp", "fp", "fn", "tn")}
    for batch in batches:
        b = batch["images"].shape[0]
        logits, _, _ = logits_of(
            state.variables, batch["images"].reshape((2 * b, 32, 32, 3)),
            batch["boxes"].reshape((2 * b, *batch["boxes"].shape[2:])),
            batch["present"].reshape((2 * b, *batch["present"].shape[2:])),
        )  # fmt: skip
        real = np.asarray(batch["mask"]) > 0
        pred = np.asarray(logits).reshape((b, 2, -1))[real] > 0
        truth = np.asarray(batch["state"], bool)[real]
        for k, cell in (("tp", pred & truth), ("fp", pred & ~truth), ("fn", ~pred & truth),
                        ("tn", ~pred & ~truth)):  # fmt: skip
            brute[k] += cell.sum(axis=(0, 1))
    assert {k: list(v) for k, v in brute.items()} == got["confusion"]


def test_layout_keeps_only_the_combinations_propositions_use():
    pddl = load_pddl()
    layout = experiment.selected_layout(pddl)
    assert layout.num_combinations < 100  # of 585 ordered tuples of up to 3 of 9 objects
    for n, prop in enumerate(pddl.propositions):
        name, args = pddl.proposition_parts(n)
        row = layout.table[layout.prop_combination[n]]
        assert [pddl.objects[i] for i in row if i >= 0] == list(args), prop
        assert layout.predicates[layout.prop_predicate[n]] == name


def test_config_file_and_its_overrides():
    from pathlib import Path

    from absl import flags
    from ml_collections import config_flags

    path = str(Path(__file__).resolve().parents[1] / "configs" / "gridworld.py")

    def parse(*args):
        values, argv = flags.FlagValues(), ["prog", *args]
        config_flags.DEFINE_config_file("config", path, flag_values=values, sys_argv=argv)
        values(argv)
        return configs.validate(values.config, "gridworld")

    config = parse("--config.num_epochs=3", "--config.generate.train=50", "--config.progress=false")
    assert config.num_epochs == 3 and config.generate.train == 50 and config.progress is False
    assert config.to_dict() == {**gridworld_config.get_config().to_dict(), **{
        "num_epochs": 3, "progress": False,
        "generate": {**config.generate.to_dict(), "train": 50}}}  # fmt: skip
    with pytest.raises(AttributeError, match="nope"):
        parse("--config.data.nope=1")
    with pytest.raises(configs.ConfigError, match="did you mean 'generate.train'"):
        configs.check_overrides(gridworld_config.get_config(), ["--config.generate.trian=1"], path)
    # "data" is the input pipeline here as everywhere; the old generation keys still work
    assert set(config.data) == {"num_workers", "eval_batch_size", "eval_frames", "train_frames"}
    with pytest.warns(FutureWarning, match="use --config.generate.train"):
        assert configs.replace_deprecated(["--config.data.train=9"]) == [
            "--config.generate.train=9"
        ]
    full, quick = gridworld_config.get_config(), parse(f"--config={path}:quick")
    assert quick.generate.train < full.generate.train and quick.num_epochs < full.num_epochs
    assert quick.to_dict() == gridworld_config.quick(full).to_dict()
    from gp_jax.envs.gridworld import decoded

    assert configs.schema("gridworld").rules["calibration"].words == decoded.CALIBRATIONS
    assert configs.schema("gridworld").rules["calibration_fit"].words == decoded.CALIBRATION_FITS


def test_predictor_on_a_raw_rendering_sees_what_the_training_pipeline_saw(finished):
    """A restored Gridworld checkpoint given a rendering larger than its 32 px training frames
    resizes it (boxes included) exactly as the pipeline does."""
    from test_train_support import network_on

    from gp_jax.data import images, pipeline
    from gp_jax.envs.gridworld.render import render
    from gp_jax.envs.gridworld.sampler import consistent_states
    from gp_jax.infer import Predictor

    workdir, _ = finished
    pddl = load_pddl()
    predictor = Predictor.restore(workdir / "models" / "dnf_ce")
    assert predictor.input_size == {"height": 32, "width": 32, "target_height": None}
    # the checkpoint says which label rule its labels came from
    assert predictor.metadata["label_rule"] == pddl.label_rule
    assert predictor.metadata["label_rule"]["frame"] == "closure"
    state = consistent_states(pddl)[5]
    raw, boxes = render(
        [p for p, t in zip(pddl.propositions, state, strict=True) if t], 96, pddl.objects
    )
    jpeg = images.encode_jpeg(raw)
    raw = images.decode_jpeg(jpeg)  # the pixels a record of it holds
    record = {
        "pre_frames": [jpeg],
        "pre_boxes": [boxes],
        "pre_present": [np.ones(len(boxes), bool)],
    }
    cfg = pipeline.from_config(tiny_config(), 1, shuffle=False)
    view = pipeline.phase_view(record, "pre", 0, cfg)
    assert view[0].shape == (32, 32, 3)
    want = network_on(predictor, *view)
    got = predictor.predict_batch(raw[None], boxes[None])[0]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_decoded_states_break_no_axiom_and_score_beside_thresholded_ones(finished):
    """Every model's report rows: threshold, enumeration, decoded; the decoded and the
    enumerated states never break an axiom, the threshold's F1 is the changeable F1."""
    from gp_jax.envs.gridworld.sampler import consistent_states
    from gp_jax.infer import Predictor
    from gp_jax.pddl import consistent

    workdir, summary = finished
    report = (workdir / "report.md").read_text()
    assert "## Consistent states (test images, changeable propositions)" in report
    for mode, r in summary["models"].items():
        d = r["decoded"]
        assert set(d) == {"threshold", "enumeration", "decoded"}
        for row in d.values():
            assert row["num_states"] == 12 * 2  # pre and post image of each test action
            assert 0.0 <= row["exact_state"] <= 1.0
        assert d["decoded"]["num_breaking"] == d["enumeration"]["num_breaking"] == 0
        if "biases" not in r["calibration"]:  # a temperature keeps every logit's sign
            assert d["threshold"]["overall_f1"] == pytest.approx(r["test_changeable"]["overall_f1"])
        assert f"### {report_lib.MODEL_TITLES[mode]}" in report
    assert "| most likely consistent state |" in report
    # predict_state through a restored checkpoint: the checkpoint alone holds the domain
    pddl = load_pddl()
    predictor = Predictor.restore(workdir / "models" / "dnf_ce")
    assert predictor.metadata["box_evidence"]["contact"] == ["in"]
    from gp_jax.envs.gridworld.render import render

    for k in (5, 500, 3000):
        state = consistent_states(pddl)[k]
        raw, boxes = render(
            [p for p, t in zip(pddl.propositions, state, strict=True) if t], 32, pddl.objects
        )
        named = dict(zip(pddl.objects, boxes.tolist(), strict=True))
        decoded = predictor.predict_state(raw, named)
        assert set(decoded) == set(pddl.propositions)  # every object has a box
        full = np.array([decoded[p] for p in pddl.propositions])
        assert not consistent.breaks_axioms(pddl, full[None])[0], consistent.broken_clauses(
            pddl, full
        )


def test_each_checkpoint_stores_the_calibration_its_report_rows_use(finished):
    """Platt scaling fitted per predicate on the val split: stored in the checkpoint, which
    then predicts the probabilities the report's thresholded row counts; the report gives
    the test ECE raw and after each calibration."""
    from gp_jax import decoding
    from gp_jax.data.images import decode_jpeg
    from gp_jax.infer import Predictor

    workdir, summary = finished
    report = (workdir / "report.md").read_text()
    assert "## Calibration (test images, changeable propositions)" in report
    layout = experiment.selected_layout(load_pddl())
    for mode, r in summary["models"].items():
        cal = r["calibration"]
        assert cal["method"] == "platt" and cal["fitted_per"] == "predicate"
        assert cal["fitted_on"] == "state"
        assert cal["val_entries"] > 0 and set(cal["ece"]) == {"none", "temperature", "platt"}
        meta = Predictor.restore(workdir / "models" / mode).metadata
        assert meta["temperatures"] == cal["temperatures"] and meta["biases"] == cal["biases"]
    # the thresholded row of a model is the restored checkpoint's calibrated prediction
    r = summary["models"]["dnf_ce"]
    predictor = Predictor.restore(workdir / "models" / "dnf_ce")
    test = experiment.load_split(experiment.data_dir_for(tiny_config(), workdir), "test")
    images = np.stack([decode_jpeg(e[f"{ph}_frames"][0]) for e in test for ph in ("pre", "post")])
    boxes = np.stack([e[f"{ph}_boxes"][0] for e in test for ph in ("pre", "post")])
    probs = predictor.predict_batch(images, boxes)
    state = np.stack([e["state"] for e in test]).reshape(-1, layout.num_propositions)
    changeable = np.asarray(records_meta(workdir)["changeable"], bool)
    pred = decoding.threshold(probs)
    exact = np.all((pred == state) | ~changeable, axis=1).mean()
    assert exact == pytest.approx(r["decoded"]["threshold"]["exact_state"])
    tp = (pred & state)[:, changeable].sum()
    fp, fn = (pred & ~state)[:, changeable].sum(), (~pred & state)[:, changeable].sum()
    assert 2 * tp / max(1, 2 * tp + fp + fn) == pytest.approx(
        r["decoded"]["threshold"]["overall_f1"], abs=1e-6
    )


def records_meta(workdir):
    from gp_jax.data import records

    return records.read_metadata(experiment.data_dir_for(tiny_config(), workdir))


def test_only_the_constraint_model_trains_on_the_axiom_clauses(finished):
    workdir, _ = finished
    for mode in experiment.MODELS:
        steps = train.read_metrics(workdir / "models" / mode, "train_step")
        assert steps and all(("constraint" in r) == (mode == "dnf_ce_constraint") for r in steps)
