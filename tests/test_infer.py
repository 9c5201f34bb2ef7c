"""Tests of gp_jax.infer: Predictor.restore from the checkpoint alone, predict, the CLI."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest
from PIL import Image
from test_train_support import H, W, make_batch, tiny_config, tiny_layout

from gp_jax import checkpoint, infer, model, train

BOXES = {"hand": [1.0, 2.0, 20.0, 25.0], "a": [8.0, 4.0, 30.0, 31.0]}  # "b" is absent


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A checkpoint written the way fit writes it, after one training step."""
    workdir = tmp_path_factory.mktemp("infer")
    config, layout = tiny_config(), tiny_layout()
    batch = make_batch(np.random.default_rng(0))
    state = train.create_train_state(config, jax.random.PRNGKey(5), layout, batch, 2)
    state, _ = train.make_steps(config, layout, 2).train_step(state, batch)
    state = jax.device_get(state)
    meta = train.checkpoint_metadata(config, layout, steps_per_epoch=2, extra={"epoch": 1})
    with checkpoint.Checkpointer(workdir / "checkpoints") as ckpt:
        ckpt.save(1, state, meta)
    image = np.random.default_rng(1).integers(0, 256, (H, W, 3), dtype=np.uint8)
    return workdir, state, image


def _reference(state, image, boxes):
    """Probabilities straight from the model (no checkpoint), objects in layout order."""
    layout = tiny_layout()
    net = train.build_net(tiny_config(), layout)
    arr = np.zeros((1, len(layout.objects), 4), np.float32)
    present = np.zeros((1, len(layout.objects)), bool)
    for name, box in boxes.items():
        arr[0, layout.objects.index(name)] = box
        present[0, layout.objects.index(name)] = True
    logits, valid = jax.jit(net.apply)(
        state.variables, model.normalize_images(image[None]), arr, present, layout.table
    )
    probs = jax.nn.sigmoid(np.asarray(logits)[0, layout.prop_combination, layout.prop_predicate])
    return np.asarray(probs), np.asarray(valid)[0, layout.prop_combination]


def test_restored_predictor_reproduces_the_trained_model(trained):
    workdir, state, image = trained
    predictor = infer.Predictor.restore(workdir)  # a fit workdir works as well as its checkpoints/
    assert predictor.layout.to_json() == tiny_layout().to_json()
    probs = predictor.predict(image, BOXES)
    want, valid = _reference(state, image, BOXES)
    layout = tiny_layout()
    expected_keys = {p for p, v in zip(layout.propositions, valid, strict=True) if v}
    assert set(probs) == expected_keys
    assert not any("b" in p.replace("(", " ").replace(",", " ").split() for p in probs)
    for n, prop in enumerate(layout.propositions):
        if prop in probs:
            assert probs[prop] == pytest.approx(float(want[n]), abs=1e-6)


def test_predict_batch_agrees_with_predict_and_marks_absent_objects_nan(trained):
    workdir, _, image = trained
    predictor = infer.Predictor.restore(workdir / "checkpoints", step=1)
    images = np.stack([image, image[::-1]])
    batch = predictor.predict_batch(images, [BOXES, {"b": [0, 0, 10, 10]}])
    assert batch.shape == (2, len(tiny_layout().propositions))
    single = predictor.predict(image, BOXES)
    for n, prop in enumerate(predictor.layout.propositions):
        if prop in single:
            assert batch[0, n] == pytest.approx(single[prop], abs=1e-6)
        else:
            assert np.isnan(batch[0, n])
    assert not np.isnan(batch[1, predictor.layout.propositions.index("visible(b)")])
    assert np.isnan(batch[1, predictor.layout.propositions.index("visible(a)")])
    with pytest.raises(ValueError, match="unknown object 'cup'"):
        predictor.predict(image, {"cup": [0, 0, 1, 1]})
    with pytest.raises(ValueError, match="uint8"):
        predictor.predict_batch(images.astype(np.float32), [BOXES, BOXES])


def test_cli_prints_a_sorted_table(trained, tmp_path, capsys):
    workdir, _, image = trained
    image_path, boxes_path = tmp_path / "frame.png", tmp_path / "boxes.json"
    Image.fromarray(image).save(image_path)
    boxes_path.write_text(json.dumps(BOXES))
    rc = infer.main(
        ["--checkpoint", str(workdir / "checkpoints"), "--image", str(image_path),
         "--boxes", str(boxes_path)]
    )  # fmt: skip
    out = capsys.readouterr()
    assert rc == 0
    rows = [line for line in out.out.splitlines()[2:] if line.startswith("|")]
    values = [float(r.split("|")[2]) for r in rows]
    assert values == sorted(values, reverse=True) and len(values) > 0
    assert "without pretrained backbone weights" in out.err


def test_cli_errors_name_the_bad_input(trained, tmp_path, capsys):
    workdir, _, image = trained
    image_path = tmp_path / "frame.png"
    Image.fromarray(image).save(image_path)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"hand": [1, 2, 3]')
    not_image = tmp_path / "notes.txt"
    not_image.write_text("hello")
    cases = [
        (["--checkpoint", str(tmp_path / "nope"), "--image", str(image_path), "--boxes", "{}"],
         "nope"),
        (["--checkpoint", str(workdir), "--image", str(not_image), "--boxes", "{}"],
         "notes.txt: not a readable image"),
        (["--checkpoint", str(workdir), "--image", str(image_path), "--boxes", str(bad_json)],
         "bad.json:1:"),
        (["--checkpoint", str(workdir), "--image", str(image_path), "--boxes",
          '{"hand": [1, 2]}'], "box of 'hand'"),
        (["--checkpoint", str(tmp_path), "--image", str(image_path), "--boxes", "{}"],
         "no checkpoint"),
    ]  # fmt: skip
    for argv, message in cases:
        assert infer.main(argv) == 2
        assert message in capsys.readouterr().err


def test_input_size_in_metadata_resizes_like_the_training_pipeline(trained):
    from gp_jax.data.images import resize_and_pad

    workdir, _, image = trained
    plain = infer.Predictor.restore(workdir)
    sized = infer.Predictor(
        plain.net,
        plain.variables,
        plain.layout,
        {**plain.metadata, "input": {"height": H, "width": W, "target_height": H}},
    )
    big = np.repeat(np.repeat(image, 2, axis=0), 2, axis=1)  # [2H, 2W, 3]
    big_boxes = {k: [2 * v for v in box] for k, box in BOXES.items()}
    got = sized.predict(big, big_boxes)
    names = list(big_boxes)
    small, small_boxes = resize_and_pad(
        big, np.array([big_boxes[k] for k in names], np.float32), H, W, H
    )
    want = plain.predict(small, dict(zip(names, small_boxes.tolist(), strict=True)))
    assert got.keys() == want.keys()
    for k in got:
        assert got[k] == pytest.approx(want[k], abs=1e-6)
    with pytest.raises(ValueError, match="metadata 'input'"):
        infer.Predictor(plain.net, plain.variables, plain.layout, {"input": {"height": 3}})


def test_input_size_reads_the_new_and_the_older_metadata_keys():
    want = {"height": 64, "width": 128, "target_height": 64}
    assert infer.input_size({"input": want}) == want
    assert infer.input_size({"data": {**want, "num_workers": 0}}) == want  # 20BN before `input`
    assert infer.input_size({"data": {**want, "target_height": 0}})["target_height"] is None
    assert infer.input_size({"image_size": 64}) == {
        "height": 64,
        "width": 64,
        "target_height": None,
    }
    assert infer.input_size({}) is None
    with pytest.raises(ValueError, match="metadata 'input'"):
        infer.input_size({"input": {"height": 3}})


def test_checkpoints_with_the_older_size_keys_predict_like_new_ones(trained, tmp_path):
    """One trained state saved with metadata "input" (config.input), "data" (20BN before) and
    "image_size" (Gridworld before): a raw frame twice the training size predicts alike, and
    as the network does on the pipeline's view of it."""
    from test_train_support import network_on

    from configs import base as base_config
    from gp_jax.data import images

    _, state, image = trained
    layout = tiny_layout()
    raw = np.asarray(Image.fromarray(image).resize((2 * W, 2 * H)))  # [2H, 2W, 3]
    raw_boxes = {k: [2 * v for v in b] for k, b in BOXES.items()}
    config = tiny_config()
    config.input = base_config.input_config(H, W)
    metas = {
        "input": train.checkpoint_metadata(config, layout, steps_per_epoch=2),
        "data": train.checkpoint_metadata(
            tiny_config(), layout, steps_per_epoch=2,
            extra={"data": {"height": H, "width": W, "target_height": 0}},
        ),
        "image_size": train.checkpoint_metadata(
            tiny_config(), layout, steps_per_epoch=2, extra={"image_size": H}
        ),
    }  # fmt: skip
    predictions = {}
    for key, meta in metas.items():
        with checkpoint.Checkpointer(tmp_path / key / "checkpoints") as ckpt:
            ckpt.save(1, state, meta)
        predictor = infer.Predictor.restore(tmp_path / key)
        assert predictor.input_size == {"height": H, "width": W, "target_height": None}, key
        predictions[key] = predictor.predict(raw, raw_boxes)
    arr = np.zeros((len(layout.objects), 4), np.float32)
    present = np.zeros(len(layout.objects), bool)
    for name, box in raw_boxes.items():
        arr[layout.objects.index(name)], present[layout.objects.index(name)] = box, True
    view, view_boxes = images.prepare_frame(raw, arr, present, H, W)
    np.testing.assert_allclose(view_boxes[present], 0.5 * arr[present])  # halved with the frame
    want = network_on(predictor, view, view_boxes, present)
    for key, probs in predictions.items():
        assert probs == predictions["input"], key
        for n, prop in enumerate(layout.propositions):
            if prop in probs:
                assert probs[prop] == pytest.approx(float(want[n]), abs=1e-6), (key, prop)


def test_an_uncalibrated_checkpoint_restores_and_says_so(trained, tmp_path, capsys):
    workdir, _, image = trained
    predictor = infer.Predictor.restore(workdir)
    assert not predictor.calibrated and predictor.temperatures is None
    np.testing.assert_array_equal(predictor.inverse_temperature(), 1.0)
    Image.fromarray(image).save(tmp_path / "frame.png")
    argv = ["--checkpoint", str(workdir), "--image", str(tmp_path / "frame.png"), "--boxes",
            json.dumps(BOXES)]  # fmt: skip
    assert infer.main(argv) == 0
    assert "no temperatures: probabilities uncalibrated" in capsys.readouterr().err


def test_temperatures_in_the_metadata_scale_the_logits(trained):
    workdir, state, image = trained
    plain = infer.Predictor.restore(workdir)
    temps = {p: 0.5 + i for i, p in enumerate(plain.layout.predicates)}
    calibrated = infer.Predictor(
        plain.net, plain.variables, plain.layout, {**plain.metadata, "temperatures": temps}
    )
    assert calibrated.calibrated
    before, after = plain.predict(image, BOXES), calibrated.predict(image, BOXES)
    assert set(before) == set(after)
    layout = plain.layout
    for n, prop in enumerate(layout.propositions):
        if prop in before:
            logit = np.log(before[prop]) - np.log1p(-before[prop])
            t = temps[layout.predicates[layout.prop_predicate[n]]]
            assert after[prop] == pytest.approx(1 / (1 + np.exp(-logit / t)), abs=1e-5), prop
    with pytest.raises(ValueError, match="temperatures"):
        infer.Predictor(plain.net, plain.variables, layout, {"temperatures": {"x": 1.0}})


def test_predict_state_decodes_with_the_stored_domain_and_box_evidence(trained, tmp_path, capsys):
    from test_train_support import tiny_pddl

    from gp_jax.pddl import stored
    from gp_jax.pddl.evidence import BoxEvidence

    workdir, _, image = trained
    plain = infer.Predictor.restore(workdir)
    with pytest.raises(ValueError, match="no stored domain"):
        plain.predict_state(image, BOXES)
    spec = BoxEvidence(visible="visible", contact=("in",), margin=0.0)
    meta = {**plain.metadata, **stored.pddl_metadata(tiny_pddl()), "box_evidence": spec.to_dict()}
    predictor = infer.Predictor(plain.net, plain.variables, plain.layout, meta)
    probs = predictor.predict(image, BOXES)
    state = predictor.predict_state(image, BOXES)
    assert set(state) == set(probs)  # propositions about "b" (no box) are left out
    # the tiny domain has no axioms: the decoder keeps each proposition's own side, except
    # where the boxes decide: the boxed objects are visible
    for prop, p in probs.items():
        want = True if prop.startswith("visible(") else p > 0.5
        assert state[prop] == want, prop
    # "a" far from the hand: in(a, hand) is false whatever the network says
    far = {"hand": [1.0, 2.0, 5.0, 5.0], "a": [20.0, 20.0, 30.0, 31.0]}
    assert predictor.predict_state(image, far)["in(a, hand)"] is False
    # the command line, from a checkpoint that stores the domain
    with checkpoint.Checkpointer(tmp_path / "ck") as ckpt:
        ckpt.save(1, jax.device_get(trained[1]), meta)
    Image.fromarray(image).save(tmp_path / "frame.png")
    argv = ["--checkpoint", str(tmp_path / "ck"), "--image", str(tmp_path / "frame.png"),
            "--boxes", json.dumps(far), "--state"]  # fmt: skip
    assert infer.main(argv) == 0
    out = capsys.readouterr().out
    rows = [r.split("|") for r in out.splitlines()[2:] if r.startswith("|")]
    assert {r[1].strip(): r[2].strip() == "yes" for r in rows} == predictor.predict_state(
        image, far
    )
